//! The streaming downsample-by-two pyramid builder.
//!
//! It reads the source once, in ascending z-slabs, and keeps per level only a ring of
//! `brick_size + 2·ghost` planes (plus one pending plane for the next level). Each time a level
//! has all planes of a row of bricks (with their ghost layer), that row is cut into bricks in
//! parallel and handed to a [`BrickSink`] in grid order. Memory is therefore bounded by about
//! `(brick_size + 2·ghost) × nx × ny × voxel size × 4/3` plus one row of bricks in flight, and
//! does not depend on nz (see docs/architecture.md for the full bound).
//!
//! The [`Plan`] (brick layout and every level) is made once from the options; the builder and
//! its sink both take it, so the container's levels are the builder's by construction.
//!
//! Levels follow the contract in docs/cli-contract.md: level 0 is the input unchanged; a halved axis of
//! size n becomes ceil(n/2); blocks at an odd edge combine only the voxels that exist.
#![deny(missing_docs)]
pub mod downsample;
pub mod plan;
pub mod scalar;
pub mod stats;

pub use plan::{BrickLayout, BrickSize, BuildOptions, Halving, Level, Plan, PlanError, StopReason};
use rayon::prelude::*;
use scalar::{Range, Scalar};
pub use stats::{Histogram1D, Histogram2D};
use stats::{StatsAccumulator, ValueHistogram};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Nanoseconds spent per phase (printed with `VOLBRICK_TIMINGS=1`): planes, stats (its own
/// thread), rows (cutting, encoding and placing brick rows in the sink), downsample.
pub static PHASE_NS: [AtomicU64; 4] = [
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
];

fn phase(i: usize, t: Instant) {
    PHASE_NS[i].fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
}
use volbrick_source::{SourceError, VolumeSource, VoxelType};

/// The downsampling filter (`--filter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Filter {
    /// Exact mean of the voxels that exist in each block; integers round half to even.
    #[default]
    Mean,
    /// The first voxel of each block (lowest x, y, z).
    Nearest,
    /// The smallest value (NaN ignored unless all are NaN).
    Min,
    /// The largest value (NaN ignored unless all are NaN).
    Max,
    /// The most frequent value (label maps); ties go to the smallest value.
    Mode,
}

impl Filter {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Filter::Mean => "mean",
            Filter::Nearest => "nearest",
            Filter::Min => "min",
            Filter::Max => "max",
            Filter::Mode => "mode",
        }
    }
}

impl std::str::FromStr for Filter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "mean" => Ok(Filter::Mean),
            "nearest" => Ok(Filter::Nearest),
            "min" => Ok(Filter::Min),
            "max" => Ok(Filter::Max),
            "mode" => Ok(Filter::Mode),
            _ => Err(format!(
                "unknown filter `{s}` (expected mean, nearest, min, max or mode)"
            )),
        }
    }
}

/// What a brick holds, beyond its voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BrickFlags {
    /// Every stored voxel (ghosts included) has the same bit pattern.
    pub constant: bool,
    /// The brick contains at least one NaN.
    pub has_nan: bool,
    /// The brick contains at least one ±Inf.
    pub has_inf: bool,
}

/// A finished brick: voxels of one level including the ghost layer, little-endian.
#[derive(Debug, Clone)]
pub struct Brick {
    /// Pyramid level (0 = finest).
    pub level: u32,
    /// Position in the level's brick grid.
    pub grid: [u32; 3],
    /// Stored voxel dims (core + 2·ghost per axis).
    pub dims: [u32; 3],
    /// Voxels, x fastest, components interleaved, little-endian.
    pub data: Vec<u8>,
    /// Per-component minimum over the stored voxels, NaN excluded (NaN if all are NaN).
    pub min: [f64; 4],
    /// Per-component maximum over the stored voxels, NaN excluded.
    pub max: [f64; 4],
    /// Constant, NaN, Inf.
    pub flags: BrickFlags,
}

/// Where finished bricks go: the container writer, the in-memory container, test sinks.
pub trait BrickSink {
    /// What the sink fails with.
    type Error: std::error::Error + Send + Sync + 'static;
    /// Called once before the first brick with the plan every brick follows.
    fn begin(&mut self, plan: &Plan) -> Result<(), Self::Error>;
    /// Receives one row of bricks (same level and grid z), in grid order (x fastest).
    fn put_bricks(&mut self, bricks: Vec<Brick>) -> Result<(), Self::Error>;
    /// Receives one row of bricks still to be cut: the sink cuts every brick once, with
    /// [`RowCut::cut_into`], straight into wherever its bytes go. The default cuts them into
    /// owned [`Brick`]s in parallel and hands them to [`BrickSink::put_bricks`].
    fn put_row(&mut self, row: &RowCut<'_>) -> Result<(), Self::Error> {
        self.put_bricks(row.cut_all())
    }
    /// Called once after the last brick with what the pass learned.
    fn finish(&mut self, summary: &Summary) -> Result<(), Self::Error>;
}

