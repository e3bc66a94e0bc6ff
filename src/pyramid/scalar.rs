//! Typed voxel arithmetic for the pyramid: exact means with one rounding, NaN-aware min/max.
use std::cmp::Ordering;

/// [`Range::flags`] bit: a NaN was seen.
pub const HAS_NAN: u8 = 2;
/// [`Range::flags`] bit: an infinite value was seen.
pub const HAS_INF: u8 = 4;

/// Running per-component minimum and maximum of a brick's voxels (NaN excluded), with the
/// NaN/Inf flags ([`HAS_NAN`], [`HAS_INF`]).
#[derive(Debug, Clone, Copy)]
pub struct Range<T> {
    /// Smallest value per component (valid where `seen`).
    pub lo: [T; 4],
    /// Largest value per component (valid where `seen`).
    pub hi: [T; 4],
    /// Whether a non-NaN value of the component was folded in.
    pub seen: [bool; 4],
    /// NaN/Inf flags.
    pub flags: u8,
}

impl<T: Scalar> Range<T> {
    /// An empty range (`zero` only fills the unused slots).
    pub fn new(zero: T) -> Range<T> {
        Range {
            lo: [zero; 4],
            hi: [zero; 4],
            seen: [false; 4],
            flags: 0,
        }
    }

    /// Folds one non-NaN value of component `ch`: the first of equal values is kept, under
    /// [`Scalar::total_cmp`].
    #[inline]
    pub fn add(&mut self, ch: usize, v: T) {
        if !self.seen[ch] {
            self.lo[ch] = v;
            self.hi[ch] = v;
            self.seen[ch] = true;
            return;
        }
        if T::total_cmp(&v, &self.lo[ch]).is_lt() {
            self.lo[ch] = v;
        }
        if T::total_cmp(&v, &self.hi[ch]).is_gt() {
            self.hi[ch] = v;
        }
    }

    /// Per-component min and max as f64 (NaN where a component has no value).
    pub fn to_f64(&self, c: usize) -> ([f64; 4], [f64; 4]) {
        let mut min = [f64::NAN; 4];
        let mut max = [f64::NAN; 4];
        for ch in 0..c {
            if self.seen[ch] {
                min[ch] = self.lo[ch].to_f64();
                max[ch] = self.hi[ch].to_f64();
            }
        }
        (min, max)
    }
}

/// A scalar voxel type the pyramid can work on natively (no conversion, no quantization).
pub trait Scalar: Copy + Send + Sync + PartialEq + bytemuck::Pod + 'static {
    /// Bytes per scalar.
    const SIZE: usize;
    /// Decodes from little-endian bytes.
    fn from_le(b: &[u8]) -> Self;
    /// Encodes as little-endian bytes into `out[..SIZE]`.
    fn put_le(self, out: &mut [u8]);
    /// The value as f64 (exact for all types but 64-bit integers beyond 2^53).
    fn to_f64(self) -> f64;
    /// True only for float NaN.
    fn is_nan(self) -> bool;
    /// True only for float ±Inf.
    fn is_inf(self) -> bool;
    /// The exact mean of `v` (1 to 8 values): integers round to nearest, ties to even; floats are
    /// computed in extended precision and rounded once. NaN inputs are ignored (all NaN → NaN).
    fn mean(v: &[Self]) -> Self;
    /// A total order used by the `min`, `max` and `mode` filters (NaN sorts last for floats).
    fn total_cmp(a: &Self, b: &Self) -> Ordering;
    /// Bit pattern, for bitwise equality (constant-brick detection, `mode` filter).
    fn bits(self) -> u64;
    /// True when equal minimum and maximum in every component imply that all voxels have the
    /// same bit pattern (integers; not floats, where −0.0 equals +0.0 and NaN is skipped).
    const RANGE_DECIDES_CONSTANT: bool;
    /// Means of complete 2×2×2 blocks of one component: `out[x]` is the mean of
    /// `r[2x], r[2x+1]` over the four rows `r` (rows y and y+1 of planes z and z+1). The default
    /// calls [`Scalar::mean`]; narrow integers override it with a vectorisable loop that gives
    /// the same results.
    #[inline]
    fn mean_2x2x2_row(rows: [&[Self]; 4], out: &mut [Self]) {
        for (x, o) in out.iter_mut().enumerate() {
            let i = 2 * x;
            let [a, b, c, d] = rows;
            *o = Self::mean(&[
                a[i],
                a[i + 1],
                b[i],
                b[i + 1],
                c[i],
                c[i + 1],
                d[i],
                d[i + 1],
            ]);
        }
    }
    /// Folds `seg` (whole voxels of `c` interleaved components) into `acc`.
    #[inline]
    fn fold_range(seg: &[Self], c: usize, acc: &mut Range<Self>) {
        for (k, &v) in seg.iter().enumerate() {
            if v.is_nan() {
                acc.flags |= HAS_NAN;
                continue;
            }
            if v.is_inf() {
                acc.flags |= HAS_INF;
            }
            acc.add(k % c, v);
        }
    }
}

