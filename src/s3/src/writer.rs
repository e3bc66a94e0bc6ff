//! The staged writer: a multipart upload that becomes an object only when completed.

use std::collections::VecDeque;
use std::io::{self, Write};
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use bytes::Bytes;
use object_store::multipart::{MultipartStore, PartId};
use object_store::path::Path;
use object_store::PutPayload;
use tokio::task::JoinHandle;

use crate::client::{block_on, spawn, Inner};
use crate::{S3Client, S3Error};

/// The smallest part (all but the last part of an upload are at least this).
pub const MIN_PART_SIZE: u64 = 16 << 20;
/// S3's largest part.
pub const MAX_PART_SIZE: u64 = 5 << 30;
/// S3's most parts in one upload.
pub const MAX_PARTS: u32 = 10_000;
/// S3's largest object.
pub const MAX_OBJECT_SIZE: u64 = 5 << 40;
/// Parts per step of the growing part size without a size hint.
const GROUP: u32 = 1_000;
/// Parts of uniform size with a size hint; after them the size doubles every [`TAIL_GROUP`].
const HINTED_PARTS: u32 = 9_000;
const TAIL_GROUP: u32 = 100;
const MIB: u64 = 1 << 20;

/// The size of part `index` (0-based).
///
/// - With a size hint `h`, parts are uniform: `max(16 MiB, ceil(h / 9,000))` rounded up to a
///   MiB, so an object of the hinted size takes at most 9,000 parts. Parts 9,000 on double every
///   100 parts, so an object up to twice its hint (within 5 TiB) still fits.
/// - Without one, parts start at 16 MiB and double every 1,000 parts (capped at 5 GiB): any
///   object up to S3's 5 TiB fits in 10,000 parts, and one up to 15.6 GiB uses 16 MiB parts.
pub fn part_size(size_hint: Option<u64>, index: u32) -> u64 {
    let (base, doublings) = match size_hint {
        Some(h) => {
            let base = h
                .div_ceil(u64::from(HINTED_PARTS))
                .div_ceil(MIB)
                .saturating_mul(MIB);
            let d = index
                .checked_sub(HINTED_PARTS)
                .map_or(0, |i| i / TAIL_GROUP + 1);
            (base, d)
        }
        None => (0, index / GROUP),
    };
    let base = base.clamp(MIN_PART_SIZE, MAX_PART_SIZE);
    base.saturating_mul(1 << doublings.min(20))
        .min(MAX_PART_SIZE)
}

/// The first part index after `index` whose size may differ from that of `index`.
fn run_end(size_hint: Option<u64>, index: u32) -> u32 {
    match size_hint {
        Some(_) if index < HINTED_PARTS => HINTED_PARTS,
        Some(_) => HINTED_PARTS + ((index - HINTED_PARTS) / TAIL_GROUP + 1) * TAIL_GROUP,
        None => (index / GROUP + 1) * GROUP,
    }
    .min(MAX_PARTS)
}

/// The number of parts an object of `size` bytes takes with [`part_size`], or `None` when it
/// needs more than [`MAX_PARTS`]. An empty object takes one (empty) part.
pub fn parts_needed(size: u64, size_hint: Option<u64>) -> Option<u32> {
    let mut left = size;
    let mut parts = 0u32;
    while parts < MAX_PARTS {
        // a run of equal parts at once
        let p = part_size(size_hint, parts);
        let run = run_end(size_hint, parts) - parts;
        let run_bytes = p.saturating_mul(u64::from(run));
        if left <= run_bytes {
            return Some(parts + (left.div_ceil(p) as u32).max(1));
        }
        left -= run_bytes;
        parts += run;
    }
    None
}

