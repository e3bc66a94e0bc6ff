//! The object-store side of the opener: one S3 client per bucket for the process, configured the
//! AWS way (`volbrick-s3`), with `--no-sign-request` set once by the command line.
use crate::OpenError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use volbrick_s3::{S3Client, S3Error, S3Options, S3Stats, S3Url};

static NO_SIGN_REQUEST: AtomicBool = AtomicBool::new(false);

fn clients() -> &'static Mutex<HashMap<String, S3Client>> {
    static C: std::sync::OnceLock<Mutex<HashMap<String, S3Client>>> = std::sync::OnceLock::new();
    C.get_or_init(|| Mutex::new(HashMap::new()))
}

/// Sends unsigned requests from now on (`--no-sign-request`, anonymous reads of public
/// buckets). Set it before the first `s3://` input is opened.
pub fn set_no_sign_request(on: bool) {
    NO_SIGN_REQUEST.store(on, Ordering::Relaxed);
}

/// Whether requests are sent unsigned.
pub fn no_sign_request() -> bool {
    NO_SIGN_REQUEST.load(Ordering::Relaxed)
}

/// The options every client of this process uses.
pub fn options() -> S3Options {
    S3Options {
        no_sign_request: no_sign_request(),
        ..S3Options::default()
    }
}

/// The process's client for `url`'s bucket (made on first use, then shared).
pub fn client(url: &S3Url) -> Result<S3Client, OpenError> {
    let mut map = clients().lock().unwrap_or_else(|e| e.into_inner());
    if let Some(c) = map.get(url.bucket()) {
        return Ok(c.clone());
    }
    let c = S3Client::connect(url, &options()).map_err(|e| remote_error(url, e))?;
    map.insert(url.bucket().to_string(), c.clone());
    Ok(c)
}

/// The requests and bytes of every client of this process so far (for `render --stats`).
pub fn stats() -> S3Stats {
    let map = clients().lock().unwrap_or_else(|e| e.into_inner());
    map.values().fold(S3Stats::default(), |a, c| {
        let s = c.stats();
        S3Stats {
            requests: a.requests + s.requests,
            bytes_read: a.bytes_read + s.bytes_read,
            bytes_written: a.bytes_written + s.bytes_written,
        }
    })
}

/// Size and entity tag of the objects listings found, by URL (for [`identity`]).
fn identities() -> &'static Mutex<HashMap<String, (u64, String)>> {
    static IDS: std::sync::OnceLock<Mutex<HashMap<String, (u64, String)>>> =
        std::sync::OnceLock::new();
    IDS.get_or_init(Default::default)
}

/// Every object under the folder `url` (a key ending in `/`), at any depth, sorted by key; the
/// listing follows the server's pages to the end. Each object's size and entity tag are kept
/// for [`identity`].
pub fn list_files(url: &S3Url) -> Result<Vec<S3Url>, OpenError> {
    let c = client(url)?;
    let entries = c.list(url.key()).map_err(|e| remote_error(url, e))?;
    let mut ids = identities().lock().unwrap_or_else(|e| e.into_inner());
    entries
        .iter()
        // a zero-length object named like a folder is a folder marker, not a file
        .filter(|e| !e.key.ends_with('/'))
        .map(|e| {
            let u = S3Url::new(url.bucket(), &e.key).map_err(|err| remote_error(url, err))?;
            ids.insert(u.to_string(), (e.size, e.etag.clone().unwrap_or_default()));
            Ok(u)
        })
        .collect()
}

/// Size and entity tag of the object `url`, as a listing or a `HEAD` of this process found them.
pub(crate) fn known(url: &S3Url) -> Option<(u64, String)> {
    identities()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get(&url.to_string())
        .cloned()
}

/// Keeps what a `HEAD` of `url` said (size, entity tag), for [`identity`].
pub(crate) fn remember(url: &S3Url, id: (u64, String)) {
    identities()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(url.to_string(), id);
}

/// What tells a change of the object `url` for the completion fingerprint: its size and entity
/// tag (empty when the server gives none), from the listing or open that found it, else a `HEAD`.
pub fn identity(url: &S3Url) -> Result<(u64, String), OpenError> {
    if let Some(id) = known(url) {
        return Ok(id);
    }
    let info = client(url)?
        .head(url.key())
        .map_err(|e| remote_error(url, e))?;
    let id = (info.size, info.etag.unwrap_or_default());
    remember(url, id.clone());
    Ok(id)
}

/// The keys (relative to the folder `url`, which need not end in `/`) of the first `limit`
/// objects under its sub-prefix `start` (`""` for all), in key order.
pub fn first_keys(url: &S3Url, start: &str, limit: usize) -> Result<Vec<String>, OpenError> {
    let folder = if url.is_prefix() {
        url.key().to_string()
    } else {
        format!("{}/", url.key())
    };
    let sub = format!("{folder}{start}");
    // object_store lists by path segments: list the folder of `sub`, then keep the keys under it
    let listed = match sub.rfind('/') {
        Some(i) => &sub[..=i],
        None => "",
    };
    let c = client(url)?;
    let entries = c
        .list_first(listed, limit)
        .map_err(|e| remote_error(url, e))?;
    Ok(entries
        .into_iter()
        .filter(|e| e.key.starts_with(&sub))
        .filter_map(|e| e.key.strip_prefix(&folder).map(str::to_string))
        .collect())
}

/// Whether `path` spells an `s3://` folder (a key ending in `/`, or a bucket's root).
pub fn is_folder(path: &Path) -> bool {
    matches!(s3_url(path), Ok(Some(u)) if u.is_prefix())
}

/// The S3 URL a path spells (`s3://…`), `None` for a local path; an `s3://` path that is no
/// valid URL is an error naming it.
pub fn s3_url(path: &Path) -> Result<Option<S3Url>, OpenError> {
    match path.to_str() {
        Some(s) if S3Url::is_s3(s) => {
            S3Url::parse(s)
                .map(Some)
                .map_err(|source| OpenError::Remote {
                    path: path.to_path_buf(),
                    source,
                })
        }
        _ => Ok(None),
    }
}

/// An S3 error as the opener's error for `url`.
pub fn remote_error(url: &S3Url, source: S3Error) -> OpenError {
    OpenError::Remote {
        path: PathBuf::from(url.to_string()),
        source,
    }
}

/// The `io::Error` kind of an S3 error.
pub(crate) fn io_kind(e: &S3Error) -> std::io::ErrorKind {
    use std::io::ErrorKind as K;
    match e {
        S3Error::NotFound { .. } => K::NotFound,
        S3Error::Denied { .. } | S3Error::NoCredentials { .. } => K::PermissionDenied,
        S3Error::Exists { .. } => K::AlreadyExists,
        S3Error::InvalidUrl { .. } | S3Error::Config { .. } => K::InvalidInput,
        S3Error::Invalid { .. } => K::InvalidData,
        S3Error::Remote { .. } => K::Other,
    }
}
