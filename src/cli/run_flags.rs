//! The run flags `convert` and `batch` share: how an output is written and what is shown,
//! never what it holds.
use clap::Args;

/// Threads, progress and how outputs reach the disk (the bytes do not depend on any of them).
#[derive(Args, Debug, Clone)]
pub struct RunFlags {
    /// Worker threads (0 = all cores; at most 8 per core, and at least 64 are always allowed);
    /// `batch` shares them among all items. The output is identical for any value.
    #[arg(long, default_value_t = 0, value_parser = super::parse_threads)]
    pub threads: usize,
    /// No progress and no summary.
    #[arg(short, long)]
    pub quiet: bool,
    /// Show progress even when stderr is not a terminal.
    #[arg(long)]
    pub progress: bool,
    /// Skip the fsync of each output before its final rename (for scratch outputs).
    #[arg(long)]
    pub no_fsync: bool,
    /// Write through the page cache instead of with O_DIRECT. By default the bulk chunks bypass
    /// the page cache where the file system allows it (no cache pollution, no dirty-page
    /// throttling); the bytes written are the same either way.
    #[arg(long)]
    pub buffered_io: bool,
}
