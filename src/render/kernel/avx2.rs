//! The 8-wide sample kernel (x86_64 with AVX2, detected at run time): the sample positions,
//! the brick and occupancy tests, the trilinear reads (by gathers) and the central
//! differences, eight lanes at a time; and [`F64x4`], the lanes that shading
//! ([`crate::lanes`]) runs in beside it.
//!
//! The arithmetic (positions, fractions, the trilinear lerps, central differences) is
//! [`super::lane_math`], written once for both kernels and run here on AVX2 vectors ([`Pos4`],
//! [`F32x8`]); what is this file's own is how voxels are read (gathers) and which lanes are masked.
//! Every lane performs the IEEE operations of the scalar kernel ([`super::lanewise`]) in the same
//! order, without fused multiply-adds, so the images are the same to the bit; tests render many
//! scenes both ways. The common case (eight samples in the brick) is decided by a predicted
//! branch, so the next batch's reads do not wait for this one's.

use super::lane_math::{half_diff, lerp3, locate, ray_t};
use super::lanewise::lookup_gradients;
use super::{Batch, BrickView, Kernel, Ray};
use crate::lanes::{powi_lanes, Lanes, Lanes32};
use crate::volume::LevelView;
use crate::voxel::{PairKind, Voxel};
use std::arch::x86_64::*;

/// Whether this CPU runs the 8-wide kernel.
pub fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

/// The 8-wide kernel over one level view: exists only on a CPU with AVX2 and for a view it can
/// sample (power-of-two bricks and cells, a ghost layer, every index within `i32`), which is
/// what makes its gathers sound.
#[derive(Clone, Copy)]
pub struct Avx2<'v> {
    view: &'v LevelView,
}

impl<'v> Avx2<'v> {
    /// The 8-wide kernel for `view`, when this CPU and the view allow it.
    pub fn new(view: &'v LevelView) -> Option<Avx2<'v>> {
        let ok = view.shift.is_some()
            && view.cell_shift.is_some()
            && view.ghost >= 1
            && view.geom.dims.iter().all(|&n| n < (1 << 30))
            && view.occ.len() < (1 << 30)
            && view
                .bricks
                .iter()
                .flatten()
                .all(|b| b.voxels.bytes() < (1 << 30));
        (ok && available()).then_some(Avx2 { view })
    }

    /// Trilinear values of eight stencils in brick voxels `vox` (row stride `sy`, plane stride
    /// `sz`): lane j at local index `base[j]` with fractions `f[a][j]`, the value of
    /// [`super::lanewise::trilinear`] to the bit. Only the lanes of `lanes` whose stencil lies
    /// inside `vox` are read; the returned mask has those (other lanes hold 0).
    pub fn trilinear_lanes<T: Voxel>(
        &self,
        vox: &[T],
        sy: usize,
        sz: usize,
        base: &[i32; 8],
        f: &[[f32; 8]; 3],
        lanes: u32,
    ) -> ([f32; 8], u32) {
        // the kernel's view bounds every brick below 2^30 bytes, so these strides fit i32
        let top = vox.len() as i64 - sy as i64 - sz as i64 - 1;
        let mut ok = 0u32;
        for (j, &i) in base.iter().enumerate() {
            ok |= ((((lanes >> j) & 1 != 0) && i >= 2 && (i as i64) < top) as u32) << j;
        }
        if ok == 0 {
            return ([0.0; 8], 0);
        }
        // SAFETY: AVX2 is available ([`Avx2::new`]); every lane read (mask `ok`) has
        // 2 ≤ idx and idx + sy + sz + 1 < len, so the whole stencil and the U8 pair's
        // 2-byte lead-in lie inside `vox`
        let out = unsafe { trilinear_lanes8(vox, sy, sz, base, f, ok) };
        (out, ok)
    }
}

/// [`Avx2::trilinear_lanes`] of the lanes in `ok`.
///
/// # Safety
/// AVX2; every lane of `ok` has 2 ≤ `base` and `base + sy + sz + 1 < vox.len()`.
#[target_feature(enable = "avx2")]
unsafe fn trilinear_lanes8<T: Voxel>(
    vox: &[T],
    sy: usize,
    sz: usize,
    base: &[i32; 8],
    f: &[[f32; 8]; 3],
    ok: u32,
) -> [f32; 8] {
    let m: [i32; 8] = std::array::from_fn(|j| -(((ok >> j) & 1) as i32));
    let c = BrickView {
        vox,
        sy,
        sz,
        off: [0; 3],
        g: [0; 3],
    };
    let v = trilinear8(
        &c,
        _mm256_loadu_si256(base.as_ptr() as *const __m256i),
        _mm256_loadu_si256(m.as_ptr() as *const __m256i),
        _mm256_loadu_ps(f[0].as_ptr()),
        _mm256_loadu_ps(f[1].as_ptr()),
        _mm256_loadu_ps(f[2].as_ptr()),
    );
    let mut out = [0f32; 8];
    _mm256_storeu_ps(out.as_mut_ptr(), v);
    out
}

/// Per lane (in registers): stencil base index, trilinear fractions, and the lanes read.
#[derive(Clone, Copy)]
pub struct Stencil {
    idx: __m256i,
    fx: __m256,
    fy: __m256,
    fz: __m256,
    mask: __m256i,
}

impl<T: Voxel> Kernel<T> for Avx2<'_> {
    type Stencil = Stencil;
    type Lanes = F64x4;