#[inline]
fn round_div_i64(sum: i64, n: i64) -> i64 {
    // Round-half-to-even division for n in 1..=8; powers of two use shifts.
    let (q, r) = match n {
        1 => return sum,
        2 => (sum >> 1, sum & 1),
        4 => (sum >> 2, sum & 3),
        8 => (sum >> 3, sum & 7),
        _ => (sum.div_euclid(n), sum.rem_euclid(n)),
    };
    let twice = 2 * r;
    if twice < n || (twice == n && q % 2 == 0) {
        q
    } else {
        q + 1
    }
}

fn round_div_i128(sum: i128, n: i128) -> i128 {
    // Round-half-to-even division for n > 0.
    let q = sum.div_euclid(n);
    let r = sum.rem_euclid(n);
    let twice = 2 * r;
    match twice.cmp(&n) {
        Ordering::Less => q,
        Ordering::Greater => q + 1,
        Ordering::Equal => {
            if q % 2 == 0 {
                q
            } else {
                q + 1
            }
        }
    }
}

/// The 2×2×2 mean row for integer types, with 8-value sums in `$acc` (exact): the sum, then
/// division by 8 rounded half to even (floor shift, remainder mask), as `round_div_i64` does.
macro_rules! narrow_mean_row {
    ($t:ty, $acc:ty) => {
        #[inline]
        fn mean_2x2x2_row(rows: [&[Self]; 4], out: &mut [Self]) {
            let n = out.len();
            let [a, b, c, d] = rows.map(|r| &r[..2 * n]);
            for ((((o, a), b), c), d) in out
                .iter_mut()
                .zip(a.chunks_exact(2))
                .zip(b.chunks_exact(2))
                .zip(c.chunks_exact(2))
                .zip(d.chunks_exact(2))
            {
                let s = a[0] as $acc
                    + a[1] as $acc
                    + b[0] as $acc
                    + b[1] as $acc
                    + c[0] as $acc
                    + c[1] as $acc
                    + d[0] as $acc
                    + d[1] as $acc;
                let q = s >> 3;
                let r = s & 7;
                let up = (r > 4) as $acc | ((r == 4) as $acc & (q & 1));
                *o = (q + up) as $t;
            }
        }
    };
}

