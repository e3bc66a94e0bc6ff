//! Volume statistics gathered in the streaming pass over level 0: a 1D histogram of values and a
//! 2D histogram of value × gradient magnitude (central differences in world units).
//!
//! The value range of a stream is unknown until its end, so both histograms use an *adaptive*
//! binning: equal-width bins whose width is a power of two and whose lower edge is a multiple of
//! the width. When a value falls outside, the width doubles and neighbouring bins merge, which is
//! exact (no count moves to a wrong bin). For integer data the width never drops below 1, so 8-bit
//! data gets one bin per value.
use super::scalar::Scalar;
use rayon::prelude::*;
use serde::Serialize;

/// An adaptive equal-width binning of one axis.
#[derive(Debug, Clone, Copy)]
struct Axis {
    lo: f64,
    width: f64,
    n: usize,
    integer: bool,
    fixed_lo: bool,
    ready: bool,
}

impl Axis {
    fn new(n: usize, integer: bool, fixed_lo: bool) -> Axis {
        Axis {
            lo: 0.0,
            width: 1.0,
            n,
            integer,
            fixed_lo,
            ready: false,
        }
    }

    fn hi(&self) -> f64 {
        self.lo + self.width * self.n as f64
    }

    /// Makes the axis cover [min, max]; returns the bin-index map to apply to existing counts
    /// (old index → new index) as a list of doublings with their offsets.
    fn cover(&mut self, min: f64, max: f64) -> Vec<usize> {
        let mut merges = Vec::new();
        if !self.ready {
            let lo_v = if self.fixed_lo { 0.0 } else { min };
            let span = (max - lo_v).max(0.0);
            let mut w = if span > 0.0 {
                2f64.powi(((span / self.n as f64).log2().ceil()) as i32)
            } else if lo_v != 0.0 {
                2f64.powi(lo_v.abs().log2().floor() as i32 - 20)
            } else {
                1.0
            };
            if self.integer {
                w = w.max(1.0);
            }
            if !w.is_finite() || w == 0.0 {
                w = f64::MIN_POSITIVE;
            }
            self.width = w;
            self.lo = if self.fixed_lo {
                0.0
            } else {
                (lo_v / w).floor() * w
            };
            self.ready = true;
        }
        while min < self.lo || max >= self.hi() {
            let w2 = self.width * 2.0;
            if !w2.is_finite() {
                break;
            }
            let new_lo = if self.fixed_lo {
                0.0
            } else {
                (self.lo / w2).floor() * w2
            };
            let off = ((self.lo - new_lo) / self.width).round() as usize;
            merges.push(off);
            self.lo = new_lo;
            self.width = w2;
        }
        merges
    }

    /// Bin of `v`. Callers guarantee `v >= lo` (the axis was made to cover the plane's range),
    /// so truncation equals floor; `as usize` saturates, and the result is clamped to the last bin.
    #[inline]
    fn index(&self, v: f64, inv_width: f64) -> usize {
        (((v - self.lo) * inv_width) as usize).min(self.n - 1)
    }
}

fn merge_1d(counts: &mut [u64], off: usize) {
    let n = counts.len();
    let mut out = vec![0u64; n];
    for (i, &c) in counts.iter().enumerate() {
        out[((i + off) / 2).min(n - 1)] += c;
    }
    counts.copy_from_slice(&out);
}

/// A finished 1D histogram: `counts.len()` equal bins over `range`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram1D {
    /// Lower edge of the first bin and upper edge of the last.
    pub range: [f64; 2],
    /// Voxel counts per bin (component 0 of level 0, finite values only).
    pub counts: Vec<u64>,
}

/// A finished 2D histogram of value × gradient magnitude.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram2D {
    /// Range of the value axis.
    pub value_range: [f64; 2],
    /// Range of the gradient-magnitude axis (world units: value per unit of spacing).
    pub grad_range: [f64; 2],
    /// Bins along value and gradient magnitude.
    pub bins: [u32; 2],
    /// Counts, value bin fastest.
    pub counts: Vec<u64>,
}

