#![deny(missing_docs)]
//! The one way out: every output of volbrick — a file or a directory tree — is staged and
//! published here.
//!
//! An output is written to a hidden temporary beside its target ([`beside`]:
//! `.NAME.PID-RANDOM.SUFFIX`, unpredictable, created with `O_EXCL` by [`create`] or by `mkdir`
//! for a tree) and appears under the target name only by [`publish`] / [`publish_dir`], an
//! atomic rename. Without `--force` that rename never replaces (`renameat2(RENAME_NOREPLACE)`,
//! or `link` + `unlink` where the file system lacks it), so of two commands racing for one
//! output exactly one wins and the other reports that the output exists. `--force` on a
//! directory swaps the new tree in with `RENAME_EXCHANGE` and then removes the old one.
//! [`Staged`] wraps a stage whose drop removes it unless it was published.
//!
//! Before any work, a command checks its outputs with [`check_outputs`]: none may be one of its
//! inputs (same file or folder, by device and inode, or by canonical path) or lie inside a folder
//! output, no path may be given for two outputs, and none may exist without `--force`.
//!
//! Writers register their temporaries while they write. The CLI's signal handler (Ctrl-C,
//! SIGTERM, SIGHUP) calls [`remove_all`], which also stops any later publish, before exiting. A
//! process killed outright (SIGKILL, power loss) cannot clean up: the next command writing the
//! same output removes the temporaries of dead processes ([`remove_stale`]; the PID in the name
//! tells whose they are, and a live process's are left alone).
//!
//! A target written `s3://BUCKET/KEY` is an object on S3 ([`object`]): staged as a multipart
//! upload that the commit completes (conditionally, unless `--force`), aborted on error, drop or
//! interrupt ([`remove_all`]); [`check_outputs`], [`write_new`] and [`write_all_new`] take such
//! targets as they take paths.
//!
//! The writable side of a storage backend is [`WritableStorage`]; [`volbrick_opener::backend`]
//! has the readable and listable sides and the [`volbrick_opener::backend::Location`] type.
use std::fs::File;
use std::io::Write as _;
use std::io::{Error, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

pub mod object;
pub use object::{is_remote, ObjectOptions, StagedObject};

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static ABORTING: AtomicBool = AtomicBool::new(false);
static GATE: std::sync::RwLock<()> = std::sync::RwLock::new(());
static CHILDREN: Mutex<Vec<u32>> = Mutex::new(Vec::new());

/// Suffixes of the temporaries this crate writes (see [`beside`]); [`remove_stale`] removes
/// only entries with one of them.
pub const SUFFIXES: &[&str] = &["tmp-vbk", "tmp", "tmpdir", "old"];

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

/// 64 unpredictable bits (the kernel's random source; the clock and a counter if it fails).
fn random() -> u64 {
    let mut b = [0u8; 8];
    // SAFETY: getrandom writes at most b.len() bytes into the valid buffer b.
    let n = unsafe { libc::getrandom(b.as_mut_ptr().cast(), b.len(), 0) };
    if n == b.len() as isize {
        return u64::from_ne_bytes(b);
    }
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let c = COUNTER.fetch_add(1, Ordering::Relaxed);
    (t ^ c.rotate_left(32)).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// A fresh temporary name for an output written before it is renamed over `target`: hidden, in
/// the same directory (so the rename is atomic), `.NAME.PID-RANDOM.SUFFIX` — the PID tells
/// [`remove_stale`] whose it is, the random part makes it unpredictable. Each call gives a new
/// name.
pub fn beside(target: &Path, suffix: &str) -> PathBuf {
    dir_of(target).join(format!(
        ".{}.{}-{:016x}.{suffix}",
        name_of(target),
        std::process::id(),
        random()
    ))
}

/// The PID in a temporary's name (`PID-RANDOM` or, from older versions, `PID`).
fn pid_of(tag: &str) -> Option<u32> {
    tag.split_once('-').map_or(tag, |(p, _)| p).parse().ok()
}

/// Checks, before any work, that `target` can be written as a file: not a directory, and not
/// an existing entry unless `force`. Errors do not repeat the path (callers name it); an
/// existing one is [`ErrorKind::AlreadyExists`].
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

/// Checks, before any work, that `target` can be published as a directory tree: a name, and
/// not existing unless `force`.
pub fn check_target_dir(target: &Path, force: bool) -> Result<(), Error> {
    if target.file_name().is_none() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a folder name"));
    }
    match std::fs::symlink_metadata(target) {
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

fn aborted() -> Error {
    Error::new(ErrorKind::Interrupted, "interrupted")
}

/// Creates (with `O_EXCL`, so a planted file or symlink is never followed) and registers the
/// temporary file `tmp`.
pub fn create(tmp: &Path, custom_flags: i32) -> Result<File, Error> {
    use std::os::unix::fs::OpenOptionsExt;
    register(tmp)?;
    let r = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(custom_flags)
        .open(tmp);
    if r.is_err() {
        unregister(tmp);
    }
    r
}

/// Creates (`mkdir`, which never reuses an existing entry) and registers the temporary
/// directory `tmp`.
pub fn create_dir(tmp: &Path) -> Result<(), Error> {
    register(tmp)?;
    let r = std::fs::create_dir(tmp);
    if r.is_err() {
        unregister(tmp);
    }
    r
}

/// Renames `tmp` to `target` and unregisters it. Without `force` the rename never replaces an
/// existing `target` (it fails with [`ErrorKind::AlreadyExists`], and `tmp` stays for the
/// caller to remove). The directory is fsynced when `fsync_dir`. After [`remove_all`] began it
/// fails with [`ErrorKind::Interrupted`].
pub fn publish(tmp: &Path, target: &Path, force: bool, fsync_dir: bool) -> Result<(), Error> {
    {
        let mut v = PATHS.lock().unwrap_or_else(|p| p.into_inner());
        if ABORTING.load(Ordering::SeqCst) {
            return Err(aborted());
        }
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
        v.retain(|x| x != tmp);
    }
    if fsync_dir {
        fsync_dir_of(target);
    }
    Ok(())
}

fn fsync_dir_of(target: &Path) {
    if let Ok(d) = File::open(dir_of(target)) {
        let _ = d.sync_all();
    }
}

/// Publishes the temporary directory `tmp` as `target`. Without `force` it never replaces an
/// existing entry ([`ErrorKind::AlreadyExists`]; `tmp` stays for the caller). With `force` an
/// existing `target` is swapped with `tmp` atomically (`RENAME_EXCHANGE`: readers see the old
/// tree or the new one, never none) and the old tree, now under the temporary name, is removed.
pub fn publish_dir(tmp: &Path, target: &Path, force: bool) -> Result<(), Error> {
    let exchanged = {
        let mut v = PATHS.lock().unwrap_or_else(|p| p.into_inner());
        if ABORTING.load(Ordering::SeqCst) {
            return Err(aborted());
        }
        let exchanged = match rename_noreplace_dir(tmp, target) {
            Ok(()) => false,
            Err(e) if e.kind() == ErrorKind::AlreadyExists && force => {
                rename_exchange(tmp, target)?;
                true
            }
            Err(e) if e.kind() == ErrorKind::AlreadyExists => return Err(exists()),
            Err(e) => return Err(e),
        };
        if !exchanged {
            v.retain(|x| x != tmp);
        }
        exchanged
    };
    if exchanged {
        // tmp now holds the old tree: it stays registered until removed
        let _ = remove_tree(tmp);
        unregister(tmp);
    }
    fsync_dir_of(target);
    Ok(())
}

/// Removes `tmp` (a file, or a directory with its contents) and forgets it.
pub fn discard(tmp: &Path) {
    let _ = remove_tree(tmp);
    unregister(tmp);
}

fn remove_tree(p: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(p),
        Ok(_) => std::fs::remove_file(p),
        Err(e) => Err(e),
    }
}

#[cfg(target_os = "linux")]
fn renameat2(from: &Path, to: &Path, flags: libc::c_uint) -> Result<(), Error> {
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
            flags,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(Error::last_os_error())
    }
}

fn unsupported(e: &Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS))
}

