//! `tf2d`: emission–absorption with a 2D transfer function over value and gradient magnitude,
//! optionally shaded.

use super::{Accum, FrameCtx, PixelOut, PixelRay, RayIntegrator, Setup};
use crate::geometry::{length, mat_vec};
use crate::kernel::{Batch, Cur, Kernel, Ray};
use crate::shading::{RayShading, Shading};
use crate::tf::{correct_opacity, Tf2d as Tf};
use crate::volume::LevelView;
use crate::voxel::Voxel;
use crate::RenderError;

/// Emission–absorption with a 2D TF.
#[derive(Debug, Clone)]
pub struct Tf2d {
    /// TF.
    pub tf: Tf,
    /// Optional shading.
    pub shading: Option<Shading>,
}

/// One ray of [`Tf2d`]: the accumulation and the ray's shading constants.
pub struct Tf2dRay<'s> {
    acc: Accum,
    rs: Option<RayShading<'s>>,
}

impl RayIntegrator for Tf2d {
    type State<'s> = Tf2dRay<'s>;

    fn setup(s: &Setup) -> Result<Tf2d, RenderError> {
        Ok(Tf2d {
            tf: match &s.scene.tf2d {
                Some(wg) => Tf {
                    widgets: wg.clone(),
                },
                None => Tf::from_histogram(s.info),
            },
            shading: s.sample_shading(),
        })
    }

    fn may_contribute(&self, min: f64, max: f64) -> bool {
        self.tf.may_be_visible(min, max)
    }

    fn simd_eligible(&self, _view: &LevelView) -> bool {
        false
    }

    #[inline(always)]
    fn start(&self, _ctx: &FrameCtx, ray: &PixelRay) -> Tf2dRay<'_> {
        Tf2dRay {
            acc: Accum::default(),
            rs: self.shading.as_ref().map(|s| s.for_ray(ray.d)),
        }
    }

    #[inline(always)]
    fn fold<T: Voxel, K: Kernel<T>>(
        &self,
        st: &mut Tf2dRay<'_>,
        ctx: &FrameCtx,
        kern: &K,
        b: &Batch<K::Stencil>,
        c: &Cur<T>,
        r: &Ray,
    ) -> bool {
        let mut lanes = 0u32;
        for j in 0..b.n {
            lanes |= ((b.kept(j) && !b.v[j].is_nan()) as u32) << j;
        }
        if lanes == 0 {
            return true;
        }
        let gi = kern.gradients(r, c, b, lanes);
        let m = &kern.view().geom.grad_to_world;
        for j in 0..b.n {
            if (lanes >> j) & 1 == 0 {
                continue;
            }
            let g = mat_vec(m, [gi[0][j], gi[1][j], gi[2][j]]);
            let (col, a) = self.tf.eval(b.v[j] as f64, length(g));
            if a > 0.0 {
                let a = correct_opacity(a, ctx.ratio);
                let col = match &st.rs {
                    Some(s) => s.shade(col, g),
                    None => col,
                };
                st.acc.add(col, a, b.t[j]);
            }
            if st.acc.t < ctx.epsilon {
                return false;
            }
        }
        true
    }

    #[inline(always)]
    fn finish(&self, st: Tf2dRay<'_>, _ctx: &FrameCtx, _ray: &PixelRay) -> PixelOut {
        st.acc.out()
    }
}
