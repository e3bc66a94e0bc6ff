//! The `volbrick` command line (thin: parse → options → library call → exit code).
fn main() {
    std::process::exit(2);
}
