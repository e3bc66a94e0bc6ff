//! `render --max-error E` and `render --budget N`: settings chosen from an error model
//! calibrated by a few cheap probe renders (docs/render.md, "Rendering to a target").
//!
//! The model, per level `L` of the pyramid and sampling rate `r` (samples per voxel of that
//! level): `RMSE(L, r) ≈ a_L + b_L / r`, against the converged image (level 0, a high rate), in
//! the units `tradeoff` and `compare` use (linear premultiplied RGBA). `b_L / r` is the
//! first-order sampling error of a ray integral; `a_L` is what the level's smoothing costs and
//! no rate can buy back. Probes: the scene at an eighth of the image size (at least 32 pixels a side), a probe reference at level 0
//! and rate 8 (×the scene's rate), and each of the three finest levels at rates 1/2, 1 and 2,
//! fitted by least squares (`a_L`, `b_L` ≥ 0). About 4 frames of work in all.
//!
//! The cost model is deterministic work units, never wall-clock time: `pixels × r × d_L`, with
//! `d_L` the level's diagonal in voxels (the most samples one ray can take there). Candidates
//! are the levels the probes fitted and rates 2^(k/2) from 1/2 to 16.
use super::film::Film;
use super::renderer::Renderer;
use super::scene::{Lod, Scene};
use super::RenderError;
use volbrick_compare::metrics::diff_stats;
use volbrick_compare::raster::Raster;

/// One level's fitted error curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LevelFit {
    /// The level.
    pub level: usize,
    /// Error no rate removes.
    pub a: f64,
    /// First-order coefficient: error at rate 1 minus `a`.
    pub b: f64,
    /// Diagonal of the level in voxels.
    pub diagonal: f64,
}

/// The settings chosen and what the model predicts for them.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Choice {
    /// Level chosen.
    pub level: usize,
    /// Sampling rate chosen.
    pub rate: f64,
    /// Predicted RMSE against the converged image.
    pub predicted: f64,
    /// Work units of the chosen settings.
    pub work: f64,
    /// False when no candidate met `--max-error`: the most accurate one was taken.
    pub met: bool,
    /// The fitted model.
    pub fits: Vec<LevelFit>,
}

impl Choice {
    /// The `--stats` line.
    pub fn stats_line(&self, goal: &str) -> String {
        let fits: Vec<String> = self
            .fits
            .iter()
            .map(|f| format!("L{}:a={:.3e},b={:.3e}", f.level, f.a, f.b))
            .collect();
        format!(
            "target {goal} level={} sampling_rate={} predicted_rmse={:.4e} work={:.4e} met={} model={}",
            self.level,
            self.rate,
            self.predicted,
            self.work,
            self.met as u8,
            fits.join(";")
        )
    }
}

/// Root mean square difference of two films' linear premultiplied RGBA: `compare`'s RMSE
/// ([`diff_stats`]) of the EXR images `render` would write, so a target means what `tradeoff`
/// and `compare` measure.
pub fn film_rmse(a: &Film, b: &Film) -> f64 {
    diff_stats(&Raster::from_film(a), &Raster::from_film(b), 0.0).rmse()
}

/// The probes' image sides are the image's divided by this (the same camera, so their rays
/// are an even subsample of the frame's): the RMSE over them estimates the frame's.
const PROBE_DIVISOR: u32 = 8;

/// ... but no side below this (or the image's own, if smaller).
const PROBE_MIN_SIDE: u32 = 32;

/// Rates each level is probed at (× the base rate 1).
const PROBE_RATES: [f64; 3] = [0.5, 1.0, 2.0];

/// Candidate rates 2^(k/2) from 1/2 to 16: never below the lowest probe (the first-order model
/// does not hold where thin features start to be missed; a coarser level is the cheaper
/// choice there).
fn candidates_rates() -> impl Iterator<Item = f64> {
    (-2..=8).map(|k| 2f64.powf(k as f64 / 2.0))
}

