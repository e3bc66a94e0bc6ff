//! The `volbrick` command line (thin: parse → options → library call → exit code).
//!
//! Exit codes (docs/cli-contract.md): 0 success, 1 the input or the work failed, 2 usage error.
mod cli;

use clap::Parser;

fn main() {
    // A closed stdout (`volbrick inspect x.vbk --json | head`) ends the process quietly, as it
    // does for other Unix tools, instead of a panic on the failed print.
    // SAFETY: resetting a signal disposition to its default at start-up, before any threads.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    keep_freed_memory();
    let args = cli::Cli::parse();
    // Ctrl-C / SIGTERM: remove temporary outputs, then exit 130 (nothing is left under the
    // output name either way, since outputs only appear by rename).
    let _ = ctrlc::set_handler(|| {
        volbrick::tempfiles::remove_all();
        eprintln!("volbrick: interrupted; temporary files removed");
        std::process::exit(130);
    });
    let code = match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            // Library errors already carry their cause in the message; print it once.
            eprintln!("volbrick: error: {e}");
            1
        }
    };
    std::process::exit(code);
}

/// Keeps freed blocks in the process for reuse instead of returning them to the kernel: the
/// pyramid frees and reallocates brick- and plane-sized buffers (0.5–16 MiB) all the time, and
/// by default glibc maps and unmaps each one, so every reuse page-faults fresh zeroed memory
/// (≈ 110 000 faults for a 512³ u16 conversion). One arena for all threads: buffers are
/// allocated on worker threads and freed on others, and per-thread arenas would each keep
/// their own freed blocks, which made peak memory vary by ±5 % from run to run.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator tunables; called once at start-up before any threads.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}
