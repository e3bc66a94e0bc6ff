//! TIFF reader for volbrick: a multi-page TIFF (each page one z-slice) or a folder of
//! single-page 2D TIFF slices (natural name order: `slice2` before `slice10`).
//!
//! Decoding (strips or tiles; none, LZW, Deflate, PackBits; either byte order; BigTIFF) is done
//! by the `tiff` crate. Samples may be 8/16/32/64-bit unsigned or signed integers or 32/64-bit
//! floats, greyscale (1 component), grey+alpha (2), RGB (3) or RGBA (4), chunky (interleaved).
//! All pages must agree in size, sample format, bit depth and samples per pixel, else the error
//! names the page or file. Reduced-resolution pages (NewSubfileType bit 0, e.g. thumbnails) are
//! skipped, as ITK does.
//!
//! Streaming: [`TiffSource::read_slab`] decodes only the pages of the requested slab; any order
//! works (random access by page).
//!
//! Geometry: origin 0, identity direction. Spacing follows ITK's `TIFFImageIO` for x and y
//! (`25.4 / XResolution` for ResolutionUnit inch, `10 / XResolution` for centimetre, else 1;
//! z = 1), except for ImageJ files (ImageDescription starting `ImageJ=`) whose ResolutionUnit is
//! none: their calibration is used, `1 / XResolution`, `1 / YResolution` and `spacing=` for z,
//! converted from `unit=` to millimetres when the unit is known (nm, µm/um/micron, mm, cm, m;
//! otherwise the numbers are kept in the file's unit and `tiff.unit` says which). SimpleITK
//! ignores the ImageJ calibration and reports 1, 1, 1 for such files.
#![deny(missing_docs)]

use std::cmp::Ordering;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};
use tiff::decoder::{Decoder, Limits};
use tiff::tags::Tag;
use tiff::{ColorType, TiffError};
use volbrick_source::limits::{MAX_DIM, MAX_SLICE_BYTES};
use volbrick_source::{check_slab_request, Header, SourceError, VolumeSource, VoxelType};

/// Options for [`open`] (none yet; reserved for future flags).
#[derive(Debug, Clone, Default)]
pub struct TiffOptions {}

/// True if `first_bytes` start with a TIFF signature: `II*\0`, `MM\0*` or BigTIFF `II+\0` /
/// `MM\0+`.
pub fn sniff(first_bytes: &[u8]) -> bool {
    matches!(
        first_bytes.get(..4),
        Some(b"II*\0") | Some(b"MM\0*") | Some(b"II+\0") | Some(b"MM\0+")
    )
}

/// True if the file name ends in `.tif` or `.tiff` (any case).
pub fn has_tiff_extension(path: &Path) -> bool {
    path.extension()
        .map(|e| {
            let e = e.to_string_lossy().to_ascii_lowercase();
            e == "tif" || e == "tiff"
        })
        .unwrap_or(false)
}

/// Compares names in natural order: runs of ASCII digits compare by numeric value (then by
/// length, so `01` sorts after `1`), everything else byte by byte.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].is_ascii_digit() && b[j].is_ascii_digit() {
            let si = i;
            while i < a.len() && a[i].is_ascii_digit() {
                i += 1;
            }
            let sj = j;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            let (da, db) = (&a[si..i], &b[sj..j]);
            let ta = trim_zeros(da);
            let tb = trim_zeros(db);
            let ord = ta
                .len()
                .cmp(&tb.len())
                .then_with(|| ta.cmp(tb))
                .then_with(|| da.len().cmp(&db.len()));
            if ord != Ordering::Equal {
                return ord;
            }
        } else {
            if a[i] != b[j] {
                return a[i].cmp(&b[j]);
            }
            i += 1;
            j += 1;
        }
    }
    (a.len() - i).cmp(&(b.len() - j))
}

fn trim_zeros(d: &[u8]) -> &[u8] {
    let k = d.iter().position(|&c| c != b'0').unwrap_or(d.len());
    &d[k..]
}

