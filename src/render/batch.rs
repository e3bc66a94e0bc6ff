//! Eight consecutive samples of one ray at a time for `dvr`, `mip` and the first-hit search of
//! `iso` and `clearview` (x86_64 with AVX2, detected at run time): the sample positions, the
//! brick and occupancy tests, the trilinear reads (by gathers), the 1D TF table position, and
//! for shaded `dvr` frames the central differences and Blinn-Phong. The hit refinement of `iso`
//! and `clearview` (bisection and secant, a few samples per ray) stays scalar.
//!
//! Every lane performs the IEEE operations of the scalar path ([`super::integrator`]'s marcher,
//! [`super::volume::trilinear`], [`TfLut::lookup`], [`RayShading::shade`]) in the same order,
//! without fused multiply-adds, and the samples are composited one by one in ray order, so the
//! images are the same to the bit; tests render many scenes both ways. A batch ends before the
//! first sample that leaves the current brick or lies past the ray's end; a sample in a cell
//! the occupancy grid skips gets opacity 0, which changes nothing (the scalar marcher never
//! takes it), and a batch wholly in skipped cells hands over to the scalar marcher's jump. The
//! common case (eight samples in the brick) is decided by a predicted branch, so the next
//! batch's reads do not wait for this one's.

use super::geometry::{add, mat_vec, ray_box, scale, V3};
use super::integrator::{ceil_i64, Accum, FrameCtx, RayShading};
use super::tf::TfLut;
use super::volume::{LevelView, Voxel};
use std::arch::x86_64::*;

/// Whether this CPU runs the 8-wide path.
pub fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

/// Whether the 8-wide path can sample `view`: power-of-two bricks and cells, a ghost layer,
/// and every index within `i32`.
pub fn view_ok(view: &LevelView) -> bool {
    view.shift.is_some()
        && view.cell_shift.is_some()
        && view.ghost >= 1
        && view.geom.dims.iter().all(|&n| n < (1 << 30))
        && view.occ.len() < (1 << 30)
        && view
            .bricks
            .iter()
            .flatten()
            .all(|b| b.voxels.bytes() < (1 << 30))
}

/// How a voxel type's x-neighbour pair is cut from a gathered dword.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum PairKind {
    /// Bytes: the dword at `idx − 2` holds `v[idx]`, `v[idx + 1]` in its upper half.
    U8,
    /// Unsigned 16-bit: the dword at `idx` is the pair.
    U16,
    /// Signed 16-bit: the dword at `idx` is the pair (sign-extended).
    I16,
    /// f32: two gathers, at `idx` and `idx + 1`; NaN and ±Inf follow the scalar rules (a lerp
    /// weight of exactly 0 does not read its corner; NaN samples do not contribute).
    F32,
}

/// A voxel type whose x-neighbour pairs the 8-wide path can gather.
pub trait Gather: Voxel {
    /// How a pair is cut.
    const KIND: PairKind;
}

impl Gather for u8 {
    const KIND: PairKind = PairKind::U8;
}
impl Gather for u16 {
    const KIND: PairKind = PairKind::U16;
}
impl Gather for i16 {
    const KIND: PairKind = PairKind::I16;
}
impl Gather for f32 {
    const KIND: PairKind = PairKind::F32;
}

/// For each lane of `mask` (all bits set), `v[idx]` and `v[idx + 1]` as f32; other lanes give 0
/// and read nothing.
///
/// # Safety
/// AVX2; every masked lane has `2 ≤ idx` and `idx + 1 < v.len()`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pair<T: Gather>(v: &[T], idx: __m256i, mask: __m256i) -> (__m256, __m256) {
    let z = _mm256_setzero_si256();
    let (lo, hi) = match T::KIND {
        PairKind::F32 => {
            let base = v.as_ptr() as *const f32;
            let m = _mm256_castsi256_ps(mask);
            let zf = _mm256_setzero_ps();
            return (
                _mm256_mask_i32gather_ps::<4>(zf, base, idx, m),
                _mm256_mask_i32gather_ps::<4>(
                    zf,
                    base,
                    _mm256_add_epi32(idx, _mm256_set1_epi32(1)),
                    m,
                ),
            );
        }
        PairKind::U8 => {
            let base = (v.as_ptr() as *const u8).wrapping_sub(2) as *const i32;
            let x = _mm256_mask_i32gather_epi32::<1>(z, base, idx, mask);
            (
                _mm256_and_si256(_mm256_srli_epi32::<16>(x), _mm256_set1_epi32(0xff)),
                _mm256_srli_epi32::<24>(x),
            )
        }
        PairKind::U16 => {
            let x = _mm256_mask_i32gather_epi32::<2>(z, v.as_ptr() as *const i32, idx, mask);
            (
                _mm256_and_si256(x, _mm256_set1_epi32(0xffff)),
                _mm256_srli_epi32::<16>(x),
            )
        }
        PairKind::I16 => {
            let x = _mm256_mask_i32gather_epi32::<2>(z, v.as_ptr() as *const i32, idx, mask);
            (
                _mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(x)),
                _mm256_srai_epi32::<16>(x),
            )
        }
    };
    (_mm256_cvtepi32_ps(lo), _mm256_cvtepi32_ps(hi))
}

