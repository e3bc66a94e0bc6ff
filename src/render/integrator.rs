//! Integrators: what happens along one ray, one enum variant per mode. The shared ray marcher
//! (`march`) places samples at fixed positions `t_k = (k + u)·Δ` from the ray origin (u the
//! pixel's jitter), so skipping empty bricks removes samples without moving the others.

use super::camera::Camera;
use super::geometry::{add, dot, length, normalize, ray_box, scale, sub, V3};
use super::tf::{correct_opacity, Tf1d, Tf2d, TfLut};
use super::volume::{trilinear, LevelView, Loc, Voxel, Voxels};

/// Result for one pixel: premultiplied linear RGBA, depth (world distance from the eye, +inf
/// when nothing was hit) and the scalar the mode measured (mip maximum, slice value; NaN else).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelOut {
    /// Premultiplied RGBA.
    pub rgba: [f32; 4],
    /// Depth.
    pub depth: f32,
    /// Measured scalar.
    pub value: f32,
}

impl PixelOut {
    /// Nothing hit.
    pub const EMPTY: PixelOut = PixelOut {
        rgba: [0.0; 4],
        depth: f32::INFINITY,
        value: f32::NAN,
    };
}

/// A directional light: unit vector *towards* the light (None = headlight) and colour.
#[derive(Debug, Clone)]
pub struct Light {
    /// Towards the light; `None` for a headlight.
    pub to_light: Option<V3>,
    /// Linear RGB.
    pub color: V3,
}

/// Blinn-Phong parameters and lights.
#[derive(Debug, Clone)]
pub struct Shading {
    /// Ambient.
    pub ka: f64,
    /// Diffuse.
    pub kd: f64,
    /// Specular.
    pub ks: f64,
    /// Exponent.
    pub shininess: f64,
    /// Lights.
    pub lights: Vec<Light>,
}

impl Shading {
    /// Shades `base` with the (unnormalised) world gradient `g`, two-sided, for a ray travelling
    /// along `view`. A zero (or non-finite) gradient returns `base` unshaded — never NaN.
    pub fn shade(&self, base: V3, g: V3, view: V3) -> V3 {
        self.for_ray(view).shade(base, g)
    }

    /// The per-ray constants of [`Shading::shade`] for a ray travelling along `view` (light and
    /// half vectors depend only on the ray direction).
    pub fn for_ray(&self, view: V3) -> RayShading<'_> {
        let v = scale(view, -1.0);
        let lights = self
            .lights
            .iter()
            .map(|l| {
                let ld = l.to_light.unwrap_or(v);
                (ld, normalize(add(ld, v)), l.color)
            })
            .collect();
        let n = self.shininess;
        RayShading {
            s: self,
            v,
            lights,
            int_shininess: (n.fract() == 0.0 && (0.0..=4096.0).contains(&n)).then_some(n as i32),
        }
    }
}

/// `x^e` for `e ≥ 0` by square-and-multiply, inline (the same multiplications in the same order
/// as `f64::powi`'s runtime routine, without the call).
#[inline(always)]
fn powi_inline(mut x: f64, mut e: i32) -> f64 {
    let mut r = 1.0;
    loop {
        if e & 1 != 0 {
            r *= x;
        }
        e /= 2;
        if e == 0 {
            break;
        }
        x *= x;
    }
    r
}

/// [`Shading`] prepared for one ray direction.
pub struct RayShading<'a> {
    s: &'a Shading,
    /// Towards the eye.
    pub(crate) v: V3,
    /// Per light: towards the light, half vector (None when degenerate), colour.
    pub(crate) lights: Vec<(V3, Option<V3>, V3)>,
    /// The exponent when it is a small whole number (repeated multiplication instead of powf).
    pub(crate) int_shininess: Option<i32>,
}

impl RayShading<'_> {
    /// The shading coefficients.
    pub(crate) fn params(&self) -> &Shading {
        self.s
    }

    /// Two-sided Blinn-Phong of `base` with world gradient `g` (zero/non-finite → `base`).
    #[inline]
    pub fn shade(&self, base: V3, g: V3) -> V3 {
        let Some(mut n) = normalize(g) else {
            return base;
        };
        let v = self.v;
        if dot(n, v) < 0.0 {
            n = scale(n, -1.0);
        }
        let sh = self.s;
        let mut c = scale(base, sh.ka);
        for &(ld, h, color) in &self.lights {
            let diff = dot(n, ld).max(0.0);
            let spec = match h {
                Some(h) if diff > 0.0 => {
                    let x = dot(n, h).max(0.0);
                    match self.int_shininess {
                        Some(e) => powi_inline(x, e),
                        None => x.powf(sh.shininess),
                    }
                }
                _ => 0.0,
            };
            for k in 0..3 {
                c[k] += color[k] * (sh.kd * diff * base[k] + sh.ks * spec);
            }
        }
        c
    }
}

