//! The flags of `volbrick render`: a clap parser shared by the CLI, `volbrick regress` and
//! `volbrick tradeoff` (so a suite case's `args` are read exactly as `render` reads them), and
//! the scene they give (scene file + flags). Their values are checked in one place,
//! [`super::options::RenderRequest::new`].
use crate::input::InputFormat;
use crate::render::scene::{
    ClipPlane, ColourValues, Layout, LightDesc, Lod, Mode, Projection, Scene, SliceOrientation,
};
use crate::render::tf::ControlPoint;
use crate::render::RenderError;
use clap::Args;
use std::path::{Path, PathBuf};

/// Arguments of `render`. Every flag overrides the matching scene field (docs/render.md).
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// The container (.vbk) to render, or any input `convert` reads by itself (NRRD, MetaImage,
    /// NIfTI, TIFF, a DICOM series folder): that is first converted to a container held in
    /// memory (uncompressed, nothing written to disk); the image is the same.
    pub input: PathBuf,
    /// Output image: .png (8-bit sRGB) or .exr (f32 linear premultiplied RGBA). With --frames N > 1,
    /// frames are written as NAME_0000.EXT, NAME_0001.EXT, …
    #[arg(short, long)]
    pub output: PathBuf,
    /// Scene description (.json or .toml); flags override its fields.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The mode; `--help` shows [`Mode::HELP`], generated from the mode registry.
    #[arg(long, help = Mode::HELP)]
    pub mode: Option<Mode>,
    /// Image size WxH, each side 1 to 16384 and at most 2^26 pixels (8192x8192; the film holds
    /// 24 bytes per pixel) [default: 512x512; slice: the plane's voxel dims].
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[u32; 2]>,
    /// perspective | orthographic [default: perspective].
    #[arg(long, value_parser = parse_projection)]
    pub projection: Option<Projection>,
    /// Orbit azimuth in degrees about +z; 0 looks from anterior [default: 0].
    #[arg(long, allow_hyphen_values = true)]
    pub azimuth: Option<f64>,
    /// Orbit elevation in degrees [default: 0].
    #[arg(long, allow_hyphen_values = true)]
    pub elevation: Option<f64>,
    /// Orbit distance from the look-at point [default: fits the bounding sphere].
    #[arg(long)]
    pub distance: Option<f64>,
    /// Vertical field of view, degrees [default: 30].
    #[arg(long)]
    pub fov: Option<f64>,
    /// Look-at point X,Y,Z (world, LPS) [default: volume centre].
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub look_at: Option<[f64; 3]>,
    /// Eye position X,Y,Z (overrides the orbit).
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub eye: Option<[f64; 3]>,
    /// Up vector X,Y,Z [default: 0,0,1 (superior)].
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Orthographic view height, world units [default: bounding-sphere diameter × 1.05].
    #[arg(long)]
    pub ortho_height: Option<f64>,
    /// Background R,G,B[,A], linear 0..1 [default: 0,0,0,1].
    #[arg(long, value_parser = parse_bg)]
    pub background: Option<[f64; 4]>,
    /// Transfer function preset: ct-bone | ct-skin | mr | default [default: chosen from the data].
    #[arg(long)]
    pub tf: Option<String>,
    /// Transfer function control point VALUE:R,G,B:OPACITY (repeatable; replaces the preset).
    #[arg(long = "tf-point", value_parser = parse_tf_point, allow_hyphen_values = true)]
    pub tf_point: Vec<ControlPoint>,
    /// Transfer function from a file: ParaView's exported colour map JSON (.json, with opacity
    /// `Points`) or a 3D Slicer volume property (.vp). Replaces --tf and --tf-point.
    #[arg(long, value_name = "FILE")]
    pub tf_file: Option<PathBuf>,
    /// How transfer function colours are read: `linear` (light, composited as given) or
    /// `display` (sRGB-encoded as picked on screen; decoded first, so an opaque colour shows in
    /// the PNG as its own 8-bit value, as in ParaView/VTK) [default: display with --tf-file,
    /// linear otherwise].
    #[arg(long, value_name = "linear|display", value_parser = ["linear", "display"])]
    pub tf_colors: Option<String>,
    /// Reference distance Δ0 of TF opacities, world units [default: level-0 smallest spacing].
    #[arg(long)]
    pub opacity_unit: Option<f64>,
    /// dvr: pre-integrated transfer function, on | off: each segment between two samples
    /// integrates the TF over the values it spans, so thin TF peaks are not missed at low
    /// sampling rates [default: off].
    #[arg(long, value_parser = parse_onoff)]
    pub preintegrate: Option<bool>,
    /// Shading of dvr/tf2d samples: on | off [default: on].
    #[arg(long, value_parser = parse_onoff)]
    pub shading: Option<bool>,
    /// Directional light travelling along X,Y,Z (repeatable; default: one headlight).
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub light: Vec<[f64; 3]>,
    /// Isovalue for iso [default: halfway between background and the far end of the range].
    #[arg(long, allow_hyphen_values = true)]
    pub isovalue: Option<f64>,
    /// Window LEVEL,WIDTH for mip and slice [default: the value range].
    #[arg(long, value_parser = parse2, allow_hyphen_values = true)]
    pub window: Option<[f64; 2]>,
    /// What mip and slice greys are: `display` (PNG grey = (value − low) / width × 255, as in
    /// radiology viewers) or `linear` (light, sRGB-encoded in the PNG) [default: display].
    #[arg(long, value_name = "display|linear")]
    pub window_greys: Option<ColourValues>,
    /// What an RGB or RGBA volume's colours are: `display` (sRGB-encoded, as images store
    /// them; decoded to light, so an opaque colour shows as its own 8-bit value) or `linear`
    /// (light) [default: display].
    #[arg(long, value_name = "display|linear")]
    pub volume_colors: Option<ColourValues>,
    /// Slice orientation: axial | coronal | sagittal | arbitrary [default: axial].
    #[arg(long, value_parser = parse_orientation)]
    pub slice: Option<SliceOrientation>,
    /// Slice voxel index along the normal axis, 0 to the axis size − 1 [default: middle].
    #[arg(long, allow_hyphen_values = true)]
    pub slice_index: Option<f64>,
    /// Arbitrary slice point X,Y,Z (world) [default: volume centre].
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub slice_point: Option<[f64; 3]>,
    /// Arbitrary slice normal X,Y,Z (world).
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub slice_normal: Option<[f64; 3]>,
    /// Slice interpolation: nearest | linear [default: linear].
    #[arg(long)]
    pub interp: Option<String>,
    /// ClearView context isovalue.
    #[arg(long, allow_hyphen_values = true)]
    pub context_iso: Option<f64>,
    /// ClearView focus isovalue.
    #[arg(long, allow_hyphen_values = true)]
    pub focus_iso: Option<f64>,
    /// ClearView focus point X,Y,Z (world) [default: volume centre].
    #[arg(long, value_parser = parse3, allow_hyphen_values = true)]
    pub focus: Option<[f64; 3]>,
    /// ClearView lens radius, world units [default: half the bounding-sphere radius].
    #[arg(long)]
    pub lens_radius: Option<f64>,
    /// ClearView curvature weight (0 = distance to the focus line only) [default: 0.3].
    #[arg(long)]
    pub curvature_weight: Option<f64>,
    /// Clip plane PX,PY,PZ,NX,NY,NZ: removes points on the side the normal points to (repeatable).
    #[arg(long, value_parser = parse_clip, allow_hyphen_values = true)]
    pub clip: Vec<ClipPlane>,
    /// Samples per voxel of the rendered level along each ray [default: 1].
    #[arg(long)]
    pub sampling_rate: Option<f64>,
    /// Level of detail: auto | N [default: auto].
    #[arg(long)]
    pub lod: Option<Lod>,
    /// LoD bias in levels (positive = coarser) [default: 0].
    #[arg(long, allow_hyphen_values = true)]
    pub lod_bias: Option<f64>,
    /// Transmittance below which a ray stops [default: 0.001].
    #[arg(long)]
    pub early_termination: Option<f64>,
    /// Pick the cheapest LoD and sampling rate predicted to keep the RMSE against the converged
    /// image at or below E (linear RGBA, the units of `tradeoff`); calibrated by probe renders.
    #[arg(long, value_name = "E")]
    pub max_error: Option<f64>,
    /// Pick the most accurate LoD and sampling rate that fit N work units (pixels × sampling
    /// rate × level diagonal in voxels; deterministic, never wall-clock).
    #[arg(long, value_name = "N")]
    pub budget: Option<f64>,
    /// dvr: sample every 4th step in cells where the TF can make at most DELTA opacity over
    /// the cell (a bound on the change to each pixel, docs/render.md) [default: 0 = off].
    #[arg(long, value_name = "DELTA")]
    pub adaptive_step: Option<f64>,
    /// Render every brick in view, even those that cannot contribute.
    #[arg(long)]
    pub no_skip: bool,
    /// Disable the per-pixel jitter of ray starts.
    #[arg(long)]
    pub no_jitter: bool,
    /// Image layout: single, or four (2×2: the 3D view, a MIP from the same camera, an axial
    /// and a coronal slice through the volume centre, or through --slice-point) [default: single].
    #[arg(long)]
    pub layout: Option<Layout>,
    /// Sample one at a time even where the CPU has AVX2 (the image is the same to the bit;
    /// for checking that, and for timing the scalar path).
    #[arg(long)]
    pub no_simd: bool,
    /// Turntable frames (azimuth advances 360°/N), 1 to 100000, rendered and written one at a
    /// time [default: 1].
    #[arg(long)]
    pub frames: Option<u32>,
    /// Brick cache cap in MiB [default: 1024]. A frame whose bricks do not fit is rendered in
    /// passes over groups of tiles: the same image, more brick reads.
    #[arg(long)]
    pub cache_mb: Option<u64>,
    /// Add a Z (depth) channel to EXR output (PNG has none: an error with a .png output).
    #[arg(long)]
    pub depth: bool,
    /// Worker threads (0 = all cores; at most 8 per core, and at least 64 are always allowed);
    /// images are identical for any count.
    #[arg(long, default_value_t = 0, value_parser = crate::term::parse_threads)]
    pub threads: usize,
    /// Render a container with corrupt bricks anyway: each brick whose checksum fails is left
    /// out (transparent, as NaN voxels are) and named on stderr. Without it a corrupt brick is
    /// an error naming it.
    #[arg(long)]
    pub skip_corrupt: bool,
    /// Also write a progressive sequence into this folder: subframes from coarse (smaller
    /// image, lower sampling rate, coarser level) to final (`subframe_0.EXT` …; the last is the
    /// image -o gets), each with its estimated error on stdout. An existing folder must be
    /// empty unless --force.
    #[arg(long, value_name = "OUT_DIR")]
    pub progressive: Option<PathBuf>,
    /// Subframes of --progressive, 1 to 8, the last being the final image [default: 4].
    #[arg(long, value_name = "N", requires = "progressive")]
    pub subframes: Option<u32>,
    /// With --progressive: the subframe log on stdout as one JSON object.
    #[arg(long, requires = "progressive")]
    pub json: bool,
    /// Print per-frame statistics (bricks touched, read, decoded, cache hits, bytes read) to stderr.
    #[arg(long)]
    pub stats: bool,
    /// Print the effective scene (file + flags) as JSON to stdout.
    #[arg(long)]
    pub print_scene: bool,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// No messages except errors (no conversion progress either).
    #[arg(short, long)]
    pub quiet: bool,
    /// Show the progress of converting an input that is not a container even when stderr is
    /// not a terminal [default: only on a terminal].
    #[arg(long)]
    pub progress: bool,
    /// Input that is not a container: force its format instead of detecting it.
    #[arg(long, value_parser = clap::value_parser!(InputFormat))]
    pub format: Option<InputFormat>,
    /// Input that is a DICOM folder with several series: the series id to render, as
    /// `list-series` prints it (the SeriesInstanceUID, with `#k` for a part of a split series).
    #[arg(long)]
    pub series: Option<String>,
    /// Input that is a 4D NRRD: the time step to render.
    #[arg(long)]
    pub timestep: Option<u64>,
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size `{s}` must be WxH"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .ok_or_else(|| format!("size `{s}`: each side must be a whole number"))
    };
    Ok([p(w)?, p(h)?])
}