/// Number of bins of the 1D histogram while accumulating.
pub const HIST1D_BINS: usize = 1024;
/// Value bins of the 2D histogram.
pub const HIST2D_VALUE_BINS: usize = 256;
/// Gradient-magnitude bins of the 2D histogram.
pub const HIST2D_GRAD_BINS: usize = 128;

/// Accumulates the value × gradient-magnitude histogram plane by plane.
pub struct StatsAccumulator {
    nx: usize,
    ny: usize,
    c: usize,
    spacing: [f64; 3],
    v2: Axis,
    g2: Axis,
    h2: Vec<u64>,
    grad: Vec<f32>,
    /// Per row chunk, counts under the current bins not yet added to `h2` (u32: added before
    /// they could overflow, and before the bins change).
    pending: Vec<Vec<u32>>,
    /// Voxels counted into `pending` since it was last added to `h2`.
    pending_n: u64,
}

/// The value and gradient range one row chunk of a plane saw.
struct ChunkOut {
    vmin: f32,
    vmax: f32,
    gmax: f32,
}

impl ChunkOut {
    fn new() -> ChunkOut {
        ChunkOut {
            vmin: f32::INFINITY,
            vmax: f32::NEG_INFINITY,
            gmax: 0.0,
        }
    }
}

impl StatsAccumulator {
    /// A new accumulator for planes of `nx × ny × c` values.
    pub fn new(nx: usize, ny: usize, c: usize, spacing: [f64; 3], integer: bool) -> Self {
        StatsAccumulator {
            nx,
            ny,
            c,
            spacing,
            v2: Axis::new(HIST2D_VALUE_BINS, integer, false),
            g2: Axis::new(HIST2D_GRAD_BINS, false, true),
            h2: vec![0; HIST2D_VALUE_BINS * HIST2D_GRAD_BINS],
            grad: Vec::new(),
            pending: Vec::new(),
            pending_n: 0,
        }
    }

    /// Component 0 of a plane as f32, the form [`StatsAccumulator::add_plane`] takes (histogram
    /// binning does not need more precision).
    pub fn component0<T: Scalar>(&self, plane: &[T]) -> Vec<f32> {
        plane
            .iter()
            .step_by(self.c)
            .map(|v| v.to_f64() as f32)
            .collect()
    }

