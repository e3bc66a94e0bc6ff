//! Outputs on object storage: a target written `s3://BUCKET/KEY` is an object, staged as a
//! multipart upload ([`volbrick_s3::S3Writer`]) that becomes the object only when
//! [`StagedObject::commit`] completes it — with `If-None-Match: *` unless `force`, so that of two
//! writers racing for one key exactly one wins and the other is told the output exists. A
//! stage dropped uncommitted, an error, and the signal path ([`crate::remove_all`]) abort the
//! upload; a process killed outright leaves an upload but no object, and the next writer of the
//! key aborts it ([`volbrick_s3::S3Client::writer`]).
use crate::PublishError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use volbrick_s3::{S3Client, S3Error, S3Options, S3Url, S3Writer, WriterOptions};

/// Held while an upload is completed, so that the signal path either waits for a completion
/// under way (the object was published, as a local rename that came first) or stops it.
pub(crate) static COMMIT: Mutex<()> = Mutex::new(());

static CLIENTS: Mutex<Vec<(String, S3Client)>> = Mutex::new(Vec::new());

/// The `s3://` URL a target names, when it is one (`None` for a local path).
pub fn s3_target(target: &Path) -> Option<Result<S3Url, PublishError>> {
    let s = target.to_str()?;
    if !S3Url::is_s3(s) {
        return None;
    }
    Some(S3Url::parse(s).map_err(|e| PublishError::Invalid {
        path: target.to_path_buf(),
        msg: without_url(&e, s),
    }))
}

/// Whether `target` is an `s3://` URL (an object or a prefix) rather than a local path.
pub fn is_remote(target: &Path) -> bool {
    target.to_str().is_some_and(S3Url::is_s3)
}

/// The message of `e` without its leading `URL: ` (the caller names the target).
fn without_url(e: &S3Error, url: &str) -> String {
    let m = e.to_string();
    m.strip_prefix(url)
        .and_then(|r| r.strip_prefix(": "))
        .map(str::to_string)
        .unwrap_or(m)
}

/// The process's client for `url`'s bucket (configured the AWS way, from the environment;
/// one per bucket, sharing its connections).
pub fn client(url: &S3Url) -> Result<S3Client, PublishError> {
    let mut all = CLIENTS.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, c)) = all.iter().find(|(b, _)| b == url.bucket()) {
        return Ok(c.clone());
    }
    let c = S3Client::connect(url, &S3Options::default()).map_err(remote)?;
    all.push((url.bucket().to_string(), c.clone()));
    Ok(c)
}

/// An S3 error as a publishing error (an existing object is [`PublishError::Exists`]).
pub(crate) fn remote(e: S3Error) -> PublishError {
    match e {
        S3Error::Exists { url } => PublishError::Exists(PathBuf::from(url)),
        e => PublishError::Remote(e),
    }
}

/// The key prefix of the folder `url` names (`KEY/`, or empty for the bucket's root).
fn folder_prefix(url: &S3Url) -> String {
    match url.key().trim_end_matches('/') {
        "" => String::new(),
        k => format!("{k}/"),
    }
}

/// Checks, before any work, that the object (`is_dir` false) or the prefix (`is_dir`: a tree
/// of objects, `KEY/…`) named by `target` may be written: not existing unless `force`.
pub fn check_remote(target: &Path, is_dir: bool, force: bool) -> Result<(), PublishError> {
    let Some(url) = s3_target(target) else {
        return Ok(());
    };
    let url = url?;
    let c = client(&url)?;
    if is_dir {
        let prefix = folder_prefix(&url);
        if force || prefix.is_empty() {
            // a folder written into (the bucket's root, or replaced)
            return c.list_dir(&prefix).map(|_| ()).map_err(remote);
        }
        let (dirs, objects) = c.list_dir(&prefix).map_err(remote)?;
        if !dirs.is_empty() || !objects.is_empty() {
            return Err(PublishError::Exists(target.to_path_buf()));
        }
        return Ok(());
    }
    if url.is_prefix() {
        return Err(PublishError::Invalid {
            path: target.to_path_buf(),
            msg: "names a folder (ends in '/'), not an object".into(),
        });
    }
    if !force && c.exists(url.key()).map_err(remote)? {
        return Err(PublishError::Exists(target.to_path_buf()));
    }
    Ok(())
}

