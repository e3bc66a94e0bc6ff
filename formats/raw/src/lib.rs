//! Reader for headerless raw voxel files (and the raw payload of other formats).
//!
//! [`RawSource`] reads `dims × type × components` voxels that start `header_bytes` into a file,
//! in either byte order, through 16 MiB aligned requests ([`volbrick_source::aligned`]). NRRD and
//! MetaImage readers reuse it for their uncompressed payloads via [`RawSource::from_header`].
#![deny(missing_docs)]

use std::ops::Range;
use std::path::{Path, PathBuf};
use volbrick_source::aligned::AlignedReader;
use volbrick_source::endian::Endian;
use volbrick_source::{check_slab_request, Header, SourceError, VolumeSource, VoxelType};

/// What the user tells us about a raw file.
#[derive(Debug, Clone)]
pub struct RawOptions {
    /// Voxels along x, y, z.
    pub dims: [u64; 3],
    /// Scalar type.
    pub voxel_type: VoxelType,
    /// Byte order of the file.
    pub endian: Endian,
    /// Bytes to skip at the start of the file.
    pub header_bytes: u64,
    /// Components per voxel (1–4).
    pub components: u32,
}

/// A raw payload inside a file, read in z-slabs with random access.
#[derive(Debug)]
pub struct RawSource {
    header: Header,
    reader: AlignedReader,
    data_offset: u64,
    endian: Endian,
    name: &'static str,
}

impl RawSource {
    /// Opens a headerless raw file; the file size must be exactly
    /// `header_bytes + dims × type size × components`.
    pub fn open(path: &Path, opts: &RawOptions) -> Result<RawSource, SourceError> {
        let header = Header::new(opts.dims, opts.voxel_type, opts.components);
        header.validate(path)?;
        let reader = AlignedReader::open(path)?;
        let want = header
            .total_bytes()
            .checked_add(opts.header_bytes)
            .ok_or_else(|| SourceError::field(path, "header-bytes", "header size overflows"))?;
        let found = reader.file_len();
        if found != want {
            return Err(SourceError::malformed(
                path,
                format!(
                    "file size mismatch: expected {want} bytes ({} header + {}×{}×{} voxels × {} bytes × {} components), found {found} bytes",
                    opts.header_bytes,
                    opts.dims[0],
                    opts.dims[1],
                    opts.dims[2],
                    opts.voxel_type.size(),
                    opts.components
                ),
            ));
        }
        Ok(RawSource {
            header,
            reader,
            data_offset: opts.header_bytes,
            endian: opts.endian,
            name: "raw",
        })
    }

    /// Wraps the uncompressed payload of another format: `header` must already be validated; the
    /// payload starts at `data_offset` and must fit in the file (a shorter file is an error naming
    /// both sizes). `name` is reported by [`VolumeSource::format_name`].
    pub fn from_header(
        path: &Path,
        header: Header,
        data_offset: u64,
        endian: Endian,
        name: &'static str,
    ) -> Result<RawSource, SourceError> {
        header.validate(path)?;
        let reader = AlignedReader::open(path)?;
        let want = header
            .total_bytes()
            .checked_add(data_offset)
            .ok_or_else(|| SourceError::malformed(path, "data offset overflows"))?;
        if reader.file_len() < want {
            return Err(SourceError::malformed(
                path,
                format!(
                    "file is truncated: the header promises {} bytes of voxels from byte {data_offset}, so at least {want} bytes, but the file has {}",
                    header.total_bytes(),
                    reader.file_len()
                ),
            ));
        }
        Ok(RawSource {
            header,
            reader,
            data_offset,
            endian,
            name,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        self.reader.path()
    }

    /// The path as an owned value.
    pub fn path_buf(&self) -> PathBuf {
        self.reader.path().to_path_buf()
    }
}

impl VolumeSource for RawSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        let off = self.data_offset + z.start * self.header.slice_bytes();
        self.reader.read_at(off, buf)?;
        self.endian.to_little(buf, self.header.voxel_type.size());
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        self.name
    }
    fn input_files(&self) -> Vec<PathBuf> {
        vec![self.path_buf()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use volbrick_source::conformance::check_source;

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
        p
    }

    #[test]
    fn big_endian_u16_with_header_conforms() {
        let dir = tempfile::tempdir().unwrap();
        let dims = [5u64, 3, 7];
        let n = (dims[0] * dims[1] * dims[2]) as usize;
        let vals: Vec<u16> = (0..n).map(|i| (i as u16).wrapping_mul(977)).collect();
        let mut file = vec![0xAAu8; 13];
        let mut le = Vec::new();
        for v in &vals {
            file.extend_from_slice(&v.to_be_bytes());
            le.extend_from_slice(&v.to_le_bytes());
        }
        let p = write(dir.path(), "v.raw", &file);
        let opts = RawOptions {
            dims,
            voxel_type: VoxelType::U16,
            endian: Endian::Big,
            header_bytes: 13,
            components: 1,
        };
        check_source(
            "raw-be",
            || Box::new(RawSource::open(&p, &opts).unwrap()),
            &le,
        );
    }

    #[test]
    fn size_mismatch_names_both_sizes() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "v.raw", &[0u8; 99]);
        let opts = RawOptions {
            dims: [10, 10, 1],
            voxel_type: VoxelType::U8,
            endian: Endian::Little,
            header_bytes: 0,
            components: 1,
        };
        let e = RawSource::open(&p, &opts).unwrap_err().to_string();
        assert!(
            e.contains("expected 100 bytes") && e.contains("found 99 bytes"),
            "{e}"
        );
    }

    #[test]
    fn overflowing_dims_are_a_limit_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "v.raw", &[0u8; 8]);
        let opts = RawOptions {
            dims: [u64::MAX / 2, 3, 1],
            voxel_type: VoxelType::U8,
            endian: Endian::Little,
            header_bytes: 0,
            components: 1,
        };
        assert!(matches!(
            RawSource::open(&p, &opts),
            Err(SourceError::Limit { .. })
        ));
        let opts = RawOptions {
            dims: [1 << 20, 1 << 20, 1],
            ..opts
        };
        assert!(matches!(
            RawSource::open(&p, &opts),
            Err(SourceError::Limit { .. })
        ));
    }
}
