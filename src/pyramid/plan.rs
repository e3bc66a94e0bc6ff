//! Which levels the pyramid has: sizes, spacing, origin, and which axes each step halves.
use super::Filter;

/// Which axes a downsampling step halves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Halving {
    /// Halve only the axes whose spacing is within a factor √2 of the finest axis (of those with
    /// more than one voxel), so anisotropic scans (0.5 × 0.5 × 5 mm CT) become near-isotropic
    /// before their coarse axis is touched. The default.
    #[default]
    Auto,
    /// Halve every axis with more than one voxel at every step.
    All,
}

impl std::str::FromStr for Halving {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Halving::Auto),
            "all" => Ok(Halving::All),
            _ => Err(format!(
                "unknown halving policy `{s}` (expected auto or all)"
            )),
        }
    }
}

/// One level of the pyramid.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelPlan {
    /// Voxels along x, y, z.
    pub dims: [u64; 3],
    /// Distance between voxel centres.
    pub spacing: [f64; 3],
    /// World position of voxel (0,0,0) of this level.
    pub origin: [f64; 3],
    /// Downsampling factor of this level relative to level 0, per axis.
    pub factor: [u64; 3],
    /// Axes the step from this level to the next one halves (all false on the last level).
    pub halve_next: [bool; 3],
}

/// Which axes one step halves, given the current dims and spacing.
pub fn axes_to_halve(dims: [u64; 3], spacing: [f64; 3], policy: Halving) -> [bool; 3] {
    let can = [dims[0] > 1, dims[1] > 1, dims[2] > 1];
    match policy {
        Halving::All => can,
        Halving::Auto => {
            let finest = (0..3)
                .filter(|&a| can[a])
                .map(|a| spacing[a])
                .fold(f64::INFINITY, f64::min);
            let mut h = [false; 3];
            for a in 0..3 {
                h[a] = can[a] && spacing[a] <= finest * std::f64::consts::SQRT_2 * (1.0 + 1e-9);
            }
            h
        }
    }
}

/// Why the pyramid has no level after one of size `dims`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// Every axis is at most one brick edge long: the level is a single brick.
    FitsInOneBrick,
    /// No axis has more than one voxel, so none can be halved.
    NothingToHalve,
}

impl StopReason {
    /// A sentence for people, naming the level and the brick edge.
    pub fn explain(self, level: usize, dims: [u64; 3], brick_size: u64) -> String {
        match self {
            StopReason::FitsInOneBrick => format!(
                "the pyramid stops at level {level}: its {}×{}×{} voxels fit in one brick \
                 ({brick_size}³ core), the first level that does",
                dims[0], dims[1], dims[2]
            ),
            StopReason::NothingToHalve => format!(
                "the pyramid stops at level {level}: no axis has more than one voxel to halve"
            ),
        }
    }
}

/// The rule that ends the pyramid: `Some` when a level of `dims` is the last one.
pub fn stop_reason(
    dims: [u64; 3],
    spacing: [f64; 3],
    brick_size: u64,
    policy: Halving,
) -> Option<StopReason> {
    if dims.iter().all(|&n| n <= brick_size) {
        return Some(StopReason::FitsInOneBrick);
    }
    if !axes_to_halve(dims, spacing, policy).iter().any(|&x| x) {
        return Some(StopReason::NothingToHalve);
    }
    None
}

/// Plans every level from level 0 until a level fits in one brick of edge `brick_size`.
pub fn plan_levels(
    dims: [u64; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    direction: [f64; 9],
    brick_size: u64,
    policy: Halving,
    filter: Filter,
) -> Vec<LevelPlan> {
    let mut levels = vec![LevelPlan {
        dims,
        spacing,
        origin,
        factor: [1; 3],
        halve_next: [false; 3],
    }];
    loop {
        let cur = levels.last().unwrap().clone();
        if stop_reason(cur.dims, cur.spacing, brick_size, policy).is_some() {
            break;
        }
        let h = axes_to_halve(cur.dims, cur.spacing, policy);
        levels.last_mut().unwrap().halve_next = h;
        let mut next = cur.clone();
        let mut shift = [0.0f64; 3];
        for a in 0..3 {
            if h[a] {
                next.dims[a] = cur.dims[a].div_ceil(2);
                next.spacing[a] = cur.spacing[a] * 2.0;
                next.factor[a] = cur.factor[a] * 2;
                // A block's value sits at the centre of the voxels it combines (index 0.5), except
                // for `nearest`, which keeps the first voxel of each block.
                shift[a] = if filter == Filter::Nearest {
                    0.0
                } else {
                    0.5 * cur.spacing[a]
                };
            }
        }
        for (r, o) in next.origin.iter_mut().enumerate() {
            for (c, s) in shift.iter().enumerate() {
                *o += direction[r * 3 + c] * s;
            }
        }
        next.halve_next = [false; 3];
        levels.push(next);
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;
    use volbrick_source::IDENTITY_DIRECTION;

    #[test]
    fn anisotropic_ct_halves_fine_axes_first() {
        let l = plan_levels(
            [512, 512, 100],
            [0.5, 0.5, 5.0],
            [0.0; 3],
            IDENTITY_DIRECTION,
            32,
            Halving::Auto,
            Filter::Mean,
        );
        let steps: Vec<[bool; 3]> = l.iter().map(|p| p.halve_next).collect();
        assert_eq!(steps[0], [true, true, false]);
        assert_eq!(steps[1], [true, true, false]);
        assert_eq!(steps[2], [true, true, false]);
        assert_eq!(steps[3], [true, true, true]);
        assert_eq!(l[1].dims, [256, 256, 100]);
        assert_eq!(l[4].dims, [32, 32, 50]);
        assert_eq!(l[4].spacing, [8.0, 8.0, 10.0]);
        // level 1 origin: centre of voxels 0 and 1 along x and y
        assert_eq!(l[1].origin, [0.25, 0.25, 0.0]);
        assert!(l.last().unwrap().dims.iter().all(|&n| n <= 32));
    }

    #[test]
    fn odd_and_singleton_sizes() {
        let l = plan_levels(
            [1, 1, 137],
            [1.0; 3],
            [0.0; 3],
            IDENTITY_DIRECTION,
            16,
            Halving::All,
            Filter::Mean,
        );
        let d: Vec<[u64; 3]> = l.iter().map(|p| p.dims).collect();
        assert_eq!(
            d,
            vec![[1, 1, 137], [1, 1, 69], [1, 1, 35], [1, 1, 18], [1, 1, 9]]
        );
        let l = plan_levels(
            [1, 1, 1],
            [1.0; 3],
            [0.0; 3],
            IDENTITY_DIRECTION,
            16,
            Halving::All,
            Filter::Mean,
        );
        assert_eq!(l.len(), 1);
    }
}