/// How an [`S3Writer`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriterOptions {
    /// Replace an existing object (`--force`); without it an existing object is refused.
    pub force: bool,
    /// The expected size, when known: parts are then sized for it ([`part_size`]).
    pub size_hint: Option<u64>,
    /// Parts uploaded at once while the next one fills (0 means the default, 2). Memory stays
    /// within `(1 + parts_in_flight) * part size` (one part more with `hold_first_part`).
    pub parts_in_flight: usize,
    /// Keep the first part (its first [`part_size`] bytes) in memory and upload it last, at
    /// [`S3Writer::finish`], so that [`S3Writer::patch_first`] can still change it: a file
    /// format whose header at offset 0 is written after its body (parts may be uploaded in any
    /// order; their numbers fix their place).
    pub hold_first_part: bool,
}

struct Registered {
    token: u64,
    inner: Arc<Inner>,
    key: String,
    id: String,
}

static IN_FLIGHT: Mutex<Vec<Registered>> = Mutex::new(Vec::new());
static NEXT_TOKEN: AtomicU64 = AtomicU64::new(1);
/// Set by [`abort_in_flight_uploads`]: no upload may start after it.
static CLOSED: AtomicBool = AtomicBool::new(false);
/// Part uploads of this process under way (counted by [`PartCount`]).
static PARTS_UNDER_WAY: AtomicU64 = AtomicU64::new(0);
/// How long the signal path waits for part uploads under way to end before it aborts again.
const PART_SETTLE: std::time::Duration = std::time::Duration::from_secs(5);

/// Counts one part upload while it lives (its task is dropped when it ends or is cancelled).
struct PartCount;

impl PartCount {
    fn new() -> PartCount {
        PARTS_UNDER_WAY.fetch_add(1, Ordering::SeqCst);
        PartCount
    }
}

impl Drop for PartCount {
    fn drop(&mut self) {
        PARTS_UNDER_WAY.fetch_sub(1, Ordering::SeqCst);
    }
}

fn registry() -> std::sync::MutexGuard<'static, Vec<Registered>> {
    IN_FLIGHT.lock().unwrap_or_else(|p| p.into_inner())
}

/// Aborts every multipart upload of this process still in progress and refuses every later
/// one (for a signal handler, which exits right after: no upload of ours is left on the
/// servers). Returns how many were aborted.
pub fn abort_in_flight_uploads() -> usize {
    let all: Vec<Registered> = {
        let mut r = registry();
        CLOSED.store(true, Ordering::SeqCst);
        r.drain(..).collect()
    };
    let n = all.len();
    for r in &all {
        let _ = abort_upload(&r.inner, &r.key, &r.id);
    }
    // A part whose upload was under way can still land after the abort and bring the upload
    // back (S3 documents that an abort may have to be repeated while part uploads finish): once
    // they ended (or after a bounded wait), abort again.
    if n > 0 && PARTS_UNDER_WAY.load(Ordering::SeqCst) > 0 {
        let t = std::time::Instant::now();
        while PARTS_UNDER_WAY.load(Ordering::SeqCst) > 0 && t.elapsed() < PART_SETTLE {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        for r in &all {
            let _ = abort_upload(&r.inner, &r.key, &r.id);
        }
    }
    n
}

fn abort_upload(inner: &Arc<Inner>, key: &str, id: &str) -> Result<(), S3Error> {
    let url = inner.url(key);
    let path = inner.path(key)?;
    block_on(&url, async {
        inner.count(1, 0, 0);
        match inner.store.abort_multipart(&path, &id.to_string()).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(S3Error::from_store(&url, "abort upload", e)),
        }
    })
}

type PartTask = JoinHandle<Result<(u32, PartId), S3Error>>;

/// A staged writer of one object. Bytes written go up as the parts of a multipart upload
/// (created when the first part fills; a small object is one conditional PUT instead). The
/// object appears only at [`S3Writer::finish`]; dropping the writer unfinished, or an error,
/// aborts the upload.
pub struct S3Writer {
    inner: Arc<Inner>,
    key: String,
    path: Path,
    opts: WriterOptions,
    buf: Vec<u8>,
    /// The first part, held back ([`WriterOptions::hold_first_part`]) once it is full.
    first: Option<Vec<u8>>,
    upload: Option<(u64, String)>,
    next_part: u32,
    in_flight: VecDeque<PartTask>,
    done: Vec<(u32, PartId)>,
    written: u64,
    failed: bool,
    finished: bool,
    stale_aborted: usize,
}

