//! The pyramid's plan, validated once: the brick layout ([`BrickSize`], ghost width) and every
//! level (dims, spacing, origin, downsampling factor, brick grid, first brick). The builder, the
//! container writer and reader, inspect and the renderer all read sizes from here.
use super::Filter;
use volbrick_source::Header;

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

impl Halving {
    /// The CLI name (`auto`, `all`).
    pub fn name(self) -> &'static str {
        match self {
            Halving::Auto => "auto",
            Halving::All => "all",
        }
    }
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

/// Smallest brick core edge.
pub const BRICK_SIZE_MIN: u32 = 16;
/// Largest brick core edge.
pub const BRICK_SIZE_MAX: u32 = 512;
/// Largest ghost width.
pub const GHOST_MAX: u32 = 8;
/// The ghost width `convert` writes (two voxels: enough for trilinear samples and central
/// differences inside one brick).
pub const GHOST_DEFAULT: u32 = 2;

/// Why a plan could not be made or accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// A brick edge outside the rule.
    #[error("brick size {0} is not a power of two from 16 to 512")]
    BrickSize(u32),
    /// A ghost width above [`GHOST_MAX`].
    #[error("ghost width {0} is larger than 8")]
    Ghost(u32),
    /// A plan without levels.
    #[error("a pyramid needs at least one level")]
    NoLevels,
    /// A level whose brick grid or first brick does not follow from the layout.
    #[error("level {0} record is inconsistent")]
    Level(usize),
}

/// A brick core edge: a power of two from [`BRICK_SIZE_MIN`] to [`BRICK_SIZE_MAX`], checked
/// once when it is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BrickSize(u32);

impl BrickSize {
    /// `convert`'s default edge, 64.
    pub const DEFAULT: BrickSize = BrickSize(64);

    /// Checks `edge`.
    pub fn new(edge: u32) -> Result<BrickSize, PlanError> {
        if (BRICK_SIZE_MIN..=BRICK_SIZE_MAX).contains(&edge) && edge.is_power_of_two() {
            Ok(BrickSize(edge))
        } else {
            Err(PlanError::BrickSize(edge))
        }
    }

    /// The edge in voxels.
    pub const fn get(self) -> u32 {
        self.0
    }
}

impl Default for BrickSize {
    fn default() -> Self {
        BrickSize::DEFAULT
    }
}

impl std::fmt::Display for BrickSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::str::FromStr for BrickSize {
    type Err = String;
    /// `--brick-size`: a whole number that is a power of two from 16 to 512.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let n: u32 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number"))?;
        BrickSize::new(n).map_err(|_| format!("{n} is not a power of two from 16 to 512"))
    }
}

/// How a level is cut into bricks: the core edge and the ghost layer stored around each core.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickLayout {
    brick: BrickSize,
    ghost: u32,
}

impl Default for BrickLayout {
    fn default() -> Self {
        BrickLayout {
            brick: BrickSize::DEFAULT,
            ghost: GHOST_DEFAULT,
        }
    }
}

impl BrickLayout {
    /// Checks the ghost width (the edge is checked already).
    pub fn new(brick: BrickSize, ghost: u32) -> Result<BrickLayout, PlanError> {
        if ghost > GHOST_MAX {
            return Err(PlanError::Ghost(ghost));
        }
        Ok(BrickLayout { brick, ghost })
    }

    /// The core edge.
    pub fn brick_size(self) -> BrickSize {
        self.brick
    }

    /// The core edge in voxels.
    pub fn edge(self) -> u64 {
        self.brick.0 as u64
    }

    /// Ghost voxels on each side of a core.
    pub fn ghost(self) -> u32 {
        self.ghost
    }

    /// Bricks along x, y, z of a level with `dims`.
    pub fn grid(self, dims: [u64; 3]) -> [u32; 3] {
        let b = self.edge();
        dims.map(|d| d.div_ceil(b) as u32)
    }

    /// Core voxels (without ghosts) of brick `grid` of a level with `dims`.
    pub fn core_dims(self, dims: [u64; 3], grid: [u32; 3]) -> [u64; 3] {
        stored_dims(dims, self.edge(), 0, grid)
    }

    /// Stored voxels (core plus the ghost layer on both sides) of brick `grid` of a level with
    /// `dims`.
    pub fn brick_dims(self, dims: [u64; 3], grid: [u32; 3]) -> [u64; 3] {
        stored_dims(dims, self.edge(), self.ghost as u64, grid)
    }
}

/// Stored voxels of brick `grid` of a level with `dims`, for core edge `edge` and `ghost` voxels
/// on each side (0 for the core alone): the one rule behind [`BrickLayout::brick_dims`].
pub fn stored_dims(dims: [u64; 3], edge: u64, ghost: u64, grid: [u32; 3]) -> [u64; 3] {
    std::array::from_fn(|a| dims[a].saturating_sub(grid[a] as u64 * edge).min(edge) + 2 * ghost)
}