/// The arbitrary slice plane: world position of image coordinate (0,0) and per-pixel steps.
#[derive(Debug, Clone)]
pub struct SlicePlane {
    /// World position at the centre of pixel (0, 0).
    pub origin: V3,
    /// World step per pixel to the right.
    pub du: V3,
    /// World step per pixel down.
    pub dv: V3,
}

/// One integrator per mode.
#[derive(Debug, Clone)]
pub enum Integrator {
    /// Emission–absorption with a 1D TF.
    Dvr {
        /// TF.
        tf: Tf1d,
        /// Optional shading.
        shading: Option<Shading>,
        /// The TF tabulated for the frame's step ([`Integrator::prepare`]).
        lut: Option<TfLut>,
    },
    /// Emission–absorption with a 2D TF.
    Tf2d {
        /// TF.
        tf: Tf2d,
        /// Optional shading.
        shading: Option<Shading>,
    },
    /// First hit of `iso` (values ≥ iso are inside).
    Iso {
        /// Isovalue.
        iso: f64,
        /// Surface colour.
        color: V3,
        /// Shading.
        shading: Shading,
    },
    /// Context + focus isosurfaces.
    ClearView {
        /// Context isovalue.
        context_iso: f64,
        /// Focus isovalue.
        focus_iso: f64,
        /// Focus point (world).
        focus_point: V3,
        /// Lens radius (world).
        lens_radius: f64,
        /// Curvature weight.
        curvature_weight: f64,
        /// Context colour.
        context_color: V3,
        /// Focus colour.
        focus_color: V3,
        /// Shading.
        shading: Shading,
    },
    /// Maximum intensity projection with a window `[lo, hi]`.
    Mip {
        /// Window.
        window: [f64; 2],
    },
    /// A slice sampled on a plane.
    Slice {
        /// The plane.
        plane: SlicePlane,
        /// Window `[lo, hi]`.
        window: [f64; 2],
        /// Nearest-voxel instead of trilinear.
        nearest: bool,
    },
}

/// Per-frame constants every ray needs.
pub struct FrameCtx<'a> {
    /// The level rendered.
    pub view: &'a LevelView,
    /// Camera.
    pub camera: &'a Camera,
    /// Clip planes (normal, offset): removed where `n·x > offset`.
    pub clips: &'a [(V3, f64)],
    /// Step along the ray (world).
    pub step: f64,
    /// Δ/Δ0 for opacity correction.
    pub ratio: f64,
    /// Early-termination threshold on transmittance.
    pub epsilon: f64,
    /// Skip non-resident bricks by jumping (true) or by sampling them as empty (false).
    pub skip: bool,
    /// Sample eight at a time ([`super::batch`]; the same values to the bit): set only when
    /// the CPU has AVX2, the level suits it and [`Integrator::batch_eligible`] holds.
    pub batch: bool,
}

/// Ray parameter interval inside the level box and all clip half-spaces.
pub(crate) fn ray_interval(ctx: &FrameCtx, o: V3, d: V3) -> (f64, f64) {
    let g = &ctx.view.geom;
    let oi = g.index(o);
    let di = g.index_dir(d);
    let hi: V3 = std::array::from_fn(|a| g.dims[a] as f64 - 0.5);
    let (mut t0, mut t1) = ray_box(oi, di, [-0.5; 3], hi);
    for &(n, off) in ctx.clips {
        let dn = dot(n, d);
        let on = dot(n, o) - off;
        if dn.abs() < 1e-300 {
            if on > 0.0 {
                return (1.0, 0.0);
            }
        } else {
            let t = -on / dn;
            if dn > 0.0 {
                t1 = t1.min(t);
            } else {
                t0 = t0.max(t);
            }
        }
    }
    if ctx.camera.projection == super::scene::Projection::Perspective {
        t0 = t0.max(0.0);
    }
    (t0, t1)
}