impl std::fmt::Debug for S3Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("S3Writer")
            .field("url", &self.inner.url(&self.key))
            .field("written", &self.written)
            .field("upload", &self.upload.as_ref().map(|u| &u.1))
            .finish()
    }
}

impl S3Client {
    /// The ids of the multipart uploads in progress for exactly `key`.
    pub fn list_uploads(&self, key: &str) -> Result<Vec<String>, S3Error> {
        block_on(&self.url(key), self.inner.list_uploads(key))
    }

    /// A staged writer of the object at `key`. Without `force` an existing object is refused
    /// now (a `HEAD`) and again at completion (`If-None-Match: *`). Uploads in progress for
    /// `key` left by dead writers are aborted first (one writer per key is assumed).
    pub fn writer(&self, key: &str, opts: WriterOptions) -> Result<S3Writer, S3Error> {
        let url = self.url(key);
        if key.is_empty() || key.ends_with('/') {
            return Err(S3Error::Invalid {
                url,
                detail: "an output object needs a key that does not end in '/'".into(),
            });
        }
        if opts.size_hint.is_some_and(|h| h > MAX_OBJECT_SIZE) {
            return Err(S3Error::Invalid {
                url,
                detail: "the object would be larger than S3's limit of 5 TiB".into(),
            });
        }
        let path = self.inner.path(key)?;
        if !opts.force && self.exists(key)? {
            return Err(S3Error::Exists { url });
        }
        let ours: Vec<String> = registry()
            .iter()
            .filter(|r| r.inner.bucket == self.inner.bucket && r.key == key)
            .map(|r| r.id.clone())
            .collect();
        let stale = match self.list_uploads(key) {
            Ok(ids) => ids,
            // a policy without s3:ListBucketMultipartUploads, or a server without the call
            Err(S3Error::Denied { .. }) => Vec::new(),
            Err(S3Error::Remote { detail, .. }) if detail.contains("501") => Vec::new(),
            Err(e) => return Err(e),
        };
        let mut stale_aborted = 0;
        for id in stale.iter().filter(|id| !ours.contains(id)) {
            abort_upload(&self.inner, key, id)?;
            stale_aborted += 1;
        }
        Ok(S3Writer {
            inner: Arc::clone(&self.inner),
            key: key.to_string(),
            path,
            opts: WriterOptions {
                parts_in_flight: if opts.parts_in_flight == 0 {
                    2
                } else {
                    opts.parts_in_flight.min(16)
                },
                ..opts
            },
            buf: Vec::new(),
            first: None,
            upload: None,
            next_part: 0,
            in_flight: VecDeque::new(),
            done: Vec::new(),
            written: 0,
            failed: false,
            finished: false,
            stale_aborted,
        })
    }
}

impl S3Writer {
    /// The `s3://` URL written.
    pub fn url(&self) -> String {
        self.inner.url(&self.key)
    }

    /// How many stale uploads of this key the opening of the writer aborted.
    pub fn stale_aborted(&self) -> usize {
        self.stale_aborted
    }

    /// The id of the multipart upload, once one was created.
    pub fn upload_id(&self) -> Option<&str> {
        self.upload.as_ref().map(|u| u.1.as_str())
    }

    /// Parts sent or being sent so far.
    pub fn parts_started(&self) -> u32 {
        self.next_part
    }

    /// Overwrites `data` at `offset` of the first part, which
    /// [`WriterOptions::hold_first_part`] keeps in memory until [`S3Writer::finish`]. The bytes
    /// must have been written already.
    pub fn patch_first(&mut self, offset: u64, data: &[u8]) -> Result<(), S3Error> {
        let url = self.url();
        let held = match &mut self.first {
            Some(f) => f,
            None if self.next_part == 0 => &mut self.buf,
            None => {
                return Err(S3Error::Invalid {
                    url,
                    detail: "the first part was not held back; it cannot be changed".into(),
                })
            }
        };
        let end = usize::try_from(offset)
            .ok()
            .and_then(|o| o.checked_add(data.len()).map(|e| (o, e)))
            .filter(|&(_, e)| e <= held.len());
        let Some((start, end)) = end else {
            return Err(S3Error::Invalid {
                url,
                detail: format!(
                    "the patch at {offset} of {} bytes lies past the {} bytes of the first part",
                    data.len(),
                    held.len()
                ),
            });
        };
        held[start..end].copy_from_slice(data);
        Ok(())
    }

