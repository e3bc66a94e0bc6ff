//! The container writer: a [`BrickSink`] that encodes bricks in parallel and writes them through
//! 16 MiB aligned requests into a temporary file that is renamed over the target at the end —
//! or, for an `s3://` target, into the parts of a multipart upload ([`Sink`]) completed at the
//! end. Either way the superblock at offset 0 is written last.
use super::format::{self, Superblock};
use super::header::{encode_header, encode_index, finished_header};
use super::{BrickEntry, Codec, ContainerError};
use rayon::prelude::*;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use volbrick_output as tempfiles;
use volbrick_pyramid::{Brick, BrickBytes, BrickInfo, BrickSink, Plan, RowCut, Summary};
use volbrick_source::aligned::BULK_ALIGN;
use volbrick_source::Header;

/// Writer options.
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// Codec tried for every brick (a brick that does not shrink is stored raw).
    pub codec: Codec,
    /// fsync the file (and its directory) before and after the final rename.
    pub fsync: bool,
    /// Overwrite an existing output.
    pub force: bool,
    /// Byte-shuffle multi-byte scalars before zstd (codec 3, format 2.0): the high bytes of CT
    /// data are smooth and the low bytes noisy, so split planes compress better and faster.
    pub shuffle: bool,
    /// Write the bulk chunks with `O_DIRECT` (bypassing the page cache) when the file system
    /// accepts it; the writer falls back to buffered writes by itself where it does not.
    pub direct_io: bool,
}

/// What the writer did, for summaries and the 16 MiB evidence.
#[derive(Debug, Clone, Default)]
pub struct WriteStats {
    /// Bulk write requests (all at 16 MiB-aligned offsets, 16 MiB long except the last).
    pub bulk_requests: u64,
    /// Bytes written by them.
    pub bulk_bytes: u64,
    /// Small writes (the superblock at offset 0).
    pub small_writes: u64,
    /// Bytes of those.
    pub small_bytes: u64,
    /// Final file length.
    pub file_len: u64,
    /// Stored payload bytes per level.
    pub stored_per_level: Vec<u64>,
    /// Decoded payload bytes per level.
    pub raw_per_level: Vec<u64>,
    /// Constant (payload-free) bricks per level.
    pub constant_per_level: Vec<u64>,
    /// Seconds spent in fsync.
    pub fsync_seconds: f64,
    /// Whether the bulk chunks went through `O_DIRECT` to the end.
    pub direct_io: bool,
}

/// Memory alignment, length granularity and offset alignment `O_DIRECT` needs (the largest
/// logical block size in common use).
const DIO_ALIGN: usize = 4096;

/// A 16 MiB staging buffer whose bytes start at a 4 KiB-aligned address, as `O_DIRECT` needs.
/// Moving it (into the writer thread and back) does not move its heap bytes. Its capacity is
/// reserved once and its bytes are initialised as far as they were ever used (`buf.len()` is
/// that high-water mark, `len` the bytes of this round), so a small container never pays for
/// zeroing 16 MiB (glibc serves repeated 16 MiB requests from the heap, where a zeroed
/// allocation is a memset: a third of a tiny item's time in `batch`) and a recycled chunk is
/// not zeroed again.
struct Chunk {
    buf: Vec<u8>,
    off: usize,
    len: usize,
}

impl Chunk {
    fn new() -> Chunk {
        let mut buf: Vec<u8> = Vec::with_capacity(BULK_ALIGN as usize + DIO_ALIGN);
        let off = buf.as_ptr().align_offset(DIO_ALIGN).min(DIO_ALIGN);
        buf.resize(off, 0);
        Chunk { buf, off, len: 0 }
    }

    /// Empties the chunk (keeps its capacity, so the alignment holds).
    fn clear(&mut self) {
        self.len = 0;
    }

    fn room(&self) -> usize {
        BULK_ALIGN as usize - self.len
    }

    /// Makes the first `n` bytes of the chunk addressable (zeros where never used before).
    fn init_to(&mut self, n: usize) {
        if self.buf.len() < self.off + n {
            self.buf.resize(self.off + n, 0);
        }
    }

    fn push(&mut self, bytes: &[u8]) {
        debug_assert!(bytes.len() <= self.room());
        let at = self.off + self.len;
        if at == self.buf.len() {
            self.buf.extend_from_slice(bytes);
        } else {
            self.init_to(self.len + bytes.len());
            self.buf[at..at + bytes.len()].copy_from_slice(bytes);
        }
        self.len += bytes.len();
    }

    fn push_zeros(&mut self, n: usize) {
        debug_assert!(n <= self.room());
        self.tail_to(self.len + n).fill(0);
        self.len += n;
    }

    /// The bytes from the end of this round's bytes up to chunk length `n`, to be written.
    fn tail_to(&mut self, n: usize) -> &mut [u8] {
        self.init_to(n);
        &mut self.buf[self.off + self.len..self.off + n]
    }

    fn bytes(&self) -> &[u8] {
        &self.buf[self.off..self.off + self.len]
    }

    /// The bytes padded with zeros to a multiple of [`DIO_ALIGN`] (the file is truncated to its
    /// true length at the end, so the padding never remains).
    fn padded(&mut self) -> &[u8] {
        let p = self.len.next_multiple_of(DIO_ALIGN);
        self.tail_to(p).fill(0);
        &self.buf[self.off..self.off + p]
    }
}

