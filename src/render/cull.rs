//! Which bricks a frame needs: those inside the view frustum and clip planes (or meeting the
//! slice plane) that can contribute under the transfer function / isovalue.

use super::geometry::{LevelGeom, V3};
use super::plan::FramePlan;
use super::source::BrickSource;
use super::stats::FrameStats;
use super::RenderError;

/// Bricks of `level` the plan needs, sorted by grid index; also counts culled/skipped.
pub(super) fn needed(
    source: &dyn BrickSource,
    g: &LevelGeom,
    plan: &FramePlan,
    level: usize,
    st: &mut FrameStats,
) -> Result<Vec<[u32; 3]>, RenderError> {
    let info = source.info();
    let grid = info.levels[level].brick_grid;
    let b = info.brick_size as u64;
    let count = grid[0] as usize * grid[1] as usize * grid[2] as usize;
    let mut metas = Vec::with_capacity(count);
    for k in 0..grid[2] {
        for j in 0..grid[1] {
            for i in 0..grid[0] {
                let m = source.brick_meta(level, [i, j, k]).ok_or_else(|| {
                    RenderError::Invalid(format!("level {level} brick [{i},{j},{k}] missing"))
                })?;
                metas.push(m);
            }
        }
    }
    let at = |i: i64, j: i64, k: i64| (i + grid[0] as i64 * (j + grid[1] as i64 * k)) as usize;
    st.bricks_in_level = count as u64;
    let mut out = Vec::new();
    for k in 0..grid[2] as i64 {
        for j in 0..grid[1] as i64 {
            for i in 0..grid[0] as i64 {
                let corners = lookup_box_corners(g, b, [i as u32, j as u32, k as u32]);
                let culled = plan.integrator.culls(&plan.camera, &plan.clips, &corners);
                if culled {
                    st.culled += 1;
                    continue;
                }
                if plan.skip {
                    let mut mn = f64::INFINITY;
                    let mut mx = f64::NEG_INFINITY;
                    for dk in -1..=1 {
                        for dj in -1..=1 {
                            for di in -1..=1 {
                                let (x, y, z) = (i + di, j + dj, k + dk);
                                if x < 0
                                    || y < 0
                                    || z < 0
                                    || x >= grid[0] as i64
                                    || y >= grid[1] as i64
                                    || z >= grid[2] as i64
                                {
                                    continue;
                                }
                                let m = &metas[at(x, y, z)];
                                mn = mn.min(m.min);
                                mx = mx.max(m.max);
                            }
                        }
                    }
                    if !plan.integrator.may_contribute(mn, mx) {
                        st.skipped_empty += 1;
                        continue;
                    }
                }
                out.push([i as u32, j as u32, k as u32]);
            }
        }
    }
    Ok(out)
}

/// World corners of brick `gi`'s lookup box (its core ± 1.5 voxels, as far as any sample that
/// uses the brick can lie), in [`LevelGeom::box_corners`] order.
pub(super) fn lookup_box_corners(g: &LevelGeom, b: u64, gi: [u32; 3]) -> [V3; 8] {
    let lo: V3 = std::array::from_fn(|a| (gi[a] as u64 * b) as f64 - 1.5);
    let hi: V3 = std::array::from_fn(|a| (((gi[a] as u64 + 1) * b).min(g.dims[a])) as f64 + 0.5);
    g.box_corners(lo, hi)
}
