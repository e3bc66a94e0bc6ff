//! `volbrick tradeoff`: time against error for the user's own scene (docs/accuracy.md).
//!
//! Every combination of the knob values is rendered: the steady frame in this process (the
//! second render of a [`Renderer`], bricks cached) and the whole `volbrick render` process (the
//! cost of one CI render), each the median of several runs. Each image is compared with a
//! reference: a given image, or a converged render of the same scene (level 0, the sampling
//! rate doubled until the next doubling changes the default image's RMSE by less than 1 %).
pub mod plot;

use crate::compare::{self, Check, Metric, Outcome};
use crate::container::{Codec, ContainerReader};
use crate::render::container_source::ContainerSource;
use crate::render::scene::{Layout, Lod, Scene};
use crate::render::{FrameStats, RenderError, Renderer};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Most values one knob may list.
pub const MAX_VALUES: usize = 32;
/// Most rows (combinations of knob values) one run may measure.
pub const MAX_ROWS: usize = 256;
/// Most runs per row.
pub const MAX_RUNS: u32 = 20;
/// The finest sampling rate the reference search tries, as a multiple of the scene's rate.
pub const MAX_REFERENCE_FACTOR: f64 = 256.0;

/// Why a tradeoff run could not be done.
#[derive(Debug, thiserror::Error)]
pub enum TradeoffError {
    /// A knob or option is wrong (exit 2).
    #[error("{0}")]
    Usage(String),
    /// Rendering failed.
    #[error("{0}")]
    Render(#[from] RenderError),
    /// Comparing failed.
    #[error("{0}")]
    Compare(#[from] compare::CompareError),
    /// A file or a child process failed.
    #[error("{0}")]
    Io(String),
}

/// One setting of one knob.
#[derive(Debug, Clone, PartialEq)]
pub enum Setting {
    /// Samples per voxel along a ray.
    SamplingRate(f64),
    /// A fixed level or `auto`.
    Lod(Lod),
    /// LoD bias in levels.
    LodBias(f64),
    /// Transmittance below which a ray stops.
    EarlyTermination(f64),
    /// Empty-space skipping on or off.
    Skip(bool),
    /// Image size.
    Size([u32; 2]),
    /// Brick codec of the conversion (scan inputs only).
    Codec(Codec),
    /// Pre-integrated transfer function (dvr) on or off.
    Preintegrate(bool),
    /// Adaptive step bound δ (dvr; 0 = off).
    AdaptiveStep(f64),
}

/// The knob names `--knob NAME=V1,V2,…` accepts, with what each value means.
pub const KNOBS: [(&str, &str); 9] = [
    (
        "sampling-rate",
        "samples per voxel along a ray (render --sampling-rate)",
    ),
    ("lod", "a fixed level, or auto (render --lod)"),
    (
        "lod-bias",
        "levels coarser than the footprint picks (render --lod-bias)",
    ),
    (
        "early-termination",
        "transmittance at which a ray stops (render --early-termination)",
    ),
    ("skip", "empty-space skipping: on or off (render --no-skip)"),
    ("size", "image WxH (render --size)"),
    (
        "codec",
        "brick codec of the conversion: none, zstd:LEVEL (convert --codec)",
    ),
    (
        "preintegrate",
        "pre-integrated transfer function (dvr): on or off (render --preintegrate)",
    ),
    (
        "adaptive-step",
        "long steps where a cell's opacity is at most DELTA, 0 = off (render --adaptive-step)",
    ),
];

/// A knob and the values to try.
#[derive(Debug, Clone, PartialEq)]
pub struct Knob {
    /// Its name (one of [`KNOBS`]).
    pub name: &'static str,
    /// The values as given (the table's labels).
    pub labels: Vec<String>,
    /// The values.
    pub settings: Vec<Setting>,
}

fn num(name: &str, v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("--knob {name}: `{v}` is not a finite number"))
}

impl std::str::FromStr for Knob {
    type Err = String;
    /// Parses `NAME=V1,V2,…`; each value is checked here, its range again by the renderer.
    fn from_str(s: &str) -> Result<Knob, String> {
        let (name, values) = s
            .split_once('=')
            .ok_or_else(|| format!("--knob `{s}`: expected NAME=V1,V2,…"))?;
        let name = KNOBS
            .iter()
            .map(|k| k.0)
            .find(|k| *k == name.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = KNOBS.iter().map(|k| k.0).collect();
                format!(
                    "--knob `{name}`: unknown knob (one of {})",
                    names.join(", ")
                )
            })?;
        let labels: Vec<String> = values.split(',').map(|v| v.trim().to_string()).collect();
        if labels.iter().any(String::is_empty) {
            return Err(format!("--knob {name}: an empty value in `{values}`"));
        }
        if labels.len() > MAX_VALUES {
            return Err(format!(
                "--knob {name}: {} values (at most {MAX_VALUES})",
                labels.len()
            ));
        }
        let mut settings = Vec::with_capacity(labels.len());
        for v in &labels {
            settings.push(match name {
                "sampling-rate" => Setting::SamplingRate(num(name, v)?),
                "lod" => Setting::Lod(v.parse().map_err(|e| format!("--knob lod: {e}"))?),
                "lod-bias" => Setting::LodBias(num(name, v)?),
                "early-termination" => Setting::EarlyTermination(num(name, v)?),
                "adaptive-step" => Setting::AdaptiveStep(num(name, v)?),
                "skip" | "preintegrate" => {
                    let on = match v.as_str() {
                        "on" | "true" => true,
                        "off" | "false" => false,
                        _ => return Err(format!("--knob {name}: `{v}` (on or off)")),
                    };
                    if name == "skip" {
                        Setting::Skip(on)
                    } else {
                        Setting::Preintegrate(on)
                    }
                }
                "size" => {
                    let (w, h) = v
                        .split_once('x')
                        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
                        .filter(|&(w, h)| w > 0 && h > 0)
                        .ok_or_else(|| format!("--knob size: `{v}` (WxH, e.g. 256x256)"))?;
                    crate::render::film::check_size(w, h)
                        .map_err(|e| format!("--knob size: {e}"))?;
                    Setting::Size([w, h])
                }
                _ => Setting::Codec(v.parse().map_err(|e| format!("--knob codec: {e}"))?),
            });
        }
        Ok(Knob {
            name,
            labels,
            settings,
        })
    }
}

