//! The renderer's view of a bricked volume: [`BrickSource`], implemented by the container reader
//! and by [`MemoryVolume`] (an in-memory bricked pyramid used by tests and synthetic scenes).

use super::RenderError;
use std::sync::Arc;

/// Component-0 voxels of one brick (ghost layer included, x fastest) in the type the sampler
/// reads directly: u8/u16/i16 volumes stay in their own type (each value converts to f32
/// exactly, so samples equal those of an f32 copy at a half or a quarter of the memory); every
/// other type is converted to f32.
#[derive(Debug, Clone)]
pub enum Voxels {
    /// Unsigned 8-bit.
    U8(Arc<Vec<u8>>),
    /// Unsigned 16-bit.
    U16(Arc<Vec<u16>>),
    /// Signed 16-bit.
    I16(Arc<Vec<i16>>),
    /// 32-bit float (also the conversion target of every other type).
    F32(Arc<Vec<f32>>),
}

impl Voxels {
    /// Number of voxels.
    pub fn len(&self) -> usize {
        match self {
            Voxels::U8(v) => v.len(),
            Voxels::U16(v) => v.len(),
            Voxels::I16(v) => v.len(),
            Voxels::F32(v) => v.len(),
        }
    }
    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        let per = match self {
            Voxels::U8(_) => 1,
            Voxels::U16(_) | Voxels::I16(_) => 2,
            Voxels::F32(_) => 4,
        };
        self.len() as u64 * per
    }
}

pub use crate::pyramid::{Histogram1D, Histogram2D, Level as LevelInfo};

/// Everything the renderer needs to know about a volume before reading bricks.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeInfo {
    /// Level-0 dims.
    pub dims: [u64; 3],
    /// 3×3 direction, row-major, column j = axis j.
    pub direction: [f64; 9],
    /// Value range of component 0 (NaN excluded).
    pub value_range: [f64; 2],
    /// Core edge of a brick.
    pub brick_size: u32,
    /// Ghost voxels on each side of a brick.
    pub ghost: u32,
    /// Levels, finest first.
    pub levels: Vec<LevelInfo>,
    /// Level-0 histogram, if known.
    pub histogram: Option<Histogram1D>,
    /// 2D histogram, if known.
    pub histogram2d: Option<Histogram2D>,
}

/// Per-brick metadata (component 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrickMeta {
    /// Minimum of the core voxels (NaN excluded).
    pub min: f64,
    /// Maximum of the core voxels (NaN excluded).
    pub max: f64,
    /// True when some voxel is NaN.
    pub has_nan: bool,
    /// Bytes the source reads for this brick (stored length).
    pub stored_bytes: u64,
}

/// Random access to bricks of a multiresolution volume. Thread-safe: bricks are read in parallel.
pub trait BrickSource: Sync {
    /// Volume description.
    fn info(&self) -> &VolumeInfo;
    /// Metadata of brick `grid` of `level`, `None` when out of range.
    fn brick_meta(&self, level: usize, grid: [u32; 3]) -> Option<BrickMeta>;
    /// Component 0 of the brick as f32, x fastest, including the ghost layer, with the dims
    /// [`brick_dims`] gives.
    fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<f32>, RenderError>;
    /// The same voxels as [`BrickSource::read_brick`] in the type the renderer keeps resident
    /// (default: the f32 conversion).
    fn read_voxels(&self, level: usize, grid: [u32; 3]) -> Result<Voxels, RenderError> {
        Ok(Voxels::F32(Arc::new(self.read_brick(level, grid)?)))
    }
    /// Bytes per voxel that [`BrickSource::read_voxels`] keeps resident (cache accounting).
    fn resident_voxel_bytes(&self) -> u64 {
        4
    }
}

/// Voxel dims (incl. ghost) of brick `grid` on a level of `dims`.
pub fn brick_dims(dims: [u64; 3], b: u32, ghost: u32, grid: [u32; 3]) -> [u64; 3] {
    let b = b as u64;
    let mut out = [0; 3];
    for a in 0..3 {
        let start = grid[a] as u64 * b;
        let core = (dims[a].saturating_sub(start)).min(b);
        out[a] = core + 2 * ghost as u64;
    }
    out
}

/// A bricked pyramid held in memory (component 0 as f32): test scenes and synthetic volumes.
/// Levels halve every axis longer than 1 (ceil) with the exact mean of existing voxels.
pub struct MemoryVolume {
    info: VolumeInfo,
    /// Dense voxels of each level.
    data: Vec<Vec<f32>>,
    /// Per level, per brick (x fastest): metadata.
    meta: Vec<Vec<BrickMeta>>,
}

