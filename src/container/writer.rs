//! The container writer: a [`BrickSink`] that encodes bricks in parallel and writes them through
//! 16 MiB aligned requests into a temporary file that is renamed over the target at the end.
use super::format::{self, PutLe, Superblock};
use super::{BrickEntry, Codec, ContainerError};
use crate::pyramid::plan::LevelPlan;
use crate::pyramid::{brick_grid, Brick, BrickSink, BuildOptions, BuildSummary, FLAG_CONSTANT};
use rayon::prelude::*;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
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
}

/// Writes chunks on a thread of its own, so that the kernel's copy overlaps the pyramid.
struct ChunkWriter {
    tx: std::sync::mpsc::SyncSender<(Vec<u8>, u64)>,
    recycled: std::sync::mpsc::Receiver<Vec<u8>>,
    handle: std::thread::JoinHandle<(File, std::io::Result<()>)>,
}

impl ChunkWriter {
    fn start(file: File) -> ChunkWriter {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<u8>, u64)>(1);
        let (back_tx, recycled) = std::sync::mpsc::sync_channel::<Vec<u8>>(2);
        let handle = std::thread::spawn(move || {
            for (chunk, at) in rx.iter() {
                if let Err(e) = file.write_all_at(&chunk, at) {
                    return (file, Err(e));
                }
                let _ = back_tx.try_send(chunk);
            }
            (file, Ok(()))
        });
        ChunkWriter {
            tx,
            recycled,
            handle,
        }
    }

    /// Waits for every queued chunk and gives the file back.
    fn finish(self) -> (File, std::io::Result<()>) {
        drop(self.tx);
        match self.handle.join() {
            Ok(r) => r,
            Err(_) => panic!("chunk writer thread panicked"),
        }
    }
}

/// Streams a container to disk. Dropping it without [`ContainerWriter::finish`] removes the
/// temporary file, so a failed conversion leaves nothing under the output name.
pub struct ContainerWriter {
    file: Option<File>,
    chunks: Option<ChunkWriter>,
    tmp: PathBuf,
    target: PathBuf,
    opts: WriterOptions,
    chunk: Vec<u8>,
    chunk_start: u64,
    pos: u64,
    levels: Vec<LevelPlan>,
    grids: Vec<[u32; 3]>,
    first_entry: Vec<u64>,
    entries: Vec<Option<BrickEntry>>,
    header: Header,
    build: BuildOptions,
    stats: WriteStats,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ContainerError + '_ {
    move |e| ContainerError::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

impl ContainerWriter {
    /// Creates the temporary file beside `target`. Fails if `target` exists and `force` is off.
    pub fn create(
        target: &Path,
        header: &Header,
        levels: &[LevelPlan],
        build: &BuildOptions,
        opts: WriterOptions,
    ) -> Result<ContainerWriter, ContainerError> {
        if target.exists() && !opts.force {
            return Err(ContainerError::Exists(target.to_path_buf()));
        }
        let dir = target
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = dir.join(format!(".{name}.{}.tmp-vbk", std::process::id()));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .map_err(|e| ContainerError::Io {
                path: target.to_path_buf(),
                source: std::io::Error::new(e.kind(), format!("cannot create the output: {e}")),
            })?;
        crate::tempfiles::register(&tmp);
        let grids: Vec<[u32; 3]> = levels
            .iter()
            .map(|l| brick_grid(l.dims, build.brick_size))
            .collect();
        let mut first_entry = Vec::with_capacity(levels.len());
        let mut total = 0u64;
        for g in &grids {
            first_entry.push(total);
            total += g.iter().map(|&v| v as u64).product::<u64>();
        }
        let n = levels.len();
        let chunks = Some(ChunkWriter::start(file.try_clone().map_err(io(&tmp))?));
        Ok(ContainerWriter {
            file: Some(file),
            chunks,
            tmp,
            target: target.to_path_buf(),
            opts,
            chunk: Vec::with_capacity(BULK_ALIGN as usize),
            chunk_start: 0,
            pos: 0,
            levels: levels.to_vec(),
            grids,
            first_entry,
            entries: vec![None; total as usize],
            header: header.clone(),
            build: *build,
            stats: WriteStats {
                stored_per_level: vec![0; n],
                raw_per_level: vec![0; n],
                constant_per_level: vec![0; n],
                ..Default::default()
            },
        }
        .with_reserved_superblock())
    }

    fn with_reserved_superblock(mut self) -> Self {
        self.chunk.resize(format::SUPERBLOCK_RESERVED as usize, 0);
        self.pos = format::SUPERBLOCK_RESERVED;
        self
    }

