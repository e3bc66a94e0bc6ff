//! The container reader: memory-mapped, every block checked against its checksum when opened and
//! every brick when read. [`RegionSource`] makes any level (or a region of it) a `VolumeSource`.
//!
//! A container in object storage (an `s3://` path, opened through the opener) is read by range:
//! the superblock, then the header, index and metadata blocks in one coalesced request, then
//! each brick's payload; [`ContainerReader::prefetch`] fetches a batch of bricks at once
//! (neighbours coalesced into requests of up to 16 MiB, run concurrently up to a bound), which
//! the renderer, [`ContainerReader::verify`] and [`RegionSource`] use. Nothing is downloaded
//! whole; memory holds one batch of stored payloads.
use super::format::{self, Superblock};
use super::header::{decode_header, decode_index};
use super::{BrickEntry, BrickStore, ContainerError, ContainerHeader};
use rayon::prelude::*;
use std::borrow::Cow;
use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use volbrick_source::{check_slab_request, Header, SourceError, VolumeSource};

/// Counters of brick reads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadStats {
    /// Bricks decoded.
    pub bricks_read: u64,
    /// Stored bytes read from the file.
    pub bytes_read: u64,
}

/// Where the container's bytes are.
enum Store {
    /// A local file, mapped.
    Map(memmap2::Mmap),
    /// An object in object storage, read by range; stored payloads fetched ahead by
    /// [`ContainerReader::prefetch`] wait here (by offset) until their brick is read.
    Remote {
        src: volbrick_opener::Source,
        ahead: Mutex<HashMap<u64, Vec<u8>>>,
    },
}

/// Stored bytes fetched per batch of [`ContainerReader::verify`] over object storage.
const VERIFY_BATCH_BYTES: u64 = 64 << 20;

/// An open container.
pub struct ContainerReader {
    path: PathBuf,
    store: Store,
    len: u64,
    header: ContainerHeader,
    entries: Vec<BrickEntry>,
    problems: Vec<String>,
    bricks_read: AtomicU64,
    bytes_read: AtomicU64,
}

impl std::fmt::Debug for ContainerReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ContainerReader")
            .field("path", &self.path)
            .finish()
    }
}

/// The result of [`ContainerReader::verify`].
#[derive(Debug, Clone, Default)]
pub struct VerifyReport {
    /// Structural problems (block checksums, lengths).
    pub problems: Vec<String>,
    /// Bricks that failed: (level, grid, what failed).
    pub bad_bricks: Vec<(usize, [u32; 3], String)>,
    /// Bricks checked.
    pub bricks_checked: u64,
}

impl VerifyReport {
    /// True if nothing failed.
    pub fn ok(&self) -> bool {
        self.problems.is_empty() && self.bad_bricks.is_empty()
    }
}

/// The header, index and metadata blocks the superblock names, checked to lie in the file.
fn block_ranges(sb: &Superblock, len: u64) -> Result<[Range<usize>; 3], ContainerError> {
    if sb.file_len != len {
        return Err(ContainerError::Truncated {
            expected: sb.file_len,
            found: len,
        });
    }
    Ok([
        range_in(len, sb.header.0, sb.header.1, "header")?,
        range_in(len, sb.index.0, sb.index.1, "brick index")?,
        range_in(len, sb.meta.0, sb.meta.1, "metadata")?,
    ])
}

fn range_in(len: u64, off: u64, n: u64, what: &str) -> Result<Range<usize>, ContainerError> {
    let end = off.checked_add(n).filter(|&e| e <= len).ok_or_else(|| {
        ContainerError::Corrupt(format!(
            "{what} block {off}+{n} lies outside the file ({len} bytes)"
        ))
    })?;
    Ok(off as usize..end as usize)
}

impl ContainerReader {
    /// Opens and checks a container; any checksum mismatch is an error.
    pub fn open(path: &Path) -> Result<ContainerReader, ContainerError> {
        let r = Self::open_inner(path, false)?;
        if let Some(p) = r.problems.first() {
            return Err(ContainerError::Corrupt(p.clone()));
        }
        Ok(r)
    }

    /// Opens tolerating checksum mismatches of the header, index and metadata blocks (recorded
    /// for [`ContainerReader::verify`]) as long as the structure still parses.
    pub fn open_lenient(path: &Path) -> Result<ContainerReader, ContainerError> {
        Self::open_inner(path, true)
    }

