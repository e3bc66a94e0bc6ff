#![deny(missing_docs)]
//! Temporary output files: creating, publishing and cleaning them up, in one place.
//!
//! Every output (container, extracted volume, rendered image, diff image) is written to a hidden
//! temporary file beside its target ([`beside`], created with `O_EXCL` by [`create`]) and appears
//! under the target name only by [`publish`], an atomic rename. Without `--force` the rename is a
//! no-replace rename (`renameat2(RENAME_NOREPLACE)`, or `link` + `unlink` where the file system
//! lacks it), so of two commands racing for one output exactly one wins and the other reports
//! that the output exists.
//!
//! Writers register their temporary path while they write and unregister it when they publish or
//! delete it. The CLI's signal handler (Ctrl-C, SIGTERM, SIGHUP) calls [`remove_all`] before
//! exiting. A process killed outright (SIGKILL, power loss) cannot clean up: the next command
//! writing the same output removes the temporary files of dead processes ([`remove_stale`]; the
//! PID in the name tells whose they are).
use std::fs::File;
use std::io::{Error, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Suffixes of the temporary files this crate writes (see [`beside`]); [`remove_stale`] removes
/// only files with one of them.
pub const SUFFIXES: &[&str] = &["tmp-vbk", "tmp"];

fn dir_of(target: &Path) -> &Path {
    target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn name_of(target: &Path) -> String {
    target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The temporary file an output is written to before it is renamed over `target`: a hidden
/// name in the same directory (so the rename is atomic), unique to this process,
/// `.NAME.PID.SUFFIX`.
pub fn beside(target: &Path, suffix: &str) -> PathBuf {
    dir_of(target).join(format!(
        ".{}.{}.{suffix}",
        name_of(target),
        std::process::id()
    ))
}

/// Checks, before any work, that `target` can be written: not a directory, and not an existing
/// file unless `force`. Errors do not repeat the path (callers name it); an existing one is [`ErrorKind::AlreadyExists`].
pub fn check_target(target: &Path, force: bool) -> Result<(), Error> {
    if target.file_name().is_none() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a file name"));
    }
    match std::fs::symlink_metadata(target) {
        Ok(m) if m.is_dir() => Err(Error::new(
            ErrorKind::InvalidInput,
            "is a directory, not a file name",
        )),
        Ok(_) if !force => Err(exists()),
        _ => Ok(()),
    }
}

fn exists() -> Error {
    Error::new(
        ErrorKind::AlreadyExists,
        "exists (use --force to overwrite)",
    )
}

/// Creates (with `O_EXCL`) and registers the temporary file `tmp`. A file already there is one
/// a dead process of the same PID left behind (a live one is this process, and it never writes
/// one temporary twice at once): it is removed first, which removes a planted symlink rather
/// than following it.
pub fn create(tmp: &Path, custom_flags: i32) -> Result<File, Error> {
    use std::os::unix::fs::OpenOptionsExt;
    let open = || {
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .custom_flags(custom_flags)
            .open(tmp)
    };
    let f = match open() {
        Err(e) if e.kind() == ErrorKind::AlreadyExists => {
            std::fs::remove_file(tmp)?;
            open()?
        }
        r => r?,
    };
    register(tmp);
    Ok(f)
}

/// Renames `tmp` to `target` and unregisters it. Without `force` the rename never replaces an
/// existing `target` (it fails with [`ErrorKind::AlreadyExists`], and `tmp`
/// stays for the caller to remove). The directory is fsynced when `fsync_dir`.
pub fn publish(tmp: &Path, target: &Path, force: bool, fsync_dir: bool) -> Result<(), Error> {
    let r = if force {
        std::fs::rename(tmp, target)
    } else {
        rename_noreplace(tmp, target)
    };
    r.map_err(|e| {
        if e.kind() == ErrorKind::AlreadyExists {
            exists()
        } else {
            e
        }
    })?;
    unregister(tmp);
    if fsync_dir {
        if let Ok(d) = File::open(dir_of(target)) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// Removes `tmp` and forgets it (a failed or abandoned output).
pub fn discard(tmp: &Path) {
    let _ = std::fs::remove_file(tmp);
    unregister(tmp);
}

#[cfg(target_os = "linux")]
fn renameat2_noreplace(from: &Path, to: &Path) -> Result<(), Error> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes())
            .map_err(|_| Error::new(ErrorKind::InvalidInput, "path contains a NUL byte"))
    };
    let (f, t) = (c(from)?, c(to)?);
    // SAFETY: both pointers are valid NUL-terminated strings that outlive the call; the call
    // only reads them; AT_FDCWD makes relative paths resolve as std::fs::rename does.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            f.as_ptr(),
            libc::AT_FDCWD,
            t.as_ptr(),
            libc::RENAME_NOREPLACE,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(Error::last_os_error())
    }
}

