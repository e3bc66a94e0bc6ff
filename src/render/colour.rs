//! Colour and two-component volumes: what the components mean ([`Channels`]), the scalar
//! channel every mode marches on (luminance of RGB, alpha of RGBA, component 0 otherwise), the
//! components sampled at a point, default transfer functions, and colour slices.
//!
//! The rule (docs/render.md, "Colour and two-component volumes"): 3 or 4 components of `u8`
//! or `u16` are RGB or RGBA colour; 2 components (any type) are a pair for a 2D transfer
//! function; everything else renders component 0.

use super::geometry::V3;
use super::integrators::PixelOut;
use super::tf::{ControlPoint, Tf1d, Widget};
use super::volume::LevelView;
use volbrick_source::VoxelType;

/// Rec. 709 luminance weights of R, G, B (applied to the stored values).
pub const LUMA: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// What the components of a volume are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelKind {
    /// One component, or a count and type that are not colour: component 0 is rendered.
    Scalar,
    /// Two components: component 0 is the value, component 1 the second axis of a 2D TF.
    Pair,
    /// Red, green, blue (`u8`/`u16`); the scalar channel is the luminance.
    Rgb,
    /// Red, green, blue, alpha (`u8`/`u16`); the scalar channel is the alpha.
    Rgba,
}

/// The components of a volume as the renderer reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct Channels {
    /// What they mean.
    pub kind: ChannelKind,
    /// Components per voxel (1 to 4).
    pub count: u32,
    /// The stored value of full intensity (255 for `u8`, 65535 for `u16`; 1 otherwise).
    pub full_scale: f64,
    /// Level-0 range `[min, max]` of each component (NaN excluded).
    pub ranges: Vec<[f64; 2]>,
}

impl Channels {
    /// One scalar component with range `r`.
    pub fn scalar(r: [f64; 2]) -> Channels {
        Channels {
            kind: ChannelKind::Scalar,
            count: 1,
            full_scale: 1.0,
            ranges: vec![r],
        }
    }

    /// The channels of `count` components of type `t` with per-component `ranges`.
    pub fn of(t: VoxelType, count: u32, ranges: Vec<[f64; 2]>) -> Channels {
        let int16 = matches!(t, VoxelType::U8 | VoxelType::U16);
        let kind = match count {
            2 => ChannelKind::Pair,
            3 if int16 => ChannelKind::Rgb,
            4 if int16 => ChannelKind::Rgba,
            _ => ChannelKind::Scalar,
        };
        Channels {
            kind,
            count,
            full_scale: match t {
                VoxelType::U8 => 255.0,
                VoxelType::U16 => 65535.0,
                _ => 1.0,
            },
            ranges,
        }
    }

    /// Whether the volume is RGB or RGBA colour.
    pub fn is_colour(&self) -> bool {
        matches!(self.kind, ChannelKind::Rgb | ChannelKind::Rgba)
    }

    /// Whether bricks need all components resident (colour and pairs).
    pub fn needs_components(&self) -> bool {
        self.kind != ChannelKind::Scalar
    }

    /// The scalar channel of one voxel's components `c` (all `count` of them).
    #[inline]
    pub fn scalar_of(&self, c: &[f64]) -> f64 {
        match self.kind {
            ChannelKind::Rgb => LUMA[0] * c[0] + LUMA[1] * c[1] + LUMA[2] * c[2],
            ChannelKind::Rgba => c[3],
            _ => c[0],
        }
    }

    /// A range holding the scalar channel of every voxel whose components lie in `min..max`
    /// (exact for alpha and component 0; for luminance the weighted sums of the bounds, which
    /// contain every voxel's luminance).
    pub fn scalar_bounds(&self, min: &[f64], max: &[f64]) -> [f64; 2] {
        match self.kind {
            ChannelKind::Rgb => [
                (0..3).map(|k| LUMA[k] * min[k]).sum(),
                (0..3).map(|k| LUMA[k] * max[k]).sum(),
            ],
            ChannelKind::Rgba => [min[3], max[3]],
            _ => [min[0], max[0]],
        }
    }

    /// The scalar channel's level-0 range.
    pub fn scalar_range(&self) -> [f64; 2] {
        let (mn, mx): (Vec<f64>, Vec<f64>) = self.ranges.iter().map(|r| (r[0], r[1])).unzip();
        self.scalar_bounds(&mn, &mx)
    }