/// Calibrates the model on `src` and returns the scene with `lod` and `sampling_rate` set, and
/// the choice; the scene unchanged and `None` when it sets no target.
pub(crate) fn resolve(
    r: &mut Renderer,
    scene: &Scene,
) -> Result<(Scene, Option<Choice>), RenderError> {
    let (max_error, budget) = (scene.max_error, scene.budget);
    if max_error.is_none() && budget.is_none() {
        return Ok((scene.clone(), None));
    }
    let info = r.source().info();
    let [w, h] = scene.image_size();
    let mut probe = scene.clone();
    probe.max_error = None;
    probe.budget = None;
    probe.frames = None;
    let side = |n: u32| (n / PROBE_DIVISOR).max(PROBE_MIN_SIDE.min(n));
    probe.size = Some([side(w), side(h)]);
    let base = 1.0;
    let render = |r: &mut Renderer, level: usize, rate: f64| -> Result<Film, RenderError> {
        let mut s = probe.clone();
        s.lod = Some(Lod::Level(level));
        s.sampling_rate = Some(rate);
        Ok(r.render(&s, 0, 1)?.0)
    };
    let reference = render(r, 0, 8.0 * base)?;
    let levels = info.plan.levels().len().min(3);
    let diagonal = |level: usize| {
        let d = info.plan.levels()[level].dims.map(|x| x as f64);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    // each level's fit, probed when first needed
    let mut fitted: Vec<Option<LevelFit>> = vec![None; levels];
    let fit = |r: &mut Renderer,
               fitted: &mut Vec<Option<LevelFit>>,
               level: usize|
     -> Result<LevelFit, RenderError> {
        if let Some(f) = fitted[level] {
            return Ok(f);
        }
        // least squares of e = a + b·x, x = 1/rate, over the probe rates; a, b ≥ 0
        let mut pts = Vec::new();
        for rate in PROBE_RATES {
            let e = film_rmse(&render(r, level, rate * base)?, &reference);
            pts.push((1.0 / rate, e));
        }
        let n = pts.len() as f64;
        let (sx, se) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (sxx, sxe) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 * p.0, b + p.0 * p.1));
        let mut b = (n * sxe - sx * se) / (n * sxx - sx * sx);
        let mut a = (se - b * sx) / n;
        if b.is_nan() || b < 0.0 {
            b = 0.0;
            a = se / n;
        } else if a < 0.0 {
            a = 0.0;
            b = sxe / sxx;
        }
        let f = LevelFit {
            level,
            a,
            b,
            diagonal: diagonal(level),
        };
        fitted[level] = Some(f);
        Ok(f)
    };
    let pixels = w as f64 * h as f64;
    // (work, level, rate) of every candidate, level by level; the work needs no probe
    let cands: Vec<(f64, usize, f64)> = (0..levels)
        .flat_map(|l| candidates_rates().map(move |rate| (l, rate)))
        .map(|(l, rate)| (pixels * rate * diagonal(l), l, rate))
        .collect();
    // --max-error: the cheapest candidate predicted to meet it. Candidates are tried from the
    // least work up, a level probed only when one of its candidates is reached, so the levels
    // finer than needed are never probed; the choice is the one a search over every fitted
    // candidate makes (least work, then least predicted error, then the first).
    if let Some(e) = max_error {
        let mut works: Vec<f64> = cands.iter().map(|c| c.0).collect();
        works.sort_by(f64::total_cmp);
        works.dedup();
        for wk in works {
            let mut best: Option<(f64, f64, usize, f64)> = None;
            for &(cw, l, rate) in cands.iter().filter(|c| c.0 == wk) {
                let f = fit(r, &mut fitted, l)?;
                let p = f.a + f.b / rate;
                if p <= e && best.is_none_or(|b| p < b.1) {
                    best = Some((cw, p, l, rate));
                }
            }
            if let Some((work, predicted, level, rate)) = best {
                let fits = fitted.iter().flatten().copied().collect();
                return Ok(chosen(scene, level, rate, predicted, work, true, fits));
            }
        }
    }
    // otherwise every level is fitted
    for l in 0..levels {
        fit(r, &mut fitted, l)?;
    }
    let fits: Vec<LevelFit> = fitted.iter().flatten().copied().collect();
    let mut all: Vec<(f64, f64, usize, f64)> = Vec::new(); // (work, predicted, level, rate)
    for f in &fits {
        for rate in candidates_rates() {
            all.push((pixels * rate * f.diagonal, f.a + f.b / rate, f.level, rate));
        }
    }
    let pick = match (max_error, budget) {
        (Some(e), _) => {
            let met = all
                .iter()
                .filter(|c| c.1 <= e)
                .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
            match met {
                Some(&c) => (c, true),
                None => (
                    *all.iter()
                        .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.total_cmp(&y.0)))
                        .expect("candidates"),
                    false,
                ),
            }
        }
        (None, Some(n)) => {
            let fit = all
                .iter()
                .filter(|c| c.0 <= n)
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.total_cmp(&y.0)));
            match fit {
                Some(&c) => (c, true),
                None => {
                    let least = all.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
                    return Err(RenderError::Scene(format!(
                        "budget {n} work units is below the cheapest setting's {least:.0} \
                         (pixels × rate × level diagonal; docs/render.md)"
                    )));
                }
            }
        }
        (None, None) => unreachable!("a target is set"),
    };
    let ((work, predicted, level, rate), met) = pick;
    Ok(chosen(scene, level, rate, predicted, work, met, fits))
}

/// `scene` with the chosen level and rate, and the choice.
fn chosen(
    scene: &Scene,
    level: usize,
    rate: f64,
    predicted: f64,
    work: f64,
    met: bool,
    fits: Vec<LevelFit>,
) -> (Scene, Option<Choice>) {
    let mut out = scene.clone();
    out.max_error = None;
    out.budget = None;
    out.lod = Some(Lod::Level(level));
    out.sampling_rate = Some(rate);
    (
        out,
        Some(Choice {
            level,
            rate,
            predicted,
            work,
            met,
            fits,
        }),
    )
}