    /// Adds plane `cur` (component 0, see [`StatsAccumulator::component0`]) given its neighbours
    /// below and above. At the volume border pass `cur` itself as the missing neighbour with a
    /// distance of 0: differences are then one-sided.
    ///
    /// Two passes over the plane while it is in cache: gradients with the plane's value and
    /// gradient range, then (once the bins cover that range, which they do after the first
    /// planes) one increment per voxel into per-chunk tables that persist across planes, so no
    /// table is allocated or merged per plane.
    pub fn add_plane(
        &mut self,
        below: &[f32],
        cur: &[f32],
        above: &[f32],
        dz_below: f64,
        dz_above: f64,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        let sp = self.spacing;
        let zspan = dz_below + dz_above;
        let inv_dz = if zspan > 0.0 {
            (1.0 / (zspan * sp[2])) as f32
        } else {
            0.0
        };
        let inv_dy_mid = (1.0 / (2.0 * sp[1])) as f32;
        let inv_dy_edge = if ny > 1 { (1.0 / sp[1]) as f32 } else { 0.0 };
        let inv_dx_mid = (1.0 / (2.0 * sp[0])) as f32;
        let inv_dx_edge = if nx > 1 { (1.0 / sp[0]) as f32 } else { 0.0 };
        let rows_per_chunk = ny
            .div_ceil(2 * rayon::current_num_threads())
            .max(4)
            .max(crate::PAR_MIN_VALUES.div_ceil(nx.max(1)));
        let mut grad = std::mem::take(&mut self.grad);
        grad.resize(nx * ny, 0.0);
        // Pass 1: gradients, and the range of finite values and of gradient magnitudes.
        let ranges: Vec<ChunkOut> = grad
            .par_chunks_mut(rows_per_chunk * nx)
            .enumerate()
            .map(|(ci, gchunk)| {
                let mut o = ChunkOut::new();
                for (r, grow) in gchunk.chunks_mut(nx).enumerate() {
                    let y = ci * rows_per_chunk + r;
                    let (ym, yp) = (y.saturating_sub(1), (y + 1).min(ny - 1));
                    let inv_dy = if y > 0 && y + 1 < ny {
                        inv_dy_mid
                    } else {
                        inv_dy_edge
                    };
                    let row = &cur[y * nx..(y + 1) * nx];
                    let rm = &cur[ym * nx..(ym + 1) * nx];
                    let rp = &cur[yp * nx..(yp + 1) * nx];
                    let rb = &below[y * nx..(y + 1) * nx];
                    let ra = &above[y * nx..(y + 1) * nx];
                    gradient_row(
                        [row, rm, rp, rb, ra],
                        [inv_dx_mid, inv_dx_edge, inv_dy, inv_dz],
                        grow,
                    );
                    for x in 0..nx {
                        let v = row[x];
                        if !v.is_finite() {
                            grow[x] = f32::NAN;
                            continue;
                        }
                        o.vmin = o.vmin.min(v);
                        o.vmax = o.vmax.max(v);
                        let m = grow[x];
                        if m > o.gmax {
                            o.gmax = m;
                        }
                    }
                }
                o
            })
            .collect();
        let mut vmin = f32::INFINITY;
        let mut vmax = f32::NEG_INFINITY;
        let mut gmax = 0f32;
        for c in &ranges {
            vmin = vmin.min(c.vmin);
            vmax = vmax.max(c.vmax);
            gmax = gmax.max(c.gmax);
        }
        if vmin > vmax {
            self.grad = grad;
            return; // nothing finite in this plane
        }
        // Bins that cover the plane (unchanged when they already do; an infinite gradient
        // leaves the gradient axis as it is and such voxels are not counted).
        let (vmin, vmax, gmax) = (
            vmin as f64,
            vmax as f64,
            if gmax.is_finite() { gmax as f64 } else { 0.0 },
        );
        let vm = self.v2.cover(vmin, vmax);
        let gm = self.g2.cover(0.0, gmax);
        if !vm.is_empty() || !gm.is_empty() {
            self.fold_pending();
            self.remap_2d(&vm, &gm);
        }
        let nchunks = ranges.len();
        if self.pending.len() != nchunks || self.pending_n + (nx * ny) as u64 > u32::MAX as u64 {
            self.fold_pending();
            self.pending = vec![vec![0u32; HIST2D_VALUE_BINS * HIST2D_GRAD_BINS]; nchunks];
        }
        self.pending_n += (nx * ny) as u64;
        // Pass 2: count (integer sums: deterministic for any thread count).
        let (v2, g2) = (self.v2, self.g2);
        let (iv2, ig2) = (1.0 / v2.width, 1.0 / g2.width);
        let nv2 = HIST2D_VALUE_BINS;
        grad.par_chunks(rows_per_chunk * nx)
            .zip(self.pending.par_iter_mut())
            .enumerate()
            .for_each(|(ci, (gchunk, h))| {
                let base = ci * rows_per_chunk * nx;
                for (&g, &v) in gchunk.iter().zip(&cur[base..base + gchunk.len()]) {
                    if v.is_finite() && g.is_finite() {
                        h[g2.index(g as f64, ig2) * nv2 + v2.index(v as f64, iv2)] += 1;
                    }
                }
            });
        self.grad = grad;
    }

