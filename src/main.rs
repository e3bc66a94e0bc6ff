//! The `volbrick` command line (thin: parse → options → library call → exit code).
//!
//! Exit codes (shared/cli.md): 0 success, 1 the input or the work failed, 2 usage error.
mod cli;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    let code = match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("volbrick: error: {e:#}");
            1
        }
    };
    std::process::exit(code);
}