/// One level of a pyramid, as planned by the builder and as recorded in a container.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Voxels along x, y, z.
    pub dims: [u64; 3],
    /// Distance between voxel centres.
    pub spacing: [f64; 3],
    /// World position of voxel (0,0,0) of this level.
    pub origin: [f64; 3],
    /// Downsampling factor of this level relative to level 0, per axis.
    pub factor: [u64; 3],
    /// Bricks along x, y, z.
    pub brick_grid: [u32; 3],
    /// Number of bricks of all finer levels: this level's first brick in pyramid order.
    pub first_brick: u64,
}

impl Level {
    /// Number of bricks of this level.
    pub fn brick_count(&self) -> u64 {
        self.brick_grid.iter().map(|&g| g as u64).product()
    }
}

/// Options that decide the plan and the builder's values (`convert`'s content flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BuildOptions {
    /// Brick edge and ghost width.
    pub layout: BrickLayout,
    /// Downsampling filter.
    pub filter: Filter,
    /// Which axes each step halves.
    pub halving: Halving,
}

/// The validated plan of a pyramid: brick layout, filter, halving policy and every level.
/// Made once (by [`Plan::new`] from the options, or by [`Plan::from_levels`] from a container's
/// records); everyone else reads sizes from it.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    layout: BrickLayout,
    filter: Filter,
    halving: Halving,
    levels: Vec<Level>,
}