/// How a [`StagedObject`] uploads.
#[derive(Debug, Clone, Copy, Default)]
pub struct ObjectOptions {
    /// Replace an existing object.
    pub force: bool,
    /// The expected size, when known (parts are sized for it).
    pub size_hint: Option<u64>,
    /// Keep the first part in memory, to be changed by [`StagedObject::patch_first`] until the
    /// commit (a format whose header at offset 0 is written last).
    pub hold_first_part: bool,
    /// Parts uploaded at once while the next one fills (0: the default, 2; see
    /// [`WriterOptions::parts_in_flight`]).
    pub parts_in_flight: usize,
}

/// A staged object output: written through `Write` (parts go up as they fill), published by
/// [`StagedObject::commit`]; dropped uncommitted, its upload is aborted and no object appears.
pub struct StagedObject {
    target: PathBuf,
    writer: Option<S3Writer>,
    client: S3Client,
}

impl std::fmt::Debug for StagedObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StagedObject")
            .field("target", &self.target)
            .finish()
    }
}

impl StagedObject {
    /// Stages the object `target` (an `s3://` URL): checks it (an existing object is refused
    /// without `force`) and aborts the uploads dead writers left for the key.
    pub fn create(target: &Path, opts: ObjectOptions) -> Result<StagedObject, PublishError> {
        let url = s3_target(target).unwrap_or_else(|| {
            Err(PublishError::Invalid {
                path: target.to_path_buf(),
                msg: "not an s3:// URL".into(),
            })
        })?;
        if crate::aborting() {
            return Err(PublishError::from_io(target, crate::aborted()));
        }
        let client = client(&url)?;
        let writer = client
            .writer(
                url.key(),
                WriterOptions {
                    force: opts.force,
                    size_hint: opts.size_hint,
                    parts_in_flight: opts.parts_in_flight,
                    hold_first_part: opts.hold_first_part,
                },
            )
            .map_err(remote)?;
        Ok(StagedObject {
            target: target.to_path_buf(),
            writer: Some(writer),
            client,
        })
    }

    /// The target (its `s3://` URL).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The client writing it (for its request counters).
    pub fn client(&self) -> &S3Client {
        &self.client
    }

    fn writer(&mut self) -> Result<&mut S3Writer, PublishError> {
        self.writer.as_mut().ok_or_else(|| PublishError::Invalid {
            path: self.target.clone(),
            msg: "the upload was already completed or aborted".into(),
        })
    }

    /// Overwrites bytes already written in the first part (see [`ObjectOptions::hold_first_part`]).
    pub fn patch_first(&mut self, offset: u64, data: &[u8]) -> Result<(), PublishError> {
        self.writer()?.patch_first(offset, data).map_err(remote)
    }

    /// Writes `buf[range]`, taking the buffer: a whole part goes up with no copy
    /// ([`S3Writer::write_owned`]).
    pub fn write_owned(
        &mut self,
        buf: Vec<u8>,
        range: std::ops::Range<usize>,
    ) -> std::io::Result<()> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the upload was already completed or aborted"))?;
        w.write_owned(buf, range).map_err(std::io::Error::other)
    }

    /// Parts sent or being sent so far.
    pub fn parts_started(&self) -> u32 {
        self.writer.as_ref().map_or(0, |w| w.parts_started())
    }

    /// Publishes the object: uploads what is left and completes the upload (conditionally,
    /// unless `force`). After an interrupt began it aborts instead. Returns the object's size.
    pub fn commit(mut self) -> Result<u64, PublishError> {
        let w = self.writer.take().ok_or_else(|| PublishError::Invalid {
            path: self.target.clone(),
            msg: "the upload was already completed or aborted".into(),
        })?;
        let _held = COMMIT.lock().unwrap_or_else(|p| p.into_inner());
        if crate::aborting() {
            let _ = w.abort();
            return Err(PublishError::from_io(&self.target, crate::aborted()));
        }
        w.finish().map_err(remote)
    }

    /// Aborts the upload: no object appears.
    pub fn abort(mut self) -> Result<(), PublishError> {
        match self.writer.take() {
            Some(w) => w.abort().map_err(remote),
            None => Ok(()),
        }
    }
}

