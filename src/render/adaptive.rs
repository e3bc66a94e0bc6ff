//! Adaptive step size (`dvr`, `adaptive_step: δ`): long steps in cells where the TF cannot
//! make much opacity, the frame's step everywhere else.
//!
//! Per cell of the occupancy grid, the skipping tables give the value range of the cell's
//! trilinear support, and the TF table bounds the opacity a sample there can have,
//! `α'_c = TfLut::max_opacity(range)` (per frame step Δ). Every sample a ray takes in the cell
//! then has opacity ≤ α'_c (a long step of m·Δ: ≤ 1 − (1 − α'_c)^m), and a chord through the
//! cell is at most `ℓ = √3 · cell · largest spacing` long, so whatever the cell adds to a ray,
//! sampled either way, lies in `[0, A_c]` with
//!
//! ```text
//! A_c = 1 − (1 − α'_c)^(ℓ/Δ + m)
//! ```
//!
//! (the samples of either spacing cover the chord plus at most one step). A cell with
//! `A_c ≤ δ` is *faint* and is sampled every `m = 4` steps (samples at `t_{k}`, `t_{k+4}`, …
//! of the frame's grid, opacity corrected for 4Δ), a long sample standing for the four fixed
//! samples from it on, all before the cell's exit; the fixed samples left before the exit and
//! everything after it are taken as with the fixed step. Writing the pixel as what lies before the cell, the cell, and what lies behind
//! it, the cell changes its own emission by at most `A_c` and the transmittance behind it by
//! at most `A_c`, so
//!
//! ```text
//! |pixel(adaptive) − pixel(fixed step)| ≤ 2 · Σ_{faint cells crossed} A_c ≤ 2 · n · δ
//! ```
//!
//! per channel, `n` the number of faint cells the ray crosses (at most the sum of the level's
//! cell counts per axis). Samples outside faint cells are the fixed-step ones, at the same
//! positions. `δ = 0` turns it off; it does not combine with pre-integration (the segments of
//! a pre-integrated ray are between consecutive samples of one step), which then wins.

use super::geometry::{ray_box, V3};
use super::kernel::{Batch, Cur, Kernel, Ray};
use super::plan::{FramePlan, Integrator};
use super::volume::LevelView;
use super::voxel::Voxel;

/// Steps of the frame's step that one sample in a faint cell stands for.
pub const LONG_STEP: i64 = 4;

/// Marks the faint cells of `view` for `plan` (nothing unless `dvr` with `adaptive_step` > 0
/// and without pre-integration).
pub fn mark_faint(view: &mut LevelView, plan: &FramePlan) {
    view.faint.clear();
    let Integrator::Dvr(d) = &plan.integrator else {
        return;
    };
    let delta = plan.adaptive_step;
    if delta.is_nan() || delta <= 0.0 || d.pre.is_some() || d.long.is_none() {
        return;
    }
    let g = &view.geom;
    let lmax = 3f64.sqrt() * view.cell as f64 * g.spacing.iter().fold(0.0f64, |a, &b| a.max(b));
    let exponent = lmax / plan.step + LONG_STEP as f64;
    let [cx, cy, cz] = view.cdims;
    let per = (view.b / view.cell) as usize;
    let mut faint = vec![false; cx * cy * cz];
    let mut any = false;
    for (bi, br) in view.bricks.iter().enumerate() {
        let Some(br) = br else { continue };
        let gx = bi % view.grid[0] as usize;
        let gy = (bi / view.grid[0] as usize) % view.grid[1] as usize;
        let gz = bi / (view.grid[0] as usize * view.grid[1] as usize);
        for lz in 0..br.cgrid[2] {
            for ly in 0..br.cgrid[1] {
                for lx in 0..br.cgrid[0] {
                    let [mn, mx] = br.cells[lx + br.cgrid[0] * (ly + br.cgrid[1] * lz)];
                    if mn.is_nan() || mx.is_nan() || mn > mx {
                        continue;
                    }
                    let a = d.lut.max_opacity(mn as f64, mx as f64) as f64;
                    let bound = -(exponent * (-a).ln_1p()).exp_m1();
                    if bound <= delta {
                        let (x, y, z) = (gx * per + lx, gy * per + ly, gz * per + lz);
                        faint[x + cx * (y + cy * z)] = true;
                        any = true;
                    }
                }
            }
        }
    }
    if any {
        view.faint = faint;
    }
}

/// At sample `k` of `r` in faint cell `c` of brick `cb`: one batch of long steps up to the
/// cell's exit, folded by `f`. `None` when no long sample lies before the exit (take the
/// ordinary batch); `Some(None)` when `f` stops the ray; `Some(Some(k'))`: go on at `k'`.
#[inline(always)]
pub(crate) fn long_batch<T: Voxel, K: Kernel<T>>(
    kern: &K,
    r: &Ray,
    k: i64,
    c: [i64; 3],
    cb: &Cur<T>,
    b: &mut Batch<K::Stencil>,
    f: &mut impl FnMut(&Batch<K::Stencil>, &Cur<T>, &Ray) -> bool,
) -> Option<Option<i64>> {
    let view = kern.view();
    let dims = view.geom.dims;
    let lo: V3 = std::array::from_fn(|a| match c[a] {
        0 => f64::NEG_INFINITY,
        x => (x * view.cell) as f64,
    });
    let hi: V3 = std::array::from_fn(|a| {
        let e = (c[a] + 1) * view.cell;
        if e >= dims[a] as i64 {
            f64::INFINITY
        } else {
            e as f64
        }
    });
    // the cell's exit (less a margin for rounding) or the ray's end
    let te = (ray_box(r.oi, r.di, r.inv, lo, hi).1 - 1e-3 * r.step).min(r.t1);
    let m = LONG_STEP;
    let r2 = Ray {
        step: r.step * m as f64,
        // (k / m + j + u2)·mΔ = (k + m·j + u)·Δ: the fixed grid's samples k, k + m, …
        u: (k.rem_euclid(m) as f64 + r.u) / m as f64,
        // a long sample stands for the m fixed samples from it on: all of them before te
        t1: te - (m - 1) as f64 * r.step,
        ..*r
    };
    let t = (k as f64 + r.u) * r.step;
    if t.is_nan() || r2.t1.is_nan() || t > r2.t1 {
        return None;
    }
    kern.sample(&r2, k.div_euclid(m), cb, 0, b);
    if b.n == 0 {
        return None;
    }
    if b.keep != 0 && !f(b, cb, &r2) {
        return Some(None);
    }
    Some(Some(k + m * b.n as i64))
}

impl LevelView {
    /// Whether cell `c` is faint ([`mark_faint`]); false when the frame has no faint cells.
    #[inline(always)]
    pub fn is_faint(&self, c: [i64; 3]) -> bool {
        if self.faint.is_empty() {
            return false;
        }
        let [cx, cy, _] = self.cdims;
        self.faint[c[0] as usize + cx * (c[1] as usize + cy * c[2] as usize)]
    }
}