/// The `.tif`/`.tiff` files directly inside `dir` (not hidden, not folders), in natural order.
/// `dir` may be an `s3://` prefix (its objects, listed page by page).
pub fn list_slices(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let mut files = Vec::new();
    for p in volbrick_opener::files_in(dir).map_err(|e| SourceError::io(dir, e.into_io()))? {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with('.') || !has_tiff_extension(&p) {
            continue;
        }
        files.push((name, p));
    }
    files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    if files.is_empty() {
        return Err(SourceError::malformed(
            dir,
            "the folder holds no .tif/.tiff slices",
        ));
    }
    Ok(files.into_iter().map(|f| f.1).collect())
}

/// Opens `path`: a folder is read as a stack of 2D slices ([`list_slices`]), a file as a
/// multi-page TIFF. Every page's tags are checked before anything sized by them is allocated.
pub fn open(path: &Path, opts: &TiffOptions) -> Result<TiffSource, SourceError> {
    if volbrick_opener::is_dir(path) {
        let files = list_slices(path)?;
        open_slices(&files, opts)
    } else {
        open_multipage(path, opts)
    }
}

/// What a page holds.
#[derive(Debug, Clone, PartialEq)]
struct PageInfo {
    width: u32,
    height: u32,
    voxel_type: VoxelType,
    samples: u32,
    reduced: bool,
}

impl PageInfo {
    fn describe(&self) -> String {
        format!(
            "{}×{} {}×{}",
            self.width, self.height, self.voxel_type, self.samples
        )
    }
}

type Dec = Decoder<BufReader<volbrick_opener::SourceReader>>;

fn limits() -> Limits {
    let mut l = Limits::default();
    l.decoding_buffer_size = MAX_SLICE_BYTES as usize;
    l
}

/// Runs `f`, turning a panic inside the `tiff` crate (it indexes some malformed tag arrays
/// without checking, found by fuzzing) into an error naming the file instead of a crash.
fn guarded<T>(
    path: &Path,
    place: &str,
    f: impl FnOnce() -> Result<T, SourceError>,
) -> Result<T, SourceError> {
    volbrick_source::panics::guarded(path, &format!("{place}: malformed TIFF structure"), f)
}

fn decoder(path: &Path) -> Result<Dec, SourceError> {
    guarded(path, "the header or first page", || decoder_inner(path))
}

fn decoder_inner(path: &Path) -> Result<Dec, SourceError> {
    // a local file, or an `s3://` object read by ranges (cached 16 MiB ranges, read ahead)
    let src = volbrick_opener::open(path, volbrick_opener::Kind::Scan)
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    if src.len().unwrap_or(0) == 0 {
        return Err(SourceError::malformed(
            path,
            "file is empty (0 bytes); not a TIFF",
        ));
    }
    let f = src
        .into_reader()
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    let d = Decoder::new(BufReader::new(f))
        .map_err(|e| tiff_err(path, "the header or first page", e))?;
    Ok(d.with_limits(limits()))
}

fn tiff_err(path: &Path, place: &str, e: TiffError) -> SourceError {
    match e {
        TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            SourceError::malformed(path, format!("file is truncated in {place}: {io}"))
        }
        TiffError::IoError(io) => {
            SourceError::malformed(path, format!("{place}: cannot be read: {io}"))
        }
        TiffError::UnsupportedError(u) => SourceError::unsupported(path, format!("{place}: {u}")),
        TiffError::LimitsExceeded => SourceError::Limit {
            path: path.into(),
            message: format!("{place}: exceeds the decoder's size limits"),
        },
        other => SourceError::malformed(path, format!("{place}: {other}")),
    }
}

fn inspect(dec: &mut Dec, path: &Path, place: &str) -> Result<PageInfo, SourceError> {
    guarded(path, place, || inspect_inner(dec, path, place))
}

