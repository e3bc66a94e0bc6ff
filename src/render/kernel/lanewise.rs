//! The scalar sample kernel: the trilinear stencil and central differences lane by lane (the
//! arithmetic of [`super::lane_math`] on one lane), and
//! the point queries (one sample or gradient at a position) that hit refinement, curvature,
//! iso shading and slices use.

use super::lane_math::{half_diff, lerp3, locate, ray_t};
use super::{Batch, BrickView, Kernel, Ray};
use crate::geometry::{mat_vec, V3};
use crate::volume::{LevelView, Loc};
use crate::voxel::{with_voxel_type, Voxel};

/// The scalar kernel over one level view.
#[derive(Clone, Copy)]
pub struct Lanewise<'v> {
    view: &'v LevelView,
}

impl<'v> Lanewise<'v> {
    /// The scalar kernel for `view` (runs anywhere).
    pub fn new(view: &'v LevelView) -> Lanewise<'v> {
        Lanewise { view }
    }
}

/// Per lane: stencil base index and trilinear fractions; bits of the lanes read.
#[derive(Clone, Copy)]
pub struct Stencil {
    idx: [usize; 8],
    f: [[f32; 3]; 8],
    mask: u32,
}

impl<T: Voxel> Kernel<T> for Lanewise<'_> {
    type Stencil = Stencil;
    type Lanes = f64;

    #[inline(always)]
    fn view(&self) -> &LevelView {
        self.view
    }

    #[inline(always)]
    fn batch(&self) -> Batch<Stencil> {
        Batch {
            k: 0,
            n: 0,
            keep: 0,
            t: [0.0; 8],
            v: [0.0; 8],
            st: Stencil {
                idx: [0; 8],
                f: [[0.0; 3]; 8],
                mask: 0,
            },
        }
    }

    #[inline(always)]
    fn sample(&self, r: &Ray, k: i64, c: &BrickView<T>, sure: i64, b: &mut Batch<Stencil>) {
        let view = self.view;
        let mut tok = 0u32;
        let mut q = [[0i64; 3]; 8];
        for j in 0..8 {
            let t = ray_t(k as f64, j as f64, r.u, r.step);
            b.t[j] = t;
            tok |= ((t <= r.t1) as u32) << j;
            for a in 0..3 {
                (q[j][a], b.st.f[j][a]) = locate(r.oi[a], r.di[a], t, view.nm1[a]);
            }
        }
        let brick_of = |x: i64| match view.shift {
            Some(s) => x >> s,
            None => x / view.b,
        };
        let n = if sure >= 8 && tok == 0xff {
            8
        } else {
            // lanes past `sure` are tested for the brick one by one
            let mut ok = 0u32;
            for j in 0..8 {
                let same =
                    (j as i64) < sure.clamp(0, 8) || (0..3).all(|a| brick_of(q[j][a]) == c.g[a]);
                ok |= (same as u32) << j;
            }
            (!(tok & ok)).trailing_zeros().min(8) as usize
        };
        let top = c.vox.len() as i64 - c.sy as i64 - c.sz as i64 - 1;
        let [cx, cy, _] = view.cdims;
        let mut mask = 0u32;
        let mut keep = 0u32;
        for j in 0..8 {
            b.v[j] = 0.0;
            if j >= n {
                continue;
            }
            let l: [i64; 3] = std::array::from_fn(|a| q[j][a] - c.off[a]);
            let idx = l[0] + c.sy as i64 * l[1] + c.sz as i64 * l[2];
            // the stencil within the brick's voxels (impossible to fail for a lane in it)
            if !(idx > 1 && idx < top) {
                continue;
            }
            mask |= 1 << j;
            b.st.idx[j] = idx as usize;
            let v = trilinear(c.vox, idx as usize, c.sy, c.sz, b.st.f[j]);
            b.v[j] = v;
            let cl = view.cell_of(q[j]);
            let occ = view.occ[cl[0] as usize + cx * (cl[1] as usize + cy * cl[2] as usize)];
            // a NaN sample contributes nothing in any mode (the NaN rule), as if skipped
            keep |= ((occ == 0 && (T::FINITE || !v.is_nan())) as u32) << j;
        }
        b.k = k;
        b.n = n;
        b.keep = keep;
        b.st.mask = mask;
    }

    #[inline(always)]
    fn gradients(
        &self,
        r: &Ray,
        c: &BrickView<T>,
        b: &Batch<Stencil>,
        lanes: u32,
    ) -> [[f64; 8]; 3] {
        if self.view.ghost < 2 {
            return lookup_gradients(self.view, r, b, lanes);
        }
        // the ±1 stencils stay in the brick (always so with a ghost layer of 2)
        let top = c.vox.len() as i64 - 2 * c.sz as i64 - c.sy as i64 - 1;
        let mut out = [[0f64; 8]; 3];
        for j in 0..b.n {
            let idx = b.st.idx[j];
            if (b.st.mask & lanes) >> j & 1 == 0
                || !(idx as i64 > c.sz as i64 + 1 && (idx as i64) < top)
            {
                continue;
            }
            let g = central_diff(c.vox, idx, c.sy, c.sz, b.st.f[j]);
            for a in 0..3 {
                out[a][j] = g[a];
            }
        }
        out
    }
}

