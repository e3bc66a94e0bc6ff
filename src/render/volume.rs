//! Trilinear sampling of one level from its resident bricks (ghost layer makes every sample and
//! every central difference local to one brick; no seams at brick boundaries).

use super::geometry::{mat_vec, LevelGeom, V3};
use std::sync::Arc;

/// Edge of the cells (in core voxels) whose value ranges drive skipping inside a brick.
pub const CELL: i64 = 8;

/// One resident brick: component-0 voxels incl. ghost, its dims, and the value range of every
/// 8³ cell of its core over the cell's trilinear support (the cell plus one voxel up).
#[derive(Debug, Clone)]
pub struct BrickData {
    /// Voxels, x fastest.
    pub voxels: Arc<[f32]>,
    /// Dims incl. ghost.
    pub dims: [usize; 3],
    /// Per cell `[min, max]` (NaN ignored; all-NaN → `[+inf, −inf]`), x fastest.
    pub cells: Arc<[[f32; 2]]>,
    /// Cells per axis.
    pub cgrid: [usize; 3],
}

impl BrickData {
    /// Wraps decoded voxels and computes the cell ranges.
    pub fn new(voxels: Vec<f32>, dims: [usize; 3], ghost: usize) -> BrickData {
        let c = CELL as usize;
        let core: [usize; 3] = std::array::from_fn(|a| dims[a].saturating_sub(2 * ghost).max(1));
        let cgrid: [usize; 3] = std::array::from_fn(|a| core[a].div_ceil(c));
        let mut cells = vec![[f32::INFINITY, f32::NEG_INFINITY]; cgrid[0] * cgrid[1] * cgrid[2]];
        for cz in 0..cgrid[2] {
            for cy in 0..cgrid[1] {
                for cx in 0..cgrid[0] {
                    let cc = [cx, cy, cz];
                    let lo: [usize; 3] = std::array::from_fn(|a| ghost + cc[a] * c);
                    let hi: [usize; 3] = std::array::from_fn(|a| (lo[a] + c + 1).min(dims[a]));
                    let mut mn = f32::INFINITY;
                    let mut mx = f32::NEG_INFINITY;
                    for z in lo[2]..hi[2] {
                        for y in lo[1]..hi[1] {
                            let row = (y + dims[1] * z) * dims[0];
                            for &v in &voxels[row + lo[0]..row + hi[0]] {
                                if !v.is_nan() {
                                    mn = mn.min(v);
                                    mx = mx.max(v);
                                }
                            }
                        }
                    }
                    cells[cx + cgrid[0] * (cy + cgrid[1] * cz)] = [mn, mx];
                }
            }
        }
        BrickData {
            voxels: Arc::from(voxels),
            dims,
            cells: Arc::from(cells),
            cgrid,
        }
    }
}

/// Where a sample falls: brick index, local voxel of the lower stencil corner, fractions.
#[derive(Debug, Clone, Copy)]
pub struct Loc {
    /// Index into `bricks`.
    pub brick: usize,
    /// Local (ghost-inclusive) index of the stencil's lower corner.
    pub i0: [usize; 3],
    /// Trilinear fractions.
    pub f: [f32; 3],
}

/// Read-only view of a level for one frame: the bricks that the frame needs (others `None`).
pub struct LevelView {
    /// Geometry of the level.
    pub geom: LevelGeom,
    /// Brick core edge.
    pub b: i64,
    /// Ghost width.
    pub ghost: i64,
    /// log2(b) when b is a power of two (brick lookup by shift), else `None`.
    pub shift: Option<u32>,
    /// Brick grid.
    pub grid: [u32; 3],
    /// Resident bricks, x fastest over the grid.
    pub bricks: Vec<Option<BrickData>>,
    /// Per brick, per cell: true when no sample in the cell can contribute this frame (empty
    /// vectors: no cell skipping).
    pub empty_cells: Vec<Vec<bool>>,
}

impl LevelView {
    /// Index of brick `g` in `bricks`.
    pub fn brick_index(&self, g: [i64; 3]) -> usize {
        (g[0] + self.grid[0] as i64 * (g[1] + self.grid[1] as i64 * g[2])) as usize
    }

    /// Brick grid position holding continuous index `p` (after clamping to the voxel centres).
    pub fn brick_of(&self, p: V3) -> [i64; 3] {
        std::array::from_fn(|a| {
            let n = self.geom.dims[a] as i64;
            let i = (p[a].clamp(0.0, (n - 1) as f64) as i64).clamp(0, n - 1);
            i / self.b
        })
    }

    /// Whether the brick holding `p` is resident.
    pub fn resident(&self, p: V3) -> bool {
        self.bricks[self.brick_index(self.brick_of(p))].is_some()
    }

