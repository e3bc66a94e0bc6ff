//! The sRGB transfer functions (IEC 61966-2-1), the one place for both directions: the film
//! encodes PNG output with [`encode`]; `compare` and `--tf-colors display` decode with
//! [`to_linear`], display greys and colour volumes with [`decode`].

/// Linear → sRGB transfer curve.
pub fn encode(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB → linear transfer curve in f64 (the inverse of [`encode`]).
pub fn decode(c: f64) -> f64 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB decoding: encoded value in `[0,1]` → linear light (computed in f64, rounded once).
pub fn to_linear(v: f32) -> f32 {
    decode(f64::from(v)) as f32
}
