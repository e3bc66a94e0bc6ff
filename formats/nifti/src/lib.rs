//! NIfTI-1 reader for volbrick: `.nii`, `.nii.gz` and `.hdr`/`.img` (or `.img.gz`) pairs; and
//! the writer of `.nii` streams ([`write`], what `extract -o X.nii[.gz]` uses).
//!
//! The 348-byte header is parsed here (either byte order, detected by `sizeof_hdr == 348`)
//! rather than with the `nifti` crate, because that crate reads whole volumes into memory while
//! volbrick streams z-slabs; the header is small and fully specified.
//!
//! * Uncompressed payloads are read through [`volbrick_raw::RawSource::from_header`] at
//!   `vox_offset`, so they use the shared 16 MiB aligned I/O path and allow random access.
//! * Gzipped files (detected by content: the gzip magic) are decompressed as a stream with
//!   `flate2`; slabs must then be read in ascending contiguous order
//!   ([`volbrick_source::SequentialCursor`]); after the last slice the gzip trailer (CRC) is
//!   checked.
//! * `datatype` 2 4 8 16 64 256 512 768 1024 1280 are scalars; 128 (RGB24) and 2304 (RGBA32) give
//!   3 or 4 `u8` components; a vector image (`intent_code` 1007, `dim[0]` 5) gives `dim[5]`
//!   components, which NIfTI stores as separate planes and this reader interleaves.
//! * `scl_slope`/`scl_inter` are applied as described in [`scale`].
//! * Geometry (LPS) follows ITK 5.4 / SimpleITK 2.5, see [`geometry`].
#![deny(missing_docs)]

pub mod geometry;
pub mod header;
pub mod scale;
pub mod write;

use flate2::read::MultiGzDecoder;
use header::{Magic, HEADER_BYTES};
use scale::Scaling;
use std::io::{BufReader, Read};
use std::ops::Range;
use std::path::{Path, PathBuf};
use volbrick_opener::SourceReader;
use volbrick_raw::RawSource;
use volbrick_source::endian::Endian;
use volbrick_source::{check_slab_request, Header, SequentialCursor, SourceError, VolumeSource};

/// Options for [`open`].
#[derive(Debug, Clone)]
pub struct NiftiOptions {
    /// Apply `scl_slope`/`scl_inter` (default true). When false the stored values are delivered
    /// as they are and the slope/intercept are only recorded in the metadata.
    pub apply_scaling: bool,
}

impl Default for NiftiOptions {
    fn default() -> Self {
        NiftiOptions {
            apply_scaling: true,
        }
    }
}

/// True if `first_bytes` (the start of a file, ideally at least 4 KiB of it) look like NIfTI-1:
/// the magic `n+1\0` or `ni1\0` at byte 344, either directly or after inflating a gzip stream.
pub fn sniff(first_bytes: &[u8]) -> bool {
    let has_magic =
        |b: &[u8]| b.len() >= HEADER_BYTES && matches!(&b[344..348], b"n+1\0" | b"ni1\0");
    if has_magic(first_bytes) {
        return true;
    }
    if first_bytes.len() >= 2 && first_bytes[0] == 0x1f && first_bytes[1] == 0x8b {
        let mut dec = MultiGzDecoder::new(first_bytes);
        let mut head = [0u8; HEADER_BYTES];
        let mut got = 0;
        while got < HEADER_BYTES {
            match dec.read(&mut head[got..]) {
                Ok(0) | Err(_) => break,
                Ok(n) => got += n,
            }
        }
        return has_magic(&head[..got]);
    }
    false
}