impl Write for StagedObject {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the upload was already completed or aborted"))?;
        w.write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl crate::StagedWrite for StagedObject {
    fn commit(self: Box<Self>) -> Result<(), PublishError> {
        StagedObject::commit(*self).map(|_| ())
    }
}

/// Aborts every upload in flight (the signal path): waits for a completion under way, then
/// aborts the rest and refuses new ones.
pub(crate) fn abort_all() {
    let _held = COMMIT.lock().unwrap_or_else(|p| p.into_inner());
    volbrick_s3::abort_in_flight_uploads();
}

/// Prefix of the local folders a tree of objects is staged in ([`stage_tree`]), in the system's
/// temporary folder: `volbrick-s3-tree-PID-RANDOM`.
const TREE_SCRATCH: &str = "volbrick-s3-tree-";

/// A local folder (in the system's temporary folder, registered) that a tree output for the
/// prefix `target` is written into before [`publish_tree`] uploads it. Dead writers' folders are
/// removed first.
pub(crate) fn stage_tree(target: &Path, force: bool) -> Result<PathBuf, PublishError> {
    check_remote(target, true, force)?;
    let tmp = std::env::temp_dir();
    crate::remove_stale_scratch(&tmp, TREE_SCRATCH);
    let dir = tmp.join(format!(
        "{TREE_SCRATCH}{}-{:016x}",
        std::process::id(),
        crate::random()
    ));
    crate::create_dir(&dir).map_err(|source| PublishError::Io {
        path: target.to_path_buf(),
        source,
    })?;
    Ok(dir)
}

/// Whether `rel` is the metadata of a Zarr node (uploaded after the chunks, the root's last, so
/// that a reader that sees the root metadata finds the whole store).
fn metadata_rank(rel: &str) -> u8 {
    let name = rel.rsplit('/').next().unwrap_or(rel);
    let meta = matches!(name, "zarr.json" | ".zgroup" | ".zattrs" | ".zarray");
    match (meta, rel.contains('/')) {
        (false, _) => 0,
        (true, true) => 1,
        (true, false) => 2,
    }
}

fn files_under(dir: &Path, rel: &str, out: &mut Vec<(String, PathBuf)>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let r = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        if e.file_type()?.is_dir() {
            files_under(&e.path(), &r, out)?;
        } else {
            out.push((r, e.path()));
        }
    }
    Ok(())
}

/// Uploads the tree staged in `dir` as objects under the prefix `target/`, each object PUT once
/// (conditionally unless `force`), chunks first and node metadata last, the root's very last;
/// with `force`, objects of an earlier tree that the new one lacks are then deleted. The local
/// folder is removed either way. A tree of objects cannot appear at once as a renamed folder
/// does: until the root metadata is written, readers find no store.
pub(crate) fn publish_tree(dir: &Path, target: &Path, force: bool) -> Result<(), PublishError> {
    let r = upload_tree(dir, target, force);
    crate::discard(dir);
    r
}

