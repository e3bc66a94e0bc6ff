//! The input of a render: a container file (local or in object storage) or any scan `convert`
//! reads, converted to a container held in memory; and the brick source opened over it.
use super::flags::RenderArgs;
use crate::container::{ContainerReader, MemoryContainer};
use crate::input::InputOptions;
use crate::pyramid::BuildOptions;
use crate::render::container_source::{ContainerSource, SkippedBrick};
use crate::render::scene::{Layout, Mode, Scene};
use crate::render::RenderError;
use std::path::{Path, PathBuf};

/// The container to render: the input itself, or a conversion of it held in memory.
pub fn prepare(a: &RenderArgs) -> Result<Prepared, String> {
    if volbrick_opener::backend::s3_url(&a.input)
        .map_err(|e| e.to_string())?
        .is_some()
    {
        // object storage: a container, read by range (other inputs go through `convert`)
        let mut magic = [0u8; 8];
        let src = volbrick_opener::open(&a.input, volbrick_opener::Kind::Container)
            .map_err(|e| e.to_string())?;
        if src.len().unwrap_or(0) >= 8 {
            src.read_at(0, &mut magic).map_err(|e| e.to_string())?;
        }
        if magic != crate::container::format::MAGIC {
            let input = a.input.display();
            return Err(format!(
                "{input}: not a container; an input in object storage is rendered from a \
                 container: run `volbrick convert {input} -o X.vbk` and render that"
            ));
        }
        return Ok(Prepared::File(a.input.clone()));
    }
    if is_container(&a.input) {
        Ok(Prepared::File(a.input.clone()))
    } else {
        in_memory_container(a).map(|c| Prepared::Memory(Box::new(c)))
    }
}

/// The warning for a window (`[level, width]`) that lies wholly outside the volume's value
/// range `[lo, hi]`: every pixel it shades is then black (the window above the data) or white
/// (below it). `None` when the window overlaps the range, or the range is unknown.
pub fn window_warning(window: [f64; 2], range: [f64; 2]) -> Option<String> {
    let [level, width] = window;
    let (wlo, whi) = (level - 0.5 * width, level + 0.5 * width);
    let [lo, hi] = range;
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return None;
    }
    let shade = if wlo > hi {
        "black"
    } else if whi < lo {
        "white"
    } else {
        return None;
    };
    Some(format!(
        "window {level},{width} covers values {wlo} to {whi}, wholly outside the volume's value \
         range {lo} to {hi}: every mip and slice pixel is {shade} (a window that fits: --window \
         {},{})",
        0.5 * (lo + hi),
        hi - lo
    ))
}

/// Whether `scene` draws a mip or a slice, the views a window shades.
pub fn uses_window(scene: &Scene) -> bool {
    scene.layout == Some(Layout::Four) || matches!(scene.mode, Some(Mode::Mip | Mode::Slice))
}

/// A container ready to render: the input file itself, or a conversion held in memory.
#[derive(Debug)]
pub enum Prepared {
    /// A `.vbk` file.
    File(PathBuf),
    /// Any other input, converted with `convert`'s defaults.
    Memory(Box<MemoryContainer>),
}

/// Runs `f` on the brick source of `container` (`input` names the file in error messages;
/// with `skip_corrupt`, bricks whose checksum fails are left out (transparent) instead of failing the frame); returns its result and the bricks left out.
pub fn with_source<R>(
    container: &Prepared,
    input: &Path,
    skip_corrupt: bool,
    f: impl FnOnce(&dyn crate::render::volume_info::BrickSource) -> Result<R, RenderError>,
) -> Result<(R, Vec<SkippedBrick>), RenderError> {
    match container {
        Prepared::File(path) => {
            let reader =
                ContainerReader::open(path).map_err(|e| RenderError::Input(e.with_file(input)))?;
            let src = ContainerSource::new(reader)?.skip_corrupt(skip_corrupt);
            let r = f(&src)?;
            Ok((r, src.corrupt_bricks()))
        }
        Prepared::Memory(c) => {
            // skipping changes how bricks are held (all f32), so it applies here too
            let src = ContainerSource::new(&**c)?.skip_corrupt(skip_corrupt);
            let r = f(&src)?;
            Ok((r, src.corrupt_bricks()))
        }
    }
}

/// Whether `p` is a file that starts with the container magic (anything else goes through
/// [`in_memory_container`]; a damaged container still reports its own error).
pub fn is_container(p: &Path) -> bool {
    let mut magic = [0u8; 8];
    volbrick_opener::open(p, volbrick_opener::Kind::Container)
        .and_then(|f| f.read_at(0, &mut magic))
        .is_ok()
        && magic == crate::container::format::MAGIC
}

/// Converts `a.input` with `convert`'s defaults ([`BuildOptions::default`]: bricks of 64, mean
/// filter, automatic halving) into a container held in memory. Errors name the input and say
/// how to convert it by hand.
fn in_memory_container(a: &RenderArgs) -> Result<MemoryContainer, String> {
    let input = a.input.display();
    if !a.input.exists() {
        return Err(format!("{input}: no such file or folder"));
    }
    if a.format.is_none() && crate::input::detect(&a.input).is_err() {
        return Err(format!(
            "{input}: not a container, and its format cannot be told from its content or \
             extension: give --format, or for raw voxels run `volbrick convert {input} --dims \
             X,Y,Z --type T -o X.vbk` and render that"
        ));
    }
    if !a.quiet {
        errln!(
            "volbrick render: {input} is not a container; converting it in memory \
             (`volbrick convert {input} -o X.vbk` keeps it for later renders)"
        );
    }
    let input_opts = InputOptions {
        format: a.format,
        series: a.series.clone(),
        timestep: a.timestep,
        ..Default::default()
    };
    // a plain line every 10 % (a large DICOM series takes a while): on a terminal or with
    // --progress, never with --quiet (docs/cli-contract.md)
    use std::io::IsTerminal;
    let show = !a.quiet && (a.progress || std::io::stderr().is_terminal());
    let last_decile = std::sync::atomic::AtomicU64::new(u64::MAX);
    let progress = |done: u64, total: u64| {
        if show {
            crate::convert::progress_line(&last_decile, done, total);
        }
    };
    crate::convert::convert_to_memory(
        std::slice::from_ref(&a.input),
        &input_opts,
        &BuildOptions::default(),
        &progress,
    )
    .map_err(|e| format!("{input}: not a container, and converting it failed: {e}"))
}