/// `l·(1 − t) + h·t` with `g` = 1 − t (the scalar lerp's operations); with `CHECK` (f32
/// voxels) a lane with t = 0 gives `l` itself, so a NaN or ±Inf `h` of weight 0 stays out, as
/// in the scalar lerp.
///
/// # Safety
/// AVX2 must be available (only reached from [`march8`] and its callers, which require it).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lerp<const CHECK: bool>(l: __m256, h: __m256, g: __m256, t: __m256) -> __m256 {
    let r = _mm256_add_ps(_mm256_mul_ps(l, g), _mm256_mul_ps(h, t));
    if CHECK {
        _mm256_blendv_ps(r, l, _mm256_cmp_ps::<_CMP_EQ_OQ>(t, _mm256_setzero_ps()))
    } else {
        r
    }
}

/// The brick the current batch reads.
struct Cur<'a, T> {
    vox: &'a [T],
    /// Row and plane strides.
    sy: i32,
    sz: i32,
    /// Local index of voxel i is i − off.
    off: [i32; 3],
    /// Brick grid coordinates.
    g: [i32; 3],
}

/// One ray in index space.
struct Ray {
    oi: V3,
    di: V3,
    u: f64,
    step: f64,
    t1: f64,
}

/// Eight samples: parameters, values, and (for gradients) stencil indices and fractions.
struct Batch {
    /// Index of lane 0's sample (t = (k + u)·Δ).
    k: i64,
    t: [f64; 8],
    v: [f32; 8],
    idx: __m256i,
    fx: __m256,
    fy: __m256,
    fz: __m256,
    mask: __m256i,
}

/// Trilinear interpolation of each lane's stencil at `idx` (the lane order of operations of
/// [`super::volume::trilinear`]).
///
/// # Safety
/// AVX2 must be available, and every masked lane's stencil lies inside the brick slice it
/// reads (what [`sample8`] establishes before any gather).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn trilinear8<T: Gather>(
    c: &Cur<T>,
    idx: __m256i,
    mask: __m256i,
    fx: __m256,
    fy: __m256,
    fz: __m256,
) -> __m256 {
    let sy = _mm256_set1_epi32(c.sy);
    let sz = _mm256_set1_epi32(c.sz);
    let (l00, h00) = pair(c.vox, idx, mask);
    let (l10, h10) = pair(c.vox, _mm256_add_epi32(idx, sy), mask);
    let (l01, h01) = pair(c.vox, _mm256_add_epi32(idx, sz), mask);
    let (l11, h11) = pair(c.vox, _mm256_add_epi32(idx, _mm256_add_epi32(sy, sz)), mask);
    let c = [l00, h00, l10, h10, l01, h01, l11, h11];
    if T::KIND == PairKind::F32 {
        lerp3::<true>(c, fx, fy, fz)
    } else {
        lerp3::<false>(c, fx, fy, fz)
    }
}

/// The seven lerps of a trilinear stencil (corners low/high in x for the four (y, z) rows, in the
/// order [`trilinear8`] gathers them): x, then y, then z, as the scalar code.
///
/// # Safety
/// AVX2 must be available (only reached from [`march8`] and its callers, which require it).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lerp3<const CHECK: bool>(c: [__m256; 8], fx: __m256, fy: __m256, fz: __m256) -> __m256 {
    let one = _mm256_set1_ps(1.0);
    let gx = _mm256_sub_ps(one, fx);
    let c00 = lerp::<CHECK>(c[0], c[1], gx, fx);
    let c10 = lerp::<CHECK>(c[2], c[3], gx, fx);
    let c01 = lerp::<CHECK>(c[4], c[5], gx, fx);
    let c11 = lerp::<CHECK>(c[6], c[7], gx, fx);
    let gy = _mm256_sub_ps(one, fy);
    let c0 = lerp::<CHECK>(c00, c10, gy, fy);
    let c1 = lerp::<CHECK>(c01, c11, gy, fy);
    lerp::<CHECK>(c0, c1, _mm256_sub_ps(one, fz), fz)
}