/// `rename` that fails with `AlreadyExists` instead of replacing `to`.
fn rename_noreplace(from: &Path, to: &Path) -> Result<(), Error> {
    #[cfg(target_os = "linux")]
    match renameat2(from, to, libc::RENAME_NOREPLACE) {
        Ok(()) => return Ok(()),
        // Kernels or file systems without RENAME_NOREPLACE: fall back below.
        Err(e) if unsupported(&e) => {}
        Err(e) => return Err(e),
    }
    // link fails with EEXIST when `to` exists, atomically; then the temporary name goes.
    std::fs::hard_link(from, to)?;
    std::fs::remove_file(from)
}

/// `rename` of a directory that fails with `AlreadyExists` instead of replacing `to`.
fn rename_noreplace_dir(from: &Path, to: &Path) -> Result<(), Error> {
    #[cfg(target_os = "linux")]
    match renameat2(from, to, libc::RENAME_NOREPLACE) {
        Ok(()) => return Ok(()),
        Err(e) if unsupported(&e) => {}
        Err(e) => return Err(e),
    }
    // Without RENAME_NOREPLACE: a directory cannot be hard-linked; rename replaces only an
    // empty directory, so check first (a race remains on such file systems).
    if std::fs::symlink_metadata(to).is_ok() {
        return Err(exists());
    }
    std::fs::rename(from, to)
}

/// Swaps `a` and `b` atomically (both must exist).
fn rename_exchange(a: &Path, b: &Path) -> Result<(), Error> {
    #[cfg(target_os = "linux")]
    match renameat2(a, b, libc::RENAME_EXCHANGE) {
        Ok(()) => return Ok(()),
        Err(e) if unsupported(&e) => {}
        Err(e) => return Err(e),
    }
    // Without RENAME_EXCHANGE: move the old entry aside, then the new one in.
    let aside = beside(b, "old");
    register(&aside)?;
    std::fs::rename(b, &aside)?;
    if let Err(e) = std::fs::rename(a, b) {
        let _ = std::fs::rename(&aside, b);
        unregister(&aside);
        return Err(e);
    }
    std::fs::rename(&aside, a)?;
    unregister(&aside);
    Ok(())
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

/// Whether the directory entry `name` is a temporary of [`SUFFIXES`] that a dead process left
/// (`.NAME.PID[-RANDOM].SUFFIX`, with `NAME` any name when `target_name` is `None`).
pub fn is_stale_temp(name: &str, target_name: Option<&str>) -> bool {
    let Some(rest) = name.strip_prefix('.') else {
        return false;
    };
    let rest = match target_name {
        Some(t) => match rest.strip_prefix(t).and_then(|r| r.strip_prefix('.')) {
            Some(r) => r,
            None => return false,
        },
        None => match rest.rsplitn(3, '.').collect::<Vec<_>>()[..] {
            [suffix, tag, _] => return stale_tag(tag, suffix),
            _ => return false,
        },
    };
    match rest.split_once('.') {
        Some((tag, suffix)) => stale_tag(tag, suffix),
        None => false,
    }
}

fn stale_tag(tag: &str, suffix: &str) -> bool {
    if !SUFFIXES.contains(&suffix) {
        return false;
    }
    match pid_of(tag) {
        Some(pid) => pid != std::process::id() && !alive(pid),
        None => false,
    }
}

/// Removes the temporaries (files or directory trees) that dead processes left beside `target`
/// (`.NAME.PID[-RANDOM].SUFFIX` with a suffix of [`SUFFIXES`], PID not a live process); returns
/// how many were removed. Those of live processes (another command writing the same output)
/// are left alone.
pub fn remove_stale(target: &Path) -> usize {
    let name = name_of(target);
    remove_stale_in(dir_of(target), Some(&name))
}

/// Removes every temporary of a dead process directly in `dir` (any output name); returns how
/// many were removed.
pub fn remove_stale_in(dir: &Path, target_name: Option<&str>) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if is_stale_temp(&name, target_name) && remove_tree(&e.path()).is_ok() {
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

/// Records a temporary file or directory (fails once [`remove_all`] began).
pub fn register(p: &Path) -> Result<(), Error> {
    let mut v = PATHS.lock().unwrap_or_else(|p| p.into_inner());
    if ABORTING.load(Ordering::SeqCst) {
        return Err(aborted());
    }
    v.push(p.to_path_buf());
    Ok(())
}

/// Forgets a temporary (it was renamed or removed).
pub fn unregister(p: &Path) {
    let mut v = PATHS.lock().unwrap_or_else(|p| p.into_inner());
    v.retain(|x| x != p);
}

/// Held (shared) around each write that creates entries by path inside a staged tree — a
/// library such as zarrs creating a chunk's folders — so that [`remove_all`] never runs in the
/// middle of one (which would recreate part of a removed stage). Fails once an interrupt began.
pub fn write_gate() -> Result<std::sync::RwLockReadGuard<'static, ()>, Error> {
    if ABORTING.load(Ordering::SeqCst) {
        return Err(aborted());
    }
    let g = GATE.read().unwrap_or_else(|p| p.into_inner());
    if ABORTING.load(Ordering::SeqCst) {
        return Err(aborted());
    }
    Ok(g)
}

/// Removes every registered temporary (files, and directories with their contents) and makes
/// every later [`register`], [`publish`], [`publish_dir`] and [`write_gate`] fail: for the signal
/// handler, which exits right after. It waits for the writes inside [`write_gate`] to end and
/// keeps the gate closed.
pub fn remove_all() {
    ABORTING.store(true, Ordering::SeqCst);
    stop_children();
    object::abort_all();
    let gate = GATE.write().unwrap_or_else(|p| p.into_inner());
    let mut v = PATHS.lock().unwrap_or_else(|p| p.into_inner());
    for p in v.drain(..) {
        let _ = remove_tree(&p);
    }
    // no tree write may start again before the process exits
    std::mem::forget(gate);
}

/// Runs `cmd` (a volbrick child writing outputs of its own, as `tradeoff` runs `render`) to
/// its end, capturing its output like `Command::output`, and registers it meanwhile: an
/// interrupt ([`remove_all`]) sends it SIGTERM and waits (up to 10 s) for it to remove its own
/// temporaries before removing this process's.
pub fn output_of_child(cmd: &mut std::process::Command) -> Result<std::process::Output, Error> {
    use std::process::Stdio;
    let child = {
        let mut v = CHILDREN.lock().unwrap_or_else(|p| p.into_inner());
        if ABORTING.load(Ordering::SeqCst) {
            return Err(aborted());
        }
        let c = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        v.push(c.id());
        c
    };
    let id = child.id();
    let r = child.wait_with_output();
    CHILDREN
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .retain(|p| *p != id);
    r
}

/// Whether `pid` has exited (gone, or a zombie waiting to be reaped).
fn exited(pid: u32) -> bool {
    if !alive(pid) {
        return true;
    }
    // /proc/PID/stat: "PID (COMM) STATE …"; COMM may hold spaces, STATE follows the last ')'
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rsplit_once(')')
                .is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X']))
        })
        .unwrap_or(true)
}

