//! The metrics: per-sample difference statistics and SSIM.
use super::raster::Raster;

/// Absolute difference of two samples, with the NaN/infinity rules of `compare`:
/// equal values (including two equal infinities) and two NaNs differ by 0; a NaN against
/// anything else differs by `+∞`; otherwise `|a − b|` in `f64` (`+∞` when one side is infinite).
pub fn sample_diff(a: f32, b: f32) -> f64 {
    if a == b || (a.is_nan() && b.is_nan()) {
        0.0
    } else if a.is_nan() || b.is_nan() {
        f64::INFINITY
    } else {
        (f64::from(a) - f64::from(b)).abs()
    }
}

/// Statistics of the sample-wise differences of two harmonized rasters.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffStats {
    /// Samples compared (`pixels × channels`).
    pub samples: u64,
    /// Pixels compared.
    pub pixels: u64,
    /// Sum of absolute differences.
    pub sum_abs: f64,
    /// Sum of squared differences.
    pub sum_sq: f64,
    /// Largest absolute difference.
    pub max_abs: f64,
    /// Pixels whose largest channel difference exceeds the pixel tolerance.
    pub pixels_over: u64,
    /// Per pixel, the largest absolute channel difference (row-major; `+∞` for NaN mismatches).
    pub pixel_max: Vec<f64>,
}

impl DiffStats {
    /// Root mean square difference over all samples.
    pub fn rmse(&self) -> f64 {
        (self.sum_sq / self.samples as f64).sqrt()
    }
    /// Mean absolute difference over all samples.
    pub fn mean_abs(&self) -> f64 {
        self.sum_abs / self.samples as f64
    }
    /// Peak signal-to-noise ratio in dB with peak 1: `10·log10(1 / MSE)`; `+∞` when identical.
    pub fn psnr(&self) -> f64 {
        let mse = self.sum_sq / self.samples as f64;
        if mse == 0.0 {
            f64::INFINITY
        } else {
            -10.0 * mse.log10()
        }
    }
    /// Fraction of pixels whose largest channel difference exceeds the pixel tolerance.
    pub fn fraction(&self) -> f64 {
        self.pixels_over as f64 / self.pixels as f64
    }
}

/// Computes [`DiffStats`] of two rasters with identical size and channel list.
pub fn diff_stats(a: &Raster, b: &Raster, pixel_tolerance: f64) -> DiffStats {
    let n = a.pixels();
    let mut pixel_max = vec![0f64; n];
    let (mut sum_abs, mut sum_sq, mut max_abs) = (0f64, 0f64, 0f64);
    for (ca, cb) in a.channels.iter().zip(&b.channels) {
        for ((pm, &x), &y) in pixel_max.iter_mut().zip(&ca.data).zip(&cb.data) {
            let d = sample_diff(x, y);
            sum_abs += d;
            sum_sq += d * d;
            max_abs = max_abs.max(d);
            *pm = pm.max(d);
        }
    }
    let pixels_over = pixel_max.iter().filter(|&&d| d > pixel_tolerance).count() as u64;
    DiffStats {
        samples: (n * a.channels.len()) as u64,
        pixels: n as u64,
        sum_abs,
        sum_sq,
        max_abs,
        pixels_over,
        pixel_max,
    }
}

/// The SSIM window (Wang, Bovik, Sheikh, Simoncelli 2004).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SsimWindow {
    /// 11×11 circular-symmetric Gaussian, σ = 1.5, weights normalized to sum 1 (the paper's
    /// recommended window).
    Gaussian11,
    /// 8×8 uniform window (the paper's first, blocky variant).
    Box8,
}

impl SsimWindow {
    /// Normalized 1D weights; the 2D window is their outer product.
    pub fn weights(self) -> Vec<f64> {
        match self {
            SsimWindow::Box8 => vec![1.0 / 8.0; 8],
            SsimWindow::Gaussian11 => {
                let w: Vec<f64> = (0..11)
                    .map(|i| {
                        let x = f64::from(i) - 5.0;
                        (-x * x / (2.0 * 1.5 * 1.5)).exp()
                    })
                    .collect();
                let s: f64 = w.iter().sum();
                w.into_iter().map(|v| v / s).collect()
            }
        }
    }
    /// Name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            SsimWindow::Gaussian11 => "gaussian11",
            SsimWindow::Box8 => "box8",
        }
    }
}

/// SSIM constants for dynamic range L = 1: `C1 = (0.01 L)²`, `C2 = (0.03 L)²`.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// See [`SSIM_C1`].
pub const SSIM_C2: f64 = 0.03 * 0.03;

