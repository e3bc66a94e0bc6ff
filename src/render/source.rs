//! The renderer's view of a bricked volume: [`BrickSource`], implemented for every container
//! store (a `.vbk` file or an in-memory container) by [`super::container::ContainerSource`].

use super::RenderError;
use std::sync::Arc;

pub use super::voxel::Voxels;

use volbrick_pyramid::{Histogram1D, Histogram2D, Level};

/// Everything the renderer needs to know about a volume before reading bricks.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeInfo {
    /// Level-0 dims.
    pub dims: [u64; 3],
    /// 3×3 direction, row-major, column j = axis j.
    pub direction: [f64; 9],
    /// Value range of component 0 (NaN excluded).
    pub value_range: [f64; 2],
    /// Core edge of a brick.
    pub brick_size: u32,
    /// Ghost voxels on each side of a brick.
    pub ghost: u32,
    /// Levels, finest first.
    pub levels: Vec<Level>,
    /// Level-0 histogram, if known.
    pub histogram: Option<Histogram1D>,
    /// 2D histogram, if known.
    pub histogram2d: Option<Histogram2D>,
    /// What the components are ([`super::colour`]); `value_range` is that of the scalar
    /// channel (luminance of RGB, alpha of RGBA, component 0 otherwise).
    pub channels: super::colour::Channels,
}

/// Per-brick metadata (component 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrickMeta {
    /// Minimum of the core voxels (NaN excluded).
    pub min: f64,
    /// Maximum of the core voxels (NaN excluded).
    pub max: f64,
    /// True when some voxel is NaN.
    pub has_nan: bool,
    /// Bytes the source reads for this brick (stored length).
    pub stored_bytes: u64,
}

/// Random access to bricks of a multiresolution volume. Thread-safe: bricks are read in parallel.
pub trait BrickSource: Sync {
    /// Volume description.
    fn info(&self) -> &VolumeInfo;
    /// Metadata of brick `grid` of `level`, `None` when out of range.
    fn brick_meta(&self, level: usize, grid: [u32; 3]) -> Option<BrickMeta>;
    /// Component 0 of the brick as f32, x fastest, including the ghost layer, with the dims
    /// [`brick_dims`] gives.
    fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<f32>, RenderError>;
    /// The same voxels as [`BrickSource::read_brick`] in the type the renderer keeps resident
    /// (default: the f32 conversion).
    fn read_voxels(&self, level: usize, grid: [u32; 3]) -> Result<Voxels, RenderError> {
        Ok(Voxels::F32(Arc::new(self.read_brick(level, grid)?)))
    }
    /// Bytes per voxel that [`BrickSource::read_voxels`] and
    /// [`BrickSource::read_components`] keep resident (cache accounting).
    fn resident_voxel_bytes(&self) -> u64 {
        4
    }
    /// Every component of the brick as f32, interleaved (ghosts included, x fastest), for
    /// colour and two-component volumes ([`super::colour::Channels::needs_components`]);
    /// `None` (the default) otherwise.
    fn read_components(
        &self,
        _level: usize,
        _grid: [u32; 3],
    ) -> Result<Option<Arc<Vec<f32>>>, RenderError> {
        Ok(None)
    }
}

/// Voxel dims (incl. ghost) of brick `grid` on a level of `dims` (the plan's rule,
/// [`volbrick_pyramid::plan::stored_dims`]).
pub fn brick_dims(dims: [u64; 3], b: u32, ghost: u32, grid: [u32; 3]) -> [u64; 3] {
    volbrick_pyramid::plan::stored_dims(dims, b as u64, ghost as u64, grid)
}
