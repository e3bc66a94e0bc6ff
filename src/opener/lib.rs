#![deny(missing_docs)]
//! The one way in: every input a volbrick command reads is opened here, for a [`Kind`].
//!
//! A kind says what the input may be and how much of it may be read whole: a scene file is a
//! regular file of at most 1 MiB, a container or scan any regular file (its reader reads it in
//! ranges), a manifest or scene may also be a stream (a FIFO, `<(…)`), still capped. [`open`]
//! refuses what the kind cannot be — a directory, a device (`/dev/zero`), a FIFO or socket where
//! no stream is allowed — before reading a byte, and never blocks on a FIFO without a writer.
//! Whole-file reads ([`Source::read_all`], [`read`], [`read_string`]) stop at the kind's cap
//! (or a smaller size the format declares, [`Source::read_all_max`]) and say so naming the file
//! and the cap; streaming parsers get a [`Capped`] reader that fails past the cap instead of
//! seeing a silent end; ranged reads ([`Source::read_at`]) serve bricks and chunks.
//!
//! An `s3://BUCKET/KEY` input ([`open_at`] with [`backend::Location::S3`], or [`open`] with a
//! path spelled as that URL) is the same [`Source`] with the same caps, read from object storage
//! ([`remote`]): whole reads are one ranged GET of at most the cap (after the `HEAD` that
//! [`open_at`] sends), ranged reads are ranged GETs ([`Source::read_ranges`] coalesces
//! neighbours into requests of up to 16 MiB run concurrently), and [`Source::capped`] and
//! [`Source::into_reader`] stream 16 MiB ranges with read-ahead. Readers that need a local
//! file ([`Source::into_file`], [`open_file`]) refuse such an input naming it.
pub mod backend;
pub mod remote;

use std::fs::File;
use std::io::{Error, ErrorKind, Read};
use std::path::{Path, PathBuf};

/// What an input is, which decides its byte cap and the file types it may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A scan file (raw, NRRD/MetaImage data, NIfTI, TIFF, a DICOM file): read in ranges.
    Scan,
    /// A text header of a scan format (NRRD, MetaImage).
    Header,
    /// A `.vbk` container: read in ranges.
    Container,
    /// A render scene file (JSON or TOML).
    Scene,
    /// A transfer-function file (ParaView JSON, Slicer `.vp`).
    Tf,
    /// A regression suite (`SUITE.toml`).
    Suite,
    /// A batch manifest (CSV).
    Manifest,
    /// A report a command reads back (a batch report, a batch plan).
    Report,
    /// A regression golden image.
    Golden,
    /// An image to compare (PNG or OpenEXR).
    Image,
    /// A Zarr / OME-Zarr metadata document (`.zarray`, `.zattrs`, `zarr.json`, …).
    ZarrMeta,
    /// A Zarr chunk (its decoded size is capped by the array's declared chunk size).
    ZarrChunk,
    /// A configuration file of a tool we interoperate with (the AWS shared `config` and
    /// `credentials` files).
    Config,
}

const MIB: u64 = 1 << 20;

/// The range size of [`Source::stream`] from object storage: the 16 MiB I/O size. Smaller
/// ranges cost the server more per byte: SeaweedFS spent 1.3 CPU-s serving 256 MiB in 4 MiB
/// ranges against 0.96 in 16 MiB ones (docs/performance.md).
pub const STREAM_CHUNK: u64 = 16 * MIB;

impl Kind {
    /// Every kind, for tables and tests.
    pub const ALL: [Kind; 13] = [
        Kind::Scan,
        Kind::Header,
        Kind::Container,
        Kind::Scene,
        Kind::Tf,
        Kind::Suite,
        Kind::Manifest,
        Kind::Report,
        Kind::Golden,
        Kind::Image,
        Kind::ZarrMeta,
        Kind::ZarrChunk,
        Kind::Config,
    ];

