//! Trilinear sampling of one level from its resident bricks (ghost layer makes every sample and
//! every central difference local to one brick; no seams at brick boundaries).

use super::geometry::{mat_vec, LevelGeom, V3};
use std::sync::Arc;

/// One resident brick: component-0 voxels incl. ghost, and its dims.
#[derive(Debug, Clone)]
pub struct BrickData {
    /// Voxels, x fastest.
    pub voxels: Arc<[f32]>,
    /// Dims incl. ghost.
    pub dims: [usize; 3],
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
            let i = (p[a].clamp(0.0, (n - 1) as f64).floor() as i64).clamp(0, n - 1);
            i / self.b
        })
    }

    /// Whether the brick holding `p` is resident.
    pub fn resident(&self, p: V3) -> bool {
        self.bricks[self.brick_index(self.brick_of(p))].is_some()
    }

    /// Trilinear sample at continuous index `p` (voxel centres at integers; clamped to the volume
    /// like the ghost layer). `None` when the brick is not resident (skipped as empty).
    /// NaN when any voxel with non-zero weight is NaN.
    #[inline]
    pub fn sample(&self, p: V3) -> Option<f32> {
        let mut i0 = [0i64; 3];
        let mut f = [0f32; 3];
        let mut g = [0i64; 3];
        for a in 0..3 {
            let n = self.geom.dims[a] as i64;
            let pc = p[a].clamp(0.0, (n - 1) as f64);
            let fl = (pc.floor() as i64).clamp(0, n - 1);
            f[a] = (pc - fl as f64) as f32;
            g[a] = match self.shift {
                Some(sh) => fl >> sh,
                None => fl / self.b,
            };
            i0[a] = fl - g[a] * self.b + self.ghost;
        }
        let br = self.bricks[self.brick_index(g)].as_ref()?;
        let [dx, dy, _] = br.dims;
        let v = &br.voxels;
        let base = i0[0] as usize + dx * (i0[1] as usize + dy * i0[2] as usize);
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
        Some(lerp(c0, c1, f[2]))
    }

    /// Nearest-voxel sample (ties round half up).
    pub fn sample_nearest(&self, p: V3) -> Option<f32> {
        let q: V3 = std::array::from_fn(|a| (p[a] + 0.5).floor());
        self.sample(q)
    }

    /// World-space gradient by central differences of one voxel in index space. Missing bricks
    /// count as 0 contribution (their samples are `None`), NaN samples give a zero gradient.
    pub fn gradient(&self, p: V3) -> V3 {
        let mut gi = [0.0f64; 3];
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