/// Samples `k … k + 7` of `r` while they lie before the ray's end and in brick `c` (the first
/// `sure` of them are known to be in it); returns how many leading samples qualified (into
/// `b`), and as bits the lanes whose cell the occupancy grid samples and (f32) whose value is
/// not NaN (the others must not contribute: the scalar marcher never takes them, or gets no
/// contribution from them).
///
/// The common case (all eight qualify) is decided by a predicted branch, so the next batch
/// does not wait for this one's gathers.
///
/// # Safety
/// AVX2 must be available and `view_ok(ctx.view)` must hold (as for [`march8`]); every brick of
/// the level holds `T`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn sample8<T: Gather>(
    view: &LevelView,
    r: &Ray,
    k: i64,
    c: &Cur<T>,
    sure: i64,
    b: &mut Batch,
) -> (usize, u32) {
    let kk = _mm256_set1_pd(k as f64);
    let uu = _mm256_set1_pd(r.u);
    let st = _mm256_set1_pd(r.step);
    // (k + j as f64 + u)·Δ: k + j is exact in f64, as in the scalar marcher
    let t_lo = _mm256_mul_pd(
        _mm256_add_pd(_mm256_add_pd(kk, _mm256_set_pd(3.0, 2.0, 1.0, 0.0)), uu),
        st,
    );
    let t_hi = _mm256_mul_pd(
        _mm256_add_pd(_mm256_add_pd(kk, _mm256_set_pd(7.0, 6.0, 5.0, 4.0)), uu),
        st,
    );
    _mm256_storeu_pd(b.t.as_mut_ptr(), t_lo);
    _mm256_storeu_pd(b.t.as_mut_ptr().add(4), t_hi);
    let t1 = _mm256_set1_pd(r.t1);
    let tok = (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(t_lo, t1))
        | (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(t_hi, t1)) << 4)) as u32;
    let zero = _mm256_setzero_pd();
    let mut q = [_mm256_setzero_si256(); 3];
    let mut f = [_mm256_setzero_ps(); 3];
    for a in 0..3 {
        let o = _mm256_set1_pd(r.oi[a]);
        let d = _mm256_set1_pd(r.di[a]);
        let hi = _mm256_set1_pd(view.nm1[a]);
        // p = oi + di·t, clamped to the voxel centres; trunc = floor for p ≥ 0
        let p_lo = _mm256_min_pd(
            _mm256_max_pd(_mm256_add_pd(o, _mm256_mul_pd(d, t_lo)), zero),
            hi,
        );
        let p_hi = _mm256_min_pd(
            _mm256_max_pd(_mm256_add_pd(o, _mm256_mul_pd(d, t_hi)), zero),
            hi,
        );
        let q_lo = _mm256_cvttpd_epi32(p_lo);
        let q_hi = _mm256_cvttpd_epi32(p_hi);
        let f_lo = _mm256_cvtpd_ps(_mm256_sub_pd(p_lo, _mm256_cvtepi32_pd(q_lo)));
        let f_hi = _mm256_cvtpd_ps(_mm256_sub_pd(p_hi, _mm256_cvtepi32_pd(q_hi)));
        q[a] = _mm256_set_m128i(q_hi, q_lo);
        f[a] = _mm256_set_m128(f_hi, f_lo);
    }
    let local: [__m256i; 3] =
        std::array::from_fn(|a| _mm256_sub_epi32(q[a], _mm256_set1_epi32(c.off[a])));
    let idx = _mm256_add_epi32(
        local[0],
        _mm256_add_epi32(
            _mm256_mullo_epi32(_mm256_set1_epi32(c.sy), local[1]),
            _mm256_mullo_epi32(_mm256_set1_epi32(c.sz), local[2]),
        ),
    );
    let n = if sure >= 8 && tok == 0xff {
        8
    } else {
        // lanes past `sure` are tested for the brick one by one
        let bs = _mm_cvtsi32_si128(view.shift.unwrap_or(0) as i32);
        let mut same = _mm256_cmpgt_epi32(
            _mm256_set1_epi32(sure.clamp(0, 8) as i32),
            _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0),
        );
        let mut inb = _mm256_set1_epi32(-1);
        for a in 0..3 {
            let g = _mm256_srl_epi32(q[a], bs);
            inb = _mm256_and_si256(inb, _mm256_cmpeq_epi32(g, _mm256_set1_epi32(c.g[a])));
        }
        same = _mm256_or_si256(same, inb);
        let ok = tok & _mm256_movemask_ps(_mm256_castsi256_ps(same)) as u32;
        (!ok).trailing_zeros().min(8) as usize
    };
    // the stencil within the brick's voxels (2 ≤ idx, idx + sy + sz + 1 < len) for the lanes
    // read; a lane failing it (impossible for a lane in the brick) reads nothing
    let top = c.vox.len() as i32 - c.sy - c.sz - 1;
    let inside = _mm256_and_si256(
        _mm256_cmpgt_epi32(idx, _mm256_set1_epi32(1)),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(top), idx),
    );
    let lanes = _mm256_cmpgt_epi32(
        _mm256_set1_epi32(n as i32),
        _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0),
    );
    let mask = _mm256_and_si256(lanes, inside);
    // occupancy of every lane's cell; positions are clamped into the level, so each read is
    // in bounds (the grid carries 3 bytes of padding for the last cell's dword)
    let cs = _mm_cvtsi32_si128(view.cell_shift.unwrap_or(0) as i32);
    let cell: [__m256i; 3] = std::array::from_fn(|a| _mm256_srl_epi32(q[a], cs));
    let [cx, cy, _] = view.cdims;
    let ci = _mm256_add_epi32(
        cell[0],
        _mm256_mullo_epi32(
            _mm256_set1_epi32(cx as i32),
            _mm256_add_epi32(
                cell[1],
                _mm256_mullo_epi32(_mm256_set1_epi32(cy as i32), cell[2]),
            ),
        ),
    );
    let occ = _mm256_i32gather_epi32::<1>(view.occ.as_ptr() as *const i32, ci);
    let keep = _mm256_cmpeq_epi32(
        _mm256_and_si256(occ, _mm256_set1_epi32(0xff)),
        _mm256_setzero_si256(),
    );
    let mut keep = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_and_si256(keep, mask))) as u32;
    let v = trilinear8(c, idx, mask, f[0], f[1], f[2]);
    if T::KIND == PairKind::F32 {
        // a NaN sample contributes nothing in any mode (the NaN rule), as if skipped
        keep &= !(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_UNORD_Q>(v, v)) as u32);
    }
    _mm256_storeu_ps(b.v.as_mut_ptr(), v);
    b.k = k;
    b.idx = idx;
    b.fx = f[0];
    b.fy = f[1];
    b.fz = f[2];
    b.mask = mask;
    (n, keep)
}