    /// The name used in messages ("a scene file").
    pub fn name(self) -> &'static str {
        match self {
            Kind::Scan => "scan",
            Kind::Header => "header",
            Kind::Container => "container",
            Kind::Scene => "scene",
            Kind::Tf => "transfer function",
            Kind::Suite => "suite",
            Kind::Manifest => "manifest",
            Kind::Report => "report",
            Kind::Golden => "golden",
            Kind::Image => "image",
            Kind::ZarrMeta => "zarr metadata",
            Kind::ZarrChunk => "zarr chunk",
            Kind::Config => "configuration",
        }
    }

    /// The most bytes a whole-file read of this kind returns. Scans and containers have no cap
    /// of their own (their readers read ranges, bounded by the sizes their headers declare).
    pub fn cap(self) -> u64 {
        match self {
            Kind::Scan | Kind::Container => u64::MAX,
            Kind::Header | Kind::Scene | Kind::ZarrMeta | Kind::Config => MIB,
            Kind::Tf => 4 * MIB,
            Kind::Suite => 16 * MIB,
            Kind::Manifest => 64 * MIB,
            Kind::Report => 256 * MIB,
            Kind::Golden | Kind::Image | Kind::ZarrChunk => 1024 * MIB,
        }
    }

    /// Whether a stream (FIFO, socket, `<(…)`) is acceptable: only small text inputs read once.
    pub fn allows_stream(self) -> bool {
        matches!(self, Kind::Scene | Kind::Manifest)
    }
}

/// `n` bytes as a short human figure ("1 MiB", "64 MiB", "12345 bytes").
pub fn human(n: u64) -> String {
    if n >= MIB && n % MIB == 0 {
        format!("{} MiB", n / MIB)
    } else {
        format!("{n} bytes")
    }
}

/// Why an input could not be opened or read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The operating system refused (missing, permission, I/O error).
    #[error("{}: {source}", path.display())]
    Io {
        /// The input.
        path: PathBuf,
        /// The cause.
        source: Error,
    },
    /// The input is not what its kind can be (a directory, a device, a FIFO).
    #[error("{}: is {what}, not a {} file", path.display(), kind.name())]
    NotAFile {
        /// The input.
        path: PathBuf,
        /// What was expected.
        kind: Kind,
        /// What it is ("a directory", "a character device", …).
        what: &'static str,
    },
    /// The input is larger than its kind's cap (or the size its format declares).
    #[error("{}: larger than the {} cap for a {} file", path.display(), human(*cap), kind.name())]
    TooLarge {
        /// The input.
        path: PathBuf,
        /// Its kind.
        kind: Kind,
        /// The cap it exceeds.
        cap: u64,
    },
    /// An object-store request failed (its message names the `s3://` URL).
    #[error("{source}")]
    Remote {
        /// The input's URL, as a path.
        path: PathBuf,
        /// The cause.
        source: volbrick_s3::S3Error,
    },
    /// The input is an `s3://` URL and this reader needs a local file.
    #[error("{}: this {} reader needs a local file; object storage is not supported here", path.display(), kind.name())]
    NotLocal {
        /// The input's URL, as a path.
        path: PathBuf,
        /// Its kind.
        kind: Kind,
    },
}

impl OpenError {
    /// The input concerned.
    pub fn path(&self) -> &Path {
        match self {
            OpenError::Io { path, .. }
            | OpenError::NotAFile { path, .. }
            | OpenError::TooLarge { path, .. }
            | OpenError::Remote { path, .. }
            | OpenError::NotLocal { path, .. } => path,
        }
    }

    /// Whether the input does not exist.
    pub fn is_not_found(&self) -> bool {
        match self {
            OpenError::Io { source, .. } => source.kind() == ErrorKind::NotFound,
            OpenError::Remote { source, .. } => source.is_not_found(),
            _ => false,
        }
    }

    /// The error as an `io::Error` whose message does not repeat the path (for callers whose
    /// own error type names it).
    pub fn into_io(self) -> Error {
        match self {
            OpenError::Io { source, .. } => source,
            OpenError::NotAFile { kind, what, .. } => Error::new(
                ErrorKind::InvalidInput,
                format!("is {what}, not a {} file", kind.name()),
            ),
            OpenError::TooLarge { kind, cap, .. } => Error::new(
                ErrorKind::InvalidData,
                format!(
                    "larger than the {} cap for a {} file",
                    human(cap),
                    kind.name()
                ),
            ),
            // the S3 error's message names the URL itself
            OpenError::Remote { source, path } => {
                let text = source.to_string();
                let prefix = format!("{}: ", path.display());
                let text = text.strip_prefix(&prefix).unwrap_or(&text).to_string();
                Error::new(remote::io_kind(&source), text)
            }
            e @ OpenError::NotLocal { .. } => Error::new(ErrorKind::Unsupported, e.to_string()),
        }
    }
}

