//! `slice`: a plane through the level sampled at pixel centres, no rays. Its plane (from the
//! scene), the bricks it needs and its pixels are all here.

use super::geometry::{add, cross, dot, normalize, scale, sub, LevelGeom, V3};
use super::integrators::{FrameCtx, PixelOut};
use super::kernel::scalar::{sample, sample_nearest};
use super::scene::{ColourValues, Lod, Scene, SliceOrientation};
use super::RenderError;

/// The slice plane: world position of image coordinate (0,0) and per-pixel steps.
#[derive(Debug, Clone)]
pub struct SlicePlane {
    /// World position at the centre of pixel (0, 0).
    pub origin: V3,
    /// World step per pixel to the right.
    pub du: V3,
    /// World step per pixel down.
    pub dv: V3,
}

/// A slice sampled on a plane.
#[derive(Debug, Clone)]
pub struct Slice {
    /// The plane.
    pub plane: SlicePlane,
    /// Window `[lo, hi]`.
    pub window: [f64; 2],
    /// Nearest-voxel instead of trilinear.
    pub nearest: bool,
    /// What the window's output is ([`super::film::window_light`]).
    pub greys: ColourValues,
    /// An RGB(A) volume: its colour is shown (the window does not apply).
    pub colour: Option<super::colour::ColourSlice>,
}

/// The level a slice samples: a fixed `lod` (clamped to the `levels` of the pyramid), else
/// level 0.
pub fn level_of(lod: Lod, levels: usize) -> usize {
    match lod {
        Lod::Level(n) => n.min(levels - 1),
        Lod::Auto => 0,
    }
}

/// The plane of `scene`'s slice through level `slice_level` (geometry `g`; `centre`: the volume
/// centre, the default point of an arbitrary plane) for an image of `size` (default: the
/// returned size, one pixel per voxel of the plane).
pub fn plane(
    scene: &Scene,
    g: &LevelGeom,
    slice_level: usize,
    centre: V3,
    size: Option<[u32; 2]>,
) -> Result<(SlicePlane, [u32; 2]), RenderError> {
    let serr = |s: String| RenderError::Scene(s);
    let n: V3 = std::array::from_fn(|a| g.dims[a] as f64);
    let ori = scene.slice.orientation.unwrap_or_default();
    Ok(match ori {
        SliceOrientation::Arbitrary => {
            let p = scene.slice.point.unwrap_or(centre);
            let nn = normalize(scene.slice.normal.unwrap_or([0.0, 0.0, 1.0]))
                .ok_or_else(|| serr("slice normal is zero".into()))?;
            let u = normalize(cross(nn, [0.0, 0.0, 1.0]))
                .or_else(|| normalize(cross([0.0, 1.0, 0.0], nn)))
                .ok_or_else(|| serr("slice normal".into()))?;
            let u = if dot(u, [1.0, 0.0, 0.0]) < 0.0 {
                scale(u, -1.0)
            } else {
                u
            };
            let v = cross(nn, u);
            let v = if dot(v, [0.0, 0.0, 1.0]) > 0.0 {
                scale(v, -1.0)
            } else {
                v
            };
            let corners = g.box_corners([-0.5; 3], std::array::from_fn(|a| n[a] - 0.5));
            let hu = corners
                .iter()
                .map(|&c| dot(sub(c, p), u).abs())
                .fold(0.0, f64::max);
            let hv = corners
                .iter()
                .map(|&c| dot(sub(c, p), v).abs())
                .fold(0.0, f64::max);
            let h = g.min_spacing();
            let dw = ((2.0 * hu / h).ceil() as u32).clamp(1, 4096);
            let dh = ((2.0 * hv / h).ceil() as u32).clamp(1, 4096);
            let [w, hgt] = size.unwrap_or([dw, dh]);
            let du = scale(u, 2.0 * hu / w as f64);
            let dv = scale(v, 2.0 * hv / hgt as f64);
            let o = add(p, add(scale(u, -hu), scale(v, -hv)));
            let o = add(o, add(scale(du, 0.5), scale(dv, 0.5)));
            (SlicePlane { origin: o, du, dv }, [dw, dh])
        }
        _ => {
            // (image-right axis, image-down axis, normal axis, flip down axis)
            let (a, b, c, flip) = match ori {
                SliceOrientation::Axial => (0, 1, 2, false),
                SliceOrientation::Coronal => (0, 2, 1, true),
                _ => (1, 2, 0, true),
            };
            let idx = scene.slice.index.unwrap_or(((n[c] - 1.0) / 2.0).floor());
            if !(0.0..=n[c] - 1.0).contains(&idx) {
                return Err(serr(format!(
                    "slice.index {idx} is outside the volume: level {slice_level} has {} \
                     voxels along the slice normal (0 to {})",
                    n[c],
                    n[c] - 1.0
                )));
            }
            let dflt = [g.dims[a].min(8192) as u32, g.dims[b].min(8192) as u32];
            let [w, hgt] = size.unwrap_or(dflt);
            // pixel centre i ↦ index (i + 0.5)·n/W − 0.5
            let mut p0 = [0.0; 3];
            p0[c] = idx;
            p0[a] = 0.5 * n[a] / w as f64 - 0.5;
            let mut pu = [0.0; 3];
            pu[a] = n[a] / w as f64;
            let mut pv = [0.0; 3];
            if flip {
                p0[b] = n[b] - 0.5 - 0.5 * n[b] / hgt as f64;
                pv[b] = -n[b] / hgt as f64;
            } else {
                p0[b] = 0.5 * n[b] / hgt as f64 - 0.5;
                pv[b] = n[b] / hgt as f64;
            }
            let o = g.world(p0);
            let du = sub(g.world(add(p0, pu)), o);
            let dv = sub(g.world(add(p0, pv)), o);
            (SlicePlane { origin: o, du, dv }, dflt)
        }
    })
}