    /// Adds the pending per-chunk counts into `h2` and clears them.
    fn fold_pending(&mut self) {
        for t in &mut self.pending {
            for (a, b) in self.h2.iter_mut().zip(t.iter_mut()) {
                *a += *b as u64;
                *b = 0;
            }
        }
        self.pending_n = 0;
    }

    fn remap_2d(&mut self, vm: &[usize], gm: &[usize]) {
        let (nv, ng) = (HIST2D_VALUE_BINS, HIST2D_GRAD_BINS);
        let map = |merges: &[usize], n: usize, i: usize| {
            merges.iter().fold(i, |i, &off| ((i + off) / 2).min(n - 1))
        };
        let mut out = vec![0u64; nv * ng];
        for g in 0..ng {
            let g2 = map(gm, ng, g);
            for v in 0..nv {
                out[g2 * nv + map(vm, nv, v)] += self.h2[g * nv + v];
            }
        }
        self.h2 = out;
    }

    /// The finished value × gradient-magnitude histogram.
    pub fn finish(mut self) -> Histogram2D {
        self.fold_pending();
        Histogram2D {
            value_range: [self.v2.lo, self.v2.hi()],
            grad_range: [0.0, self.g2.hi()],
            bins: [HIST2D_VALUE_BINS as u32, HIST2D_GRAD_BINS as u32],
            counts: self.h2,
        }
    }
}

/// Gradient magnitudes of one row by central differences (one-sided at the x edges), in world
/// units. `rows`: the row, its y neighbours below and above, its z neighbours below and above;
/// `inv`: 1/(2·dx), 1/dx (0 for a one-voxel row), and the y and z factors. The interior is a
/// branch-free loop the compiler vectorises; each value is computed exactly as
/// `sqrt(dx² + dy² + dz²)` in that order.
#[inline]
fn gradient_row(rows: [&[f32]; 5], inv: [f32; 4], out: &mut [f32]) {
    let nx = out.len();
    let [row, rm, rp, rb, ra] = rows.map(|r| &r[..nx]);
    let [inv_dx_mid, inv_dx_edge, inv_dy, inv_dz] = inv;
    let mag = |dx: f32, x: usize| {
        let dy = (rp[x] - rm[x]) * inv_dy;
        let dz = (ra[x] - rb[x]) * inv_dz;
        (dx * dx + dy * dy + dz * dz).sqrt()
    };
    if nx == 1 {
        // No x neighbour: dx is 0 (a non-finite voxel is marked NaN by the caller anyway).
        out[0] = mag(0.0, 0);
        return;
    }
    out[0] = mag((row[1] - row[0]) * inv_dx_edge, 0);
    out[nx - 1] = mag((row[nx - 1] - row[nx - 2]) * inv_dx_edge, nx - 1);
    if nx > 2 {
        let inner = &mut out[1..nx - 1];
        let (left, right) = (&row[..nx - 2], &row[2..]);
        let (ym, yp, zb, za) = (
            &rm[1..nx - 1],
            &rp[1..nx - 1],
            &rb[1..nx - 1],
            &ra[1..nx - 1],
        );
        for i in 0..inner.len() {
            let dx = (right[i] - left[i]) * inv_dx_mid;
            let dy = (yp[i] - ym[i]) * inv_dy;
            let dz = (za[i] - zb[i]) * inv_dz;
            inner[i] = (dx * dx + dy * dy + dz * dz).sqrt();
        }
    }
}

/// The 1D histogram of component 0 at level 0, fed plane by plane.
///
/// 8- and 16-bit integer data are counted exactly in a table with one entry per value (one
/// increment per voxel); wider integers and floats use the adaptive power-of-two bins.
pub struct ValueHistogram {
    c: usize,
    direct: Option<(u64, u64, i64)>, // (bit mask, sign flip, offset of key 0)
    table: Vec<u64>,
    /// Counts since the last fold into `table`, in u32 so that the 16-bit table (256 KiB)
    /// stays in the second-level cache.
    recent: Vec<u32>,
    recent_n: u64,
    axis: Axis,
    counts: Vec<u64>,
    nan: u64,
    inf: u64,
}