fn stop_children() {
    let pids: Vec<u32> = CHILDREN.lock().unwrap_or_else(|p| p.into_inner()).clone();
    for &pid in &pids {
        if let Ok(p) = libc::pid_t::try_from(pid) {
            // SAFETY: signalling a child this process spawned and has not reaped.
            unsafe { libc::kill(p, libc::SIGTERM) };
        }
    }
    let t0 = std::time::Instant::now();
    while !pids.iter().all(|&p| exited(p)) && t0.elapsed() < std::time::Duration::from_secs(10) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Whether [`remove_all`] began (an interrupt): an error a command meets now is the interrupt
/// removing its temporaries, and it should exit as interrupted.
pub fn aborting() -> bool {
    ABORTING.load(Ordering::SeqCst)
}

/// Why an output was not published.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The target exists and overwriting was not asked for.
    #[error("{}: already exists (use --force to overwrite)", .0.display())]
    Exists(PathBuf),
    /// The output is one of the command's inputs (or holds one).
    #[error("{}: is also an input of this command ({}); refusing to overwrite it", output.display(), input.display())]
    IsInput {
        /// The output.
        output: PathBuf,
        /// The input it names.
        input: PathBuf,
    },
    /// One path was given for two outputs.
    #[error("{}: given for two outputs ({first} and {second})", path.display())]
    Duplicate {
        /// The path.
        path: PathBuf,
        /// The first output's name (a flag).
        first: String,
        /// The second output's name.
        second: String,
    },
    /// The target is not something this output can be (a directory for a file).
    #[error("{}: {msg}", path.display())]
    Invalid {
        /// The target.
        path: PathBuf,
        /// Why.
        msg: String,
    },
    /// Writing, syncing or renaming failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A request to object storage failed (the message names the `s3://` URL).
    #[error(transparent)]
    Remote(volbrick_s3::S3Error),
    /// A multi-output command published some outputs, then one failed.
    #[error("{source}; already written: {}", written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))]
    Partial {
        /// The outputs published before the failure.
        written: Vec<PathBuf>,
        /// The failure.
        source: Box<PublishError>,
    },
}

impl PublishError {
    /// Whether this is a usage-level refusal (exists, an input, a duplicate) rather than an
    /// I/O failure.
    pub fn is_refusal(&self) -> bool {
        !matches!(
            self,
            PublishError::Io { .. } | PublishError::Partial { .. } | PublishError::Remote(_)
        )
    }

    fn from_io(path: &Path, source: Error) -> PublishError {
        match source.kind() {
            ErrorKind::AlreadyExists => PublishError::Exists(path.to_path_buf()),
            ErrorKind::InvalidInput => PublishError::Invalid {
                path: path.to_path_buf(),
                msg: source.to_string(),
            },
            _ => PublishError::Io {
                path: path.to_path_buf(),
                source,
            },
        }
    }
}

/// What an output (or input) is on disk: device and inode when it exists, and its canonical
/// path (the canonical parent joined with the name when it does not exist yet).
#[derive(Debug, Clone)]
struct Ident {
    canon: PathBuf,
    inode: Option<(u64, u64)>,
}

