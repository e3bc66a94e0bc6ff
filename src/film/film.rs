//! The film: premultiplied linear RGBA + depth + measured value per pixel, and its output as PNG
//! (8-bit sRGB, straight alpha) or OpenEXR (f32 linear premultiplied RGBA, optional Z).

use std::io::Write;
use std::path::Path;

/// Most pixels of one film: 2^26 (8192 × 8192). A film holds 24 bytes per pixel (RGBA, depth
/// and value as f32), so this caps it at 1.5 GiB, plus the 4 bytes per pixel of a PNG.
pub const MAX_FILM_PIXELS: u64 = 1 << 26;
/// Longest side of a film.
pub const MAX_FILM_SIDE: u32 = 16384;

/// Writing a film failed; the message names the output.
#[derive(Debug, thiserror::Error)]
#[error("output: {0}")]
pub struct FilmError(pub String);

/// Checks an image size against [`MAX_FILM_SIDE`] and [`MAX_FILM_PIXELS`]; the error names the
/// limit.
pub fn check_size(w: u32, h: u32) -> Result<(), String> {
    if w == 0 || h == 0 || w > MAX_FILM_SIDE || h > MAX_FILM_SIDE {
        return Err(format!(
            "image size {w}x{h}: each side must be 1 to {MAX_FILM_SIDE}"
        ));
    }
    let px = w as u64 * h as u64;
    if px > MAX_FILM_PIXELS {
        return Err(format!(
            "image size {w}x{h} is {px} pixels, over the film limit of {MAX_FILM_PIXELS} pixels \
             (8192x8192, {} MiB of film at 24 bytes per pixel)",
            (MAX_FILM_PIXELS * 24) >> 20
        ));
    }
    Ok(())
}

/// A rendered image.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Premultiplied linear RGBA, row-major from the top-left.
    pub rgba: Vec<[f32; 4]>,
    /// World distance from the eye to the hit/first half-opaque point (+inf none).
    pub depth: Vec<f32>,
    /// Scalar measured by mip/slice (NaN elsewhere).
    pub value: Vec<f32>,
}

impl Film {
    /// A transparent film of `w × h` pixels (depth +∞, value NaN).
    pub fn empty(w: u32, h: u32) -> Film {
        let n = w as usize * h as usize;
        Film {
            width: w,
            height: h,
            rgba: vec![[0.0; 4]; n],
            depth: vec![f32::INFINITY; n],
            value: vec![f32::NAN; n],
        }
    }

    /// Pixel `(x, y)` RGBA.
    pub fn at(&self, x: u32, y: u32) -> [f32; 4] {
        self.rgba[(y * self.width + x) as usize]
    }

    /// Composites the background (linear straight RGBA) under every pixel.
    pub fn composite_background(&mut self, bg: [f64; 4]) {
        let b = [
            (bg[0] * bg[3]) as f32,
            (bg[1] * bg[3]) as f32,
            (bg[2] * bg[3]) as f32,
            bg[3] as f32,
        ];
        let nudge = composite_ulp_test_hook();
        for p in &mut self.rgba {
            let k = 1.0 - p[3];
            for c in 0..4 {
                p[c] += k * b[c];
            }
            if nudge {
                p[0] = f32::from_bits(p[0].to_bits() + 1);
            }
        }
    }

    /// Writes PNG or EXR by the extension of `path` (through a [`volbrick_output::Staged`]
    /// file, so nothing partial is left and, without `force`, an output that appeared meanwhile
    /// is not replaced). `depth` adds a Z channel to EXR.
    pub fn write(&self, path: &Path, depth: bool, force: bool) -> Result<(), FilmError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        if ext != "png" && ext != "exr" {
            return Err(FilmError(format!(
                "{}: output must end in .png or .exr",
                path.display()
            )));
        }
        // staged by the publisher; errors name the output, not its temporary
        // (an `s3://` target is an upload the commit completes)
        let (stage, mut w) =
            volbrick_output::Staged::writer(path, force).map_err(|e| FilmError(e.to_string()))?;
        match (ext == "png", &mut w) {
            (true, w) => self.write_png(w, path)?,
            (false, volbrick_output::StageWriter::File(f)) => self.write_exr(f, path, depth)?,
            (false, w) => {
                // the EXR encoder seeks: encoded in memory, then uploaded
                let mut c = std::io::Cursor::new(Vec::new());
                self.write_exr(&mut c, path, depth)?;
                w.write_all(c.get_ref())
                    .map_err(|e| FilmError(format!("{}: {e}", path.display())))?;
            }
        }
        drop(w);
        stage
            .commit()
            .map(|_| ())
            .map_err(|e| FilmError(e.to_string()))
    }

    /// 8-bit sRGB with straight alpha.
    pub fn to_srgb8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.rgba.len() * 4);
        let enc = crate::srgb::Encoder8::get();
        for p in &self.rgba {
            let a = p[3].clamp(0.0, 1.0);
            for &c in &p[..3] {
                let s = if a > 0.0 {
                    (c / a).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                out.push(enc.code(s));
            }
            out.push((a * 255.0 + 0.5) as u8);
        }
        out
    }

    fn write_png(&self, f: impl std::io::Write, tmp: &Path) -> Result<(), FilmError> {
        use image::ImageEncoder;
        let err = |e: String| FilmError(format!("{}: {e}", tmp.display()));
        let mut w = std::io::BufWriter::new(f);
        image::codecs::png::PngEncoder::new(&mut w)
            .write_image(
                &self.to_srgb8(),
                self.width,
                self.height,
                image::ExtendedColorType::Rgba8,
            )
            .map_err(|e| err(e.to_string()))?;
        w.flush().map_err(|e| err(e.to_string()))?;
        Ok(())
    }

    fn write_exr(
        &self,
        f: impl std::io::Write + std::io::Seek,
        tmp: &Path,
        depth: bool,
    ) -> Result<(), FilmError> {
        use exr::prelude::*;
        let ch = |name: &str, k: usize| {
            AnyChannel::new(
                name,
                FlatSamples::F32(self.rgba.iter().map(|p| p[k]).collect()),
            )
        };
        let mut list = vec![ch("R", 0), ch("G", 1), ch("B", 2), ch("A", 3)];
        if depth {
            list.push(AnyChannel::new("Z", FlatSamples::F32(self.depth.clone())));
        }
        let layer = Layer::new(
            (self.width as usize, self.height as usize),
            LayerAttributes::named("volbrick"),
            // chunks in increasing order: the parallel compressor otherwise writes them as they
            // finish, so the file's bytes would depend on timing
            Encoding {
                line_order: LineOrder::Increasing,
                ..Encoding::FAST_LOSSLESS
            },
            AnyChannels::sort(SmallVec::from_vec(list)),
        );
        Image::from_layer(layer)
            .write()
            .to_buffered(std::io::BufWriter::new(f))
            .map_err(|e| FilmError(format!("{}: {e}", tmp.display())))
    }
}

/// TEST HOOK, not a feature: with `VOLBRICK_TEST_COMPOSITE_ULP=1` in the environment the
/// background compositing moves every pixel's red by one ULP (read once per process). The
/// project's regression suite uses it to show that a one-ULP change in compositing is caught.
fn composite_ulp_test_hook() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("VOLBRICK_TEST_COMPOSITE_ULP").is_some_and(|v| v == "1"))
}
