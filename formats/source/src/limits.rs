//! Size limits checked before anything sized by a file is allocated.
//!
//! A header that claims more than these is rejected with [`SourceError::Limit`], so a corrupt or
//! hostile file (say 100000³ voxels) is an error, not an out-of-memory kill.
use crate::SourceError;
use std::path::Path;

/// Largest accepted number of voxels in one volume: 2^36 (64 Gi voxels, 128 GiB of u16).
pub const MAX_VOXELS: u64 = 1 << 36;
/// Largest accepted size of one axis.
pub const MAX_DIM: u64 = 1 << 24;
/// Largest accepted size of one z-slice in bytes (1 GiB): slabs are held in memory.
pub const MAX_SLICE_BYTES: u64 = 1 << 30;
/// Most components per voxel.
pub const MAX_COMPONENTS: u32 = 4;
/// Largest header a text-header reader will read before giving up (NRRD, MetaImage).
pub const MAX_TEXT_HEADER_BYTES: u64 = 1 << 20;

/// Checks dims against [`MAX_DIM`], [`MAX_VOXELS`] and [`MAX_SLICE_BYTES`] with overflow-safe
/// arithmetic.
pub fn check_volume(path: &Path, dims: [u64; 3], voxel_bytes: u64) -> Result<(), SourceError> {
    if let Some(&n) = dims.iter().find(|&&n| n > MAX_DIM) {
        return Err(SourceError::Limit {
            path: path.into(),
            message: format!("dims {dims:?}: axis size {n} exceeds the limit of {MAX_DIM}"),
        });
    }
    dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .filter(|&v| v <= MAX_VOXELS)
        .ok_or_else(|| SourceError::Limit {
            path: path.into(),
            message: format!(
                "dims {dims:?} claim more than the limit of {MAX_VOXELS} voxels (2^36)"
            ),
        })?;
    dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(voxel_bytes))
        .filter(|&v| v <= MAX_SLICE_BYTES)
        .ok_or_else(|| SourceError::Limit {
            path: path.into(),
            message: format!(
                "one z-slice of dims {dims:?} needs more than the limit of {MAX_SLICE_BYTES} bytes"
            ),
        })?;
    Ok(())
}