/// The `O_DIRECT` open flag where the platform has one (Linux); 0 elsewhere.
#[cfg(target_os = "linux")]
const O_DIRECT: i32 = libc::O_DIRECT;
#[cfg(not(target_os = "linux"))]
const O_DIRECT: i32 = 0;

/// Sets or clears `O_DIRECT` on an open file (shared by every handle of the open file).
fn set_direct(file: &File, on: bool) -> std::io::Result<()> {
    if O_DIRECT == 0 {
        return Ok(());
    }
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    // SAFETY: fcntl with F_GETFL/F_SETFL on a descriptor this process owns; no pointers.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let want = if on {
        flags | O_DIRECT
    } else {
        flags & !O_DIRECT
    };
    // SAFETY: as above.
    if unsafe { libc::fcntl(fd, libc::F_SETFL, want) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Writes `chunk` at `at`; `direct`: the file is open with `O_DIRECT`. On the first `EINVAL` (a
/// file system that takes the flag at open but not the request) the flag is cleared and the
/// write goes on buffered; the bytes written are the same either way.
fn write_chunk(file: &File, direct: &mut bool, chunk: &mut Chunk, at: u64) -> std::io::Result<()> {
    let r = if *direct {
        file.write_all_at(chunk.padded(), at)
    } else {
        file.write_all_at(chunk.bytes(), at)
    };
    if *direct && matches!(&r, Err(e) if e.raw_os_error() == Some(libc::EINVAL)) {
        *direct = false;
        return set_direct(file, false).and_then(|_| file.write_all_at(chunk.bytes(), at));
    }
    r
}

/// Writes chunks on a thread of its own, so that the device transfer overlaps the pyramid. The
/// thread starts with the first full chunk: a container that fits one chunk is written on the
/// calling thread when it is published (no thread, no hand-off for a small volume).
enum ChunkWriter {
    /// No chunk sent yet: the file and whether `O_DIRECT` holds.
    Idle(File, bool),
    /// The writer thread.
    Running {
        tx: std::sync::mpsc::SyncSender<(Chunk, u64)>,
        recycled: std::sync::mpsc::Receiver<Chunk>,
        handle: std::thread::JoinHandle<(File, bool, std::io::Result<()>)>,
    },
    /// The last chunk, written on the calling thread, failed.
    Failed(File, bool, std::io::Error),
    /// Between states (only while switching).
    Gone,
}

impl ChunkWriter {
    /// `direct`: the file was opened with `O_DIRECT` (see [`write_chunk`]).
    fn start(file: File, direct: bool) -> ChunkWriter {
        ChunkWriter::Idle(file, direct)
    }

    /// Starts the thread if it is not running.
    fn run(&mut self) {
        if !matches!(self, ChunkWriter::Idle(..)) {
            return;
        }
        let ChunkWriter::Idle(file, mut direct) = std::mem::replace(self, ChunkWriter::Gone) else {
            return;
        };
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Chunk, u64)>(1);
        let (back_tx, recycled) = std::sync::mpsc::sync_channel::<Chunk>(4);
        let body = move || {
            for (mut chunk, at) in rx.iter() {
                if let Err(e) = write_chunk(&file, &mut direct, &mut chunk, at) {
                    return (file, direct, Err(e));
                }
                let _ = back_tx.try_send(chunk);
            }
            (file, direct, Ok(()))
        };
        let handle = std::thread::Builder::new()
            .name("vb-write".into())
            .spawn(body)
            // as `std::thread::spawn` does when the system has no thread to give
            .unwrap_or_else(|e| panic!("failed to spawn thread vb-write: {e}"));
        *self = ChunkWriter::Running {
            tx,
            recycled,
            handle,
        };
    }

    /// Queues `chunk` for offset `at`; `last`: no chunk follows, so with no thread running it is
    /// written here. False when the thread stopped on an error ([`ChunkWriter::finish`] has it).
    fn send(&mut self, mut chunk: Chunk, at: u64, last: bool) -> bool {
        if let ChunkWriter::Idle(file, direct) = self {
            if last {
                return match write_chunk(file, direct, &mut chunk, at) {
                    Ok(()) => true,
                    Err(e) => {
                        let ChunkWriter::Idle(file, direct) =
                            std::mem::replace(self, ChunkWriter::Gone)
                        else {
                            return false;
                        };
                        // Reported by `finish`, as the thread would.
                        *self = ChunkWriter::Failed(file, direct, e);
                        false
                    }
                };
            }
        }
        self.run();
        match self {
            ChunkWriter::Running { tx, .. } => tx.send((chunk, at)).is_ok(),
            _ => false,
        }
    }

    /// A chunk the thread has written, for reuse.
    fn recycled(&self) -> Option<Chunk> {
        match self {
            ChunkWriter::Running { recycled, .. } => recycled.try_recv().ok(),
            _ => None,
        }
    }

    /// Waits for every queued chunk and gives the file back, with whether `O_DIRECT` held.
    fn finish(self) -> (File, bool, std::io::Result<()>) {
        match self {
            ChunkWriter::Idle(file, direct) => (file, direct, Ok(())),
            ChunkWriter::Failed(file, direct, e) => (file, direct, Err(e)),
            ChunkWriter::Running { tx, handle, .. } => {
                drop(tx);
                match handle.join() {
                    Ok(r) => r,
                    Err(_) => panic!("chunk writer thread panicked"),
                }
            }
            ChunkWriter::Gone => unreachable!("the chunk writer is never left between states"),
        }
    }
}

/// Where the container's bytes go: 16 MiB chunks in order from offset 0, then the superblock
/// into the first block.
enum Sink {
    /// A registered temporary file beside the target, written by a [`ChunkWriter`] thread and
    /// renamed over the target at the end.
    Local {
        file: Option<File>,
        chunks: Option<ChunkWriter>,
        tmp: PathBuf,
    },
    /// A multipart upload ([`tempfiles::StagedObject`]): each chunk goes up as it fills (parts
    /// of 16 MiB, or multiples of it past 1,000 parts); the first part, holding the superblock's
    /// block, stays in memory and goes up last, patched, before the completion.
    Object(Option<tempfiles::StagedObject>),
}

/// Streams a container to disk or to object storage. Dropping it without
/// [`ContainerWriter::finish`] removes the temporary file (aborts the upload), so a failed
/// conversion leaves nothing under the output name.
pub struct ContainerWriter {
    sink: Sink,
    target: PathBuf,
    opts: WriterOptions,
    chunk: Chunk,
    /// Empty chunks kept for the next rows.
    spare: Vec<Chunk>,
    chunk_start: u64,
    pos: u64,
    /// The plan every brick follows (set by [`BrickSink::begin`]).
    plan: Option<Plan>,
    entries: Vec<Option<BrickEntry>>,
    header: Header,
    /// Metadata fields ahead of the builder's counts and histograms.
    fields: serde_json::Map<String, serde_json::Value>,
    stats: WriteStats,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ContainerError + '_ {
    move |e| ContainerError::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

/// A publishing error of the object-storage sink as a container error.
fn remote_error(e: tempfiles::PublishError) -> ContainerError {
    match e {
        tempfiles::PublishError::Exists(p) => ContainerError::Exists(p),
        e => ContainerError::Remote(e),
    }
}

fn finished(target: &Path) -> ContainerError {
    ContainerError::Io {
        path: target.to_path_buf(),
        source: std::io::Error::other("the upload was already completed or aborted"),
    }
}

/// Maps a [`volbrick_output`] error about `target` to a container error.
fn publish_error(target: &Path, e: std::io::Error) -> ContainerError {
    if e.kind() == std::io::ErrorKind::AlreadyExists {
        ContainerError::Exists(target.to_path_buf())
    } else {
        ContainerError::Io {
            path: target.to_path_buf(),
            source: e,
        }
    }
}

impl ContainerWriter {
    /// Creates the temporary file beside `target` for a volume with `header`. Fails if `target`
    /// exists and `force` is off. `fields` open the metadata block (provenance and the like);
    /// the builder's counts and histograms follow them.
    pub fn create(
        target: &Path,
        header: &Header,
        fields: serde_json::Map<String, serde_json::Value>,
        opts: WriterOptions,
    ) -> Result<ContainerWriter, ContainerError> {
        if tempfiles::is_remote(target) {
            let object = tempfiles::StagedObject::create(
                target,
                tempfiles::ObjectOptions {
                    force: opts.force,
                    size_hint: None,
                    hold_first_part: true,
                    // the default: 2 parts up while the next chunk fills (1 saved no peak
                    // memory in the convert bench, docs/performance.md)
                    parts_in_flight: 0,
                },
            )
            .map_err(remote_error)?;
            return Ok(Self::new(
                Sink::Object(Some(object)),
                target,
                header,
                fields,
                opts,
            ));
        }
        tempfiles::check_target(target, opts.force).map_err(|e| publish_error(target, e))?;
        tempfiles::remove_stale(target);
        let tmp = tempfiles::beside(target, "tmp-vbk");
        let open = |direct: bool| tempfiles::create(&tmp, if direct { O_DIRECT } else { 0 });
        // A file system without O_DIRECT refuses it at open with EINVAL: go on buffered.
        let want = opts.direct_io && O_DIRECT != 0;
        let (file, direct) = match open(want) {
            Err(e) if want && e.raw_os_error() == Some(libc::EINVAL) => (open(false), false),
            r => (r, want),
        };
        let file = file.map_err(|e| ContainerError::Io {
            path: target.to_path_buf(),
            source: std::io::Error::new(e.kind(), format!("cannot create the output: {e}")),
        })?;
        let chunks = Some(ChunkWriter::start(
            file.try_clone().map_err(io(target))?,
            direct,
        ));
        let sink = Sink::Local {
            file: Some(file),
            chunks,
            tmp,
        };
        Ok(Self::new(sink, target, header, fields, opts))
    }

    fn new(
        sink: Sink,
        target: &Path,
        header: &Header,
        fields: serde_json::Map<String, serde_json::Value>,
        opts: WriterOptions,
    ) -> ContainerWriter {
        let mut w = ContainerWriter {
            sink,
            target: target.to_path_buf(),
            opts,
            chunk: Chunk::new(),
            spare: Vec::new(),
            chunk_start: 0,
            pos: 0,
            plan: None,
            entries: Vec::new(),
            header: header.clone(),
            fields,
            stats: WriteStats::default(),
        };
        w.chunk.push_zeros(format::SUPERBLOCK_RESERVED as usize);
        w.pos = format::SUPERBLOCK_RESERVED;
        w
    }

    /// Appends bytes at the logical end, flushing full 16 MiB chunks at aligned offsets.
    fn append(&mut self, mut bytes: &[u8]) -> Result<(), ContainerError> {
        while !bytes.is_empty() {
            let n = self.chunk.room().min(bytes.len());
            self.chunk.push(&bytes[..n]);
            bytes = &bytes[n..];
            self.pos += n as u64;
            if self.chunk.room() == 0 {
                self.flush_chunk()?;
            }
        }
        Ok(())
    }

    /// Appends `n` zero bytes (alignment padding).
    fn append_zeros(&mut self, mut n: usize) -> Result<(), ContainerError> {
        while n > 0 {
            let k = self.chunk.room().min(n);
            self.chunk.push_zeros(k);
            n -= k;
            self.pos += k as u64;
            if self.chunk.room() == 0 {
                self.flush_chunk()?;
            }
        }
        Ok(())
    }

    /// An empty chunk: a spare one, one the writer thread gave back, or a new one.
    fn fresh_chunk(&mut self) -> Chunk {
        let mut c = self
            .spare
            .pop()
            .or_else(|| match &self.sink {
                Sink::Local {
                    chunks: Some(w), ..
                } => w.recycled(),
                _ => None,
            })
            .unwrap_or_else(Chunk::new);
        c.clear();
        c
    }

    /// Hands `full` (the chunk at `chunk_start`) to the writer thread, or uploads it as the next
    /// part of the object.
    fn send_chunk(&mut self, full: Chunk, last: bool) -> Result<(), ContainerError> {
        let len = full.len as u64;
        match &mut self.sink {
            Sink::Object(o) => {
                // the chunk's buffer goes up as the part itself (no copy); the next chunk is new
                let o = o.as_mut().ok_or_else(|| finished(&self.target))?;
                let Chunk { buf, off, len } = full;
                o.write_owned(buf, off..off + len)
                    .map_err(io(&self.target))?;
            }
            Sink::Local { chunks, .. } => {
                let w = chunks.as_mut().expect("chunk writer runs until finish");
                if !w.send(full, self.chunk_start, last) {
                    // The thread stopped on an error: collect it.
                    let (_, _, r) = chunks.take().expect("chunk writer").finish();
                    r.map_err(io(&self.target))?;
                    return Err(ContainerError::Io {
                        path: self.target.clone(),
                        source: std::io::Error::other("chunk writer stopped"),
                    });
                }
            }
        }
        self.stats.bulk_requests += 1;
        self.stats.bulk_bytes += len;
        self.chunk_start += len;
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<(), ContainerError> {
        if self.chunk.len == 0 {
            return Ok(());
        }
        let next = self.fresh_chunk();
        let full = std::mem::replace(&mut self.chunk, next);
        self.send_chunk(full, false)
    }

    /// Sends the last, partial chunk (nothing is appended after it).
    fn flush_last(&mut self) -> Result<(), ContainerError> {
        if self.chunk.len == 0 {
            return Ok(());
        }
        let full = std::mem::replace(
            &mut self.chunk,
            Chunk {
                buf: Vec::new(),
                off: 0,
                len: 0,
            },
        );
        self.send_chunk(full, true)
    }

    fn pad_to(&mut self, align: u64) -> Result<(), ContainerError> {
        let pad = self.pos.next_multiple_of(align) - self.pos;
        self.append_zeros(pad as usize)?;
        Ok(())
    }

    /// Scalar size to byte-shuffle by before zstd; 1 (no shuffle) when off or for 8-bit data.
    fn shuffle_size(&self) -> usize {
        if self.opts.shuffle {
            self.header.voxel_type.size()
        } else {
            1
        }
    }

    fn plan(&self) -> Result<&Plan, ContainerError> {
        self.plan
            .as_ref()
            .ok_or_else(|| ContainerError::Request("bricks before the plan".into()))
    }

    fn entry_slot(&self, level: u32, grid: [u32; 3]) -> Result<usize, ContainerError> {
        let plan = self.plan()?;
        let l = level as usize;
        plan.brick_index(l, grid)
            .map(|i| i as usize)
            .ok_or_else(|| match plan.levels().get(l) {
                None => ContainerError::Request(format!("level {l} is not planned")),
                Some(lv) => ContainerError::Request(format!(
                    "brick {grid:?} outside level {l}'s grid {:?}",
                    lv.brick_grid
                )),
            })
    }

    /// What the writer did so far (complete once the builder has called
    /// [`BrickSink::finish`]).
    pub fn stats(&self) -> &WriteStats {
        &self.stats
    }

    /// Writes header, index and metadata, the superblock last, then fsyncs and renames.
    fn publish(&mut self, summary: &Summary) -> Result<(), ContainerError> {
        if let Some(i) = self.entries.iter().position(|e| e.is_none()) {
            return Err(ContainerError::Request(format!(
                "brick index slot {i} was never written"
            )));
        }
        let plan = self.plan()?.clone();
        // Header block.
        self.pad_to(format::PAYLOAD_ALIGN)?;
        let entries: Vec<BrickEntry> = self.entries.iter().flatten().cloned().collect();
        let fields = std::mem::take(&mut self.fields);
        let shuffle = self.shuffle_size() > 1;
        let header = finished_header(
            &self.header,
            plan,
            self.opts.codec,
            shuffle,
            summary,
            &entries,
            fields,
        )?;
        let hb = encode_header(&header);
        let header_off = self.pos;
        self.append(&hb)?;
        // Brick index.
        let ib = encode_index(&entries);
        self.pad_to(8)?;
        let index_off = self.pos;
        self.append(&ib)?;
        // Metadata.
        let mb = serde_json::to_vec(&header.metadata)
            .map_err(|e| ContainerError::Request(e.to_string()))?;
        let meta_off = self.pos;
        self.append(&mb)?;
        let file_len = self.pos;
        self.flush_last()?;
        let sb = Superblock {
            major: header.format_major,
            minor: format::VERSION_MINOR,
            header: (header_off, hb.len() as u64),
            index: (index_off, ib.len() as u64),
            meta: (meta_off, mb.len() as u64),
            file_len,
            sums: [
                format::checksum(&hb),
                format::checksum(&ib),
                format::checksum(&mb),
            ],
        };
        let sbytes = sb.encode();
        self.stats.small_writes += 1;
        self.stats.small_bytes += sbytes.len() as u64;
        self.stats.file_len = file_len;
        let t = std::time::Instant::now();
        match &mut self.sink {
            Sink::Object(o) => {
                let mut o = o.take().ok_or_else(|| finished(&self.target))?;
                o.patch_first(0, &sbytes).map_err(remote_error)?;
                o.commit().map_err(remote_error)?;
            }
            Sink::Local { file, chunks, tmp } => {
                let (_, direct, r) = chunks.take().expect("chunk writer").finish();
                r.map_err(io(&self.target))?;
                self.stats.direct_io = direct;
                let f = file.as_ref().expect("file open until finish");
                if direct {
                    // The superblock is one small buffered write into block 0.
                    set_direct(f, false).map_err(io(&self.target))?;
                }
                f.write_all_at(&sbytes, 0).map_err(io(&self.target))?;
                f.set_len(file_len).map_err(io(&self.target))?;
                if self.opts.fsync {
                    f.sync_all().map_err(io(&self.target))?;
                }
                drop(file.take());
                let published =
                    tempfiles::publish(tmp, &self.target, self.opts.force, self.opts.fsync);
                if let Err(e) = published {
                    tempfiles::discard(tmp);
                    return Err(publish_error(&self.target, e));
                }
            }
        }
        self.stats.fsync_seconds = t.elapsed().as_secs_f64();
        Ok(())
    }
}

/// Encodes one brick for the index: constant bricks keep only their voxel, others are tried
/// with `codec` (byte-shuffled by `shuffle_size` first) and kept raw unless that shrinks them.
/// Returns the brick (its data emptied when not stored raw), its entry and the compressed payload.
pub(crate) fn encode_brick(
    codec: Codec,
    voxel_bytes: usize,
    shuffle_size: usize,
    b: Brick,
) -> (Brick, BrickEntry, Option<Vec<u8>>) {
    let raw_len = b.data.len() as u64;
    let mut e = BrickEntry {
        offset: 0,
        stored_len: 0,
        raw_len,
        checksum: 0,
        codec: format::CODEC_NONE,
        flags: format::brick_flags(b.flags),
        min: b.min,
        max: b.max,
        constant: [0; 32],
    };
    if b.flags.constant {
        let vb = voxel_bytes;
        e.constant[..vb].copy_from_slice(&b.data[..vb]);
        e.codec = format::CODEC_CONSTANT;
        e.checksum = format::checksum(&e.constant);
        return (
            Brick {
                data: Vec::new(),
                ..b
            },
            e,
            None,
        );
    }
    let compressed = match codec {
        Codec::None => None,
        Codec::Zstd(level) => {
            compress_zstd(&b.data, level, shuffle_size).filter(|c| c.len() < b.data.len())
        }
    };
    match compressed {
        Some(c) => {
            e.codec = if shuffle_size > 1 {
                format::CODEC_ZSTD_SHUFFLE
            } else {
                format::CODEC_ZSTD
            };
            e.stored_len = c.len() as u64;
            e.checksum = format::checksum(&c);
            (
                Brick {
                    data: Vec::new(),
                    ..b
                },
                e,
                Some(c),
            )
        }
        None => {
            e.stored_len = raw_len;
            e.checksum = format::checksum(&b.data);
            (b, e, None)
        }
    }
}

/// A worker thread's zstd context (with the level it was made for) and shuffle buffer.
type ZstdSlot = (Option<(i32, zstd::bulk::Compressor<'static>)>, Vec<u8>);

thread_local! {
    /// One zstd compression context and one shuffle buffer per worker thread, reused across
    /// bricks.
    static ZSTD: std::cell::RefCell<ZstdSlot> = const { std::cell::RefCell::new((None, Vec::new())) };
}

/// Compresses one brick as a single zstd frame, byte-shuffled first when `shuffle_size > 1`
/// (the output does not depend on context reuse).
fn compress_zstd(data: &[u8], level: i32, shuffle_size: usize) -> Option<Vec<u8>> {
    ZSTD.with(|cell| {
        let (slot, buf) = &mut *cell.borrow_mut();
        if slot.as_ref().map(|(l, _)| *l) != Some(level) {
            *slot = Some((level, zstd::bulk::Compressor::new(level).ok()?));
        }
        let input = if shuffle_size > 1 {
            format::shuffle(data, shuffle_size, buf);
            &buf[..]
        } else {
            data
        };
        slot.as_mut()?.1.compress(input).ok()
    })
}

/// A brick's destination in the chunks: consecutive byte pieces, checksummed as they fill (in
/// spans of [`PieceWriter::SPAN`] bytes just written, still in the first-level cache).
struct PieceWriter<'a> {
    pieces: Vec<&'a mut [u8]>,
    idx: usize,
    at: usize,
    /// Bytes of the current piece already checksummed.
    hashed: usize,
    sum: format::Checksummer,
}

impl PieceWriter<'_> {
    const SPAN: usize = 16 << 10;

    fn new(pieces: Vec<&mut [u8]>) -> PieceWriter<'_> {
        PieceWriter {
            pieces,
            idx: 0,
            at: 0,
            hashed: 0,
            sum: format::Checksummer::new(),
        }
    }

    /// The checksum of every byte written (all of them, once the brick is complete).
    fn finish(mut self) -> u64 {
        if let Some(p) = self.pieces.get(self.idx) {
            self.sum.update(&p[self.hashed..self.at]);
        }
        debug_assert_eq!(self.idx, self.pieces.len());
        self.sum.finish()
    }
}

impl BrickBytes for PieceWriter<'_> {
    #[inline]
    fn put(&mut self, bytes: &[u8]) {
        let mut b = bytes;
        while !b.is_empty() {
            let p = &mut self.pieces[self.idx];
            let k = (p.len() - self.at).min(b.len());
            p[self.at..self.at + k].copy_from_slice(&b[..k]);
            self.at += k;
            b = &b[k..];
            if self.at == p.len() {
                self.sum.update(&p[self.hashed..]);
                self.idx += 1;
                self.at = 0;
                self.hashed = 0;
            } else if self.at - self.hashed >= Self::SPAN {
                self.sum.update(&p[self.hashed..self.at]);
                self.hashed = self.at;
            }
        }
    }
}

/// The first `n` bytes of `regions` as pieces (the regions are consecutive in the file).
fn take_pieces<'a>(
    regions: &mut std::collections::VecDeque<&'a mut [u8]>,
    mut n: usize,
) -> Vec<&'a mut [u8]> {
    let mut out = Vec::new();
    while n > 0 {
        let r = regions.pop_front().expect("the chunks cover the row");
        if r.len() > n {
            let (a, b) = r.split_at_mut(n);
            out.push(a);
            regions.push_front(b);
            n = 0;
        } else {
            n -= r.len();
            out.push(r);
        }
    }
    out
}

