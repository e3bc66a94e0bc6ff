//! Loading PNG and OpenEXR files into planar `f32` channels ([`Raster`]), and bringing two
//! rasters to the same channel layout and value domain ([`harmonize`]).
use super::CompareError;
use std::io::Read;
use std::path::Path;

/// Largest width or height accepted, checked before any pixel buffer is allocated.
pub const MAX_IMAGE_DIM: u64 = 1 << 16;
/// Largest `width × height × channels` accepted (1 GiB of `f32` per image).
pub const MAX_IMAGE_SAMPLES: u64 = 1 << 28;

/// What kind of file a raster came from; decides the value domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// PNG, values normalized to `[0, 1]` (code value / (2^bits − 1)), sRGB-encoded.
    Png {
        /// Bits per sample after decoding: 8 or 16.
        bits: u8,
    },
    /// OpenEXR, raw linear floats.
    Exr,
}

/// One named plane of samples, row-major, x fastest.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Channel name: `R`, `G`, `B`, `A`, `Y` (grey), `Z`, or an EXR channel name.
    pub name: String,
    /// `width × height` samples.
    pub data: Vec<f32>,
}

/// A decoded image: planar `f32` channels of equal size.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels in canonical order (`R G B Y A Z`, then the rest by name).
    pub channels: Vec<Channel>,
    /// The file format it came from.
    pub kind: FileKind,
}

impl Raster {
    /// Number of pixels (`width × height`).
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// The channel called `name`, if present.
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }

    /// Channel names in order.
    pub fn channel_names(&self) -> Vec<String> {
        self.channels.iter().map(|c| c.name.clone()).collect()
    }

    /// A rendered film's linear premultiplied RGBA as an EXR raster (what `render` writes to
    /// an .exr), without the file.
    pub fn from_film(f: &volbrick_film::film::Film) -> Raster {
        let channels = ["R", "G", "B", "A"]
            .iter()
            .enumerate()
            .map(|(c, name)| Channel {
                name: (*name).to_string(),
                data: f.rgba.iter().map(|p| p[c]).collect(),
            })
            .collect();
        Raster {
            width: f.width as usize,
            height: f.height as usize,
            channels,
            kind: FileKind::Exr,
        }
    }

    fn sort_channels(&mut self) {
        self.channels.sort_by_key(|c| channel_rank(&c.name));
    }
}

fn channel_rank(name: &str) -> (u8, String) {
    let r = match name {
        "R" => 0,
        "G" => 1,
        "B" => 2,
        "Y" => 3,
        "A" => 4,
        "Z" => 5,
        _ => 6,
    };
    (r, name.to_string())
}

const PNG_MAGIC: &[u8; 8] = b"\x89PNG\r\n\x1a\n";
const EXR_MAGIC: &[u8; 4] = &[0x76, 0x2f, 0x31, 0x01];

/// Reads a PNG or OpenEXR file; the format is taken from the first bytes, not the extension.
pub fn load(path: &Path) -> Result<Raster, CompareError> {
    let io = |source| CompareError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut magic = [0u8; 8];
    // the opener refuses a device, FIFO or directory, and an image above its kind's cap
    let src =
        volbrick_opener::open(path, volbrick_opener::Kind::Image).map_err(|e| io(e.into_io()))?;
    let cap = volbrick_opener::Kind::Image.cap();
    if src.len().is_some_and(|n| n > cap) {
        return Err(io(volbrick_opener::OpenError::TooLarge {
            path: path.to_path_buf(),
            kind: volbrick_opener::Kind::Image,
            cap,
        }
        .into_io()));
    }
    let mut f = src.into_file().map_err(|e| io(e.into_io()))?;
    let mut got = 0;
    while got < magic.len() {
        match f.read(&mut magic[got..]).map_err(io)? {
            0 => break,
            n => got += n,
        }
    }
    drop(f);
    if got >= 8 && &magic == PNG_MAGIC {
        load_png(path)
    } else if got >= 4 && magic[..4] == EXR_MAGIC[..] {
        load_exr(path)
    } else {
        Err(CompareError::UnknownFormat(path.to_path_buf()))
    }
}

fn check_size(path: &Path, w: u64, h: u64, c: u64) -> Result<(), CompareError> {
    let samples = w.checked_mul(h).and_then(|p| p.checked_mul(c));
    if w == 0 || h == 0 {
        return Err(CompareError::Invalid {
            path: path.to_path_buf(),
            msg: format!("image size {w}×{h} is empty"),
        });
    }
    if w > MAX_IMAGE_DIM || h > MAX_IMAGE_DIM || samples.is_none_or(|s| s > MAX_IMAGE_SAMPLES) {
        return Err(CompareError::TooLarge {
            path: path.to_path_buf(),
            width: w,
            height: h,
            channels: c,
        });
    }
    Ok(())
}