fn ident(p: &Path) -> Ident {
    use std::os::unix::fs::MetadataExt;
    let meta = std::fs::metadata(p).ok();
    let canon = std::fs::canonicalize(p).unwrap_or_else(|_| {
        let parent = std::fs::canonicalize(dir_of(p)).unwrap_or_else(|_| dir_of(p).to_path_buf());
        match p.file_name() {
            Some(n) => parent.join(n),
            None => parent,
        }
    });
    Ident {
        canon,
        inode: meta.as_ref().map(|m| (m.dev(), m.ino())),
    }
}

/// Whether an output is a file or a directory tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// A file.
    File,
    /// A directory tree (an OME-Zarr store, a progressive folder, an output folder written into).
    Dir,
}

/// One output of a command, for [`check_outputs`].
#[derive(Clone, Copy, Debug)]
pub struct Output<'a> {
    /// Its name in messages (the flag: `-o`, `--html`).
    pub name: &'a str,
    /// The target.
    pub path: &'a Path,
    /// File or tree.
    pub shape: Shape,
    /// Whether it may replace an existing entry (`--force`), or is a folder written into.
    pub force: bool,
    /// Whether an existing target is checked here (`false` for folders commands write into).
    pub must_be_new: bool,
}

impl<'a> Output<'a> {
    /// A file output that must not exist unless `force`.
    pub fn file(name: &'a str, path: &'a Path, force: bool) -> Self {
        Output {
            name,
            path,
            shape: Shape::File,
            force,
            must_be_new: true,
        }
    }
    /// A directory-tree output that must not exist unless `force`.
    pub fn dir(name: &'a str, path: &'a Path, force: bool) -> Self {
        Output {
            name,
            path,
            shape: Shape::Dir,
            force,
            must_be_new: true,
        }
    }
    /// A folder a command writes files into (it may exist): only the input and duplicate
    /// checks apply.
    pub fn folder(name: &'a str, path: &'a Path) -> Self {
        Output {
            name,
            path,
            shape: Shape::Dir,
            force: true,
            must_be_new: false,
        }
    }
}

/// Checks a command's outputs before any work: none names one of `inputs` (the same file or
/// folder, or a folder output holding an input), no path serves two outputs (nor a file
/// output lies in a folder output), and none exists unless it may be replaced.
pub fn check_outputs(inputs: &[&Path], outputs: &[Output<'_>]) -> Result<(), PublishError> {
    let ins: Vec<(&Path, Ident)> = inputs.iter().map(|p| (*p, ident(p))).collect();
    let outs: Vec<Ident> = outputs.iter().map(|o| ident(o.path)).collect();
    for (o, oi) in outputs.iter().zip(&outs) {
        for (ip, ii) in &ins {
            let same = match (oi.inode, ii.inode) {
                (Some(a), Some(b)) => a == b,
                _ => oi.canon == ii.canon,
            };
            // a tree that replaces its target must not hold an input; a folder written into may
            // (a manifest kept in the batch's output folder), and a folder input (a DICOM
            // series, a batch root) may hold a file output
            let inside = o.must_be_new && o.shape == Shape::Dir && ii.canon.starts_with(&oi.canon);
            if same || inside {
                return Err(PublishError::IsInput {
                    output: o.path.to_path_buf(),
                    input: ip.to_path_buf(),
                });
            }
        }
    }
    for (i, (a, ai)) in outputs.iter().zip(&outs).enumerate() {
        for (b, bi) in outputs.iter().zip(&outs).skip(i + 1) {
            let same = match (ai.inode, bi.inode) {
                (Some(x), Some(y)) => x == y,
                _ => ai.canon == bi.canon,
            };
            let nested = (a.shape == Shape::Dir && bi.canon.starts_with(&ai.canon))
                || (b.shape == Shape::Dir && ai.canon.starts_with(&bi.canon));
            if same || (nested && a.must_be_new && b.must_be_new) {
                return Err(PublishError::Duplicate {
                    path: b.path.to_path_buf(),
                    first: a.name.to_string(),
                    second: b.name.to_string(),
                });
            }
        }
    }
    for o in outputs
        .iter()
        .filter(|o| o.must_be_new || is_remote(o.path))
    {
        if is_remote(o.path) {
            object::check_remote(o.path, o.shape == Shape::Dir, o.force || !o.must_be_new)?;
            continue;
        }
        let r = match o.shape {
            Shape::File => check_target(o.path, o.force),
            Shape::Dir => check_target_dir(o.path, o.force),
        };
        r.map_err(|e| PublishError::from_io(o.path, e))?;
    }
    Ok(())
}

/// Refuses an `s3://` target where only a local stage can be written (a command whose output
/// is not wired to object storage yet), instead of treating the URL as a relative path.
fn local_only(target: &Path) -> Result<(), PublishError> {
    if is_remote(target) {
        return Err(PublishError::Invalid {
            path: target.to_path_buf(),
            msg: "this output cannot be written to object storage yet".into(),
        });
    }
    Ok(())
}

/// A staged output: a registered temporary beside the target that [`Staged::commit`]
/// publishes; dropped uncommitted, it is removed.
#[derive(Debug)]
pub struct Staged {
    tmp: PathBuf,
    target: PathBuf,
    force: bool,
    shape: Shape,
    done: bool,
    /// For an `s3://` target ([`Staged::writer`]): the upload, shared with its [`StageWriter`].
    object: Option<SharedObject>,
    /// For an `s3://` prefix ([`Staged::tree`]): the objects, PUT as they are put.
    tree: Option<object::TreeUpload>,
}

type SharedObject = std::sync::Arc<Mutex<Option<StagedObject>>>;

/// What a [`Staged::writer`] output is written through: the temporary file, or the upload of
/// an `s3://` target.
#[derive(Debug)]
pub enum StageWriter {
    /// The temporary file.
    File(File),
    /// The multipart upload (parts go up as they fill).
    Object(SharedObject),
}

impl std::io::Write for StageWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        match self {
            StageWriter::File(f) => f.write(b),
            StageWriter::Object(o) => match &mut *o.lock().unwrap_or_else(|p| p.into_inner()) {
                Some(o) => o.write(b),
                None => Err(Error::other("the upload was already completed or aborted")),
            },
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            StageWriter::File(f) => f.flush(),
            StageWriter::Object(_) => Ok(()),
        }
    }
}