fn inspect_inner(dec: &mut Dec, path: &Path, place: &str) -> Result<PageInfo, SourceError> {
    let err = |e| tiff_err(path, place, e);
    let (width, height) = dec.dimensions().map_err(err)?;
    let color = dec.colortype().map_err(err)?;
    let (samples, bits) = match color {
        ColorType::Gray(b) => (1, b),
        ColorType::GrayA(b) => (2, b),
        ColorType::RGB(b) => (3, b),
        ColorType::RGBA(b) => (4, b),
        ColorType::Multiband {
            bit_depth,
            num_samples,
        } if num_samples <= 4 => (num_samples as u32, bit_depth),
        other => {
            return Err(SourceError::unsupported(
                path,
                format!("{place}: colour type {other:?} (only grey, grey+alpha, RGB and RGBA)"),
            ))
        }
    };
    let photometric: Option<u16> = dec
        .find_tag_unsigned(Tag::PhotometricInterpretation)
        .map_err(err)?;
    if photometric == Some(0) {
        return Err(SourceError::unsupported(
            path,
            format!("{place}: tag PhotometricInterpretation is 0 (WhiteIsZero)"),
        ));
    }
    let planar: Option<u16> = dec
        .find_tag_unsigned(Tag::PlanarConfiguration)
        .map_err(err)?;
    if samples > 1 && planar == Some(2) {
        return Err(SourceError::unsupported(
            path,
            format!("{place}: tag PlanarConfiguration is 2 (separate colour planes)"),
        ));
    }
    let format: Vec<u16> = dec
        .find_tag_unsigned_vec(Tag::SampleFormat)
        .map_err(err)?
        .unwrap_or_default();
    let format = format.first().copied().unwrap_or(1);
    let voxel_type = match (format, bits) {
        (1, 8) => VoxelType::U8,
        (1, 16) => VoxelType::U16,
        (1, 32) => VoxelType::U32,
        (1, 64) => VoxelType::U64,
        (2, 8) => VoxelType::I8,
        (2, 16) => VoxelType::I16,
        (2, 32) => VoxelType::I32,
        (2, 64) => VoxelType::I64,
        (3, 32) => VoxelType::F32,
        (3, 64) => VoxelType::F64,
        (f, b) => {
            return Err(SourceError::unsupported(
                path,
                format!("{place}: tags BitsPerSample {b} with SampleFormat {f} (supported: 8/16/32/64-bit integers, 32/64-bit floats)"),
            ))
        }
    };
    let subfile: Option<u32> = dec.find_tag_unsigned(Tag::NewSubfileType).map_err(err)?;
    Ok(PageInfo {
        width,
        height,
        voxel_type,
        samples,
        reduced: subfile.unwrap_or(0) & 1 == 1,
    })
}

/// Spacing (mm) and metadata from the first page's resolution tags and ImageJ description.
fn spacing(dec: &mut Dec, header: &mut Header) {
    let rational = |v: Option<tiff::decoder::ifd::Value>| -> Option<f64> {
        let v = v?.into_u32_vec().ok()?;
        if v.len() < 2 || v[1] == 0 {
            return None;
        }
        // libtiff hands ITK a float
        Some((v[0] as f64 / v[1] as f64) as f32 as f64)
    };
    let xres = rational(dec.find_tag(Tag::XResolution).ok().flatten());
    let yres = rational(dec.find_tag(Tag::YResolution).ok().flatten());
    let unit: u16 = dec
        .find_tag_unsigned(Tag::ResolutionUnit)
        .ok()
        .flatten()
        .unwrap_or(2);
    let desc = dec
        .find_tag(Tag::ImageDescription)
        .ok()
        .flatten()
        .and_then(|v| v.into_string().ok())
        .unwrap_or_default();
    let md = &mut header.metadata;
    if let (Some(x), Some(y)) = (xres, yres) {
        md.insert("tiff.resolution".into(), format!("{x} {y}"));
    }
    md.insert("tiff.resolution_unit".into(), unit.to_string());
    if desc.starts_with("ImageJ=") && unit == 1 {
        let get = |k: &str| {
            desc.lines()
                .find_map(|l| l.strip_prefix(k).and_then(|r| r.strip_prefix('=')))
                .map(|s| s.trim().to_string())
        };
        let ij_unit = get("unit").unwrap_or_default();
        let scale = match ij_unit.as_str() {
            "nm" => Some(1e-6),
            "um" | "\u{00B5}m" | "\u{03BC}m" | "micron" | "microns" | "\\u00B5m" => Some(1e-3),
            "mm" => Some(1.0),
            "cm" => Some(10.0),
            "m" | "meter" | "metre" => Some(1e3),
            _ => None,
        };
        let s = scale.unwrap_or(1.0);
        if let (Some(x), Some(y)) = (xres, yres) {
            if x > 0.0 && y > 0.0 {
                header.spacing[0] = s / x;
                header.spacing[1] = s / y;
            }
        }
        if let Some(z) = get("spacing").and_then(|v| v.parse::<f64>().ok()) {
            if z.is_finite() && z > 0.0 {
                header.spacing[2] = z * s;
            }
        }
        let md = &mut header.metadata;
        md.insert("tiff.imagej".into(), "true".into());
        if scale.is_some() {
            md.insert("tiff.unit".into(), "mm".into());
        } else if !ij_unit.is_empty() {
            md.insert("tiff.unit".into(), ij_unit);
        }
        return;
    }
    if let (Some(x), Some(y)) = (xres, yres) {
        if x > 0.0 && y > 0.0 {
            let f = match unit {
                2 => Some(25.4),
                3 => Some(10.0),
                _ => None,
            };
            if let Some(f) = f {
                header.spacing[0] = f / x;
                header.spacing[1] = f / y;
                header.metadata.insert("tiff.unit".into(), "mm".into());
            }
        }
    }
}