/// An opened input: a regular file (or, for a kind that allows it, a stream), or an object in
/// object storage, of a known kind.
#[derive(Debug)]
pub struct Source {
    backing: Backing,
    path: PathBuf,
    kind: Kind,
    len: Option<u64>,
}

#[derive(Debug)]
enum Backing {
    File(File),
    S3 {
        client: volbrick_s3::S3Client,
        url: volbrick_s3::S3Url,
    },
}

fn what(ft: &std::fs::FileType) -> Option<&'static str> {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_file() {
        None
    } else if ft.is_dir() {
        Some("a directory")
    } else if ft.is_char_device() {
        Some("a character device")
    } else if ft.is_block_device() {
        Some("a block device")
    } else if ft.is_fifo() {
        Some("a FIFO")
    } else if ft.is_socket() {
        Some("a socket")
    } else {
        Some("not a regular file")
    }
}

/// Opens `path` as an input of `kind`: follows symlinks, then refuses (before reading) a
/// directory, a device, and a FIFO or socket unless the kind allows a stream. A FIFO is opened
/// without blocking, so one with no writer reads as empty instead of hanging.
/// A path spelled `s3://BUCKET/KEY` is that object ([`open_at`]).
pub fn open(path: &Path, kind: Kind) -> Result<Source, OpenError> {
    use std::os::unix::fs::OpenOptionsExt;
    if let Some(url) = remote::s3_url(path)? {
        return open_s3(url, kind);
    }
    let io = |source: Error| OpenError::Io {
        path: path.to_path_buf(),
        source,
    };
    let not = |what| OpenError::NotAFile {
        path: path.to_path_buf(),
        kind,
        what,
    };
    // Refuse by type first (stat follows symlinks, as open does); a device is never opened.
    let meta = std::fs::metadata(path).map_err(io)?;
    if let Some(w) = what(&meta.file_type()) {
        if !(kind.allows_stream() && matches!(w, "a FIFO" | "a socket")) {
            return Err(not(w));
        }
    }
    let file = std::fs::File::options()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(io)?;
    // The file opened may not be the one stat saw (a rename in between): check it again.
    let meta = file.metadata().map_err(io)?;
    let stream = match what(&meta.file_type()) {
        None => false,
        Some("a FIFO" | "a socket") if kind.allows_stream() => true,
        Some(w) => return Err(not(w)),
    };
    clear_nonblock(&file);
    Ok(Source {
        backing: Backing::File(file),
        path: path.to_path_buf(),
        kind,
        len: (!stream).then_some(meta.len()),
    })
}

/// Opens the input at `at` as `kind`: a local path as [`open`] does, an `s3://` object by a
/// `HEAD` (a missing key or bucket, refused credentials or a dead endpoint fail here, naming
/// the URL). A folder (a key ending in `/`) is refused as a directory is.
pub fn open_at(at: &backend::Location, kind: Kind) -> Result<Source, OpenError> {
    match at {
        backend::Location::Local(p) => open(p, kind),
        backend::Location::S3(u) => open_s3(u.clone(), kind),
    }
}

fn open_s3(url: volbrick_s3::S3Url, kind: Kind) -> Result<Source, OpenError> {
    let path = PathBuf::from(url.to_string());
    if url.is_prefix() {
        return Err(OpenError::NotAFile {
            path,
            kind,
            what: "a folder (its key ends in /)",
        });
    }
    let client = remote::client(&url)?;
    // An object a listing found needs no HEAD (a ranged GET past a changed object's end
    // fails); a HEAD's answer is kept for the completion fingerprint (`remote::identity`).
    let size = match remote::known(&url) {
        Some((n, _)) => n,
        None => {
            let info = client
                .head(url.key())
                .map_err(|e| remote::remote_error(&url, e))?;
            remote::remember(&url, (info.size, info.etag.unwrap_or_default()));
            info.size
        }
    };
    Ok(Source {
        backing: Backing::S3 { client, url },
        path,
        kind,
        len: Some(size),
    })
}