impl StageWriter {
    /// Makes what was written durable before the commit: `fsync` of the temporary file (an
    /// upload is durable once completed, so nothing for it).
    pub fn sync_all(&self) -> std::io::Result<()> {
        match self {
            StageWriter::File(f) => f.sync_all(),
            StageWriter::Object(_) => Ok(()),
        }
    }
}

impl Staged {
    /// Stages a file output: checks the target, removes dead writers' temporaries, creates the
    /// temporary (`O_EXCL`, `custom_flags` such as `O_DIRECT`).
    pub fn file(
        target: &Path,
        force: bool,
        custom_flags: i32,
    ) -> Result<(Staged, File), PublishError> {
        local_only(target)?;
        check_target(target, force).map_err(|e| PublishError::from_io(target, e))?;
        remove_stale(target);
        let tmp = beside(target, "tmp");
        let f = create(&tmp, custom_flags).map_err(|e| PublishError::Io {
            path: target.to_path_buf(),
            source: Error::new(e.kind(), format!("cannot create the output: {e}")),
        })?;
        Ok((
            Staged {
                tmp,
                target: target.to_path_buf(),
                force,
                shape: Shape::File,
                done: false,
                object: None,
                tree: None,
            },
            f,
        ))
    }

    /// Stages a tree written only by [`StagedTree::put`] (an OME-Zarr store): [`Staged::dir`]
    /// for a local target; for an `s3://` prefix, nothing local: each file is one object, PUT
    /// as it is put (the metadata documents at the commit, the root's last).
    pub fn tree(target: &Path, force: bool) -> Result<Staged, PublishError> {
        if !is_remote(target) {
            return Staged::dir(target, force);
        }
        let t = object::TreeUpload::create(target, force)?;
        Ok(Staged {
            tmp: PathBuf::new(),
            target: target.to_path_buf(),
            force,
            shape: Shape::Dir,
            done: false,
            object: None,
            tree: Some(t),
        })
    }

    /// Stages a directory-tree output: checks the target, removes dead writers' temporaries,
    /// creates the temporary directory. For an `s3://` prefix the directory is a local folder
    /// in the system's temporary folder whose files the commit uploads as objects
    /// ([`object`]).
    pub fn dir(target: &Path, force: bool) -> Result<Staged, PublishError> {
        if is_remote(target) {
            // a tree of objects: written locally, uploaded object by object at the commit
            let tmp = object::stage_tree(target, force)?;
            return Ok(Staged {
                tmp,
                target: target.to_path_buf(),
                force,
                shape: Shape::Dir,
                done: false,
                object: None,
                tree: None,
            });
        }
        check_target_dir(target, force).map_err(|e| PublishError::from_io(target, e))?;
        remove_stale(target);
        let tmp = beside(target, "tmpdir");
        create_dir(&tmp).map_err(|e| PublishError::Io {
            path: target.to_path_buf(),
            source: Error::new(e.kind(), format!("cannot create the output: {e}")),
        })?;
        Ok(Staged {
            tmp,
            target: target.to_path_buf(),
            force,
            shape: Shape::Dir,
            done: false,
            object: None,
            tree: None,
        })
    }

    /// Stages the finished file `src` (written where the caller could write it, e.g. inside
    /// another stage) as the output `target`: checks the target and moves `src` to a fresh
    /// registered temporary beside it.
    pub fn adopt_file(src: &Path, target: &Path, force: bool) -> Result<Staged, PublishError> {
        local_only(target)?;
        check_target(target, force).map_err(|e| PublishError::from_io(target, e))?;
        remove_stale(target);
        let tmp = beside(target, "tmp");
        register(&tmp).map_err(|e| PublishError::from_io(target, e))?;
        let st = Staged {
            tmp,
            target: target.to_path_buf(),
            force,
            shape: Shape::File,
            done: false,
            object: None,
            tree: None,
        };
        rename_noreplace(src, &st.tmp).map_err(|source| PublishError::Io {
            path: target.to_path_buf(),
            source,
        })?;
        Ok(st)
    }

    /// Stages a file output that may be an `s3://` object: the temporary file of
    /// [`Staged::file`], or a multipart upload ([`StagedObject`]) that the commit completes.
    pub fn writer(target: &Path, force: bool) -> Result<(Staged, StageWriter), PublishError> {
        if !is_remote(target) {
            let (s, f) = Staged::file(target, force, 0)?;
            return Ok((s, StageWriter::File(f)));
        }
        let o = StagedObject::create(
            target,
            ObjectOptions {
                force,
                ..ObjectOptions::default()
            },
        )?;
        let shared = std::sync::Arc::new(Mutex::new(Some(o)));
        Ok((
            Staged {
                tmp: PathBuf::new(),
                target: target.to_path_buf(),
                force,
                shape: Shape::File,
                done: false,
                object: Some(shared.clone()),
                tree: None,
            },
            StageWriter::Object(shared),
        ))
    }

    /// Checks, again before the commit, that the target may still be written.
    fn check(&self) -> Result<(), PublishError> {
        if self.tree.is_some() {
            // checked when it was created; its chunks are under the prefix by now
            return Ok(());
        }
        if is_remote(&self.target) {
            return object::check_remote(&self.target, self.shape == Shape::Dir, self.force);
        }
        let r = match self.shape {
            Shape::File => check_target(&self.target, self.force),
            Shape::Dir => check_target_dir(&self.target, self.force),
        };
        r.map_err(|e| PublishError::from_io(&self.target, e))
    }