/// Where [`RowCut::cut_into`] writes a brick's bytes, front to back.
pub trait BrickBytes {
    /// Appends `bytes` (the cutter calls it with consecutive pieces of the brick).
    fn put(&mut self, bytes: &[u8]);
}

impl BrickBytes for Vec<u8> {
    fn put(&mut self, bytes: &[u8]) {
        self.extend_from_slice(bytes);
    }
}

/// What cutting a brick learns besides its bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrickInfo {
    /// Per-component minimum over the stored voxels, NaN excluded (NaN if all are NaN).
    pub min: [f64; 4],
    /// Per-component maximum over the stored voxels, NaN excluded.
    pub max: [f64; 4],
    /// Constant, NaN, Inf.
    pub flags: BrickFlags,
}

/// The cutter behind a [`RowCut`]: brick index, destination, count table.
type CutFn<'a> = dyn Fn(usize, &mut dyn BrickBytes, Option<&mut [u32]>) -> BrickInfo + Sync + 'a;

/// One row of bricks (same level and grid z) ready to be cut, handed to
/// [`BrickSink::put_row`]. Each brick is cut once; cutting is thread-safe, so a sink cuts the
/// bricks of a row in parallel, each into its final place.
pub struct RowCut<'a> {
    level: u32,
    grids: Vec<[u32; 3]>,
    dims: Vec<[u32; 3]>,
    voxel_bytes: usize,
    cut: &'a CutFn<'a>,
    infos: Vec<std::sync::OnceLock<BrickInfo>>,
    /// Length of the per-thread count tables (0: nothing to count).
    table_len: usize,
    tables: std::sync::Mutex<Vec<Vec<u32>>>,
}

impl RowCut<'_> {
    /// Pyramid level of the row.
    pub fn level(&self) -> u32 {
        self.level
    }

    /// Bricks in the row.
    pub fn len(&self) -> usize {
        self.grids.len()
    }

    /// Whether the row has no brick.
    pub fn is_empty(&self) -> bool {
        self.grids.is_empty()
    }

    /// Grid position of brick `i` (x fastest within the row).
    pub fn grid(&self, i: usize) -> [u32; 3] {
        self.grids[i]
    }

    /// Stored voxel dims of brick `i` (core + 2·ghost per axis).
    pub fn dims(&self, i: usize) -> [u32; 3] {
        self.dims[i]
    }

    /// Bytes of brick `i`.
    pub fn byte_len(&self, i: usize) -> usize {
        self.dims[i].iter().map(|&d| d as usize).product::<usize>() * self.voxel_bytes
    }

    /// Cuts brick `i` into `out`: exactly [`RowCut::byte_len`] bytes, in pieces. A brick cut a
    /// second time gives the same bytes and is counted once.
    pub fn cut_into(&self, i: usize, out: &mut dyn BrickBytes) -> BrickInfo {
        let first = self.infos[i].get().is_none();
        let mut table = (first && self.table_len > 0).then(|| {
            let spare = self.tables.lock().ok().and_then(|mut t| t.pop());
            spare.unwrap_or_else(|| vec![0u32; self.table_len])
        });
        let info = (self.cut)(i, out, table.as_deref_mut());
        if let Some(t) = table {
            if let Ok(mut pool) = self.tables.lock() {
                pool.push(t);
            }
        }
        let _ = self.infos[i].set(info);
        info
    }

    /// Cuts every brick into an owned [`Brick`], in parallel.
    pub fn cut_all(&self) -> Vec<Brick> {
        (0..self.len())
            .into_par_iter()
            .map(|i| {
                let mut data = Vec::with_capacity(self.byte_len(i));
                let info = self.cut_into(i, &mut data);
                Brick {
                    level: self.level,
                    grid: self.grids[i],
                    dims: self.dims[i],
                    data,
                    min: info.min,
                    max: info.max,
                    flags: info.flags,
                }
            })
            .collect()
    }
}

/// What the builder learned in its pass.
#[derive(Debug, Clone)]
pub struct Summary {
    /// Range of all non-NaN values (all components) at level 0; `[NaN, NaN]` if none.
    pub value_range: [f64; 2],
    /// Histogram of component 0 at level 0.
    pub histogram: Histogram1D,
    /// Value × gradient magnitude histogram of component 0 at level 1 (level 0 if it is the only one).
    pub histogram2d: Histogram2D,
    /// NaN voxels of component 0 at level 0.
    pub nan_count: u64,
    /// Infinite voxels of component 0 at level 0.
    pub inf_count: u64,
    /// Bricks produced over all levels.
    pub bricks: u64,
}