/// Table entry and fraction of four values: x = (v − lo)·inv clamped to [0, last] (x ≤ 0 gives
/// entry 0 and x ≥ last entry `last`, each with fraction 0, as the scalar lookup's branches).
///
/// # Safety
/// AVX2 must be available (only reached from [`march8`] and its callers, which require it).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn table_pos(v: __m128, lo: __m256d, inv: __m256d, lastf: __m256d) -> (__m128i, __m128) {
    let x = _mm256_mul_pd(_mm256_sub_pd(_mm256_cvtps_pd(v), lo), inv);
    let x = _mm256_min_pd(_mm256_max_pd(x, _mm256_setzero_pd()), lastf);
    let i = _mm256_cvttpd_epi32(x);
    (i, _mm256_cvtpd_ps(_mm256_sub_pd(x, _mm256_cvtepi32_pd(i))))
}

/// Table entries (i, min(i + 1, last)) and fraction of eight values ([`TfLut::lookup`] per lane,
/// for integer voxels).
///
/// # Safety
/// AVX2 must be available (only reached from [`march8`] and its callers, which require it).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn table_pos8(lut: &TfLut, v: &[f32; 8]) -> ([i32; 8], [i32; 8], [f32; 8]) {
    let (lo, inv, last, _) = lut.parts();
    let lo = _mm256_set1_pd(lo);
    let inv = _mm256_set1_pd(inv);
    let lastf = _mm256_set1_pd(last as f64);
    let vv = _mm256_loadu_ps(v.as_ptr());
    let (i_lo, f_lo) = table_pos(_mm256_castps256_ps128(vv), lo, inv, lastf);
    let (i_hi, f_hi) = table_pos(_mm256_extractf128_ps::<1>(vv), lo, inv, lastf);
    // entries i and min(i + 1, last), held in [0, last] (so the table reads need no bounds test)
    let lastv = _mm256_set1_epi32(last as i32);
    let i = _mm256_min_epi32(
        _mm256_max_epi32(_mm256_set_m128i(i_hi, i_lo), _mm256_setzero_si256()),
        lastv,
    );
    let i1 = _mm256_min_epi32(_mm256_add_epi32(i, _mm256_set1_epi32(1)), lastv);
    let mut a = [0i32; 8];
    let mut b = [0i32; 8];
    let mut f = [0f32; 8];
    _mm256_storeu_si256(a.as_mut_ptr() as *mut __m256i, i);
    _mm256_storeu_si256(b.as_mut_ptr() as *mut __m256i, i1);
    _mm256_storeu_ps(f.as_mut_ptr(), _mm256_set_m128(f_hi, f_lo));
    (a, b, f)
}

