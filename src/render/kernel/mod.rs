//! The sample kernel: values and gradients of up to eight consecutive samples of one ray, and
//! nothing else, with a scalar and an AVX2 implementation behind one interface ([`Kernel`]),
//! chosen once per frame ([`choose`]). What a mode makes of the samples (TF lookup, maximum,
//! first hit, compositing) is in its integrator ([`super::integrators`]); shading is written
//! once over [`super::lanes`], for one lane and for the 8-wide kernel's vectors of four.
//!
//! Both implementations perform the same IEEE operations in the same order for every lane
//! (positions `o + d·t`, clamping, the seven lerps of the trilinear stencil, the central
//! differences), without fused multiply-adds; the marcher ([`super::march`]) and the folds are
//! shared. So an image is the same to the bit with either kernel; only how the lanes are
//! computed differs.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod lane_math;
pub mod lanewise;

use super::geometry::{add, scale, V3};
use super::lanes::Lanes;
use super::volume::LevelView;
use super::voxel::Voxel;

/// One ray in index space as the marcher walks it: origin, direction, jitter, step and the
/// parameter past which no sample is taken.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    /// Origin (index space).
    pub oi: V3,
    /// Direction (index space).
    pub di: V3,
    /// `1/di` per axis ([`super::geometry::inv_dir`]).
    pub inv: V3,
    /// Jitter: samples sit at `t_k = (k + u)·step`.
    pub u: f64,
    /// Step (ray parameter).
    pub step: f64,
    /// Last ray parameter sampled.
    pub t1: f64,
}

impl Ray {
    /// Index-space position at ray parameter `t` (the marcher's `o + d·t`).
    #[inline(always)]
    pub fn at(&self, t: f64) -> V3 {
        add(self.oi, scale(self.di, t))
    }
}

/// The brick a batch reads: its voxels, strides, local-index offset and grid position.
pub struct BrickView<'a, T> {
    /// Voxels incl. ghost, x fastest.
    pub vox: &'a [T],
    /// Row stride.
    pub sy: usize,
    /// Plane stride.
    pub sz: usize,
    /// Local index of voxel `i` is `i − off`.
    pub off: [i64; 3],
    /// Brick grid coordinates.
    pub g: [i64; 3],
}

/// Up to eight consecutive samples `k … k + n − 1` of one ray, all in one brick.
#[derive(Clone, Copy)]
pub struct Batch<S> {
    /// Index of lane 0's sample (`t = (k + u)·step`).
    pub k: i64,
    /// Leading lanes that are samples of the ray in the brick.
    pub n: usize,
    /// Bits of the lanes (< n) that count: in a cell the occupancy grid samples and (floats)
    /// not NaN. The others contribute nothing in any mode.
    pub keep: u32,
    /// Ray parameters.
    pub t: [f64; 8],
    /// Trilinear values (0 for lanes not read).
    pub v: [f32; 8],
    /// The kernel's stencil positions and fractions (for gradients).
    pub st: S,
}

impl<S> Batch<S> {
    /// Whether lane `j` counts.
    #[inline(always)]
    pub fn kept(&self, j: usize) -> bool {
        (self.keep >> j) & 1 != 0
    }
}

/// The sample kernel for voxel type `T` over one level view.
pub trait Kernel<T: Voxel>: Copy {
    /// Per-lane stencil data kept for gradients.
    type Stencil: Copy;
    /// The f64 lanes batch arithmetic outside the kernel (shading, [`crate::lanes`]) runs in
    /// alongside this kernel: one lane for the scalar kernel, four for the 8-wide one.
    type Lanes: Lanes;
    /// The level sampled.
    fn view(&self) -> &LevelView;
    /// An empty batch.
    fn batch(&self) -> Batch<Self::Stencil>;
    /// Samples `k … k + 7` of `r` while they lie before the ray's end and in brick `c` (the
    /// first `sure` of them are known to be in it): sets `b`'s lanes, `n` and `keep`.
    fn sample(&self, r: &Ray, k: i64, c: &BrickView<T>, sure: i64, b: &mut Batch<Self::Stencil>);
    /// Index-space central differences (±1 voxel, halved, in f64; a non-finite one gives 0)
    /// at the lanes in `lanes` (other lanes: anything).
    fn gradients(
        &self,
        r: &Ray,
        c: &BrickView<T>,
        b: &Batch<Self::Stencil>,
        lanes: u32,
    ) -> [[f64; 8]; 3];
}

/// The 8-wide kernel of this architecture.
#[cfg(target_arch = "x86_64")]
pub type Wide<'v> = avx2::Avx2<'v>;

/// No 8-wide kernel on this architecture (no value of it exists).
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy)]
pub enum Wide<'v> {
    #[doc(hidden)]
    Never(std::convert::Infallible, std::marker::PhantomData<&'v ()>),
}

/// The frame's kernel, chosen here and nowhere else: the 8-wide kernel when `allowed` (the plan
/// asks for it and the mode may use it on `view`) and this CPU and `view` suit it; `None`: the
/// scalar kernel ([`lanewise::Lanewise`]).
pub fn choose(view: &LevelView, allowed: bool) -> Option<Wide<'_>> {
    #[cfg(target_arch = "x86_64")]
    {
        if allowed {
            return avx2::Avx2::new(view);
        }
        None
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (view, allowed);
        None
    }
}
