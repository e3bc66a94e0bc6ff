//! The sRGB transfer functions (IEC 61966-2-1), the one place for both directions: the film
//! encodes PNG output with [`encode`]; `compare` and `--tf-colors display` decode with
//! [`to_linear`], display greys and colour volumes with [`decode`].

/// Linear → sRGB transfer curve.
pub fn encode(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB → linear transfer curve in f64 (the inverse of [`encode`]).
pub fn decode(c: f64) -> f64 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB decoding: encoded value in `[0,1]` → linear light (computed in f64, rounded once).
pub fn to_linear(v: f32) -> f32 {
    decode(f64::from(v)) as f32
}

/// The 8-bit sRGB code of a linear value, `(encode(s)·255 + 0.5) as u8` (0 for NaN and
/// s ≤ 0, 255 for s ≥ 1), without a `powf` per value: the 255 f32 thresholds where the code
/// steps are found once by bisection over f32 bit patterns with [`encode`] itself, and a value
/// starts from the code of its bucket of 2^16 consecutive f32s and steps past at most a few
/// thresholds. `encode` is monotonic, so this is the formula's code for every f32
/// (`encoder8_equals_the_formula` checks every f32 near each threshold and a sweep of all).
pub struct Encoder8 {
    /// `thr[k]`: the smallest f32 in [0, 1] whose code is at least k (`thr[0]` = 0).
    thr: [f32; 256],
    /// The code of the lowest f32 of each bucket of 2^16 f32s in [0, 1].
    start: Vec<u8>,
}

/// [`Encoder8`]'s formula, the one its tables are built from.
fn code8(s: f32) -> u8 {
    (encode(s) * 255.0 + 0.5) as u8
}

impl Encoder8 {
    /// The tables (built on first use, about 8000 `encode` calls).
    pub fn get() -> &'static Encoder8 {
        static E: std::sync::OnceLock<Encoder8> = std::sync::OnceLock::new();
        E.get_or_init(|| {
            let one = 1.0f32.to_bits();
            let mut thr = [0f32; 256];
            for (k, t) in thr.iter_mut().enumerate().skip(1) {
                // smallest bit pattern b in [0, one] with code8(b) ≥ k (code8(1) = 255)
                let (mut lo, mut hi) = (0u32, one);
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    if (code8(f32::from_bits(mid)) as usize) < k {
                        lo = mid + 1;
                    } else {
                        hi = mid;
                    }
                }
                *t = f32::from_bits(lo);
            }
            let start = (0..=(one >> 16))
                .map(|i| {
                    let s = f32::from_bits(i << 16);
                    thr.iter().skip(1).take_while(|&&t| t <= s).count() as u8
                })
                .collect();
            Encoder8 { thr, start }
        })
    }

    /// The 8-bit code of `s` (see [`Encoder8`]).
    #[inline]
    pub fn code(&self, s: f32) -> u8 {
        if s.is_nan() || s <= 0.0 {
            return 0;
        }
        if s >= 1.0 {
            return 255;
        }
        let mut k = self.start[(s.to_bits() >> 16) as usize];
        while k < 255 && s >= self.thr[k as usize + 1] {
            k += 1;
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::{code8, Encoder8};

    /// Every f32 within 2^12 bit patterns of each threshold, every bucket edge, and every
    /// 61st f32 of [0, 1], plus NaN, ±0, negatives, 1 and above: the table's code is the
    /// formula's.
    #[test]
    fn encoder8_equals_the_formula() {
        let e = Encoder8::get();
        let one = 1.0f32.to_bits();
        let check = |b: u32| {
            let s = f32::from_bits(b);
            assert_eq!(e.code(s), code8(s), "f32 {s:e} (bits {b:#x})");
        };
        for t in e.thr.iter().skip(1) {
            let b = t.to_bits();
            for d in b.saturating_sub(4096)..=(b + 4096).min(one) {
                check(d);
            }
        }
        for i in 0..=(one >> 16) {
            check(i << 16);
            check((i << 16).saturating_sub(1));
        }
        for b in (0..=one).step_by(61) {
            check(b);
        }
        for s in [
            f32::NAN,
            -0.0,
            0.0,
            -1.0,
            1.0,
            1.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            let want = if s.is_nan() {
                0
            } else {
                code8(s.clamp(0.0, 1.0))
            };
            assert_eq!(e.code(s), want, "{s}");
        }
    }
}