fn upload_tree(dir: &Path, target: &Path, force: bool) -> Result<(), PublishError> {
    let url = s3_target(target).unwrap_or_else(|| {
        Err(PublishError::Invalid {
            path: target.to_path_buf(),
            msg: "not an s3:// URL".into(),
        })
    })?;
    let c = client(&url)?;
    let prefix = folder_prefix(&url);
    let io = |source| PublishError::Io {
        path: target.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    files_under(dir, "", &mut files).map_err(io)?;
    files.sort_by_key(|(rel, _)| metadata_rank(rel));
    let earlier: Vec<String> = if force {
        c.list(&prefix)
            .map_err(remote)?
            .into_iter()
            .map(|e| e.key)
            .collect()
    } else {
        Vec::new()
    };
    // the chunks in parallel (bounded), then each metadata rank in order
    const AT_ONCE: usize = 8;
    let mut start = 0;
    while start < files.len() {
        let rank = metadata_rank(&files[start].0);
        let end = files[start..]
            .iter()
            .position(|(r, _)| metadata_rank(r) != rank)
            .map_or(files.len(), |n| start + n);
        let group = &files[start..end];
        let next = std::sync::atomic::AtomicUsize::new(0);
        let failed: Mutex<Option<PublishError>> = Mutex::new(None);
        std::thread::scope(|s| {
            for _ in 0..AT_ONCE.min(group.len()) {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some((rel, path)) = group.get(i) else {
                        break;
                    };
                    if crate::aborting() || failed.lock().map_or(true, |f| f.is_some()) {
                        break;
                    }
                    let r = std::fs::read(path).map_err(io).and_then(|b| {
                        c.put(&format!("{prefix}{rel}"), b.into(), force)
                            .map_err(remote)
                    });
                    if let Err(e) = r {
                        let mut f = failed.lock().unwrap_or_else(|p| p.into_inner());
                        f.get_or_insert(e);
                    }
                });
            }
        });
        if let Some(e) = failed.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        if crate::aborting() {
            return Err(PublishError::from_io(target, crate::aborted()));
        }
        start = end;
    }
    let written: std::collections::HashSet<String> = files
        .iter()
        .map(|(rel, _)| format!("{prefix}{rel}"))
        .collect();
    for k in earlier.iter().filter(|k| !written.contains(*k)) {
        c.delete(k).map_err(remote)?;
    }
    Ok(())
}

/// A tree of objects written key by key, with nothing staged on local disk ([`crate::Staged::tree`]
/// for an `s3://` prefix): each chunk or shard is PUT once as it is put; the metadata documents
/// are held in memory and PUT at the commit, the nodes' first and the root's last, so that a
/// reader that finds the root metadata finds the whole store. With `force`, the root metadata
/// of a store already there is deleted before the first PUT (no reader takes the half-replaced
/// tree for a store) and, at the commit, the objects the new store lacks. Dropped uncommitted,
/// the objects it PUT are deleted (best effort).
pub(crate) struct TreeUpload {
    client: S3Client,
    prefix: String,
    target: PathBuf,
    force: bool,
    /// Keys (relative to the prefix) put so far.
    written: Mutex<std::collections::HashSet<String>>,
    /// Metadata documents, PUT at the commit.
    meta: Mutex<Vec<(String, Vec<u8>)>>,
    /// Keys under the prefix before (with `force`).
    earlier: Vec<String>,
    /// PUTs under way (each with its bytes), so that the export builds the next shard meanwhile.
    uploads: Mutex<Vec<(u64, Upload)>>,
}

type Upload = std::thread::JoinHandle<Result<(), PublishError>>;

/// One object of a [`TreeUpload`] written piece by piece.
struct TreeObject<'a> {
    tree: &'a TreeUpload,
    object: StagedObject,
}

impl crate::TreeFile for TreeObject<'_> {
    fn write(&mut self, data: &[u8]) -> Result<(), PublishError> {
        self.object
            .write_all(data)
            .map_err(|e| PublishError::from_io(self.object.target(), e))
    }

    fn finish(self: Box<Self>) -> Result<(), PublishError> {
        let TreeObject { tree, object } = *self;
        // what is left to send: the part being filled and the parts in flight, at most
        let held = 3 * volbrick_s3::MIN_PART_SIZE;
        tree.queue(held, move || object.commit().map(|_| ()))
    }
}

/// PUTs of one tree at once at most, and the most bytes they hold (beyond one PUT of any size).
const TREE_PUTS: usize = 8;
const TREE_PUT_BYTES: u64 = 256 << 20;

impl std::fmt::Debug for TreeUpload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TreeUpload")
            .field("target", &self.target)
            .finish()
    }
}

