//! `dvr`: emission–absorption with a 1D transfer function (tabulated for the frame's step),
//! optionally shaded.

use super::{Accum, FrameCtx, PixelOut, PixelRay, RayIntegrator, Setup};
use crate::geometry::mat_vec;
use crate::kernel::{Batch, Cur, Kernel, Ray};
use crate::preintegrate::PreTf;
use crate::shading::{RayShading, Shading};
use crate::tf::{Tf1d, TfLut};
use crate::volume::LevelView;
use crate::voxel::Voxel;
use crate::RenderError;

/// Emission–absorption with a 1D TF.
#[derive(Debug, Clone)]
pub struct Dvr {
    /// TF.
    pub tf: Tf1d,
    /// Optional shading.
    pub shading: Option<Shading>,
    /// The TF tabulated for the frame's step (opacity corrected for Δ/Δ0).
    pub lut: TfLut,
    /// The TF pre-integrated for the frame's step (`tf.preintegrate`), used instead of `lut`.
    pub pre: Option<Box<PreTf>>,
    /// The TF tabulated for the long step of faint cells (`adaptive_step`).
    pub long: Option<Box<TfLut>>,
}

/// One ray of [`Dvr`]: the accumulation and the ray's shading constants.
pub struct DvrRay<'s> {
    acc: Accum,
    rs: Option<RayShading<'s>>,
    /// The last kept sample (index, value): the front of the next pre-integrated segment.
    prev: (i64, f32),
}

impl RayIntegrator for Dvr {
    type State<'s> = DvrRay<'s>;

    fn setup(s: &Setup) -> Result<Dvr, RenderError> {
        let tf = s.tf1d()?;
        Ok(Dvr {
            lut: TfLut::new(&tf, s.ratio),
            pre: (s.scene.tf.preintegrate == Some(true))
                .then(|| Box::new(PreTf::new(&tf, s.ratio))),
            long: (s.adaptive_step > 0.0)
                .then(|| Box::new(TfLut::new(&tf, s.ratio * crate::adaptive::LONG_STEP as f64))),
            tf,
            shading: s.sample_shading(),
        })
    }

    fn may_contribute(&self, min: f64, max: f64) -> bool {
        match &self.pre {
            Some(p) => p.any_opacity(min, max),
            None => self.lut.any_opacity(min, max),
        }
    }

    fn simd_eligible(&self, view: &LevelView) -> bool {
        // shaded: the gradient stencil needs a ghost layer of 2
        view.voxel_kind().is_some() && (self.shading.is_none() || view.ghost >= 2)
    }

    #[inline(always)]
    fn start(&self, _ctx: &FrameCtx, ray: &PixelRay) -> DvrRay<'_> {
        DvrRay {
            acc: Accum::default(),
            rs: self.shading.as_ref().map(|s| s.for_ray(ray.d)),
            prev: (i64::MIN, 0.0),
        }
    }

    #[inline(always)]
    fn fold<T: Voxel, K: Kernel<T>>(
        &self,
        st: &mut DvrRay<'_>,
        ctx: &FrameCtx,
        kern: &K,
        b: &Batch<K::Stencil>,
        c: &Cur<T>,
        r: &Ray,
    ) -> bool {
        let e = match &self.pre {
            Some(p) => p.rows(&mut st.prev, b),
            // a batch of long steps in faint cells (`adaptive_step`) has its own step
            None => match &self.long {
                Some(long) if r.step != ctx.step => kern.tf_rows(long, b),
                _ => kern.tf_rows(&self.lut, b),
            },
        };
        let acc = &mut st.acc;
        let Some(s) = &st.rs else {
            for j in 0..b.n {
                // Accum::add without branches: a lane without opacity (or not kept: its row is
                // zero) changes nothing (T·(1 − 0) = T and c + 0·col = c exactly)
                let a = e[j][3] as f64;
                let w = acc.t * a;
                for k in 0..3 {
                    acc.c[k] += w * e[j][k] as f64;
                }
                acc.t *= 1.0 - a;
                if acc.t < 0.5 && acc.depth.is_infinite() {
                    acc.depth = b.t[j];
                }
                if acc.t < ctx.epsilon {
                    return false;
                }
            }
            return true;
        };
        let mut lit = 0u32;
        for j in 0..b.n {
            lit |= ((e[j][3] > 0.0) as u32) << j;
        }
        if lit == 0 {
            return true;
        }
        let gi = kern.gradients(r, c, b, lit);
        let shaded = kern.shade(s, &e, &gi);
        let m = &kern.view().geom.grad_to_world;
        for j in 0..b.n {
            let a = e[j][3];
            if a > 0.0 {
                let col = match &shaded {
                    Some(sc) => [sc[0][j], sc[1][j], sc[2][j]],
                    None => s.shade(
                        [e[j][0] as f64, e[j][1] as f64, e[j][2] as f64],
                        mat_vec(m, [gi[0][j], gi[1][j], gi[2][j]]),
                    ),
                };
                acc.add(col, a as f64, b.t[j]);
                if acc.t < ctx.epsilon {
                    return false;
                }
            }
        }
        true
    }

    #[inline(always)]
    fn finish(&self, st: DvrRay<'_>, _ctx: &FrameCtx, _ray: &PixelRay) -> PixelOut {
        st.acc.out()
    }
}
