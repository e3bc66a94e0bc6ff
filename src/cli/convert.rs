//! `volbrick convert`.
use super::{bytes, set_threads, triple};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use volbrick::container::{Codec, WriterOptions};
use volbrick::convert::{convert, ConvertOptions};
use volbrick::input::{InputFormat, InputOptions};
use volbrick::pyramid::plan::Halving;
use volbrick::pyramid::{BuildOptions, Filter};
use volbrick::source::endian::Endian;
use volbrick::source::VoxelType;
use volbrick_raw::RawOptions;

/// Arguments of `convert`.
#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// Input file(s) or directory (a DICOM series or a folder of TIFF slices).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output container (.vbk).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Force the input format instead of detecting it from content and extension.
    #[arg(long, value_parser = clap::value_parser!(InputFormat))]
    pub format: Option<InputFormat>,
    /// Raw input: voxels along x,y,z.
    #[arg(long, value_parser = triple::<u64>, value_name = "X,Y,Z")]
    pub dims: Option<[u64; 3]>,
    /// Raw input: voxel type (u8 i8 u16 i16 u32 i32 u64 i64 f32 f64).
    #[arg(long = "type", value_name = "T")]
    pub voxel_type: Option<String>,
    /// Raw input: byte order of the file.
    #[arg(long, default_value = "little", value_parser = ["little", "big"])]
    pub endian: String,
    /// Raw input: bytes to skip before the voxels.
    #[arg(long, default_value_t = 0)]
    pub header_bytes: u64,
    /// Raw input: components per voxel (1–4, interleaved).
    #[arg(long, default_value_t = 1)]
    pub components: u32,
    /// Override the spacing (any input).
    #[arg(long, value_parser = triple::<f64>, value_name = "SX,SY,SZ")]
    pub spacing: Option<[f64; 3]>,
    /// Override the origin, LPS (any input).
    #[arg(long, value_parser = triple::<f64>, value_name = "OX,OY,OZ", allow_hyphen_values = true)]
    pub origin: Option<[f64; 3]>,
    /// DICOM: the SeriesInstanceUID to convert when the folder holds several series.
    #[arg(long)]
    pub series: Option<String>,
    /// DICOM: keep patient-identifying attributes in the container's metadata.
    #[arg(long)]
    pub keep_phi: bool,
    /// NRRD 4D input (a time axis): the time step to convert (NIfTI time series are refused).
    #[arg(long)]
    pub timestep: Option<u64>,
    /// Brick core edge without ghosts (a power of two from 16 to 512).
    #[arg(long, default_value_t = 64)]
    pub brick_size: u32,
    /// Downsampling filter: mean, nearest, min, max, mode (label maps).
    #[arg(long, default_value = "mean")]
    pub filter: Filter,
    /// Which axes each level halves: auto (only the finer axes of anisotropic data) or all.
    #[arg(long, default_value = "auto")]
    pub halving: Halving,
    /// Brick codec: none, zstd or zstd:LEVEL (bricks that do not shrink are stored raw).
    #[arg(long, default_value = "zstd:3")]
    pub codec: Codec,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
    /// Worker threads (0 = all cores); the output is identical for any value.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// No progress bar and no summary.
    #[arg(short, long)]
    pub quiet: bool,
    /// Show progress even when stderr is not a terminal.
    #[arg(long)]
    pub progress: bool,
    /// Skip the fsync before the final rename (for scratch outputs).
    #[arg(long)]
    pub no_fsync: bool,
    /// Write through the page cache instead of with O_DIRECT. By default the bulk chunks bypass
    /// the page cache where the file system allows it (no cache pollution, no dirty-page
    /// throttling); the bytes written are the same either way.
    #[arg(long)]
    pub buffered_io: bool,
    /// With zstd, do not byte-shuffle multi-byte scalars first. Shuffling (the default) splits
    /// each brick into byte planes, which zstd compresses faster and smaller; unshuffled files
    /// stay readable by format 1.x readers.
    #[arg(long)]
    pub no_shuffle: bool,
}