    /// Where to write: the temporary file, or the temporary directory to fill (empty for an
    /// `s3://` target: write through its [`StageWriter`]).
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The published name.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Publishes the stage (fsyncing a directory tree's files first): no-replace, or replacing
    /// with `force`.
    pub fn commit(mut self) -> Result<PathBuf, PublishError> {
        if let Some(shared) = self.object.take() {
            let o = shared.lock().unwrap_or_else(|p| p.into_inner()).take();
            self.done = true;
            let o = o.ok_or_else(|| PublishError::Invalid {
                path: self.target.clone(),
                msg: "the upload was already completed or aborted".into(),
            })?;
            o.commit()?;
            return Ok(self.target.clone());
        }
        if let Some(t) = self.tree.take() {
            let r = t.commit();
            if r.is_err() {
                t.discard();
            }
            self.done = true;
            r?;
            return Ok(self.target.clone());
        }
        if self.shape == Shape::Dir && is_remote(&self.target) {
            self.done = true;
            object::publish_tree(&self.tmp, &self.target, self.force)?;
            return Ok(self.target.clone());
        }
        let r = match self.shape {
            Shape::File => publish(&self.tmp, &self.target, self.force, true),
            Shape::Dir => sync_tree(&self.tmp)
                .map_err(|e| Error::new(e.kind(), format!("syncing the new tree: {e}")))
                .and_then(|_| publish_dir(&self.tmp, &self.target, self.force)),
        };
        r.map_err(|e| PublishError::from_io(&self.target, e))?;
        self.done = true;
        Ok(self.target.clone())
    }
}

/// A directory tree being staged ([`Staged::dir`] locally; an object-store backend stages a
/// tree under its own temporary prefix): each file is put whole, once, by its key relative to
/// the tree (`/`-separated, such as `0/c/1/0/2`); the tree appears only when the stage is
/// committed. `put` may be called from several threads, each key by one of them.
pub trait StagedTree: Sync {
    /// Writes `bytes` as the file `key` of the tree (a key already written is an error).
    fn put(&self, key: &str, bytes: &[u8]) -> Result<(), PublishError>;

    /// Opens the file `key` of the tree to be written piece by piece, for a large file (a
    /// shard) whose start can be written while its rest is still being made. On object
    /// storage it is a multipart upload whose parts go up as they fill, and the object exists
    /// only after [`TreeFile::finish`]; dropped unfinished, it is aborted (an object) or left
    /// in the stage, which is removed uncommitted.
    fn open(&self, key: &str) -> Result<Box<dyn TreeFile + '_>, PublishError>;
}

/// One file of a staged tree written piece by piece ([`StagedTree::open`]).
pub trait TreeFile: Send {
    /// Appends `data`.
    fn write(&mut self, data: &[u8]) -> Result<(), PublishError>;
    /// Ends the file (on object storage: completes the upload, so that the object exists).
    fn finish(self: Box<Self>) -> Result<(), PublishError>;
}

/// Whether `key` is a key inside a tree: `/`-separated, no empty, `.` or `..` segment.
fn is_tree_key(key: &str) -> bool {
    !(key.is_empty()
        || key.starts_with('/')
        || key
            .split('/')
            .any(|c| c.is_empty() || c == "." || c == ".."))
}

/// A file of a local staged tree ([`StagedTree::open`] of [`Staged`]).
struct LocalTreeFile {
    file: std::fs::File,
    path: PathBuf,
}

impl TreeFile for LocalTreeFile {
    fn write(&mut self, data: &[u8]) -> Result<(), PublishError> {
        use std::io::Write;
        self.file
            .write_all(data)
            .map_err(|source| PublishError::Io {
                path: self.path.clone(),
                source,
            })
    }

    fn finish(self: Box<Self>) -> Result<(), PublishError> {
        Ok(())
    }
}

impl Staged {
    /// Creates the key's folders and the file (`O_EXCL`) inside the staged directory, under the
    /// [`write_gate`] so that an interrupt never removes the stage in the middle of it.
    fn create_tree_file(&self, key: &str) -> Result<std::fs::File, PublishError> {
        let err = |source: Error| PublishError::Io {
            path: self.target.join(key),
            source,
        };
        if self.shape != Shape::Dir || !is_tree_key(key) {
            return Err(err(Error::new(
                ErrorKind::InvalidInput,
                "not a key inside a staged tree",
            )));
        }
        let _gate = write_gate().map_err(err)?;
        let path = self.tmp.join(key);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(err)?;
        }
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(err)
    }
}

impl StagedTree for Staged {
    fn put(&self, key: &str, bytes: &[u8]) -> Result<(), PublishError> {
        use std::io::Write;
        if let (Some(t), true) = (&self.tree, is_tree_key(key)) {
            return t.put(key, bytes);
        }
        self.create_tree_file(key)?
            .write_all(bytes)
            .map_err(|source| PublishError::Io {
                path: self.target.join(key),
                source,
            })
    }

    fn open(&self, key: &str) -> Result<Box<dyn TreeFile + '_>, PublishError> {
        if let (Some(t), true) = (&self.tree, is_tree_key(key)) {
            return t.open(key);
        }
        let file = self.create_tree_file(key)?;
        Ok(Box::new(LocalTreeFile {
            file,
            path: self.target.join(key),
        }))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if let Some(t) = self.tree.take() {
            if !self.done {
                t.discard();
            }
            return;
        }
        if let Some(shared) = self.object.take() {
            // an upload dropped uncommitted is aborted: no object appears
            if let Some(o) = shared.lock().unwrap_or_else(|p| p.into_inner()).take() {
                let _ = o.abort();
            }
        } else if !self.done {
            discard(&self.tmp);
        }
    }
}

/// Publishes several stages of one command: all of them when nothing stands in the way (every
/// target is checked first), otherwise the error says which were already written.
pub fn commit_all(stages: Vec<Staged>) -> Result<Vec<PathBuf>, PublishError> {
    for s in &stages {
        s.check()?;
    }
    let mut written = Vec::new();
    for s in stages {
        match s.commit() {
            Ok(p) => written.push(p),
            Err(e) if written.is_empty() => return Err(e),
            Err(e) => {
                return Err(PublishError::Partial {
                    written,
                    source: Box::new(e),
                })
            }
        }
    }
    Ok(written)
}

/// fsyncs every file under `dir`, then the directories.
pub fn sync_tree(dir: &Path) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        if e.file_type()?.is_dir() {
            sync_tree(&e.path())?;
        } else {
            File::open(e.path())?.sync_all()?;
        }
    }
    File::open(dir)?.sync_all()
}

/// `bytes` written and synced into a new [`Staged`] file for `target`, ready to commit.
fn stage_bytes(target: &Path, bytes: &[u8], force: bool) -> Result<Staged, PublishError> {
    use std::io::Write;
    let (stage, mut f) = Staged::writer(target, force)?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|source| PublishError::Io {
            path: target.to_path_buf(),
            source,
        })?;
    Ok(stage)
}

