//! Lane-generic arithmetic: the operations batch code (the kernel's sampling arithmetic in
//! `kernel::lane_math`, shading, the TF rows) is written in once, for one lane (`f64` and `f32`:
//! the scalar kernel and every point query) and for the 8-wide kernel's AVX2 vectors
//! (`kernel::avx2::F64x4`, `F32x8`). Each operation is the same IEEE operation per lane in both,
//! with the x86 rules for `max` and comparisons, so the values are the same to the bit.

/// A group of f64 lanes.
pub trait Lanes: Copy {
    /// Lanes in the group.
    const WIDTH: usize;
    /// Per-lane truth values.
    type Mask: Copy;
    /// Integer lanes (truncated positions).
    type Int: Copy;
    /// f32 lanes of the same width.
    type F32: Copy;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lanes `j..j + WIDTH` of `x`.
    fn load(x: &[f64; 8], j: usize) -> Self;
    /// Stores the lanes at `j..j + WIDTH` of `out`.
    fn store(self, out: &mut [f64; 8], j: usize);
    /// `a + b`.
    fn add(self, b: Self) -> Self;
    /// `a − b`.
    fn sub(self, b: Self) -> Self;
    /// `a · b`.
    fn mul(self, b: Self) -> Self;
    /// `a / b`.
    fn div(self, b: Self) -> Self;
    /// `√a`.
    fn sqrt(self) -> Self;
    /// `a > b ? a : b` (x86 `maxpd`: a NaN `a` gives `b`).
    fn max(self, b: Self) -> Self;
    /// `a < b ? a : b` (x86 `minpd`: a NaN `a` gives `b`).
    fn min(self, b: Self) -> Self;
    /// `a < b` (false with a NaN).
    fn lt(self, b: Self) -> Self::Mask;
    /// `a > b` (false with a NaN).
    fn gt(self, b: Self) -> Self::Mask;
    /// Both.
    fn and(m: Self::Mask, n: Self::Mask) -> Self::Mask;
    /// Whether any lane is true.
    fn any(m: Self::Mask) -> bool;
    /// `m ? a : b` per lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `m ? f() : 0` per lane (`f` is not called when no lane is true).
    fn when(m: Self::Mask, f: impl FnOnce() -> Self) -> Self;
    /// `a^e` for `e ≥ 0` by square and multiply.
    fn powi(self, e: i32) -> Self;
    /// `a^e` ([`f64::powf`] per lane).
    fn powf(self, e: f64) -> Self;
    /// Truncated toward zero (the floor of a position ≥ 0, which every clamped one is; the
    /// positions are below 2^30).
    fn trunc(self) -> Self::Int;
    /// Integer lanes as f64 (exact).
    fn from_int(i: Self::Int) -> Self;
    /// Rounded to f32.
    fn to_f32(self) -> Self::F32;
    /// The lane itself where finite, else 0.
    fn finite_or_zero(self) -> Self;
}

/// A group of f32 lanes: sampled values.
pub trait Lanes32: Copy {
    /// Every lane `x`.
    fn splat(x: f32) -> Self;
    /// `a + b`.
    fn add(self, b: Self) -> Self;
    /// `a − b`.
    fn sub(self, b: Self) -> Self;
    /// `a · b`.
    fn mul(self, b: Self) -> Self;
    /// `t == 0 ? a : r` per lane.
    fn where_zero(t: Self, a: Self, r: Self) -> Self;
}

/// One lane.
impl Lanes32 for f32 {
    #[inline(always)]
    fn splat(x: f32) -> f32 {
        x
    }
    #[inline(always)]
    fn add(self, b: f32) -> f32 {
        self + b
    }
    #[inline(always)]
    fn sub(self, b: f32) -> f32 {
        self - b
    }
    #[inline(always)]
    fn mul(self, b: f32) -> f32 {
        self * b
    }
    #[inline(always)]
    fn where_zero(t: f32, a: f32, r: f32) -> f32 {
        if t == 0.0 {
            a
        } else {
            r
        }
    }
}