fn nums(s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = v.map_err(|_| format!("`{s}`: expected {n} comma-separated numbers"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "`{s}`: expected {n} comma-separated finite numbers"
        ));
    }
    Ok(v)
}

fn parse2(s: &str) -> Result<[f64; 2], String> {
    let v = nums(s, 2)?;
    Ok([v[0], v[1]])
}

fn parse3(s: &str) -> Result<[f64; 3], String> {
    let v = nums(s, 3)?;
    Ok([v[0], v[1], v[2]])
}

fn parse_bg(s: &str) -> Result<[f64; 4], String> {
    match s.split(',').count() {
        3 => {
            let v = nums(s, 3)?;
            Ok([v[0], v[1], v[2], 1.0])
        }
        _ => {
            let v = nums(s, 4)?;
            Ok([v[0], v[1], v[2], v[3]])
        }
    }
}

fn parse_clip(s: &str) -> Result<ClipPlane, String> {
    let v = nums(s, 6)?;
    Ok(ClipPlane {
        point: [v[0], v[1], v[2]],
        normal: [v[3], v[4], v[5]],
    })
}

fn parse_tf_point(s: &str) -> Result<ControlPoint, String> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 3 {
        return Err(format!("tf point `{s}` must be VALUE:R,G,B:OPACITY"));
    }
    let value = nums(parts[0], 1)?[0];
    let c = parse3(parts[1])?;
    let opacity = nums(parts[2], 1)?[0];
    Ok(ControlPoint {
        value,
        color: c,
        opacity,
    })
}