fn clear_nonblock(f: &File) {
    use std::os::fd::AsRawFd;
    let fd = f.as_raw_fd();
    // SAFETY: fcntl on a descriptor this function's caller owns; only the O_NONBLOCK status
    // flag changes.
    unsafe {
        let fl = libc::fcntl(fd, libc::F_GETFL);
        if fl >= 0 {
            libc::fcntl(fd, libc::F_SETFL, fl & !libc::O_NONBLOCK);
        }
    }
}

impl Source {
    /// The input's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The kind it was opened as.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Its length in bytes when it is a regular file (`None` for a stream).
    pub fn len(&self) -> Option<u64> {
        self.len
    }

    /// Whether it is a regular file of length 0.
    pub fn is_empty(&self) -> bool {
        self.len == Some(0)
    }

    /// The open file, for readers that map or seek it (`None` for an object in object storage).
    pub fn file(&self) -> Option<&File> {
        match &self.backing {
            Backing::File(f) => Some(f),
            Backing::S3 { .. } => None,
        }
    }

    /// Whether the input is an object in object storage.
    pub fn is_remote(&self) -> bool {
        matches!(self.backing, Backing::S3 { .. })
    }

    /// The open file, for readers that keep it; an object in object storage is refused
    /// ([`OpenError::NotLocal`]).
    pub fn into_file(self) -> Result<File, OpenError> {
        match self.backing {
            Backing::File(f) => Ok(f),
            Backing::S3 { .. } => Err(OpenError::NotLocal {
                path: self.path,
                kind: self.kind,
            }),
        }
    }

    /// A sequential reader (`Read + Seek`) of the whole input: the file itself, or 16 MiB
    /// ranges of the object fetched ahead of the position.
    pub fn into_reader(self) -> Result<SourceReader, OpenError> {
        match self.backing {
            Backing::File(f) => Ok(SourceReader::File(f)),
            Backing::S3 { client, url } => client
                .reader_sized(
                    url.key(),
                    self.len.unwrap_or(0),
                    volbrick_s3::ReaderOptions::default(),
                )
                .map(SourceReader::S3)
                .map_err(|e| remote::remote_error(&url, e)),
        }
    }

    /// Another sequential reader (`Read + Seek`, from the start) of the same input, leaving this
    /// one as it is: a second handle of the file, or an object's [`STREAM_CHUNK`] ranges, one
    /// GET at a time (no further `HEAD`). For a payload read front to back by the builder's
    /// reader thread, which itself runs ahead of the pyramid (the read-ahead): a range is freed
    /// once read to its end and none is kept (a seek back fetches it again), so it holds at
    /// most one range, 16 MiB.
    pub fn stream(&self) -> Result<SourceReader, OpenError> {
        match &self.backing {
            Backing::File(f) => {
                f.try_clone()
                    .map(SourceReader::File)
                    .map_err(|source| OpenError::Io {
                        path: self.path.clone(),
                        source,
                    })
            }
            Backing::S3 { client, url } => client
                .reader_sized(
                    url.key(),
                    self.len.unwrap_or(0),
                    volbrick_s3::ReaderOptions {
                        chunk: STREAM_CHUNK,
                        read_ahead: 0,
                        keep: 0,
                    },
                )
                .map(SourceReader::S3)
                .map_err(|e| remote::remote_error(url, e)),
        }
    }

    /// The bytes of each of `ranges`, in the order asked (all of each, or an error). From
    /// object storage, neighbouring ranges are coalesced into requests of up to 16 MiB, run
    /// concurrently up to a bound.
    pub fn read_ranges(&self, ranges: &[std::ops::Range<u64>]) -> Result<Vec<Vec<u8>>, OpenError> {
        match &self.backing {
            Backing::File(_) => ranges
                .iter()
                .map(|r| {
                    let n = r.end.checked_sub(r.start).ok_or_else(|| OpenError::Io {
                        path: self.path.clone(),
                        source: Error::new(ErrorKind::InvalidInput, "a reversed range"),
                    })?;
                    let n = usize::try_from(n).map_err(|_| self.too_large(n))?;
                    let mut v = vec![0u8; n];
                    self.read_at(r.start, &mut v)?;
                    Ok(v)
                })
                .collect(),
            Backing::S3 { client, url } => client
                .read_ranges(url.key(), ranges)
                .map(|v| v.into_iter().map(|b| b.to_vec()).collect())
                .map_err(|e| remote::remote_error(url, e)),
        }
    }

