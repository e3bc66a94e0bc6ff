//! `slice`: a plane through the level sampled at pixel centres, no rays. Its plane (from the
//! scene), the bricks it needs and its pixels are all here.

use super::colour::{colour_light, sample_components};
use super::geometry::{add, cross, dot, normalize, scale, sub, LevelGeom, V3};
use super::integrators::FrameCtx;
use super::kernel::lanewise::{interp, nearest_centre, sample};
use super::pixel::{PixelOut, RowFn};
use super::scene::{ColourValues, Lod, Scene, SliceOrientation};
use super::volume::{LevelView, Loc};
use super::volume_info::Channels;
use super::voxel::{with_voxel_type, Voxel};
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
    /// What the window's output is ([`ColourValues::window_light`](crate::scene::ColourValues::window_light)).
    pub greys: ColourValues,
    /// An RGB(A) volume: its colour is shown (the window does not apply).
    pub colour: Option<ColourSlice>,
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

    /// Index-space position of pixel centre (px, py); `None` outside the level box.
    #[inline]
    fn position(&self, g: &LevelGeom, px: f64, py: f64) -> Option<V3> {
        let plane = &self.plane;
        let w = add(
            plane.origin,
            add(scale(plane.du, px - 0.5), scale(plane.dv, py - 0.5)),
        );
        let p = g.index(w);
        let eps = 1e-9;
        if (0..3).any(|a| p[a] < -0.5 - eps || p[a] > g.dims[a] as f64 - 0.5 + eps) {
            return None;
        }
        Some(p)
    }

    /// Where the pixel at `p` samples: `p` itself, or its nearest voxel centre.
    #[inline]
    fn sample_point(&self, p: V3) -> V3 {
        if self.nearest {
            nearest_centre(p)
        } else {
            p
        }
    }

    /// The grey pixel of sample `s` (`None`: not resident; empty also at a NaN).
    #[inline]
    fn windowed(&self, s: Option<f32>) -> PixelOut {
        match s {
            Some(v) if !v.is_nan() => {
                let window = self.window;
                let ww = (window[1] - window[0]).max(f64::MIN_POSITIVE);
                let g = ((v as f64 - window[0]) / ww).clamp(0.0, 1.0);
                let gv = self.greys.window_light(g);
                PixelOut {
                    rgba: [gv, gv, gv, 1.0],
                    depth: f32::INFINITY,
                    value: v,
                }
            }
            _ => PixelOut::EMPTY,
        }
    }

    /// The pixel with centre (px, py): the windowed sample there; empty outside the level box,
    /// over a non-resident brick or at a NaN.
    pub fn pixel(&self, ctx: &FrameCtx, px: f64, py: f64) -> PixelOut {
        let Some(p) = self.position(&ctx.view.geom, px, py) else {
            return PixelOut::EMPTY;
        };
        let q = self.sample_point(p);
        match &self.colour {
            Some(c) => c.pixel(ctx.view, q),
            None => self.windowed(sample(ctx.view, q)),
        }
    }

    /// Whether [`Slice::rows`] takes the 8-wide kernel on `view` (a grey volume).
    pub fn simd_eligible(&self, view: &LevelView) -> bool {
        self.colour.is_none() && view.voxel_kind().is_some()
    }

    /// The frame's row function: appends pixels `x0..x1` of row `y` to the vector, each
    /// [`Slice::pixel`] of its centre; eight at a time through the 8-wide kernel when the frame
    /// uses it (grey volumes, [`FrameCtx::wide`]), the same values to the bit. The voxel type is
    /// chosen here, once per frame.
    pub fn rows<'a>(&'a self, ctx: &'a FrameCtx<'a>) -> RowFn<'a> {
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = ctx.wide {
            if let Some(v) = ctx.view.voxel_kind() {
                return with_voxel_type!(v, T, _v => Box::new(move |x0, x1, y, out| {
                    self.row8::<T>(&k, ctx, x0, x1, y, out)
                }));
            }
        }
        Box::new(move |x0, x1, y, out| {
            let py = y as f64 + 0.5;
            out.extend((x0..x1).map(|x| self.pixel(ctx, x as f64 + 0.5, py)));
        })
    }

    /// [`Slice::rows`] eight pixels at a time: positions and stencils lane by lane (the scalar
    /// operations), the trilinear reads of the lanes in the first lane's brick by the 8-wide
    /// kernel, and any other lane by the scalar sample.
    #[cfg(target_arch = "x86_64")]
    fn row8<T: Voxel>(
        &self,
        k: &super::kernel::avx2::Avx2,
        ctx: &FrameCtx,
        x0: u32,
        x1: u32,
        y: u32,
        out: &mut Vec<PixelOut>,
    ) {
        let view = ctx.view;
        let py = y as f64 + 0.5;
        let mut x = x0;
        while x < x1 {
            let n = (x1 - x).min(8) as usize;
            // per lane: outside the level box (None), or its stencil (None: not resident)
            let mut loc: [Option<Option<Loc>>; 8] = [None; 8];
            for (j, l) in loc.iter_mut().enumerate().take(n) {
                *l = self
                    .position(&view.geom, (x + j as u32) as f64 + 0.5, py)
                    .map(|p| view.locate(self.sample_point(p)));
            }
            let mut vals = [None; 8];
            let first = loc.iter().flatten().flatten().next().map(|l| l.brick);
            if let Some((br, vox)) = first
                .and_then(|bi| view.bricks[bi].as_ref())
                .and_then(|br| T::slice(&br.voxels).map(|v| (br, v)))
            {
                let [dx, dy, _] = br.dims;
                let mut base = [0i32; 8];
                let mut f = [[0f32; 8]; 3];
                let mut lanes = 0u32;
                for (j, l) in loc.iter().enumerate() {
                    if let Some(Some(l)) = l {
                        if Some(l.brick) == first {
                            lanes |= 1 << j;
                            base[j] = (l.i0[0] + dx * (l.i0[1] + dy * l.i0[2])) as i32;
                            for a in 0..3 {
                                f[a][j] = l.f[a];
                            }
                        }
                    }
                }
                let (v, ok) = k.trilinear_lanes(vox, dx, dx * dy, &base, &f, lanes);
                for (j, val) in vals.iter_mut().enumerate() {
                    if (ok >> j) & 1 != 0 {
                        *val = Some(v[j]);
                    }
                }
            }
            for j in 0..n {
                out.push(match (loc[j], vals[j]) {
                    (None, _) => PixelOut::EMPTY,
                    (Some(_), Some(v)) => self.windowed(Some(v)),
                    (Some(l), None) => self.windowed(l.map(|l| interp(view, &l))),
                });
            }
            x += n as u32;
        }
    }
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