fn load_png(path: &Path) -> Result<Raster, CompareError> {
    use image::{DynamicImage, ImageDecoder};
    let bad = |e: image::ImageError| CompareError::Invalid {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    let file = volbrick_opener::open(path, volbrick_opener::Kind::Image)
        .and_then(volbrick_opener::Source::into_file)
        .map_err(|e| CompareError::Io {
            path: path.to_path_buf(),
            source: e.into_io(),
        })?;
    let decoder =
        image::codecs::png::PngDecoder::new(std::io::BufReader::new(file)).map_err(bad)?;
    let (w, h) = decoder.dimensions();
    let c = u64::from(decoder.color_type().channel_count());
    check_size(path, w.into(), h.into(), c)?;
    let img = DynamicImage::from_decoder(decoder).map_err(bad)?;
    let (names, bits): (&[&str], u8) = match &img {
        DynamicImage::ImageLuma8(_) => (&["Y"], 8),
        DynamicImage::ImageLumaA8(_) => (&["Y", "A"], 8),
        DynamicImage::ImageRgb8(_) => (&["R", "G", "B"], 8),
        DynamicImage::ImageRgba8(_) => (&["R", "G", "B", "A"], 8),
        DynamicImage::ImageLuma16(_) => (&["Y"], 16),
        DynamicImage::ImageLumaA16(_) => (&["Y", "A"], 16),
        DynamicImage::ImageRgb16(_) => (&["R", "G", "B"], 16),
        DynamicImage::ImageRgba16(_) => (&["R", "G", "B", "A"], 16),
        _ => {
            return Err(CompareError::Invalid {
                path: path.to_path_buf(),
                msg: format!("unsupported PNG colour type {:?}", img.color()),
            })
        }
    };
    let nc = names.len();
    let (width, height) = (img.width() as usize, img.height() as usize);
    let n = width * height;
    let mut planes: Vec<Vec<f32>> = (0..nc).map(|_| Vec::with_capacity(n)).collect();
    let mut push = |samples: &mut dyn Iterator<Item = f32>| {
        for (i, v) in samples.enumerate() {
            planes[i % nc].push(v);
        }
    };
    if bits == 8 {
        push(&mut img.as_bytes().iter().map(|&v| f32::from(v) / 255.0));
    } else {
        let raw: &[u16] = match &img {
            DynamicImage::ImageLuma16(b) => b.as_raw(),
            DynamicImage::ImageLumaA16(b) => b.as_raw(),
            DynamicImage::ImageRgb16(b) => b.as_raw(),
            DynamicImage::ImageRgba16(b) => b.as_raw(),
            _ => &[],
        };
        push(&mut raw.iter().map(|&v| f32::from(v) / 65535.0));
    }
    let channels = names
        .iter()
        .zip(planes)
        .map(|(name, data)| Channel {
            name: (*name).to_string(),
            data,
        })
        .collect();
    Ok(Raster {
        width,
        height,
        channels,
        kind: FileKind::Png { bits },
    })
}

fn load_exr(path: &Path) -> Result<Raster, CompareError> {
    use exr::prelude::*;
    let bad = |e: exr::error::Error| CompareError::Invalid {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    // Validate the header before any pixel allocation.
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(bad)?;
    let header = meta.headers.first().ok_or_else(|| CompareError::Invalid {
        path: path.to_path_buf(),
        msg: "no image part in header".into(),
    })?;
    if header.deep {
        return Err(CompareError::Invalid {
            path: path.to_path_buf(),
            msg: "deep data is not supported".into(),
        });
    }
    let size = header.layer_size;
    let nc = header.channels.list.len() as u64;
    check_size(path, size.0 as u64, size.1 as u64, nc)?;
    if nc == 0 {
        return Err(CompareError::Invalid {
            path: path.to_path_buf(),
            msg: "header field `channels` is empty".into(),
        });
    }
    if header
        .channels
        .list
        .iter()
        .any(|c| c.sampling != Vec2(1, 1))
    {
        return Err(CompareError::Invalid {
            path: path.to_path_buf(),
            msg: "subsampled channels (header field `channels` xSampling/ySampling) are not supported"
                .into(),
        });
    }
    drop(meta);
    // Decompressed on this thread: exr's parallel reader builds a rayon pool per image and drops
    // it without joining its threads, which outlive the call (the `compare_image` fuzz target's
    // LeakSanitizer reports of 2026-12-21 were those threads' allocations, docs/reliability.md).
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_file(path)
        .map_err(bad)?;
    let layer = img.layer_data;
    let (width, height) = (layer.size.0, layer.size.1);
    let n = width * height;
    let mut channels = Vec::with_capacity(layer.channel_data.list.len());
    for ch in layer.channel_data.list {
        let data: Vec<f32> = match ch.sample_data {
            FlatSamples::F32(v) => v,
            other => other.values_as_f32().collect(),
        };
        if data.len() != n {
            return Err(CompareError::Invalid {
                path: path.to_path_buf(),
                msg: format!(
                    "channel `{}` has {} samples, expected {n}",
                    ch.name,
                    data.len()
                ),
            });
        }
        channels.push(Channel {
            name: ch.name.to_string(),
            data,
        });
    }
    let mut r = Raster {
        width,
        height,
        channels,
        kind: FileKind::Exr,
    };
    r.sort_channels();
    Ok(r)
}

/// The value domain in which two rasters are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domain {
    /// PNG code values normalized to `[0,1]` as stored (sRGB-encoded); EXR floats as stored.
    Encoded,
    /// PNG colour channels (`R G B Y`) decoded from sRGB to linear light; alpha and EXR values
    /// unchanged.
    Linear,
    /// Two EXRs: their floats as stored (nothing is decoded, `--linear` or not).
    Float,
}

impl Domain {
    /// Name used in JSON output.
    pub fn name(self) -> &'static str {
        match self {
            Domain::Encoded => "encoded",
            Domain::Linear => "linear",
            Domain::Float => "float",
        }
    }
}

