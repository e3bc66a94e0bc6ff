//! The scene description (JSON or TOML, same schema; see docs/render.md). Every field is
//! optional; what is missing is chosen from the data when the frame is set up.

use super::tf::{ControlPoint, Widget};
use super::RenderError;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Largest scene file [`Scene::load`] reads: 1 MiB.
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// How the image is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// One view (the scene's mode).
    #[default]
    Single,
    /// 2×2: the 3D view, a MIP, an axial and a coronal slice (ImageVis3D's four-view).
    Four,
}

impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "single" => Ok(Layout::Single),
            "four" => Ok(Layout::Four),
            _ => Err(format!("unknown layout {s:?} (single, four)")),
        }
    }
}

/// What colour numbers in [0, 1] are: a window's output `g = (value − low) / width` in `mip`
/// and `slice` (`window_greys`), the normalised colour of an RGB(A) volume (`volume_colors`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ColourValues {
    /// Display values (sRGB-encoded): the PNG shows `round(255·g)`, as radiology viewers and
    /// image files do; the film holds the linear light that encodes to it.
    #[default]
    Display,
    /// Linear light, sRGB-encoded in the PNG (a window's midpoint shows as 188; volbrick's
    /// greys before `window_greys`).
    Linear,
}

impl ColourValues {
    /// The film light of a window's output `g` ∈ [0, 1] in `mip` and `slice`: with
    /// [`ColourValues::Display`] the linear light whose sRGB encoding is `g` (so the PNG grey is
    /// `round(255·g)` and an EXR holds light that displays as that grey), with
    /// [`ColourValues::Linear`] `g` itself.
    pub fn window_light(self, g: f64) -> f32 {
        match self {
            ColourValues::Display => crate::srgb::decode(g) as f32,
            ColourValues::Linear => g as f32,
        }
    }
}

impl std::str::FromStr for ColourValues {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "display" => Ok(ColourValues::Display),
            "linear" => Ok(ColourValues::Linear),
            _ => Err(format!("unknown colour values {s:?} (display, linear)")),
        }
    }
}

/// `Mode`, its names and help text, from the registry ([`crate::modes`]).
macro_rules! mode_enum {
    ($file0:ident => $variant0:ident($ty0:ident), $($file:ident => $variant:ident($ty:ident),)*) => {
        /// Rendering mode: one per line of the registry ([`crate::modes`]; the fold is
        /// [`crate::integrators`]`::<name>`), then `slice` ([`crate::slice`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
        #[serde(rename_all = "lowercase")]
        pub enum Mode {
            #[doc = concat!("`", stringify!($file0), "` (the default).")]
            #[default]
            $variant0,
            $(#[doc = concat!("`", stringify!($file), "`.")] $variant,)*
            /// `slice`: a planar slice, no rays.
            Slice,
        }

        impl Mode {
            /// Every mode, registry order, `slice` last.
            pub const ALL: &'static [Mode] = &[Mode::$variant0, $(Mode::$variant,)* Mode::Slice];
            /// The help line of `--mode`.
            pub const HELP: &'static str = concat!(
                "Mode: ", stringify!($file0), $(" | ", stringify!($file),)*
                " | slice [default: ", stringify!($file0), "]."
            );
            /// The mode's name in scenes and on the command line.
            pub fn name(self) -> &'static str {
                match self {
                    Mode::$variant0 => stringify!($file0),
                    $(Mode::$variant => stringify!($file),)*
                    Mode::Slice => "slice",
                }
            }
        }
    };
}
crate::modes::ray_modes!(mode_enum);

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        Mode::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Mode::ALL.iter().map(|m| m.name()).collect();
                format!("unknown mode `{s}` ({})", names.join("|"))
            })
    }
}

/// Perspective or orthographic projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    /// Pinhole camera with vertical field of view `fov`.
    #[default]
    Perspective,
    /// Parallel rays; `ortho_height` world units fill the image height.
    Orthographic,
}

/// Camera. Either orbit (`azimuth`, `elevation`, `distance` around `look_at`, default the volume
/// centre) or explicit `eye` + `look_at`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    /// Projection (default perspective).
    pub projection: Option<Projection>,
    /// Degrees about the superior (+z) axis; 0 looks from anterior (−y) towards posterior.
    pub azimuth: Option<f64>,
    /// Degrees above the axial plane.
    pub elevation: Option<f64>,
    /// Distance from `look_at` (default: the volume's bounding sphere fills the view).
    pub distance: Option<f64>,
    /// Vertical field of view in degrees (default 30).
    pub fov: Option<f64>,
    /// World point looked at (default volume centre).
    pub look_at: Option<[f64; 3]>,
    /// Explicit eye position (overrides the orbit).
    pub eye: Option<[f64; 3]>,
    /// Up vector (default superior, +z).
    pub up: Option<[f64; 3]>,
    /// Orthographic view height in world units (default bounding-sphere diameter).
    pub ortho_height: Option<f64>,
}