impl Setting {
    /// Applies a render setting to a scene (the codec is applied at conversion).
    fn apply(&self, s: &mut Scene) {
        match *self {
            Setting::SamplingRate(r) => s.sampling_rate = Some(r),
            Setting::Lod(l) => s.lod = Some(l),
            Setting::LodBias(b) => s.lod_bias = Some(b),
            Setting::EarlyTermination(e) => s.early_termination = Some(e),
            Setting::Skip(on) => s.empty_space_skipping = Some(on),
            Setting::Size(wh) => s.size = Some(wh),
            Setting::Preintegrate(on) => s.tf.preintegrate = Some(on),
            Setting::AdaptiveStep(d) => s.adaptive_step = Some(d),
            Setting::Codec(_) => {}
        }
    }
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct Options {
    /// The container, or a scan (converted once per codec value).
    pub input: PathBuf,
    /// The scene with the user's flags applied (the default row).
    pub scene: Scene,
    /// Knobs to vary (every combination is a row).
    pub knobs: Vec<Knob>,
    /// A reference image instead of the converged render.
    pub reference: Option<PathBuf>,
    /// Runs per row (the median is reported).
    pub runs: u32,
    /// Render threads (0 = all cores).
    pub threads: usize,
    /// Folder for the containers, scenes and images of the run.
    pub work: PathBuf,
    /// The `volbrick` binary that times whole render processes.
    pub exe: PathBuf,
}

/// How the reference was obtained.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Reference {
    /// The image compared against.
    pub image: PathBuf,
    /// `given` or `converged`.
    pub kind: &'static str,
    /// For a converged reference: its sampling rate (level 0).
    pub sampling_rate: Option<f64>,
    /// For a converged reference: each rate tried, with the default row's RMSE against it.
    pub search: Vec<(f64, f64)>,
    /// Whether the last doubling changed that RMSE by less than 1 %.
    pub converged: bool,
}

