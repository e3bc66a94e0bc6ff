//! Uncompressed payloads spread over several files (NRRD `LIST` / patterns, MetaImage `LIST`).
use std::ops::Range;
use std::path::PathBuf;
use volbrick_source::aligned::AlignedReader;
use volbrick_source::endian::Endian;
use volbrick_source::{check_slab_request, Header, SourceError, VolumeSource};

/// Reads a volume whose raw payload is the concatenation of several files, each holding the same
/// number of bytes at its own offset. Random access; every read goes through
/// [`AlignedReader`] (16 MiB aligned requests), one file open at a time.
#[derive(Debug)]
pub struct MultiRawSource {
    header: Header,
    files: Vec<(PathBuf, u64)>,
    bytes_per_file: u64,
    base: u64,
    endian: Endian,
    name: &'static str,
    open: Option<(usize, AlignedReader)>,
}

impl MultiRawSource {
    /// `files` are (path, data offset) in order; the volume starts `base` bytes into their
    /// concatenation. The caller has validated the header and checked every file's length.
    pub fn new(
        header: Header,
        files: Vec<(PathBuf, u64)>,
        bytes_per_file: u64,
        base: u64,
        endian: Endian,
        name: &'static str,
    ) -> MultiRawSource {
        MultiRawSource {
            header,
            files,
            bytes_per_file,
            base,
            endian,
            name,
            open: None,
        }
    }

    /// The data files and their data offsets, in order.
    pub fn files(&self) -> &[(PathBuf, u64)] {
        &self.files
    }

    fn reader(&mut self, index: usize) -> Result<&mut AlignedReader, SourceError> {
        if self.open.as_ref().map(|(i, _)| *i) != Some(index) {
            let r = AlignedReader::open(&self.files[index].0)?;
            self.open = Some((index, r));
        }
        match self.open.as_mut() {
            Some((_, r)) => Ok(r),
            None => Err(SourceError::BadRequest("no data file open".into())),
        }
    }
}

impl VolumeSource for MultiRawSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        let mut pos = self.base + z.start * self.header.slice_bytes();
        let mut done = 0usize;
        while done < buf.len() {
            let index = (pos / self.bytes_per_file) as usize;
            let local = pos % self.bytes_per_file;
            if index >= self.files.len() {
                return Err(SourceError::BadRequest(
                    "read beyond the last data file".into(),
                ));
            }
            let n = ((self.bytes_per_file - local) as usize).min(buf.len() - done);
            let off = self.files[index].1 + local;
            self.reader(index)?.read_at(off, &mut buf[done..done + n])?;
            done += n;
            pos += n as u64;
        }
        self.endian.to_little(buf, self.header.voxel_type.size());
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        self.name
    }
}