/// Index-space central differences at each lane's stencil (as [`super::volume::LevelView::gradient_at`]
/// before its world transform): per axis the trilinear value one voxel up minus one down, in
/// f64, halved; a non-finite difference gives 0 (integer voxels never do).
///
/// # Safety
/// AVX2 must be available, and every masked lane's stencil lies inside the brick slice it
/// reads (what [`sample8`] establishes before any gather).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn central_diff8<T: Gather>(c: &Cur<T>, b: &Batch) -> [[f64; 8]; 3] {
    let st = [1, c.sy, c.sz];
    // the ±1 stencils stay in the brick (always so with a ghost layer of 2): idx − sz ≥ 2 and
    // idx + 2·sz + sy + 1 < len; a lane outside reads nothing
    let top = c.vox.len() as i32 - 2 * c.sz - c.sy - 1;
    let inside = _mm256_and_si256(
        _mm256_cmpgt_epi32(b.idx, _mm256_set1_epi32(c.sz + 1)),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(top), b.idx),
    );
    let mask = _mm256_and_si256(b.mask, inside);
    let mut out = [[0f64; 8]; 3];
    for a in 0..3 {
        let s = _mm256_set1_epi32(st[a]);
        let hi = trilinear8(c, _mm256_add_epi32(b.idx, s), mask, b.fx, b.fy, b.fz);
        let lo = trilinear8(c, _mm256_sub_epi32(b.idx, s), mask, b.fx, b.fy, b.fz);
        let half = _mm256_set1_pd(0.5);
        let d_lo = _mm256_mul_pd(
            _mm256_sub_pd(
                _mm256_cvtps_pd(_mm256_castps256_ps128(hi)),
                _mm256_cvtps_pd(_mm256_castps256_ps128(lo)),
            ),
            half,
        );
        let d_hi = _mm256_mul_pd(
            _mm256_sub_pd(
                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(hi)),
                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(lo)),
            ),
            half,
        );
        let (d_lo, d_hi) = if T::KIND == PairKind::F32 {
            // a non-finite difference gives 0 (|d| < inf is false for NaN and ±inf)
            let fin = |d: __m256d| {
                let abs = _mm256_andnot_pd(_mm256_set1_pd(-0.0), d);
                _mm256_and_pd(
                    d,
                    _mm256_cmp_pd::<_CMP_LT_OQ>(abs, _mm256_set1_pd(f64::INFINITY)),
                )
            };
            (fin(d_lo), fin(d_hi))
        } else {
            (d_lo, d_hi)
        };
        _mm256_storeu_pd(out[a].as_mut_ptr(), d_lo);
        _mm256_storeu_pd(out[a].as_mut_ptr().add(4), d_hi);
    }
    out
}

/// [`RayShading::shade`] of eight samples (TF colours `e`, index-space gradients `gi`, turned
/// into world gradients by `m` as [`mat_vec`] does) for a whole-number exponent `ex`: the same
/// f64 operations in the same order per lane, in two vectors of four.
///
/// # Safety
/// AVX2 must be available (only reached from [`march8`] and its callers, which require it).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn shade8(
    s: &RayShading,
    ex: i32,
    m: &[f64; 9],
    e: &[[f32; 4]; 8],
    gi: &[[f64; 8]; 3],
) -> [[f64; 8]; 3] {
    let mut out = [[0f64; 8]; 3];
    let sh = s.params();
    for h in 0..2 {
        let lane = |x: &[f64; 8]| _mm256_loadu_pd(x.as_ptr().add(4 * h));
        let g0 = lane(&gi[0]);
        let g1 = lane(&gi[1]);
        let g2 = lane(&gi[2]);
        let row = |r: usize| {
            let (a, b, c) = (
                _mm256_set1_pd(m[3 * r]),
                _mm256_set1_pd(m[3 * r + 1]),
                _mm256_set1_pd(m[3 * r + 2]),
            );
            _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(a, g0), _mm256_mul_pd(b, g1)),
                _mm256_mul_pd(c, g2),
            )
        };
        let gw = [row(0), row(1), row(2)];
        let base: [__m256d; 3] = std::array::from_fn(|k| {
            _mm256_set_pd(
                e[4 * h + 3][k] as f64,
                e[4 * h + 2][k] as f64,
                e[4 * h + 1][k] as f64,
                e[4 * h][k] as f64,
            )
        });
        let dot = |a: &[__m256d; 3], b: [f64; 3]| {
            _mm256_add_pd(
                _mm256_add_pd(
                    _mm256_mul_pd(a[0], _mm256_set1_pd(b[0])),
                    _mm256_mul_pd(a[1], _mm256_set1_pd(b[1])),
                ),
                _mm256_mul_pd(a[2], _mm256_set1_pd(b[2])),
            )
        };
        // normalize: |g| finite and > 1e-300, else the colour stays unshaded
        let l = _mm256_sqrt_pd(_mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(gw[0], gw[0]), _mm256_mul_pd(gw[1], gw[1])),
            _mm256_mul_pd(gw[2], gw[2]),
        ));
        let ok = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(l, _mm256_set1_pd(f64::INFINITY)),
            _mm256_cmp_pd::<_CMP_GT_OQ>(l, _mm256_set1_pd(1e-300)),
        );
        let inv = _mm256_div_pd(_mm256_set1_pd(1.0), l);
        let mut n = [
            _mm256_mul_pd(gw[0], inv),
            _mm256_mul_pd(gw[1], inv),
            _mm256_mul_pd(gw[2], inv),
        ];
        // two-sided: face the eye
        let flip = _mm256_cmp_pd::<_CMP_LT_OQ>(dot(&n, s.v), _mm256_setzero_pd());
        for x in n.iter_mut() {
            *x = _mm256_blendv_pd(*x, _mm256_mul_pd(*x, _mm256_set1_pd(-1.0)), flip);
        }
        let mut c: [__m256d; 3] =
            std::array::from_fn(|k| _mm256_mul_pd(base[k], _mm256_set1_pd(sh.ka)));
        for &(ld, hv, color) in &s.lights {
            let diff = _mm256_max_pd(dot(&n, ld), _mm256_setzero_pd());
            let spec = match hv {
                Some(hv) => {
                    let lit = _mm256_cmp_pd::<_CMP_GT_OQ>(diff, _mm256_setzero_pd());
                    let mut x = _mm256_max_pd(dot(&n, hv), _mm256_setzero_pd());
                    // powi_inline: square and multiply, the same steps for every lane
                    let mut r = _mm256_set1_pd(1.0);
                    let mut p = ex;
                    loop {
                        if p & 1 != 0 {
                            r = _mm256_mul_pd(r, x);
                        }
                        p /= 2;
                        if p == 0 {
                            break;
                        }
                        x = _mm256_mul_pd(x, x);
                    }
                    _mm256_and_pd(r, lit)
                }
                None => _mm256_setzero_pd(),
            };
            let kdd = _mm256_mul_pd(_mm256_set1_pd(sh.kd), diff);
            let kss = _mm256_mul_pd(_mm256_set1_pd(sh.ks), spec);
            for k in 0..3 {
                c[k] = _mm256_add_pd(
                    c[k],
                    _mm256_mul_pd(
                        _mm256_set1_pd(color[k]),
                        _mm256_add_pd(_mm256_mul_pd(kdd, base[k]), kss),
                    ),
                );
            }
        }
        for k in 0..3 {
            _mm256_storeu_pd(
                out[k].as_mut_ptr().add(4 * h),
                _mm256_blendv_pd(base[k], c[k], ok),
            );
        }
    }
    out
}