/// One measured row.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    /// Knob name and value label, in `--knob` order (empty for the default row); in JSON an
    /// object `{"sampling-rate": "0.5", …}`.
    #[serde(serialize_with = "as_map")]
    pub knobs: Vec<(String, String)>,
    /// The row of the scene as given, with no knob changed.
    pub default: bool,
    /// Median steady frame (bricks cached), milliseconds.
    pub frame_ms: f64,
    /// Median wall time of a whole `volbrick render` process, milliseconds.
    pub process_ms: f64,
    /// Stored bytes the first frame read.
    pub bytes_read: u64,
    /// Bricks the first frame decoded.
    pub bricks_decoded: u64,
    /// Level rendered.
    pub level: usize,
    /// For a codec row: the container's size in bytes and its conversion time.
    pub container_bytes: Option<u64>,
    /// See `container_bytes`.
    pub convert_ms: Option<f64>,
    /// Metrics against the reference (linear RGBA).
    pub rmse: f64,
    /// Largest absolute sample difference.
    pub max_abs: f64,
    /// Peak signal-to-noise ratio, dB (peak 1).
    pub psnr: f64,
    /// Mean SSIM of luminance.
    pub ssim: f64,
    /// Mean FLIP error.
    pub flip: f64,
    /// On the Pareto front of (frame time, RMSE): no other row is both faster and more accurate.
    pub pareto: bool,
}

fn as_map<S: serde::Serializer>(v: &[(String, String)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(v.iter().map(|(k, x)| (k, x)))
}

/// The result of a run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Tradeoff {
    /// The reference.
    pub reference: Reference,
    /// Runs per row.
    pub runs: u32,
    /// Rows, the default first.
    pub rows: Vec<Row>,
}

