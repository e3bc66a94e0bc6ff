//! The sampling arithmetic, written once for both kernels over [`Lanes`] (f64 position
//! lanes) and [`Lanes32`] (f32 value lanes): ray parameters, clamped positions with their
//! integer part and fraction, the seven lerps of the trilinear stencil and the halved central
//! difference. The scalar kernel ([`super::lanewise`]) runs it on one lane (`f64`, `f32`), the
//! 8-wide kernel ([`super::avx2`]) on AVX2 vectors (`F64x4`, `F32x8`); what differs between
//! them is only how voxels are read (slices or gathers) and which lanes are masked. Each
//! operation is the same IEEE operation per lane in both (x86 rules for `max`/`min`, no fused
//! multiply-adds), so the values are the same to the bit.
use crate::lanes::{Lanes, Lanes32};

/// The ray parameter of sample `k + j`: `((k + j) + u)·step` (`k + j` is exact in f64).
#[inline(always)]
pub fn ray_t<L: Lanes>(k: f64, j: L, u: f64, step: f64) -> L {
    L::splat(k).add(j).add(L::splat(u)).mul(L::splat(step))
}

/// The index-space coordinate `o + d·t` clamped to the voxel centres `[0, hi]`: its integer
/// part (the stencil's lower corner) and its fraction (the trilinear weight).
#[inline(always)]
pub fn locate<L: Lanes>(o: f64, d: f64, t: L, hi: f64) -> (L::Int, L::F32) {
    let p = L::splat(o)
        .add(L::splat(d).mul(t))
        .max(L::splat(0.0))
        .min(L::splat(hi));
    let q = p.trunc();
    (q, p.sub(L::from_int(q)).to_f32())
}

/// `l·g + h·t` with `g` = 1 − t; with `CHECK` (float voxels) a lane with t = 0 gives `l`
/// itself, so a NaN or ±Inf `h` of weight 0 stays out (the NaN rule).
#[inline(always)]
pub fn lerp<L: Lanes32, const CHECK: bool>(l: L, h: L, g: L, t: L) -> L {
    let r = l.mul(g).add(h.mul(t));
    if CHECK {
        L::where_zero(t, l, r)
    } else {
        r
    }
}

/// The seven lerps of a trilinear stencil: `c` holds the low and high corner in x of the rows
/// (y, z) = (0, 0), (1, 0), (0, 1), (1, 1); x first, then y, then z.
#[inline(always)]
pub fn lerp3<L: Lanes32, const CHECK: bool>(c: [L; 8], f: [L; 3]) -> L {
    let one = L::splat(1.0);
    let gx = one.sub(f[0]);
    let c00 = lerp::<L, CHECK>(c[0], c[1], gx, f[0]);
    let c10 = lerp::<L, CHECK>(c[2], c[3], gx, f[0]);
    let c01 = lerp::<L, CHECK>(c[4], c[5], gx, f[0]);
    let c11 = lerp::<L, CHECK>(c[6], c[7], gx, f[0]);
    let gy = one.sub(f[1]);
    let c0 = lerp::<L, CHECK>(c00, c10, gy, f[1]);
    let c1 = lerp::<L, CHECK>(c01, c11, gy, f[1]);
    lerp::<L, CHECK>(c0, c1, one.sub(f[2]), f[2])
}

/// One component of an index-space central difference: `(hi − lo)·0.5` in f64, with `check`
/// (values that may be NaN or ±Inf) 0 where that is not finite.
#[inline(always)]
pub fn half_diff<L: Lanes>(hi: L, lo: L, check: bool) -> L {
    let d = hi.sub(lo).mul(L::splat(0.5));
    if check {
        d.finite_or_zero()
    } else {
        d
    }
}