impl Slice {
    /// Whether the lookup box with world corners `corners` lies wholly on one side of the plane.
    pub fn culls(&self, corners: &[V3; 8]) -> bool {
        let plane = &self.plane;
        let nrm = cross(plane.du, plane.dv);
        let s: Vec<f64> = corners
            .iter()
            .map(|&c| dot(sub(c, plane.origin), nrm))
            .collect();
        s.iter().all(|&x| x > 0.0) || s.iter().all(|&x| x < 0.0)
    }

    /// The pixel with centre (px, py): the windowed sample there; empty outside the level box,
    /// over a non-resident brick or at a NaN.
    pub fn pixel(&self, ctx: &FrameCtx, px: f64, py: f64) -> PixelOut {
        let plane = &self.plane;
        let w = add(
            plane.origin,
            add(scale(plane.du, px - 0.5), scale(plane.dv, py - 0.5)),
        );
        let g = &ctx.view.geom;
        let p = g.index(w);
        let eps = 1e-9;
        if (0..3).any(|a| p[a] < -0.5 - eps || p[a] > g.dims[a] as f64 - 0.5 + eps) {
            return PixelOut::EMPTY;
        }
        if let Some(c) = &self.colour {
            return c.pixel(ctx.view, p, self.nearest);
        }
        let s = if self.nearest {
            sample_nearest(ctx.view, p)
        } else {
            sample(ctx.view, p)
        };
        match s {
            Some(v) if !v.is_nan() => {
                let window = self.window;
                let ww = (window[1] - window[0]).max(f64::MIN_POSITIVE);
                let g = ((v as f64 - window[0]) / ww).clamp(0.0, 1.0);
                let gv = super::film::window_light(g, self.greys);
                PixelOut {
                    rgba: [gv, gv, gv, 1.0],
                    depth: f32::INFINITY,
                    value: v,
                }
            }
            _ => PixelOut::EMPTY,
        }
    }
}
