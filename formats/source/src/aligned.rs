//! Bulk reads as 16 MiB requests at 16 MiB-aligned file offsets.
//!
//! Readers of uncompressed payloads (raw, raw-encoded NRRD and MetaImage, the container) read
//! through [`AlignedReader`]: every request it sends to the operating system starts at a multiple
//! of [`BULK_ALIGN`] and is [`BULK_ALIGN`] long, except the last one of a file, which may be
//! shorter. Counters in [`IoStats`] make that checkable (see `docs/performance.md`).
use crate::SourceError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Size and alignment of bulk I/O requests: 16 MiB.
pub const BULK_ALIGN: u64 = 16 << 20;

static READ_REQUESTS: AtomicU64 = AtomicU64::new(0);
static READ_BYTES: AtomicU64 = AtomicU64::new(0);
static ALIGNED_READ_REQUESTS: AtomicU64 = AtomicU64::new(0);
static ALIGNED_READ_BYTES: AtomicU64 = AtomicU64::new(0);

/// Process-wide counters of bulk read requests (for the 16 MiB evidence in the docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IoStats {
    /// Read requests issued.
    pub requests: u64,
    /// Bytes returned by them.
    pub bytes: u64,
    /// Requests that started at a 16 MiB-aligned offset and were 16 MiB long or ended at EOF.
    pub aligned_requests: u64,
    /// Bytes moved by those.
    pub aligned_bytes: u64,
}

/// A snapshot of the process-wide read counters.
pub fn read_stats() -> IoStats {
    IoStats {
        requests: READ_REQUESTS.load(Ordering::Relaxed),
        bytes: READ_BYTES.load(Ordering::Relaxed),
        aligned_requests: ALIGNED_READ_REQUESTS.load(Ordering::Relaxed),
        aligned_bytes: ALIGNED_READ_BYTES.load(Ordering::Relaxed),
    }
}

/// Records one request for the counters; `aligned` says whether it met the 16 MiB rule.
pub fn record_read(bytes: u64, aligned: bool) {
    READ_REQUESTS.fetch_add(1, Ordering::Relaxed);
    READ_BYTES.fetch_add(bytes, Ordering::Relaxed);
    if aligned {
        ALIGNED_READ_REQUESTS.fetch_add(1, Ordering::Relaxed);
        ALIGNED_READ_BYTES.fetch_add(bytes, Ordering::Relaxed);
    }
}

/// Reads arbitrary byte ranges of a file while only ever asking the OS for aligned 16 MiB chunks.
///
/// One chunk is cached, so sequential reads of small pieces cost one request per 16 MiB; a read
/// that covers whole chunks goes straight into the caller's buffer without a copy.
#[derive(Debug)]
pub struct AlignedReader {
    src: volbrick_opener::Source,
    path: PathBuf,
    file_len: u64,
    chunk: Vec<u8>,
    chunk_index: Option<u64>,
}

impl AlignedReader {
    /// Opens `path` for aligned reading.
    pub fn open(path: &Path) -> Result<AlignedReader, SourceError> {
        // a local file or an `s3://` object (its chunks are ranged GETs)
        let src = volbrick_opener::open(path, volbrick_opener::Kind::Scan)
            .map_err(|e| SourceError::io(path, e.into_io()))?;
        let file_len = src.len().unwrap_or(0);
        Ok(AlignedReader {
            src,
            path: path.to_path_buf(),
            file_len,
            chunk: Vec::new(),
            chunk_index: None,
        })
    }

    /// Length of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn chunk_len(&self, index: u64) -> usize {
        let start = index * BULK_ALIGN;
        (self.file_len.saturating_sub(start)).min(BULK_ALIGN) as usize
    }

    fn read_chunk_into(&self, index: u64, out: &mut [u8]) -> Result<(), SourceError> {
        let start = index * BULK_ALIGN;
        self.src.read_at(start, out).map_err(|e| {
            let e = e.into_io();
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                SourceError::malformed(&self.path, "file shrank while it was being read")
            } else {
                SourceError::io(&self.path, e)
            }
        })?;
        record_read(out.len() as u64, true);
        Ok(())
    }

    /// Fills `out` with the file's bytes at `offset..offset + out.len()`.
    ///
    /// Errors with [`SourceError::Malformed`] naming the expected and actual file length if the
    /// range runs past the end of the file.
    pub fn read_at(&mut self, offset: u64, out: &mut [u8]) -> Result<(), SourceError> {
        let end = offset
            .checked_add(out.len() as u64)
            .ok_or_else(|| SourceError::BadRequest("read range overflows".into()))?;
        if end > self.file_len {
            return Err(SourceError::malformed(
                &self.path,
                format!(
                    "file is truncated: reading bytes {offset}..{end} needs at least {end} bytes, the file has {}",
                    self.file_len
                ),
            ));
        }
        let mut pos = offset;
        let mut done = 0usize;
        while done < out.len() {
            let index = pos / BULK_ALIGN;
            let in_chunk = (pos - index * BULK_ALIGN) as usize;
            let clen = self.chunk_len(index);
            let want = out.len() - done;
            if in_chunk == 0 && want >= clen && self.chunk_index != Some(index) {
                // Whole chunk wanted: read it straight into the caller's buffer.
                self.read_chunk_into(index, &mut out[done..done + clen])?;
                done += clen;
                pos += clen as u64;
                continue;
            }
            if self.chunk_index != Some(index) {
                let mut chunk = std::mem::take(&mut self.chunk);
                chunk.resize(clen, 0);
                let r = self.read_chunk_into(index, &mut chunk);
                self.chunk = chunk;
                r?;
                self.chunk_index = Some(index);
            }
            let n = (clen - in_chunk).min(want);
            out[done..done + n].copy_from_slice(&self.chunk[in_chunk..in_chunk + n]);
            done += n;
            pos += n as u64;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn reads_ranges_across_chunks() {
        let dir = std::env::temp_dir().join(format!("vb-aligned-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.bin");
        let n = (BULK_ALIGN as usize) + 12345;
        let data: Vec<u8> = (0..n).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::File::create(&p).unwrap().write_all(&data).unwrap();
        let mut r = AlignedReader::open(&p).unwrap();
        let mut out = vec![0u8; 5000];
        let off = BULK_ALIGN as usize - 2000;
        r.read_at(off as u64, &mut out).unwrap();
        assert_eq!(out, &data[off..off + 5000]);
        let mut all = vec![0u8; n];
        r.read_at(0, &mut all).unwrap();
        assert_eq!(all, data);
        let mut past = vec![0u8; 10];
        let e = r.read_at(n as u64 - 5, &mut past).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