impl TreeUpload {
    pub(crate) fn create(target: &Path, force: bool) -> Result<TreeUpload, PublishError> {
        check_remote(target, true, force)?;
        let url = s3_target(target).unwrap_or_else(|| {
            Err(PublishError::Invalid {
                path: target.to_path_buf(),
                msg: "not an s3:// URL".into(),
            })
        })?;
        let client = client(&url)?;
        let prefix = folder_prefix(&url);
        let earlier: Vec<String> = if force {
            let keys: Vec<String> = client
                .list(&prefix)
                .map_err(remote)?
                .into_iter()
                .map(|e| e.key)
                .collect();
            for k in &keys {
                if metadata_rank(k.strip_prefix(&prefix).unwrap_or(k)) == 2 {
                    client.delete(k).map_err(remote)?;
                }
            }
            keys
        } else {
            Vec::new()
        };
        Ok(TreeUpload {
            client,
            prefix,
            target: target.to_path_buf(),
            force,
            written: Mutex::new(Default::default()),
            meta: Mutex::new(Vec::new()),
            earlier,
            uploads: Mutex::new(Vec::new()),
        })
    }

    /// Records `key` as written (each once), unless an interrupt began.
    fn claim(&self, key: &str) -> Result<(), PublishError> {
        if crate::aborting() {
            return Err(PublishError::from_io(&self.target, crate::aborted()));
        }
        let fresh = self
            .written
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(key.to_string());
        if !fresh {
            return Err(PublishError::Invalid {
                path: self.target.join(key),
                msg: "written twice in one tree".into(),
            });
        }
        Ok(())
    }

    pub(crate) fn put(&self, key: &str, bytes: &[u8]) -> Result<(), PublishError> {
        self.claim(key)?;
        if metadata_rank(key) > 0 {
            self.meta
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .push((key.to_string(), bytes.to_vec()));
            return Ok(());
        }
        let (c, key, force) = (
            self.client.clone(),
            format!("{}{key}", self.prefix),
            self.force,
        );
        let data = bytes.to_vec();
        self.queue(bytes.len() as u64, move || {
            c.put(&key, data.into(), force).map_err(remote)
        })
    }

    /// Runs `job` (an upload holding `n` bytes) in the background, bounded: while
    /// [`TREE_PUTS`] jobs run or they hold more than [`TREE_PUT_BYTES`], the oldest is waited
    /// for first.
    fn queue(
        &self,
        n: u64,
        job: impl FnOnce() -> Result<(), PublishError> + Send + 'static,
    ) -> Result<(), PublishError> {
        let mut ups = self.uploads.lock().unwrap_or_else(|p| p.into_inner());
        while !ups.is_empty()
            && (ups.len() >= TREE_PUTS || ups.iter().map(|u| u.0).sum::<u64>() + n > TREE_PUT_BYTES)
        {
            let (_, h) = ups.remove(0);
            join(h)?;
        }
        ups.push((n, std::thread::spawn(job)));
        Ok(())
    }

    /// [`crate::StagedTree::open`] on object storage: a multipart upload of the object, its
    /// parts going up as they fill; [`crate::TreeFile::finish`] completes it in the background
    /// (the commit waits for it).
    pub(crate) fn open(&self, key: &str) -> Result<Box<dyn crate::TreeFile + '_>, PublishError> {
        if metadata_rank(key) > 0 {
            return Err(PublishError::Invalid {
                path: self.target.join(key),
                msg: "metadata documents are put whole".into(),
            });
        }
        self.claim(key)?;
        let object = StagedObject::create(
            &self.target.join(key),
            ObjectOptions {
                force: self.force,
                ..Default::default()
            },
        )?;
        Ok(Box::new(TreeObject { tree: self, object }))
    }

    /// Waits for every PUT under way; the first error.
    fn wait(&self) -> Result<(), PublishError> {
        let ups = std::mem::take(&mut *self.uploads.lock().unwrap_or_else(|p| p.into_inner()));
        let mut first = Ok(());
        for (_, h) in ups {
            let r = join(h);
            if first.is_ok() {
                first = r;
            }
        }
        first
    }

    pub(crate) fn commit(&self) -> Result<(), PublishError> {
        self.wait()?;
        let mut meta = std::mem::take(&mut *self.meta.lock().unwrap_or_else(|p| p.into_inner()));
        meta.sort_by(|a, b| (metadata_rank(&a.0), &a.0).cmp(&(metadata_rank(&b.0), &b.0)));
        for (key, bytes) in meta {
            if crate::aborting() {
                return Err(PublishError::from_io(&self.target, crate::aborted()));
            }
            self.client
                .put(&format!("{}{key}", self.prefix), bytes.into(), self.force)
                .map_err(remote)?;
        }
        let written = self.written.lock().unwrap_or_else(|p| p.into_inner());
        for k in &self.earlier {
            let rel = k.strip_prefix(&self.prefix).unwrap_or(k);
            if !written.contains(rel) {
                self.client.delete(k).map_err(remote)?;
            }
        }
        Ok(())
    }

    /// Deletes the chunk objects PUT so far (an uncommitted tree), best effort.
    pub(crate) fn discard(&self) {
        let _ = self.wait();
        let written = self.written.lock().unwrap_or_else(|p| p.into_inner());
        for k in written.iter().filter(|k| metadata_rank(k) == 0) {
            let _ = self.client.delete(&format!("{}{k}", self.prefix));
        }
    }
}