    fn file(&self) -> &File {
        self.file.as_ref().expect("file open until finish")
    }

    /// Appends bytes at the logical end, flushing full 16 MiB chunks at aligned offsets.
    fn append(&mut self, mut bytes: &[u8]) -> Result<(), ContainerError> {
        while !bytes.is_empty() {
            let room = BULK_ALIGN as usize - self.chunk.len();
            let n = room.min(bytes.len());
            self.chunk.extend_from_slice(&bytes[..n]);
            bytes = &bytes[n..];
            self.pos += n as u64;
            if self.chunk.len() == BULK_ALIGN as usize {
                self.flush_chunk()?;
            }
        }
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<(), ContainerError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let w = self
            .chunks
            .as_ref()
            .expect("chunk writer runs until finish");
        let mut next = w
            .recycled
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BULK_ALIGN as usize));
        next.clear();
        let full = std::mem::replace(&mut self.chunk, next);
        let len = full.len() as u64;
        if w.tx.send((full, self.chunk_start)).is_err() {
            // The thread stopped on an error: collect it.
            let (_, r) = self.chunks.take().expect("chunk writer").finish();
            r.map_err(io(&self.tmp))?;
            return Err(ContainerError::Io {
                path: self.tmp.clone(),
                source: std::io::Error::other("chunk writer stopped"),
            });
        }
        self.stats.bulk_requests += 1;
        self.stats.bulk_bytes += len;
        self.chunk_start += len;
        Ok(())
    }

    fn pad_to(&mut self, align: u64) -> Result<(), ContainerError> {
        let pad = self.pos.next_multiple_of(align) - self.pos;
        if pad > 0 {
            self.append(&vec![0u8; pad as usize])?;
        }
        Ok(())
    }

    fn encode(codec: Codec, voxel_bytes: usize, b: Brick) -> (Brick, BrickEntry, Option<Vec<u8>>) {
        let raw_len = b.data.len() as u64;
        let mut e = BrickEntry {
            offset: 0,
            stored_len: 0,
            raw_len,
            checksum: 0,
            codec: format::CODEC_NONE,
            flags: b.flags as u32,
            min: b.min,
            max: b.max,
            constant: [0; 32],
        };
        if b.flags & FLAG_CONSTANT != 0 {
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
            Codec::Zstd(level) => compress_zstd(&b.data, level).filter(|c| c.len() < b.data.len()),
        };
        match compressed {
            Some(c) => {
                e.codec = format::CODEC_ZSTD;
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

    fn entry_slot(&self, level: u32, grid: [u32; 3]) -> Result<usize, ContainerError> {
        let l = level as usize;
        let g = self
            .grids
            .get(l)
            .ok_or_else(|| ContainerError::Request(format!("level {l} is not planned")))?;
        if grid.iter().zip(g).any(|(a, b)| a >= b) {
            return Err(ContainerError::Request(format!(
                "brick {grid:?} outside level {l}'s grid {g:?}"
            )));
        }
        let idx = ((grid[2] as u64 * g[1] as u64 + grid[1] as u64) * g[0] as u64 + grid[0] as u64)
            as usize;
        Ok(self.first_entry[l] as usize + idx)
    }

    /// Writes header, index and metadata, the superblock last, then fsyncs and renames.
    pub fn finish(
        mut self,
        summary: &BuildSummary,
        metadata: serde_json::Value,
    ) -> Result<WriteStats, ContainerError> {
        if let Some(i) = self.entries.iter().position(|e| e.is_none()) {
            return Err(ContainerError::Request(format!(
                "brick index slot {i} was never written"
            )));
        }
        // Header block.
        self.pad_to(format::PAYLOAD_ALIGN)?;
        let h = &self.header;
        let mut hb = Vec::new();
        for d in h.dims {
            hb.put(d);
        }
        hb.put(h.voxel_type.code());
        hb.put(h.components as u8);
        let (codec, level) = match self.opts.codec {
            Codec::None => (format::CODEC_NONE, 0i8),
            Codec::Zstd(l) => (format::CODEC_ZSTD, l as i8),
        };
        hb.put(codec);
        hb.put(level as u8);
        hb.put(self.build.brick_size);
        hb.put(self.build.ghost);
        hb.put(self.levels.len() as u32);
        for v in h
            .spacing
            .iter()
            .chain(&h.origin)
            .chain(&h.direction)
            .chain(&summary.value_range)
        {
            hb.put(*v);
        }
        let filter = self.build.filter as u8;
        let halving = self.build.halving as u8;
        hb.put(filter);
        hb.put(halving);
        let mut vflags = 0u16;
        if summary.nan_count > 0
            || self
                .entries
                .iter()
                .flatten()
                .any(|e| e.flags & super::FLAG_HAS_NAN != 0)
        {
            vflags |= 1;
        }
        if summary.inf_count > 0
            || self
                .entries
                .iter()
                .flatten()
                .any(|e| e.flags & super::FLAG_HAS_INF != 0)
        {
            vflags |= 2;
        }
        hb.put(vflags);
        hb.put(format::LEVEL_RECORD_LEN as u32);
        hb.put(format::INDEX_ENTRY_LEN as u32);
        hb.put(0u32);
        debug_assert_eq!(hb.len(), format::HEADER_FIXED_LEN);
        for (l, p) in self.levels.iter().enumerate() {
            for d in p.dims {
                hb.put(d);
            }
            for g in self.grids[l] {
                hb.put(g);
            }
            for f in p.factor {
                hb.put(f as u32);
            }
            hb.put(self.first_entry[l]);
            hb.put(self.grids[l].iter().map(|&g| g as u64).product::<u64>());
            for v in p.spacing.iter().chain(&p.origin) {
                hb.put(*v);
            }
        }
        let header_off = self.pos;
        self.append(&hb)?;
        // Brick index.
        let mut ib = Vec::with_capacity(self.entries.len() * format::INDEX_ENTRY_LEN);
        for e in self.entries.iter().flatten() {
            ib.put(e.offset);
            ib.put(e.stored_len);
            ib.put(e.raw_len);
            ib.put(e.checksum);
            ib.put(e.codec);
            ib.put(e.flags as u8);
            ib.put(0u16);
            ib.put(0u32);
            for v in e.min.iter().chain(&e.max) {
                ib.put(*v);
            }
            ib.extend_from_slice(&e.constant);
        }
        self.pad_to(8)?;
        let index_off = self.pos;
        self.append(&ib)?;
        // Metadata.
        let mb =
            serde_json::to_vec(&metadata).map_err(|e| ContainerError::Request(e.to_string()))?;
        let meta_off = self.pos;
        self.append(&mb)?;
        let file_len = self.pos;
        self.flush_chunk()?;
        let (_, r) = self.chunks.take().expect("chunk writer").finish();
        r.map_err(io(&self.tmp))?;
        let sb = Superblock {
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
        self.file()
            .write_all_at(&sbytes, 0)
            .map_err(io(&self.tmp))?;
        self.stats.small_writes += 1;
        self.stats.small_bytes += sbytes.len() as u64;
        self.file().set_len(file_len).map_err(io(&self.tmp))?;
        self.stats.file_len = file_len;
        let t = std::time::Instant::now();
        if self.opts.fsync {
            self.file().sync_all().map_err(io(&self.tmp))?;
        }
        drop(self.file.take());
        std::fs::rename(&self.tmp, &self.target).map_err(io(&self.target))?;
        crate::tempfiles::unregister(&self.tmp);
        if self.opts.fsync {
            if let Some(dir) = self.target.parent().filter(|p| !p.as_os_str().is_empty()) {
                if let Ok(d) = File::open(dir) {
                    let _ = d.sync_all();
                }
            }
        }
        self.stats.fsync_seconds = t.elapsed().as_secs_f64();
        Ok(std::mem::take(&mut self.stats))
    }
}

thread_local! {
    /// One zstd compression context per worker thread, reused across bricks.
    static ZSTD: std::cell::RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> =
        const { std::cell::RefCell::new(None) };
}

/// Compresses one brick as a single zstd frame (the output does not depend on context reuse).
fn compress_zstd(data: &[u8], level: i32) -> Option<Vec<u8>> {
    ZSTD.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().map(|(l, _)| *l) != Some(level) {
            *slot = Some((level, zstd::bulk::Compressor::new(level).ok()?));
        }
        slot.as_mut()?.1.compress(data).ok()
    })
}

impl BrickSink for ContainerWriter {
    fn put_bricks(
        &mut self,
        bricks: Vec<Brick>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let encoded: Vec<(Brick, BrickEntry, Option<Vec<u8>>)> = {
            let (codec, vb) = (self.opts.codec, self.header.voxel_bytes() as usize);
            bricks
                .into_par_iter()
                .map(|b| Self::encode(codec, vb, b))
                .collect()
        };
        for (b, mut e, comp) in encoded {
            let slot = self.entry_slot(b.level, b.grid)?;
            if self.entries[slot].is_some() {
                return Err(
                    format!("brick level {} grid {:?} written twice", b.level, b.grid).into(),
                );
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
        if let Some(w) = self.chunks.take() {
            let _ = w.finish();
        }
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
            crate::tempfiles::unregister(&self.tmp);
        }
    }
}