fn check_same(
    path: &Path,
    place: &str,
    first: &PageInfo,
    this: &PageInfo,
) -> Result<(), SourceError> {
    if first != this {
        return Err(SourceError::malformed(
            path,
            format!(
                "{place} is {}, but the first is {}; every page or slice must match the first in size and sample format",
                this.describe(),
                first.describe()
            ),
        ));
    }
    Ok(())
}

fn build_header(path: &Path, first: &PageInfo, nz: u64) -> Result<Header, SourceError> {
    let h = Header::new(
        [first.width as u64, first.height as u64, nz],
        first.voxel_type,
        first.samples,
    );
    h.validate(path)?;
    Ok(h)
}

/// Opens one multi-page TIFF file (each page a z-slice; a single page gives nz = 1).
pub fn open_multipage(path: &Path, _opts: &TiffOptions) -> Result<TiffSource, SourceError> {
    let mut dec = decoder(path)?;
    let first = inspect(&mut dec, path, "page 0")?;
    // Check the first page's size before walking the rest (a huge page is an error at once).
    build_header(path, &first, 1)?;
    let mut header = Header::new([1, 1, 1], first.voxel_type, first.samples);
    spacing(&mut dec, &mut header);
    let mut pages = Vec::new();
    let mut index = 0usize;
    let mut reference: Option<PageInfo> = None;
    loop {
        let place = format!("page {index}");
        let info = if index == 0 {
            first.clone()
        } else {
            inspect(&mut dec, path, &place)?
        };
        if !info.reduced {
            match &reference {
                None => reference = Some(info),
                Some(r) => check_same(path, &place, r, &info)?,
            }
            pages.push(index);
            if pages.len() as u64 > MAX_DIM {
                return Err(SourceError::Limit {
                    path: path.into(),
                    message: format!("more than {MAX_DIM} pages"),
                });
            }
        }
        if !dec.more_images() {
            break;
        }
        index += 1;
        let place = format!("page {index}");
        guarded(path, &place, || {
            dec.next_image().map_err(|e| tiff_err(path, &place, e))
        })?;
    }
    let reference = reference.ok_or_else(|| {
        SourceError::malformed(path, "the file holds only reduced-resolution pages")
    })?;
    let mut h = build_header(path, &reference, pages.len() as u64)?;
    h.spacing = header.spacing;
    h.metadata = header.metadata;
    h.metadata
        .insert("tiff.pages".into(), pages.len().to_string());
    h.validate(path)?;
    Ok(TiffSource {
        header: h,
        kind: Kind::Multi {
            path: path.to_path_buf(),
            dec: Box::new(dec),
            pages,
        },
    })
}