impl ValueHistogram {
    /// A histogram for voxels of type `t` with `c` components.
    pub fn new(t: volbrick_source::VoxelType, c: usize) -> ValueHistogram {
        use volbrick_source::VoxelType as V;
        let direct = match t {
            V::U8 => Some((0xff, 0, 0)),
            V::I8 => Some((0xff, 0x80, -128)),
            V::U16 => Some((0xffff, 0, 0)),
            V::I16 => Some((0xffff, 0x8000, -32768)),
            _ => None,
        };
        ValueHistogram {
            c,
            direct,
            table: if let Some((m, _, _)) = direct {
                vec![0; m as usize + 1]
            } else {
                Vec::new()
            },
            recent: if let Some((m, _, _)) = direct {
                vec![0; m as usize + 1]
            } else {
                Vec::new()
            },
            recent_n: 0,
            axis: Axis::new(HIST1D_BINS, !t.is_float(), false),
            counts: vec![0; HIST1D_BINS],
            nan: 0,
            inf: 0,
        }
    }

    /// For 8- and 16-bit integers, the exact table's key of a voxel: `(bits & mask) ^ flip`
    /// indexes a table of `mask + 1` counts. The brick cutter counts level 0 with it (each core
    /// voxel once, in parallel) and hands the counts over with [`ValueHistogram::add_table`].
    pub fn direct_key(&self) -> Option<(u64, u64)> {
        self.direct.map(|(m, f, _)| (m, f))
    }

    /// Adds counts made with [`ValueHistogram::direct_key`] (`counts.len()` = mask + 1).
    pub fn add_table(&mut self, counts: &[u64]) {
        for (t, &n) in self.table.iter_mut().zip(counts) {
            *t += n;
        }
    }