impl MemoryVolume {
    /// Builds from dense level-0 voxels (x fastest). `levels` caps the pyramid depth (≥ 1).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dims: [u64; 3],
        voxels: Vec<f32>,
        spacing: [f64; 3],
        origin: [f64; 3],
        direction: [f64; 9],
        brick_size: u32,
        max_levels: usize,
    ) -> Result<MemoryVolume, RenderError> {
        let n = dims
            .iter()
            .try_fold(1u64, |a, &d| a.checked_mul(d))
            .ok_or_else(|| RenderError::Invalid("memory volume dims overflow".into()))?;
        if n as usize != voxels.len() || n == 0 || brick_size == 0 {
            return Err(RenderError::Invalid(
                "memory volume: voxel count does not match dims".into(),
            ));
        }
        let ghost = 2u32;
        let mut levels = Vec::new();
        let mut data = vec![voxels];
        let mut ldims = vec![dims];
        let mut lsp = vec![spacing];
        let mut lor = vec![origin];
        while levels.len() + 1 < max_levels.max(1) {
            let d = *ldims.last().unwrap_or(&dims);
            if d.iter().all(|&x| x <= 1) {
                break;
            }
            let (nd, nv) = downsample(d, data.last().map(|v| v.as_slice()).unwrap_or(&[]));
            let sp = *lsp.last().unwrap_or(&spacing);
            let nsp: [f64; 3] = std::array::from_fn(|a| if d[a] > 1 { sp[a] * 2.0 } else { sp[a] });
            // first voxel centre of the new level = mean of the first 2 centres of the old one
            let o = *lor.last().unwrap_or(&origin);
            let shift: [f64; 3] = std::array::from_fn(|a| if d[a] > 1 { 0.5 * sp[a] } else { 0.0 });
            let off = super::geometry::mat_vec(&direction, shift);
            let no = super::geometry::add(o, off);
            data.push(nv);
            ldims.push(nd);
            lsp.push(nsp);
            lor.push(no);
            levels.push(());
        }
        let mut infos = Vec::new();
        let mut meta = Vec::new();
        for l in 0..data.len() {
            let d = ldims[l];
            let grid: [u32; 3] = std::array::from_fn(|a| d[a].div_ceil(brick_size as u64) as u32);
            let first_brick = infos
                .last()
                .map_or(0, |p: &LevelInfo| p.first_brick + p.brick_count());
            infos.push(LevelInfo {
                dims: d,
                spacing: lsp[l],
                origin: lor[l],
                factor: [1 << l; 3],
                brick_grid: grid,
                first_brick,
            });
            let mut m = Vec::new();
            for k in 0..grid[2] {
                for j in 0..grid[1] {
                    for i in 0..grid[0] {
                        m.push(core_meta(&data[l], d, brick_size, [i, j, k]));
                    }
                }
            }
            meta.push(m);
        }
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for &v in &data[0] {
            if !v.is_nan() {
                lo = lo.min(v as f64);
                hi = hi.max(v as f64);
            }
        }
        if lo > hi {
            lo = 0.0;
            hi = 0.0;
        }
        let mut info = VolumeInfo {
            dims,
            direction,
            value_range: [lo, hi],
            brick_size,
            ghost,
            levels: infos,
            histogram: None,
            histogram2d: None,
        };
        let (h1, h2) = histograms(&data[0], dims, spacing, [lo, hi]);
        info.histogram = Some(h1);
        info.histogram2d = Some(h2);
        Ok(MemoryVolume { info, data, meta })
    }

    /// Dense voxels of a level.
    pub fn level_voxels(&self, level: usize) -> &[f32] {
        &self.data[level]
    }
}

fn downsample(d: [u64; 3], v: &[f32]) -> ([u64; 3], Vec<f32>) {
    let f: [u64; 3] = std::array::from_fn(|a| if d[a] > 1 { 2 } else { 1 });
    let nd: [u64; 3] = std::array::from_fn(|a| d[a].div_ceil(f[a]));
    let mut out = Vec::with_capacity((nd[0] * nd[1] * nd[2]) as usize);
    for z in 0..nd[2] {
        for y in 0..nd[1] {
            for x in 0..nd[0] {
                let mut s = 0.0f64;
                let mut c = 0u32;
                for dz in 0..f[2] {
                    for dy in 0..f[1] {
                        for dx in 0..f[0] {
                            let (sx, sy, sz) = (x * f[0] + dx, y * f[1] + dy, z * f[2] + dz);
                            if sx < d[0] && sy < d[1] && sz < d[2] {
                                s += v[(sx + d[0] * (sy + d[1] * sz)) as usize] as f64;
                                c += 1;
                            }
                        }
                    }
                }
                out.push((s / c as f64) as f32);
            }
        }
    }
    (nd, out)
}