/// Publishes `bytes` as `target` atomically through a [`Staged`] file: written to a registered
/// temporary beside it, synced, then renamed into place without replacing a file that appeared
/// meanwhile (or, with `force`, over it). On any error nothing is left under either name.
pub fn write_new(target: &Path, bytes: &[u8], force: bool) -> Result<(), PublishError> {
    stage_bytes(target, bytes, force)?.commit().map(|_| ())
}

/// Publishes several files of one command (`(target, bytes)`), each through a [`Staged`] file:
/// all of them when every target is free (or `force`), else none, or (a failure midway) an
/// error that says which were written ([`commit_all`]).
pub fn write_all_new(files: &[(&Path, &[u8])], force: bool) -> Result<Vec<PathBuf>, PublishError> {
    let stages = files
        .iter()
        .map(|(p, bytes)| stage_bytes(p, bytes, force))
        .collect::<Result<Vec<_>, _>>()?;
    commit_all(stages)
}

/// Copies the file `from` (opened as an input of `kind`, at most its cap) to `target` through
/// a [`Staged`] file.
pub fn copy_new(
    from: &Path,
    kind: volbrick_opener::Kind,
    target: &Path,
    force: bool,
) -> Result<(), PublishError> {
    let src = volbrick_opener::open(from, kind).map_err(|e| PublishError::Io {
        path: from.to_path_buf(),
        source: e.into_io(),
    })?;
    let (stage, mut f) = Staged::file(target, force, 0)?;
    let mut r = src.capped();
    std::io::copy(&mut r, &mut f)
        .and_then(|_| f.sync_all())
        .map_err(|source| PublishError::Io {
            path: target.to_path_buf(),
            source,
        })?;
    drop(f);
    stage.commit().map(|_| ())
}

/// Opens (creating) an append-only log output such as a batch report, readable too: never
/// through a symlink (`O_NOFOLLOW`), and only a regular file (a device or FIFO planted under
/// the name is refused, not written to). Appends are the only writes, so nothing is replaced.
pub fn open_append(path: &Path) -> Result<File, Error> {
    use std::os::unix::fs::OpenOptionsExt;
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(libc::ELOOP) {
                Error::new(
                    ErrorKind::InvalidInput,
                    "is a symbolic link; refusing to append to it",
                )
            } else {
                e
            }
        })?;
    if !f.metadata()?.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            "is not a regular file; refusing to append to it",
        ));
    }
    use std::os::fd::AsRawFd;
    // SAFETY: fcntl on the descriptor just opened; only O_NONBLOCK is cleared.
    unsafe {
        let fd = f.as_raw_fd();
        let fl = libc::fcntl(fd, libc::F_GETFL);
        if fl >= 0 {
            libc::fcntl(fd, libc::F_SETFL, fl & !libc::O_NONBLOCK);
        }
    }
    Ok(f)
}

/// A staged file output of some backend: written through `Write`, published by
/// [`StagedWrite::commit`] (a no-replace rename locally, a conditional completion on an object
/// store); dropped uncommitted, it is discarded.
pub trait StagedWrite: std::io::Write {
    /// Publishes what was written.
    fn commit(self: Box<Self>) -> Result<(), PublishError>;
}

/// The writable side of a storage backend (see [`volbrick_opener::backend`]): stage a file at a
/// location and publish it without replacing (or replacing with `force`). Directory trees are
/// published atomically only on the local file system ([`Staged::dir`]).
pub trait WritableStorage {
    /// Stages a file output at `at` (the target checked first: "exists" without `force`).
    fn stage_file(
        &self,
        at: &volbrick_opener::backend::Location,
        force: bool,
    ) -> Result<Box<dyn StagedWrite>, PublishError>;

    /// Publishes `bytes` at `at` through a stage.
    fn put_new(
        &self,
        at: &volbrick_opener::backend::Location,
        bytes: &[u8],
        force: bool,
    ) -> Result<(), PublishError> {
        let mut w = self.stage_file(at, force)?;
        w.write_all(bytes).map_err(|source| PublishError::Io {
            path: PathBuf::from(at.to_string()),
            source,
        })?;
        w.commit()
    }
}

struct LocalStaged {
    stage: Staged,
    file: File,
}

