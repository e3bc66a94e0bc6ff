//! Argument definitions and dispatch.

/// `println!` that never panics: a closed stdout (`| head`) drops the text (see [`say`]).
macro_rules! outln {
    () => { $crate::cli::say(format_args!("")) };
    ($($t:tt)*) => { $crate::cli::say(format_args!($($t)*)) };
}

/// `eprintln!` that never panics: a closed stderr drops the text (see [`say_err`]).
macro_rules! errln {
    ($($t:tt)*) => { $crate::cli::say_err(format_args!($($t)*)) };
}

pub mod batch;
pub mod compare;
pub mod convert;
#[cfg(test)]
mod doc_tables;
pub mod extract;
pub mod inspect;
pub mod list_series;
pub mod regress;
pub mod render;
pub mod run_flags;
pub mod tradeoff;
pub mod verify;

use clap::{Parser, Subcommand};

/// volbrick: bricked multiresolution containers for large 3D scans.
#[derive(Parser, Debug)]
#[command(name = "volbrick", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
    /// Read s3:// inputs with unsigned requests (anonymous access to public buckets), as the
    /// AWS CLI's flag.
    #[arg(long, global = true)]
    pub no_sign_request: bool,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Command {
    /// Convert a scan (raw, NRRD, MetaImage, NIfTI, TIFF, DICOM series, OME-Zarr or plain
    /// Zarr) into a .vbk container.
    Convert(convert::ConvertArgs),
    /// List every DICOM series under a directory (UID, description, modality, slices, dims).
    ListSeries(list_series::ListSeriesArgs),
    /// Show a container's header, levels and bricks (a table, or --json), or draw them
    /// (--map, --histogram, --html).
    Inspect(inspect::InspectArgs),
    /// Check a container's structure and every brick checksum (exit 0 only if all are right).
    Verify(verify::VerifyArgs),
    /// Write one level (or a region of it) as .raw, .nrrd/.nhdr, .mha/.mhd or .nii/.nii.gz
    /// (NIfTI-1), or every level as OME-Zarr.
    Extract(extract::ExtractArgs),
    /// Compare two images (PNG or OpenEXR) for CI: exit 0 within tolerance, 1 outside it,
    /// 2 on error.
    Compare(compare::CompareArgs),
    /// Convert every series and file under a folder (or a manifest's items), resumably, on one
    /// machine or as shards of a Slurm job array / Kubernetes Indexed Job.
    Batch(batch::BatchArgs),
    /// Merge the reports of a batch (every shard's) into one summary; exit 1 if any item failed
    /// or is missing.
    BatchReport(batch::BatchReportArgs),
    /// Render a container (or a scan convert reads) offline to PNG or EXR (dvr, tf2d, iso, clearview, mip, slice).
    Render(render::RenderArgs),
    /// Run a regression-render suite (SUITE.toml): render each case, check it against its
    /// goldens, write JUnit / Markdown / HTML reports; exit 0 all pass, 1 a case failed, 2 the
    /// suite cannot run.
    Regress(regress::RegressArgs),
    /// Measure time against error for your own scene: render every combination of the knobs
    /// (`tradeoff --help` lists them all), compare each with a converged reference, print the
    /// table (or --json) and plot it (--plot).
    Tradeoff(tradeoff::TradeoffArgs),
    /// Print every command's arguments as JSON, from this very definition (for the I/O contract
    /// test, tests/io_contract.rs).
    #[command(name = "__cli-table", hide = true)]
    CliTable,
}

impl Command {
    /// Whether the command writes files (and so must not die of SIGPIPE mid-way).
    pub fn writes_files(&self) -> bool {
        match self {
            Command::Convert(_)
            | Command::Extract(_)
            | Command::Render(_)
            | Command::Compare(_)
            | Command::Batch(_)
            | Command::Regress(_)
            | Command::Tradeoff(_) => true,
            Command::Inspect(a) => a.map.is_some() || a.histogram.is_some() || a.html.is_some(),
            _ => false,
        }
    }
}

/// How a command failed, with the message to print as is: the one place where failures become
/// exit codes (docs/cli-contract.md). Commands return their outcome's code (`Ok`) or an error;
/// [`exit_code`] maps the error.
#[derive(Debug)]
pub struct Failure {
    code: i32,
    message: String,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Failure {}

/// The command line is wrong (exit 2).
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    Failure {
        code: 2,
        message: message.into(),
    }
    .into()
}

/// The input or the work failed (exit 1).
pub fn failed(message: impl Into<String>) -> anyhow::Error {
    Failure {
        code: 1,
        message: message.into(),
    }
    .into()
}