/// Opens a NIfTI-1 file. `path` may be a `.nii`/`.nii.gz`, or either half of a `.hdr`/`.img`
/// pair. The header is validated completely before anything sized by the file is allocated.
pub fn open(path: &Path, opts: &NiftiOptions) -> Result<NiftiSource, SourceError> {
    let (hdr_path, img_hint) = split_pair(path);
    let bytes = read_head(&hdr_path)?;
    let raw = header::parse(&hdr_path, &bytes)?;
    let disk = header::disk_type(&hdr_path, &raw)?;
    let shape = header::shape(&hdr_path, &raw)?;
    let offset = header::vox_offset(&hdr_path, &raw)?;
    if disk.interleaved > 1 && shape.planes > 1 {
        return Err(SourceError::unsupported(
            &hdr_path,
            format!(
                "header field `dim[5]`: a vector of {} RGB/RGBA values per voxel",
                shape.planes
            ),
        ));
    }
    let geo = geometry::geometry(&hdr_path, &raw)?;
    let scaling = if disk.interleaved == 1 {
        scale::decide(disk.voxel_type, raw.scl_slope, raw.scl_inter)
    } else {
        None
    };
    let applied = scaling.filter(|_| opts.apply_scaling);
    let out_type = applied.map_or(disk.voxel_type, |s| s.out);
    let components = disk.interleaved.saturating_mul(shape.planes);
    let mut h = Header::new(shape.dims, out_type, components);
    h.spacing = geo.spacing;
    h.origin = geo.origin;
    h.direction = geo.direction;
    h.validate(&hdr_path)?;

    let md = &mut h.metadata;
    md.insert("nifti.datatype".into(), disk.code.to_string());
    md.insert(
        "nifti.byte_order".into(),
        format!("{:?}", raw.endian).to_lowercase(),
    );
    md.insert("nifti.transform".into(), geo.transform.into());
    md.insert("nifti.qform_code".into(), raw.qform_code.to_string());
    md.insert("nifti.sform_code".into(), raw.sform_code.to_string());
    if raw.intent_code != 0 {
        md.insert("nifti.intent_code".into(), raw.intent_code.to_string());
    }
    if !raw.descrip.trim().is_empty() {
        md.insert("nifti.descrip".into(), raw.descrip.trim().to_string());
    }
    if let Some(s) = scaling {
        md.insert("nifti.scl_slope".into(), format!("{}", raw.scl_slope));
        md.insert("nifti.scl_inter".into(), format!("{}", raw.scl_inter));
        md.insert("nifti.stored_type".into(), s.raw.name().into());
        md.insert(
            "nifti.scaling".into(),
            if applied.is_some() {
                format!("applied: value = stored × {} + {}", s.slope, s.inter)
            } else {
                "not applied".into()
            },
        );
    }

    let data_path = match raw.magic {
        Magic::Single => hdr_path.clone(),
        Magic::Pair => match img_hint {
            Some(p) => p,
            None => find_img(&hdr_path)?,
        },
    };
    md.insert("nifti.data_file".into(), data_path.display().to_string());
    let plane_slice_bytes =
        shape.dims[0] * shape.dims[1] * disk.voxel_type.size() as u64 * disk.interleaved as u64;
    let plane_bytes = plane_slice_bytes * shape.dims[2];
    let gz = is_gzip(&data_path)?;
    let data = if gz {
        h.metadata.insert("nifti.compression".into(), "gzip".into());
        let mut planes = Vec::new();
        for p in 0..shape.planes as u64 {
            planes.push(GzPlane {
                dec: None,
                start: offset + p * plane_bytes,
                pos: 0,
            });
        }
        Data::Gzip {
            planes,
            cursor: SequentialCursor::default(),
        }
    } else {
        let mut planes = Vec::new();
        for p in 0..shape.planes as u64 {
            let ph = Header::new(shape.dims, disk.voxel_type, disk.interleaved);
            planes.push(RawSource::from_header(
                &data_path,
                ph,
                offset + p * plane_bytes,
                raw.endian,
                "nifti",
            )?);
        }
        Data::Raw(planes)
    };
    Ok(NiftiSource {
        header: h,
        hdr_path: hdr_path.clone(),
        data_path,
        data,
        scaling: applied,
        endian: raw.endian,
        raw_size: disk.voxel_type.size(),
        plane_slice_bytes,
        plane_bytes,
        planes: shape.planes as usize,
        scratch: Vec::new(),
        converted: Vec::new(),
    })
}

/// For `x.img`/`x.img.gz` returns (`x.hdr`, Some(img)); otherwise (path, None).
fn split_pair(path: &Path) -> (PathBuf, Option<PathBuf>) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    for (ext, hdrs) in [
        (".img.gz", [".hdr.gz", ".hdr"]),
        (".img", [".hdr", ".hdr.gz"]),
    ] {
        if lower.ends_with(ext) {
            let stem = &name[..name.len() - ext.len()];
            let upper = name[name.len() - ext.len()..]
                .chars()
                .any(|c| c.is_ascii_uppercase());
            for h in hdrs {
                let h = if upper {
                    h.to_ascii_uppercase()
                } else {
                    h.to_string()
                };
                let cand = path.with_file_name(format!("{stem}{h}"));
                if volbrick_opener::is_file(&cand) {
                    return (cand, Some(path.to_path_buf()));
                }
            }
            let h = if upper { ".HDR" } else { ".hdr" };
            return (
                path.with_file_name(format!("{stem}{h}")),
                Some(path.to_path_buf()),
            );
        }
    }
    (path.to_path_buf(), None)
}