/// Luminance plane: the `Y` channel if present, else `0.2126 R + 0.7152 G + 0.0722 B`
/// (Rec. 709 weights, in the comparison domain). `None` when neither exists.
pub fn luminance(r: &Raster) -> Option<Vec<f64>> {
    if let Some(y) = r.channel("Y") {
        return Some(y.data.iter().map(|&v| f64::from(v)).collect());
    }
    let (cr, cg, cb) = (r.channel("R")?, r.channel("G")?, r.channel("B")?);
    Some(
        cr.data
            .iter()
            .zip(&cg.data)
            .zip(&cb.data)
            .map(|((&r, &g), &b)| {
                0.2126 * f64::from(r) + 0.7152 * f64::from(g) + 0.0722 * f64::from(b)
            })
            .collect(),
    )
}

/// SSIM of one window from its weighted moments.
fn ssim_from_moments(mx: f64, my: f64, exx: f64, eyy: f64, exy: f64) -> f64 {
    let vx = exx - mx * mx;
    let vy = eyy - my * my;
    let cxy = exy - mx * my;
    ((2.0 * mx * my + SSIM_C1) * (2.0 * cxy + SSIM_C2))
        / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2))
}

/// Mean SSIM of two luminance planes of `width × height`, over every window position that lies
/// fully inside the image (no padding). An image smaller than the window in either axis is
/// treated as one window covering the whole image with uniform weights.
///
/// Non-finite samples: where both planes hold the same non-finite value (or both NaN) the
/// samples are set to 0 in both; any other non-finite sample makes the result NaN.
pub fn ssim(x: &[f64], y: &[f64], width: usize, height: usize, window: SsimWindow) -> f64 {
    use rayon::prelude::*;
    use std::borrow::Cow;
    let (mut x, mut y) = (Cow::Borrowed(x), Cow::Borrowed(y));
    if x.iter().chain(y.iter()).any(|v| !v.is_finite()) {
        let (xm, ym) = (x.to_mut(), y.to_mut());
        for (a, b) in xm.iter_mut().zip(ym.iter_mut()) {
            if !a.is_finite() || !b.is_finite() {
                if a == b || (a.is_nan() && b.is_nan()) {
                    *a = 0.0;
                    *b = 0.0;
                } else {
                    return f64::NAN;
                }
            }
        }
    }
    let (x, y) = (&x[..], &y[..]);
    let w = window.weights();
    let k = w.len();
    if width < k || height < k {
        let n = x.len() as f64;
        let mut m = [0f64; 5];
        for (&a, &b) in x.iter().zip(y) {
            m[0] += a;
            m[1] += b;
            m[2] += a * a;
            m[3] += b * b;
            m[4] += a * b;
        }
        let m = m.map(|v| v / n);
        return ssim_from_moments(m[0], m[1], m[2], m[3], m[4]);
    }
    let ow = width - k + 1;
    let oh = height - k + 1;
    // Horizontally filtered moments [x, y, x², y², xy] of input row `row`, valid part only.
    let hfilter = |row: usize, q: &mut Vec<[f64; 5]>, out: &mut [[f64; 5]]| {
        let xr = &x[row * width..(row + 1) * width];
        let yr = &y[row * width..(row + 1) * width];
        q.clear();
        q.extend(
            xr.iter()
                .zip(yr)
                .map(|(&a, &b)| [a, b, a * a, b * b, a * b]),
        );
        out.fill([0.0; 5]);
        for (i, &wi) in w.iter().enumerate() {
            for (o, v) in out.iter_mut().zip(&q[i..i + ow]) {
                for j in 0..5 {
                    o[j] += wi * v[j];
                }
            }
        }
    };
    // Bands of output rows in parallel; each band keeps a ring of k filtered rows.
    const BAND: usize = 64;
    let bands = oh.div_ceil(BAND);
    let total: f64 = (0..bands)
        .into_par_iter()
        .map(|band| {
            let (y0, y1) = (band * BAND, ((band + 1) * BAND).min(oh));
            let mut ring = vec![[0f64; 5]; k * ow];
            let mut q = Vec::with_capacity(width);
            let mut acc = vec![[0f64; 5]; ow];
            for r in y0..y0 + k - 1 {
                let slot = r % k;
                hfilter(r, &mut q, &mut ring[slot * ow..(slot + 1) * ow]);
            }
            let mut sum = 0f64;
            for oy in y0..y1 {
                let newest = oy + k - 1;
                let slot = newest % k;
                hfilter(newest, &mut q, &mut ring[slot * ow..(slot + 1) * ow]);
                acc.fill([0.0; 5]);
                for (i, &wi) in w.iter().enumerate() {
                    let s = (oy + i) % k;
                    for (a, h) in acc.iter_mut().zip(&ring[s * ow..(s + 1) * ow]) {
                        for j in 0..5 {
                            a[j] += wi * h[j];
                        }
                    }
                }
                sum += acc
                    .iter()
                    .map(|m| ssim_from_moments(m[0], m[1], m[2], m[3], m[4]))
                    .sum::<f64>();
            }
            sum
        })
        .sum();
    total / (ow * oh) as f64
}