/// A directional light; `headlight: true` shines along the view direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightDesc {
    /// Direction the light travels, world space (ignored for a headlight).
    pub direction: Option<[f64; 3]>,
    /// Attach to the camera.
    #[serde(default)]
    pub headlight: bool,
    /// Linear RGB intensity (default white 1).
    pub color: Option<[f64; 3]>,
}

/// Blinn-Phong shading parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShadingDesc {
    /// Shade DVR/tf2d samples (default true for dvr/tf2d; iso and clearview always shade).
    pub enabled: Option<bool>,
    /// Ambient coefficient (0.25).
    pub ambient: Option<f64>,
    /// Diffuse coefficient (0.75).
    pub diffuse: Option<f64>,
    /// Specular coefficient (0.3).
    pub specular: Option<f64>,
    /// Blinn-Phong exponent (32).
    pub shininess: Option<f64>,
}

/// 1D transfer function: a preset or control points.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TfDesc {
    /// `ct-bone`, `ct-skin`, `mr` or `default`.
    pub preset: Option<String>,
    /// Control points (override the preset).
    pub points: Option<Vec<ControlPoint>>,
    /// Reference distance Δ0 for opacities, world units (default level-0 smallest spacing).
    pub opacity_unit: Option<f64>,
    /// dvr: integrate the TF over each segment between two samples instead of looking it up
    /// at the samples (pre-integration; default false).
    pub preintegrate: Option<bool>,
}

/// A clip plane: points with `(x − point)·normal > 0` are removed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipPlane {
    /// A point on the plane (world).
    pub point: [f64; 3],
    /// Normal pointing into the removed half-space.
    pub normal: [f64; 3],
}

/// Slice plane orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SliceOrientation {
    /// Constant voxel z.
    #[default]
    Axial,
    /// Constant voxel y.
    Coronal,
    /// Constant voxel x.
    Sagittal,
    /// `point` + `normal` in world space.
    Arbitrary,
}

/// Slice parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliceDesc {
    /// Orientation (default axial).
    pub orientation: Option<SliceOrientation>,
    /// Voxel index along the normal axis for axial/coronal/sagittal (default middle).
    pub index: Option<f64>,
    /// Arbitrary plane point (world; default volume centre).
    pub point: Option<[f64; 3]>,
    /// Arbitrary plane normal (world).
    pub normal: Option<[f64; 3]>,
    /// `nearest` or `linear` (default linear).
    pub interpolation: Option<String>,
}

/// ClearView parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClearViewDesc {
    /// Context isovalue (default: a quarter of the way from background to the far end).
    pub context_iso: Option<f64>,
    /// Focus isovalue (default: the default isovalue, further in).
    pub focus_iso: Option<f64>,
    /// Focus point, world (default volume centre).
    pub focus_point: Option<[f64; 3]>,
    /// Lens radius, world units (default half the bounding-sphere radius).
    pub lens_radius: Option<f64>,
    /// Weight of curvature in the context importance (default 0.3).
    pub curvature_weight: Option<f64>,
    /// Context surface colour.
    pub context_color: Option<[f64; 3]>,
    /// Focus surface colour.
    pub focus_color: Option<[f64; 3]>,
}

/// LoD selection: `"auto"` or a level number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Lod {
    /// From the screen-space footprint.
    #[default]
    Auto,
    /// A fixed level (clamped to the coarsest).
    Level(usize),
}

impl std::str::FromStr for Lod {
    type Err = String;
    fn from_str(s: &str) -> Result<Lod, String> {
        if s == "auto" {
            Ok(Lod::Auto)
        } else {
            s.parse()
                .map(Lod::Level)
                .map_err(|_| format!("bad LoD `{s}` (auto or a level number)"))
        }
    }
}

impl Serialize for Lod {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Lod::Auto => s.serialize_str("auto"),
            Lod::Level(n) => s.serialize_u64(*n as u64),
        }
    }
}

impl<'de> Deserialize<'de> for Lod {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Lod, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            N(u64),
            S(String),
        }
        match Raw::deserialize(d)? {
            Raw::N(n) => Ok(Lod::Level(n as usize)),
            Raw::S(s) => s.parse().map_err(serde::de::Error::custom),
        }
    }
}