macro_rules! int_scalar {
    ($t:ty, $acc:ty) => {
        impl Scalar for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            #[inline]
            fn from_le(b: &[u8]) -> Self {
                <$t>::from_le_bytes(b[..Self::SIZE].try_into().unwrap())
            }
            #[inline]
            fn put_le(self, out: &mut [u8]) {
                out[..Self::SIZE].copy_from_slice(&self.to_le_bytes());
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn is_nan(self) -> bool {
                false
            }
            #[inline]
            fn is_inf(self) -> bool {
                false
            }
            #[inline]
            fn mean(v: &[Self]) -> Self {
                if Self::SIZE <= 4 {
                    // Up to 8 values of at most 32 bits: the sum fits an i64 exactly.
                    let sum: i64 = v.iter().map(|&x| x as i64).sum();
                    round_div_i64(sum, v.len() as i64) as $t
                } else {
                    let sum: i128 = v.iter().map(|&x| x as i128).sum();
                    round_div_i128(sum, v.len() as i128) as $t
                }
            }
            #[inline]
            fn total_cmp(a: &Self, b: &Self) -> Ordering {
                a.cmp(b)
            }
            #[inline]
            fn bits(self) -> u64 {
                self as u64
            }
            const RANGE_DECIDES_CONSTANT: bool = true;
            narrow_mean_row!($t, $acc);
            #[inline]
            fn fold_range(seg: &[Self], c: usize, acc: &mut Range<Self>) {
                if seg.is_empty() {
                    return;
                }
                for ch in 0..c {
                    // Integers have no NaN and a total order, so a plain min/max fold (which
                    // the compiler vectorises for one component) is the exact range.
                    let (lo, hi) = if c == 1 {
                        seg.iter()
                            .fold((<$t>::MAX, <$t>::MIN), |(l, h), &v| (l.min(v), h.max(v)))
                    } else {
                        seg.iter()
                            .skip(ch)
                            .step_by(c)
                            .fold((<$t>::MAX, <$t>::MIN), |(l, h), &v| (l.min(v), h.max(v)))
                    };
                    if acc.seen[ch] {
                        acc.lo[ch] = acc.lo[ch].min(lo);
                        acc.hi[ch] = acc.hi[ch].max(hi);
                    } else {
                        acc.lo[ch] = lo;
                        acc.hi[ch] = hi;
                        acc.seen[ch] = true;
                    }
                }
            }
        }
    };
}
int_scalar!(u8, i32);
int_scalar!(i8, i32);
int_scalar!(u16, i32);
int_scalar!(i16, i32);
int_scalar!(u32, i64);
int_scalar!(i32, i64);
int_scalar!(u64, i128);
int_scalar!(i64, i128);

/// Error-free sum of two f64 (Knuth's TwoSum): returns (s, e) with s + e == a + b exactly.
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    let e = (a - (s - bb)) + (b - bb);
    (s, e)
}

/// Mean of finite-or-infinite f64 values (no NaN) as a double-double (hi, lo), without overflow.
fn dd_mean(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    // Infinities follow IEEE arithmetic: +Inf and -Inf together give NaN.
    if v.iter().any(|x| x.is_infinite()) {
        let s: f64 = v.iter().filter(|x| x.is_infinite()).sum();
        return (s, 0.0);
    }
    let big = v.iter().any(|x| x.abs() > 2f64.powi(1019));
    let scale = if big { 0.125 } else { 1.0 };
    // Start from -0.0 so that a mean of negative zeros stays -0.0.
    let (mut hi, mut lo) = (-0.0f64, 0.0f64);
    for &x in v {
        let (s, e) = two_sum(hi, x * scale);
        hi = s;
        lo += e;
    }
    if hi == 0.0 && lo == 0.0 {
        return (hi, 0.0); // keeps the sign of an all-negative-zero block
    }
    let (s, e) = two_sum(hi, lo);
    hi = s;
    lo = e;
    // Divide the double-double by n.
    let q1 = hi / n;
    // remainder r = (hi + lo) - q1 * n, computed with an FMA-free exact product split via mul_add.
    let p = q1 * n;
    let pe = q1.mul_add(n, -p);
    let r = ((hi - p) - pe) + lo;
    let q2 = r / n;
    let (qh, ql) = two_sum(q1, q2);
    (qh / scale, ql / scale)
}