/// Errors of the pyramid builder; `E` is the sink's error.
#[derive(Debug, thiserror::Error)]
pub enum BuildError<E: std::error::Error + 'static> {
    /// The source failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The sink failed.
    #[error(transparent)]
    Sink(E),
    /// The plan was made for another volume.
    #[error("the plan is for {plan:?} voxels, the source has {source_dims:?}")]
    PlanMismatch {
        /// Level-0 dims of the plan.
        plan: [u64; 3],
        /// Dims of the source.
        source_dims: [u64; 3],
    },
    /// The sink returned from [`BrickSink::put_row`] without cutting a brick.
    #[error("the sink did not cut brick {index} of a row of level {level}")]
    Uncut {
        /// Level of the row.
        level: usize,
        /// Brick in the row (x fastest).
        index: usize,
    },
    /// The statistics thread failed ("stopped", "panicked").
    #[error("the statistics thread {0}")]
    Stats(&'static str),
    /// A stage of the pipeline stopped before the end (its own error is returned instead).
    #[error("the {0} stage stopped")]
    Stopped(&'static str),
}

/// Reads `src` once and pushes every brick of every level into `sink`.
///
/// `progress` is called with the number of level-0 slices consumed so far.
pub fn build<E: std::error::Error + Send + Sync + 'static>(
    src: &mut dyn VolumeSource,
    sink: &mut dyn BrickSink<Error = E>,
    plan: &Plan,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Summary, BuildError<E>> {
    let h = src.header();
    if h.dims != plan.levels()[0].dims {
        return Err(BuildError::PlanMismatch {
            plan: plan.levels()[0].dims,
            source_dims: h.dims,
        });
    }
    sink.begin(plan).map_err(BuildError::Sink)?;
    let summary = match h.voxel_type {
        VoxelType::U8 => build_typed::<u8, E>(src, sink, plan, progress),
        VoxelType::I8 => build_typed::<i8, E>(src, sink, plan, progress),
        VoxelType::U16 => build_typed::<u16, E>(src, sink, plan, progress),
        VoxelType::I16 => build_typed::<i16, E>(src, sink, plan, progress),
        VoxelType::U32 => build_typed::<u32, E>(src, sink, plan, progress),
        VoxelType::I32 => build_typed::<i32, E>(src, sink, plan, progress),
        VoxelType::U64 => build_typed::<u64, E>(src, sink, plan, progress),
        VoxelType::I64 => build_typed::<i64, E>(src, sink, plan, progress),
        VoxelType::F32 => build_typed::<f32, E>(src, sink, plan, progress),
        VoxelType::F64 => build_typed::<f64, E>(src, sink, plan, progress),
    }?;
    sink.finish(&summary).map_err(BuildError::Sink)?;
    Ok(summary)
}

/// One z-plane of a level: a window into a shared buffer (level-0 planes share the slab they
/// were read in, so no voxel is copied between the read and the brick cutter).
struct Plane<T> {
    buf: Arc<Slab<T>>,
    start: usize,
    len: usize,
}

/// The voxels behind one or more planes. A slab read from the source goes back to the reader
/// (through `back`) when its last plane is dropped, so slab memory is reused without being
/// zeroed again.
struct Slab<T> {
    v: Vec<T>,
    back: Option<std::sync::mpsc::SyncSender<Vec<T>>>,
}

impl<T> Drop for Slab<T> {
    fn drop(&mut self) {
        if let Some(back) = &self.back {
            let _ = back.try_send(std::mem::take(&mut self.v));
        }
    }
}

impl<T> Clone for Plane<T> {
    fn clone(&self) -> Self {
        Plane {
            buf: self.buf.clone(),
            start: self.start,
            len: self.len,
        }
    }
}

impl<T> std::ops::Deref for Plane<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.buf.v[self.start..self.start + self.len]
    }
}

struct LevelState<T> {
    dims: [u64; 3],
    /// The plan's brick grid of this level.
    grid: [u32; 3],
    halve_next: [bool; 3],
    ring: VecDeque<Plane<T>>,
    ring_z0: u64,
    next_row: u64,
    pending: Option<Plane<T>>,
}

/// What the pyramid thread needs besides the level states.
#[derive(Clone, Copy)]
struct Shape {
    layout: BrickLayout,
    filter: Filter,
    c: usize,
}