/// The scalar marcher's walk along one ray, eight samples at a time: calls `f(batch, n, keep,
/// brick)` for every batch with a sample in a cell the occupancy grid keeps (`n` leading lanes
/// valid, `keep` the bits of those in kept cells); `f` returns false to stop the ray.
///
/// # Safety
/// AVX2 must be available and `view_ok(ctx.view)` must hold; every brick of the level holds `T`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn march8<T: Gather>(
    ctx: &FrameCtx,
    o: V3,
    d: V3,
    u: f64,
    (t0, t1): (f64, f64),
    mut f: impl FnMut(&Batch, usize, u32, &Cur<T>) -> bool,
) {
    let view = ctx.view;
    let g = &view.geom;
    let oi = g.index(o);
    let di = g.index_dir(d);
    // samples outside the box of sampled cells are all skipped by the scalar marcher too
    let Some((blo, bhi)) = view.occ_box else {
        return;
    };
    let (b0, b1) = ray_box(oi, di, blo, bhi);
    let (t0, t1) = (t0.max(b0), t1.min(b1));
    if t0.is_nan() || t1.is_nan() || t0 > t1 {
        return;
    }
    let r = Ray {
        oi,
        di,
        u,
        step: ctx.step,
        t1,
    };
    let inv: V3 = std::array::from_fn(|a| 1.0 / r.di[a]);
    let inv_step = 1.0 / r.step;
    let mut k = ceil_i64(t0 / r.step - u);
    let mut b = Batch {
        k: 0,
        t: [0.0; 8],
        v: [0.0; 8],
        idx: _mm256_setzero_si256(),
        fx: _mm256_setzero_ps(),
        fy: _mm256_setzero_ps(),
        fz: _mm256_setzero_ps(),
        mask: _mm256_setzero_si256(),
    };
    let mut cur: Option<Cur<T>> = None;
    let mut cur_g = [i64::MIN; 3];
    // the last sample surely inside the current brick (rounding margin of Δ/1000)
    let mut k_sure = i64::MIN;
    // whether sample k must go through the scalar tests first (ray start, brick change, or a
    // batch that lay wholly in skipped cells, where a jump may follow)
    let mut head = true;
    loop {
        if head {
            // sample k ends the ray, starts a jump or enters a new brick: the scalar marcher's
            // decisions
            let t = (k as f64 + u) * r.step;
            if t > t1 {
                return;
            }
            let p = add(r.oi, scale(r.di, t));
            let (fl, _) = view.split(p);
            let c = view.cell_of(fl);
            let dist = view.occ_at(c);
            if dist > 0 {
                let te = view.empty_box_exit(c, dist, r.oi, r.di, inv);
                if te - r.step >= t1 {
                    return;
                }
                k = view.jump_landing(c, dist, r.oi, r.di, te, k, u, (r.step, inv_step));
                continue;
            }
            let (bi, off) = view.cell_brick(c);
            let gb: [i64; 3] = std::array::from_fn(|a| (off[a] + view.ghost) / view.b);
            if gb != cur_g {
                let Some((br, vox)) = view.bricks[bi]
                    .as_ref()
                    .and_then(|br| T::slice(&br.voxels).map(|v| (br, v)))
                else {
                    k += 1; // unreachable: occupancy 0 implies resident, and a level holds one type
                    continue;
                };
                cur = Some(Cur {
                    vox,
                    sy: br.dims[0] as i32,
                    sz: (br.dims[0] * br.dims[1]) as i32,
                    off: std::array::from_fn(|a| off[a] as i32),
                    g: std::array::from_fn(|a| gb[a] as i32),
                });
                cur_g = gb;
                // the brick's cells in clamped index space, open at the level border
                let lo: V3 = std::array::from_fn(|a| match gb[a] {
                    0 => f64::NEG_INFINITY,
                    x => (x * view.b) as f64,
                });
                let hi: V3 = std::array::from_fn(|a| {
                    let e = (gb[a] + 1) * view.b;
                    if e >= g.dims[a] as i64 {
                        f64::INFINITY
                    } else {
                        e as f64
                    }
                });
                let te = ray_box(r.oi, r.di, lo, hi).1;
                k_sure = if te.is_finite() {
                    -ceil_i64(-((te - 1e-3 * r.step) * inv_step - u))
                } else {
                    i64::MAX / 2
                };
            }
        }
        let Some(cb) = cur.as_ref() else { return };
        let sure = k_sure.saturating_sub(k).saturating_add(1);
        let (n, keep) = sample8(view, &r, k, cb, sure, &mut b);
        if n == 0 {
            // the batch's first sample left the brick or the ray
            if head {
                // unreachable: the scalar tests just placed sample k in this brick before the
                // ray's end, and sample8 decides that with the same operations; never loop on a
                // disagreement
                debug_assert!(false, "scalar and 8-wide tests disagree at sample {k}");
                k += 1;
            }
            head = true;
            continue;
        }
        if keep == 0 {
            // every sample in skipped cells: none contributes; the next may start a jump
            k += n as i64;
            head = true;
            continue;
        }
        if !f(&b, n, keep, cb) {
            return;
        }
        k += n as i64;
        head = n < 8;
    }
}

