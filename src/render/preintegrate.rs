//! Pre-integrated 1D transfer functions (Engel, Kraus and Ertl 2001).
//!
//! A plain `dvr` ray looks the TF up at each sample, so a TF peak narrower than the value change
//! between two samples is hit or missed by chance. Pre-integration treats the segment between
//! two consecutive samples (front value `sf`, back value `sb`, length Δ) as a linear ramp of
//! values and integrates the TF over it: with the extinction `τ(s) = −ln(1 − α(s))` per Δ0,
//!
//! ```text
//! α(sf, sb) = 1 − exp(−(Δ/Δ0) · (F(sb) − F(sf)) / (sb − sf)),   F(s) = ∫ τ
//! C(sf, sb) = (K(sb) − K(sf)) / (F(sb) − F(sf)),                 K(s) = ∫ c·τ
//! ```
//!
//! `α` is the exact segment opacity; `C` is the extinction-weighted mean colour over the
//! segment (exact where the colour is constant across it; the order of emission inside one
//! segment is not resolved). These are the entries of Engel et al.'s 2D table over
//! (front value, back value) for the step in use, computed from their integral functions `F`
//! and `K` (which the paper uses to build the table): `F` and `K` are tabulated once per frame
//! at 4096 nodes over the TF's control-point span (Gauss–Legendre per node interval, split at
//! control points, so a peak between two nodes is integrated, not missed), linear outside it
//! (the TF is constant there), and each entry is evaluated when a sample needs it. That keeps
//! the table's exact value where a bilinearly interpolated N×N table would blur a thin peak
//! and costs no N² build per frame. For `|sb − sf|` under 1/1000 of a node interval the segment
//! is a point: `α = 1 − (1 − α(s))^(Δ/Δ0)` at the mean value, as for a plain sample.

use super::kernel::Batch;
use super::tf::Tf1d;

/// Opacities are capped here before taking `−ln(1 − α)`, so the extinction stays finite
/// (`τ ≤ 20.7` per Δ0: a segment of one Δ0 lets through 1e−9).
const ALPHA_CAP: f64 = 1.0 - 1e-9;

/// Nodes of the integral tables.
const NODES: usize = 4096;

/// A 1D TF pre-integrated for one step ratio Δ/Δ0.
#[derive(Debug, Clone)]
pub struct PreTf {
    tf: Tf1d,
    ratio: f64,
    lo: f64,
    hi: f64,
    /// Nodes per unit value (0 for a TF with one abscissa).
    inv: f64,
    /// `[F, Kr, Kg, Kb]` at each node, from `lo`.
    cum: Vec<[f64; 4]>,
    /// `[τ, c·τ]` below `lo` and above `hi` (the TF is constant there).
    below: [f64; 4],
    above: [f64; 4],
}

/// `[τ, c·τ]` of the TF at `s`.
fn density(tf: &Tf1d, s: f64) -> [f64; 4] {
    let (c, a) = tf.eval(s);
    let tau = -(-a.min(ALPHA_CAP)).ln_1p();
    [tau, c[0] * tau, c[1] * tau, c[2] * tau]
}

/// ∫ of [`density`] over `[a, b]`, where the TF is linear (4-point Gauss–Legendre).
fn integrate_piece(tf: &Tf1d, a: f64, b: f64) -> [f64; 4] {
    const X: [f64; 2] = [0.339_981_043_584_856, 0.861_136_311_594_053];
    const W: [f64; 2] = [0.652_145_154_862_546, 0.347_854_845_137_454];
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    let mut out = [0.0; 4];
    for i in 0..2 {
        for s in [m - h * X[i], m + h * X[i]] {
            let d = density(tf, s);
            for k in 0..4 {
                out[k] += W[i] * h * d[k];
            }
        }
    }
    out
}

impl PreTf {
    /// Pre-integrates `tf` for segments of `ratio` = Δ/Δ0.
    pub fn new(tf: &Tf1d, ratio: f64) -> PreTf {
        let p = tf.points();
        let (lo, hi) = (p[0].value, p[p.len() - 1].value);
        let below = density(tf, lo);
        let above = density(tf, hi);
        let (inv, cum) = if hi > lo {
            let h = (hi - lo) / (NODES - 1) as f64;
            let node = |i: usize| {
                if i + 1 == NODES {
                    hi
                } else {
                    lo + i as f64 * h
                }
            };
            let mut cum = Vec::with_capacity(NODES);
            let mut acc = [0.0f64; 4];
            cum.push(acc);
            let mut next_cp = 0;
            for i in 0..NODES - 1 {
                let (a, b) = (node(i), node(i + 1));
                // split the interval at the control points inside it (the TF's kinks)
                let mut x = a;
                while next_cp < p.len() && p[next_cp].value <= a {
                    next_cp += 1;
                }
                while next_cp < p.len() && p[next_cp].value < b {
                    let c = p[next_cp].value;
                    let d = integrate_piece(tf, x, c);
                    (0..4).for_each(|k| acc[k] += d[k]);
                    x = c;
                    next_cp += 1;
                }
                let d = integrate_piece(tf, x, b);
                (0..4).for_each(|k| acc[k] += d[k]);
                cum.push(acc);
            }
            (1.0 / h, cum)
        } else {
            (0.0, vec![[0.0; 4]])
        };
        PreTf {
            tf: tf.clone(),
            ratio,
            lo,
            hi,
            inv,
            cum,
            below,
            above,
        }
    }