    fn part_cap(&self) -> u64 {
        part_size(self.opts.size_hint, self.next_part)
    }

    fn fail(&mut self, e: S3Error) -> S3Error {
        self.failed = true;
        self.abort_now();
        e
    }

    fn ensure_upload(&mut self) -> Result<String, S3Error> {
        if let Some((_, id)) = &self.upload {
            return Ok(id.clone());
        }
        let url = self.url();
        let interrupted = || S3Error::Invalid {
            url: url.clone(),
            detail: "interrupted: no new upload is started".into(),
        };
        if CLOSED.load(Ordering::SeqCst) {
            return Err(interrupted());
        }
        let inner = Arc::clone(&self.inner);
        let path = self.path.clone();
        let id = block_on(&url, async {
            inner.count(1, 0, 0);
            inner
                .store
                .create_multipart(&path)
                .await
                .map_err(|e| S3Error::from_store(&url, "create upload", e))
        })?;
        let token = NEXT_TOKEN.fetch_add(1, Ordering::Relaxed);
        {
            let mut r = registry();
            if CLOSED.load(Ordering::SeqCst) {
                // the signal handler ran while the upload was created: it is ours to abort
                drop(r);
                let _ = abort_upload(&self.inner, &self.key, &id);
                return Err(interrupted());
            }
            r.push(Registered {
                token,
                inner: Arc::clone(&self.inner),
                key: self.key.clone(),
                id: id.clone(),
            });
        }
        self.upload = Some((token, id.clone()));
        Ok(id)
    }

    fn wait_one(&mut self) -> Result<(), S3Error> {
        let Some(h) = self.in_flight.pop_front() else {
            return Ok(());
        };
        let url = self.url();
        let r = block_on(&url, async {
            h.await.map_err(|e| S3Error::Remote {
                url: url.clone(),
                op: "upload part",
                detail: e.to_string(),
            })?
        })?;
        self.done.push(r);
        Ok(())
    }

    /// Sends the buffer as the next part (or, the first part held back, keeps it).
    fn send_part(&mut self) -> Result<(), S3Error> {
        let data = std::mem::take(&mut self.buf);
        self.send_next(Bytes::from(data))
    }

    /// Sends `data` (a whole part) as the next part, or, the first part held back, keeps it.
    fn send_next(&mut self, data: Bytes) -> Result<(), S3Error> {
        if self.next_part >= MAX_PARTS {
            return Err(S3Error::Invalid {
                url: self.url(),
                detail: format!("the object needs more than {MAX_PARTS} parts"),
            });
        }
        let number = self.next_part;
        self.next_part += 1;
        if number == 0 && self.opts.hold_first_part {
            // a unique buffer becomes a `Vec` in place (no copy of a whole part)
            self.first = Some(Vec::from(data));
            return Ok(());
        }
        self.send(number, data)
    }

    /// Writes `buf[range]`, taking the buffer: when it is a whole part and no partial part is
    /// pending, it goes up as that part with no copy (the bytes are those [`Write::write`]
    /// would send).
    pub fn write_owned(&mut self, buf: Vec<u8>, range: Range<usize>) -> Result<(), S3Error> {
        if self.failed {
            return Err(S3Error::Invalid {
                url: self.url(),
                detail: "an earlier write failed; the upload was aborted".into(),
            });
        }
        let Some(part) = buf.get(range.clone()) else {
            return Err(S3Error::Invalid {
                url: self.url(),
                detail: "the range lies past the buffer".into(),
            });
        };
        let r = if self.buf.is_empty() && part.len() as u64 == self.part_cap() {
            self.written += part.len() as u64;
            self.send_next(Bytes::from(buf).slice(range))
        } else {
            self.write_inner(part)
        };
        r.map_err(|e| self.fail(e))
    }