    #[inline(always)]
    fn view(&self) -> &LevelView {
        self.view
    }

    #[inline(always)]
    fn batch(&self) -> Batch<Stencil> {
        // SAFETY: the kernel exists only where AVX2 is available ([`Avx2::new`])
        let z = unsafe { _mm256_setzero_si256() };
        let zf = unsafe { _mm256_setzero_ps() };
        Batch {
            k: 0,
            n: 0,
            keep: 0,
            t: [0.0; 8],
            v: [0.0; 8],
            st: Stencil {
                idx: z,
                fx: zf,
                fy: zf,
                fz: zf,
                mask: z,
            },
        }
    }

    #[inline(always)]
    fn sample(&self, r: &Ray, k: i64, c: &BrickView<T>, sure: i64, b: &mut Batch<Stencil>) {
        // SAFETY: AVX2 is available and the view suits the gathers ([`Avx2::new`]); `c` is a
        // brick of this view (its strides and slice agree), and every gather is masked to the
        // lanes whose stencil lies in `c.vox`
        unsafe { sample8(self.view, r, k, c, sure, b) }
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
        // SAFETY: as for `sample`; `central_diff8` masks its gathers to the brick
        unsafe { central_diff8(c, b) }
    }
}

/// For each lane of `mask` (all bits set), `v[idx]` and `v[idx + 1]` as f32; other lanes give 0
/// and read nothing.
///
/// # Safety
/// AVX2; every masked lane has `2 ≤ idx` and `idx + 1 < v.len()`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pair<T: Voxel>(v: &[T], idx: __m256i, mask: __m256i) -> (__m256, __m256) {
    let z = _mm256_setzero_si256();
    let (lo, hi) = match T::PAIR {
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

/// Trilinear interpolation of each lane's stencil at `idx` (the lane order of operations of
/// [`super::lanewise::trilinear`]).
///
/// # Safety
/// AVX2 must be available, and every masked lane's stencil lies inside the brick slice it
/// reads (what [`sample8`] establishes before any gather).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn trilinear8<T: Voxel>(
    c: &BrickView<T>,
    idx: __m256i,
    mask: __m256i,
    fx: __m256,
    fy: __m256,
    fz: __m256,
) -> __m256 {
    let sy = _mm256_set1_epi32(c.sy as i32);
    let sz = _mm256_set1_epi32(c.sz as i32);
    let (l00, h00) = pair(c.vox, idx, mask);
    let (l10, h10) = pair(c.vox, _mm256_add_epi32(idx, sy), mask);
    let (l01, h01) = pair(c.vox, _mm256_add_epi32(idx, sz), mask);
    let (l11, h11) = pair(c.vox, _mm256_add_epi32(idx, _mm256_add_epi32(sy, sz)), mask);
    let c = [l00, h00, l10, h10, l01, h01, l11, h11].map(F32x8);
    let f = [F32x8(fx), F32x8(fy), F32x8(fz)];
    if T::PAIR == PairKind::F32 {
        lerp3::<F32x8, true>(c, f).0
    } else {
        lerp3::<F32x8, false>(c, f).0
    }
}