/// Index-space gradients of the lanes in `lanes` with every stencil point looked up on its
/// own (ghost < 2: the ±1 stencil may leave the brick), at the samples' unclamped positions.
#[inline(never)]
pub(crate) fn lookup_gradients<S>(
    view: &LevelView,
    r: &Ray,
    b: &Batch<S>,
    lanes: u32,
) -> [[f64; 8]; 3] {
    let mut out = [[0f64; 8]; 3];
    for j in 0..b.n {
        if (lanes >> j) & 1 != 0 {
            let g = gradient_lookup_index(view, r.at(b.t[j]));
            for a in 0..3 {
                out[a][j] = g[a];
            }
        }
    }
    out
}

/// Trilinear interpolation at a located position (NaN when its brick is not resident).
#[inline(always)]
pub fn interp(view: &LevelView, loc: &Loc) -> f32 {
    let Some(br) = view.bricks[loc.brick].as_ref() else {
        return f32::NAN;
    };
    let [dx, dy, _] = br.dims;
    let base = loc.i0[0] + dx * (loc.i0[1] + dy * loc.i0[2]);
    with_voxel_type!(&br.voxels, T, v => trilinear::<T>(v, base, dx, dx * dy, loc.f))
}

/// Trilinear sample at continuous index `p` (voxel centres at integers; clamped to the volume
/// like the ghost layer). `None` when the brick is not resident (skipped as empty).
/// NaN when any voxel with non-zero weight is NaN.
#[inline]
pub fn sample(view: &LevelView, p: V3) -> Option<f32> {
    let loc = view.locate(p)?;
    Some(interp(view, &loc))
}

/// The voxel centre nearest continuous index `p` (ties round half up), where nearest-voxel
/// sampling reads.
#[inline]
pub fn nearest_centre(p: V3) -> V3 {
    std::array::from_fn(|a| (p[a] + 0.5).floor())
}

/// World-space gradient by central differences of one voxel in index space (clamped at the
/// volume border like the ghost layer). With ghost ≥ 2 the whole stencil is read from the
/// brick holding `p`; otherwise neighbours are looked up, and missing ones give a zero
/// component. NaN samples give a zero component.
pub fn gradient(view: &LevelView, p: V3) -> V3 {
    if view.ghost >= 2 {
        if let Some(loc) = view.locate(p) {
            if let Some(br) = view.bricks[loc.brick].as_ref() {
                let [dx, dy, _] = br.dims;
                let base = loc.i0[0] + dx * (loc.i0[1] + dy * loc.i0[2]);
                let gi = with_voxel_type!(&br.voxels, T, v =>
                    central_diff::<T>(v, base, dx, dx * dy, loc.f));
                return mat_vec(&view.geom.grad_to_world, gi);
            }
        }
    }
    mat_vec(&view.geom.grad_to_world, gradient_lookup_index(view, p))
}

/// Index-space gradient with every stencil point looked up on its own (ghost < 2 or `p` not
/// resident); a missing or non-finite difference gives a zero component.
pub fn gradient_lookup_index(view: &LevelView, p: V3) -> V3 {
    let mut gi = [0.0f64; 3];
    for (a, g) in gi.iter_mut().enumerate() {
        let mut hi = p;
        let mut lo = p;
        hi[a] += 1.0;
        lo[a] -= 1.0;
        let (Some(fh), Some(fl)) = (sample(view, hi), sample(view, lo)) else {
            continue;
        };
        *g = half_diff(fh as f64, fl as f64, true);
    }
    gi
}

/// Index-space central differences (±1 voxel) of the trilinear field at the stencil `base`, one
/// voxel of ghost needed on each side; a non-finite difference gives a zero component.
#[inline]
pub fn central_diff<T: Voxel>(v: &[T], base: usize, sy: usize, sz: usize, f: [f32; 3]) -> V3 {
    let st = [1, sy, sz];
    let mut gi = [0.0f64; 3];
    for (a, g) in gi.iter_mut().enumerate() {
        let hi = trilinear(v, base + st[a], sy, sz, f);
        let lo = trilinear(v, base - st[a], sy, sz, f);
        *g = half_diff(hi as f64, lo as f64, true);
    }
    gi
}

/// Trilinear interpolation of the 2×2×2 stencil whose lower corner is `v[base]` (`sy`, `sz`:
/// row and plane strides; fractions `f`). A corner with weight exactly 0 is not read into the
/// result, so a NaN there cannot leak in (the NaN rule; integer types skip the test, which
/// gives the same value for finite corners).
#[inline(always)]
pub fn trilinear<T: Voxel>(v: &[T], base: usize, sy: usize, sz: usize, f: [f32; 3]) -> f32 {
    let s = &v[base..base + sz + sy + 2];
    let c = [
        s[0],
        s[1],
        s[sy],
        s[sy + 1],
        s[sz],
        s[sz + 1],
        s[sz + sy],
        s[sz + sy + 1],
    ]
    .map(|x| x.to_f32());
    if T::FINITE {
        lerp3::<f32, false>(c, f)
    } else {
        lerp3::<f32, true>(c, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Trilinear: the unchecked lerps of integer voxels equal the checked ones of the same
    /// values as f32, to the bit.
    #[test]
    fn trilinear_integer_path_equals_scalar_formula() {
        let v: Vec<u8> = (0..27u32).map(|i| (i * 37 % 256) as u8).collect();
        let f32v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        for f in [
            [0.0, 0.0, 0.0],
            [0.25, 0.5, 0.75],
            [0.999, 0.001, 0.5],
            [0.1, 0.0, 0.9],
        ] {
            let a = trilinear(&v, 0, 3, 9, f);
            let b = trilinear(&f32v, 0, 3, 9, f);
            assert_eq!(a.to_bits(), b.to_bits(), "{f:?}");
        }
    }
}