fn io(what: impl std::fmt::Display) -> TradeoffError {
    TradeoffError::Io(what.to_string())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Renders `scene` once on a fresh renderer; with `steady`, a second time and returns that
/// frame's time. Returns the film written to `out` (EXR), the first frame's stats and the
/// measured frame time in ms.
fn render_once(
    container: &Path,
    scene: &Scene,
    threads: usize,
    out: &Path,
    steady: bool,
) -> Result<(FrameStats, f64), TradeoffError> {
    let reader =
        ContainerReader::open(container).map_err(|e| RenderError::Input(e.with_file(container)))?;
    let src = ContainerSource::new(reader)?;
    let cap = scene.cache_bytes();
    let mut r = Renderer::new(&src, threads, cap)?;
    let t = Instant::now();
    let (mut film, first) = r.render(scene, 0, 1)?;
    let mut ms = t.elapsed().as_secs_f64() * 1e3;
    if steady {
        let t = Instant::now();
        let (f, _) = r.render(scene, 0, 1)?;
        ms = t.elapsed().as_secs_f64() * 1e3;
        film = f;
    }
    film.write(out, false, true).map_err(RenderError::from)?;
    Ok((first, ms))
}

/// Wall time of `volbrick render CONTAINER --scene SCENE -o OUT`, milliseconds.
fn process_ms(
    exe: &Path,
    container: &Path,
    scene_file: &Path,
    out: &Path,
    threads: usize,
) -> Result<f64, TradeoffError> {
    let t = Instant::now();
    let mut cmd = Command::new(exe);
    cmd.arg("render")
        .arg(container)
        .arg("--scene")
        .arg(scene_file)
        .arg("-o")
        .arg(out)
        .args(["--force", "--quiet", "--threads", &threads.to_string()]);
    // registered with the publisher: an interrupt stops it and lets it clean up first
    let o = crate::tempfiles::output_of_child(&mut cmd)
        .map_err(|e| io(format!("{}: {e}", exe.display())))?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    if !o.status.success() {
        return Err(io(format!(
            "render of {} failed: {}",
            scene_file.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    Ok(ms)
}

/// Metrics of `test` against `reference` (linear; FLIP and SSIM computed).
fn metrics(reference: &Path, test: &Path) -> Result<[f64; 5], TradeoffError> {
    let opts = compare::Options {
        checks: vec![
            Check::from_key("flip", f64::INFINITY).map_err(TradeoffError::Usage)?,
            Check::from_key("min-ssim", f64::NEG_INFINITY).map_err(TradeoffError::Usage)?,
        ],
        linear: true,
        ..compare::Options::default()
    };
    match compare::compare_files(reference, test, &opts)? {
        Outcome::Compared(c) => {
            let get = |m: Metric| {
                c.metrics
                    .iter()
                    .find(|r| r.metric == m)
                    .map_or(f64::NAN, |r| r.value)
            };
            Ok([
                get(Metric::Rmse),
                get(Metric::MaxAbs),
                get(Metric::Psnr),
                get(Metric::Ssim),
                get(Metric::Flip),
            ])
        }
        Outcome::Mismatch(m) => Err(TradeoffError::Usage(format!(
            "{} cannot be compared with the reference {}: {m:?} (a size knob needs a reference of each size; leave out --reference)",
            test.display(),
            reference.display()
        ))),
    }
}

/// Converts a scan to a container in the work folder (spawning `volbrick convert`, so the time
/// is what a user's conversion costs). Returns the container, its size and the time in ms.
fn convert(
    opts: &Options,
    codec: Option<&str>,
    name: &str,
) -> Result<(PathBuf, u64, f64), TradeoffError> {
    let out = opts.work.join(format!("{name}.vbk"));
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("convert")
        .arg(&opts.input)
        .arg("-o")
        .arg(&out)
        .args(["--force", "--quiet", "--no-fsync"]);
    if let Some(c) = codec {
        cmd.args(["--codec", c]);
    }
    let t = Instant::now();
    let o = crate::tempfiles::output_of_child(&mut cmd)
        .map_err(|e| io(format!("{}: {e}", opts.exe.display())))?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    if !o.status.success() {
        return Err(io(format!(
            "convert {}: {}",
            opts.input.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    let bytes = std::fs::metadata(&out)
        .map_err(|e| io(format!("{}: {e}", out.display())))?
        .len();
    Ok((out, bytes, ms))
}

/// Every combination of the knobs' value indices, the first knob slowest.
fn combinations(knobs: &[Knob]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for k in knobs {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                (0..k.settings.len()).map(move |i| {
                    let mut p = prefix.clone();
                    p.push(i);
                    p
                })
            })
            .collect();
    }
    out
}

/// Marks the rows on the Pareto front of (frame time, RMSE).
fn mark_pareto(rows: &mut [Row]) {
    let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r.frame_ms, r.rmse)).collect();
    for (i, r) in rows.iter_mut().enumerate() {
        let (t, e) = pts[i];
        r.pareto = !pts
            .iter()
            .enumerate()
            .any(|(j, &(tj, ej))| j != i && tj <= t && ej <= e && (tj < t || ej < e));
    }
}

/// Checks the options before any work.
pub fn validate(opts: &Options) -> Result<(), TradeoffError> {
    if !(1..=MAX_RUNS).contains(&opts.runs) {
        return Err(TradeoffError::Usage(format!(
            "--runs {} must be 1 to {MAX_RUNS}",
            opts.runs
        )));
    }
    let mut seen = Vec::new();
    for k in &opts.knobs {
        if seen.contains(&k.name) {
            return Err(TradeoffError::Usage(format!(
                "--knob {} given twice",
                k.name
            )));
        }
        seen.push(k.name);
    }
    let rows: usize = opts
        .knobs
        .iter()
        .map(|k| k.settings.len())
        .try_fold(1usize, |a, n| a.checked_mul(n))
        .unwrap_or(usize::MAX);
    if rows > MAX_ROWS {
        return Err(TradeoffError::Usage(format!(
            "the knobs make {rows} combinations (at most {MAX_ROWS}); give fewer values"
        )));
    }
    let is_container = crate::render_front::input::is_container(&opts.input);
    if is_container && seen.contains(&"codec") {
        return Err(TradeoffError::Usage(format!(
            "--knob codec needs a scan to convert; {} is already a container",
            opts.input.display()
        )));
    }
    if opts.scene.layout == Some(Layout::Four) {
        return Err(TradeoffError::Usage(
            "--layout four: tradeoff measures one view (use the mode of the panel you want)".into(),
        ));
    }
    if opts.scene.frames.is_some_and(|f| f > 1) {
        return Err(TradeoffError::Usage(
            "frames > 1: tradeoff measures one frame".into(),
        ));
    }
    if opts.reference.is_some() && seen.contains(&"size") {
        return Err(TradeoffError::Usage(
            "--knob size with --reference: one reference image has one size; leave out --reference \
             to compare each size with its own converged render"
                .into(),
        ));
    }
    Ok(())
}

/// Runs the measurement. `progress` is told each step (`reference rate 8`, `row 3/12`).
pub fn run(opts: &Options, progress: &dyn Fn(&str)) -> Result<Tradeoff, TradeoffError> {
    validate(opts)?;
    std::fs::create_dir_all(&opts.work).map_err(|e| io(format!("{}: {e}", opts.work.display())))?;
    let is_container = crate::render_front::input::is_container(&opts.input);
    // The containers: the input itself, one conversion, or one per codec value.
    let codec_knob = opts.knobs.iter().position(|k| k.name == "codec");
    let mut containers: Vec<(PathBuf, Option<(u64, f64)>)> = Vec::new();
    if is_container {
        containers.push((opts.input.clone(), None));
    } else if let Some(ci) = codec_knob {
        for (i, label) in opts.knobs[ci].labels.iter().enumerate() {
            progress(&format!("convert --codec {label}"));
            let (p, b, ms) = convert(opts, Some(label), &format!("codec{i}"))?;
            containers.push((p, Some((b, ms))));
        }
    } else {
        progress("convert");
        let (p, b, ms) = convert(opts, None, "input")?;
        containers.push((p, Some((b, ms))));
    }
    let default_container = if is_container || codec_knob.is_none() {
        containers[0].0.clone()
    } else {
        // the default codec's conversion (zstd:3), for the default row and the reference
        progress("convert (default codec)");
        convert(opts, None, "input")?.0
    };

    // The default row's image, then the reference.
    let default_img = opts.work.join("default.exr");
    render_once(
        &default_container,
        &opts.scene,
        opts.threads,
        &default_img,
        false,
    )?;
    let reference = match &opts.reference {
        Some(p) => Reference {
            image: p.clone(),
            kind: "given",
            sampling_rate: None,
            search: Vec::new(),
            converged: true,
        },
        None => converged_reference(
            opts,
            &default_container,
            &opts.scene,
            &default_img,
            "reference",
            progress,
        )?,
    };

    // Rows: the default, then every combination.
    let mut rows = Vec::new();
    // (knob labels, scene, container index or usize::MAX for the default's, is the default)
    type Spec = (Vec<(String, String)>, Scene, usize, bool);
    let mut specs: Vec<Spec> = vec![(Vec::new(), opts.scene.clone(), usize::MAX, true)];
    if !opts.knobs.is_empty() {
        for combo in combinations(&opts.knobs) {
            let mut s = opts.scene.clone();
            let mut labels = Vec::new();
            let mut container_i = 0;
            for (k, &vi) in opts.knobs.iter().zip(&combo) {
                k.settings[vi].apply(&mut s);
                labels.push((k.name.to_string(), k.labels[vi].clone()));
                if k.name == "codec" {
                    container_i = vi;
                }
            }
            specs.push((labels, s, container_i, false));
        }
    }
    let total = specs.len();
    // References per image size (a size knob changes the reference too).
    let mut size_refs: Vec<([u32; 2], PathBuf)> = Vec::new();
    for (n, (labels, scene, ci, is_default)) in specs.into_iter().enumerate() {
        progress(&format!("row {}/{total}", n + 1));
        let (container, conv) = if ci == usize::MAX {
            (default_container.clone(), None)
        } else {
            containers[ci].clone()
        };
        let img = opts.work.join(format!("row{n}.exr"));
        let scene_file = opts.work.join(format!("row{n}.json"));
        let json = serde_json::to_string_pretty(&scene).map_err(io)?;
        crate::tempfiles::write_new(&scene_file, json.as_bytes(), true)
            .map_err(|e| io(e.to_string()))?;
        let mut frame = Vec::new();
        let mut process = Vec::new();
        let mut first = FrameStats::default();
        for _ in 0..opts.runs {
            let (st, ms) = render_once(&container, &scene, opts.threads, &img, true)?;
            first = st;
            frame.push(ms);
            let scratch = opts.work.join(format!("row{n}-process.exr"));
            process.push(process_ms(
                &opts.exe,
                &container,
                &scene_file,
                &scratch,
                opts.threads,
            )?);
        }
        // the reference for this row's size
        let size = scene.image_size();
        let ref_img = if opts.reference.is_some() || size == opts.scene.image_size() {
            reference.image.clone()
        } else if let Some((_, p)) = size_refs.iter().find(|(s, _)| *s == size) {
            p.clone()
        } else {
            let mut s = opts.scene.clone();
            s.size = Some(size);
            let def = opts
                .work
                .join(format!("default-{}x{}.exr", size[0], size[1]));
            render_once(&default_container, &s, opts.threads, &def, false)?;
            let name = format!("reference-{}x{}", size[0], size[1]);
            let r = converged_reference(opts, &default_container, &s, &def, &name, progress)?;
            size_refs.push((size, r.image.clone()));
            r.image
        };
        let [rmse, max_abs, psnr, ssim, flip] = metrics(&ref_img, &img)?;
        rows.push(Row {
            knobs: labels,
            default: is_default,
            frame_ms: median(frame),
            process_ms: median(process),
            bytes_read: first.bytes_read,
            bricks_decoded: first.decoded,
            level: first.level,
            container_bytes: conv.map(|c| c.0),
            convert_ms: conv.map(|c| c.1),
            rmse,
            max_abs,
            psnr,
            ssim,
            flip,
            pareto: false,
        });
    }
    mark_pareto(&mut rows);
    Ok(Tradeoff {
        reference,
        runs: opts.runs,
        rows,
    })
}

/// The converged reference of `scene`: level 0, the sampling rate doubled from 4× the scene's
/// until the default image's RMSE against it changes by less than 1 % from one doubling to
/// the next (or [`MAX_REFERENCE_FACTOR`] is reached, which is then stated).
fn converged_reference(
    opts: &Options,
    container: &Path,
    scene: &Scene,
    default_img: &Path,
    name: &str,
    progress: &dyn Fn(&str),
) -> Result<Reference, TradeoffError> {
    let base = scene.sampling_rate.unwrap_or(1.0);
    let mut rate = base * 4.0;
    let mut search: Vec<(f64, f64)> = Vec::new();
    let mut converged = false;
    let image = loop {
        progress(&format!("{name}: level 0, sampling rate {rate}"));
        let mut s = scene.clone();
        s.lod = Some(Lod::Level(0));
        s.lod_bias = None;
        s.sampling_rate = Some(rate);
        let img = opts.work.join(format!("{name}-rate{rate}.exr"));
        render_once(container, &s, opts.threads, &img, false)?;
        let e = metrics(&img, default_img)?[0];
        if let Some(&(_, prev)) = search.last() {
            let change = (e - prev).abs();
            if change <= 0.01 * e.max(prev) || (e == 0.0 && prev == 0.0) {
                converged = true;
            }
        }
        search.push((rate, e));
        if converged || rate * 2.0 > base * MAX_REFERENCE_FACTOR {
            break img;
        }
        rate *= 2.0;
    };
    Ok(Reference {
        image,
        kind: "converged",
        sampling_rate: Some(rate),
        search,
        converged,
    })
}

/// The table printed on stdout.
pub fn table(t: &Tradeoff, knobs: &[Knob]) -> String {
    let mut out = String::new();
    let r = &t.reference;
    match r.kind {
        "given" => out.push_str(&format!("reference: {}\n", r.image.display())),
        _ => {
            let steps: Vec<String> = r
                .search
                .iter()
                .map(|(rate, e)| format!("rate {rate}: RMSE {e:.3e}"))
                .collect();
            out.push_str(&format!(
                "reference: level 0, sampling rate {} ({}; default image's RMSE against each: {})\n",
                r.sampling_rate.unwrap_or(f64::NAN),
                if r.converged {
                    "the last doubling changed it by < 1 %"
                } else {
                    "NOT converged: the last doubling still changed it by ≥ 1 %"
                },
                steps.join(", ")
            ));
        }
    }
    out.push_str(&format!(
        "median of {} runs; * = on the Pareto front of frame time and RMSE\n",
        t.runs
    ));
    let mut head: Vec<String> = knobs.iter().map(|k| k.name.to_string()).collect();
    if head.is_empty() {
        head.push("setting".into());
    }
    for h in [
        "frame_ms",
        "process_ms",
        "level",
        "bytes_read",
        "decoded",
        "rmse",
        "max_abs",
        "psnr",
        "ssim",
        "flip",
        "",
    ] {
        head.push(h.into());
    }
    let mut lines = vec![head];
    for row in &t.rows {
        let mut cells: Vec<String> = if row.default {
            let mut v = vec!["(default)".to_string()];
            v.resize(knobs.len().max(1), String::new());
            v
        } else {
            row.knobs.iter().map(|(_, v)| v.clone()).collect()
        };
        cells.extend([
            format!("{:.1}", row.frame_ms),
            format!("{:.1}", row.process_ms),
            row.level.to_string(),
            row.bytes_read.to_string(),
            row.bricks_decoded.to_string(),
            format!("{:.3e}", row.rmse),
            format!("{:.3e}", row.max_abs),
            format!("{:.2}", row.psnr),
            format!("{:.4}", row.ssim),
            format!("{:.4}", row.flip),
            if row.pareto {
                "*".into()
            } else {
                String::new()
            },
        ]);
        lines.push(cells);
    }
    let cols = lines[0].len();
    let widths: Vec<usize> = (0..cols)
        .map(|c| {
            lines
                .iter()
                .map(|l| l[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    for l in &lines {
        let cells: Vec<String> = l
            .iter()
            .zip(&widths)
            .map(|(c, &w)| format!("{c:<w$}"))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}