/// Opens a list of single-page TIFF files as consecutive z-slices, in the order given (use
/// [`list_slices`] for a folder's natural order).
pub fn open_slices(files: &[PathBuf], _opts: &TiffOptions) -> Result<TiffSource, SourceError> {
    let first_path = files
        .first()
        .ok_or_else(|| SourceError::InvalidOption("no TIFF slices given".into()))?;
    if files.len() as u64 > MAX_DIM {
        return Err(SourceError::Limit {
            path: first_path.clone(),
            message: format!("{} slices exceed the limit of {MAX_DIM}", files.len()),
        });
    }
    let mut header = None;
    let mut reference: Option<PageInfo> = None;
    let mut ifds = Vec::with_capacity(files.len());
    for (z, f) in files.iter().enumerate() {
        let mut dec = decoder(f)?;
        let mut index = 0usize;
        let mut chosen = None;
        loop {
            let place = format!("slice {z}, page {index}");
            let info = inspect(&mut dec, f, &place)?;
            if !info.reduced {
                if chosen.is_some() {
                    return Err(SourceError::malformed(
                        f,
                        format!("slice {z} has more than one full-resolution page; a slice folder needs single-page files"),
                    ));
                }
                match &reference {
                    None => {
                        build_header(f, &info, files.len() as u64)?;
                        let mut h = Header::new([1, 1, 1], info.voxel_type, info.samples);
                        spacing(&mut dec, &mut h);
                        header = Some(h);
                        reference = Some(info);
                    }
                    Some(r) => check_same(f, &format!("slice {z}"), r, &info)?,
                }
                chosen = Some(index);
            }
            if !dec.more_images() {
                break;
            }
            index += 1;
            let place = format!("slice {z}, page {index}");
            guarded(f, &place, || {
                dec.next_image().map_err(|e| tiff_err(f, &place, e))
            })?;
        }
        let chosen = chosen.ok_or_else(|| {
            SourceError::malformed(f, format!("slice {z} holds only reduced-resolution pages"))
        })?;
        ifds.push(chosen);
    }
    let (Some(reference), Some(tmp)) = (reference, header) else {
        return Err(SourceError::malformed(first_path, "no slices"));
    };
    let mut h = build_header(first_path, &reference, files.len() as u64)?;
    h.spacing = [tmp.spacing[0], tmp.spacing[1], 1.0];
    h.metadata = tmp.metadata;
    h.metadata
        .insert("tiff.slices".into(), files.len().to_string());
    h.validate(first_path)?;
    Ok(TiffSource {
        header: h,
        kind: Kind::Slices {
            files: files.to_vec(),
            ifds,
        },
    })
}

enum Kind {
    Multi {
        path: PathBuf,
        dec: Box<Dec>,
        pages: Vec<usize>,
    },
    Slices {
        files: Vec<PathBuf>,
        ifds: Vec<usize>,
    },
}

/// An open TIFF stack.
pub struct TiffSource {
    header: Header,
    kind: Kind,
}

impl std::fmt::Debug for TiffSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match &self.kind {
            Kind::Multi { path, .. } => format!("multi-page {}", path.display()),
            Kind::Slices { files, .. } => format!("{} slices", files.len()),
        };
        f.debug_struct("TiffSource")
            .field("header", &self.header)
            .field("input", &what)
            .finish()
    }
}

impl TiffSource {
    /// The slice files in z order (empty for a multi-page file).
    pub fn slice_files(&self) -> &[PathBuf] {
        match &self.kind {
            Kind::Multi { .. } => &[],
            Kind::Slices { files, .. } => files,
        }
    }
}

fn decode_page(
    dec: &mut Dec,
    path: &Path,
    place: &str,
    ifd: usize,
    out: &mut [u8],
) -> Result<(), SourceError> {
    guarded(path, place, || {
        dec.seek_to_image(ifd)
            .map_err(|e| tiff_err(path, place, e))?;
        dec.read_image_bytes(out)
            .map_err(|e| tiff_err(path, place, e))?;
        verify_deflate(dec, path, place, out.len() as u64)
    })
}

/// TIFF `Compression` values whose strips and tiles are zlib streams (Adobe deflate, and the
/// older code for the same).
const DEFLATE: [u16; 2] = [8, 32946];

