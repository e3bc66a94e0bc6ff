//! ꟻLIP (NVIDIA's perceptual image difference, LDR variant) through the `nv-flip` crate, which
//! builds NVIDIA's own C++ implementation.
//!
//! Inputs are 8-bit sRGB RGB, as LDR-ꟻLIP defines them: PNG code values as stored (16-bit PNGs
//! rounded to 8 bits), a grey `Y` channel copied to R, G and B, and linear values (EXR, or PNGs
//! under `--linear`) clamped to `[0, 1]` and sRGB-encoded. Alpha is ignored, as ꟻLIP does.
use super::raster::{Domain, FileKind, Raster};

/// Pixels per degree of visual angle: a 0.7 m wide 3840-pixel monitor seen from 0.7 m, the
/// default of NVIDIA's tools (≈ 67.02).
pub fn pixels_per_degree() -> f32 {
    nv_flip::pixels_per_degree(0.7, 3840.0, 0.7)
}

/// The raster as interleaved 8-bit sRGB RGB, or `None` without `Y` or `R,G,B` channels.
/// `domain` is the one [`super::raster::harmonize`] chose for it.
pub fn srgb8(r: &Raster, domain: Domain) -> Option<Vec<u8>> {
    let planes: [&[f32]; 3] = match (r.channel("R"), r.channel("G"), r.channel("B")) {
        (Some(cr), Some(cg), Some(cb)) => [&cr.data, &cg.data, &cb.data],
        _ => {
            let y = &r.channel("Y")?.data;
            [y, y, y]
        }
    };
    let encoded = matches!(r.kind, FileKind::Png { .. }) && domain == Domain::Encoded;
    let code = |v: f32| -> u8 {
        let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
        let e = if encoded {
            v
        } else {
            volbrick_film::srgb::encode(v)
        };
        (e * 255.0).round().clamp(0.0, 255.0) as u8
    };
    let mut out = Vec::with_capacity(r.pixels() * 3);
    for i in 0..r.pixels() {
        for p in planes {
            out.push(code(p[i]));
        }
    }
    Some(out)
}

/// The per-pixel ꟻLIP error of two `width × height` sRGB8 images (row-major, values in `[0, 1]`).
pub fn error_map(reference: &[u8], test: &[u8], width: usize, height: usize) -> Vec<f32> {
    let (w, h) = (width as u32, height as u32);
    let r = nv_flip::FlipImageRgb8::with_data(w, h, reference);
    let t = nv_flip::FlipImageRgb8::with_data(w, h, test);
    nv_flip::flip(r, t, pixels_per_degree()).to_vec()
}

/// Mean of an error map (summed in `f64`).
pub fn mean(map: &[f32]) -> f64 {
    if map.is_empty() {
        return 0.0;
    }
    map.iter().map(|&v| f64::from(v)).sum::<f64>() / map.len() as f64
}

/// The error map in NVIDIA's magma colour map, as ꟻLIP's tools draw it: interleaved RGB8.
pub fn magma(map: &[f32], width: usize, height: usize) -> Vec<u8> {
    let img = nv_flip::FlipImageFloat::with_data(width as u32, height as u32, map);
    img.apply_color_lut(&nv_flip::magma_lut()).to_vec()
}
