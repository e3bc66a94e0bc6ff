//! Temporary output files in flight, so that an interrupted command can remove them.
//!
//! Writers register their temporary path while they write and unregister it when they rename or
//! delete it. The CLI's Ctrl-C / SIGTERM handler calls [`remove_all`] before exiting, so an
//! interrupted `convert` or `extract` leaves neither the output nor a stray temporary file.
use std::path::{Path, PathBuf};
use std::sync::Mutex;

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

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