    /// Uploads `data` as part `number` (0-based), keeping at most
    /// [`WriterOptions::parts_in_flight`] uploads running.
    fn send(&mut self, number: u32, data: Bytes) -> Result<(), S3Error> {
        let id = self.ensure_upload()?;
        let inner = Arc::clone(&self.inner);
        let path = self.path.clone();
        let url = self.url();
        let under_way = PartCount::new();
        let task = spawn(&url.clone(), async move {
            let _under_way = under_way;
            inner.count(1, 0, data.len() as u64);
            inner
                .store
                .put_part(&path, &id, number as usize, PutPayload::from_bytes(data))
                .await
                .map(|p| (number, p))
                .map_err(|e| S3Error::from_store(&url, "upload part", e))
        })?;
        self.in_flight.push_back(task);
        while self.in_flight.len() > self.opts.parts_in_flight {
            self.wait_one()?;
        }
        Ok(())
    }

    fn write_inner(&mut self, mut data: &[u8]) -> Result<(), S3Error> {
        while !data.is_empty() {
            let cap = self.part_cap() as usize;
            if self.buf.capacity() == 0 {
                self.buf.reserve_exact(cap.min(data.len().max(1 << 20)));
            }
            let take = (cap - self.buf.len()).min(data.len());
            self.buf.extend_from_slice(&data[..take]);
            data = &data[take..];
            self.written += take as u64;
            if self.buf.len() == cap {
                self.send_part()?;
            }
        }
        Ok(())
    }