fn parse_onoff(s: &str) -> Result<bool, String> {
    match s {
        "on" | "true" | "1" => Ok(true),
        "off" | "false" | "0" => Ok(false),
        _ => Err(format!("`{s}`: expected on or off")),
    }
}

fn parse_projection(s: &str) -> Result<Projection, String> {
    match s {
        "perspective" => Ok(Projection::Perspective),
        "orthographic" | "ortho" => Ok(Projection::Orthographic),
        _ => Err(format!("`{s}`: expected perspective or orthographic")),
    }
}

fn parse_orientation(s: &str) -> Result<SliceOrientation, String> {
    match s {
        "axial" => Ok(SliceOrientation::Axial),
        "coronal" => Ok(SliceOrientation::Coronal),
        "sagittal" => Ok(SliceOrientation::Sagittal),
        "arbitrary" => Ok(SliceOrientation::Arbitrary),
        _ => Err(format!(
            "`{s}`: expected axial, coronal, sagittal or arbitrary"
        )),
    }
}

/// Applies the flags on top of a scene.
pub fn apply_flags(a: &RenderArgs, mut s: Scene) -> Scene {
    macro_rules! set {
        ($flag:expr, $field:expr) => {
            if let Some(v) = $flag.clone() {
                $field = Some(v);
            }
        };
    }
    set!(a.mode, s.mode);
    set!(a.size, s.size);
    set!(a.projection, s.camera.projection);
    set!(a.azimuth, s.camera.azimuth);
    set!(a.elevation, s.camera.elevation);
    set!(a.distance, s.camera.distance);
    set!(a.fov, s.camera.fov);
    set!(a.look_at, s.camera.look_at);
    set!(a.eye, s.camera.eye);
    set!(a.up, s.camera.up);
    set!(a.ortho_height, s.camera.ortho_height);
    set!(a.background, s.background);
    if let Some(p) = &a.tf {
        s.tf.preset = Some(p.clone());
        s.tf.points = None;
    }
    if !a.tf_point.is_empty() {
        s.tf.points = Some(a.tf_point.clone());
    }
    set!(a.opacity_unit, s.tf.opacity_unit);
    set!(a.preintegrate, s.tf.preintegrate);
    set!(a.shading, s.shading.enabled);
    if !a.light.is_empty() {
        s.lights = Some(
            a.light
                .iter()
                .map(|d| LightDesc {
                    direction: Some(*d),
                    headlight: false,
                    color: None,
                })
                .collect(),
        );
    }
    set!(a.isovalue, s.isovalue);
    set!(a.window, s.window);
    set!(a.window_greys, s.window_greys);
    set!(a.volume_colors, s.volume_colors);
    set!(a.max_error, s.max_error);
    set!(a.budget, s.budget);
    set!(a.slice, s.slice.orientation);
    set!(a.slice_index, s.slice.index);
    set!(a.slice_point, s.slice.point);
    set!(a.slice_normal, s.slice.normal);
    set!(a.interp, s.slice.interpolation);
    set!(a.context_iso, s.clearview.context_iso);
    set!(a.focus_iso, s.clearview.focus_iso);
    set!(a.focus, s.clearview.focus_point);
    set!(a.lens_radius, s.clearview.lens_radius);
    set!(a.curvature_weight, s.clearview.curvature_weight);
    s.clip_planes.extend(a.clip.iter().cloned());
    set!(a.sampling_rate, s.sampling_rate);
    set!(a.lod, s.lod);
    set!(a.lod_bias, s.lod_bias);
    set!(a.early_termination, s.early_termination);
    set!(a.adaptive_step, s.adaptive_step);
    if a.no_skip {
        s.empty_space_skipping = Some(false);
    }
    if a.no_jitter {
        s.jitter = Some(false);
    }
    if a.no_simd {
        s.simd = Some(false);
    }
    set!(a.layout, s.layout);
    set!(a.frames, s.frames);
    set!(a.cache_mb, s.cache_mb);
    s
}