    fn too_large(&self, cap: u64) -> OpenError {
        OpenError::TooLarge {
            path: self.path.clone(),
            kind: self.kind,
            cap,
        }
    }

    /// The whole input, at most the kind's cap (a larger one is [`OpenError::TooLarge`]).
    pub fn read_all(self) -> Result<Vec<u8>, OpenError> {
        let cap = self.kind.cap();
        self.read_all_max(cap)
    }

    /// The whole input, at most `max` bytes (the size the format declares) and the kind's cap.
    pub fn read_all_max(self, max: u64) -> Result<Vec<u8>, OpenError> {
        let cap = max.min(self.kind.cap());
        if self.len.is_some_and(|n| n > cap) {
            return Err(self.too_large(cap));
        }
        if let Backing::S3 { client, url } = &self.backing {
            let n = self.len.unwrap_or(0);
            return client
                .read_range(url.key(), 0..n)
                .map(|b| b.to_vec())
                .map_err(|e| remote::remote_error(url, e));
        }
        let mut out = Vec::new();
        if let Some(n) = self.len {
            out.reserve(usize::try_from(n).unwrap_or(0).min(64 << 20));
        }
        let mut r = self.capped_at(cap);
        r.read_to_end(&mut out).map_err(|e| r.error(e))?;
        Ok(out)
    }

    /// The whole input as UTF-8 text (a leading byte-order mark dropped), at most the kind's cap.
    pub fn read_string(self) -> Result<String, OpenError> {
        let path = self.path.clone();
        let bytes = self.read_all()?;
        let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
        std::str::from_utf8(body)
            .map(str::to_string)
            .map_err(|e| OpenError::Io {
                path,
                source: Error::new(ErrorKind::InvalidData, format!("not UTF-8 text: {e}")),
            })
    }

    /// A reader over the input that fails (naming the cap) on the first byte past the kind's cap.
    pub fn capped(self) -> Capped {
        let cap = self.kind.cap();
        self.capped_at(cap)
    }

    /// A reader that fails on the first byte past `max` (and past the kind's cap).
    pub fn capped_at(self, max: u64) -> Capped {
        let cap = max.min(self.kind.cap());
        Capped {
            left: cap,
            cap,
            src: self,
            remote: None,
        }
    }

    /// The first `n` bytes (fewer when the input is shorter), for format detection.
    pub fn read_head(self, n: usize) -> Result<Vec<u8>, OpenError> {
        let mut f = match &self.backing {
            Backing::File(f) => f,
            Backing::S3 { client, url } => {
                let end = self.len.unwrap_or(0).min(n as u64);
                return client
                    .read_range(url.key(), 0..end)
                    .map(|b| b.to_vec())
                    .map_err(|e| remote::remote_error(url, e));
            }
        };
        let mut out = vec![0u8; n];
        let mut got = 0;
        while got < n {
            match f.read(&mut out[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(OpenError::Io {
                        path: self.path.clone(),
                        source,
                    })
                }
            }
        }
        out.truncate(got);
        Ok(out)
    }

    /// A reader of at most the first `max` bytes, for text headers read line by line: the file
    /// itself (read as far as the parser goes), or one ranged GET of the object's first `max`
    /// bytes.
    pub fn head_reader(self, max: u64) -> Result<Box<dyn Read + Send>, OpenError> {
        if self.is_remote() {
            let n = usize::try_from(max).unwrap_or(usize::MAX);
            return Ok(Box::new(std::io::Cursor::new(self.read_head(n)?)));
        }
        match self.backing {
            Backing::File(f) => Ok(Box::new(f.take(max))),
            Backing::S3 { .. } => Ok(Box::new(std::io::empty())),
        }
    }

    /// Reads exactly `buf.len()` bytes at `offset` (a ranged read; the input must be a file).
    pub fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<(), OpenError> {
        use std::os::unix::fs::FileExt;
        let file = match &self.backing {
            Backing::File(f) => f,
            Backing::S3 { client, url } => {
                return client
                    .read_at(url.key(), offset, buf)
                    .map_err(|e| remote::remote_error(url, e))
            }
        };
        file.read_exact_at(buf, offset)
            .map_err(|source| OpenError::Io {
                path: self.path.clone(),
                source,
            })
    }
}