/// Why two rasters cannot be compared sample by sample (reported as "outside tolerance").
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mismatch {
    /// Different width or height: `(reference, test)`.
    Size((usize, usize), (usize, usize)),
    /// A channel present in one image only (after grey→RGB and missing-alpha promotion).
    Channels {
        /// Width and height (equal in both).
        size: (usize, usize),
        /// Reference channel names.
        reference: Vec<String>,
        /// Test channel names.
        test: Vec<String>,
    },
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::Size(a, b) => write!(
                f,
                "size mismatch: reference is {}×{}, test is {}×{}",
                a.0, a.1, b.0, b.1
            ),
            Mismatch::Channels {
                reference, test, ..
            } => write!(
                f,
                "channel mismatch: reference has {}, test has {}",
                reference.join(","),
                test.join(",")
            ),
        }
    }
}

/// Brings two rasters to the same channel list and value domain.
///
/// * Grey (`Y`) in one image and `R G B` in the other: `Y` is copied into `R`, `G` and `B`.
/// * `A` in one image only: the other gets `A = 1` (opaque).
/// * Any other channel present in one image only is a [`Mismatch`].
/// * `linear`, or a PNG compared with an EXR, puts PNG colour channels into linear light.
///
/// Returns the domain used.
pub fn harmonize(
    reference: &mut Raster,
    test: &mut Raster,
    linear: bool,
) -> Result<Domain, Mismatch> {
    if (reference.width, reference.height) != (test.width, test.height) {
        return Err(Mismatch::Size(
            (reference.width, reference.height),
            (test.width, test.height),
        ));
    }
    let original = (reference.channel_names(), test.channel_names());
    promote(reference, test);
    promote(test, reference);
    if reference.channel_names() != test.channel_names() {
        return Err(Mismatch::Channels {
            size: (reference.width, reference.height),
            reference: original.0,
            test: original.1,
        });
    }
    let exr = (reference.kind == FileKind::Exr, test.kind == FileKind::Exr);
    let mixed = exr.0 != exr.1;
    let domain = if exr.0 && exr.1 {
        Domain::Float
    } else if linear || mixed {
        Domain::Linear
    } else {
        Domain::Encoded
    };
    if domain == Domain::Linear {
        for r in [reference, test] {
            if matches!(r.kind, FileKind::Png { .. }) {
                for c in r.channels.iter_mut().filter(|c| c.name != "A") {
                    c.data
                        .iter_mut()
                        .for_each(|v| *v = volbrick_film::srgb::to_linear(*v));
                }
            }
        }
    }
    Ok(domain)
}

/// Adds to `a` the channels it can be given to match `b` (grey → RGB, missing alpha → 1).
fn promote(a: &mut Raster, b: &Raster) {
    let has = |r: &Raster, n: &str| r.channel(n).is_some();
    let rgb = |r: &Raster| has(r, "R") && has(r, "G") && has(r, "B");
    let grey_only = has(a, "Y") && !has(a, "R") && !has(a, "G") && !has(a, "B");
    if grey_only && rgb(b) && !has(b, "Y") {
        if let Some(i) = a.channels.iter().position(|c| c.name == "Y") {
            let y = a.channels.remove(i);
            for n in ["R", "G", "B"] {
                a.channels.push(Channel {
                    name: n.into(),
                    data: y.data.clone(),
                });
            }
        }
    }
    if has(b, "A") && !has(a, "A") {
        let n = a.pixels();
        a.channels.push(Channel {
            name: "A".into(),
            data: vec![1.0; n],
        });
    }
    a.sort_channels();
}