/// The flag that set scene field `field` (as [`crate::render::SceneError`] names it), when
/// that flag was given: an out-of-range value is then an error naming the flag.
pub fn flag_of(a: &RenderArgs, field: &str) -> Option<&'static str> {
    let given = |f: bool, flag: &'static str| f.then_some(flag);
    match field {
        "frames" => given(a.frames.is_some(), "--frames"),
        "size" => given(a.size.is_some(), "--size"),
        "cache_mb" => given(a.cache_mb.is_some(), "--cache-mb"),
        "max_error" => given(a.max_error.is_some(), "--max-error"),
        "budget" => given(a.budget.is_some(), "--budget"),
        "camera.azimuth" => given(a.azimuth.is_some(), "--azimuth"),
        "camera.elevation" => given(a.elevation.is_some(), "--elevation"),
        "camera.distance" => given(a.distance.is_some(), "--distance"),
        "camera.fov" => given(a.fov.is_some(), "--fov"),
        "camera.ortho_height" => given(a.ortho_height.is_some(), "--ortho-height"),
        "camera.look_at" => given(a.look_at.is_some(), "--look-at"),
        "camera.eye" => given(a.eye.is_some(), "--eye"),
        "camera.up" => given(a.up.is_some(), "--up"),
        "background" => given(a.background.is_some(), "--background"),
        "isovalue" => given(a.isovalue.is_some(), "--isovalue"),
        "clearview.context_iso" => given(a.context_iso.is_some(), "--context-iso"),
        "clearview.focus_iso" => given(a.focus_iso.is_some(), "--focus-iso"),
        "clearview.focus_point" => given(a.focus.is_some(), "--focus"),
        "clearview.lens_radius" => given(a.lens_radius.is_some(), "--lens-radius"),
        "clearview.curvature_weight" => given(a.curvature_weight.is_some(), "--curvature-weight"),
        "window" => given(a.window.is_some(), "--window"),
        "slice.index" => given(a.slice_index.is_some(), "--slice-index"),
        "slice.point" => given(a.slice_point.is_some(), "--slice-point"),
        "slice.normal" => given(a.slice_normal.is_some(), "--slice-normal"),
        "lod_bias" => given(a.lod_bias.is_some(), "--lod-bias"),
        "early_termination" => given(a.early_termination.is_some(), "--early-termination"),
        "light direction" => given(!a.light.is_empty(), "--light"),
        "clip plane" => given(!a.clip.is_empty(), "--clip"),
        _ => None,
    }
}

