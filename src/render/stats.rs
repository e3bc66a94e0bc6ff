//! What one frame did: the counters `--stats` prints.

/// What one frame did (printed by `--stats`).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameStats {
    /// Level rendered.
    pub level: usize,
    /// Bricks in that level.
    pub bricks_in_level: u64,
    /// Bricks outside the view frustum, clip planes or slice plane.
    pub culled: u64,
    /// Bricks skipped because they cannot contribute (TF / isovalue / window).
    pub skipped_empty: u64,
    /// Bricks the frame used (resident during the frame).
    pub touched: u64,
    /// Of those, already in the cache.
    pub cache_hits: u64,
    /// Bricks read from the source.
    pub read: u64,
    /// Bricks decoded (equal to `read`: the source decodes while reading).
    pub decoded: u64,
    /// Stored bytes read from the source.
    pub bytes_read: u64,
    /// Bricks evicted from the cache for this frame.
    pub evicted: u64,
    /// Passes over groups of screen tiles: 1 when the frame's bricks fit the cache; more when
    /// the frame is paged (each pass holds only the bricks its rays can meet).
    pub passes: u64,
    /// Bytes held by the cache after loading.
    pub cache_bytes: u64,
    /// Wall time of the frame (load + render), milliseconds.
    pub millis: u64,
    /// Of that, planning and making bricks resident, milliseconds.
    pub load_millis: u64,
    /// Whether the 8-wide path sampled the frame (`dvr`, `mip`, `iso`, `clearview` over u8,
    /// u16, i16 or f32 voxels on a CPU with AVX2; the image is the same to the bit either way).
    pub simd: bool,
    /// Pixels whose ray was traced: the others lie in tiles outside the screen rectangle of the
    /// level's sampled cells and take the empty pixel directly (their rays would sample nothing).
    pub rays: u64,
}