    fn open_inner(path: &Path, lenient: bool) -> Result<ContainerReader, ContainerError> {
        let ioe = |e| ContainerError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let src = volbrick_opener::open(path, volbrick_opener::Kind::Container)
            .map_err(|e| ioe(e.into_io()))?;
        if src.is_remote() {
            return Self::open_remote(path, src, lenient);
        }
        let file = src.into_file().map_err(|e| ioe(e.into_io()))?;
        let meta = file.metadata().map_err(ioe)?;
        if !meta.is_file() {
            return Err(ioe(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                if meta.is_dir() {
                    "is a directory, not a container"
                } else {
                    "is not a regular file, so not a container"
                },
            )));
        }
        let len = meta.len();
        if len < format::SUPERBLOCK_LEN as u64 {
            if len >= 8 {
                let mut m = [0u8; 8];
                use std::os::unix::fs::FileExt;
                file.read_exact_at(&mut m, 0).map_err(ioe)?;
                if m == format::MAGIC {
                    return Err(ContainerError::Truncated {
                        expected: format::SUPERBLOCK_LEN as u64,
                        found: len,
                    });
                }
            }
            return Err(ContainerError::NotAContainer);
        }
        // SAFETY: the map is read-only; a concurrent writer truncating the file is outside the
        // contract (outputs are written to a temporary file and renamed).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(ioe)?;
        let sb = Superblock::decode(&map[..(format::SUPERBLOCK_RESERVED as usize).min(map.len())])?;
        let [hr, ir, mr] = block_ranges(&sb, len)?;
        let blocks = [map[hr].to_vec(), map[ir].to_vec(), map[mr].to_vec()];
        Self::from_blocks(path, Store::Map(map), len, &sb, blocks, lenient)
    }

    fn open_remote(
        path: &Path,
        src: volbrick_opener::Source,
        lenient: bool,
    ) -> Result<ContainerReader, ContainerError> {
        let ioe = |e: volbrick_opener::OpenError| ContainerError::Io {
            path: path.to_path_buf(),
            source: e.into_io(),
        };
        let len = src.len().unwrap_or(0);
        if len < format::SUPERBLOCK_LEN as u64 {
            if len >= 8 {
                let mut m = [0u8; 8];
                src.read_at(0, &mut m).map_err(ioe)?;
                if m == format::MAGIC {
                    return Err(ContainerError::Truncated {
                        expected: format::SUPERBLOCK_LEN as u64,
                        found: len,
                    });
                }
            }
            return Err(ContainerError::NotAContainer);
        }
        let mut head = vec![0u8; format::SUPERBLOCK_RESERVED.min(len) as usize];
        src.read_at(0, &mut head).map_err(ioe)?;
        let sb = Superblock::decode(&head)?;
        let [hr, ir, mr] = block_ranges(&sb, len)?;
        let r64 = |r: &Range<usize>| r.start as u64..r.end as u64;
        let got = src
            .read_ranges(&[r64(&hr), r64(&ir), r64(&mr)])
            .map_err(ioe)?;
        let mut it = got.into_iter();
        let blocks = [
            it.next().unwrap_or_default(),
            it.next().unwrap_or_default(),
            it.next().unwrap_or_default(),
        ];
        let store = Store::Remote {
            src,
            ahead: Mutex::new(HashMap::new()),
        };
        Self::from_blocks(path, store, len, &sb, blocks, lenient)
    }

    /// The reader over checked header, index and metadata blocks.
    fn from_blocks(
        path: &Path,
        store: Store,
        len: u64,
        sb: &Superblock,
        blocks: [Vec<u8>; 3],
        lenient: bool,
    ) -> Result<ContainerReader, ContainerError> {
        let mut problems = Vec::new();
        let [hb, ib, mb] = &blocks;
        for (name, b, sum) in [
            ("header", hb, sb.sums[0]),
            ("brick index", ib, sb.sums[1]),
            ("metadata", mb, sb.sums[2]),
        ] {
            if format::checksum(b) != sum {
                problems.push(format!("{name} block checksum mismatch"));
                if !lenient {
                    return Err(ContainerError::Corrupt(format!(
                        "{name} block checksum mismatch"
                    )));
                }
            }
        }
        let meta: serde_json::Value = serde_json::from_slice(mb).map_err(|e| {
            ContainerError::Corrupt(format!("metadata block is not valid JSON: {e}"))
        })?;
        let (header, entry_len) = decode_header(hb, sb.major, sb.minor, meta)?;
        let entries = decode_index(ib, &header, entry_len, len)?;
        Ok(ContainerReader {
            path: path.to_path_buf(),
            store,
            len,
            header,
            entries,
            problems,
            bricks_read: AtomicU64::new(0),
            bytes_read: AtomicU64::new(0),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The header.
    pub fn header(&self) -> &ContainerHeader {
        &self.header
    }

    /// Length of the file.
    pub fn file_len(&self) -> u64 {
        self.len
    }

    /// Whether the container is read from object storage.
    pub fn is_remote(&self) -> bool {
        matches!(self.store, Store::Remote { .. })
    }

    /// Fetches the stored payloads of the bricks `grids` of `level` ahead of their
    /// [`ContainerReader::read_brick`], in one batch: neighbouring payloads coalesce into
    /// requests of up to 16 MiB, run concurrently up to a bound. Only for a container in object
    /// storage (a mapped file needs nothing); bricks outside the plan or constant are skipped.
    pub fn prefetch(&self, level: usize, grids: &[[u32; 3]]) -> Result<(), ContainerError> {
        let Store::Remote { src, ahead } = &self.store else {
            return Ok(());
        };
        let mut want: Vec<Range<u64>> = Vec::new();
        {
            let have = ahead.lock().unwrap_or_else(|e| e.into_inner());
            for &g in grids {
                let Some(e) = self.brick(level, g) else {
                    continue;
                };
                if e.codec == format::CODEC_CONSTANT || e.stored_len == 0 {
                    continue;
                }
                if have.contains_key(&e.offset)
                    || range_in(self.len, e.offset, e.stored_len, "brick payload").is_err()
                {
                    continue;
                }
                want.push(e.offset..e.offset + e.stored_len);
            }
        }
        want.sort_by_key(|r| r.start);
        want.dedup();
        if want.is_empty() {
            return Ok(());
        }
        let got = src.read_ranges(&want).map_err(|e| ContainerError::Io {
            path: self.path.clone(),
            source: e.into_io(),
        })?;
        let mut have = ahead.lock().unwrap_or_else(|e| e.into_inner());
        for (r, b) in want.iter().zip(got) {
            have.insert(r.start, b);
        }
        Ok(())
    }

    /// The stored bytes at `r` (a brick's payload): from the map, a prefetched batch, or one
    /// ranged read.
    fn stored(&self, r: Range<usize>) -> Result<Cow<'_, [u8]>, ContainerError> {
        match &self.store {
            Store::Map(m) => Ok(Cow::Borrowed(&m[r])),
            Store::Remote { src, ahead } => {
                let hit = ahead
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .remove(&(r.start as u64));
                if let Some(b) = hit.filter(|b| b.len() == r.len()) {
                    return Ok(Cow::Owned(b));
                }
                let mut b = vec![0u8; r.len()];
                src.read_at(r.start as u64, &mut b)
                    .map_err(|e| ContainerError::Io {
                        path: self.path.clone(),
                        source: e.into_io(),
                    })?;
                Ok(Cow::Owned(b))
            }
        }
    }

    /// The index entry of a brick (O(1)).
    pub fn brick(&self, level: usize, grid: [u32; 3]) -> Option<&BrickEntry> {
        let slot = self.header.plan.brick_index(level, grid)?;
        self.entries.get(slot as usize)
    }

    /// All index entries of a level in grid order (x fastest).
    pub fn level_entries(&self, level: usize) -> &[BrickEntry] {
        let l = &self.header.plan.levels()[level];
        &self.entries[l.first_brick as usize..(l.first_brick + l.brick_count()) as usize]
    }

    /// Stored voxel dims of a brick, ghost layer included.
    pub fn brick_dims(&self, level: usize, grid: [u32; 3]) -> [u64; 3] {
        self.header.plan.brick_dims(level, grid)
    }

    /// Decoded voxels of a brick (ghosts included), checksum verified.
    pub fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<u8>, ContainerError> {
        let e = self.brick(level, grid).ok_or_else(|| {
            ContainerError::Request(format!("no brick {grid:?} at level {level}"))
        })?;
        let bad = |m: String| ContainerError::BadBrick {
            level,
            grid,
            message: m,
        };
        self.bricks_read.fetch_add(1, Ordering::Relaxed);
        if e.codec == format::CODEC_CONSTANT {
            if format::checksum(&e.constant) != e.checksum {
                return Err(bad("constant value checksum mismatch".into()));
            }
            return Ok(e.constant_voxels(self.header.voxel_bytes() as usize));
        }
        let r = range_in(self.len, e.offset, e.stored_len, "brick payload")
            .map_err(|x| bad(x.to_string()))?;
        let stored = self.stored(r)?;
        let stored = &stored[..];
        self.bytes_read
            .fetch_add(stored.len() as u64, Ordering::Relaxed);
        if format::checksum(stored) != e.checksum {
            return Err(bad("payload checksum mismatch".into()));
        }
        match e.codec {
            format::CODEC_NONE => Ok(stored.to_vec()),
            format::CODEC_ZSTD | format::CODEC_ZSTD_SHUFFLE => {
                let out = zstd_decompress(stored, e.raw_len as usize)
                    .map_err(|x| bad(format!("zstd: {x}")))?;
                if out.len() as u64 != e.raw_len {
                    return Err(bad(format!(
                        "decoded {} bytes, index says {}",
                        out.len(),
                        e.raw_len
                    )));
                }
                if e.codec == format::CODEC_ZSTD_SHUFFLE {
                    return Ok(format::unshuffle(&out, self.header.voxel_type.size()));
                }
                Ok(out)
            }
            c => Err(bad(format!("unknown codec id {c}"))),
        }
    }

    /// Brick read counters since opening.
    pub fn stats(&self) -> ReadStats {
        ReadStats {
            bricks_read: self.bricks_read.load(Ordering::Relaxed),
            bytes_read: self.bytes_read.load(Ordering::Relaxed),
        }
    }

    /// Checks every block and every brick (in parallel, reported in index order).
    pub fn verify(&self) -> VerifyReport {
        let mut rep = VerifyReport {
            problems: self.problems.clone(),
            ..Default::default()
        };
        for (l, lv) in self.header.plan.levels().iter().enumerate() {
            if let Err(m) = volbrick_source::geometry::check(&self.header.direction, lv.spacing) {
                rep.problems.push(format!("level {l}: {m}"));
            }
            if let Err(m) = volbrick_source::geometry::check_origin(
                lv.origin,
                &self.header.direction,
                lv.spacing,
                lv.dims,
            ) {
                rep.problems.push(format!("level {l}: {m}"));
            }
        }
        for (l, lv) in self.header.plan.levels().iter().enumerate() {
            let g = lv.brick_grid;
            let n = lv.brick_count() as usize;
            let grid_of = |i: usize| {
                [
                    (i % g[0] as usize) as u32,
                    ((i / g[0] as usize) % g[1] as usize) as u32,
                    (i / (g[0] as usize * g[1] as usize)) as u32,
                ]
            };
            // over object storage, bricks are fetched in batches of about 64 MiB stored, the
            // next batch in flight while the bricks of this one are checked (two batches in
            // memory at most)
            let mut batches = Vec::new();
            let mut start = 0;
            while start < n {
                let mut end = n;
                if self.is_remote() {
                    let mut bytes = 0u64;
                    end = start;
                    while end < n && (end == start || bytes < VERIFY_BATCH_BYTES) {
                        bytes += self.brick(l, grid_of(end)).map_or(0, |e| e.stored_len);
                        end += 1;
                    }
                }
                batches.push(start..end);
                start = end;
            }
            let fetch = |b: &std::ops::Range<usize>| {
                let grids: Vec<[u32; 3]> = b.clone().map(grid_of).collect();
                self.prefetch(l, &grids)
            };
            let stopped = std::thread::scope(|scope| {
                let mut next = None;
                if self.is_remote() {
                    next = batches.first().map(|b| scope.spawn(move || fetch(b)));
                }
                for (k, b) in batches.iter().enumerate() {
                    if let Some(h) = next.take() {
                        let r = h.join().unwrap_or_else(|_| {
                            Err(ContainerError::Io {
                                path: self.path.clone(),
                                source: std::io::Error::other("the brick fetch panicked"),
                            })
                        });
                        if let Err(e) = r {
                            rep.problems.push(e.to_string());
                            return true;
                        }
                        next = batches.get(k + 1).map(|b| scope.spawn(move || fetch(b)));
                    }
                    let bad: Vec<(usize, [u32; 3], String)> = b
                        .clone()
                        .into_par_iter()
                        .filter_map(|i| {
                            let grid = grid_of(i);
                            match self.read_brick(l, grid) {
                                Ok(_) => None,
                                Err(ContainerError::BadBrick { message, .. }) => {
                                    Some((l, grid, message))
                                }
                                Err(e) => Some((l, grid, e.to_string())),
                            }
                        })
                        .collect();
                    rep.bad_bricks.extend(bad);
                }
                false
            });
            if stopped {
                return rep;
            }
            rep.bricks_checked += n as u64;
        }
        rep
    }

    /// The volume header of `level` (for `VolumeSource` users), with this level's geometry.
    pub fn level_header(&self, level: usize) -> Header {
        let h = &self.header;
        let l = &h.plan.levels()[level];
        let mut out = Header::new(l.dims, h.voxel_type, h.components);
        out.spacing = l.spacing;
        out.origin = l.origin;
        out.direction = h.direction;
        out.value_range = Some(h.value_range);
        out
    }
}

impl BrickStore for ContainerReader {
    fn header(&self) -> &ContainerHeader {
        ContainerReader::header(self)
    }
    fn brick(&self, level: usize, grid: [u32; 3]) -> Option<&BrickEntry> {
        ContainerReader::brick(self, level, grid)
    }
    fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<u8>, ContainerError> {
        ContainerReader::read_brick(self, level, grid)
    }
    fn prefetch(&self, level: usize, grids: &[[u32; 3]]) -> Result<(), ContainerError> {
        ContainerReader::prefetch(self, level, grids)
    }
    fn name(&self) -> String {
        self.path.display().to_string()
    }
}

thread_local! {
    /// One zstd decompression context per thread, reused across bricks (creating one per brick
    /// cost a few percent of a render's brick loading).
    static ZSTD_DCTX: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
        const { std::cell::RefCell::new(None) };
}

/// Decompresses one zstd frame of at most `cap` bytes with this thread's context.
fn zstd_decompress(stored: &[u8], cap: usize) -> std::io::Result<Vec<u8>> {
    ZSTD_DCTX.with(|c| {
        let mut c = c.borrow_mut();
        if c.is_none() {
            *c = Some(zstd::bulk::Decompressor::new()?);
        }
        match c.as_mut() {
            Some(d) => d.decompress(stored, cap),
            None => zstd::bulk::decompress(stored, cap),
        }
    })
}

/// A level of a container, or a box-shaped region of it, as a [`VolumeSource`] (random access).
pub struct RegionSource {
    reader: Arc<ContainerReader>,
    level: usize,
    start: [u64; 3],
    header: Header,
    row: Option<(u32, Vec<Option<Vec<u8>>>)>,
    skip_corrupt: bool,
    skipped: Vec<([u32; 3], String)>,
}

impl RegionSource {
    /// The whole of `level`.
    pub fn level(
        reader: Arc<ContainerReader>,
        level: usize,
    ) -> Result<RegionSource, ContainerError> {
        let d = reader
            .header()
            .plan
            .levels()
            .get(level)
            .ok_or_else(|| {
                ContainerError::Request(format!(
                    "level {level} does not exist ({} levels)",
                    reader.header().plan.levels().len()
                ))
            })?
            .dims;
        Self::region(reader, level, [0, 0, 0], d)
    }

    /// Voxels `start..end` (end exclusive) of `level`.
    pub fn region(
        reader: Arc<ContainerReader>,
        level: usize,
        start: [u64; 3],
        end: [u64; 3],
    ) -> Result<RegionSource, ContainerError> {
        let levels = reader.header().plan.levels();
        let lv = levels.get(level).ok_or_else(|| {
            ContainerError::Request(format!(
                "level {level} does not exist ({} levels)",
                levels.len()
            ))
        })?;
        for a in 0..3 {
            if start[a] >= end[a] || end[a] > lv.dims[a] {
                return Err(ContainerError::Request(format!(
                    "region {:?}:{:?} is empty or outside level {level}'s dims {:?}",
                    start, end, lv.dims
                )));
            }
        }
        let lh = reader.level_header(level);
        let mut header = lh.clone();
        header.dims = [end[0] - start[0], end[1] - start[1], end[2] - start[2]];
        header.origin = lh.index_to_world([start[0] as f64, start[1] as f64, start[2] as f64]);
        Ok(RegionSource {
            reader,
            level,
            start,
            header,
            row: None,
            skip_corrupt: false,
            skipped: Vec::new(),
        })
    }

    /// With `on`, a brick whose checksum or decoding fails reads as zeros and is recorded
    /// ([`RegionSource::corrupt_bricks`]) instead of failing the read.
    pub fn skip_corrupt(mut self, on: bool) -> RegionSource {
        self.skip_corrupt = on;
        self
    }

    /// The corrupt bricks read as zeros so far (grid positions in this level, what failed), in
    /// the order they were met.
    pub fn corrupt_bricks(&self) -> &[([u32; 3], String)] {
        &self.skipped
    }
}

impl VolumeSource for RegionSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        // The header holds the histograms and metadata: borrow it through a second Arc handle
        // instead of copying it on every slab.
        let owner = self.reader.clone();
        let h = owner.header();
        let layout = h.plan.layout();
        let (b, g) = (layout.edge(), layout.ghost() as u64);
        let vb = h.voxel_bytes() as usize;
        let grid = h.plan.levels()[self.level].brick_grid;
        let [rx, ry, _] = self.header.dims;
        let [sx, sy, sz] = self.start;
        let (i0, i1) = ((sx / b) as u32, ((sx + rx - 1) / b) as u32);
        let (j0, j1) = ((sy / b) as u32, ((sy + ry - 1) / b) as u32);
        let plane = (rx * ry) as usize * vb;
        let path = self.reader.path().to_path_buf();
        for (n, zz) in z.clone().enumerate() {
            let gz = sz + zz;
            let k = (gz / b) as u32;
            if self.row.as_ref().map(|r| r.0) != Some(k) {
                let level = self.level;
                let reader = &self.reader;
                let skip = self.skip_corrupt;
                let row: Vec<[u32; 3]> = (j0..=j1)
                    .flat_map(|j| (i0..=i1).map(move |i| [i, j, k]))
                    .collect();
                reader
                    .prefetch(level, &row)
                    .map_err(|e| SourceError::Corrupt {
                        path: path.clone(),
                        message: e.to_string(),
                    })?;
                type Read = Option<(Vec<u8>, Option<([u32; 3], String)>)>;
                let bricks: Result<Vec<Read>, ContainerError> = (0..grid[0] as usize
                    * grid[1] as usize)
                    .into_par_iter()
                    .map(|idx| {
                        let i = (idx % grid[0] as usize) as u32;
                        let j = (idx / grid[0] as usize) as u32;
                        if i < i0 || i > i1 || j < j0 || j > j1 {
                            return Ok(None);
                        }
                        match reader.read_brick(level, [i, j, k]) {
                            Ok(b) => Ok(Some((b, None))),
                            Err(ContainerError::BadBrick { message, .. }) if skip => {
                                let d = reader.brick_dims(level, [i, j, k]);
                                let zeros = vec![0u8; (d[0] * d[1] * d[2]) as usize * vb];
                                Ok(Some((zeros, Some(([i, j, k], message)))))
                            }
                            Err(e) => Err(e),
                        }
                    })
                    .collect();
                let bricks = bricks.map_err(|e| SourceError::Corrupt {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
                let bricks = bricks
                    .into_iter()
                    .map(|b| {
                        b.map(|(data, bad)| {
                            self.skipped.extend(bad);
                            data
                        })
                    })
                    .collect();
                self.row = Some((k, bricks));
            }
            let (_, bricks) = self.row.as_ref().unwrap();
            let out = &mut buf[n * plane..(n + 1) * plane];
            let lz = gz - k as u64 * b + g;
            for y in 0..ry {
                let gy = sy + y;
                let j = (gy / b) as u32;
                let ly = gy - j as u64 * b + g;
                let mut x = 0u64;
                while x < rx {
                    let gx = sx + x;
                    let i = (gx / b) as u32;
                    let lx = gx - i as u64 * b + g;
                    let run = ((i as u64 + 1) * b - gx).min(rx - x);
                    let bd = h.plan.brick_dims(self.level, [i, j, k]);
                    let data = bricks[(j * grid[0] + i) as usize]
                        .as_ref()
                        .expect("brick in window");
                    let src = (((lz * bd[1] + ly) * bd[0] + lx) as usize) * vb;
                    let dst = ((y * rx + x) as usize) * vb;
                    out[dst..dst + run as usize * vb]
                        .copy_from_slice(&data[src..src + run as usize * vb]);
                    x += run;
                }
            }
        }
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        "vbk"
    }
}