/// One lane.
impl Lanes for f64 {
    const WIDTH: usize = 1;
    type Mask = bool;
    type Int = i64;
    type F32 = f32;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn load(x: &[f64; 8], j: usize) -> f64 {
        x[j]
    }
    #[inline(always)]
    fn store(self, out: &mut [f64; 8], j: usize) {
        out[j] = self;
    }
    #[inline(always)]
    fn add(self, b: f64) -> f64 {
        self + b
    }
    #[inline(always)]
    fn sub(self, b: f64) -> f64 {
        self - b
    }
    #[inline(always)]
    fn mul(self, b: f64) -> f64 {
        self * b
    }
    #[inline(always)]
    fn div(self, b: f64) -> f64 {
        self / b
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, b: f64) -> f64 {
        if self > b {
            self
        } else {
            b
        }
    }
    #[inline(always)]
    fn min(self, b: f64) -> f64 {
        if self < b {
            self
        } else {
            b
        }
    }
    #[inline(always)]
    fn lt(self, b: f64) -> bool {
        self < b
    }
    #[inline(always)]
    fn gt(self, b: f64) -> bool {
        self > b
    }
    #[inline(always)]
    fn and(m: bool, n: bool) -> bool {
        m && n
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn when(m: bool, f: impl FnOnce() -> f64) -> f64 {
        if m {
            f()
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn powi(self, e: i32) -> f64 {
        powi_lanes(self, e)
    }
    #[inline(always)]
    fn powf(self, e: f64) -> f64 {
        f64::powf(self, e)
    }
    #[inline(always)]
    fn trunc(self) -> i64 {
        self as i64
    }
    #[inline(always)]
    fn from_int(i: i64) -> f64 {
        i as f64
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline(always)]
    fn finite_or_zero(self) -> f64 {
        if self.is_finite() {
            self
        } else {
            0.0
        }
    }
}

/// `x^e` for `e ≥ 0` by square and multiply in any lanes (the multiplications of
/// `f64::powi`'s runtime routine, in its order, without the call).
#[inline(always)]
pub fn powi_lanes<L: Lanes>(mut x: L, mut e: i32) -> L {
    let mut r = L::splat(1.0);
    loop {
        if e & 1 != 0 {
            r = r.mul(x);
        }
        e /= 2;
        if e == 0 {
            break;
        }
        x = x.mul(x);
    }
    r
}

/// `a · b` of two 3-vectors of lanes (`(a0·b0 + a1·b1) + a2·b2`, as [`crate::geometry::dot`]).
#[inline(always)]
pub fn dot3<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> L {
    a[0].mul(b[0]).add(a[1].mul(b[1])).add(a[2].mul(b[2]))
}

/// Row-major 3×3 matrix `m` times a 3-vector of lanes (as [`crate::geometry::mat_vec`]).
#[inline(always)]
pub fn mat_vec3<L: Lanes>(m: &[f64; 9], v: &[L; 3]) -> [L; 3] {
    std::array::from_fn(|r| {
        dot3(
            &[
                L::splat(m[3 * r]),
                L::splat(m[3 * r + 1]),
                L::splat(m[3 * r + 2]),
            ],
            v,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lane-generic integer power equals `f64::powi` to the bit.
    #[test]
    fn powi_lanes_equals_powi() {
        for &x in &[0.0, 1e-300, 0.1, 0.5, 0.73, 0.999999, 1.0, 1.3] {
            for e in [0, 1, 2, 3, 5, 8, 17, 32, 100, 4096] {
                assert_eq!(powi_lanes(x, e).to_bits(), x.powi(e).to_bits(), "{x}^{e}");
            }
        }
    }

    /// `dot3` and `mat_vec3` on one lane are the geometry functions to the bit.
    #[test]
    fn one_lane_geometry_equals_geometry() {
        let m = [0.3, -1.7, 2.25, 1e-3, 5.5, -0.125, 7.0, 0.0, -3.3];
        let v = [0.1, -2.3, 4.75];
        assert_eq!(mat_vec3(&m, &v), crate::geometry::mat_vec(&m, v));
        assert_eq!(
            dot3(&v, &[1.5, 0.2, -0.7]),
            crate::geometry::dot(v, [1.5, 0.2, -0.7])
        );
    }
}