/// The `.img` (or `.img.gz`) beside a `.hdr`.
fn find_img(hdr: &Path) -> Result<PathBuf, SourceError> {
    let name = hdr
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    let stem = if lower.ends_with(".hdr.gz") {
        &name[..name.len() - 7]
    } else if lower.ends_with(".hdr") {
        &name[..name.len() - 4]
    } else {
        &name[..]
    };
    for ext in [".img", ".img.gz", ".IMG", ".IMG.GZ"] {
        let cand = hdr.with_file_name(format!("{stem}{ext}"));
        if volbrick_opener::is_file(&cand) {
            return Ok(cand);
        }
    }
    Err(SourceError::field(
        hdr,
        "magic",
        format!("\"ni1\" says the voxels are in a separate {stem}.img (or .img.gz), which does not exist"),
    ))
}

/// A sequential reader of `path`: the file, or an `s3://` object read in 16 MiB ranges.
fn open_reader(path: &Path) -> Result<SourceReader, SourceError> {
    volbrick_opener::open(path, volbrick_opener::Kind::Scan)
        .and_then(volbrick_opener::Source::into_reader)
        .map_err(|e| SourceError::io(path, e.into_io()))
}

fn is_gzip(path: &Path) -> Result<bool, SourceError> {
    let m = volbrick_opener::open(path, volbrick_opener::Kind::Scan)
        .and_then(|s| s.read_head(2))
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    Ok(m == [0x1f, 0x8b])
}

/// Reads up to the first 348 bytes of the header file, inflating it if it is gzipped.
fn read_head(path: &Path) -> Result<Vec<u8>, SourceError> {
    let gz = is_gzip(path)?;
    // the header is in the first bytes (inflated: a 348-byte header needs far fewer than 1 MiB
    // of a gzip stream); an object is read by one ranged GET of them
    let f = volbrick_opener::open(path, volbrick_opener::Kind::Scan)
        .and_then(|s| s.head_reader(1 << 20))
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    let mut r: Box<dyn Read> = if gz {
        Box::new(MultiGzDecoder::new(BufReader::new(f)))
    } else {
        Box::new(f)
    };
    let mut buf = vec![0u8; HEADER_BYTES];
    let mut got = 0;
    while got < HEADER_BYTES {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(gz_error(path, e, got as u64, HEADER_BYTES as u64, "header")),
        }
    }
    buf.truncate(got);
    if got == 0 {
        return Err(SourceError::malformed(
            path,
            "file is empty: a NIfTI-1 header needs 348 bytes",
        ));
    }
    Ok(buf)
}

fn gz_error(path: &Path, e: std::io::Error, at: u64, want: u64, what: &str) -> SourceError {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        SourceError::malformed(
            path,
            format!("file is truncated: the gzip stream ends inside the {what} (decompressed byte {at} of {want} needed)"),
        )
    } else {
        SourceError::Corrupt {
            path: path.into(),
            message: format!(
                "gzip stream is damaged in the {what} (near decompressed byte {at}): {e}"
            ),
        }
    }
}

struct GzPlane {
    dec: Option<MultiGzDecoder<BufReader<SourceReader>>>,
    /// Decompressed offset where this plane's voxels start.
    start: u64,
    /// Decompressed bytes consumed so far.
    pos: u64,
}

enum Data {
    Raw(Vec<RawSource>),
    Gzip {
        planes: Vec<GzPlane>,
        cursor: SequentialCursor,
    },
}

/// An open NIfTI-1 volume.
pub struct NiftiSource {
    header: Header,
    hdr_path: PathBuf,
    data_path: PathBuf,
    data: Data,
    scaling: Option<Scaling>,
    endian: Endian,
    raw_size: usize,
    plane_slice_bytes: u64,
    plane_bytes: u64,
    planes: usize,
    scratch: Vec<u8>,
    converted: Vec<u8>,
}

impl std::fmt::Debug for NiftiSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NiftiSource")
            .field("header", &self.header)
            .field("data_path", &self.data_path)
            .field("gzip", &matches!(self.data, Data::Gzip { .. }))
            .finish()
    }
}

impl NiftiSource {
    /// The file the voxels are read from.
    pub fn data_path(&self) -> &Path {
        &self.data_path
    }

    /// True when the payload is gzipped (slabs must then be read in ascending order).
    pub fn is_compressed(&self) -> bool {
        matches!(self.data, Data::Gzip { .. })
    }