/// [`Kernel::sample`] eight lanes at a time: sets how many leading samples qualified, and as
/// bits the lanes whose cell the occupancy grid samples and (f32) whose value is not NaN.
///
/// The common case (all eight qualify) is decided by a predicted branch, so the next batch
/// does not wait for this one's gathers.
///
/// # Safety
/// AVX2 must be available, `view` must suit the kernel ([`Avx2::new`]) and `c` be one of its
/// bricks.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn sample8<T: Voxel>(
    view: &LevelView,
    r: &Ray,
    k: i64,
    c: &BrickView<T>,
    sure: i64,
    b: &mut Batch<Stencil>,
) {
    let t_lo = ray_t(
        k as f64,
        Pos4(_mm256_set_pd(3.0, 2.0, 1.0, 0.0)),
        r.u,
        r.step,
    );
    let t_hi = ray_t(
        k as f64,
        Pos4(_mm256_set_pd(7.0, 6.0, 5.0, 4.0)),
        r.u,
        r.step,
    );
    let (t_lo, t_hi) = (t_lo.0, t_hi.0);
    _mm256_storeu_pd(b.t.as_mut_ptr(), t_lo);
    _mm256_storeu_pd(b.t.as_mut_ptr().add(4), t_hi);
    let t1 = _mm256_set1_pd(r.t1);
    let tok = (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(t_lo, t1))
        | (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(t_hi, t1)) << 4)) as u32;
    let mut q = [_mm256_setzero_si256(); 3];
    let mut f = [_mm256_setzero_ps(); 3];
    for a in 0..3 {
        let (q_lo, f_lo) = locate(r.oi[a], r.di[a], Pos4(t_lo), view.nm1[a]);
        let (q_hi, f_hi) = locate(r.oi[a], r.di[a], Pos4(t_hi), view.nm1[a]);
        q[a] = _mm256_set_m128i(q_hi, q_lo);
        f[a] = _mm256_set_m128(f_hi, f_lo);
    }
    let local: [__m256i; 3] =
        std::array::from_fn(|a| _mm256_sub_epi32(q[a], _mm256_set1_epi32(c.off[a] as i32)));
    let idx = _mm256_add_epi32(
        local[0],
        _mm256_add_epi32(
            _mm256_mullo_epi32(_mm256_set1_epi32(c.sy as i32), local[1]),
            _mm256_mullo_epi32(_mm256_set1_epi32(c.sz as i32), local[2]),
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
            inb = _mm256_and_si256(inb, _mm256_cmpeq_epi32(g, _mm256_set1_epi32(c.g[a] as i32)));
        }
        same = _mm256_or_si256(same, inb);
        let ok = tok & _mm256_movemask_ps(_mm256_castsi256_ps(same)) as u32;
        (!ok).trailing_zeros().min(8) as usize
    };
    // the stencil within the brick's voxels (2 ≤ idx, idx + sy + sz + 1 < len) for the lanes
    // read; a lane failing it (impossible for a lane in the brick) reads nothing
    let top = c.vox.len() as i32 - c.sy as i32 - c.sz as i32 - 1;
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
    if T::PAIR == PairKind::F32 {
        // a NaN sample contributes nothing in any mode (the NaN rule), as if skipped
        keep &= !(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_UNORD_Q>(v, v)) as u32);
    }
    _mm256_storeu_ps(b.v.as_mut_ptr(), v);
    b.k = k;
    b.n = n;
    b.keep = keep;
    b.st = Stencil {
        idx,
        fx: f[0],
        fy: f[1],
        fz: f[2],
        mask,
    };
}