impl Plan {
    /// Plans every level of a volume with `header`'s geometry, from level 0 until a level fits
    /// in one brick (or no axis can be halved).
    pub fn new(header: &Header, opts: &BuildOptions) -> Plan {
        let layout = opts.layout;
        let (policy, filter) = (opts.halving, opts.filter);
        let direction = header.direction;
        let mut levels = vec![Level {
            dims: header.dims,
            spacing: header.spacing,
            origin: header.origin,
            factor: [1; 3],
            brick_grid: layout.grid(header.dims),
            first_brick: 0,
        }];
        loop {
            let cur = levels.last().expect("level 0").clone();
            if stop_reason(cur.dims, cur.spacing, layout.edge(), policy).is_some() {
                break;
            }
            let h = axes_to_halve(cur.dims, cur.spacing, policy);
            let mut next = cur.clone();
            let mut shift = [0.0f64; 3];
            for a in 0..3 {
                if h[a] {
                    next.dims[a] = cur.dims[a].div_ceil(2);
                    next.spacing[a] = cur.spacing[a] * 2.0;
                    next.factor[a] = cur.factor[a] * 2;
                    // A block's value sits at the centre of the voxels it combines (index 0.5),
                    // except for `nearest`, which keeps the first voxel of each block.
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
            next.brick_grid = layout.grid(next.dims);
            next.first_brick = cur.first_brick + cur.brick_count();
            levels.push(next);
        }
        Plan {
            layout,
            filter,
            halving: policy,
            levels,
        }
    }

    /// A plan from recorded levels (a container's header): checks that every level's brick grid
    /// follows from its dims and the layout, and that the levels' bricks follow each other.
    pub fn from_levels(
        layout: BrickLayout,
        filter: Filter,
        halving: Halving,
        levels: Vec<Level>,
    ) -> Result<Plan, PlanError> {
        if levels.is_empty() {
            return Err(PlanError::NoLevels);
        }
        let mut first = 0u64;
        for (l, lv) in levels.iter().enumerate() {
            if lv.brick_grid != layout.grid(lv.dims) || lv.first_brick != first {
                return Err(PlanError::Level(l));
            }
            first = first
                .checked_add(lv.brick_count())
                .ok_or(PlanError::Level(l))?;
        }
        Ok(Plan {
            layout,
            filter,
            halving,
            levels,
        })
    }

    /// Brick edge and ghost width.
    pub fn layout(&self) -> BrickLayout {
        self.layout
    }

    /// The downsampling filter.
    pub fn filter(&self) -> Filter {
        self.filter
    }

    /// The halving policy.
    pub fn halving(&self) -> Halving {
        self.halving
    }

    /// The levels, finest first (at least one).
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// Bricks over all levels.
    pub fn brick_count(&self) -> u64 {
        let last = self.levels.last().expect("a plan has a level");
        last.first_brick + last.brick_count()
    }

    /// The axes the step from `level` to the next one halves (none on the last level).
    pub fn halves(&self, level: usize) -> [bool; 3] {
        match (self.levels.get(level), self.levels.get(level + 1)) {
            (Some(a), Some(b)) => std::array::from_fn(|i| b.factor[i] > a.factor[i]),
            _ => [false; 3],
        }
    }

    /// Position of brick `grid` of `level` in pyramid order (levels finest first, x fastest);
    /// `None` outside the plan.
    pub fn brick_index(&self, level: usize, grid: [u32; 3]) -> Option<u64> {
        let l = self.levels.get(level)?;
        let g = l.brick_grid;
        if grid.iter().zip(&g).any(|(a, b)| a >= b) {
            return None;
        }
        Some(
            l.first_brick
                + (grid[2] as u64 * g[1] as u64 + grid[1] as u64) * g[0] as u64
                + grid[0] as u64,
        )
    }

    /// Stored voxels (ghosts included) of brick `grid` of `level`.
    pub fn brick_dims(&self, level: usize, grid: [u32; 3]) -> [u64; 3] {
        self.layout.brick_dims(self.levels[level].dims, grid)
    }

    /// Why the pyramid ends at its last level (`None` for a plan recorded under other rules).
    pub fn stop_reason(&self) -> Option<StopReason> {
        let last = self.levels.last().expect("a plan has a level");
        stop_reason(last.dims, last.spacing, self.layout.edge(), self.halving)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use volbrick_source::{VoxelType, IDENTITY_DIRECTION};

    fn plan(dims: [u64; 3], spacing: [f64; 3], brick: u32, halving: Halving) -> Plan {
        let mut h = Header::new(dims, VoxelType::U8, 1);
        h.spacing = spacing;
        h.direction = IDENTITY_DIRECTION;
        let opts = BuildOptions {
            layout: BrickLayout::new(BrickSize::new(brick).unwrap(), 2).unwrap(),
            filter: Filter::Mean,
            halving,
        };
        Plan::new(&h, &opts)
    }

    #[test]
    fn anisotropic_ct_halves_fine_axes_first() {
        let p = plan([512, 512, 100], [0.5, 0.5, 5.0], 32, Halving::Auto);
        let l = p.levels();
        let steps: Vec<[bool; 3]> = (0..l.len()).map(|k| p.halves(k)).collect();
        assert_eq!(steps[0], [true, true, false]);
        assert_eq!(steps[1], [true, true, false]);
        assert_eq!(steps[2], [true, true, false]);
        assert_eq!(steps[3], [true, true, true]);
        assert_eq!(*steps.last().unwrap(), [false; 3]);
        assert_eq!(l[1].dims, [256, 256, 100]);
        assert_eq!(l[4].dims, [32, 32, 50]);
        assert_eq!(l[4].spacing, [8.0, 8.0, 10.0]);
        assert_eq!(l[4].factor, [16, 16, 2]);
        // level 1 origin: centre of voxels 0 and 1 along x and y
        assert_eq!(l[1].origin, [0.25, 0.25, 0.0]);
        assert!(l.last().unwrap().dims.iter().all(|&n| n <= 32));
        // grids and first bricks: 16·16·4 bricks at level 0, 8·8·4 at level 1, ...
        assert_eq!(l[0].brick_grid, [16, 16, 4]);
        assert_eq!(l[1].brick_grid, [8, 8, 4]);
        assert_eq!(l[1].first_brick, 1024);
        assert_eq!(l[2].first_brick, 1024 + 256);
        assert_eq!(p.brick_index(1, [1, 0, 0]), Some(1025));
        assert_eq!(p.brick_index(1, [8, 0, 0]), None);
        assert_eq!(p.stop_reason(), Some(StopReason::FitsInOneBrick));
        // the recorded form of the same levels is accepted, a shifted one is not
        let again = Plan::from_levels(p.layout(), p.filter(), p.halving(), l.to_vec()).unwrap();
        assert_eq!(again, p);
        let mut bad = l.to_vec();
        bad[2].first_brick += 1;
        assert_eq!(
            Plan::from_levels(p.layout(), p.filter(), p.halving(), bad),
            Err(PlanError::Level(2))
        );
    }

    #[test]
    fn odd_and_singleton_sizes() {
        let p = plan([1, 1, 137], [1.0; 3], 16, Halving::All);
        let d: Vec<[u64; 3]> = p.levels().iter().map(|p| p.dims).collect();
        assert_eq!(
            d,
            vec![[1, 1, 137], [1, 1, 69], [1, 1, 35], [1, 1, 18], [1, 1, 9]]
        );
        // the last brick of an odd level holds the remainder, plus two ghosts per side
        assert_eq!(p.brick_dims(0, [0, 0, 8]), [5, 5, 13]);
        assert_eq!(p.brick_dims(3, [0, 0, 1]), [5, 5, 6]);
        assert_eq!(
            plan([1, 1, 1], [1.0; 3], 16, Halving::All).levels().len(),
            1
        );
    }

    #[test]
    fn brick_sizes_are_checked_once() {
        for ok in [16, 32, 64, 128, 256, 512] {
            assert_eq!(BrickSize::new(ok).unwrap().get(), ok);
            assert_eq!(ok.to_string().parse::<BrickSize>().unwrap().get(), ok);
        }
        for bad in [0, 1, 8, 15, 17, 48, 100, 1024] {
            assert_eq!(BrickSize::new(bad), Err(PlanError::BrickSize(bad)));
        }
        assert_eq!(
            "48".parse::<BrickSize>().unwrap_err(),
            "48 is not a power of two from 16 to 512"
        );
        assert!("x".parse::<BrickSize>().is_err());
        assert_eq!(
            BrickLayout::new(BrickSize::DEFAULT, 9),
            Err(PlanError::Ghost(9))
        );
    }
}