    /// Locates continuous index `p` (clamped to the voxel centres like the ghost layer); `None`
    /// when its brick is not resident.
    #[inline(always)]
    pub fn locate(&self, p: V3) -> Option<Loc> {
        let mut i0 = [0usize; 3];
        let mut f = [0f32; 3];
        let mut g = [0i64; 3];
        for a in 0..3 {
            let n = self.geom.dims[a] as i64;
            let pc = p[a].clamp(0.0, (n - 1) as f64);
            // pc ≥ 0, so truncation is floor
            let fl = (pc as i64).min(n - 1);
            f[a] = (pc - fl as f64) as f32;
            g[a] = match self.shift {
                Some(sh) => fl >> sh,
                None => fl / self.b,
            };
            i0[a] = (fl - g[a] * self.b + self.ghost) as usize;
        }
        let brick = self.brick_index(g);
        self.bricks[brick].as_ref()?;
        Some(Loc { brick, i0, f })
    }

    /// True when the cell holding `loc` cannot contribute this frame.
    #[inline(always)]
    pub fn cell_empty(&self, loc: &Loc) -> bool {
        let e = &self.empty_cells[loc.brick];
        if e.is_empty() {
            return false;
        }
        let Some(br) = self.bricks[loc.brick].as_ref() else {
            return false;
        };
        let g = self.ghost as usize;
        let c = CELL as usize;
        let cc: [usize; 3] = std::array::from_fn(|a| (loc.i0[a] - g) / c);
        e[cc[0] + br.cgrid[0] * (cc[1] + br.cgrid[1] * cc[2])]
    }

    /// Index-space box of continuous positions that map into the cell of `p` (infinite on the
    /// volume's outer sides, where clamping extends it).
    pub fn cell_box(&self, p: V3) -> (V3, V3) {
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for a in 0..3 {
            let n = self.geom.dims[a] as i64;
            let fl = (p[a].clamp(0.0, (n - 1) as f64) as i64).min(n - 1);
            let bs = (fl / self.b) * self.b;
            let cs = bs + ((fl - bs) / CELL) * CELL;
            let ce = (cs + CELL).min(bs + self.b);
            lo[a] = if cs == 0 { -1e30 } else { cs as f64 };
            hi[a] = if ce >= n { 1e30 } else { ce as f64 };
        }
        (lo, hi)
    }

    /// Trilinear interpolation at a located position.
    #[inline(always)]
    pub fn interp(&self, loc: &Loc) -> f32 {
        let Some(br) = self.bricks[loc.brick].as_ref() else {
            return f32::NAN;
        };
        let [dx, dy, _] = br.dims;
        let v = &br.voxels;
        let f = loc.f;
        let base = loc.i0[0] + dx * (loc.i0[1] + dy * loc.i0[2]);
        let sx = 1usize;
        let sy = dx;
        let sz = dx * dy;
        #[inline]
        fn lerp(a: f32, b: f32, t: f32) -> f32 {
            if t == 0.0 {
                a
            } else {
                a * (1.0 - t) + b * t
            }
        }
        let c00 = lerp(v[base], v[base + sx], f[0]);
        let c10 = lerp(v[base + sy], v[base + sy + sx], f[0]);
        let c01 = lerp(v[base + sz], v[base + sz + sx], f[0]);
        let c11 = lerp(v[base + sz + sy], v[base + sz + sy + sx], f[0]);
        let c0 = lerp(c00, c10, f[1]);
        let c1 = lerp(c01, c11, f[1]);
        lerp(c0, c1, f[2])
    }

    /// Trilinear sample at continuous index `p` (voxel centres at integers; clamped to the volume
    /// like the ghost layer). `None` when the brick is not resident (skipped as empty).
    /// NaN when any voxel with non-zero weight is NaN.
    #[inline]
    pub fn sample(&self, p: V3) -> Option<f32> {
        let loc = self.locate(p)?;
        Some(self.interp(&loc))
    }

    /// Nearest-voxel sample (ties round half up).
    pub fn sample_nearest(&self, p: V3) -> Option<f32> {
        let q: V3 = std::array::from_fn(|a| (p[a] + 0.5).floor());
        self.sample(q)
    }

    /// World-space gradient by central differences of one voxel in index space (clamped at the
    /// volume border like the ghost layer). With ghost ≥ 2 the whole stencil is read from the
    /// brick holding `p`; otherwise neighbours are looked up, and missing ones give a zero
    /// component. NaN samples give a zero component.
    pub fn gradient(&self, p: V3) -> V3 {
        let mut gi = [0.0f64; 3];
        if self.ghost >= 2 {
            if let Some(loc) = self.locate(p) {
                for (a, g) in gi.iter_mut().enumerate() {
                    let mut hi = loc;
                    let mut lo = loc;
                    hi.i0[a] += 1;
                    lo.i0[a] -= 1;
                    let d = (self.interp(&hi) as f64 - self.interp(&lo) as f64) * 0.5;
                    if d.is_finite() {
                        *g = d;
                    }
                }
                return mat_vec(&self.geom.grad_to_world, gi);
            }
        }
        for (a, g) in gi.iter_mut().enumerate() {
            let mut hi = p;
            let mut lo = p;
            hi[a] += 1.0;
            lo[a] -= 1.0;
            let (Some(fh), Some(fl)) = (self.sample(hi), self.sample(lo)) else {
                continue;
            };
            let d = (fh as f64 - fl as f64) * 0.5;
            if d.is_finite() {
                *g = d;
            }
        }
        mat_vec(&self.geom.grad_to_world, gi)
    }
}