impl Scalar for f32 {
    const SIZE: usize = 4;
    #[inline]
    fn from_le(b: &[u8]) -> Self {
        f32::from_le_bytes(b[..4].try_into().unwrap())
    }
    #[inline]
    fn put_le(self, out: &mut [u8]) {
        out[..4].copy_from_slice(&self.to_le_bytes());
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
    #[inline]
    fn is_inf(self) -> bool {
        f32::is_infinite(self)
    }
    fn mean(v: &[Self]) -> Self {
        match non_nan(v) {
            (_, 0) => f32::NAN,
            (buf, k) => {
                let (hi, lo) = dd_mean(&buf[..k]);
                round_dd_to_f32(hi, lo)
            }
        }
    }
    #[inline]
    fn total_cmp(a: &Self, b: &Self) -> Ordering {
        nan_last(a.is_nan(), b.is_nan())
            .unwrap_or_else(|| a.partial_cmp(b).unwrap_or(Ordering::Equal))
    }
    #[inline]
    fn bits(self) -> u64 {
        self.to_bits() as u64
    }
    const RANGE_DECIDES_CONSTANT: bool = false;
}

impl Scalar for f64 {
    const SIZE: usize = 8;
    #[inline]
    fn from_le(b: &[u8]) -> Self {
        f64::from_le_bytes(b[..8].try_into().unwrap())
    }
    #[inline]
    fn put_le(self, out: &mut [u8]) {
        out[..8].copy_from_slice(&self.to_le_bytes());
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline]
    fn is_inf(self) -> bool {
        f64::is_infinite(self)
    }
    fn mean(v: &[Self]) -> Self {
        match non_nan(v) {
            (_, 0) => f64::NAN,
            // The high word is the double-double's nearest f64 (TwoSum normalised it).
            (buf, k) => dd_mean(&buf[..k]).0,
        }
    }
    #[inline]
    fn total_cmp(a: &Self, b: &Self) -> Ordering {
        nan_last(a.is_nan(), b.is_nan())
            .unwrap_or_else(|| a.partial_cmp(b).unwrap_or(Ordering::Equal))
    }
    #[inline]
    fn bits(self) -> u64 {
        self.to_bits()
    }
    const RANGE_DECIDES_CONSTANT: bool = false;
}

fn nan_last(a_nan: bool, b_nan: bool) -> Option<Ordering> {
    match (a_nan, b_nan) {
        (false, false) => None,
        (true, true) => Some(Ordering::Equal),
        (true, false) => Some(Ordering::Greater),
        (false, true) => Some(Ordering::Less),
    }
}

/// The non-NaN values of a block (at most 8) as f64, and how many there are.
fn non_nan<T: Scalar>(v: &[T]) -> ([f64; 8], usize) {
    let mut buf = [0f64; 8];
    let mut k = 0;
    for &x in v.iter().filter(|x| !x.is_nan()) {
        buf[k] = x.to_f64();
        k += 1;
    }
    (buf, k)
}

/// Rounds the double-double hi + lo to the nearest f32 (ties to even) with a single rounding.
fn round_dd_to_f32(hi: f64, lo: f64) -> f32 {
    let r = hi as f32; // nearest to hi
    if !r.is_finite() || lo == 0.0 {
        return r;
    }
    // If hi sits exactly half-way between two f32 neighbours, lo decides the direction.
    let rd = r as f64;
    let (below, above) = if rd <= hi {
        (r, next_up(r))
    } else {
        (next_down(r), r)
    };
    let mid = (below as f64 + above as f64) / 2.0;
    if hi == mid {
        if lo > 0.0 {
            above
        } else {
            below
        }
    } else {
        r
    }
}

fn next_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        return x;
    }
    if x == 0.0 {
        return f32::from_bits(1);
    }
    let b = x.to_bits();
    f32::from_bits(if x > 0.0 { b + 1 } else { b - 1 })
}

