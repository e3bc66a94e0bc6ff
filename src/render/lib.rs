//! The offline CPU renderer behind `volbrick render`, along pbrt's lines.
//!
//! Per frame: [`frame_plan`] resolves the scene into a [`FramePlan`] (camera, level of detail,
//! [`frame_plan::Integrator`], sampling), [`cull`] picks the bricks the frame needs (inside the view
//! frustum and clip planes, or meeting the slice plane, and able to contribute under the
//! transfer function / isovalue), [`cache`] makes them resident under a byte cap (paging the
//! frame into passes over groups of tiles when they do not fit), and [`tiles`] renders the
//! 16×16 tiles in parallel with rayon, dispatching once per pass on the mode, the voxel type
//! ([`voxel`]) and the sample kernel. The [`film::Film`] collects the pixels and writes PNG/EXR.
//!
//! Along a ray: the [`camera::Camera`] makes it, the [`sampler`] gives its jitter, the marcher
//! ([`march`]) walks it through the resident bricks in batches of up to eight samples, the
//! kernel ([`kernel`]: scalar or AVX2, the same bits) computes their values and gradients, and
//! the mode's fold ([`integrators`], one file per mode) turns them into the pixel. `slice`
//! casts no rays ([`slice`]). Every pixel is computed independently with no reduction across
//! threads, so images are bit-identical for any thread count.
//!
//! Voxel values are the scalar channel converted to f32: component 0, or the luminance of RGB
//! and the alpha of RGBA volumes, whose colour [`colour`] adds. NaN voxels are transparent: a sample whose
//! trilinear stencil has a NaN with non-zero weight is skipped by every mode.

#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub mod cache;
pub mod camera;
pub mod colour;
pub mod container_source;
pub mod cull;
pub mod error;
pub mod frame_plan;
pub mod geometry;
pub mod integrators;
pub mod job;
pub mod kernel;
pub mod lanes;
pub mod layout;
pub mod march;
pub mod modes;
pub mod pixel;
pub mod preintegrate;
pub mod progressive;
pub mod renderer;
pub mod sampler;
pub mod scene;
pub mod scene_check;
pub mod shading;
pub mod slice;
pub mod stats;
pub mod target;
pub mod tf;
pub mod tf_file;
pub mod tiles;
pub mod volume;
pub mod volume_info;
pub mod voxel;

#[cfg(test)]
use cache::evict_rank;
pub use cache::BrickCache;
pub use error::RenderError;
pub use frame_plan::FramePlan;
pub use job::RenderOptions;
#[cfg(test)]
pub(crate) use renderer::simd_available as batch_ok_on_this_cpu;
pub use renderer::Renderer;
pub use sampler::pixel_jitter;
#[cfg(test)]
pub(crate) use sampler::splitmix;
pub use scene_check::{SceneError, MAX_FRAMES};
pub use stats::FrameStats;
pub use volbrick_film::{film, srgb};

#[cfg(test)]
mod tests;