    /// Completes the object: the last part, then the completion (or, for an object smaller
    /// than one part, a single PUT). Returns the object's size.
    pub fn finish(mut self) -> Result<u64, S3Error> {
        if self.failed {
            return Err(S3Error::Invalid {
                url: self.url(),
                detail: "an earlier write failed; the upload was aborted".into(),
            });
        }
        let r = self.finish_inner();
        match r {
            Ok(n) => {
                self.finished = true;
                self.unregister();
                Ok(n)
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    fn finish_inner(&mut self) -> Result<u64, S3Error> {
        let url = self.url();
        if self.upload.is_none() && (self.first.is_none() || self.buf.is_empty()) {
            // the whole object is one part: one conditional PUT
            let data = Bytes::from(
                self.first
                    .take()
                    .unwrap_or_else(|| std::mem::take(&mut self.buf)),
            );
            let inner = Arc::clone(&self.inner);
            let (key, force) = (self.key.clone(), self.opts.force);
            block_on(
                &url,
                async move { inner.put_whole(&key, data, force).await },
            )?;
            return Ok(self.written);
        }
        if !self.buf.is_empty() {
            self.send_part()?;
        }
        if let Some(first) = self.first.take() {
            self.send(0, Bytes::from(first))?;
        }
        while !self.in_flight.is_empty() {
            self.wait_one()?;
        }
        let mut parts: Vec<(u32, String)> = self
            .done
            .iter()
            .map(|(n, p)| (n + 1, p.content_id.clone()))
            .collect();
        parts.sort_by_key(|p| p.0);
        let id = self
            .upload
            .as_ref()
            .map(|u| u.1.clone())
            .unwrap_or_default();
        let inner = Arc::clone(&self.inner);
        let (key, force) = (self.key.clone(), self.opts.force);
        block_on(&url, async move {
            inner.complete(&key, &id, &parts, force).await
        })?;
        Ok(self.written)
    }

    /// Aborts the upload: no object appears (an existing one is left as it was).
    pub fn abort(mut self) -> Result<(), S3Error> {
        self.failed = true;
        for h in self.in_flight.drain(..) {
            h.abort();
        }
        let r = match self.upload.clone() {
            Some((_, id)) => abort_upload(&self.inner, &self.key, &id),
            None => Ok(()),
        };
        self.unregister();
        self.upload = None;
        r
    }

    fn unregister(&mut self) {
        if let Some((token, _)) = &self.upload {
            registry().retain(|r| r.token != *token);
        }
    }

    fn abort_now(&mut self) {
        for h in self.in_flight.drain(..) {
            h.abort();
        }
        if let Some((_, id)) = self.upload.clone() {
            let _ = abort_upload(&self.inner, &self.key, &id);
            self.unregister();
            self.upload = None;
        }
    }
}

impl Write for S3Writer {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        if self.failed {
            return Err(io::Error::other(format!(
                "{}: an earlier write failed; the upload was aborted",
                self.url()
            )));
        }
        match self.write_inner(data) {
            Ok(()) => Ok(data.len()),
            Err(e) => Err(io::Error::other(self.fail(e))),
        }
    }

    /// Parts go up as they fill; `flush` sends nothing early (parts must be at least 16 MiB).
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Drop for S3Writer {
    fn drop(&mut self) {
        if !self.finished {
            self.abort_now();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GIB: u64 = 1 << 30;

    #[test]
    fn part_sizes_keep_every_object_within_10000_parts() {
        let sizes = [
            0,
            1,
            16 * MIB - 1,
            16 * MIB,
            40 * MIB,
            GIB,
            156 * GIB,
            10_000 * 16 * MIB,
            10_000 * 16 * MIB + 1,
            GIB << 10,
            MAX_OBJECT_SIZE,
        ];
        for &s in &sizes {
            for hint in [None, Some(s), Some(s / 2 + 1)] {
                let n = parts_needed(s, hint).unwrap_or_else(|| panic!("{s} {hint:?}"));
                assert!((1..=MAX_PARTS).contains(&n), "{s} {hint:?}: {n} parts");
                // the parts' sizes add up to the object (the last one partly filled)
                let full: u64 = (0..n - 1).map(|i| part_size(hint, i)).sum();
                assert!(
                    full <= s && s <= full + part_size(hint, n - 1),
                    "{s} {hint:?}"
                );
                for i in 0..n {
                    let p = part_size(hint, i);
                    assert!((MIN_PART_SIZE..=MAX_PART_SIZE).contains(&p));
                }
            }
            // with an exact hint, parts are uniform: max(16 MiB, ceil(s / 9,000) MiB-rounded)
            let want = (s.div_ceil(9_000).div_ceil(MIB) * MIB).max(16 * MIB);
            assert_eq!(part_size(Some(s), 0), want, "{s}");
            if s > 0 {
                let n = s.div_ceil(want);
                assert!(n <= 9_000);
                assert_eq!(parts_needed(s, Some(s)), Some(n as u32), "{s}");
                assert_eq!(part_size(Some(s), n as u32 - 1), want);
            }
        }
        // without a hint, 16 MiB parts for the first 1,000 parts, then doubling
        assert_eq!(part_size(None, 0), 16 * MIB);
        assert_eq!(part_size(None, 999), 16 * MIB);
        assert_eq!(part_size(None, 1000), 32 * MIB);
        assert_eq!(parts_needed(40 * MIB, None), Some(3));
        assert_eq!(parts_needed(1000 * 16 * MIB + 1, None), Some(1001));
        assert_eq!(part_size(None, 9_999), MAX_PART_SIZE);
        // an object twice its hint still fits (within S3's 5 TiB)
        for h in [
            0,
            GIB,
            144 * GIB,
            700 * GIB,
            1000 * GIB,
            2560 * GIB,
            MAX_OBJECT_SIZE,
        ] {
            let s = (2 * h).clamp(1, MAX_OBJECT_SIZE);
            assert!(parts_needed(s, Some(h)).is_some(), "{s} for a hint of {h}");
        }
        // S3's limit without a hint: 5 TiB fits, the closed-form capacity is
        // 1,000 * 16 MiB * (1 + 2 + ... + 256) + 1,000 * 5 GiB
        let cap: u64 = 1000 * 16 * MIB * 511 + 1000 * MAX_PART_SIZE;
        assert_eq!(parts_needed(cap, None), Some(MAX_PARTS));
        assert_eq!(parts_needed(cap + 1, None), None);
    }
}