fn frame_path(out: &Path, i: u32, frames: u32) -> PathBuf {
    if frames <= 1 {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = out
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}_{i:04}.{ext}"))
}

/// `render` parsed on its own: `volbrick regress` reads a case's flags with this, so they meet
/// the same parser and checks as on the command line.
#[derive(clap::Parser, Debug)]
#[command(name = "volbrick render", no_binary_name = true)]
pub struct RenderCommand {
    /// The flags.
    #[command(flatten)]
    pub args: RenderArgs,
}

impl RenderArgs {
    /// Parses `render`'s arguments (without the program and subcommand names).
    pub fn parse_args<I, T>(argv: I) -> Result<RenderArgs, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        use clap::Parser;
        RenderCommand::try_parse_from(argv).map(|c| c.args)
    }

    /// The scene: the `--scene` file (or the defaults) with every flag applied on top, and the
    /// `--tf-file` points (colours decoded per `--tf-colors`).
    pub fn scene(&self) -> Result<Scene, RenderError> {
        let base = match &self.scene {
            Some(p) => Scene::load(p)?,
            None => Scene::default(),
        };
        let mut s = apply_flags(self, base);
        let mut display = self.tf_colors.as_deref() == Some("display");
        if let Some(p) = &self.tf_file {
            if !self.tf_point.is_empty() || self.tf.is_some() {
                return Err(RenderError::Scene(
                    "--tf-file replaces --tf and --tf-point: give one of them".into(),
                ));
            }
            let f = crate::render::tf_file::load(p)
                .map_err(|e| RenderError::Scene(format!("--tf-file {e}")))?;
            for n in &f.notes {
                errln!("volbrick render: --tf-file {}: {n}", p.display());
            }
            s.tf.preset = None;
            s.tf.points = Some(f.points);
            if s.tf.opacity_unit.is_none() {
                s.tf.opacity_unit = f.opacity_unit;
            }
            display = self.tf_colors.as_deref() != Some("linear");
        }
        if display {
            if let Some(points) = &mut s.tf.points {
                for p in points {
                    for c in &mut p.color {
                        *c = f64::from(crate::render::srgb::to_linear(*c as f32));
                    }
                }
            }
        }
        Ok(s)
    }

    /// Output path of frame `i` of `frames`.
    pub fn frame_path(&self, i: u32, frames: u32) -> PathBuf {
        frame_path(&self.output, i, frames)
    }
}
