//! The offline CPU renderer behind `volbrick render`.
//!
//! Roles as in pbrt: a [`camera::Camera`] makes rays, a deterministic per-pixel sampler gives
//! each pixel its ray-start jitter, an [`integrator::Integrator`] (one enum variant per mode)
//! decides what happens along a ray, and the [`film::Film`] collects pixels and writes PNG/EXR.
//! Tiling and rayon parallelism live once in [`Renderer::render`]. Every pixel is computed
//! independently with no reduction across threads, so images are bit-identical for any thread
//! count.
//!
//! Per frame the renderer picks one level (LoD from the screen-space footprint), decides which
//! bricks the frame needs (inside the view frustum and clip planes, and able to contribute under
//! the transfer function / isovalue), loads the missing ones through a byte-capped cache, then
//! renders from the resident bricks only.
//!
//! Voxel values are component 0 converted to f32. NaN voxels are transparent: a sample whose
//! trilinear stencil has a NaN with non-zero weight is skipped by every mode.

#![allow(clippy::needless_range_loop)]

pub mod args;
#[cfg(target_arch = "x86_64")]
pub mod batch;
pub mod cache;
pub mod camera;
pub mod container;
pub mod cull;
pub mod error;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod layout;
pub mod plan;
pub mod renderer;
pub mod sampler;
pub mod scene;
pub mod source;
pub mod stats;
pub mod tf;
pub mod tf_file;
pub mod tiles;
pub mod volume;

#[cfg(test)]
use cache::evict_rank;
pub use cache::BrickCache;
pub use error::RenderError;
pub use plan::{FramePlan, MAX_FRAMES};
#[cfg(test)]
pub(crate) use renderer::batch_ok_on_this_cpu;
pub use renderer::Renderer;
pub use sampler::pixel_jitter;
#[cfg(test)]
pub(crate) use sampler::splitmix;
pub use stats::FrameStats;

#[cfg(test)]
mod tests;
