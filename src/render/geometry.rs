//! Small vector/matrix helpers and the world ↔ voxel-index mapping of one pyramid level.

/// A 3-vector of f64.
pub type V3 = [f64; 3];

/// a + b
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// a − b
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// s·a
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// a · b
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// a × b
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// |a|
pub fn length(a: V3) -> f64 {
    dot(a, a).sqrt()
}
/// a / |a|, or `None` for a (near) zero vector or non-finite input.
pub fn normalize(a: V3) -> Option<V3> {
    let l = length(a);
    if l.is_finite() && l > 1e-300 {
        Some(scale(a, 1.0 / l))
    } else {
        None
    }
}

/// Row-major 3×3 matrix times vector.
pub fn mat_vec(m: &[f64; 9], v: V3) -> V3 {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

/// Transpose of a row-major 3×3 matrix.
pub fn transpose(m: &[f64; 9]) -> [f64; 9] {
    [m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]
}

/// Inverse of a row-major 3×3 matrix, `None` when (nearly) singular: the one test every
/// reader, `convert` and `verify` apply too ([`volbrick_source::geometry::invert`]).
pub use volbrick_source::geometry::invert;

/// The affine map between world (LPS, mm) and continuous voxel indices of one level:
/// `world = origin + D · (spacing ⊙ index)`.
#[derive(Debug, Clone)]
pub struct LevelGeom {
    /// Voxel dims of the level.
    pub dims: [u64; 3],
    /// World position of voxel (0,0,0)'s centre.
    pub origin: V3,
    /// Voxel spacing.
    pub spacing: V3,
    /// `D · diag(spacing)` (row-major): index → world offset.
    pub to_world: [f64; 9],
    /// Its inverse: world offset → index.
    pub to_index: [f64; 9],
    /// Transpose of `to_index`: index-space gradient → world-space gradient.
    pub grad_to_world: [f64; 9],
}

impl LevelGeom {
    /// Builds the mapping; `None` when direction·spacing is singular.
    pub fn new(dims: [u64; 3], origin: V3, spacing: V3, direction: &[f64; 9]) -> Option<LevelGeom> {
        let m = volbrick_source::geometry::index_to_world(direction, spacing);
        let inv = invert(&m)?;
        Some(LevelGeom {
            dims,
            origin,
            spacing,
            to_world: m,
            to_index: inv,
            grad_to_world: transpose(&inv),
        })
    }
    /// World position of a continuous index.
    pub fn world(&self, idx: V3) -> V3 {
        add(self.origin, mat_vec(&self.to_world, idx))
    }
    /// Continuous index of a world position.
    pub fn index(&self, w: V3) -> V3 {
        mat_vec(&self.to_index, sub(w, self.origin))
    }
    /// Index-space displacement of a world-space direction.
    pub fn index_dir(&self, d: V3) -> V3 {
        mat_vec(&self.to_index, d)
    }
    /// The 8 world corners of the index box `[lo, hi]`.
    pub fn box_corners(&self, lo: V3, hi: V3) -> [V3; 8] {
        let mut out = [[0.0; 3]; 8];
        for (c, o) in out.iter_mut().enumerate() {
            let p = [
                if c & 1 == 0 { lo[0] } else { hi[0] },
                if c & 2 == 0 { lo[1] } else { hi[1] },
                if c & 4 == 0 { lo[2] } else { hi[2] },
            ];
            *o = self.world(p);
        }
        out
    }
    /// Smallest spacing of the level.
    pub fn min_spacing(&self) -> f64 {
        self.spacing[0].min(self.spacing[1]).min(self.spacing[2])
    }
}

/// `1/d` per axis, as [`ray_box`] takes it.
#[inline(always)]
pub fn inv_dir(d: V3) -> V3 {
    std::array::from_fn(|a| 1.0 / d[a])
}

/// Slab intersection of the ray `o + t·d` (index space; `inv` = [`inv_dir`]`(d)`, computed
/// once per ray) with the box `[lo, hi]`; returns the parameter interval (possibly empty:
/// t0 > t1).
#[inline(always)]
pub fn ray_box(o: V3, d: V3, inv: V3, lo: V3, hi: V3) -> (f64, f64) {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        if d[a].abs() < 1e-300 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return (1.0, 0.0);
            }
        } else {
            let mut ta = (lo[a] - o[a]) * inv[a];
            let mut tb = (hi[a] - o[a]) * inv[a];
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
    }
    (t0, t1)
}

/// `ceil(x)` as an integer without a libm call (x clamped to ±1e18 first, far beyond any ray).
#[inline(always)]
pub fn ceil_i64(x: f64) -> i64 {
    let x = x.clamp(-1e18, 1e18);
    let i = x as i64;
    if (i as f64) < x {
        i + 1
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn geom_round_trip_oblique() {
        let c = 0.6f64;
        let s = 0.8f64;
        let dir = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0];
        let g = LevelGeom::new([10, 10, 10], [1.0, 2.0, 3.0], [0.5, 2.0, 1.5], &dir).unwrap();
        let w = g.world([1.0, 2.0, 3.0]);
        // column j of D scaled by spacing j
        let expect = [1.0 + c * 0.5 - s * 4.0, 2.0 + s * 0.5 + c * 4.0, 3.0 + 4.5];
        for a in 0..3 {
            assert!((w[a] - expect[a]).abs() < 1e-12);
        }
        let i = g.index(w);
        for (a, v) in [1.0, 2.0, 3.0].iter().enumerate() {
            assert!((i[a] - v).abs() < 1e-12);
        }
    }
}