fn join(h: Upload) -> Result<(), PublishError> {
    h.join().unwrap_or_else(|_| {
        Err(PublishError::Remote(S3Error::Invalid {
            url: String::new(),
            detail: "a PUT of the tree panicked".into(),
        }))
    })
}

/// The bytes of the object `target` (at most `max_bytes`), `None` when there is none: what an
/// output rewritten whole on each change (a batch report on object storage, which cannot be
/// appended to) held before.
pub fn read_existing(target: &Path, max_bytes: u64) -> Result<Option<Vec<u8>>, PublishError> {
    let url = s3_target(target).unwrap_or_else(|| {
        Err(PublishError::Invalid {
            path: target.to_path_buf(),
            msg: "not an s3:// URL".into(),
        })
    })?;
    match client(&url)?.get(url.key(), max_bytes) {
        Ok(b) => Ok(Some(b.to_vec())),
        Err(S3Error::NotFound { .. }) => Ok(None),
        Err(e) => Err(remote(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn s3_targets_are_told_from_paths_and_bad_urls_are_named() {
        assert!(is_remote(Path::new("s3://bucket/a/x.vbk")));
        assert!(!is_remote(Path::new("s3:/bucket/x.vbk")));
        assert!(!is_remote(Path::new("out/s3://x")));
        assert!(s3_target(Path::new("local.vbk")).is_none());
        let u = s3_target(Path::new("s3://bucket/a/x.vbk"))
            .unwrap()
            .unwrap();
        assert_eq!((u.bucket(), u.key()), ("bucket", "a/x.vbk"));
        let e = s3_target(Path::new("s3://Bad_Bucket/x"))
            .unwrap()
            .unwrap_err();
        let m = e.to_string();
        assert!(
            m.starts_with("s3://Bad_Bucket/x: ") && m.contains("bucket"),
            "{m}"
        );
        assert_eq!(
            folder_prefix(&S3Url::parse("s3://bucket/out").unwrap()),
            "out/"
        );
        assert_eq!(folder_prefix(&S3Url::parse("s3://bucket/").unwrap()), "");
    }

    #[test]
    fn a_tree_uploads_chunks_then_array_metadata_then_the_root_metadata() {
        let mut v = vec![
            "zarr.json",
            "0/zarr.json",
            "0/c/0/0/0",
            ".zattrs",
            "1/.zarray",
            "1/0.0.0",
        ];
        v.sort_by_key(|r| metadata_rank(r));
        assert_eq!(
            v,
            [
                "0/c/0/0/0",
                "1/0.0.0",
                "0/zarr.json",
                "1/.zarray",
                "zarr.json",
                ".zattrs"
            ]
        );
    }

    #[test]
    fn local_only_stages_refuse_s3_targets_instead_of_writing_a_path_named_s3() {
        let t = Path::new("s3://bucket/x.png");
        for e in [
            crate::Staged::file(t, false, 0).unwrap_err(),
            crate::Staged::adopt_file(Path::new("nowhere"), t, false).unwrap_err(),
        ] {
            let m = e.to_string();
            assert!(
                m.starts_with("s3://bucket/x.png: ") && m.contains("object storage"),
                "{m}"
            );
        }
        assert!(!Path::new("s3:").exists());
    }
}