/// A row of bricks (same level and grid z) ready to be cut, sent from the pyramid thread to the
/// sink's thread: the planes it needs (shared with the ring, not copied) and where they sit.
/// While the sink cuts, checksums, compresses and writes it, the pyramid thread goes on reading,
/// downsampling and counting the next planes.
struct RowJob<T> {
    level: usize,
    k: u64,
    dims: [u64; 3],
    grid: [u32; 3],
    ring: Vec<Plane<T>>,
    ring_z0: u64,
}

/// Rows queued between the pyramid thread and the sink besides the one being cut: with it the
/// pipeline holds at most two rows of planes beyond the rings, whatever the depth.
const ROWS_IN_FLIGHT: usize = 1;

/// Exact level-0 value counts of 8/16-bit data, made by the brick cutter: key (mask, flip) and
/// the table (see `ValueHistogram::direct_key`).
type Counts = Option<((u64, u64), Vec<u64>)>;

/// What the sink's thread learns from the rows it cut.
struct Tally {
    bricks: u64,
    vmin: f64,
    vmax: f64,
}

/// Planes of one level that went out of use, kept for the next planes of that level (fresh
/// buffers cost a page fault per 4 KiB).
struct Pool<T> {
    back: std::sync::mpsc::SyncSender<Vec<T>>,
    spare: std::sync::mpsc::Receiver<Vec<T>>,
}

impl<T> Pool<T> {
    fn new(cap: usize) -> Pool<T> {
        let (back, spare) = std::sync::mpsc::sync_channel(cap);
        Pool { back, spare }
    }
}

/// Fewest values a parallel piece of a plane holds (downsampling, statistics): a smaller plane
/// is done on the calling thread, without a hand-off to the pool.
pub const PAR_MIN_VALUES: usize = 4096;

/// Largest volume (bytes) whose stages all run on the calling thread ([`build`]).
pub const INLINE_MAX_BYTES: u64 = 4 << 20;

/// Slices per read request: about 16 MiB worth, at least one.
/// `scope.spawn` with a thread name (seen in `perf`, `top -H` and core dumps).
fn spawn_named<'s, 'e, T: Send + 's>(
    scope: &'s std::thread::Scope<'s, 'e>,
    name: &str,
    f: impl FnOnce() -> T + Send + 's,
) -> std::thread::ScopedJoinHandle<'s, T> {
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn_scoped(scope, f)
        // as `scope.spawn` does when the system has no thread to give
        .unwrap_or_else(|e| panic!("failed to spawn thread {name}: {e}"))
}

fn slab_height(slice_bytes: u64, nz: u64) -> u64 {
    (volbrick_source::aligned::BULK_ALIGN / slice_bytes.max(1)).clamp(1, nz.max(1))
}