/// `ceil(x)` as an integer without a libm call (x clamped to ±1e18 first, far beyond any ray).
#[inline(always)]
pub(crate) fn ceil_i64(x: f64) -> i64 {
    let x = x.clamp(-1e18, 1e18);
    let i = x as i64;
    if (i as f64) < x {
        i + 1
    } else {
        i
    }
}

/// Marches over the ray's interval `(t0, t1)` ([`ray_interval`]) calling
/// `f(t, index_position, value, first, loc)` at every sample that can contribute (`first`: the ray's first sample; `loc`: where it was read, for
/// gradients); `f` returns false to stop.
///
/// Samples sit at `t_k = (k + u)·Δ`, each computed afresh as `o + d·t_k` (no accumulated
/// increments, so a sample's value does not depend on how the ray got there, nor on the brick
/// size). The brick and cell of the previous sample are kept, so a sample is only looked up when
/// it enters a new cell. A cell the occupancy grid marks as skippable (non-resident, or unable
/// to contribute) is left in one jump to the exit of the largest box of skippable cells around
/// it (Chebyshev distance grid), landing as [`LevelView::jump_landing`] says: that removes only
/// samples whose contribution is exactly zero, so the image does not change with skipping.
/// `T` is the voxel type every brick of the level holds (a brick of another type is never
/// read; see [`Integrator::li`]).
#[inline(always)]
fn march<T: Voxel, const B: usize>(
    ctx: &FrameCtx,
    o: V3,
    d: V3,
    u: f64,
    (t0, t1): (f64, f64),
    mut f: impl FnMut(f64, V3, f32, bool, &Loc) -> bool,
) {
    if t0.is_nan() || t1.is_nan() || t0 > t1 {
        return;
    }
    let view = ctx.view;
    let g = &view.geom;
    let oi = g.index(o);
    let di = g.index_dir(d);
    let inv: V3 = std::array::from_fn(|a| 1.0 / di[a]);
    let step = ctx.step;
    let inv_step = 1.0 / step;
    let k0 = ceil_i64(t0 / step - u);
    let mut k = k0;
    // the cell the cached brick data belongs to (none yet)
    let mut cur = [i64::MIN; 3];
    let mut brick = 0usize;
    let mut off = [0i64; 3];
    let mut vox: &[T] = &[];
    let (mut sy, mut sz) = (0usize, 0usize);
    // Samples are computed in batches of up to `B` (≥ 1) consecutive ones in the current cell
    // before `f` sees them in order: their positions and trilinear reads are independent, so
    // the CPU overlaps them instead of waiting on one sample's dependency chain at a time (a
    // gain when `f` is cheap; callers with a heavy `f` pass 1). A batch computed past the point
    // where `f` stops is discarded unseen.
    let mut bt = [0f64; B];
    let mut bp = [[0f64; 3]; B];
    let mut bv = [0f32; B];
    let mut bl = [Loc {
        brick: 0,
        i0: [0; 3],
        f: [0.0; 3],
    }; B];
    let mut end = false;
    while !end {
        let kb = k;
        let mut n = 0;
        while n < B {
            let t = (k as f64 + u) * step;
            if t > t1 {
                end = true;
                break;
            }
            let p = add(oi, scale(di, t));
            let (fl, fr) = view.split(p);
            let c = view.cell_of(fl);
            // element-wise (an array compare goes through memory and stalls store forwarding)
            if c[0] != cur[0] || c[1] != cur[1] || c[2] != cur[2] {
                if n > 0 {
                    break; // hand the batch over first; this sample starts the next one
                }
                let dist = view.occ_at(c);
                if dist > 0 {
                    let te = view.empty_box_exit(c, dist, oi, di, inv);
                    if te - step >= t1 {
                        end = true; // the rest of the ray (with a sample of margin) is skippable
                        break;
                    }
                    k = view.jump_landing(c, dist, oi, di, te, k, u, (step, inv_step));
                    continue;
                }
                let (bi, o3) = view.cell_brick(c);
                let Some((br, v)) = view.bricks[bi]
                    .as_ref()
                    .and_then(|b| T::slice(&b.voxels).map(|v| (b, v)))
                else {
                    // unreachable: occupancy 0 implies resident, and a level holds one type
                    k += 1;
                    continue;
                };
                cur = c;
                brick = bi;
                off = o3;
                vox = v;
                sy = br.dims[0];
                sz = br.dims[0] * br.dims[1];
            }
            let i0 = [
                (fl[0] - off[0]) as usize,
                (fl[1] - off[1]) as usize,
                (fl[2] - off[2]) as usize,
            ];
            bv[n] = trilinear(vox, i0[0] + sy * i0[1] + sz * i0[2], sy, sz, fr);
            bt[n] = t;
            bp[n] = p;
            bl[n] = Loc { brick, i0, f: fr };
            n += 1;
            k += 1;
        }
        // the batch holds samples k − n … k − 1 (consecutive: a jump only happens at n = 0)
        let k_first = k - n as i64;
        debug_assert!(n == 0 || k_first >= kb);
        for j in 0..n {
            if !f(bt[j], bp[j], bv[j], k_first + j as i64 == k0, &bl[j]) {
                return;
            }
        }
    }
}

