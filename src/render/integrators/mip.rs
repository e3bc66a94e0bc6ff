//! `mip`: maximum intensity projection through a window.

use super::{FrameCtx, PixelOut, PixelRay, RayIntegrator, Setup};
use crate::kernel::{Batch, BrickView, Kernel, Ray};
use crate::scene::ColourValues;
use crate::volume::LevelView;
use crate::voxel::Voxel;
use crate::RenderError;

/// Maximum intensity projection with a window `[lo, hi]`.
#[derive(Debug, Clone)]
pub struct Mip {
    /// Window.
    pub window: [f64; 2],
    /// What the window's output is ([`crate::scene::ColourValues::window_light`]).
    pub greys: ColourValues,
}

/// One ray of [`Mip`]: the largest value so far and where it first occurred.
pub struct MipRay {
    best: f32,
    bt: f64,
}

/// The kept lanes of `b` (−inf for the others) and their largest value (−inf when none): the
/// maximum reduction, here only, as a tree of maxima the compiler vectorises. The first lane
/// holding it ([`first_equal`]) is what a one-by-one scan with `v > best` finds.
#[inline(always)]
fn kept_max<S>(b: &Batch<S>) -> ([f32; 8], f32) {
    // `keep` has bits only below `n`
    let v: [f32; 8] = std::array::from_fn(|j| {
        if (b.keep >> j) & 1 != 0 {
            b.v[j]
        } else {
            f32::NEG_INFINITY
        }
    });
    let mx = |x: f32, y: f32| if x > y { x } else { y };
    let m4: [f32; 4] = std::array::from_fn(|i| mx(v[i], v[i + 4]));
    let m2 = [mx(m4[0], m4[2]), mx(m4[1], m4[3])];
    (v, mx(m2[0], m2[1]))
}

/// The first lane of `v` equal to `m` (lane 7 when none is).
fn first_equal(v: &[f32; 8], m: f32) -> usize {
    v.iter().position(|&x| x == m).unwrap_or(7)
}

impl RayIntegrator for Mip {
    type State<'s> = MipRay;
    /// A ray through the level box gives opaque black even without samples.
    const EMPTY_WITHOUT_SAMPLES: bool = false;
    /// A projection: layout four shows it in its own panel.
    const VIEW_3D: bool = false;

    fn setup(s: &Setup) -> Result<Mip, RenderError> {
        Ok(Mip {
            window: s.window,
            greys: s.scene.window_greys.unwrap_or_default(),
        })
    }

    fn may_contribute(&self, _min: f64, max: f64) -> bool {
        max > self.window[0]
    }

    fn simd_eligible(&self, view: &LevelView) -> bool {
        view.voxel_kind().is_some()
    }

    #[inline(always)]
    fn start(&self, _ctx: &FrameCtx, _ray: &PixelRay) -> MipRay {
        MipRay {
            best: f32::NEG_INFINITY,
            bt: f64::INFINITY,
        }
    }

    #[inline(always)]
    fn fold<T: Voxel, K: Kernel<T>>(
        &self,
        st: &mut MipRay,
        _ctx: &FrameCtx,
        _kern: &K,
        b: &Batch<K::Stencil>,
        _c: &BrickView<T>,
        _r: &Ray,
    ) -> bool {
        // the batch maximum over its kept lanes; when it beats the running maximum, its first
        // lane is where a one-by-one scan with `v > best` ends up
        // (the lane is looked for only then: a new maximum is rare along a ray)
        let (v, m) = kept_max(b);
        if m > st.best {
            let j = first_equal(&v, m);
            st.best = v[j];
            st.bt = b.t[j];
        }
        true
    }

    #[inline(always)]
    fn finish(&self, st: MipRay, _ctx: &FrameCtx, ray: &PixelRay) -> PixelOut {
        let (t0, t1) = ray.iv;
        if t0.is_nan() || t1.is_nan() || t0 > t1 {
            return PixelOut::EMPTY;
        }
        let window = self.window;
        let w = (window[1] - window[0]).max(f64::MIN_POSITIVE);
        let gval = if st.best.is_finite() {
            ((st.best as f64 - window[0]) / w).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let g = self.greys.window_light(gval);
        PixelOut {
            rgba: [g, g, g, 1.0],
            depth: if gval > 0.0 {
                st.bt as f32
            } else {
                f32::INFINITY
            },
            value: if gval > 0.0 { st.best } else { f32::NAN },
        }
    }
}