/// `compare` and `regress` could not run at all (exit 2: their exit 1 means "outside
/// tolerance" / "a case failed").
pub fn cannot_run(message: impl Into<String>) -> anyhow::Error {
    Failure {
        code: 2,
        message: message.into(),
    }
    .into()
}

/// The exit code for an error a command returned: a [`Failure`]'s own; 2 for a usage error a
/// library found (options that contradict the input: raw input without `--dims`, `--timestep`
/// on a 3D format); 1 for everything else.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    use volbrick::convert::ConvertError;
    use volbrick::source::SourceError;
    if let Some(f) = e.downcast_ref::<Failure>() {
        return f.code;
    }
    let usage = matches!(
        e.downcast_ref::<ConvertError>(),
        Some(ConvertError::Source(SourceError::Usage(_)))
    ) || matches!(e.downcast_ref::<SourceError>(), Some(SourceError::Usage(_)));
    if usage {
        2
    } else {
        1
    }
}

/// The line printed for an error a command returned.
pub fn error_line(e: &anyhow::Error) -> String {
    match e.downcast_ref::<Failure>() {
        Some(f) => f.message.clone(),
        // library errors already carry their cause in the message; print it once
        None => format!("volbrick: error: {e}"),
    }
}

/// The publisher's check of a command's outputs before any work
/// ([`volbrick::tempfiles::check_outputs`]): none is an input, none is given twice, none exists
/// without `--force`. An output that is an input or is given twice is a usage error (exit 2);
/// one that exists (or is a directory where a file is written) fails with `code` (1, or 2 for
/// `compare` and `regress`). The message names
/// the path.
pub fn check_outputs(
    cmd: &str,
    inputs: &[&std::path::Path],
    outputs: &[volbrick::tempfiles::Output<'_>],
    code: i32,
) -> anyhow::Result<()> {
    use volbrick::tempfiles::PublishError;
    volbrick::tempfiles::check_outputs(inputs, outputs).map_err(|e| {
        let code = match e {
            PublishError::IsInput { .. } | PublishError::Duplicate { .. } => 2,
            _ => code,
        };
        Failure {
            code,
            message: format!("volbrick {cmd}: {e}"),
        }
        .into()
    })
}

/// Runs a parsed command; returns the exit code of its outcome.
pub fn run(cli: Cli) -> anyhow::Result<i32> {
    volbrick_opener::remote::set_no_sign_request(cli.no_sign_request);
    match cli.command {
        Command::Convert(a) => convert::run(&a),
        Command::Inspect(a) => inspect::run(&a),
        Command::ListSeries(a) => list_series::run(&a),
        Command::Verify(a) => verify::run(&a),
        Command::Extract(a) => extract::run(&a),
        Command::Compare(a) => compare::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Regress(a) => regress::run(&a),
        Command::Tradeoff(a) => tradeoff::run(&a),
        Command::Batch(a) => batch::run(&a),
        Command::BatchReport(a) => batch::run_report(&a),
        Command::CliTable => {
            outln!("{}", cli_table());
            Ok(0)
        }
    }
}

/// Every visible command with its arguments (`id`, `long`, `short`, `positional`,
/// `takes_value`), walked from the clap definition.
pub fn cli_table() -> serde_json::Value {
    use clap::CommandFactory;
    let mut cmd = Cli::command();
    // the global flags (`--no-sign-request`) are listed under every command
    cmd.build();
    let commands: Vec<serde_json::Value> = cmd
        .get_subcommands()
        .filter(|c| !c.is_hide_set())
        .map(|c| {
            let args: Vec<serde_json::Value> = c
                .get_arguments()
                .filter(|a| !matches!(a.get_id().as_str(), "help" | "version"))
                .map(|a| {
                    serde_json::json!({
                        "id": a.get_id().as_str(),
                        "long": a.get_long(),
                        "short": a.get_short().map(|s| s.to_string()),
                        "positional": a.is_positional(),
                        "takes_value": a.get_action().takes_values(),
                        "hidden": a.is_hide_set(),
                    })
                })
                .collect();
            serde_json::json!({ "command": c.get_name(), "args": args })
        })
        .collect();
    serde_json::json!({ "commands": commands })
}

pub use volbrick::convert::flags::triple;

pub use volbrick::convert::progress_line;

pub use volbrick::term::{parse_threads, say, say_err};

/// Sets the rayon pool size (`--threads`); 0 means all cores. Its threads are named
/// `vb-pool-N` (in `perf`, `top -H` and core dumps).
pub fn set_threads(n: usize) {
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|i| format!("vb-pool-{i}"))
        .build_global();
}

/// Human-readable bytes (B, KiB, MiB, GiB).
pub fn bytes(n: u64) -> String {
    volbrick::inspect::raster::fmt_bytes(n)
}
