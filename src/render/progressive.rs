//! Progressive subframes (as in Tuvok): a sequence of renders from coarse to final, each a
//! complete image that can be shown while the next is computed.
//!
//! Subframe `i` of `n` is the scene coarsened `k = n − 1 − i` times: the image size divided by
//! `2^k` (rounded up, at least 1 pixel), the sampling rate divided by `2^k`, and a fixed level
//! moved `k` levels coarser (clamped to the coarsest); with `lod: "auto"` the smaller image's
//! larger pixel footprint picks the coarser level by itself. The last subframe is the scene
//! itself, so it is the plain render to the bit. Every subframe is an ordinary render, so each
//! is bit-identical for any thread count and across runs.
//!
//! Each subframe's error is estimated by its RMSE against the final subframe (premultiplied
//! linear RGBA, the units of `tradeoff`), the coarse image read at the final image's pixel
//! centres (nearest pixel): how far the picture shown is from the one the sequence ends on.

use super::film::Film;
use super::scene::{Lod, Scene};
use super::stats::FrameStats;
use super::volume_info::BrickSource;
use super::{RenderError, Renderer};

/// Subframes a progressive render writes unless told otherwise (three coarse ones and the
/// final).
pub const DEFAULT_SUBFRAMES: u32 = 4;

/// Most subframes of one progressive render (the coarsest is then 1/128 of the size).
pub const MAX_SUBFRAMES: u32 = 8;

/// Checks a subframe count (`--subframes`): 1 to [`MAX_SUBFRAMES`].
pub fn check_subframes(n: u32) -> Result<(), String> {
    if !(1..=MAX_SUBFRAMES).contains(&n) {
        return Err(format!(
            "progressive subframes {n} must be 1 to {MAX_SUBFRAMES}"
        ));
    }
    Ok(())
}

/// What one subframe was rendered with, and its estimated error.
#[derive(Debug, Clone, PartialEq)]
pub struct Subframe {
    /// Position in the sequence, 0 = coarsest.
    pub index: u32,
    /// Image size.
    pub size: [u32; 2],
    /// Samples per voxel of the rendered level.
    pub sampling_rate: f64,
    /// Level rendered.
    pub level: usize,
    /// Frame time.
    pub millis: u64,
    /// RMSE against the final subframe (0 for the final one).
    pub rmse_vs_final: f64,
}

/// The scene of subframe `i` of `n` for `levels` pyramid levels (see the module docs).
pub fn subframe_scene(scene: &Scene, i: u32, n: u32, levels: usize) -> Scene {
    let k = n.saturating_sub(1).saturating_sub(i);
    let mut s = scene.clone();
    if k == 0 {
        return s;
    }
    let f = 1u32 << k;
    let [w, h] = scene.image_size();
    s.size = Some([w.div_ceil(f).max(1), h.div_ceil(f).max(1)]);
    s.sampling_rate = Some(scene.sampling_rate.unwrap_or(1.0) / f as f64);
    if let Some(Lod::Level(l)) = scene.lod {
        s.lod = Some(Lod::Level(
            (l + k as usize).min(levels.saturating_sub(1)).max(l),
        ));
    }
    s
}

/// RMSE of `coarse` read at `fine`'s pixel centres (nearest pixel) against `fine`.
pub fn rmse_upsampled(coarse: &Film, fine: &Film) -> f64 {
    let (w, h) = (fine.width as u64, fine.height as u64);
    let mut e2 = 0.0;
    for y in 0..h {
        let cy = ((2 * y + 1) * coarse.height as u64 / (2 * h)) as u32;
        for x in 0..w {
            let cx = ((2 * x + 1) * coarse.width as u64 / (2 * w)) as u32;
            let (p, q) = (coarse.at(cx, cy), fine.at(x as u32, y as u32));
            for k in 0..4 {
                e2 += (p[k] as f64 - q[k] as f64).powi(2);
            }
        }
    }
    (e2 / (4 * w * h).max(1) as f64).sqrt()
}

/// Renders the `n` subframes of `scene` from `src` in order, coarse first, handing each film to
/// `each` as soon as it is rendered; returns what each was rendered with and its error against
/// the final one. Refuses turntables (`frames` > 1), the four-view layout and `slice`.
pub fn render(
    src: &dyn BrickSource,
    scene: &Scene,
    threads: usize,
    n: u32,
    mut each: impl FnMut(u32, &Film, &FrameStats) -> Result<(), RenderError>,
) -> Result<Vec<Subframe>, RenderError> {
    check_subframes(n).map_err(RenderError::Scene)?;
    if scene.frames.unwrap_or(1) > 1 {
        return Err(RenderError::Scene(
            "progressive rendering makes one frame: frames must be 1".into(),
        ));
    }
    if scene.layout == Some(super::scene::Layout::Four) {
        return Err(RenderError::Scene(
            "progressive rendering takes layout single, not four".into(),
        ));
    }
    if scene.mode == Some(super::scene::Mode::Slice) {
        return Err(RenderError::Scene(
            "progressive rendering is for the ray modes, not slice".into(),
        ));
    }
    let levels = src.info().plan.levels().len();
    let mut r = Renderer::new(src, threads, scene.cache_bytes())?;
    let mut films = Vec::with_capacity(n as usize);
    let mut subs = Vec::with_capacity(n as usize);
    for i in 0..n {
        let s = subframe_scene(scene, i, n, levels);
        let (film, st) = r.render(&s, 0, 1)?;
        each(i, &film, &st)?;
        subs.push(Subframe {
            index: i,
            size: [film.width, film.height],
            sampling_rate: s.sampling_rate.unwrap_or(1.0),
            level: st.level,
            millis: st.millis,
            rmse_vs_final: 0.0,
        });
        films.push(film);
    }
    let last = films.len() - 1;
    for (sub, film) in subs.iter_mut().zip(&films) {
        sub.rmse_vs_final = rmse_upsampled(film, &films[last]);
    }
    Ok(subs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subframe_scenes_coarsen_size_rate_and_level() {
        let sc = Scene {
            size: Some([100, 50]),
            sampling_rate: Some(2.0),
            lod: Some(Lod::Level(1)),
            ..Default::default()
        };
        let s0 = subframe_scene(&sc, 0, 4, 4);
        assert_eq!(s0.size, Some([13, 7]));
        assert_eq!(s0.sampling_rate, Some(0.25));
        assert_eq!(s0.lod, Some(Lod::Level(3)));
        assert_eq!(subframe_scene(&sc, 2, 4, 4).lod, Some(Lod::Level(2)));
        assert_eq!(subframe_scene(&sc, 3, 4, 4), sc);
        let f = |w, h, v: f32| Film {
            width: w,
            height: h,
            rgba: vec![[v; 4]; (w * h) as usize],
            depth: vec![0.0; (w * h) as usize],
            value: vec![0.0; (w * h) as usize],
        };
        assert!((rmse_upsampled(&f(2, 2, 0.5), &f(7, 5, 0.25)) - 0.25).abs() < 1e-12);
    }
}