/// Emission–absorption along one ray with the tabulated 1D TF, optionally shaded: the scalar
/// `dvr` integrator eight samples at a time.
///
/// # Safety
/// AVX2 must be available ([`available`]) and `view_ok(ctx.view)` must hold; every brick of the
/// level holds `T`.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn dvr<T: Gather>(
    ctx: &FrameCtx,
    o: V3,
    d: V3,
    u: f64,
    iv: (f64, f64),
    lut: &TfLut,
    shade: Option<&RayShading>,
    out: &mut Accum,
) {
    // the state lives in registers during the march and is written back once
    let mut acc = *out;
    let g = &ctx.view.geom;
    march8::<T>(ctx, o, d, u, iv, |b, n, keep, cb| {
        let (ti, ti1, tf) = table_pos8(lut, &b.v);
        let table = lut.parts().3.as_ptr();
        let entry = |j: usize| -> __m128 {
            // the scalar lookup's a + (b − a)·f for all four channels at once; both indices are
            // in [0, last] (table_pos8)
            let lo = _mm_loadu_ps(table.add(ti[j] as usize) as *const f32);
            let hi = _mm_loadu_ps(table.add(ti1[j] as usize) as *const f32);
            _mm_add_ps(lo, _mm_mul_ps(_mm_sub_ps(hi, lo), _mm_set1_ps(tf[j])))
        };
        match shade {
            None => {
                let mut c = _mm256_set_pd(0.0, acc.c[2], acc.c[1], acc.c[0]);
                let mut stop = false;
                for j in 0..n {
                    // Accum::add without branches: a sample in a skipped cell, or without
                    // opacity, has a = 0 here, and then changes nothing (T·(1 − 0) = T and
                    // c + 0·col = c exactly); the colour's three channels share one vector
                    let e = entry(j);
                    let a = _mm_cvtss_f32(_mm_shuffle_ps::<0b11_11_11_11>(e, e)) as f64
                        * ((keep >> j) & 1) as f64;
                    let w = acc.t * a;
                    c = _mm256_add_pd(c, _mm256_mul_pd(_mm256_set1_pd(w), _mm256_cvtps_pd(e)));
                    acc.t *= 1.0 - a;
                    if acc.t < 0.5 && acc.depth.is_infinite() {
                        acc.depth = b.t[j];
                    }
                    if acc.t < ctx.epsilon {
                        stop = true;
                        break;
                    }
                }
                let mut cc = [0f64; 4];
                _mm256_storeu_pd(cc.as_mut_ptr(), c);
                acc.c = [cc[0], cc[1], cc[2]];
                if stop {
                    return false;
                }
            }
            Some(s) => {
                let mut e = [[0f32; 4]; 8];
                let mut any = false;
                for j in 0..n {
                    if keep >> j & 1 != 0 {
                        _mm_storeu_ps(e[j].as_mut_ptr(), entry(j));
                        any |= e[j][3] > 0.0;
                    }
                }
                if any {
                    let gi = central_diff8(cb, b);
                    let shaded = s
                        .int_shininess
                        .map(|ex| shade8(s, ex, &g.grad_to_world, &e, &gi));
                    for j in 0..n {
                        let a = e[j][3];
                        if a > 0.0 {
                            let col = match &shaded {
                                Some(c) => [c[0][j], c[1][j], c[2][j]],
                                None => {
                                    let col = [e[j][0] as f64, e[j][1] as f64, e[j][2] as f64];
                                    let gw =
                                        mat_vec(&g.grad_to_world, [gi[0][j], gi[1][j], gi[2][j]]);
                                    s.shade(col, gw)
                                }
                            };
                            acc.add(col, a as f64, b.t[j]);
                            if acc.t < ctx.epsilon {
                                return false;
                            }
                        }
                    }
                }
            }
        }
        true
    });
    *out = acc;
}