/// A reader that stops with an error, instead of a silent end, when its input holds more than
/// its cap.
#[derive(Debug)]
pub struct Capped {
    src: Source,
    left: u64,
    cap: u64,
    /// The sequential reader of an object in object storage (made on the first read).
    remote: Option<volbrick_s3::S3Reader>,
}

/// A sequential reader of an input ([`Source::into_reader`]).
#[derive(Debug)]
pub enum SourceReader {
    /// A local file.
    File(File),
    /// An object, read in 16 MiB ranges ahead of the position.
    S3(volbrick_s3::S3Reader),
}

impl Read for SourceReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            SourceReader::File(f) => f.read(buf),
            SourceReader::S3(r) => r.read(buf),
        }
    }
}

impl std::io::Seek for SourceReader {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        match self {
            SourceReader::File(f) => f.seek(pos),
            SourceReader::S3(r) => r.seek(pos),
        }
    }
}

/// The `io::Error` kind a [`Capped`] reader reports past its cap.
pub const TOO_LARGE: ErrorKind = ErrorKind::FileTooLarge;

impl Capped {
    /// Maps an error this reader returned to an [`OpenError`] naming the file (and the cap).
    pub fn error(&self, e: Error) -> OpenError {
        if e.kind() == TOO_LARGE {
            self.src.too_large(self.cap)
        } else {
            OpenError::Io {
                path: self.src.path.clone(),
                source: e,
            }
        }
    }

    /// The input's path.
    pub fn path(&self) -> &Path {
        &self.src.path
    }
}

impl Capped {
    fn next(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match &self.src.backing {
            Backing::File(f) => {
                let mut f = f;
                f.read(buf)
            }
            Backing::S3 { client, url } => {
                if self.remote.is_none() {
                    let r = client
                        .reader_sized(
                            url.key(),
                            self.src.len.unwrap_or(0),
                            volbrick_s3::ReaderOptions::default(),
                        )
                        .map_err(|e| Error::new(remote::io_kind(&e), e))?;
                    self.remote = Some(r);
                }
                match self.remote.as_mut() {
                    Some(r) => r.read(buf),
                    None => Ok(0),
                }
            }
        }
    }
}

impl Read for Capped {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        if self.left == 0 {
            let mut one = [0u8; 1];
            return match self.next(&mut one)? {
                0 => Ok(0),
                _ => Err(Error::new(
                    TOO_LARGE,
                    format!(
                        "larger than the {} cap for a {} file",
                        human(self.cap),
                        self.src.kind.name()
                    ),
                )),
            };
        }
        let n = usize::try_from(self.left)
            .unwrap_or(usize::MAX)
            .min(buf.len());
        let got = self.next(&mut buf[..n])?;
        self.left -= got as u64;
        Ok(got)
    }
}

/// Whether `path` names a folder: a local directory, or an `s3://` URL whose key ends in `/`
/// (no request is sent).
pub fn is_dir(path: &Path) -> bool {
    match remote::s3_url(path) {
        Ok(Some(u)) => u.is_prefix(),
        Ok(None) => path.is_dir(),
        Err(_) => false,
    }
}

/// Whether `path` is a regular file (following symlinks), or an existing `s3://` object (one
/// `HEAD`; any failure reads as "no").
pub fn is_file(path: &Path) -> bool {
    match remote::s3_url(path) {
        Ok(Some(u)) => {
            !u.is_prefix() && remote::client(&u).is_ok_and(|c| c.exists(u.key()).unwrap_or(false))
        }
        Ok(None) => path.is_file(),
        Err(_) => false,
    }
}

