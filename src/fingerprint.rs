//! The completion fingerprint: what an output was made from, recorded in the container's
//! provenance (`provenance.fingerprint`) so that `batch` can tell a completed output from a
//! stale one without reading the input's voxels.
//!
//! It is an xxh3-128 digest over the canonical `convert` command line (the options and the
//! input paths as given) and, for every file the reader reads (sorted, each once), its path,
//! size and modification time in nanoseconds. Touching an input, replacing it, or changing an
//! option changes the digest.
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;
use volbrick_source::VolumeSource;

/// Version of the digest recipe (bumped if what goes into it changes).
pub const VERSION: u64 = 1;

/// A computed fingerprint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fingerprint {
    /// Number of input files.
    pub files: u64,
    /// Their total size in bytes.
    pub bytes: u64,
    /// xxh3-128 digest, 32 hex digits.
    pub digest: String,
}

/// The files a source reads, or `fallback` (the paths given) when the reader does not say.
pub fn files_of(src: &dyn VolumeSource, fallback: &[PathBuf]) -> Vec<PathBuf> {
    let f = src.input_files();
    if f.is_empty() {
        fallback.to_vec()
    } else {
        f
    }
}

fn mtime_ns(m: &std::fs::Metadata) -> i128 {
    match m.modified() {
        Ok(t) => match t.duration_since(UNIX_EPOCH) {
            Ok(d) => d.as_nanos() as i128,
            Err(e) => -(e.duration().as_nanos() as i128),
        },
        Err(_) => 0,
    }
}

/// The size of an input and what tells that it changed: a file's modification time in
/// nanoseconds, an object's `etag TAG` (from the listing or open that found it, else a
/// `HEAD`). `(0, "0")` for a file that cannot be stat'ed, `(0, "")` for an object that cannot
/// be reached or a folder of objects (their conversion fails or has its own files).
pub fn stat(f: &Path) -> (u64, String) {
    match volbrick_opener::backend::s3_url(f) {
        Ok(Some(url)) if !url.is_prefix() => volbrick_opener::remote::identity(&url)
            .map(|(len, etag)| (len, format!("etag {etag}")))
            .unwrap_or((0, String::new())),
        Ok(Some(_)) => (0, String::new()),
        _ => std::fs::metadata(f)
            .map(|m| (m.len(), mtime_ns(&m).to_string()))
            .unwrap_or((0, "0".into())),
    }
}

impl Fingerprint {
    /// Computes the fingerprint of `command` (canonical, see
    /// [`crate::convert::canonical_command`]) over `files`: each file's size and modification
    /// time, each object's size and entity tag. A file that cannot be stat'ed
    /// counts with size 0 and time 0 (its conversion fails anyway).
    pub fn compute(command: &[String], files: &[PathBuf]) -> Fingerprint {
        let mut files: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
        files.sort();
        files.dedup();
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        h.update(format!("volbrick-fingerprint-{VERSION}\0").as_bytes());
        for a in command {
            h.update(a.as_bytes());
            h.update(b"\0");
        }
        h.update(b"\x01");
        let mut total = 0u64;
        for f in &files {
            let (len, t) = stat(f);
            total = total.saturating_add(len);
            h.update(f.as_os_str().as_encoded_bytes());
            h.update(format!("\0{len}\0{t}\0").as_bytes());
        }
        Fingerprint {
            files: files.len() as u64,
            bytes: total,
            digest: format!("{:032x}", h.digest128()),
        }
    }

    /// As recorded in the container.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "version": VERSION,
            "files": self.files,
            "bytes": self.bytes,
            "digest": self.digest,
        })
    }

    /// Reads one back from a container's metadata (`None` if there is none).
    pub fn from_metadata(meta: &serde_json::Value) -> Option<Fingerprint> {
        let f = meta.get("provenance")?.get("fingerprint")?;
        if f.get("version")?.as_u64()? != VERSION {
            return None;
        }
        Some(Fingerprint {
            files: f.get("files")?.as_u64()?,
            bytes: f.get("bytes")?.as_u64()?,
            digest: f.get("digest")?.as_str()?.to_string(),
        })
    }
}