fn core_meta(v: &[f32], d: [u64; 3], b: u32, g: [u32; 3]) -> BrickMeta {
    let b = b as u64;
    let lo: [u64; 3] = std::array::from_fn(|a| g[a] as u64 * b);
    let hi: [u64; 3] = std::array::from_fn(|a| ((g[a] as u64 + 1) * b).min(d[a]));
    let mut mn = f64::INFINITY;
    let mut mx = f64::NEG_INFINITY;
    let mut nan = false;
    for z in lo[2]..hi[2] {
        for y in lo[1]..hi[1] {
            for x in lo[0]..hi[0] {
                let x = v[(x + d[0] * (y + d[1] * z)) as usize];
                if x.is_nan() {
                    nan = true;
                } else {
                    mn = mn.min(x as f64);
                    mx = mx.max(x as f64);
                }
            }
        }
    }
    let bd = brick_dims(d, b as u32, 2, g);
    BrickMeta {
        min: mn,
        max: mx,
        has_nan: nan,
        stored_bytes: bd[0] * bd[1] * bd[2] * 4,
    }
}

/// Computes the 1D (256 bins) and 2D (128×64 bins) histograms the way the container does:
/// central-difference gradient magnitude in world units (axis-aligned spacing).
fn histograms(v: &[f32], d: [u64; 3], sp: [f64; 3], range: [f64; 2]) -> (Histogram1D, Histogram2D) {
    let nb = 256usize;
    let mut h1 = vec![0u64; nb];
    let w = (range[1] - range[0]).max(f64::MIN_POSITIVE);
    let at = |x: i64, y: i64, z: i64| -> f64 {
        let c = |q: i64, n: u64| q.clamp(0, n as i64 - 1) as u64;
        v[(c(x, d[0]) + d[0] * (c(y, d[1]) + d[1] * c(z, d[2]))) as usize] as f64
    };
    let mut grads = Vec::with_capacity(v.len());
    let mut gmax = 0.0f64;
    for z in 0..d[2] as i64 {
        for y in 0..d[1] as i64 {
            for x in 0..d[0] as i64 {
                let val = at(x, y, z);
                if val.is_nan() {
                    grads.push(f64::NAN);
                    continue;
                }
                let bin = (((val - range[0]) / w * nb as f64) as usize).min(nb - 1);
                h1[bin] += 1;
                let gx = (at(x + 1, y, z) - at(x - 1, y, z)) / (2.0 * sp[0]);
                let gy = (at(x, y + 1, z) - at(x, y - 1, z)) / (2.0 * sp[1]);
                let gz = (at(x, y, z + 1) - at(x, y, z - 1)) / (2.0 * sp[2]);
                let g = (gx * gx + gy * gy + gz * gz).sqrt();
                if g.is_finite() {
                    gmax = gmax.max(g);
                }
                grads.push(g);
            }
        }
    }
    let bins = [128u32, 64u32];
    let mut h2 = vec![0u64; (bins[0] * bins[1]) as usize];
    let gw = gmax.max(f64::MIN_POSITIVE);
    for (i, &g) in grads.iter().enumerate() {
        let val = v[i] as f64;
        if !g.is_finite() || val.is_nan() {
            continue;
        }
        let bv = (((val - range[0]) / w * bins[0] as f64) as usize).min(bins[0] as usize - 1);
        let bg = ((g / gw * bins[1] as f64) as usize).min(bins[1] as usize - 1);
        h2[bv + bins[0] as usize * bg] += 1;
    }
    (
        Histogram1D { range, counts: h1 },
        Histogram2D {
            value_range: range,
            grad_range: [0.0, gmax],
            bins,
            counts: h2,
        },
    )
}

impl BrickSource for MemoryVolume {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }
    fn brick_meta(&self, level: usize, grid: [u32; 3]) -> Option<BrickMeta> {
        let li = self.info.levels.get(level)?;
        let g = li.brick_grid;
        if (0..3).any(|a| grid[a] >= g[a]) {
            return None;
        }
        let i = grid[0] as usize
            + g[0] as usize * (grid[1] as usize + g[1] as usize * grid[2] as usize);
        self.meta[level].get(i).copied()
    }
    fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<f32>, RenderError> {
        let li = self
            .info
            .levels
            .get(level)
            .ok_or_else(|| RenderError::Invalid(format!("no level {level}")))?;
        let d = li.dims;
        let b = self.info.brick_size as i64;
        let g = self.info.ghost as i64;
        let bd = brick_dims(d, self.info.brick_size, self.info.ghost, grid);
        let v = &self.data[level];
        let mut out = Vec::with_capacity((bd[0] * bd[1] * bd[2]) as usize);
        let c = |q: i64, n: u64| q.clamp(0, n as i64 - 1) as u64;
        for lz in 0..bd[2] as i64 {
            let z = c(grid[2] as i64 * b - g + lz, d[2]);
            for ly in 0..bd[1] as i64 {
                let y = c(grid[1] as i64 * b - g + ly, d[1]);
                for lx in 0..bd[0] as i64 {
                    let x = c(grid[0] as i64 * b - g + lx, d[0]);
                    out.push(v[(x + d[0] * (y + d[1] * z)) as usize]);
                }
            }
        }
        Ok(out)
    }
}
