//! Image comparison for CI (`volbrick compare`): PNG / OpenEXR loading, metrics, pass/fail
//! checks against thresholds, and a false-colour diff image.
//!
//! Call order: [`raster::load`] both files → [`compare_rasters`] (harmonizes channels and
//! domain, computes the metrics the checks need plus the cheap ones) → optionally
//! [`diff::render`] + [`diff::write_png_atomic`] from [`Comparison::stats`]. See
//! `docs/compare.md` for the rules (domains, alpha, NaN, SSIM window).
#![deny(missing_docs)]

pub mod diff;
pub mod flip;
pub mod metrics;
pub mod raster;
#[cfg(test)]
mod tests;

use metrics::{DiffStats, SsimWindow};
use raster::{Domain, Mismatch, Raster};
use std::path::PathBuf;

/// Errors that stop a comparison (the CLI maps them to exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Neither a PNG nor an OpenEXR signature at the start of the file.
    #[error("{0}: not a PNG or OpenEXR file (unrecognized signature)")]
    UnknownFormat(PathBuf),
    /// The file is damaged or uses an unsupported feature.
    #[error("{path}: {msg}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the header field where it applies.
        msg: String,
    },
    /// The header declares an image over [`raster::MAX_IMAGE_DIM`] / [`raster::MAX_IMAGE_SAMPLES`].
    #[error("{path}: image {width}×{height} with {channels} channels exceeds the size limit")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Header width.
        width: u64,
        /// Header height.
        height: u64,
        /// Header channel count.
        channels: u64,
    },
    /// SSIM was asked for but the images have no `Y` or `R,G,B` channels.
    #[error("ssim needs a Y channel or R,G,B channels; the images have {0}")]
    NoLuminance(String),
    /// FLIP was asked for but the images have no `Y` or `R,G,B` channels.
    #[error("flip needs a Y channel or R,G,B channels; the images have {0}")]
    NoColour(String),
    /// The diff output exists and `--force` was not given.
    #[error("{0}: already exists (use --force to overwrite)")]
    Exists(PathBuf),
}

/// A metric `compare` can check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// Root mean square of sample differences (lower is better).
    Rmse,
    /// Largest absolute sample difference (lower is better).
    MaxAbs,
    /// Mean absolute sample difference (lower is better).
    MeanAbs,
    /// Peak signal-to-noise ratio in dB, peak 1 (higher is better).
    Psnr,
    /// Mean SSIM of luminance (higher is better).
    Ssim,
    /// Fraction of pixels whose largest channel difference exceeds the pixel tolerance (lower
    /// is better).
    Fraction,
    /// Mean ꟻLIP error (NVIDIA's perceptual difference, LDR, in `[0, 1]`; lower is better);
    /// computed only when checked. See [`flip`].
    Flip,
}

impl Metric {
    /// Every metric, in report order.
    pub const ALL: [Metric; 7] = [
        Metric::Rmse,
        Metric::MaxAbs,
        Metric::MeanAbs,
        Metric::Psnr,
        Metric::Ssim,
        Metric::Fraction,
        Metric::Flip,
    ];

    /// The command-line / JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Rmse => "rmse",
            Metric::MaxAbs => "max-abs",
            Metric::MeanAbs => "mean-abs",
            Metric::Psnr => "psnr",
            Metric::Ssim => "ssim",
            Metric::Fraction => "fraction",
            Metric::Flip => "flip",
        }
    }

    /// The shorthand flag of `compare` (without `--`) and suite-file key of a check on this
    /// metric: `max-rmse`, `max-abs`, `max-mean-abs`, `min-psnr`, `min-ssim`, `max-fraction`,
    /// `max-flip`.
    pub fn check_key(self) -> &'static str {
        match self {
            Metric::Rmse => "max-rmse",
            Metric::MaxAbs => "max-abs",
            Metric::MeanAbs => "max-mean-abs",
            Metric::Psnr => "min-psnr",
            Metric::Ssim => "min-ssim",
            Metric::Fraction => "max-fraction",
            Metric::Flip => "max-flip",
        }
    }

    /// True when the threshold is a minimum (`psnr`, `ssim`), false when it is a maximum.
    pub fn higher_is_better(self) -> bool {
        matches!(self, Metric::Psnr | Metric::Ssim)
    }

    /// The threshold used when none is given: the value for identical images.
    pub fn identical_value(self) -> f64 {
        match self {
            Metric::Psnr => f64::INFINITY,
            Metric::Ssim => 1.0,
            _ => 0.0,
        }
    }
}

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown metric `{s}` (expected rmse, max-abs, mean-abs, psnr, ssim, fraction or flip)")
            })
    }
}

/// One pass/fail condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Check {
    /// The metric.
    pub metric: Metric,
    /// Maximum (lower-is-better metrics) or minimum (`psnr`, `ssim`) allowed value.
    pub threshold: f64,
}

impl Check {
    /// A check from a shorthand key ([`Metric::check_key`], e.g. `max-rmse`) or a bare metric
    /// name (`flip`, `ssim`: the threshold is a maximum or minimum as for `--metric`). A NaN
    /// threshold is refused.
    pub fn from_key(key: &str, threshold: f64) -> Result<Check, String> {
        let metric = Metric::ALL
            .into_iter()
            .find(|m| m.check_key() == key || m.name() == key)
            .ok_or_else(|| {
                let keys: Vec<&str> = Metric::ALL.iter().map(|m| m.check_key()).collect();
                format!(
                    "unknown check `{key}` (expected {} or a metric name)",
                    keys.join(", ")
                )
            })?;
        if threshold.is_nan() {
            return Err(format!("{key}: threshold is NaN"));
        }
        Ok(Check { metric, threshold })
    }