/// Index-space central differences at each lane's stencil (as [`super::lanewise::central_diff`]
/// before its world transform): per axis the trilinear value one voxel up minus one down, in
/// f64, halved; a non-finite difference gives 0 (integer voxels never do).
///
/// # Safety
/// AVX2 must be available, and every masked lane's stencil lies inside the brick slice it
/// reads (what [`sample8`] establishes before any gather).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn central_diff8<T: Voxel>(c: &BrickView<T>, b: &Batch<Stencil>) -> [[f64; 8]; 3] {
    let st = [1, c.sy as i32, c.sz as i32];
    // the ±1 stencils stay in the brick (always so with a ghost layer of 2): idx − sz ≥ 2 and
    // idx + 2·sz + sy + 1 < len; a lane outside reads nothing
    let top = c.vox.len() as i32 - 2 * c.sz as i32 - c.sy as i32 - 1;
    let inside = _mm256_and_si256(
        _mm256_cmpgt_epi32(b.st.idx, _mm256_set1_epi32(c.sz as i32 + 1)),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(top), b.st.idx),
    );
    let mask = _mm256_and_si256(b.st.mask, inside);
    let mut out = [[0f64; 8]; 3];
    for a in 0..3 {
        let s = _mm256_set1_epi32(st[a]);
        let hi = trilinear8(
            c,
            _mm256_add_epi32(b.st.idx, s),
            mask,
            b.st.fx,
            b.st.fy,
            b.st.fz,
        );
        let lo = trilinear8(
            c,
            _mm256_sub_epi32(b.st.idx, s),
            mask,
            b.st.fx,
            b.st.fy,
            b.st.fz,
        );
        // integer voxels never give a non-finite difference
        let check = T::PAIR == PairKind::F32;
        let d_lo = half_diff(
            Pos4(_mm256_cvtps_pd(_mm256_castps256_ps128(hi))),
            Pos4(_mm256_cvtps_pd(_mm256_castps256_ps128(lo))),
            check,
        );
        let d_hi = half_diff(
            Pos4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(hi))),
            Pos4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(lo))),
            check,
        );
        _mm256_storeu_pd(out[a].as_mut_ptr(), d_lo.0);
        _mm256_storeu_pd(out[a].as_mut_ptr().add(4), d_hi.0);
    }
    out
}

/// Four f64 lanes in an AVX register: the [`Lanes`] the 8-wide kernel's own arithmetic
/// ([`super::lane_math`]: sample positions, central differences) runs in.
///
/// Values are made and used only inside this file's `#[target_feature(enable = "avx2")]`
/// functions, which run only where AVX2 is available ([`Avx2::new`]); every intrinsic below is
/// register arithmetic (or a load or store of an array it is given), so that is all the
/// `unsafe` blocks rely on. (Batches are shaded in [`F64x4`], plain arrays that the AVX2 trace
/// compiles to vector instructions wherever the shading code is inlined.)
#[derive(Clone, Copy)]
struct Pos4(__m256d);

impl Pos4 {
    #[inline(always)]
    fn lanes(self) -> [f64; 4] {
        let mut a = [0f64; 4];
        // SAFETY: see [`Pos4`]; `a` holds four f64
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }

    #[inline(always)]
    fn of(a: [f64; 4]) -> Pos4 {
        // SAFETY: see [`Pos4`]; `a` holds four f64
        unsafe { Pos4(_mm256_loadu_pd(a.as_ptr())) }
    }
}

