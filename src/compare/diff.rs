//! The visual diff image: per-pixel largest channel difference in false colour, written as an
//! 8-bit RGB PNG through a temporary file and a rename.
use super::CompareError;
use std::io::Write;
use std::path::Path;

/// Colour of pixels whose difference is not finite (a NaN against a number, or an infinity).
pub const NONFINITE_COLOUR: [u8; 3] = [255, 0, 255];

/// Ramp stops for `t` in `(0, 1]`: dark blue → light blue → green → yellow → red.
const RAMP: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.35],
    [0.0, 0.6, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
];

/// Colour of a difference `d` amplified by `scale`: black for exactly 0, otherwise the ramp at
/// `min(d·scale, 1)` (so the smallest nonzero difference is still visibly dark blue), and
/// [`NONFINITE_COLOUR`] for infinite differences.
pub fn colour(d: f64, scale: f64) -> [u8; 3] {
    if d == 0.0 {
        return [0, 0, 0];
    }
    if !d.is_finite() {
        return NONFINITE_COLOUR;
    }
    let t = (d * scale).clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let i = (t.floor() as usize).min(RAMP.len() - 2);
    let f = t - i as f64;
    let mut c = [0u8; 3];
    for (j, cj) in c.iter_mut().enumerate() {
        let v = RAMP[i][j] + (RAMP[i + 1][j] - RAMP[i][j]) * f;
        *cj = (v * 255.0).round() as u8;
    }
    c
}

/// The automatic amplification: `1 / (largest finite difference)`, or 1 when there is none.
pub fn auto_scale(pixel_max: &[f64]) -> f64 {
    let m = pixel_max
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0f64, f64::max);
    if m > 0.0 {
        1.0 / m
    } else {
        1.0
    }
}

/// The diff image of a comparison as interleaved RGB8: the ꟻLIP error map in magma when `flip`
/// was checked, else the false-colour largest channel difference ([`render`]) amplified by
/// `scale` (default [`auto_scale`]).
pub fn image(c: &super::Comparison, scale: Option<f64>) -> Vec<u8> {
    match &c.flip_map {
        Some(map) => super::flip::magma(map, c.width, c.height),
        None => {
            let s = scale.unwrap_or_else(|| auto_scale(&c.stats.pixel_max));
            render(&c.stats.pixel_max, s)
        }
    }
}

/// Renders the diff image as interleaved RGB8, row-major.
pub fn render(pixel_max: &[f64], scale: f64) -> Vec<u8> {
    pixel_max.iter().flat_map(|&d| colour(d, scale)).collect()
}

/// Writes an RGB8 PNG to `path` atomically: encoded into a temporary file beside it, flushed
/// and synced, then renamed over `path`. An existing `path` is an error unless `force`.
pub fn write_png_atomic(
    path: &Path,
    rgb: &[u8],
    width: usize,
    height: usize,
    force: bool,
) -> Result<(), CompareError> {
    use image::ImageEncoder;
    let io = |source| CompareError::Io {
        path: path.to_path_buf(),
        source,
    };
    let published = |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            CompareError::Exists(path.to_path_buf())
        } else {
            CompareError::Io {
                path: path.to_path_buf(),
                source: e,
            }
        }
    };
    volbrick_output::check_target(path, force).map_err(published)?;
    volbrick_output::remove_stale(path);
    let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => {
            return Err(CompareError::Invalid {
                path: path.to_path_buf(),
                msg: "diff image too large".into(),
            })
        }
    };
    if path.file_name().is_none() {
        return Err(CompareError::Invalid {
            path: path.to_path_buf(),
            msg: "not a file name".into(),
        });
    }
    let tmp = volbrick_output::beside(path, "tmp");
    let result = (|| {
        let file = volbrick_output::create(&tmp, 0).map_err(io)?;
        let mut out = std::io::BufWriter::new(file);
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(rgb, w, h, image::ExtendedColorType::Rgb8)
            .map_err(|e| CompareError::Invalid {
                path: path.to_path_buf(),
                msg: e.to_string(),
            })?;
        out.flush().map_err(io)?;
        let file = out.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        volbrick_output::publish(&tmp, path, force, false).map_err(published)
    })();
    if result.is_err() {
        volbrick_output::discard(&tmp);
    }
    result
}
