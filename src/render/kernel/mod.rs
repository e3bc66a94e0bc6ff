//! The sample kernel: values and gradients of up to eight consecutive samples of one ray, with
//! a scalar and an AVX2 implementation behind one interface ([`Kernel`]), chosen once per
//! frame (by the tiles, see [`super::tiles`]).
//!
//! Both implementations perform the same IEEE operations in the same order for every lane
//! (positions `o + d·t`, clamping, the seven lerps of the trilinear stencil, the table lookup,
//! the central differences, Blinn-Phong), without fused multiply-adds; the marcher
//! ([`super::march`]) and the folds ([`super::integrators`]) are shared. So an image is the same
//! to the bit with either kernel; only how the lanes are computed differs.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod scalar;

use super::geometry::{add, scale, V3};
use super::shading::RayShading;
use super::tf::TfLut;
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
pub struct Cur<'a, T> {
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
    /// The level sampled.
    fn view(&self) -> &LevelView;
    /// An empty batch.
    fn batch(&self) -> Batch<Self::Stencil>;
    /// Samples `k … k + 7` of `r` while they lie before the ray's end and in brick `c` (the
    /// first `sure` of them are known to be in it): sets `b`'s lanes, `n` and `keep`.
    fn sample(&self, r: &Ray, k: i64, c: &Cur<T>, sure: i64, b: &mut Batch<Self::Stencil>);
    /// Index-space central differences (±1 voxel, halved, in f64; a non-finite one gives 0)
    /// at the lanes in `lanes` (other lanes: anything).
    fn gradients(&self, r: &Ray, c: &Cur<T>, b: &Batch<Self::Stencil>, lanes: u32)
        -> [[f64; 8]; 3];
    /// [`TfLut::lookup`] of every kept lane as `[r, g, b, a]`; zeros for the other lanes.
    fn tf_rows(&self, lut: &TfLut, b: &Batch<Self::Stencil>) -> [[f32; 4]; 8];
    /// [`RayShading::shade`] of eight lanes (TF colours `e`, index-space gradients `gi`) when
    /// the kernel has a vector version for this shading; `None`: shade lane by lane.
    fn shade(&self, s: &RayShading, e: &[[f32; 4]; 8], gi: &[[f64; 8]; 3])
        -> Option<[[f64; 8]; 3]>;
    /// The largest value of the kept lanes (−inf when none) and the first lane holding it.
    fn kept_max(&self, b: &Batch<Self::Stencil>) -> (f32, usize);
    /// The first kept lane whose value is at or above `x` (compared in f64).
    fn first_at_or_above(&self, b: &Batch<Self::Stencil>, x: f64) -> Option<usize>;
}