/// Front-to-back accumulation state of one ray.
#[derive(Debug, Clone, Copy)]
pub struct Accum {
    /// Premultiplied colour so far.
    pub c: [f64; 3],
    /// Transmittance left.
    pub t: f64,
    /// Where the transmittance first fell below ½ (+inf until then).
    pub depth: f64,
}

impl Accum {
    /// Composites a sample of colour `col` and opacity `alpha` at ray parameter `t` behind what
    /// is there.
    pub fn add(&mut self, col: V3, alpha: f64, t: f64) {
        if alpha <= 0.0 {
            return;
        }
        let w = self.t * alpha;
        for k in 0..3 {
            self.c[k] += w * col[k];
        }
        self.t *= 1.0 - alpha;
        if self.depth.is_infinite() && self.t < 0.5 {
            self.depth = t;
        }
    }
    fn out(&self) -> PixelOut {
        PixelOut {
            rgba: [
                self.c[0] as f32,
                self.c[1] as f32,
                self.c[2] as f32,
                (1.0 - self.t) as f32,
            ],
            depth: self.depth as f32,
            value: f32::NAN,
        }
    }
}

impl Integrator {
    /// Whether a brick with core-neighbourhood value range `[min, max]` can change a pixel.
    pub fn brick_may_contribute(&self, min: f64, max: f64) -> bool {
        if min > max {
            return false; // all NaN: transparent under every mode
        }
        match self {
            Integrator::Dvr { tf, lut, .. } => match lut {
                Some(l) => l.any_opacity(min, max),
                None => tf.max_opacity(min, max) > 0.0,
            },
            Integrator::Tf2d { tf, .. } => tf.may_be_visible(min, max),
            Integrator::Iso { iso, .. } => max >= *iso,
            Integrator::ClearView {
                context_iso,
                focus_iso,
                ..
            } => max >= context_iso.min(*focus_iso),
            Integrator::Mip { window } => max > window[0],
            Integrator::Slice { .. } => true,
        }
    }

    /// Whether the 8-wide path can run this integrator on `view`: `dvr` with its table, `mip`,
    /// or the first-hit search of `iso` and `clearview`, over resident voxels of any type (u8,
    /// u16, i16, f32), and a ghost layer of 2 when `dvr` is shaded (the gradient stencil).
    pub fn batch_eligible(&self, view: &LevelView) -> bool {
        let resident = view.voxel_kind().is_some();
        match self {
            Integrator::Mip { .. } | Integrator::Iso { .. } | Integrator::ClearView { .. } => {
                resident
            }
            Integrator::Dvr {
                shading,
                lut: Some(_),
                ..
            } => resident && (shading.is_none() || view.ghost >= 2),
            _ => false,
        }
    }

    /// Per-frame preparation once the step is final: tabulates the dvr TF for `ratio` = Δ/Δ0.
    pub fn prepare(&mut self, ratio: f64) {
        if let Integrator::Dvr { tf, lut, .. } = self {
            *lut = Some(TfLut::new(tf, ratio));
        }
    }

    /// Radiance for pixel centre (px, py) with jitter `u` ∈ [0, 1).
    pub fn li(&self, ctx: &FrameCtx, px: f64, py: f64, u: f64) -> PixelOut {
        // every brick of a level holds the same voxel type: one monomorphised path per type
        match ctx.view.voxel_kind() {
            Some(Voxels::U8(_)) => self.li_t::<u8>(ctx, px, py, u),
            Some(Voxels::U16(_)) => self.li_t::<u16>(ctx, px, py, u),
            Some(Voxels::I16(_)) => self.li_t::<i16>(ctx, px, py, u),
            _ => self.li_t::<f32>(ctx, px, py, u),
        }
    }