/// The entries directly inside the folder `dir` that are not folders (a local directory's files,
/// symlinks followed, and also its devices, FIFOs and sockets, so that opening one is refused
/// naming it rather than passed over; the objects directly under an `s3://` prefix, listed page
/// by page), sorted by path.
pub fn files_in(dir: &Path) -> Result<Vec<PathBuf>, OpenError> {
    if let Some(u) = remote::s3_url(dir)? {
        let folder = if u.is_prefix() {
            u
        } else {
            volbrick_s3::S3Url::new(u.bucket(), &format!("{}/", u.key()))
                .map_err(|e| remote::remote_error(&u, e))?
        };
        let c = remote::client(&folder)?;
        let (_, objects) = c
            .list_dir(folder.key())
            .map_err(|e| remote::remote_error(&folder, e))?;
        let mut v = Vec::with_capacity(objects.len());
        for o in objects.iter().filter(|o| !o.key.ends_with('/')) {
            let url = volbrick_s3::S3Url::new(folder.bucket(), &o.key)
                .map_err(|e| remote::remote_error(&folder, e))?;
            v.push(PathBuf::from(url.to_string()));
        }
        v.sort();
        return Ok(v);
    }
    let io = |source| OpenError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if !p.is_dir() {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

/// [`open`] for readers that keep the file and name the path in their own errors: the open
/// file, or the refusal as an `io::Error` without the path ([`OpenError::into_io`]).
pub fn open_file(path: &Path, kind: Kind) -> std::io::Result<File> {
    open(path, kind)
        .and_then(Source::into_file)
        .map_err(OpenError::into_io)
}

/// The whole of `path` as an input of `kind`, at most its cap.
pub fn read(path: &Path, kind: Kind) -> Result<Vec<u8>, OpenError> {
    open(path, kind)?.read_all()
}

/// The whole of `path` as UTF-8 text (byte-order mark dropped), at most its kind's cap.
pub fn read_string(path: &Path, kind: Kind) -> Result<String, OpenError> {
    open(path, kind)?.read_string()
}

/// Like [`read_string`], but `Ok(None)` when the file does not exist.
pub fn read_string_if_exists(path: &Path, kind: Kind) -> Result<Option<String>, OpenError> {
    match read_string(path, kind) {
        Err(e) if e.is_not_found() => Ok(None),
        r => r.map(Some),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_fifos_and_directories_are_refused_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        for kind in Kind::ALL {
            let e = read(Path::new("/dev/zero"), kind).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("/dev/zero: is a character device, not a "),
                "{e}"
            );
            let e = read(dir.path(), kind).unwrap_err();
            assert!(e.to_string().contains("is a directory"), "{e}");
        }
        // a symlink to /dev/zero is the device
        let link = dir.path().join("golden.png");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = read(&link, Kind::Golden).unwrap_err();
        assert!(matches!(e, OpenError::NotAFile { .. }), "{e}");
        assert_eq!(e.path(), link);
        // a FIFO: refused where no stream is allowed; read as (empty) text, not hung, elsewhere
        let fifo = dir.path().join("f");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read(&fifo, Kind::Report).unwrap_err();
        assert!(
            e.to_string().ends_with("is a FIFO, not a report file"),
            "{e}"
        );
        assert_eq!(read_string(&fifo, Kind::Manifest).unwrap(), "");
    }

    #[test]
    fn caps_name_the_file_and_the_cap_and_bounded_readers_fail_past_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.json");
        std::fs::write(&p, vec![b' '; (MIB + 1) as usize]).unwrap();
        let e = read(&p, Kind::Scene).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: larger than the 1 MiB cap for a scene file",
                p.display()
            )
        );
        std::fs::write(&p, b"\xEF\xBB\xBF{}").unwrap();
        assert_eq!(read_string(&p, Kind::Scene).unwrap(), "{}");
        // a declared size below the cap
        std::fs::write(&p, b"0123456789").unwrap();
        let e = open(&p, Kind::ZarrChunk)
            .unwrap()
            .read_all_max(9)
            .unwrap_err();
        assert!(e
            .to_string()
            .ends_with("larger than the 9 bytes cap for a zarr chunk file"));
        assert_eq!(
            open(&p, Kind::ZarrChunk).unwrap().read_all_max(10).unwrap(),
            b"0123456789"
        );
        let mut r = open(&p, Kind::Header).unwrap().capped_at(4);
        let mut v = Vec::new();
        let e = r.read_to_end(&mut v).unwrap_err();
        assert_eq!(e.kind(), TOO_LARGE);
        assert_eq!(v, b"0123");
        let src = open(&p, Kind::Container).unwrap();
        let mut b = [0u8; 3];
        src.read_at(7, &mut b).unwrap();
        assert_eq!(&b, b"789");
        assert!(src.read_at(8, &mut b).is_err());
        assert!(
            read_string_if_exists(&dir.path().join("none"), Kind::Report)
                .unwrap()
                .is_none()
        );
    }
}