/// The whole scene. See docs/render.md for the schema with examples.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Mode (default dvr).
    pub mode: Option<Mode>,
    /// Image width, height (default 512×512).
    pub size: Option<[u32; 2]>,
    /// Camera.
    #[serde(default)]
    pub camera: CameraDesc,
    /// Background, linear RGBA (default opaque black).
    pub background: Option<[f64; 4]>,
    /// 1D transfer function (dvr).
    #[serde(default)]
    pub tf: TfDesc,
    /// 2D transfer function widgets (tf2d; default from the 2D histogram).
    pub tf2d: Option<Vec<Widget>>,
    /// Shading.
    #[serde(default)]
    pub shading: ShadingDesc,
    /// Lights (default one headlight).
    pub lights: Option<Vec<LightDesc>>,
    /// Isovalue for iso (default from the data).
    pub isovalue: Option<f64>,
    /// Iso surface colour (default light grey).
    pub iso_color: Option<[f64; 3]>,
    /// ClearView.
    #[serde(default)]
    pub clearview: ClearViewDesc,
    /// Window `[level, width]` for mip and slice (default the value range).
    pub window: Option<[f64; 2]>,
    /// What the window's output is: display greys (default) or linear light.
    pub window_greys: Option<ColourValues>,
    /// What an RGB(A) volume's colours are: display values (default) or linear light.
    pub volume_colors: Option<ColourValues>,
    /// Slice.
    #[serde(default)]
    pub slice: SliceDesc,
    /// Clip planes.
    #[serde(default)]
    pub clip_planes: Vec<ClipPlane>,
    /// Samples per voxel of the rendered level along a ray (default 1).
    pub sampling_rate: Option<f64>,
    /// LoD (default auto).
    pub lod: Option<Lod>,
    /// LoD bias in levels: positive = coarser (default 0).
    pub lod_bias: Option<f64>,
    /// Brick cache cap in MiB (default 1024).
    pub cache_mb: Option<u64>,
    /// Transmittance below which a ray stops (default 1e-3).
    pub early_termination: Option<f64>,
    /// Skip bricks that cannot contribute (default true).
    pub empty_space_skipping: Option<bool>,
    /// Per-pixel deterministic jitter of the ray start (default true).
    pub jitter: Option<bool>,
    /// Sample eight at a time with AVX2 where the CPU has it (default true). The image is the
    /// same to the bit either way; false is for checking that.
    pub simd: Option<bool>,
    /// dvr: long steps in cells whose possible opacity is at most this (0 = off, the
    /// default; docs/render.md, "Adaptive step size").
    pub adaptive_step: Option<f64>,
    /// `single` (default) or `four`: 3D view, MIP, axial and coronal slice in one 2×2 image.
    pub layout: Option<Layout>,
    /// Turntable frames (default 1).
    pub frames: Option<u32>,
    /// Render at the cheapest level and sampling rate predicted to keep the RMSE against the
    /// converged image at or below this (docs/render.md, "Rendering to a target").
    pub max_error: Option<f64>,
    /// Render at the most accurate level and sampling rate whose work (pixels × rate × level
    /// diagonal in voxels) fits this many units.
    pub budget: Option<f64>,
}

/// Image size without `size` (and, for slices, without a size from the plane).
pub const DEFAULT_SIZE: [u32; 2] = [512, 512];

impl Scene {
    /// Image width and height: `size`, else [`DEFAULT_SIZE`].
    pub fn image_size(&self) -> [u32; 2] {
        self.size.unwrap_or(DEFAULT_SIZE)
    }

    /// Brick cache cap in bytes: `cache_mb`, else 1024 MiB.
    pub fn cache_bytes(&self) -> u64 {
        self.cache_mb.unwrap_or(1024).saturating_mul(1 << 20)
    }

    /// Reads a scene from `.json` or `.toml` (by extension; other names are tried as JSON).
    /// Reads at most [`MAX_SCENE_BYTES`] (a larger file, or an endless one such as
    /// `/dev/zero`, is an error naming the limit); a UTF-8 byte-order mark is skipped.
    pub fn load(path: &Path) -> Result<Scene, RenderError> {
        // the opener: a regular file (or a stream) of at most MAX_SCENE_BYTES, UTF-8
        debug_assert_eq!(MAX_SCENE_BYTES, volbrick_opener::Kind::Scene.cap());
        let text = volbrick_opener::read_string(path, volbrick_opener::Kind::Scene)
            .map_err(|e| RenderError::Scene(e.to_string()))?;
        let text = text.as_str();
        let is_toml = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        if is_toml {
            toml::from_str(text).map_err(|e| RenderError::Scene(format!("{}: {e}", path.display())))
        } else {
            serde_json::from_str(text)
                .map_err(|e| RenderError::Scene(format!("{}: {e}", path.display())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Mode;

    /// The names the registry generates are the ones scenes (serde) and the command line
    /// (`FromStr`) read, and the help line and the error for an unknown name list them all.
    #[test]
    fn names_agree_everywhere() {
        let names: Vec<&str> = Mode::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(names.first(), Some(&Mode::default().name()));
        assert_eq!(names.last(), Some(&"slice"));
        for &m in Mode::ALL {
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<Mode>(&json).unwrap(), m);
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
        }
        let help = format!("Mode: {} [default: {}].", names.join(" | "), names[0]);
        assert_eq!(Mode::HELP, help);
        let unknown = format!("unknown mode `nope` ({})", names.join("|"));
        assert_eq!("nope".parse::<Mode>(), Err(unknown));
    }
}