    /// `[F, K]` at `s` (linear between nodes, and outside the span).
    #[inline(always)]
    fn cum_at(&self, s: f64) -> [f64; 4] {
        if s <= self.lo {
            let d = s - self.lo;
            return std::array::from_fn(|k| self.below[k] * d);
        }
        let last = self.cum.len() - 1;
        if s >= self.hi {
            let d = s - self.hi;
            let c = self.cum[last];
            return std::array::from_fn(|k| c[k] + self.above[k] * d);
        }
        let x = (s - self.lo) * self.inv;
        let i = (x as usize).min(last.saturating_sub(1));
        let f = x - i as f64;
        let (a, b) = (self.cum[i], self.cum[(i + 1).min(last)]);
        std::array::from_fn(|k| a[k] + (b[k] - a[k]) * f)
    }

    /// Colour and opacity of the segment from value `sf` to `sb` (finite values).
    #[inline]
    pub fn segment(&self, sf: f64, sb: f64) -> ([f64; 3], f64) {
        let d = sb - sf;
        let width = if self.inv > 0.0 { 1e-3 / self.inv } else { 0.0 };
        if d.is_nan() || d.abs() <= width {
            let (c, a) = self.tf.eval(0.5 * (sf + sb));
            let a = -(self.ratio * (-a.min(ALPHA_CAP)).ln_1p()).exp_m1();
            return (c, a);
        }
        let (f, b) = (self.cum_at(sf), self.cum_at(sb));
        let tau = (b[0] - f[0]) / d;
        if tau.is_nan() || tau <= 0.0 {
            return ([0.0; 3], 0.0);
        }
        let a = -(-self.ratio * tau).exp_m1();
        let c = std::array::from_fn(|k| ((b[k + 1] - f[k + 1]) / d / tau).clamp(0.0, 1.0));
        (c, a)
    }

    /// Whether a segment with both values in `[min, max]` can have opacity (`F` is monotone).
    pub fn any_opacity(&self, min: f64, max: f64) -> bool {
        if min > max {
            return false;
        }
        let (lo, hi) = (min.max(self.lo), max.min(self.hi));
        (min < self.lo && self.below[0] > 0.0)
            || (max > self.hi && self.above[0] > 0.0)
            || (lo <= hi && {
                // the nodes around [lo, hi]: F rises over a node interval where τ > 0 anywhere
                let n = self.cum.len() - 1;
                let idx = |v: f64| ((v - self.lo) * self.inv).clamp(0.0, n as f64);
                let (a, b) = (idx(lo).floor() as usize, (idx(hi).ceil() as usize).min(n));
                self.cum[b.max(a)][0] > self.cum[a][0]
                    || density(&self.tf, lo)[0] > 0.0
                    || density(&self.tf, hi)[0] > 0.0
            })
    }

    /// The rows `[r, g, b, α]` of a batch's kept lanes (zeros for the others), each the segment
    /// from the ray's previous sample to it; `prev` is the ray's last kept sample (index,
    /// value), carried across batches. Where the previous sample was not taken (the ray's first
    /// sample, or one after skipped cells or a NaN) the segment is a point at the sample.
    #[inline]
    pub fn rows<S>(&self, prev: &mut (i64, f32), b: &Batch<S>) -> [[f32; 4]; 8] {
        let mut e = [[0f32; 4]; 8];
        let (mut pk, mut pv) = *prev;
        for j in 0..b.n {
            if !b.kept(j) {
                continue;
            }
            let k = b.k + j as i64;
            let v = b.v[j];
            let front = if pk == k - 1 { pv } else { v };
            let (c, a) = self.segment(front as f64, v as f64);
            e[j] = [c[0] as f32, c[1] as f32, c[2] as f32, a as f32];
            (pk, pv) = (k, v);
        }
        *prev = (pk, pv);
        e
    }
}

#[cfg(test)]
mod tests {
    use super::super::tf::{correct_opacity, ControlPoint};
    use super::*;

    fn peak(at: f64, half: f64, opacity: f64) -> Tf1d {
        let cp = |value, opacity| ControlPoint {
            value,
            color: [1.0, 1.0, 1.0],
            opacity,
        };
        Tf1d::new(vec![
            cp(0.0, 0.0),
            cp(at - half, 0.0),
            cp(at, opacity),
            cp(at + half, 0.0),
            cp(255.0, 0.0),
        ])
        .unwrap()
    }

    /// A point segment is the plain opacity correction; a segment over a whole triangular peak
    /// has the closed-form extinction integral.
    #[test]
    fn segments_match_closed_forms() {
        let tf = peak(100.0, 0.5, 0.6);
        let p = PreTf::new(&tf, 0.5);
        let (_, a) = p.segment(100.0, 100.0);
        assert!((a - correct_opacity(0.6, 0.5)).abs() < 1e-12, "{a}");
        // ∫ −ln(1 − α) over a triangle of height A, half-width w: 2w·φ(A)/A with
        // φ(a) = (1 − a)ln(1 − a) + a
        let phi = |a: f64| (1.0 - a) * (-a).ln_1p() + a;
        let integral = 2.0 * 0.5 * phi(0.6) / 0.6;
        for (sf, sb) in [(90.0, 110.0), (110.0, 90.0), (99.0, 105.0), (0.0, 255.0)] {
            let (c, a) = p.segment(sf, sb);
            let want = 1.0 - (-0.5 * integral / (sb - sf).abs()).exp();
            assert!(
                (a - want).abs() < 1e-9 * want.max(1e-3),
                "{sf}..{sb}: {a} vs {want}"
            );
            assert!((c[0] - 1.0).abs() < 1e-9);
        }
        // beyond the span the TF is constant: zero here
        assert_eq!(p.segment(-50.0, -10.0).1, 0.0);
        assert!(!p.any_opacity(0.0, 99.4) && p.any_opacity(99.0, 99.6));
        assert!(p.any_opacity(95.0, 105.0) && !p.any_opacity(101.0, 250.0));
    }
}