/// `rename` that fails with `AlreadyExists` instead of replacing `to`.
fn rename_noreplace(from: &Path, to: &Path) -> Result<(), Error> {
    #[cfg(target_os = "linux")]
    match renameat2_noreplace(from, to) {
        Ok(()) => return Ok(()),
        // Kernels or file systems without RENAME_NOREPLACE: fall back below.
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS)) => {}
        Err(e) => return Err(e),
    }
    // link fails with EEXIST when `to` exists, atomically; then the temporary name goes.
    std::fs::hard_link(from, to)?;
    std::fs::remove_file(from)
}

/// Whether process `pid` is alive (or cannot be told: then it is treated as alive).
fn alive(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return true;
    };
    if p <= 0 {
        return true;
    }
    // SAFETY: kill with signal 0 sends nothing; it only checks that the process exists.
    let rc = unsafe { libc::kill(p, 0) };
    rc == 0 || Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Removes the temporary files that dead processes left beside `target` (`.NAME.PID.SUFFIX`
/// with a suffix of [`SUFFIXES`], PID not a live process); returns how many were removed.
/// Files of live processes (another command writing the same output) are left alone.
pub fn remove_stale(target: &Path) -> usize {
    let prefix = format!(".{}.", name_of(target));
    let Ok(rd) = std::fs::read_dir(dir_of(target)) else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let Some((pid, suffix)) = rest.split_once('.') else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if !SUFFIXES.contains(&suffix) || pid == std::process::id() || alive(pid) {
            continue;
        }
        if e.file_type().map(|t| t.is_file()).unwrap_or(false)
            && std::fs::remove_file(e.path()).is_ok()
        {
            n += 1;
        }
    }
    n
}

/// Removes the scratch folders `PREFIXPID-…` in `dir` whose PID is not a live process (what a
/// killed `render` leaves in the temporary folder); returns how many were removed.
pub fn remove_stale_scratch(dir: &Path, prefix: &str) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((pid, _)) = name.strip_prefix(prefix).and_then(|r| r.split_once('-')) else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if pid == std::process::id() || alive(pid) {
            continue;
        }
        if e.file_type().map(|t| t.is_dir()).unwrap_or(false)
            && std::fs::remove_dir_all(e.path()).is_ok()
        {
            n += 1;
        }
    }
    n
}

/// Records a temporary file or directory.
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

/// Removes every registered temporary file (and registered directory, with its contents).
pub fn remove_all() {
    if let Ok(mut v) = PATHS.lock() {
        for p in v.drain(..) {
            if p.is_dir() {
                let _ = std::fs::remove_dir_all(p);
            } else {
                let _ = std::fs::remove_file(p);
            }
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

/// Publishes `bytes` as `target` atomically through [`check_target`], [`create`] and
/// [`publish`]: written to a registered temporary file beside it, synced, then renamed into
/// place without replacing a file that appeared meanwhile (or, with `force`, over it). On any
/// error nothing is left under either name.
pub fn write_new(target: &Path, bytes: &[u8], force: bool) -> Result<(), PublishError> {
    use std::io::Write;
    let err = |path: &Path| {
        let path = path.to_path_buf();
        move |source: Error| {
            if source.kind() == ErrorKind::AlreadyExists {
                PublishError::Exists(path)
            } else {
                PublishError::Io { path, source }
            }
        }
    };
    check_target(target, force).map_err(err(target))?;
    remove_stale(target);
    let tmp = beside(target, "tmp");
    let mut f = create(&tmp, 0).map_err(err(target))?;
    let result = f
        .write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(err(&tmp))
        .and_then(|_| {
            drop(f);
            publish(&tmp, target, force, false).map_err(err(target))
        });
    if result.is_err() {
        discard(&tmp);
    }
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
