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

/// Accumulates both histograms plane by plane.
pub struct StatsAccumulator {
    nx: usize,
    ny: usize,
    c: usize,
    spacing: [f64; 3],
    integer: bool,
    v1: Axis,
    h1: Vec<u64>,
    v2: Axis,
    g2: Axis,
    h2: Vec<u64>,
    nan: u64,
    inf: u64,
}

impl StatsAccumulator {
    /// A new accumulator for planes of `nx × ny × c` values.
    pub fn new(nx: usize, ny: usize, c: usize, spacing: [f64; 3], integer: bool) -> Self {
        StatsAccumulator {
            nx,
            ny,
            c,
            spacing,
            integer,
            v1: Axis::new(HIST1D_BINS, integer, false),
            h1: vec![0; HIST1D_BINS],
            v2: Axis::new(HIST2D_VALUE_BINS, integer, false),
            g2: Axis::new(HIST2D_GRAD_BINS, false, true),
            h2: vec![0; HIST2D_VALUE_BINS * HIST2D_GRAD_BINS],
            nan: 0,
            inf: 0,
        }
    }

    /// Component 0 of a plane as f64, the form [`StatsAccumulator::add_plane`] takes.
    pub fn component0<T: Scalar>(&self, plane: &[T]) -> Vec<f64> {
        plane.iter().step_by(self.c).map(|v| v.to_f64()).collect()
    }