fn build_typed<T: Scalar, E: std::error::Error + Send + Sync + 'static>(
    src: &mut dyn VolumeSource,
    sink: &mut dyn BrickSink<Error = E>,
    plan: &Plan,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Summary, BuildError<E>> {
    let h = src.header().clone();
    let levels = plan.levels();
    let c = h.components as usize;
    let [nx, ny, nz] = h.dims;
    let (nxu, nyu) = (nx as usize, ny as usize);
    let plane_len = nxu * nyu * c;
    let states: Vec<LevelState<T>> = levels
        .iter()
        .enumerate()
        .map(|(l, p)| LevelState {
            dims: p.dims,
            grid: p.brick_grid,
            halve_next: plan.halves(l),
            ring: VecDeque::new(),
            ring_z0: 0,
            next_row: 0,
            pending: None,
        })
        .collect();
    let values = ValueHistogram::new(h.voxel_type, c);
    let shape = Shape {
        layout: plan.layout(),
        filter: plan.filter(),
        c,
    };
    let mut counts: Counts = values
        .direct_key()
        .filter(|_| (nx as u128) * (ny as u128) * (plan.layout().edge() as u128) < u32::MAX as u128)
        .map(|(m, f)| ((m, f), vec![0u64; m as usize + 1]));
    let mut tally = Tally {
        bricks: 0,
        vmin: f64::INFINITY,
        vmax: f64::NEG_INFINITY,
    };
    // The 1D histogram counts level 0; the 2D histogram (gradients need three planes and float
    // arithmetic per voxel) is computed on level 1, with level 1's spacing, when there is one.
    let l2d = if levels.len() > 1 { 1 } else { 0 };
    let d2 = levels[l2d].dims;
    let mut stats = StatsAccumulator::new(
        d2[0] as usize,
        d2[1] as usize,
        c,
        levels[l2d].spacing,
        !h.voxel_type.is_float(),
    );
    let mut values = values;
    let cutter_counts = counts.is_some();
    // Planes a level holds at once: its ring, the rows in flight, a pending plane and the
    // statistics queue.
    let held = (ROWS_IN_FLIGHT + 2)
        * (shape.layout.edge() as usize + 2 * shape.layout.ghost() as usize)
        + 8;
    let pools: Vec<Pool<T>> = (0..levels.len()).map(|_| Pool::new(held)).collect();

    let sb = h.slice_bytes();
    let hz = slab_height(sb, nz);
    // Four threads in a pipeline: a reader keeps one slab in flight; the pyramid thread makes
    // the planes of every level and hands each finished row of bricks on; this thread cuts,
    // checksums, compresses and writes rows (on the rayon pool) in the order they were made,
    // while the next row is read and downsampled; a statistics thread folds planes into the
    // histograms in z order.
    // A small volume (one slab of at most INLINE_MAX_BYTES) runs the same stages in the same
    // order on this thread, one after the other: a thread hand-off costs more than such a
    // volume's whole pyramid, and on a loaded machine each wake-up waits for a core.
    let inline = nz <= hz && (nz as u128) * (sb as u128) <= INLINE_MAX_BYTES as u128;
    // Inline, each queue holds all that its stage makes: the statistics' every plane sent (level
    // 0 and the statistics level: at most 2 × nz + 2), the rows every row of every level.
    let stats_queue = if inline { 2 * nz as usize + 2 } else { 4 };
    let rows_queue = if inline {
        levels.iter().map(|p| p.brick_grid[2] as usize).sum()
    } else {
        ROWS_IN_FLIGHT
    };
    let stats_out = std::thread::scope(|scope| -> Result<_, BuildError<E>> {
        let (stx, srx) = std::sync::mpsc::sync_channel::<(usize, Plane<T>)>(stats_queue);
        let stats_body = move || {
            let mut window: VecDeque<Vec<f32>> = VecDeque::new(); // planes z-1, z for gradients
            let mut spare: Option<Vec<f32>> = None; // the plane that left the window
            let mut z = 0usize;
            for (level, plane) in srx.iter() {
                let t = Instant::now();
                if level == 0 && !cutter_counts {
                    values.add(&plane);
                }
                if level != l2d {
                    phase(1, t);
                    continue;
                }
                window.push_back(stats.component0_into(&plane, spare.take().unwrap_or_default()));
                drop(plane);
                // Statistics for the previous plane, now that its upper neighbour exists.
                if window.len() == 3 {
                    stats.add_plane(&window[0], &window[1], &window[2], 1.0, 1.0);
                    spare = window.pop_front();
                } else if window.len() == 2 && z == 1 {
                    stats.add_plane(&window[0], &window[0], &window[1], 0.0, 1.0);
                }
                z += 1;
                phase(1, t);
            }
            // The last level-0 plane (or the only one).
            match window.len() {
                1 => stats.add_plane(&window[0], &window[0], &window[0], 0.0, 0.0),
                2 => stats.add_plane(&window[0], &window[1], &window[1], 1.0, 0.0),
                _ => {}
            }
            (values, stats.finish())
        };
        let (stats_thread, stats_inline) = if inline {
            (None, Some(stats_body))
        } else {
            (Some(spawn_named(scope, "vb-stats", stats_body)), None)
        };
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(u64, Vec<T>), SourceError>>(1);
        // A slab buffer goes back to the reader when no plane of it is held any more (`Slab`).
        let (back_tx, back_rx) = std::sync::mpsc::sync_channel::<Vec<T>>(4);
        let mut reader_body = move || {
            let mut z = 0;
            while z < nz {
                let z1 = (z + hz).min(nz);
                // Read straight into typed voxels: the source delivers little-endian bytes,
                // which on a little-endian host already are the values.
                let len = (z1 - z) as usize * plane_len;
                // A fresh buffer comes zeroed from the allocator (untouched pages of a large
                // one are not resident), so memory grows as the source fills it: a tiny
                // compressed file that claims a huge slab fails after a few pages, not after
                // the whole claim was written with zeros.
                let mut buf: Vec<T> = match back_rx.try_recv() {
                    Ok(mut b) => {
                        b.resize(len, T::zeroed());
                        b
                    }
                    Err(_) => bytemuck::zeroed_vec(len),
                };
                let r = src
                    .read_slab(z..z1, bytemuck::cast_slice_mut(&mut buf))
                    .map(|_| {
                        if cfg!(target_endian = "big") {
                            for v in buf.iter_mut() {
                                *v = T::from_le(bytemuck::bytes_of(v));
                            }
                        }
                        (z, buf)
                    });
                let failed = r.is_err();
                if tx.send(r).is_err() || failed {
                    return;
                }
                z = z1;
            }
        };
        // Inline, the one slab fits the reader's queue: read it now.
        let reader = if inline {
            reader_body();
            drop(reader_body); // closes the queue behind the slab
            None
        } else {
            Some(spawn_named(scope, "vb-read", reader_body))
        };
        let (jtx, jrx) = std::sync::mpsc::sync_channel::<RowJob<T>>(rows_queue);
        let pyramid_body = move || -> Result<u64, BuildError<E>> {
            let mut states = states;
            let mut done = 0u64;
            for msg in rx.iter() {
                let (z0, buf) = msg?;
                let nplanes = buf.len() / plane_len;
                let buf = Arc::new(Slab {
                    v: buf,
                    back: Some(back_tx.clone()),
                });
                for i in 0..nplanes {
                    let z = z0 + i as u64;
                    let t = Instant::now();
                    let plane = Plane {
                        buf: buf.clone(),
                        start: i * plane_len,
                        len: plane_len,
                    };
                    phase(0, t);
                    if stx.send((0, plane.clone())).is_err() {
                        return Err(BuildError::Stats("stopped"));
                    }
                    let out = Out {
                        stats: &stx,
                        stats_level: l2d,
                        rows: &jtx,
                        pools: &pools,
                    };
                    push_plane(&mut states, shape, 0, z, plane, &out)?;
                }
                done = z0 + nplanes as u64;
                drop(buf);
                progress(done);
            }
            Ok(done)
        };
        // Inline, every row is queued before the first is cut (the queue holds them all).
        let (pyramid, produced_inline) = if inline {
            (None, Some(pyramid_body()))
        } else {
            (Some(spawn_named(scope, "vb-pyramid", pyramid_body)), None)
        };
        let mut failed = None;
        for job in jrx.iter() {
            if let Err(e) = take_row(&job, shape, &mut *sink, &mut counts, &mut tally) {
                failed = Some(e);
                break;
            }
        }
        // Stops the pyramid thread if the sink failed (its next row finds no receiver).
        drop(jrx);
        let produced = match (pyramid, produced_inline) {
            (Some(p), _) => p.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            (None, Some(r)) => r,
            (None, None) => Err(BuildError::Stats("stopped")),
        };
        if let Some(reader) = reader {
            let _ = reader.join();
        }
        if let Some(e) = failed {
            return Err(e);
        }
        let done = produced?;
        let out = match (stats_thread, stats_inline) {
            (Some(t), _) => t.join().map_err(|_| BuildError::Stats("panicked"))?,
            (None, Some(body)) => body(),
            (None, None) => return Err(BuildError::Stats("stopped")),
        };
        if done != nz {
            return Err(BuildError::Source(SourceError::BadRequest(format!(
                "the reader stopped after {done} of {nz} slices"
            ))));
        }
        Ok(out)
    })?;
    let (mut values, histogram2d) = stats_out;
    if let Some((_, counts)) = &counts {
        values.add_table(counts);
    }
    let (histogram, nan_count, inf_count) = values.finish();
    if std::env::var_os("VOLBRICK_TIMINGS").is_some() {
        let n: Vec<String> = ["planes", "stats", "rows", "downsample"]
            .iter()
            .zip(&PHASE_NS)
            .map(|(k, v)| format!("{k} {:.3}s", v.load(Ordering::Relaxed) as f64 * 1e-9))
            .collect();
        eprintln!("timings: {}", n.join(", "));
    }
    let value_range = if tally.vmin <= tally.vmax {
        [tally.vmin, tally.vmax]
    } else {
        [f64::NAN, f64::NAN]
    };
    Ok(Summary {
        value_range,
        histogram,
        histogram2d,
        nan_count,
        inf_count,
        bricks: tally.bricks,
    })
}