/// Deflate strips and tiles are zlib streams with an Adler-32 trailer, which the `tiff` crate
/// does not check: each is inflated again here, to its end, so that a corrupt strip is an
/// error naming it instead of wrong voxels. `page_bytes` bounds what one stream may inflate to.
fn verify_deflate(
    dec: &mut Dec,
    path: &Path,
    place: &str,
    page_bytes: u64,
) -> Result<(), SourceError> {
    let err = |e| tiff_err(path, place, e);
    let compression = dec
        .find_tag_unsigned::<u16>(Tag::Compression)
        .map_err(err)?
        .unwrap_or(1);
    if !DEFLATE.contains(&compression) {
        return Ok(());
    }
    let (what, offsets, counts) = match dec.find_tag_unsigned_vec::<u64>(Tag::TileOffsets) {
        Ok(Some(o)) => (
            "tile",
            o,
            dec.get_tag_u64_vec(Tag::TileByteCounts).map_err(err)?,
        ),
        _ => (
            "strip",
            dec.get_tag_u64_vec(Tag::StripOffsets).map_err(err)?,
            dec.get_tag_u64_vec(Tag::StripByteCounts).map_err(err)?,
        ),
    };
    let src = volbrick_opener::open(path, volbrick_opener::Kind::Scan)
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    let len = src.len().unwrap_or(0);
    let mut file = src
        .into_reader()
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    for (i, (&off, &count)) in offsets.iter().zip(&counts).enumerate() {
        let bad = |m: String| {
            SourceError::malformed(
                path,
                format!("{place}: {what} {i} ({count} bytes at offset {off}): {m}"),
            )
        };
        if off.checked_add(count).is_none_or(|end| end > len) {
            return Err(bad(format!("lies past the end of the file ({len} bytes)")));
        }
        file.seek(SeekFrom::Start(off))
            .map_err(|e| SourceError::io(path, e))?;
        let z = flate2::read::ZlibDecoder::new(BufReader::new((&mut file).take(count)));
        use volbrick_source::bounded::{expect_at_most, DecodeError};
        expect_at_most(z, page_bytes).map_err(|e| match e {
            DecodeError::Io(e) => bad(format!("the deflate stream is corrupt ({e})")),
            _ => bad(format!(
                "inflates to more than the page's {page_bytes} bytes"
            )),
        })?;
    }
    Ok(())
}

impl VolumeSource for TiffSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        let sb = self.header.slice_bytes() as usize;
        let size = self.header.voxel_type.size();
        for (k, out) in (z.start..z.end).zip(buf.chunks_exact_mut(sb.max(1))) {
            match &mut self.kind {
                Kind::Multi { path, dec, pages } => {
                    let ifd = pages[k as usize];
                    decode_page(dec, path, &format!("page {ifd} (z = {k})"), ifd, out)?;
                }
                Kind::Slices { files, ifds } => {
                    let f = &files[k as usize];
                    let mut dec = decoder(f)?;
                    decode_page(&mut dec, f, &format!("slice {k}"), ifds[k as usize], out)?;
                }
            }
            if cfg!(target_endian = "big") {
                volbrick_source::endian::swap_in_place(out, size);
            }
        }
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        "tiff"
    }
    fn input_files(&self) -> Vec<PathBuf> {
        match &self.kind {
            Kind::Multi { path, .. } => vec![path.clone()],
            Kind::Slices { files, .. } => files.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec![
            "slice10", "slice2", "slice1", "slice01", "a", "slice", "Slice3", "slice2b",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            ["Slice3", "a", "slice", "slice1", "slice01", "slice2", "slice2b", "slice10"]
        );
        assert_eq!(natural_cmp("img_099.tif", "img_100.tif"), Ordering::Less);
        assert_eq!(natural_cmp("x9y", "x10y"), Ordering::Less);
    }

    #[test]
    fn sniffs_signatures() {
        assert!(sniff(b"II*\0...."));
        assert!(sniff(b"MM\0*...."));
        assert!(sniff(b"II+\0...."));
        assert!(!sniff(b"II"));
        assert!(!sniff(b"\x89PNG"));
    }
}
