//! The deterministic per-pixel sampler: each pixel's ray-start jitter depends only on its
//! coordinates (so images are the same for any thread count).

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `z`.
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Deterministic per-pixel jitter in [0, 1).
pub fn pixel_jitter(x: u32, y: u32) -> f64 {
    (splitmix(((y as u64) << 32) | x as u64) >> 11) as f64 / (1u64 << 53) as f64
}