/// Where the pyramid thread sends what it makes: planes for the statistics, rows for the sink,
/// and the level pools its planes come from.
struct Out<'a, T> {
    stats: &'a std::sync::mpsc::SyncSender<(usize, Plane<T>)>,
    stats_level: usize,
    rows: &'a std::sync::mpsc::SyncSender<RowJob<T>>,
    pools: &'a [Pool<T>],
}

/// Hands one row to the sink (on the sink's thread) and folds what cutting it learned.
fn take_row<T: Scalar, E: std::error::Error + Send + Sync + 'static>(
    job: &RowJob<T>,
    shape: Shape,
    sink: &mut dyn BrickSink<Error = E>,
    counts: &mut Counts,
    tally: &mut Tally,
) -> Result<(), BuildError<E>> {
    let t = Instant::now();
    let l = job.level;
    let (layout, c) = (shape.layout, shape.c);
    let key = if l == 0 {
        counts.as_ref().map(|(key, _)| *key)
    } else {
        None
    };
    let cut = move |idx: usize, out: &mut dyn BrickBytes, table: Option<&mut [u32]>| {
        cut_brick(job, layout, c, idx, out, table.zip(key))
    };
    let (gx, gy) = (job.grid[0], job.grid[1]);
    let k = job.k as u32;
    let grids: Vec<[u32; 3]> = (0..gy)
        .flat_map(|y| (0..gx).map(move |x| [x, y, k]))
        .collect();
    let dims = grids
        .iter()
        .map(|&at| layout.brick_dims(job.dims, at).map(|d| d as u32))
        .collect();
    let n = grids.len();
    let row = RowCut {
        level: l as u32,
        grids,
        dims,
        voxel_bytes: c * T::SIZE,
        cut: &cut,
        infos: (0..n).map(|_| std::sync::OnceLock::new()).collect(),
        table_len: key.map_or(0, |(mask, _)| mask as usize + 1),
        tables: std::sync::Mutex::new(Vec::new()),
    };
    sink.put_row(&row).map_err(BuildError::Sink)?;
    phase(2, t);
    let RowCut { infos, tables, .. } = row;
    let mut infos_done = Vec::with_capacity(n);
    for (idx, info) in infos.into_iter().enumerate() {
        match info.into_inner() {
            Some(i) => infos_done.push(i),
            None => {
                return Err(BuildError::Uncut {
                    level: l,
                    index: idx,
                })
            }
        }
    }
    if l == 0 {
        for br in &infos_done {
            for ch in 0..c {
                if !br.min[ch].is_nan() {
                    tally.vmin = tally.vmin.min(br.min[ch]);
                    tally.vmax = tally.vmax.max(br.max[ch]);
                }
            }
        }
    }
    if let Some((_, total)) = counts.as_mut().filter(|_| l == 0) {
        for t in tables.into_inner().unwrap_or_default() {
            for (a, &n) in total.iter_mut().zip(&t) {
                *a += n as u64;
            }
        }
    }
    tally.bricks += n as u64;
    Ok(())
}