impl std::io::Write for LocalStaged {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.file.write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl StagedWrite for LocalStaged {
    fn commit(self: Box<Self>) -> Result<(), PublishError> {
        let LocalStaged { stage, file } = *self;
        file.sync_all().map_err(|source| PublishError::Io {
            path: stage.target().to_path_buf(),
            source,
        })?;
        drop(file);
        stage.commit().map(|_| ())
    }
}

impl WritableStorage for volbrick_opener::backend::LocalFs {
    fn stage_file(
        &self,
        at: &volbrick_opener::backend::Location,
        force: bool,
    ) -> Result<Box<dyn StagedWrite>, PublishError> {
        let p = at.as_local().ok_or_else(|| PublishError::Io {
            path: PathBuf::from(at.to_string()),
            source: std::io::Error::new(
                std::io::ErrorKind::Unsupported,
                "an s3:// URL, not a local path",
            ),
        })?;
        let (stage, file) = Staged::file(p, force, 0)?;
        Ok(Box::new(LocalStaged { stage, file }))
    }
}

/// The conformance suite every storage backend passes (as `zarrs_storage::store_test` is for
/// zarrs stores): under the empty folder or prefix `base`, staged writes publish once and never
/// replace without `force`, an uncommitted stage leaves nothing, reads and ranges return what was
/// written, listings are sorted, and a missing key has no size. Panics naming the failed check.
pub fn conformance<S>(storage: &S, base: &volbrick_opener::backend::Location)
where
    S: WritableStorage
        + volbrick_opener::backend::ReadableStorage
        + volbrick_opener::backend::ListableStorage,
{
    use volbrick_opener::Kind;
    let join = |name: &str| base.join(name).expect("a valid name under the base");
    let (a, b, gone) = (join("a.bin"), join("b.bin"), join("gone.bin"));
    storage.put_new(&a, b"first", false).expect("put a new key");
    assert!(
        matches!(
            storage.put_new(&a, b"second", false),
            Err(PublishError::Exists(_))
        ),
        "a second write without force must be refused as existing"
    );
    assert_eq!(
        storage.get(&a, Kind::Report).unwrap(),
        b"first",
        "no-replace kept the first"
    );
    storage
        .put_new(&a, b"replaced", true)
        .expect("force replaces");
    assert_eq!(storage.get(&a, Kind::Report).unwrap(), b"replaced");
    assert_eq!(
        storage.get_range(&a, Kind::Container, 2, 3).unwrap(),
        b"pla"
    );
    assert_eq!(storage.size(&a, Kind::Report).unwrap(), Some(8));
    {
        let mut w = storage.stage_file(&gone, false).unwrap();
        w.write_all(b"never published").unwrap();
    }
    assert_eq!(
        storage.size(&gone, Kind::Report).unwrap(),
        None,
        "a dropped stage leaves nothing"
    );
    storage.put_new(&b, b"", false).unwrap();
    let listed = storage.list_dir(base).unwrap();
    assert_eq!(
        listed,
        vec![a, b],
        "the listing holds exactly the published keys, sorted"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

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
        assert_eq!(names(dir.path()), ["out.png"]);
        assert!(PATHS
            .lock()
            .unwrap()
            .iter()
            .all(|p| !p.starts_with(dir.path())));
    }

    #[test]
    fn temp_names_are_unpredictable_and_carry_the_pid() {
        let t = Path::new("d/x.vbk");
        let (a, b) = (beside(t, "tmp"), beside(t, "tmp"));
        assert_ne!(a, b);
        let n = a.file_name().unwrap().to_str().unwrap();
        let tag = n
            .strip_prefix(".x.vbk.")
            .and_then(|r| r.strip_suffix(".tmp"))
            .unwrap();
        assert_eq!(pid_of(tag), Some(std::process::id()));
        assert_eq!(tag.len(), std::process::id().to_string().len() + 17);
    }

    #[test]
    fn directory_trees_publish_without_replacing_and_exchange_with_force() {
        let dir = tempfile::tempdir().unwrap();
        let t = dir.path().join("s.ome.zarr");
        let s = Staged::dir(&t, false).unwrap();
        std::fs::write(s.path().join("a"), b"1").unwrap();
        s.commit().unwrap();
        assert!(matches!(
            Staged::dir(&t, false),
            Err(PublishError::Exists(_))
        ));
        // a rival published meanwhile: the no-replace rename refuses, the stage is removed
        let s = Staged::dir(&dir.path().join("r"), false).unwrap();
        std::fs::create_dir(dir.path().join("r")).unwrap();
        assert!(matches!(s.commit(), Err(PublishError::Exists(_))));
        let s = Staged::dir(&t, true).unwrap();
        std::fs::write(s.path().join("b"), b"2").unwrap();
        s.commit().unwrap();
        assert_eq!(names(&t), ["b"]);
        // dropped uncommitted: nothing left
        let s = Staged::dir(&dir.path().join("gone"), false).unwrap();
        std::fs::create_dir_all(s.path().join("0/c")).unwrap();
        drop(s);
        assert_eq!(names(dir.path()), ["r", "s.ome.zarr"]);
    }

    #[test]
    fn stale_temps_of_dead_processes_go_and_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        let t = dir.path().join("o.ome.zarr");
        // a PID that cannot be live (above pid_max), and this process's parent (live)
        let dead = format!(".o.ome.zarr.{}-00ff.tmpdir", 1u32 << 30);
        let live = format!(
            ".o.ome.zarr.{}-00ff.tmpdir",
            std::os::unix::process::parent_id()
        );
        let old = format!(".o.ome.zarr.{}.tmp", 1u32 << 30);
        for n in [&dead, &live] {
            std::fs::create_dir_all(dir.path().join(n).join("0")).unwrap();
        }
        std::fs::write(dir.path().join(&old), b"x").unwrap();
        std::fs::write(dir.path().join(".other.1.tmp"), b"x").unwrap();
        assert_eq!(remove_stale(&t), 2);
        assert_eq!(names(dir.path()), [live, ".other.1.tmp".to_string()]);
    }

    #[test]
    fn outputs_that_are_inputs_or_given_twice_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let inp = dir.path().join("s.toml");
        std::fs::write(&inp, b"x").unwrap();
        let alias = dir.path().join("sub/../s.toml");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let link = dir.path().join("l.toml");
        std::os::unix::fs::symlink(&inp, &link).unwrap();
        for o in [&inp, &alias, &link] {
            let e = check_outputs(&[&inp], &[Output::file("--junit", o, true)]).unwrap_err();
            assert!(matches!(e, PublishError::IsInput { .. }), "{e}");
        }
        // a folder output that holds an input
        let e =
            check_outputs(&[&inp], &[Output::dir("--progressive", dir.path(), true)]).unwrap_err();
        assert!(matches!(e, PublishError::IsInput { .. }), "{e}");
        let a = dir.path().join("x1");
        let b = dir.path().join("./x1");
        let e = check_outputs(
            &[&inp],
            &[
                Output::file("--junit", &a, false),
                Output::file("--html", &b, false),
            ],
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: given for two outputs (--junit and --html)",
                b.display()
            )
        );
        let e = check_outputs(&[], &[Output::file("-o", &inp, false)]).unwrap_err();
        assert!(matches!(e, PublishError::Exists(_)));
        check_outputs(&[&inp], &[Output::file("-o", &a, false)]).unwrap();
    }

    #[test]
    fn the_local_backend_passes_the_conformance_suite() {
        let dir = tempfile::tempdir().unwrap();
        conformance(
            &volbrick_opener::backend::LocalFs,
            &volbrick_opener::backend::Location::from(dir.path()),
        );
    }

    #[test]
    fn commit_all_says_which_were_written() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let (sa, _) = Staged::file(&a, false, 0).unwrap();
        let (sb, _) = Staged::file(&b, false, 0).unwrap();
        std::fs::write(&b, b"rival").unwrap();
        // checked first: nothing written
        assert!(matches!(
            commit_all(vec![sa, sb]),
            Err(PublishError::Exists(_))
        ));
        assert_eq!(names(dir.path()), ["b"]);
        let (sa, _) = Staged::file(&a, false, 0).unwrap();
        let (sc, _) = Staged::file(&dir.path().join("c"), false, 0).unwrap();
        assert_eq!(commit_all(vec![sa, sc]).unwrap().len(), 2);
    }
}