    /// Counts component 0 of one plane.
    pub fn add<T: Scalar>(&mut self, plane: &[T]) {
        if let Some((mask, flip, _)) = self.direct {
            let n = plane.len().div_ceil(self.c) as u64;
            if self.recent_n + n > u32::MAX as u64 {
                self.fold_recent();
            }
            self.recent_n += n;
            // Four interleaved tables would avoid store-forwarding stalls on runs of one value;
            // one table is within a few percent here because neighbours rarely repeat in CT noise.
            for v in plane.iter().step_by(self.c) {
                self.recent[((v.bits() & mask) ^ flip) as usize] += 1;
            }
            return;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in plane.iter().step_by(self.c) {
            let f = v.to_f64();
            if f.is_nan() {
                self.nan += 1;
            } else if f.is_infinite() {
                self.inf += 1;
            } else {
                lo = lo.min(f);
                hi = hi.max(f);
            }
        }
        if lo > hi {
            return;
        }
        for off in self.axis.cover(lo, hi) {
            merge_1d(&mut self.counts, off);
        }
        let inv = 1.0 / self.axis.width;
        for v in plane.iter().step_by(self.c) {
            let f = v.to_f64();
            if f.is_finite() {
                self.counts[self.axis.index(f, inv)] += 1;
            }
        }
    }

    /// Adds the u32 counts into the u64 table.
    fn fold_recent(&mut self) {
        for (t, r) in self.table.iter_mut().zip(self.recent.iter_mut()) {
            *t += *r as u64;
            *r = 0;
        }
        self.recent_n = 0;
    }

    /// The histogram trimmed to its used bins, and the NaN and infinite voxel counts.
    pub fn finish(mut self) -> (Histogram1D, u64, u64) {
        if let Some((_, _, offset)) = self.direct {
            self.fold_recent();
            // Fold the exact table into aligned power-of-two bins (exact: each integer value
            // belongs to exactly one bin).
            let first = self.table.iter().position(|&c| c > 0);
            let last = self.table.iter().rposition(|&c| c > 0);
            if let (Some(a), Some(b)) = (first, last) {
                let (vmin, vmax) = (a as i64 + offset, b as i64 + offset);
                let mut w = 1i64;
                while (vmax.div_euclid(w) - vmin.div_euclid(w) + 1) as usize > HIST1D_BINS {
                    w *= 2;
                }
                let lo = vmin.div_euclid(w) * w;
                let n = (vmax.div_euclid(w) - vmin.div_euclid(w) + 1) as usize;
                let mut counts = vec![0u64; n];
                for (k, &cnt) in self.table.iter().enumerate().take(b + 1).skip(a) {
                    let v = k as i64 + offset;
                    counts[((v - lo) / w) as usize] += cnt;
                }
                return (
                    Histogram1D {
                        range: [lo as f64, (lo + n as i64 * w) as f64],
                        counts,
                    },
                    0,
                    0,
                );
            }
            return (
                Histogram1D {
                    range: [0.0, 0.0],
                    counts: Vec::new(),
                },
                0,
                0,
            );
        }
        let first = self.counts.iter().position(|&c| c > 0);
        let last = self.counts.iter().rposition(|&c| c > 0);
        let h = match (first, last) {
            (Some(a), Some(b)) => Histogram1D {
                range: [
                    self.axis.lo + a as f64 * self.axis.width,
                    self.axis.lo + (b + 1) as f64 * self.axis.width,
                ],
                counts: std::mem::take(&mut self.counts)[a..=b].to_vec(),
            },
            _ => Histogram1D {
                range: [0.0, 0.0],
                counts: Vec::new(),
            },
        };
        (h, self.nan, self.inf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use volbrick_source::VoxelType;

    #[test]
    fn direct_and_adaptive_histograms_count_every_voxel_in_its_bin() {
        let vals: Vec<i16> = (0..5000).map(|i| ((i * 37) % 3001) as i16 - 1024).collect();
        let mut h = ValueHistogram::new(VoxelType::I16, 1);
        h.add(&vals);
        let (hist, _, _) = h.finish();
        assert_eq!(hist.counts.iter().sum::<u64>(), 5000);
        let w = (hist.range[1] - hist.range[0]) / hist.counts.len() as f64;
        assert_eq!(w, 4.0); // 3001 values → 4-wide bins fit in 1024
        for &v in &vals {
            assert!((v as f64) >= hist.range[0] && (v as f64) < hist.range[1]);
        }
        // Bin contents equal a plain count.
        for (b, &n) in hist.counts.iter().enumerate() {
            let lo = hist.range[0] + b as f64 * w;
            let want = vals
                .iter()
                .filter(|&&v| (v as f64) >= lo && (v as f64) < lo + w)
                .count() as u64;
            assert_eq!(n, want, "bin {b}");
        }
        let fv: Vec<f32> = vals
            .iter()
            .map(|&v| v as f32 * 0.5)
            .chain([f32::NAN, f32::INFINITY])
            .collect();
        let mut h = ValueHistogram::new(VoxelType::F32, 1);
        h.add(&fv[..2500]);
        h.add(&fv[2500..]);
        let (hist, nan, inf) = h.finish();
        assert_eq!((nan, inf), (1, 1));
        assert_eq!(hist.counts.iter().sum::<u64>(), 5000);
        let w = (hist.range[1] - hist.range[0]) / hist.counts.len() as f64;
        for (b, &n) in hist.counts.iter().enumerate() {
            let lo = hist.range[0] + b as f64 * w;
            let want = fv
                .iter()
                .filter(|&&v| v.is_finite() && (v as f64) >= lo && (v as f64) < lo + w)
                .count() as u64;
            assert_eq!(n, want, "float bin {b}");
        }
    }
}
