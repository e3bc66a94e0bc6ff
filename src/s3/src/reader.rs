//! A sequential reader of one object: ranges of [`IO_SIZE`] fetched ahead of the reader.

use std::collections::VecDeque;
use std::io::{self, Read, Seek, SeekFrom};
use std::sync::Arc;

use bytes::Bytes;
use tokio::task::JoinHandle;

use crate::client::{block_on, spawn, Inner};
use crate::{S3Client, S3Error, IO_SIZE};

/// How an [`S3Reader`] fetches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReaderOptions {
    /// Bytes per request (default [`IO_SIZE`]).
    pub chunk: u64,
    /// Requests kept in flight ahead of the reading position (default 2).
    pub read_ahead: usize,
    /// Ranges read before that are kept for a reader that seeks back (default 2: a TIFF's
    /// page directories at the end of the file while its pages are read from the start).
    /// Memory stays within `(1 + read_ahead + keep) * chunk`, whatever the object's size; with
    /// `keep` 0 a range is freed as soon as it is read to its end.
    pub keep: usize,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        ReaderOptions {
            chunk: IO_SIZE,
            read_ahead: 2,
            keep: 2,
        }
    }
}

type Fetch = JoinHandle<Result<Bytes, S3Error>>;

/// A sequential reader of one object (`Read + Seek`), fetching ranges ahead of the position.
pub struct S3Reader {
    inner: Arc<Inner>,
    key: String,
    size: u64,
    pos: u64,
    opts: ReaderOptions,
    current: Option<(u64, Bytes)>,
    /// Ranges read before `current`, most recent first (at most `opts.keep`).
    kept: VecDeque<(u64, Bytes)>,
    ahead: VecDeque<(u64, Fetch)>,
}

impl std::fmt::Debug for S3Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("S3Reader")
            .field("url", &self.inner.url(&self.key))
            .field("size", &self.size)
            .field("pos", &self.pos)
            .finish()
    }
}

impl S3Client {
    /// A sequential reader of the object at `key` with the default [`ReaderOptions`].
    pub fn reader(&self, key: &str) -> Result<S3Reader, S3Error> {
        self.reader_with(key, ReaderOptions::default())
    }

    /// A sequential reader of the object at `key`.
    pub fn reader_with(&self, key: &str, opts: ReaderOptions) -> Result<S3Reader, S3Error> {
        self.check_chunk(key, &opts)?;
        let info = self.head(key)?;
        self.reader_sized(key, info.size, opts)
    }

    /// A sequential reader of the object at `key` whose size is known (a `HEAD` already sent).
    pub fn reader_sized(
        &self,
        key: &str,
        size: u64,
        opts: ReaderOptions,
    ) -> Result<S3Reader, S3Error> {
        self.check_chunk(key, &opts)?;
        Ok(S3Reader {
            inner: Arc::clone(&self.inner),
            key: key.to_string(),
            size,
            pos: 0,
            opts: ReaderOptions {
                chunk: opts.chunk,
                read_ahead: opts.read_ahead.min(16),
                keep: opts.keep.min(16),
            },
            current: None,
            kept: VecDeque::new(),
            ahead: VecDeque::new(),
        })
    }

    fn check_chunk(&self, key: &str, opts: &ReaderOptions) -> Result<(), S3Error> {
        if opts.chunk == 0 || opts.chunk > IO_SIZE * 4 {
            return Err(S3Error::Invalid {
                url: self.url(key),
                detail: format!(
                    "a read chunk of {} bytes is outside 1..={}",
                    opts.chunk,
                    IO_SIZE * 4
                ),
            });
        }
        Ok(())
    }
}

impl S3Reader {
    /// The object's size, as `HEAD` gave it when the reader was opened.
    pub fn len(&self) -> u64 {
        self.size
    }

    /// Whether the object is empty.
    pub fn is_empty(&self) -> bool {
        self.size == 0
    }

    fn chunk_range(&self, idx: u64) -> std::ops::Range<u64> {
        let start = idx * self.opts.chunk;
        start..(start + self.opts.chunk).min(self.size)
    }

    fn fetch(&self, idx: u64) -> Result<Fetch, S3Error> {
        let inner = Arc::clone(&self.inner);
        let key = self.key.clone();
        let range = self.chunk_range(idx);
        spawn(&self.inner.url(&self.key), async move {
            inner.get_range(&key, range).await
        })
    }

    fn cancel_ahead(&mut self) {
        for (_, h) in self.ahead.drain(..) {
            h.abort();
        }
    }

    /// Makes chunk `idx` current, then keeps `read_ahead` following chunks in flight.
    fn load(&mut self, idx: u64) -> Result<(), S3Error> {
        if self.current.as_ref().is_some_and(|(i, _)| *i == idx) {
            return Ok(());
        }
        if let Some(prev) = self.current.take() {
            self.kept.push_front(prev);
        }
        if let Some(k) = self.kept.iter().position(|(i, _)| *i == idx) {
            // a range read before: no request, and the read-ahead stays as it is
            self.current = self.kept.remove(k);
            self.kept.truncate(self.opts.keep);
            return Ok(());
        }
        self.kept.truncate(self.opts.keep);
        let url = self.inner.url(&self.key);
        let handle = match self.ahead.front() {
            Some((i, _)) if *i == idx => self.ahead.pop_front().map(|(_, h)| h),
            _ => {
                self.cancel_ahead();
                None
            }
        };
        let handle = match handle {
            Some(h) => h,
            None => self.fetch(idx)?,
        };
        // The read-ahead is topped up before waiting, so that `read_ahead` requests stay in
        // flight behind the one waited for (not one fewer while waiting).
        let last = self.size.div_ceil(self.opts.chunk);
        let mut next = self.ahead.back().map_or(idx + 1, |(i, _)| i + 1);
        while self.ahead.len() < self.opts.read_ahead && next < last {
            let h = self.fetch(next)?;
            self.ahead.push_back((next, h));
            next += 1;
        }
        let data = block_on(&url, async {
            handle.await.map_err(|e| S3Error::Remote {
                url: url.clone(),
                op: "GET range",
                detail: e.to_string(),
            })?
        })?;
        self.current = Some((idx, data));
        Ok(())
    }
}

impl Read for S3Reader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.pos >= self.size || buf.is_empty() {
            return Ok(0);
        }
        let idx = self.pos / self.opts.chunk;
        self.load(idx).map_err(io::Error::other)?;
        let Some((_, data)) = &self.current else {
            return Ok(0);
        };
        let off = (self.pos - idx * self.opts.chunk) as usize;
        let n = buf.len().min(data.len().saturating_sub(off));
        buf[..n].copy_from_slice(&data[off..off + n]);
        self.pos += n as u64;
        if self.opts.keep == 0 && off + n == data.len() {
            // read to its end and nothing is kept: free the range now, not at the next read
            self.current = None;
        }
        Ok(n)
    }
}

impl Seek for S3Reader {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let target = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.size.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = target.ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "{}: seek before the start or past u64",
                    self.inner.url(&self.key)
                ),
            )
        })?;
        Ok(self.pos)
    }
}

impl Drop for S3Reader {
    fn drop(&mut self) {
        self.cancel_ahead();
    }
}