/// Runs `convert`.
pub fn run(a: &ConvertArgs) -> anyhow::Result<i32> {
    set_threads(a.threads);
    let raw = match (a.dims, &a.voxel_type) {
        (Some(dims), Some(t)) => Some(RawOptions {
            dims,
            voxel_type: t
                .parse::<VoxelType>()
                .map_err(|e| anyhow::anyhow!("--type: {e}"))?,
            endian: if a.endian == "big" {
                Endian::Big
            } else {
                Endian::Little
            },
            header_bytes: a.header_bytes,
            components: a.components,
        }),
        (None, None) => None,
        _ => anyhow::bail!("raw input needs both --dims and --type"),
    };
    let opts = ConvertOptions {
        inputs: a.inputs.clone(),
        input: InputOptions {
            format: a.format,
            raw,
            spacing: a.spacing,
            origin: a.origin,
            series: a.series.clone(),
            keep_phi: a.keep_phi,
            timestep: a.timestep,
        },
        output: a.output.clone(),
        build: BuildOptions {
            brick_size: a.brick_size,
            ghost: 2,
            filter: a.filter,
            halving: a.halving,
        },
        writer: WriterOptions {
            codec: a.codec,
            fsync: !a.no_fsync,
            force: a.force,
            direct_io: !a.buffered_io,
            shuffle: !a.no_shuffle,
        },
        command_line: std::env::args().collect(),
    };
    let tty = std::io::stderr().is_terminal();
    let show = !a.quiet && (a.progress || tty);
    // Off a terminal, `--progress` prints a plain line every 10 %.
    let plain = show && !tty;
    let last_decile = std::sync::atomic::AtomicU64::new(u64::MAX);
    let bar = if show && tty {
        let b = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} converting [{bar:40}] {pos}/{len} slices {elapsed} (eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        Some(b)
    } else {
        None
    };
    let report = convert(&opts, &|done, total| {
        if let Some(b) = &bar {
            b.set_length(total);
            b.set_position(done);
        }
        if plain {
            super::progress_line(&last_decile, done, total);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let r = report?;
    if !a.quiet {
        let h = &r.header;
        println!(
            "{} → {}: {} {}×{}×{} {}{} ({} reader)",
            a.inputs[0].display(),
            a.output.display(),
            bytes(r.input_bytes),
            h.dims[0],
            h.dims[1],
            h.dims[2],
            h.voxel_type,
            if h.components > 1 {
                format!("×{}", h.components)
            } else {
                String::new()
            },
            r.format
        );
        println!("  level  dims              stored       raw          ratio  constant bricks");
        for (l, p) in r.build.levels.iter().enumerate() {
            let st = r.write.stored_per_level[l];
            let raw = r.write.raw_per_level[l];
            println!(
                "  {:<5}  {:<16}  {:<11}  {:<11}  {:>5.2}  {}",
                l,
                format!("{}×{}×{}", p.dims[0], p.dims[1], p.dims[2]),
                bytes(st),
                bytes(raw),
                if st > 0 {
                    raw as f64 / st as f64
                } else {
                    f64::INFINITY
                },
                r.write.constant_per_level[l]
            );
        }
        let mbs = r.input_bytes as f64 / 1e6 / r.seconds.max(1e-9);
        println!(
            "  output {} in {:.2} s ({:.0} MB/s of input), compression {:.2}×, peak memory {}",
            bytes(r.write.file_len),
            r.seconds,
            mbs,
            r.input_bytes as f64 / r.write.file_len.max(1) as f64,
            r.peak_rss.map(bytes).unwrap_or_else(|| "unknown".into())
        );
        if r.build.nan_count > 0 || r.build.inf_count > 0 {
            println!(
                "  note: {} NaN and {} infinite voxels (component 0)",
                r.build.nan_count, r.build.inf_count
            );
        }
    }
    Ok(0)
}
