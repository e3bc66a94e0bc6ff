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