/// Chunk index and position inside it of file offset `at`; `open[0]` starts at `base`.
fn locate(base: u64, at: u64) -> (usize, usize) {
    let rel = at - base;
    ((rel / BULK_ALIGN) as usize, (rel % BULK_ALIGN) as usize)
}

/// Copies `out.len()` bytes at file offset `at` out of the open chunks.
fn read_at(open: &[Chunk], base: u64, at: u64, out: &mut [u8]) {
    let mut done = 0;
    while done < out.len() {
        let (j, o) = locate(base, at + done as u64);
        let c = &open[j];
        let k = (BULK_ALIGN as usize - o).min(out.len() - done);
        out[done..done + k].copy_from_slice(&c.buf[c.off + o..c.off + o + k]);
        done += k;
    }
}

/// Zeros `n` bytes at file offset `at` of the open chunks.
fn zero_at(open: &mut [Chunk], base: u64, at: u64, n: u64) {
    let mut done = 0;
    while done < n {
        let (j, o) = locate(base, at + done);
        let c = &mut open[j];
        let k = (BULK_ALIGN - o as u64).min(n - done) as usize;
        c.buf[c.off + o..c.off + o + k].fill(0);
        done += k as u64;
    }
}

/// Moves `n` bytes of the open chunks from file offset `from` down to `to` (`to < from`).
fn move_down(open: &mut [Chunk], base: u64, from: u64, to: u64, n: u64) {
    let mut done = 0;
    while done < n {
        let (js, os) = locate(base, from + done);
        let (jd, od) = locate(base, to + done);
        let k = (BULK_ALIGN as usize - os)
            .min(BULK_ALIGN as usize - od)
            .min((n - done) as usize);
        if js == jd {
            let c = &mut open[js];
            c.buf.copy_within(c.off + os..c.off + os + k, c.off + od);
        } else {
            let (lo, hi) = open.split_at_mut(js);
            let (d, src) = (&mut lo[jd], &hi[0]);
            d.buf[d.off + od..d.off + od + k]
                .copy_from_slice(&src.buf[src.off + os..src.off + os + k]);
        }
        done += k as u64;
    }
}