// SAFETY (every block in the impls below): see [`Pos4`].
impl Lanes for Pos4 {
    const WIDTH: usize = 4;
    type Mask = __m256d;
    type Int = __m128i;
    type F32 = __m128;
    #[inline(always)]
    fn splat(x: f64) -> Pos4 {
        unsafe { Pos4(_mm256_set1_pd(x)) }
    }
    #[inline(always)]
    fn load(x: &[f64; 8], j: usize) -> Pos4 {
        Pos4::of(std::array::from_fn(|i| x[j + i]))
    }
    #[inline(always)]
    fn store(self, out: &mut [f64; 8], j: usize) {
        out[j..j + 4].copy_from_slice(&self.lanes());
    }
    #[inline(always)]
    fn add(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_add_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn sub(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_sub_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn mul(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_mul_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn div(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_div_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn sqrt(self) -> Pos4 {
        unsafe { Pos4(_mm256_sqrt_pd(self.0)) }
    }
    #[inline(always)]
    fn max(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_max_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn min(self, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_min_pd(self.0, b.0)) }
    }
    #[inline(always)]
    fn lt(self, b: Pos4) -> __m256d {
        unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, b.0) }
    }
    #[inline(always)]
    fn gt(self, b: Pos4) -> __m256d {
        unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, b.0) }
    }
    #[inline(always)]
    fn and(m: __m256d, n: __m256d) -> __m256d {
        unsafe { _mm256_and_pd(m, n) }
    }
    #[inline(always)]
    fn any(m: __m256d) -> bool {
        unsafe { _mm256_movemask_pd(m) != 0 }
    }
    #[inline(always)]
    fn select(m: __m256d, a: Pos4, b: Pos4) -> Pos4 {
        unsafe { Pos4(_mm256_blendv_pd(b.0, a.0, m)) }
    }
    #[inline(always)]
    fn when(m: __m256d, f: impl FnOnce() -> Pos4) -> Pos4 {
        if Self::any(m) {
            // the lanes of `m` are all ones or all zeros: `x & m` is `x` or +0
            unsafe { Pos4(_mm256_and_pd(f().0, m)) }
        } else {
            Self::splat(0.0)
        }
    }
    #[inline(always)]
    fn powi(self, e: i32) -> Pos4 {
        powi_lanes(self, e)
    }
    #[inline(always)]
    fn powf(self, e: f64) -> Pos4 {
        Pos4::of(self.lanes().map(|x| x.powf(e)))
    }
    #[inline(always)]
    fn trunc(self) -> __m128i {
        unsafe { _mm256_cvttpd_epi32(self.0) }
    }
    #[inline(always)]
    fn from_int(i: __m128i) -> Pos4 {
        unsafe { Pos4(_mm256_cvtepi32_pd(i)) }
    }
    #[inline(always)]
    fn to_f32(self) -> __m128 {
        unsafe { _mm256_cvtpd_ps(self.0) }
    }
    #[inline(always)]
    fn finite_or_zero(self) -> Pos4 {
        // |d| < inf is false for NaN and ±inf
        unsafe {
            let abs = _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0);
            Pos4(_mm256_and_pd(
                self.0,
                _mm256_cmp_pd::<_CMP_LT_OQ>(abs, _mm256_set1_pd(f64::INFINITY)),
            ))
        }
    }
}

/// Eight f32 lanes in an AVX register: the [`Lanes32`] of the 8-wide kernel's values (made and
/// used as [`Pos4`] is).
#[derive(Clone, Copy)]
struct F32x8(__m256);

