//! Temporary output files in flight, so that an interrupted command can remove them.
//!
//! Writers register their temporary path while they write and unregister it when they rename or
//! delete it. The CLI's Ctrl-C / SIGTERM handler calls [`remove_all`] before exiting, so an
//! interrupted `convert` or `extract` leaves neither the output nor a stray temporary file.
use std::path::{Path, PathBuf};
use std::sync::Mutex;

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// The temporary file an output is written to before it is renamed over `target`: a hidden
/// name in the same directory (so the rename is atomic), unique to this process,
/// `.NAME.PID.SUFFIX`.
pub fn beside(target: &Path, suffix: &str) -> PathBuf {
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.join(format!(".{name}.{}.{suffix}", std::process::id()))
}

/// Records a temporary file.
pub fn register(p: &Path) {
    if let Ok(mut v) = PATHS.lock() {
        v.push(p.to_path_buf());
    }
}

/// Forgets a temporary file (it was renamed or removed).
pub fn unregister(p: &Path) {
    if let Ok(mut v) = PATHS.lock() {
        v.retain(|x| x != p);
    }
}

/// Removes every registered temporary file.
pub fn remove_all() {
    if let Ok(mut v) = PATHS.lock() {
        for p in v.drain(..) {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Why [`write_new`] did not publish a file.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The target exists and overwriting was not asked for.
    #[error("{0}: already exists (use --force to overwrite)")]
    Exists(PathBuf),
    /// Writing, syncing or renaming failed.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// Publishes `bytes` as `target` atomically: written to a registered temporary file beside it,
/// synced, then linked into place (no-replace, so a file that appeared meanwhile is not
/// clobbered) or, with `force`, renamed over it. On any error nothing is left under either name.
pub fn write_new(target: &Path, bytes: &[u8], force: bool) -> Result<(), PublishError> {
    use std::io::Write;
    if !force && target.exists() {
        return Err(PublishError::Exists(target.to_path_buf()));
    }
    let tmp = beside(target, "tmp");
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PublishError::Io { path, source }
    };
    register(&tmp);
    let result = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        if force {
            std::fs::rename(&tmp, target).map_err(io(target))
        } else {
            match std::fs::hard_link(&tmp, target) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    Err(PublishError::Exists(target.to_path_buf()))
                }
                // a file system without hard links: check, then rename
                Err(_) if !target.exists() => std::fs::rename(&tmp, target).map_err(io(target)),
                Err(_) => Err(PublishError::Exists(target.to_path_buf())),
            }
        }
    })();
    let _ = std::fs::remove_file(&tmp);
    unregister(&tmp);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_new_publishes_once_and_leaves_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let t = dir.path().join("out.png");
        write_new(&t, b"one", false).unwrap();
        assert!(matches!(
            write_new(&t, b"two", false),
            Err(PublishError::Exists(_))
        ));
        assert_eq!(std::fs::read(&t).unwrap(), b"one");
        write_new(&t, b"three", true).unwrap();
        assert_eq!(std::fs::read(&t).unwrap(), b"three");
        let missing = dir.path().join("no-such-dir").join("x.png");
        assert!(matches!(
            write_new(&missing, b"x", false),
            Err(PublishError::Io { .. })
        ));
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.png")]);
        assert!(PATHS
            .lock()
            .unwrap()
            .iter()
            .all(|p| !p.starts_with(dir.path())));
    }
}