    /// [`Integrator::li`] for voxel type `T`.
    fn li_t<T: Voxel>(&self, ctx: &FrameCtx, px: f64, py: f64, u: f64) -> PixelOut {
        if let Integrator::Slice {
            plane,
            window,
            nearest,
        } = self
        {
            return slice_pixel(ctx, plane, *window, *nearest, px, py);
        }
        let (o, d) = ctx.camera.ray(px, py);
        // the ray's interval, once for every march of this pixel
        let iv = ray_interval(ctx, o, d);
        let view = ctx.view;
        match self {
            #[cfg(target_arch = "x86_64")]
            Integrator::Dvr {
                shading,
                lut: Some(lut),
                ..
            } if ctx.batch && T::GATHER => {
                let mut acc = Accum {
                    c: [0.0; 3],
                    t: 1.0,
                    depth: f64::INFINITY,
                };
                let rs = shading.as_ref().map(|s| s.for_ray(d));
                // SAFETY: `ctx.batch` is set only when AVX2 is available and `view_ok` holds;
                // T::GATHER holds only for the types with batch hooks (u8, u16, i16, f32)
                unsafe { T::dvr_batch(ctx, o, d, u, iv, lut, rs.as_ref(), &mut acc) };
                acc.out()
            }
            Integrator::Dvr { tf, shading, lut } => {
                let mut acc = Accum {
                    c: [0.0; 3],
                    t: 1.0,
                    depth: f64::INFINITY,
                };
                let rs = shading.as_ref().map(|s| s.for_ray(d));
                let own;
                let lut = match lut {
                    Some(l) => l,
                    None => {
                        own = TfLut::new(tf, ctx.ratio);
                        &own
                    }
                };
                match &rs {
                    Some(s) => march::<T, 1>(ctx, o, d, u, iv, |t, p, v, _, loc| {
                        let (col, a) = lut.lookup(v);
                        if a > 0.0 {
                            let col = [col[0] as f64, col[1] as f64, col[2] as f64];
                            acc.add(s.shade(col, view.gradient_at(p, loc)), a as f64, t);
                        }
                        acc.t >= ctx.epsilon
                    }),
                    None => march::<T, 8>(ctx, o, d, u, iv, |t, _, v, _, _| {
                        let (col, a) = lut.lookup(v);
                        if a > 0.0 {
                            let col = [col[0] as f64, col[1] as f64, col[2] as f64];
                            acc.add(col, a as f64, t);
                        }
                        acc.t >= ctx.epsilon
                    }),
                }
                acc.out()
            }
            Integrator::Tf2d { tf, shading } => {
                let rs = shading.as_ref().map(|s| s.for_ray(d));
                let mut acc = Accum {
                    c: [0.0; 3],
                    t: 1.0,
                    depth: f64::INFINITY,
                };
                march::<T, 1>(ctx, o, d, u, iv, |t, p, v, _, loc| {
                    if v.is_nan() {
                        return true;
                    }
                    let g = view.gradient_at(p, loc);
                    let (col, a) = tf.eval(v as f64, length(g));
                    if a > 0.0 {
                        let a = correct_opacity(a, ctx.ratio);
                        let col = match &rs {
                            Some(s) => s.shade(col, g),
                            None => col,
                        };
                        acc.add(col, a, t);
                    }
                    acc.t >= ctx.epsilon
                });
                acc.out()
            }
            Integrator::Iso {
                iso,
                color,
                shading,
            } => match first_hit::<T>(ctx, o, d, u, iv, *iso) {
                Some((t, p)) => {
                    let c = shading.shade(*color, view.gradient(p), d);
                    PixelOut {
                        rgba: [c[0] as f32, c[1] as f32, c[2] as f32, 1.0],
                        depth: t as f32,
                        value: f32::NAN,
                    }
                }
                None => PixelOut::EMPTY,
            },
            Integrator::ClearView {
                context_iso,
                focus_iso,
                focus_point,
                lens_radius,
                curvature_weight,
                context_color,
                focus_color,
                shading,
            } => {
                let ctxh = first_hit::<T>(ctx, o, d, u, iv, *context_iso);
                let foch = first_hit::<T>(ctx, o, d, u, iv, *focus_iso);
                let shade_at = |p: V3, col: &V3| shading.shade(*col, view.gradient(p), d);
                match (ctxh, foch) {
                    (None, None) => PixelOut::EMPTY,
                    (Some((tc, pc)), f) if f.is_none_or(|(tf, _)| tf > tc) => {
                        let cc = shade_at(pc, context_color);
                        // importance of the context: distance to the focus line and curvature
                        let wc = view.geom.world(pc);
                        let q = sub(wc, *focus_point);
                        let fwd = ctx.camera.forward;
                        let dperp = length(sub(q, scale(fwd, dot(q, fwd))));
                        let x = (dperp / lens_radius.max(1e-300)).clamp(0.0, 1.0);
                        let dist_term = x * x * (3.0 - 2.0 * x);
                        let h = view.geom.min_spacing();
                        let curv = (curvature_weight * mean_curvature(view, pc).abs() * 4.0 * h)
                            .clamp(0.0, 1.0);
                        let ac = dist_term.max(curv);
                        let (fc, fa, depth) = match f {
                            Some((tf, pf)) => (
                                shade_at(pf, focus_color),
                                1.0,
                                if ac >= 0.5 { tc } else { tf },
                            ),
                            None => ([0.0; 3], 0.0, tc),
                        };
                        let col: [f32; 3] =
                            std::array::from_fn(|k| (ac * cc[k] + (1.0 - ac) * fa * fc[k]) as f32);
                        PixelOut {
                            rgba: [col[0], col[1], col[2], (ac + (1.0 - ac) * fa) as f32],
                            depth: depth as f32,
                            value: f32::NAN,
                        }
                    }
                    (_, Some((tf, pf))) => {
                        let c = shade_at(pf, focus_color);
                        PixelOut {
                            rgba: [c[0] as f32, c[1] as f32, c[2] as f32, 1.0],
                            depth: tf as f32,
                            value: f32::NAN,
                        }
                    }
                    (Some(_), None) => PixelOut::EMPTY, // unreachable by the guard above
                }
            }
            Integrator::Mip { window } => {
                let (t0, t1) = iv;
                if t0.is_nan() || t1.is_nan() || t0 > t1 {
                    return PixelOut::EMPTY;
                }
                let mut best = f32::NEG_INFINITY;
                let mut bt = f64::INFINITY;
                #[cfg(target_arch = "x86_64")]
                if ctx.batch && T::GATHER {
                    // SAFETY: `ctx.batch` is set only when AVX2 is available and `view_ok`
                    // holds; T::GATHER holds only for the types with batch hooks
                    (best, bt) = unsafe { T::mip_batch(ctx, o, d, u, iv) };
                }
                if !(ctx.batch && T::GATHER) {
                    march::<T, 8>(ctx, o, d, u, iv, |t, _, v, _, _| {
                        if v > best {
                            best = v;
                            bt = t;
                        }
                        true
                    });
                }
                let w = (window[1] - window[0]).max(f64::MIN_POSITIVE);
                let gval = if best.is_finite() {
                    ((best as f64 - window[0]) / w).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let g = gval as f32;
                PixelOut {
                    rgba: [g, g, g, 1.0],
                    depth: if gval > 0.0 { bt as f32 } else { f32::INFINITY },
                    value: if gval > 0.0 { best } else { f32::NAN },
                }
            }
            Integrator::Slice { .. } => PixelOut::EMPTY,
        }
    }
}

/// First crossing into `v ≥ iso` along the ray, refined by bisection (12 halvings) and a final
/// secant step on the bracket [t − Δ, t] (sampled afresh, so skipping cannot change it); a ray
/// whose first sample is inside hits where it enters (box face or clip plane).
fn first_hit<T: Voxel>(
    ctx: &FrameCtx,
    o: V3,
    d: V3,
    u: f64,
    iv: (f64, f64),
    iso: f64,
) -> Option<(f64, V3)> {
    let g = &ctx.view.geom;
    let oi = g.index(o);
    let di = g.index_dir(d);
    let t_enter = iv.0;
    #[cfg(target_arch = "x86_64")]
    if ctx.batch && T::GATHER {
        // the scalar marcher's first sample: k0 = ⌈t0/Δ − u⌉ of the unclipped interval
        let k0 = ceil_i64(t_enter / ctx.step - u);
        // SAFETY: `ctx.batch` is set only when AVX2 is available and `view_ok` holds;
        // T::GATHER holds only for the types with batch hooks
        let hit = unsafe { T::first_hit_batch(ctx, o, d, u, iv, iso, k0) };
        return hit.map(|(t, v, first)| {
            refine_hit(
                ctx,
                oi,
                di,
                iso,
                t,
                add(oi, scale(di, t)),
                v as f64,
                first,
                t_enter,
            )
        });
    }
    let mut hit = None;
    march::<T, 8>(ctx, o, d, u, iv, |t, p, v, first, _| {
        let v = v as f64;
        if v.is_nan() || v < iso {
            return true;
        }
        hit = Some(refine_hit(ctx, oi, di, iso, t, p, v, first, t_enter));
        false
    });
    hit
}

/// The hit of [`first_hit`] from its first sample at or above `iso` (parameter `t`, index
/// position `p`, value `v`; `first`: the ray's first sample; `t_enter`: where the ray enters the
/// box and clip half-spaces).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn refine_hit(
    ctx: &FrameCtx,
    oi: V3,
    di: V3,
    iso: f64,
    t: f64,
    p: V3,
    v: f64,
    first: bool,
    t_enter: f64,
) -> (f64, V3) {
    let view = ctx.view;
    let at = |t: f64| -> Option<f64> {
        match view.sample(add(oi, scale(di, t))) {
            Some(x) if !x.is_nan() => Some(x as f64 - iso),
            _ => None,
        }
    };
    let ta = t - ctx.step;
    match at(ta) {
        _ if first && t_enter.is_finite() => (t_enter, add(oi, scale(di, t_enter))),
        Some(fa0) if fa0 < 0.0 => {
            let (mut a, mut fa, mut b, mut fb) = (ta, fa0, t, v - iso);
            for _ in 0..12 {
                let m = 0.5 * (a + b);
                let Some(fm) = at(m) else { break };
                if fm >= 0.0 {
                    b = m;
                    fb = fm;
                } else {
                    a = m;
                    fa = fm;
                }
            }
            let ts = if fb - fa > 0.0 {
                a + (b - a) * (-fa) / (fb - fa)
            } else {
                b
            };
            (ts, add(oi, scale(di, ts)))
        }
        _ => (t, p),
    }
}