impl Lanes32 for F32x8 {
    #[inline(always)]
    fn splat(x: f32) -> F32x8 {
        unsafe { F32x8(_mm256_set1_ps(x)) }
    }
    #[inline(always)]
    fn add(self, b: F32x8) -> F32x8 {
        unsafe { F32x8(_mm256_add_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn sub(self, b: F32x8) -> F32x8 {
        unsafe { F32x8(_mm256_sub_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn mul(self, b: F32x8) -> F32x8 {
        unsafe { F32x8(_mm256_mul_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn where_zero(t: F32x8, a: F32x8, r: F32x8) -> F32x8 {
        unsafe {
            F32x8(_mm256_blendv_ps(
                r.0,
                a.0,
                _mm256_cmp_ps::<_CMP_EQ_OQ>(t.0, _mm256_setzero_ps()),
            ))
        }
    }
}

/// Four f64 lanes: the [`Lanes`] the 8-wide kernel's batches are shaded in. Plain arrays, each
/// operation the same IEEE operation per lane; compiled inside the AVX2 trace
/// ([`crate::integrators::trace_avx2`]) they become the vector instructions.
#[derive(Clone, Copy)]
pub struct F64x4([f64; 4]);

impl F64x4 {
    #[inline(always)]
    fn zip(self, b: F64x4, f: impl Fn(f64, f64) -> f64) -> F64x4 {
        F64x4(std::array::from_fn(|i| f(self.0[i], b.0[i])))
    }
}

impl Lanes for F64x4 {
    const WIDTH: usize = 4;
    type Mask = [bool; 4];
    type Int = [i64; 4];
    type F32 = [f32; 4];
    #[inline(always)]
    fn splat(x: f64) -> F64x4 {
        F64x4([x; 4])
    }
    #[inline(always)]
    fn load(x: &[f64; 8], j: usize) -> F64x4 {
        F64x4(std::array::from_fn(|i| x[j + i]))
    }
    #[inline(always)]
    fn store(self, out: &mut [f64; 8], j: usize) {
        out[j..j + 4].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn add(self, b: F64x4) -> F64x4 {
        self.zip(b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, b: F64x4) -> F64x4 {
        self.zip(b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, b: F64x4) -> F64x4 {
        self.zip(b, |x, y| x * y)
    }
    #[inline(always)]
    fn div(self, b: F64x4) -> F64x4 {
        self.zip(b, |x, y| x / y)
    }
    #[inline(always)]
    fn sqrt(self) -> F64x4 {
        F64x4(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn max(self, b: F64x4) -> F64x4 {
        self.zip(b, Lanes::max)
    }
    #[inline(always)]
    fn min(self, b: F64x4) -> F64x4 {
        self.zip(b, Lanes::min)
    }
    #[inline(always)]
    fn lt(self, b: F64x4) -> [bool; 4] {
        std::array::from_fn(|i| self.0[i] < b.0[i])
    }
    #[inline(always)]
    fn gt(self, b: F64x4) -> [bool; 4] {
        std::array::from_fn(|i| self.0[i] > b.0[i])
    }
    #[inline(always)]
    fn and(m: [bool; 4], n: [bool; 4]) -> [bool; 4] {
        std::array::from_fn(|i| m[i] & n[i])
    }
    #[inline(always)]
    fn any(m: [bool; 4]) -> bool {
        m[0] | m[1] | m[2] | m[3]
    }
    #[inline(always)]
    fn select(m: [bool; 4], a: F64x4, b: F64x4) -> F64x4 {
        F64x4(std::array::from_fn(|i| if m[i] { a.0[i] } else { b.0[i] }))
    }
    #[inline(always)]
    fn when(m: [bool; 4], f: impl FnOnce() -> F64x4) -> F64x4 {
        if Self::any(m) {
            let x = f();
            F64x4(std::array::from_fn(|i| if m[i] { x.0[i] } else { 0.0 }))
        } else {
            Self::splat(0.0)
        }
    }
    #[inline(always)]
    fn powi(self, e: i32) -> F64x4 {
        powi_lanes(self, e)
    }
    #[inline(always)]
    fn powf(self, e: f64) -> F64x4 {
        F64x4(self.0.map(|x| x.powf(e)))
    }
    #[inline(always)]
    fn trunc(self) -> [i64; 4] {
        self.0.map(|x| x as i64)
    }
    #[inline(always)]
    fn from_int(i: [i64; 4]) -> F64x4 {
        F64x4(i.map(|x| x as f64))
    }
    #[inline(always)]
    fn to_f32(self) -> [f32; 4] {
        self.0.map(|x| x as f32)
    }
    #[inline(always)]
    fn finite_or_zero(self) -> F64x4 {
        F64x4(self.0.map(Lanes::finite_or_zero))
    }
}