    /// The default opacity TF of a colour volume (its colours are not used: the volume's own
    /// colour is): RGBA, opacity = alpha / full scale; RGB, opacity 0 up to a tenth of the
    /// luminance range and rising linearly to 0.5 at its top (0.5 throughout when the luminance is
    /// constant).
    pub fn default_tf(&self) -> Tf1d {
        let pt = |value: f64, opacity: f64| ControlPoint {
            value,
            color: [1.0; 3],
            opacity,
        };
        let points = match self.kind {
            ChannelKind::Rgba => vec![pt(0.0, 0.0), pt(self.full_scale, 1.0)],
            _ => {
                let [lo, hi] = self.scalar_range();
                if hi > lo {
                    vec![pt(lo + 0.1 * (hi - lo), 0.0), pt(hi, 0.5)]
                } else {
                    vec![pt(lo, 0.5)] // one luminance: opacity 0.5 everywhere
                }
            }
        };
        Tf1d::new(points).unwrap_or_else(|_| Tf1d::new(vec![pt(0.0, 0.0)]).expect("one point"))
    }

    /// The default 2D TF of a pair: one rectangle over the upper halves of both components'
    /// ranges.
    pub fn default_pair_widgets(&self) -> Vec<Widget> {
        let half = |k: usize| {
            let [lo, hi] = self.ranges.get(k).copied().unwrap_or([0.0, 1.0]);
            [0.5 * (lo + hi), hi]
        };
        vec![Widget::Rectangle {
            value: half(0),
            gradient: half(1),
            color: [1.0, 0.9, 0.8],
            opacity: 0.3,
        }]
    }
}

/// The components at continuous index `p` (trilinear, clamped to the volume like the scalar
/// sampler; `n` components, the rest 0). `None` when the brick is not resident or holds no
/// components; NaN components where a voxel of non-zero weight is NaN.
#[inline]
pub fn sample_components(view: &LevelView, p: V3, n: usize) -> Option<[f64; 4]> {
    let loc = view.locate(p)?;
    let br = view.bricks[loc.brick].as_ref()?;
    let comps = br.comps.as_ref()?;
    let [dx, dy, _] = br.dims;
    let (sy, sz) = (dx, dx * dy);
    let base = loc.i0[0] + dx * (loc.i0[1] + dy * loc.i0[2]);
    let f = loc.f.map(f64::from);
    let mut out = [0.0f64; 4];
    for (k, o) in out.iter_mut().enumerate().take(n.min(4)) {
        let at = |i: usize| comps.get(i * n + k).copied().unwrap_or(f32::NAN) as f64;
        let mut acc = 0.0;
        for corner in 0..8usize {
            let (ox, oy, oz) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
            let w = (if ox == 1 { f[0] } else { 1.0 - f[0] })
                * (if oy == 1 { f[1] } else { 1.0 - f[1] })
                * (if oz == 1 { f[2] } else { 1.0 - f[2] });
            if w != 0.0 {
                acc += w * at(base + ox + oy * sy + oz * sz);
            }
        }
        *o = acc;
    }
    Some(out)
}

/// The linear RGB of stored colour components `c` (first three): divided by `full_scale`,
/// clamped to [0, 1], and decoded from sRGB when `display` (volume colours are display values
/// by default, as images are stored).
#[inline]
pub fn colour_light(c: &[f64; 4], full_scale: f64, display: bool) -> [f64; 3] {
    std::array::from_fn(|k| {
        let v = (c[k] / full_scale).clamp(0.0, 1.0);
        if v.is_nan() {
            0.0
        } else if display {
            crate::srgb::decode(v)
        } else {
            v
        }
    })
}

/// How a colour volume's slice shows: its colour, opaque (alpha is not applied).
#[derive(Debug, Clone)]
pub struct ColourSlice {
    /// The volume's channels.
    pub channels: Channels,
    /// Volume colours are sRGB display values.
    pub display: bool,
}

impl ColourSlice {
    /// The pixel sampled at continuous index `q`.
    pub fn pixel(&self, view: &LevelView, q: V3) -> PixelOut {
        match sample_components(view, q, self.channels.count as usize) {
            Some(c) if c[..3].iter().all(|v| !v.is_nan()) => {
                let l = colour_light(&c, self.channels.full_scale, self.display);
                PixelOut {
                    rgba: [l[0] as f32, l[1] as f32, l[2] as f32, 1.0],
                    depth: f32::INFINITY,
                    value: self.channels.scalar_of(&c[..self.channels.count as usize]) as f32,
                }
            }
            _ => PixelOut::EMPTY,
        }
    }
}