/// Mean curvature −½ ∇·(∇f/|∇f|) in world units (0 where the gradient vanishes).
fn mean_curvature(view: &LevelView, p: V3) -> f64 {
    let ti = &view.geom.to_index;
    let mut div = 0.0;
    for a in 0..3 {
        let mut hi = p;
        let mut lo = p;
        hi[a] += 1.0;
        lo[a] -= 1.0;
        let (Some(nh), Some(nl)) = (normalize(view.gradient(hi)), normalize(view.gradient(lo)))
        else {
            return 0.0;
        };
        for j in 0..3 {
            div += ti[a * 3 + j] * 0.5 * (nh[j] - nl[j]);
        }
    }
    -0.5 * div
}

fn slice_pixel(
    ctx: &FrameCtx,
    plane: &SlicePlane,
    window: [f64; 2],
    nearest: bool,
    px: f64,
    py: f64,
) -> PixelOut {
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
    let s = if nearest {
        ctx.view.sample_nearest(p)
    } else {
        ctx.view.sample(p)
    };
    match s {
        Some(v) if !v.is_nan() => {
            let ww = (window[1] - window[0]).max(f64::MIN_POSITIVE);
            let gv = ((v as f64 - window[0]) / ww).clamp(0.0, 1.0) as f32;
            PixelOut {
                rgba: [gv, gv, gv, 1.0],
                depth: f32::INFINITY,
                value: v,
            }
        }
        _ => PixelOut::EMPTY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inline integer power equals `f64::powi` to the bit.
    #[test]
    fn powi_inline_equals_powi() {
        for &x in &[0.0, 1e-300, 0.1, 0.5, 0.73, 0.999999, 1.0, 1.3] {
            for e in [0, 1, 2, 3, 5, 8, 17, 32, 100, 4096] {
                assert_eq!(powi_inline(x, e).to_bits(), x.powi(e).to_bits(), "{x}^{e}");
            }
        }
    }
}