/// Maximum intensity along one ray, eight samples at a time: the largest sample value and the
/// ray parameter of its first occurrence, as the scalar `mip` integrator finds them (samples
/// in skipped cells do not count; the scalar marcher never takes them).
///
/// # Safety
/// AVX2 must be available and `view_ok(ctx.view)` must hold; every brick of the level holds `T`.
#[target_feature(enable = "avx2")]
pub unsafe fn mip<T: Gather>(ctx: &FrameCtx, o: V3, d: V3, u: f64, iv: (f64, f64)) -> (f32, f64) {
    let mut best = f32::NEG_INFINITY;
    let mut bt = f64::INFINITY;
    march8::<T>(ctx, o, d, u, iv, |b, n, keep, _| {
        // the batch maximum over its kept lanes; when it beats the running maximum, its first
        // lane is where a one-by-one scan with `v > best` ends up
        let bits = _mm256_set_epi32(128, 64, 32, 16, 8, 4, 2, 1);
        let lanes = _mm256_cmpgt_epi32(
            _mm256_set1_epi32(n as i32),
            _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0),
        );
        let kept = _mm256_and_si256(
            lanes,
            _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(keep as i32), bits), bits),
        );
        let v = _mm256_blendv_ps(
            _mm256_set1_ps(f32::NEG_INFINITY),
            _mm256_loadu_ps(b.v.as_ptr()),
            _mm256_castsi256_ps(kept),
        );
        let m = _mm256_max_ps(v, _mm256_permute2f128_ps::<1>(v, v));
        let m = _mm256_max_ps(m, _mm256_permute_ps::<0b01_00_11_10>(m));
        let m = _mm256_max_ps(m, _mm256_permute_ps::<0b10_11_00_01>(m));
        let mx = _mm256_cvtss_f32(m);
        if mx > best {
            let eq = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(v, _mm256_set1_ps(mx))) as u32;
            let j = eq.trailing_zeros() as usize;
            best = mx;
            bt = b.t[j];
        }
        true
    });
    (best, bt)
}

/// The first sample at or above `iso` along one ray, eight samples at a time, as the scalar
/// marcher meets it in [`super::integrator`]'s first-hit search (samples in skipped cells do not
/// count): its ray parameter, its value, and whether it is the ray's first sample (index `k0`).
/// The caller refines the hit as the scalar path does.
///
/// # Safety
/// AVX2 must be available and `view_ok(ctx.view)` must hold; every brick of the level holds `T`.
#[target_feature(enable = "avx2")]
pub unsafe fn first_hit<T: Gather>(
    ctx: &FrameCtx,
    o: V3,
    d: V3,
    u: f64,
    iv: (f64, f64),
    iso: f64,
    k0: i64,
) -> Option<(f64, f32, bool)> {
    let mut hit = None;
    let iso4 = _mm256_set1_pd(iso);
    march8::<T>(ctx, o, d, u, iv, |b, _, keep, _| {
        // v ≥ iso in f64 (f32 → f64 is exact), as the scalar test; integer voxels are never NaN
        let v = _mm256_loadu_ps(b.v.as_ptr());
        let ge_lo = _mm256_cmp_pd::<_CMP_GE_OQ>(_mm256_cvtps_pd(_mm256_castps256_ps128(v)), iso4);
        let ge_hi =
            _mm256_cmp_pd::<_CMP_GE_OQ>(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)), iso4);
        let ge = (_mm256_movemask_pd(ge_lo) | (_mm256_movemask_pd(ge_hi) << 4)) as u32;
        let m = ge & keep;
        if m == 0 {
            return true;
        }
        let j = m.trailing_zeros() as usize;
        hit = Some((b.t[j], b.v[j], b.k + j as i64 == k0));
        false
    });
    hit
}