/// A stored payload of a brick cut for zstd.
enum Payload {
    Constant([u8; 32]),
    Zstd(Vec<u8>, u64),
    Raw(Vec<u8>, u64),
}

thread_local! {
    /// Each worker thread's buffer to cut a brick into before compressing it.
    static CUT: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl ContainerWriter {
    /// The entry of brick `info` of `raw_len` bytes, before its payload is placed.
    fn entry(info: &BrickInfo, raw_len: u64) -> BrickEntry {
        BrickEntry {
            offset: 0,
            stored_len: 0,
            raw_len,
            checksum: 0,
            codec: format::CODEC_NONE,
            flags: format::brick_flags(info.flags),
            min: info.min,
            max: info.max,
            constant: [0; 32],
        }
    }

    /// `--codec none`: each brick is cut straight into its place in the 16 MiB chunks (its
    /// checksum computed as the pieces arrive); constant bricks, known only once cut, are then
    /// squeezed out by moving the bricks after them down.
    fn put_row_raw(&mut self, row: &RowCut<'_>, slots: &[usize]) -> Result<(), ContainerError> {
        // In batches that fit in the open chunk and the next one (at least one brick each), so
        // that a wide row does not hold more chunks.
        let mut i0 = 0;
        while i0 < row.len() {
            let limit = self.chunk_start + 2 * BULK_ALIGN;
            let (mut p, mut i1) = (self.pos, i0);
            while i1 < row.len() {
                let e = p.next_multiple_of(format::PAYLOAD_ALIGN) + row.byte_len(i1) as u64;
                if i1 > i0 && e > limit {
                    break;
                }
                p = e;
                i1 += 1;
            }
            self.place_raw(row, i0..i1, slots)?;
            i0 = i1;
        }
        Ok(())
    }

    /// Cuts bricks `batch` of `row` into their places after the last byte written.
    fn place_raw(
        &mut self,
        row: &RowCut<'_>,
        batch: std::ops::Range<usize>,
        slots: &[usize],
    ) -> Result<(), ContainerError> {
        let i0 = batch.start;
        let n = batch.len();
        let start = self.pos;
        let base = self.chunk_start;
        debug_assert_eq!(base + self.chunk.len as u64, start);
        // Where each brick goes if none is constant.
        let mut offs = Vec::with_capacity(n);
        let mut p = start;
        for i in batch {
            let o = p.next_multiple_of(format::PAYLOAD_ALIGN);
            offs.push(o);
            p = o + row.byte_len(i) as u64;
        }
        let end = p;
        let nchunks = (end - base).div_ceil(BULK_ALIGN).max(1) as usize;
        let placeholder = Chunk {
            buf: Vec::new(),
            off: 0,
            len: 0,
        };
        let mut open = vec![std::mem::replace(&mut self.chunk, placeholder)];
        for _ in 1..nchunks {
            open.push(self.fresh_chunk());
        }
        let cut: Vec<(BrickInfo, u64)> = {
            let mut regions: std::collections::VecDeque<&mut [u8]> = open
                .iter_mut()
                .enumerate()
                .map(|(j, c)| {
                    let cs = base + j as u64 * BULK_ALIGN;
                    c.tail_to((end - cs).min(BULK_ALIGN) as usize)
                })
                .collect();
            let mut targets = Vec::with_capacity(n);
            let mut at = start;
            for (k, &o) in offs.iter().enumerate() {
                for z in take_pieces(&mut regions, (o - at) as usize) {
                    z.fill(0);
                }
                targets.push(take_pieces(&mut regions, row.byte_len(i0 + k)));
                at = o + row.byte_len(i0 + k) as u64;
            }
            targets
                .into_par_iter()
                .enumerate()
                .map(|(k, pieces)| {
                    let mut dst = PieceWriter::new(pieces);
                    let info = row.cut_into(i0 + k, &mut dst);
                    (info, dst.finish())
                })
                .collect()
        };
        let vb = self.header.voxel_bytes() as usize;
        let l = row.level() as usize;
        let mut q = start;
        for (k, (info, sum)) in cut.iter().enumerate() {
            let i = i0 + k;
            let len = row.byte_len(i) as u64;
            let mut e = Self::entry(info, len);
            self.stats.raw_per_level[l] += len;
            if info.flags.constant {
                read_at(&open, base, offs[k], &mut e.constant[..vb]);
                e.codec = format::CODEC_CONSTANT;
                e.checksum = format::checksum(&e.constant);
                self.stats.constant_per_level[l] += 1;
            } else {
                let t = q.next_multiple_of(format::PAYLOAD_ALIGN);
                if t != offs[k] {
                    // A constant brick before this one left a gap: close it.
                    zero_at(&mut open, base, q, t - q);
                    move_down(&mut open, base, offs[k], t, len);
                }
                e.offset = t;
                e.stored_len = len;
                e.checksum = *sum;
                q = t + len;
                self.stats.stored_per_level[l] += len;
            }
            self.entries[slots[i]] = Some(e);
        }
        self.pos = q;
        let mut open = open.into_iter().enumerate();
        let mut current = None;
        for (j, mut c) in open.by_ref() {
            let cs = base + j as u64 * BULK_ALIGN;
            c.len = q.saturating_sub(cs).min(BULK_ALIGN) as usize;
            if c.len == BULK_ALIGN as usize {
                self.send_chunk(c, false)?;
            } else {
                current = Some(c);
                break;
            }
        }
        self.spare.extend(open.map(|(_, c)| c));
        self.chunk = match current {
            Some(c) => c,
            None => self.fresh_chunk(),
        };
        Ok(())
    }

    /// zstd: each brick is cut into its worker's buffer, compressed there (byte-shuffled
    /// first), and the compressed payloads are placed in grid order.
    fn put_row_zstd(
        &mut self,
        row: &RowCut<'_>,
        slots: &[usize],
        level: i32,
    ) -> Result<(), ContainerError> {
        let vb = self.header.voxel_bytes() as usize;
        let ss = self.shuffle_size();
        let encoded: Vec<(BrickInfo, Payload)> = (0..row.len())
            .into_par_iter()
            .map(|i| {
                CUT.with(|cell| {
                    let mut buf = cell.borrow_mut();
                    buf.clear();
                    buf.reserve(row.byte_len(i));
                    let info = row.cut_into(i, &mut *buf);
                    let payload = if info.flags.constant {
                        let mut v = [0u8; 32];
                        v[..vb].copy_from_slice(&buf[..vb]);
                        Payload::Constant(v)
                    } else {
                        match compress_zstd(&buf, level, ss).filter(|c| c.len() < buf.len()) {
                            Some(c) => {
                                let sum = format::checksum(&c);
                                Payload::Zstd(c, sum)
                            }
                            None => Payload::Raw(buf.clone(), format::checksum(&buf)),
                        }
                    };
                    (info, payload)
                })
            })
            .collect();
        let l = row.level() as usize;
        for (i, (info, payload)) in encoded.into_iter().enumerate() {
            let len = row.byte_len(i) as u64;
            let mut e = Self::entry(&info, len);
            self.stats.raw_per_level[l] += len;
            let bytes = match payload {
                Payload::Constant(v) => {
                    e.constant = v;
                    e.codec = format::CODEC_CONSTANT;
                    e.checksum = format::checksum(&e.constant);
                    self.stats.constant_per_level[l] += 1;
                    self.entries[slots[i]] = Some(e);
                    continue;
                }
                Payload::Zstd(c, sum) => {
                    e.codec = if ss > 1 {
                        format::CODEC_ZSTD_SHUFFLE
                    } else {
                        format::CODEC_ZSTD
                    };
                    e.checksum = sum;
                    c
                }
                Payload::Raw(r, sum) => {
                    e.checksum = sum;
                    r
                }
            };
            self.pad_to(format::PAYLOAD_ALIGN)?;
            e.offset = self.pos;
            e.stored_len = bytes.len() as u64;
            self.append(&bytes)?;
            self.stats.stored_per_level[l] += e.stored_len;
            self.entries[slots[i]] = Some(e);
        }
        Ok(())
    }
}

impl BrickSink for ContainerWriter {
    type Error = ContainerError;

    fn begin(&mut self, plan: &Plan) -> Result<(), ContainerError> {
        if self.plan.is_some() {
            return Err(ContainerError::Request("the plan was given twice".into()));
        }
        let n = plan.levels().len();
        self.entries = vec![None; plan.brick_count() as usize];
        self.stats.stored_per_level = vec![0; n];
        self.stats.raw_per_level = vec![0; n];
        self.stats.constant_per_level = vec![0; n];
        self.plan = Some(plan.clone());
        Ok(())
    }

    fn finish(&mut self, summary: &Summary) -> Result<(), ContainerError> {
        self.publish(summary)
    }

    fn put_row(&mut self, row: &RowCut<'_>) -> Result<(), ContainerError> {
        let mut slots = Vec::with_capacity(row.len());
        for i in 0..row.len() {
            let slot = self.entry_slot(row.level(), row.grid(i))?;
            if self.entries[slot].is_some() {
                return Err(ContainerError::Request(format!(
                    "brick level {} grid {:?} written twice",
                    row.level(),
                    row.grid(i)
                )));
            }
            slots.push(slot);
        }
        match self.opts.codec {
            Codec::None => self.put_row_raw(row, &slots),
            Codec::Zstd(level) => self.put_row_zstd(row, &slots, level),
        }
    }

    fn put_bricks(&mut self, bricks: Vec<Brick>) -> Result<(), ContainerError> {
        let encoded: Vec<(Brick, BrickEntry, Option<Vec<u8>>)> = {
            let (codec, vb) = (self.opts.codec, self.header.voxel_bytes() as usize);
            let ss = self.shuffle_size();
            bricks
                .into_par_iter()
                .map(|b| encode_brick(codec, vb, ss, b))
                .collect()
        };
        for (b, mut e, comp) in encoded {
            let slot = self.entry_slot(b.level, b.grid)?;
            if self.entries[slot].is_some() {
                return Err(ContainerError::Request(format!(
                    "brick level {} grid {:?} written twice",
                    b.level, b.grid
                )));
            }
            let l = b.level as usize;
            self.stats.raw_per_level[l] += e.raw_len;
            if e.codec == format::CODEC_CONSTANT {
                self.stats.constant_per_level[l] += 1;
            } else {
                self.pad_to(format::PAYLOAD_ALIGN)?;
                e.offset = self.pos;
                let payload = comp.as_deref().unwrap_or(&b.data);
                self.append(payload)?;
                self.stats.stored_per_level[l] += e.stored_len;
            }
            self.entries[slot] = Some(e);
        }
        Ok(())
    }
}

impl Drop for ContainerWriter {
    fn drop(&mut self) {
        match &mut self.sink {
            Sink::Local { file, chunks, tmp } => {
                if let Some(w) = chunks.take() {
                    let _ = w.finish();
                }
                if file.take().is_some() {
                    let _ = std::fs::remove_file(&*tmp);
                    tempfiles::unregister(tmp);
                }
            }
            // an unfinished upload is aborted: no object appears
            Sink::Object(o) => {
                if let Some(o) = o.take() {
                    let _ = o.abort();
                }
            }
        }
    }
}
