//! One downsampling step on one output plane: up to 2 input planes × 2 × 2 voxels per block.
use super::scalar::Scalar;
use super::Filter;
use rayon::prelude::*;

/// Reduces one block of values (1 to 8 of them, in x, y, z order of the block) with `filter`.
#[inline]
pub fn reduce<T: Scalar>(filter: Filter, v: &[T]) -> T {
    match filter {
        Filter::Mean => T::mean(v),
        Filter::Nearest => v[0],
        Filter::Min => {
            // NaN is ignored unless every value is NaN (total order puts NaN last).
            *v.iter().min_by(|a, b| T::total_cmp(a, b)).unwrap()
        }
        Filter::Max => {
            let m = v
                .iter()
                .filter(|x| !x.is_nan())
                .max_by(|a, b| T::total_cmp(a, b));
            *m.unwrap_or(&v[0])
        }
        Filter::Mode => {
            // Most frequent bit pattern; ties go to the smallest value (total order).
            let mut best = v[0];
            let mut best_n = 0usize;
            for &a in v {
                let n = v.iter().filter(|b| b.bits() == a.bits()).count();
                if n > best_n || (n == best_n && T::total_cmp(&a, &best).is_lt()) {
                    best = a;
                    best_n = n;
                }
            }
            best
        }
    }
}

/// Computes one plane of the next level from one or two planes of this level.
///
/// `planes` are this level's planes (1 or 2 of them, the second only if z is halved and the
/// plane exists), each `nx × ny × c` values; `hx`, `hy` say whether x and y are halved.
pub fn downsample_plane<T: Scalar>(
    filter: Filter,
    planes: &[&[T]],
    nx: usize,
    ny: usize,
    c: usize,
    hx: bool,
    hy: bool,
) -> Vec<T> {
    downsample_plane_into(filter, planes, nx, ny, c, hx, hy, Vec::new(), true)
}

/// [`downsample_plane`] into `out`, a buffer of an earlier plane (its contents are replaced;
/// reusing it saves the page faults of a fresh one); on the rayon pool when `parallel`, else on
/// the calling thread (the pyramid thread, while the pool cuts the previous row: work sent to
/// a busy pool would wait behind that row).
#[allow(clippy::too_many_arguments)]
pub fn downsample_plane_into<T: Scalar>(
    filter: Filter,
    planes: &[&[T]],
    nx: usize,
    ny: usize,
    c: usize,
    hx: bool,
    hy: bool,
    mut out: Vec<T>,
    parallel: bool,
) -> Vec<T> {
    let ox = if hx { nx.div_ceil(2) } else { nx };
    let oy = if hy { ny.div_ceil(2) } else { ny };
    let fx = if hx { 2 } else { 1 };
    let fy = if hy { 2 } else { 1 };
    out.clear();
    out.resize(ox * oy * c, planes[0][0]);
    let full3d = filter == Filter::Mean && hx && hy && planes.len() == 2 && c == 1;
    let one_row = |(y, row): (usize, &mut [T])| {
        let mut block = [planes[0][0]; 8];
        let y0 = y * fy;
        let y1 = (y0 + fy).min(ny);
        let mut start = 0;
        if full3d && y1 == y0 + 2 {
            // Fast path: complete 2×2×2 blocks of a scalar volume, no index arithmetic per value.
            let (a, b) = (planes[0], planes[1]);
            let (r0, r1) = (y0 * nx, (y0 + 1) * nx);
            let full = nx / 2;
            T::mean_2x2x2_row(
                [
                    &a[r0..r0 + nx],
                    &a[r1..r1 + nx],
                    &b[r0..r0 + nx],
                    &b[r1..r1 + nx],
                ],
                &mut row[..full],
            );
            start = full;
        }
        for x in start..ox {
            let x0 = x * fx;
            let x1 = (x0 + fx).min(nx);
            for ch in 0..c {
                let mut k = 0;
                for p in planes {
                    for yy in y0..y1 {
                        for xx in x0..x1 {
                            block[k] = p[(yy * nx + xx) * c + ch];
                            k += 1;
                        }
                    }
                }
                row[x * c + ch] = reduce(filter, &block[..k]);
            }
        }
    };
    if parallel {
        out.par_chunks_mut(ox * c)
            .enumerate()
            // Pieces of at least PAR_MIN_VALUES: a small plane stays on the calling thread.
            .with_min_len(crate::PAR_MIN_VALUES.div_ceil(ox * c).max(4))
            .for_each(one_row);
    } else {
        out.chunks_mut(ox * c).enumerate().for_each(one_row);
    }
    out
}