    /// Reads plane `p`'s raw little-endian bytes of slices `z` into `out`.
    fn read_plane(&mut self, p: usize, z: &Range<u64>, out: &mut [u8]) -> Result<(), SourceError> {
        let nz = self.header.dims[2];
        match &mut self.data {
            Data::Raw(planes) => planes[p].read_slab(z.clone(), out),
            Data::Gzip { planes, .. } => {
                let path = &self.data_path;
                let plane = &mut planes[p];
                let total = plane.start + self.plane_bytes;
                if plane.dec.is_none() {
                    let f = open_reader(path)?;
                    plane.dec = Some(MultiGzDecoder::new(BufReader::with_capacity(1 << 18, f)));
                }
                let dec = plane
                    .dec
                    .as_mut()
                    .ok_or_else(|| SourceError::BadRequest("no decoder".into()))?;
                let want = plane.start + z.start * self.plane_slice_bytes;
                if plane.pos < want {
                    let skip = want - plane.pos;
                    let n = std::io::copy(&mut dec.by_ref().take(skip), &mut std::io::sink())
                        .map_err(|e| gz_error(path, e, plane.pos, total, "voxel data"))?;
                    plane.pos += n;
                    if n < skip {
                        return Err(truncated(path, plane.pos, total));
                    }
                }
                let mut got = 0usize;
                while got < out.len() {
                    match dec.read(&mut out[got..]) {
                        Ok(0) => return Err(truncated(path, plane.pos + got as u64, total)),
                        Ok(n) => got += n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => {
                            return Err(gz_error(
                                path,
                                e,
                                plane.pos + got as u64,
                                total,
                                "voxel data",
                            ))
                        }
                    }
                }
                plane.pos += got as u64;
                self.endian.to_little(out, self.raw_size);
                if z.end == nz && p + 1 == self.planes {
                    // Read to the end so the gzip trailer (CRC-32, length) is verified; the
                    // stream must end with the voxels the header declares (stopped 1 byte past).
                    use volbrick_source::bounded::{expect_at_most, DecodeError};
                    expect_at_most(dec, 0).map_err(|e| match e {
                        DecodeError::Io(e) => SourceError::Corrupt {
                            path: path.clone(),
                            message: format!(
                                "gzip stream fails its check after the voxel data: {e}"
                            ),
                        },
                        _ => SourceError::malformed(
                            path,
                            format!(
                                "the gzip stream decodes to more than the {total} bytes the header (vox_offset, dim, datatype) declares"
                            ),
                        ),
                    })?;
                }
                Ok(())
            }
        }
    }
}

fn truncated(path: &Path, at: u64, total: u64) -> SourceError {
    SourceError::malformed(
        path,
        format!(
            "file is truncated: the gzip stream ends after {at} decompressed bytes, but the header (vox_offset, dim, datatype) promises {total}"
        ),
    )
}

impl VolumeSource for NiftiSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        if z.start == z.end {
            return Ok(());
        }
        if let Data::Gzip { cursor, .. } = &mut self.data {
            cursor.advance(&z)?;
        }
        if self.planes == 1 && self.scaling.is_none() {
            return self.read_plane(0, &z, buf);
        }
        let raw_len = ((z.end - z.start) * self.plane_slice_bytes) as usize;
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut converted = std::mem::take(&mut self.converted);
        scratch.resize(raw_len, 0);
        let out_size = self.header.voxel_type.size();
        let mut result = Ok(());
        for p in 0..self.planes {
            if let Err(e) = self.read_plane(p, &z, &mut scratch) {
                result = Err(e);
                break;
            }
            let vals: &[u8] = match &self.scaling {
                Some(s) => {
                    converted.resize(raw_len / self.raw_size * out_size, 0);
                    s.apply(&scratch, &mut converted);
                    &converted
                }
                None => &scratch,
            };
            if self.planes == 1 {
                buf.copy_from_slice(vals);
            } else {
                let stride = out_size * self.planes;
                for (i, v) in vals.chunks_exact(out_size).enumerate() {
                    let o = i * stride + p * out_size;
                    buf[o..o + out_size].copy_from_slice(v);
                }
            }
        }
        self.scratch = scratch;
        self.converted = converted;
        result
    }

    fn format_name(&self) -> &'static str {
        "nifti"
    }
    fn input_files(&self) -> Vec<PathBuf> {
        let mut v = vec![self.hdr_path.clone()];
        if self.data_path != self.hdr_path {
            v.push(self.data_path.clone());
        }
        v
    }
}