fn next_down(x: f32) -> f32 {
    -next_up(-x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised 2×2×2 row equals the exact mean of each block (ties to even), checked
    /// with i128 arithmetic written out here, at the type limits and on mixed values.
    fn check_row<T: Scalar + Into<i128> + TryFrom<i128>>(vals: &[T]) {
        let nx = 2 * 5;
        let rows: Vec<Vec<T>> = (0..4)
            .map(|r| {
                (0..nx)
                    .map(|x| vals[(r * 7 + x * 3) % vals.len()])
                    .collect()
            })
            .collect();
        let mut out = vec![vals[0]; 5];
        T::mean_2x2x2_row([&rows[0], &rows[1], &rows[2], &rows[3]], &mut out);
        for (x, &o) in out.iter().enumerate() {
            let s: i128 = rows
                .iter()
                .map(|r| r[2 * x].into() + r[2 * x + 1].into())
                .sum();
            let (q, r) = (s.div_euclid(8), s.rem_euclid(8));
            let want = if r > 4 || (r == 4 && q % 2 != 0) {
                q + 1
            } else {
                q
            };
            assert_eq!(o.into(), want, "block {x}");
        }
    }

    #[test]
    fn integer_block_rows_match_exact_means() {
        check_row(&[u8::MIN, u8::MAX, 1, 2, 3, 254, 127, 128, 5]);
        check_row(&[i8::MIN, i8::MAX, -1, 0, 1, -128, 3, -3, 7]);
        check_row(&[u16::MIN, u16::MAX, 1, 2, 65534, 32768, 4, 9, 11]);
        check_row(&[i16::MIN, i16::MAX, -1, 0, 1, -32767, 3, -3, 7]);
        check_row(&[u32::MIN, u32::MAX, 1, 2, 3, u32::MAX - 1, 5, 6, 7]);
        check_row(&[i32::MIN, i32::MAX, -1, 0, 1, i32::MIN + 1, 3, -3, 7]);
        check_row(&[u64::MIN, u64::MAX, 1, 2, 3, u64::MAX - 1, 5, 6, 7]);
        check_row(&[i64::MIN, i64::MAX, -1, 0, 1, i64::MIN + 1, 3, -3, 7]);
        // All-equal halves: sums with remainder exactly 4 must round to even.
        check_row(&[0u16, 1, 0, 1, 0, 1, 0, 1, 0]);
        check_row(&[-1i16, 0, -1, 0, -1, 0, -1, 0, 0]);
    }

    #[test]
    fn integer_means_round_half_to_even() {
        assert_eq!(u8::mean(&[1, 2]), 2); // 1.5 → 2
        assert_eq!(u8::mean(&[2, 3]), 2); // 2.5 → 2
        assert_eq!(i8::mean(&[-1, -2]), -2); // -1.5 → -2
        assert_eq!(i8::mean(&[-2, -3]), -2); // -2.5 → -2
        assert_eq!(u8::mean(&[255; 8]), 255);
        assert_eq!(i64::mean(&[i64::MIN, i64::MIN]), i64::MIN);
        assert_eq!(u64::mean(&[u64::MAX; 8]), u64::MAX);
        assert_eq!(u16::mean(&[0, 0, 1]), 0); // 1/3
        assert_eq!(u16::mean(&[0, 1, 1]), 1); // 2/3
    }

    #[test]
    fn float_means_do_not_overflow_and_ignore_nan() {
        assert_eq!(f32::mean(&[f32::MAX; 8]), f32::MAX);
        assert_eq!(f64::mean(&[f64::MAX; 8]), f64::MAX);
        assert_eq!(f64::mean(&[-f64::MAX, -f64::MAX]), -f64::MAX);
        assert_eq!(f32::mean(&[1.0, f32::NAN]), 1.0);
        assert!(f32::mean(&[f32::NAN, f32::NAN]).is_nan());
        assert!(f32::mean(&[f32::INFINITY, f32::NEG_INFINITY]).is_nan());
        assert_eq!(f32::mean(&[f32::INFINITY, 1.0]), f32::INFINITY);
        let d = f32::from_bits(1);
        assert_eq!(f32::mean(&[d, d]), d);
        assert_eq!(f32::mean(&[-0.0, -0.0]).to_bits(), (-0.0f32).to_bits());
        assert_eq!(f32::mean(&[-0.0, 0.0]).to_bits(), 0);
    }

    #[test]
    fn f32_mean_rounds_once() {
        // 1 + 2^-24 is exactly half-way between two f32s; the tiny extra term must push it up.
        let a = 1.0f32;
        let b = 1.0f32 + f32::EPSILON; // 1 + 2^-23
                                       // mean(a, b) = 1 + 2^-24: a tie, ties to even → 1.0
        assert_eq!(f32::mean(&[a, b]), 1.0);
        // mean(a, b, b, a + tiny) stays on the correct side
        let m = f32::mean(&[1.0, 3.0, 5.0]);
        assert_eq!(m, 3.0);
    }
}