    /// Adds plane `cur` (component 0, see [`StatsAccumulator::component0`]) given its neighbours
    /// below and above. At the volume border pass `cur` itself as the missing neighbour with a
    /// distance of 0: differences are then one-sided.
    pub fn add_plane(
        &mut self,
        below: &[f64],
        cur: &[f64],
        above: &[f64],
        dz_below: f64,
        dz_above: f64,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        let sp = self.spacing;
        let zspan = dz_below + dz_above;
        let inv_dz = if zspan > 0.0 {
            1.0 / (zspan * sp[2])
        } else {
            0.0
        };
        // Pass 1: gradient magnitudes and ranges.
        let mut grad = vec![0f64; nx * ny];
        let (vmin, vmax, gmax, nan, inf) = grad
            .par_chunks_mut(nx)
            .enumerate()
            .with_min_len(8)
            .map(|(y, grow)| {
                let (mut vmin, mut vmax, mut gmax, mut nan, mut inf) =
                    (f64::INFINITY, f64::NEG_INFINITY, 0f64, 0u64, 0u64);
                let ym = y.saturating_sub(1);
                let yp = (y + 1).min(ny - 1);
                let inv_dy = if yp > ym {
                    1.0 / ((yp - ym) as f64 * sp[1])
                } else {
                    0.0
                };
                let row = &cur[y * nx..(y + 1) * nx];
                let rm = &cur[ym * nx..(ym + 1) * nx];
                let rp = &cur[yp * nx..(yp + 1) * nx];
                let rb = &below[y * nx..(y + 1) * nx];
                let ra = &above[y * nx..(y + 1) * nx];
                let inv_dx_mid = 1.0 / (2.0 * sp[0]);
                let inv_dx_edge = if nx > 1 { 1.0 / sp[0] } else { 0.0 };
                for x in 0..nx {
                    let v = row[x];
                    if !v.is_finite() {
                        if v.is_nan() {
                            nan += 1;
                        } else {
                            inf += 1;
                        }
                        grow[x] = f64::NAN;
                        continue;
                    }
                    vmin = vmin.min(v);
                    vmax = vmax.max(v);
                    let dx = if x > 0 && x + 1 < nx {
                        (row[x + 1] - row[x - 1]) * inv_dx_mid
                    } else {
                        (row[(x + 1).min(nx - 1)] - row[x.saturating_sub(1)]) * inv_dx_edge
                    };
                    let dy = (rp[x] - rm[x]) * inv_dy;
                    let dz = (ra[x] - rb[x]) * inv_dz;
                    let m = (dx * dx + dy * dy + dz * dz).sqrt();
                    grow[x] = m;
                    if m > gmax {
                        gmax = m;
                    }
                }
                (vmin, vmax, gmax, nan, inf)
            })
            .reduce(
                || (f64::INFINITY, f64::NEG_INFINITY, 0f64, 0u64, 0u64),
                |a, b| {
                    (
                        a.0.min(b.0),
                        a.1.max(b.1),
                        a.2.max(b.2),
                        a.3 + b.3,
                        a.4 + b.4,
                    )
                },
            );
        self.nan += nan;
        self.inf += inf;
        if vmin > vmax {
            return; // nothing finite in this plane
        }
        for off in self.v1.cover(vmin, vmax) {
            merge_1d(&mut self.h1, off);
        }
        let vm = self.v2.cover(vmin, vmax);
        let gm = self.g2.cover(0.0, gmax);
        if !vm.is_empty() || !gm.is_empty() {
            self.remap_2d(&vm, &gm);
        }
        // Pass 2: count (integer sums: order-independent, so deterministic for any thread count).
        // A few large row chunks keep the per-chunk accumulators cheap.
        let (v1, v2, g2) = (self.v1, self.v2, self.g2);
        let (i1, iv2, ig2) = (1.0 / v1.width, 1.0 / v2.width, 1.0 / g2.width);
        let nv2 = HIST2D_VALUE_BINS;
        let rows_per_chunk = ny.div_ceil(2 * rayon::current_num_threads()).max(8);
        let (h1, h2) = grad
            .par_chunks(rows_per_chunk * nx)
            .enumerate()
            .map(|(ci, gchunk)| {
                let mut h1 = vec![0u64; HIST1D_BINS];
                let mut h2 = vec![0u64; HIST2D_VALUE_BINS * HIST2D_GRAD_BINS];
                let y0 = ci * rows_per_chunk;
                for (k, &g) in gchunk.iter().enumerate() {
                    let idx = y0 * nx + k;
                    let v = cur[idx];
                    if !v.is_finite() {
                        continue;
                    }
                    h1[v1.index(v, i1)] += 1;
                    if g.is_finite() {
                        h2[g2.index(g, ig2) * nv2 + v2.index(v, iv2)] += 1;
                    }
                }
                (h1, h2)
            })
            .reduce(
                || {
                    (
                        vec![0u64; HIST1D_BINS],
                        vec![0u64; HIST2D_VALUE_BINS * HIST2D_GRAD_BINS],
                    )
                },
                |(mut a1, mut a2), (b1, b2)| {
                    a1.iter_mut().zip(&b1).for_each(|(a, b)| *a += b);
                    a2.iter_mut().zip(&b2).for_each(|(a, b)| *a += b);
                    (a1, a2)
                },
            );
        self.h1.iter_mut().zip(&h1).for_each(|(a, b)| *a += b);
        self.h2.iter_mut().zip(&h2).for_each(|(a, b)| *a += b);
        let _ = self.integer;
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

    /// Finishes: the 1D histogram trimmed to its used bins, the 2D histogram, and the number of
    /// NaN and infinite voxels seen (component 0).
    pub fn finish(self) -> (Histogram1D, Histogram2D, u64, u64) {
        let first = self.h1.iter().position(|&c| c > 0);
        let last = self.h1.iter().rposition(|&c| c > 0);
        let h1 = match (first, last) {
            (Some(a), Some(b)) => Histogram1D {
                range: [
                    self.v1.lo + a as f64 * self.v1.width,
                    self.v1.lo + (b + 1) as f64 * self.v1.width,
                ],
                counts: self.h1[a..=b].to_vec(),
            },
            _ => Histogram1D {
                range: [0.0, 0.0],
                counts: Vec::new(),
            },
        };
        let h2 = Histogram2D {
            value_range: [self.v2.lo, self.v2.hi()],
            grad_range: [0.0, self.g2.hi()],
            bins: [HIST2D_VALUE_BINS as u32, HIST2D_GRAD_BINS as u32],
            counts: self.h2,
        };
        (h1, h2, self.nan, self.inf)
    }
}