    /// Whether `value` satisfies the check; NaN never does.
    pub fn passes(&self, value: f64) -> bool {
        if self.metric.higher_is_better() {
            value >= self.threshold
        } else {
            value <= self.threshold
        }
    }
}

/// How to compare.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Conditions that must all hold; empty means `rmse ≤ 0`.
    pub checks: Vec<Check>,
    /// Compare PNG colour channels in linear light (always so when a PNG meets an EXR).
    pub linear: bool,
    /// Per-pixel tolerance of the `fraction` metric.
    pub pixel_tolerance: f64,
    /// The SSIM window.
    pub ssim_window: SsimWindow,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            checks: Vec::new(),
            linear: false,
            pixel_tolerance: 0.0,
            ssim_window: SsimWindow::Gaussian11,
        }
    }
}

/// One metric's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricResult {
    /// The metric.
    pub metric: Metric,
    /// Its value.
    pub value: f64,
    /// The threshold, when the metric was checked.
    pub threshold: Option<f64>,
    /// Whether the check passed, when the metric was checked.
    pub pass: Option<bool>,
}

/// The result of comparing two harmonized images.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels compared, in order.
    pub channels: Vec<String>,
    /// Value domain used.
    pub domain: Domain,
    /// Every computed metric in [`Metric::ALL`] order (SSIM only when checked).
    pub metrics: Vec<MetricResult>,
    /// All checks passed.
    pub pass: bool,
    /// Difference statistics, including the per-pixel map for the diff image.
    pub stats: DiffStats,
    /// The per-pixel ꟻLIP error (row-major, `[0, 1]`), when `flip` was checked; the diff image
    /// is then its magma rendering ([`flip::magma`]).
    pub flip_map: Option<Vec<f32>>,
}

/// Either a comparison, or the reason the images cannot be compared (outside tolerance).
#[derive(Debug, Clone)]
pub enum Outcome {
    /// The images were compared.
    Compared(Comparison),
    /// Size or channel layout differ; counts as a failure.
    Mismatch(Mismatch),
}

impl Outcome {
    /// True when within tolerance.
    pub fn pass(&self) -> bool {
        matches!(self, Outcome::Compared(c) if c.pass)
    }
}

/// Compares two rasters under `opts`.
pub fn compare_rasters(
    mut reference: Raster,
    mut test: Raster,
    opts: &Options,
) -> Result<Outcome, CompareError> {
    let domain = match raster::harmonize(&mut reference, &mut test, opts.linear) {
        Ok(d) => d,
        Err(m) => return Ok(Outcome::Mismatch(m)),
    };
    let default_check = [Check {
        metric: Metric::Rmse,
        threshold: 0.0,
    }];
    let checks: &[Check] = if opts.checks.is_empty() {
        &default_check
    } else {
        &opts.checks
    };
    let stats = metrics::diff_stats(&reference, &test, opts.pixel_tolerance);
    let want_ssim = checks.iter().any(|c| c.metric == Metric::Ssim);
    let ssim = if want_ssim {
        let (lx, ly) = match (metrics::luminance(&reference), metrics::luminance(&test)) {
            (Some(x), Some(y)) => (x, y),
            _ => {
                return Err(CompareError::NoLuminance(
                    reference.channel_names().join(","),
                ))
            }
        };
        Some(metrics::ssim(
            &lx,
            &ly,
            reference.width,
            reference.height,
            opts.ssim_window,
        ))
    } else {
        None
    };
    let flip_map = if checks.iter().any(|c| c.metric == Metric::Flip) {
        let srgb = |r: &Raster| flip::srgb8(r, domain);
        match (srgb(&reference), srgb(&test)) {
            (Some(a), Some(b)) => Some(flip::error_map(&a, &b, reference.width, reference.height)),
            _ => return Err(CompareError::NoColour(reference.channel_names().join(","))),
        }
    } else {
        None
    };
    let mut results = Vec::new();
    for m in Metric::ALL {
        let value = match m {
            Metric::Rmse => stats.rmse(),
            Metric::MaxAbs => stats.max_abs,
            Metric::MeanAbs => stats.mean_abs(),
            Metric::Psnr => stats.psnr(),
            Metric::Fraction => stats.fraction(),
            Metric::Ssim => match ssim {
                Some(v) => v,
                None => continue,
            },
            Metric::Flip => match &flip_map {
                Some(map) => flip::mean(map),
                None => continue,
            },
        };
        let mine: Vec<&Check> = checks.iter().filter(|c| c.metric == m).collect();
        // Several thresholds for one metric: the strictest decides, and is the one reported.
        let strictest = mine.iter().copied().reduce(|a, b| {
            let a_stricter = if m.higher_is_better() {
                a.threshold >= b.threshold
            } else {
                a.threshold <= b.threshold
            };
            if a_stricter {
                a
            } else {
                b
            }
        });
        results.push(MetricResult {
            metric: m,
            value,
            threshold: strictest.map(|c| c.threshold),
            pass: strictest.map(|c| c.passes(value)),
        });
    }
    let pass = results.iter().all(|r| r.pass != Some(false));
    Ok(Outcome::Compared(Comparison {
        width: reference.width,
        height: reference.height,
        channels: reference.channel_names(),
        domain,
        metrics: results,
        pass,
        stats,
        flip_map,
    }))
}

/// Loads both files and compares them.
pub fn compare_files(
    reference: &std::path::Path,
    test: &std::path::Path,
    opts: &Options,
) -> Result<Outcome, CompareError> {
    let r = raster::load(reference)?;
    let t = raster::load(test)?;
    compare_rasters(r, t, opts)
}