/// Adds plane `z` to level `level`, sending finished brick rows on and feeding the next level.
fn push_plane<T: Scalar, E: std::error::Error + Send + Sync + 'static>(
    states: &mut [LevelState<T>],
    shape: Shape,
    level: usize,
    z: u64,
    plane: Plane<T>,
    out: &Out<'_, T>,
) -> Result<(), BuildError<E>> {
    let mut work = vec![(level, z, plane)];
    while let Some((l, z, plane)) = work.pop() {
        if l == out.stats_level && l != 0 && out.stats.send((l, plane.clone())).is_err() {
            return Err(BuildError::Stats("stopped"));
        }
        let b = shape.layout.edge();
        let g = shape.layout.ghost() as u64;
        let st = &mut states[l];
        let [nx, ny, nz] = st.dims;
        debug_assert_eq!(st.ring_z0 + st.ring.len() as u64, z);
        st.ring.push_back(plane.clone());
        loop {
            let k = st.next_row;
            if k >= st.grid[2] as u64 {
                break;
            }
            let need_end = ((k + 1) * b + g).min(nz);
            if z + 1 < need_end {
                break;
            }
            let job = RowJob {
                level: l,
                k,
                dims: st.dims,
                grid: st.grid,
                ring: st.ring.iter().cloned().collect(),
                ring_z0: st.ring_z0,
            };
            if out.rows.send(job).is_err() {
                return Err(BuildError::Stopped("sink"));
            }
            st.next_row += 1;
            let keep_from = ((k + 1) * b).saturating_sub(g);
            while st.ring_z0 < keep_from && !st.ring.is_empty() {
                st.ring.pop_front();
                st.ring_z0 += 1;
            }
        }
        let t = Instant::now();
        if l + 1 < states.len() {
            let hn = states[l].halve_next;
            // The planes that make the next level's plane: this one alone, or (z halved) the
            // pending even plane and this odd one; an even plane with a partner to come waits.
            let (first, zn) = if !hn[2] {
                (None, z)
            } else if z % 2 == 0 && z + 1 < nz {
                states[l].pending = Some(plane);
                phase(3, t);
                continue;
            } else if z % 2 == 1 {
                let first = states[l].pending.take().expect("pending plane of a z pair");
                (Some(first), z / 2)
            } else {
                (None, z / 2)
            };
            let inputs: Vec<&[T]> = first.as_deref().into_iter().chain([&plane[..]]).collect();
            let pool = &out.pools[l + 1];
            let v = downsample::downsample_plane_into(
                shape.filter,
                &inputs,
                nx as usize,
                ny as usize,
                shape.c,
                hn[0],
                hn[1],
                pool.spare.try_recv().unwrap_or_default(),
                false,
            );
            let len = v.len();
            let next = Plane {
                buf: Arc::new(Slab {
                    v,
                    back: Some(pool.back.clone()),
                }),
                start: 0,
                len,
            };
            work.push((l + 1, zn, next));
        }
        phase(3, t);
    }
    Ok(())
}
/// Cuts brick `idx` of row `st` out of its planes into `out`: the
/// voxels as little-endian bytes, x fastest, ghosts clamped to the edge. The brick's range, its
/// NaN/Inf flags and (floats) whether it is constant are folded in as each row segment is
/// copied, and with `count` (level 0 of 8/16-bit data: a table and its key) its core voxels are
/// counted.
fn cut_brick<T: Scalar>(
    st: &RowJob<T>,
    layout: BrickLayout,
    c: usize,
    idx: usize,
    out: &mut dyn BrickBytes,
    mut count: Option<(&mut [u32], (u64, u64))>,
) -> BrickInfo {
    let b = layout.edge();
    let g = layout.ghost() as i64;
    let [nx, ny, nz] = st.dims;
    let (grid, k) = (st.grid, st.k);
    let i = (idx % grid[0] as usize) as u64;
    let j = (idx / grid[0] as usize) as u64;
    let at = [i as u32, j as u32, k as u32];
    let (core, dims) = (
        layout.core_dims(st.dims, at),
        layout.brick_dims(st.dims, at),
    );
    let mut range = Range::new(st.ring[0][0]);
    // Floats: whether every stored voxel has the bit pattern of the first one. The clamped
    // ghosts repeat voxels of the row interiors, so checking the interiors covers them.
    let vb = c * T::SIZE;
    let mut first: Option<Vec<u8>> = None;
    let mut same = true;
    let xstart = i as i64 * b as i64 - g;
    let xend = xstart + dims[0] as i64;
    let left = (-xstart).max(0) as usize;
    let right = (xend - nx as i64).max(0) as usize;
    let (ia, ib) = (xstart.max(0) as usize, xend.min(nx as i64) as usize);
    for lz in 0..dims[2] as i64 {
        let z = (k as i64 * b as i64 - g + lz).clamp(0, nz as i64 - 1) as u64;
        let plane = &st.ring[(z - st.ring_z0) as usize];
        for ly in 0..dims[1] as i64 {
            let y = (j as i64 * b as i64 - g + ly).clamp(0, ny as i64 - 1) as usize;
            let row = &plane[y * nx as usize * c..(y + 1) * nx as usize * c];
            for _ in 0..left {
                put_le_slice(&row[..c], out);
            }
            let seg = &row[ia * c..ib * c];
            T::fold_range(seg, c, &mut range);
            put_le_slice(seg, out);
            if !T::RANGE_DECIDES_CONSTANT && same {
                let bytes: &[u8] = bytemuck::cast_slice(seg);
                let f = first.get_or_insert_with(|| bytes[..vb].to_vec());
                same = bytes.chunks_exact(vb).all(|v| v == &f[..]);
            }
            let core_row = lz >= g && lz < g + core[2] as i64 && ly >= g && ly < g + core[1] as i64;
            if let (true, Some((t, (mask, flip)))) = (core_row, count.as_mut()) {
                let (mask, flip) = (*mask, *flip);
                let x0 = (i * b) as usize;
                let core_vals = &row[x0 * c..(x0 + core[0] as usize) * c];
                if c == 1 {
                    for v in core_vals {
                        t[((v.bits() & mask) ^ flip) as usize] += 1;
                    }
                } else {
                    for v in core_vals.iter().step_by(c) {
                        t[((v.bits() & mask) ^ flip) as usize] += 1;
                    }
                }
            }
            for _ in 0..right {
                put_le_slice(&row[(nx as usize - 1) * c..], out);
            }
        }
    }
    let (min, max) = range.to_f64(c);
    let same_range = (0..c).all(|ch| T::total_cmp(&range.lo[ch], &range.hi[ch]).is_eq());
    let constant = if T::RANGE_DECIDES_CONSTANT {
        same_range && (0..c).all(|ch| range.seen[ch])
    } else {
        same
    };
    BrickInfo {
        min,
        max,
        flags: BrickFlags {
            constant,
            has_nan: range.flags & scalar::HAS_NAN != 0,
            has_inf: range.flags & scalar::HAS_INF != 0,
        },
    }
}

/// Appends `vals` as little-endian bytes (no conversion on little-endian hosts).
#[inline]
fn put_le_slice<T: Scalar>(vals: &[T], out: &mut dyn BrickBytes) {
    if cfg!(target_endian = "little") {
        out.put(bytemuck::cast_slice(vals));
    } else {
        let mut tmp = vec![0u8; vals.len() * T::SIZE];
        for (v, o) in vals.iter().zip(tmp.chunks_exact_mut(T::SIZE)) {
            v.put_le(o);
        }
        out.put(&tmp);
    }
}
