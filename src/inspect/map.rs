//! The brick map: one slice of a level with its brick grid drawn over it, each brick tinted by a
//! statistic from the index and marked by its class (absent, constant, stored, corrupt), with a
//! colour legend, the byte accounting of the level and a scale bar in world units.
//!
//! The background voxels come from the finest level at or above the mapped one that has at most
//! one voxel per picture pixel, read brick by brick (only the bricks the slice cuts).
use super::raster::{self, fmt_bytes, fmt_num, Anchor, Canvas, Font, Rgb, BACKGROUND, INK, MUTED};
use super::{brick_logical_bytes, display_window, level_bytes, Axis, BrickClass, InspectError};
use super::{LevelBytes, Stat};
use crate::container::{ContainerError, ContainerReader};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Longest side of the map area in pixels for `--map` (a larger level is shown downscaled).
pub const MAP_PX: u32 = 720;
/// Longest side of the map area of the HTML page's maps.
pub const PAGE_MAP_PX: u32 = 420;

/// Colour of a corrupt brick.
pub const CORRUPT: Rgb = [230, 0, 230];
/// The two greys of the checkerboard that marks absent bricks.
pub const ABSENT: [Rgb; 2] = [[58, 58, 58], [88, 88, 88]];
/// Brick grid lines.
pub const GRID: Rgb = [15, 15, 15];
/// How strongly the statistic's colour tints the data under it (0 = data only, 1 = colour only).
pub const TINT: f32 = 0.55;
/// Pitch of the diagonal hatching of constant bricks, in pixels.
pub const HATCH: i32 = 7;
/// Size of the checkerboard cells of absent bricks, in pixels.
pub const CHECKER: i32 = 5;

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapOptions {
    /// The level whose bricks are drawn.
    pub level: usize,
    /// The axis the slice is perpendicular to.
    pub axis: Axis,
    /// Voxel index of the slice along `axis` at `level`; `None` for the middle one.
    pub slice: Option<u64>,
    /// The statistic bricks are tinted by.
    pub by: Stat,
    /// Read every shown brick of `level` to check its checksum.
    pub verify: bool,
    /// Longest side of the map area in pixels.
    pub max_px: u32,
    /// Draw the side panel (legend, byte accounting) and the title.
    pub legend: bool,
}

impl Default for MapOptions {
    fn default() -> Self {
        MapOptions {
            level: 0,
            axis: Axis::Z,
            slice: None,
            by: Stat::Bytes,
            verify: false,
            max_px: MAP_PX,
            legend: true,
        }
    }
}

/// A drawn map and what it shows.
#[derive(Debug, Clone)]
pub struct MapImage {
    /// The picture.
    pub canvas: Canvas,
    /// The map area in canvas pixels: `[x0, y0, x1, y1)`.
    pub frame: [i32; 4],
    /// The slice shown (voxel index at the mapped level).
    pub slice: u64,
    /// The level the background voxels were read from.
    pub source_level: usize,
    /// Whether every shown brick's checksum was checked (read at the mapped level).
    pub verified: bool,
    /// Shown bricks per class, in [`BrickClass::ALL`] order.
    pub counts: [u64; 4],
    /// Shown bricks whose read failed, with what failed.
    pub corrupt: Vec<([u32; 3], String)>,
    /// Bricks of the background's level (when it is not the mapped one) whose read failed;
    /// their part of the slice is drawn black.
    pub background_corrupt: Vec<([u32; 3], String)>,
    /// Range of the statistic over the level (for ramp statistics).
    pub stat_range: [f64; 2],
    /// The level's byte accounting.
    pub bytes: LevelBytes,
}

/// A brick whose read failed, and what failed.
type Failed = ([u32; 3], String);

/// One slice plane of a level: `nu × nv` values of component 0 (NaN where a brick failed).
struct Plane {
    nu: usize,
    nv: usize,
    values: Vec<f32>,
    failed: Vec<([u32; 3], String)>,
}

/// Reads the plane `slice` ⟂ `axis` of `level`, brick by brick (only the bricks it cuts).
fn read_plane(
    r: &ContainerReader,
    level: usize,
    axis: Axis,
    slice: u64,
) -> Result<Plane, InspectError> {
    let h = r.header();
    let lv = &h.plan.levels()[level];
    let (au, av) = axis.plane();
    let aw = axis.index();
    let b = h.plan.layout().edge();
    let g = h.plan.layout().ghost() as u64;
    let (nu, nv) = (lv.dims[au] as usize, lv.dims[av] as usize);
    let bw = (slice / b) as u32;
    let grid = lv.brick_grid;
    let bricks: Vec<[u32; 3]> = (0..grid[av])
        .flat_map(|j| (0..grid[au]).map(move |i| (i, j)))
        .map(|(i, j)| {
            let mut gpos = [0u32; 3];
            gpos[au] = i;
            gpos[av] = j;
            gpos[aw] = bw;
            gpos
        })
        .collect();
    let t = h.voxel_type;
    let stride = t.size() * h.components as usize;
    // Each brick yields its patch of the plane (core voxels only), or its error.
    let patches: Vec<Result<Vec<f32>, Failed>> = bricks
        .par_iter()
        .map(|&gp| {
            let sd = r.brick_dims(level, gp);
            let bytes = match r.read_brick(level, gp) {
                Ok(v) => v,
                Err(ContainerError::BadBrick { message, .. }) => return Err((gp, message)),
                Err(e) => return Err((gp, e.to_string())),
            };
            let cu = sd[au] - 2 * g;
            let cv = sd[av] - 2 * g;
            let lw = slice - bw as u64 * b + g;
            let mut out = Vec::with_capacity((cu * cv) as usize);
            for lvv in 0..cv {
                for luu in 0..cu {
                    let mut l = [0u64; 3];
                    l[au] = luu + g;
                    l[av] = lvv + g;
                    l[aw] = lw;
                    let idx = ((l[2] * sd[1] + l[1]) * sd[0] + l[0]) as usize * stride;
                    out.push(match bytes.get(idx..idx + t.size()) {
                        Some(s) => t.read_f64_le(s) as f32,
                        None => f32::NAN,
                    });
                }
            }
            Ok(out)
        })
        .collect();
    let mut values = vec![f32::NAN; nu * nv];
    let mut failed = Vec::new();
    for (gp, p) in bricks.iter().zip(patches) {
        match p {
            Ok(patch) => {
                let (u0, v0) = (gp[au] as usize * b as usize, gp[av] as usize * b as usize);
                let cu = (nu - u0).min(b as usize);
                for (k, row) in patch.chunks(cu).enumerate() {
                    let o = (v0 + k) * nu + u0;
                    values[o..o + row.len()].copy_from_slice(row);
                }
            }
            Err(f) => failed.push(f),
        }
    }
    Ok(Plane {
        nu,
        nv,
        values,
        failed,
    })
}

/// The finest level at or above `level` whose slice plane has at most `w × h` voxels along the
/// picture's axes (the coarsest level when none has).
fn source_level(r: &ContainerReader, level: usize, axis: Axis, w: u32, h: u32) -> usize {
    let (au, av) = axis.plane();
    let levels = &r.header().plan.levels();
    (level..levels.len())
        .find(|&k| levels[k].dims[au] <= w as u64 && levels[k].dims[av] <= h as u64)
        .unwrap_or(levels.len() - 1)
}

/// Grey level of `v` in the display window (NaN black).
fn grey(v: f32, win: [f64; 2]) -> u8 {
    if v.is_nan() {
        return 0;
    }
    let t = ((v as f64 - win[0]) / (win[1] - win[0])).clamp(0.0, 1.0);
    (t * 255.0).round() as u8
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    let mut c = [0u8; 3];
    for k in 0..3 {
        c[k] = (a[k] as f32 * (1.0 - t) + b[k] as f32 * t).round() as u8;
    }
    c
}

/// Colour of a statistic value on the legend's scale.
pub fn stat_colour(by: Stat, v: f64, range: [f64; 2]) -> Rgb {
    if by.categorical() {
        let cats = by.categories();
        return cats[(v as usize).min(cats.len() - 1)].1;
    }
    let t = if range[1] > range[0] {
        (v - range[0]) / (range[1] - range[0])
    } else {
        0.5
    };
    raster::ramp(t)
}

/// Range of the statistic over every brick of `level` (so that all slices share one legend).
pub fn stat_range(r: &ContainerReader, level: usize, by: Stat) -> [f64; 2] {
    let g = r.header().plan.levels()[level].brick_grid;
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (i, e) in r.level_entries(level).iter().enumerate() {
        let gp = super::grid_of(i, g);
        if let Some(v) = by.value(e, brick_logical_bytes(r, level, gp)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        [0.0, 1.0]
    } else {
        [lo, hi]
    }
}

/// Paints one pixel of a brick of class `class` at canvas position `(x, y)`.
fn brick_pixel(class: BrickClass, data: Rgb, tint: Option<Rgb>, x: i32, y: i32) -> Rgb {
    let tinted = match tint {
        Some(t) => mix(data, t, TINT),
        None => data,
    };
    match class {
        BrickClass::Stored => tinted,
        BrickClass::Constant => {
            if (x + y).rem_euclid(HATCH) == 0 {
                mix(tinted, [255, 255, 255], 0.75)
            } else {
                tinted
            }
        }
        BrickClass::Absent => ABSENT[(((x / CHECKER) + (y / CHECKER)) & 1) as usize],
        BrickClass::Corrupt => CORRUPT,
    }
}

/// Draws a legend swatch of `class` into `[x0, x0+w) × [y0, y0+h)`.
pub fn swatch(c: &mut Canvas, class: BrickClass, tint: Rgb, x0: i32, y0: i32, w: i32, h: i32) {
    let data = [110, 110, 110];
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            c.set(x, y, brick_pixel(class, data, Some(tint), x, y));
        }
    }
    if class == BrickClass::Corrupt {
        let clip = [x0, x0 + w, y0, y0 + h];
        c.line(x0, y0, x0 + w - 1, y0 + h - 1, [0, 0, 0], 2, clip);
        c.line(x0, y0 + h - 1, x0 + w - 1, y0, [0, 0, 0], 2, clip);
    }
    c.frame(x0, y0, x0 + w, y0 + h, GRID);
}

/// Draws the map of `opts` for the container `r`.
pub fn render(r: &ContainerReader, opts: &MapOptions) -> Result<MapImage, InspectError> {
    let h = r.header();
    let nlev = h.plan.levels().len();
    if opts.level >= nlev {
        return Err(InspectError::Usage(format!(
            "{}: --level {} does not exist (levels 0..={})",
            r.path().display(),
            opts.level,
            nlev - 1
        )));
    }
    let lv = &h.plan.levels()[opts.level];
    let (au, av) = opts.axis.plane();
    let aw = opts.axis.index();
    let slice = opts.slice.unwrap_or(lv.dims[aw] / 2);
    if slice >= lv.dims[aw] {
        return Err(InspectError::Usage(format!(
            "{}: --slice {slice} is outside level {} along {} (0..={})",
            r.path().display(),
            opts.level,
            opts.axis.name(),
            lv.dims[aw] - 1
        )));
    }
    let max_px = opts.max_px.clamp(16, 4096);
    // World extent of the plane and the map area's pixel size (aspect kept in world units).
    let ext_u = lv.dims[au] as f64 * lv.spacing[au];
    let ext_v = lv.dims[av] as f64 * lv.spacing[av];
    let ppw = max_px as f64 / ext_u.max(ext_v).max(f64::MIN_POSITIVE);
    let mw = ((ext_u * ppw).round() as u32).clamp(1, max_px);
    let mh = ((ext_v * ppw).round() as u32).clamp(1, max_px);

    let src = source_level(r, opts.level, opts.axis, mw, mh);
    let slv = &h.plan.levels()[src];
    // Slice of the source level holding the mapped slice (block edges line up: factor ratios).
    let fr = |a: usize| (slv.factor[a] / lv.factor[a].max(1)).max(1);
    let src_slice = (slice / fr(aw)).min(slv.dims[aw] - 1);
    let plane = read_plane(r, src, opts.axis, src_slice)?;

    // Classes of the shown bricks of the mapped level, and the corrupt ones.
    let b = h.plan.layout().edge();
    let bw = (slice / b) as u32;
    let grid = lv.brick_grid;
    let bg = h.value_range[0];
    let mut corrupt: Vec<([u32; 3], String)> = Vec::new();
    let mut verified = false;
    if src == opts.level {
        corrupt = plane.failed.clone();
        verified = true;
    } else if opts.verify {
        let shown: Vec<[u32; 3]> = (0..grid[av])
            .flat_map(|j| (0..grid[au]).map(move |i| (i, j)))
            .map(|(i, j)| {
                let mut gp = [0u32; 3];
                gp[au] = i;
                gp[av] = j;
                gp[aw] = bw;
                gp
            })
            .collect();
        corrupt = shown
            .par_iter()
            .filter_map(|&gp| match r.read_brick(opts.level, gp) {
                Ok(_) => None,
                Err(e) => Some((gp, e.to_string())),
            })
            .collect();
        verified = true;
    }
    let corrupt_set: BTreeMap<[u32; 3], ()> = corrupt.iter().map(|(g, _)| (*g, ())).collect();
    let range = stat_range(r, opts.level, opts.by);
    let mut classes = vec![BrickClass::Stored; (grid[au] * grid[av]) as usize];
    let mut tints: Vec<Option<Rgb>> = vec![None; classes.len()];
    let mut counts = [0u64; 4];
    for j in 0..grid[av] {
        for i in 0..grid[au] {
            let mut gp = [0u32; 3];
            gp[au] = i;
            gp[av] = j;
            gp[aw] = bw;
            let e = r.brick(opts.level, gp).ok_or_else(|| {
                InspectError::Usage(format!("{}: no brick {gp:?}", r.path().display()))
            })?;
            let class = if corrupt_set.contains_key(&gp) {
                BrickClass::Corrupt
            } else {
                BrickClass::of(e, bg)
            };
            let k = (j * grid[au] + i) as usize;
            classes[k] = class;
            tints[k] = opts
                .by
                .value(e, brick_logical_bytes(r, opts.level, gp))
                .map(|v| stat_colour(opts.by, v, range));
            counts[BrickClass::ALL
                .iter()
                .position(|&c| c == class)
                .unwrap_or(0)] += 1;
        }
    }

    // Layout.
    let (left, top) = if opts.legend { (46, 64) } else { (34, 22) };
    let bottom = 46;
    let panel = if opts.legend { 340 } else { 0 };
    let width = left + mw as i32 + 24 + if opts.legend { panel } else { 70 };
    let height = (top + mh as i32 + bottom).max(if opts.legend { 600 } else { 0 });
    let mut c = Canvas::new(width as u32, height as u32, BACKGROUND);
    let frame = [left, top, left + mw as i32, top + mh as i32];
    let win = display_window(r);

    // Pixels: level-L voxel coordinate of each pixel centre, its brick and its source voxel.
    let lvox = |p: u32, m: u32, n: u64| (((p as f64 + 0.5) / m as f64) * n as f64) as u64;
    let col_vox: Vec<u64> = (0..mw).map(|p| lvox(p, mw, lv.dims[au])).collect();
    let row_vox: Vec<u64> = (0..mh).map(|p| lvox(p, mh, lv.dims[av])).collect();
    for (py, &vv) in row_vox.iter().enumerate() {
        let sv = ((vv / fr(av)) as usize).min(plane.nv - 1);
        let bj = (vv / b) as u32;
        for (px, &vu) in col_vox.iter().enumerate() {
            let su = ((vu / fr(au)) as usize).min(plane.nu - 1);
            let bi = (vu / b) as u32;
            let k = (bj * grid[au] + bi) as usize;
            let gv = grey(plane.values[sv * plane.nu + su], win);
            let (x, y) = (left + px as i32, top + py as i32);
            c.set(x, y, brick_pixel(classes[k], [gv; 3], tints[k], x, y));
        }
    }
    // Brick edges in pixels along each picture axis.
    let edges = |m: u32, n: u64, nb: u32| -> Vec<i32> {
        (0..=nb)
            .map(|i| {
                let v = (i as u64 * b).min(n) as f64 / n as f64;
                (v * m as f64).round() as i32
            })
            .collect()
    };
    let eu = edges(mw, lv.dims[au], grid[au]);
    let ev = edges(mh, lv.dims[av], grid[av]);
    for j in 0..grid[av] as usize {
        for i in 0..grid[au] as usize {
            if classes[j * grid[au] as usize + i] == BrickClass::Corrupt {
                let (x0, x1) = (left + eu[i], left + eu[i + 1] - 1);
                let (y0, y1) = (top + ev[j], top + ev[j + 1] - 1);
                let clip = [x0, x1 + 1, y0, y1 + 1];
                c.line(x0, y0, x1, y1, [0, 0, 0], 2, clip);
                c.line(x0, y1, x1, y0, [0, 0, 0], 2, clip);
            }
        }
    }
    for &x in &eu[1..eu.len() - 1] {
        c.fill(left + x, top, left + x + 1, top + mh as i32, GRID);
    }
    for &y in &ev[1..ev.len() - 1] {
        c.fill(left, top + y, left + mw as i32, top + y + 1, GRID);
    }
    c.frame(frame[0] - 1, frame[1] - 1, frame[2] + 1, frame[3] + 1, INK);

    // Brick indices along the top and the left, thinned to fit.
    let names = ["x", "y", "z"];
    let label_every = |edges: &[i32], widest: i32| {
        let cell = edges
            .windows(2)
            .map(|w| w[1] - w[0])
            .min()
            .unwrap_or(1)
            .max(1);
        ((widest + 4) / cell + 1) as usize
    };
    let ku = label_every(&eu, Font::Small.width(&format!("{}", grid[au])));
    for i in (0..grid[au] as usize).step_by(ku) {
        let x = left + (eu[i] + eu[i + 1]) / 2;
        c.text(
            x,
            top - 13,
            &i.to_string(),
            Font::Small,
            MUTED,
            Anchor::Centre,
        );
    }
    let kv = label_every(&ev, Font::Small.height());
    for j in (0..grid[av] as usize).step_by(kv) {
        let y = top + (ev[j] + ev[j + 1]) / 2 - 5;
        c.text(
            left - 5,
            y,
            &j.to_string(),
            Font::Small,
            MUTED,
            Anchor::Right,
        );
    }
    c.text(
        left + mw as i32 + 4,
        top - 13,
        &format!("brick {} ->", names[au]),
        Font::Small,
        MUTED,
        Anchor::Left,
    );
    let down = format!("<- brick {}", names[av]);
    if (mh as i32) >= Font::Small.width(&down) + 8 {
        c.text_vertical(8, top + mh as i32 / 2, &down, Font::Small, MUTED);
    } else {
        c.text(2, top - 13, names[av], Font::Small, MUTED, Anchor::Left);
    }

    // Scale bar in world units (mm).
    // the largest of 1, 2, 5 × 10^k that is at most a quarter of the width
    let len = raster::nice_floor(ext_u / 4.0);
    let len_px = (len * ppw).round() as i32;
    let sy = top + mh as i32 + 14;
    c.fill(left, sy, left + len_px, sy + 4, INK);
    c.fill(left, sy - 3, left + 1, sy + 7, INK);
    c.fill(left + len_px - 1, sy - 3, left + len_px, sy + 7, INK);
    c.text(
        left + len_px + 8,
        sy - 4,
        &format!("{} mm", fmt_num(len)),
        Font::Normal,
        INK,
        Anchor::Left,
    );
    let bytes = level_bytes(r, opts.level);
    if opts.legend {
        draw_title(&mut c, r, opts, slice, src);
        draw_panel(
            &mut c,
            PanelInput {
                x: left + mw as i32 + 24,
                y: top,
                by: opts.by,
                range,
                counts,
                verified,
                bytes,
                level: opts.level,
                src,
            },
        );
    }
    Ok(MapImage {
        canvas: c,
        frame,
        slice,
        source_level: src,
        verified,
        counts,
        corrupt,
        background_corrupt: if src == opts.level {
            Vec::new()
        } else {
            plane.failed
        },
        stat_range: range,
        bytes,
    })
}

fn draw_title(c: &mut Canvas, r: &ContainerReader, opts: &MapOptions, slice: u64, src: usize) {
    let h = r.header();
    let lv = &h.plan.levels()[opts.level];
    let name = r
        .path()
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let aw = opts.axis.index();
    let world = lv.origin[aw] + slice as f64 * lv.spacing[aw];
    c.text(
        12,
        8,
        &format!(
            "{name}  level {} (levels 0..{})",
            opts.level,
            h.plan.levels().len() - 1
        ),
        Font::Title,
        INK,
        Anchor::Left,
    );
    let place = if h.direction == volbrick_source::IDENTITY_DIRECTION {
        format!(", {} = {} mm", opts.axis.name(), fmt_num(world))
    } else {
        String::new()
    };
    let mut sub = format!(
        "slice {} = {slice} of 0..{}{place}   {}×{}×{} voxels, {}×{}×{} bricks",
        opts.axis.name(),
        lv.dims[aw] - 1,
        lv.dims[0],
        lv.dims[1],
        lv.dims[2],
        lv.brick_grid[0],
        lv.brick_grid[1],
        lv.brick_grid[2],
    );
    if src != opts.level {
        sub.push_str(&format!("; background from level {src}"));
    }
    c.text(12, 28, &sub, Font::Normal, MUTED, Anchor::Left);
}

struct PanelInput {
    x: i32,
    y: i32,
    by: Stat,
    range: [f64; 2],
    counts: [u64; 4],
    verified: bool,
    bytes: LevelBytes,
    level: usize,
    src: usize,
}

fn stat_label(by: Stat, v: f64) -> String {
    match by {
        Stat::Bytes => fmt_bytes(v.max(0.0) as u64),
        Stat::Ratio => format!("{}x", fmt_num((v * 100.0).round() / 100.0)),
        _ => fmt_num(v),
    }
}

fn draw_panel(c: &mut Canvas, p: PanelInput) {
    let (x, mut y) = (p.x, p.y);
    c.text(x, y, "Tint: ", Font::Title, INK, Anchor::Left);
    c.text(x + 54, y + 1, p.by.title(), Font::Normal, INK, Anchor::Left);
    y += 24;
    if p.by.categorical() {
        for &(name, col) in p.by.categories() {
            c.fill(x, y, x + 26, y + 16, col);
            c.frame(x, y, x + 26, y + 16, GRID);
            c.text(x + 34, y + 2, name, Font::Normal, INK, Anchor::Left);
            y += 22;
        }
    } else {
        // A vertical ramp, high values on top, with round ticks.
        let (bh, bw) = (160, 22);
        for k in 0..bh {
            let t = 1.0 - (k as f64 + 0.5) / bh as f64;
            c.fill(x, y + k, x + bw, y + k + 1, raster::ramp(t));
        }
        c.frame(x - 1, y - 1, x + bw + 1, y + bh + 1, INK);
        let [lo, hi] = p.range;
        // bytes tick at round numbers of the unit the labels use
        let unit = if p.by == Stat::Bytes {
            [1u64 << 30, 1 << 20, 1 << 10, 1]
                .into_iter()
                .find(|&u| hi >= u as f64)
                .unwrap_or(1) as f64
        } else {
            1.0
        };
        let mut ticks: Vec<f64> = raster::nice_ticks(lo / unit, hi / unit, 5)
            .into_iter()
            .map(|t| t * unit)
            .collect();
        if ticks.is_empty() || hi <= lo {
            ticks = vec![lo];
        }
        for t in ticks {
            let f = if hi > lo { (t - lo) / (hi - lo) } else { 0.5 };
            let ty = y + bh - (f * bh as f64).round() as i32;
            c.fill(x + bw, ty, x + bw + 5, ty + 1, INK);
            c.text(
                x + bw + 8,
                ty - 6,
                &stat_label(p.by, t),
                Font::Normal,
                INK,
                Anchor::Left,
            );
        }
        c.text(
            x + 150,
            y + 2,
            &format!("max {}", stat_label(p.by, hi)),
            Font::Small,
            MUTED,
            Anchor::Left,
        );
        c.text(
            x + 150,
            y + bh - 10,
            &format!("min {}", stat_label(p.by, lo)),
            Font::Small,
            MUTED,
            Anchor::Left,
        );
        if p.by == Stat::Ratio {
            c.text(
                x + 150,
                y + bh / 2 - 5,
                "(untinted: no payload)",
                Font::Small,
                MUTED,
                Anchor::Left,
            );
        }
        y += bh + 18;
    }
    y += 6;
    c.text(
        x,
        y,
        "Marks (bricks in this slice)",
        Font::Title,
        INK,
        Anchor::Left,
    );
    y += 22;
    let tint = raster::ramp(0.6);
    let desc = [
        "stored: payload in the file",
        "constant: one value, no payload",
        "absent: background (volume min)",
        "corrupt: checksum failed",
    ];
    for (k, class) in BrickClass::ALL.iter().enumerate() {
        swatch(c, *class, tint, x, y, 30, 20);
        c.text(x + 38, y + 4, desc[k], Font::Normal, INK, Anchor::Left);
        let n = if *class == BrickClass::Corrupt && !p.verified {
            "?".to_string()
        } else {
            p.counts[k].to_string()
        };
        c.text(x + 330, y + 4, &n, Font::Normal, INK, Anchor::Right);
        y += 26;
    }
    if !p.verified {
        c.text(
            x + 38,
            y - 6,
            "(not checked: use --verify)",
            Font::Small,
            MUTED,
            Anchor::Left,
        );
        y += 8;
    }
    y += 10;
    c.text(
        x,
        y,
        &format!("Bytes of level {}", p.level),
        Font::Title,
        INK,
        Anchor::Left,
    );
    y += 22;
    let b = p.bytes;
    let rows = [
        ("logical", fmt_bytes(b.logical), "core voxels x voxel size"),
        ("raw", fmt_bytes(b.raw), "decoded, with ghost layers"),
        ("stored", fmt_bytes(b.stored), "payloads after the codec"),
        ("on disk", fmt_bytes(b.on_disk), "payloads + 4 KiB padding"),
    ];
    for (name, v, what) in rows {
        c.text(x, y, name, Font::Normal, INK, Anchor::Left);
        c.text(x + 140, y, &v, Font::Normal, INK, Anchor::Right);
        c.text(x + 150, y, what, Font::Small, MUTED, Anchor::Left);
        y += 17;
    }
    let ratio = if b.stored == 0 {
        "no payload".to_string()
    } else {
        format!("{}x", fmt_num((b.ratio() * 100.0).round() / 100.0))
    };
    c.text(x, y, "ratio", Font::Normal, INK, Anchor::Left);
    c.text(x + 140, y, &ratio, Font::Normal, INK, Anchor::Right);
    c.text(
        x + 150,
        y,
        "logical / stored",
        Font::Small,
        MUTED,
        Anchor::Left,
    );
    y += 24;
    if p.src != p.level {
        c.text(
            x,
            y,
            &format!("Background voxels: level {} (downscaled)", p.src),
            Font::Small,
            MUTED,
            Anchor::Left,
        );
    }
}

/// Fewest voxels across a thumbnail's source level (coarser levels look like a few blocks).
pub const THUMB_MIN_VOXELS: u64 = 64;

/// A grey thumbnail of the middle z slice, `max_px` on its longer side, from the coarsest level
/// with at least [`THUMB_MIN_VOXELS`] voxels along x or y (the finest level if none has),
/// interpolated bilinearly.
/// Also returns the level read and the bricks of it whose read failed (drawn black).
pub fn thumbnail(r: &ContainerReader, max_px: u32) -> Result<Thumbnail, InspectError> {
    let h = r.header();
    let level = (0..h.plan.levels().len())
        .rev()
        .find(|&l| h.plan.levels()[l].dims[0].max(h.plan.levels()[l].dims[1]) >= THUMB_MIN_VOXELS)
        .unwrap_or(0);
    let lv = &h.plan.levels()[level];
    let plane = read_plane(r, level, Axis::Z, lv.dims[2] / 2)?;
    let ext_u = lv.dims[0] as f64 * lv.spacing[0];
    let ext_v = lv.dims[1] as f64 * lv.spacing[1];
    let s = max_px as f64 / ext_u.max(ext_v).max(f64::MIN_POSITIVE);
    let w = ((ext_u * s).round() as u32).clamp(1, max_px);
    let hh = ((ext_v * s).round() as u32).clamp(1, max_px);
    let win = display_window(r);
    let mut c = Canvas::new(w, hh, BACKGROUND);
    let at =
        |u: usize, v: usize| plane.values[v.min(plane.nv - 1) * plane.nu + u.min(plane.nu - 1)];
    for y in 0..hh {
        let fv = ((y as f64 + 0.5) / hh as f64 * plane.nv as f64 - 0.5).max(0.0);
        let (v0, tv) = (fv.floor() as usize, (fv - fv.floor()) as f32);
        for x in 0..w {
            let fu = ((x as f64 + 0.5) / w as f64 * plane.nu as f64 - 0.5).max(0.0);
            let (u0, tu) = (fu.floor() as usize, (fu - fu.floor()) as f32);
            let top = at(u0, v0) * (1.0 - tu) + at(u0 + 1, v0) * tu;
            let bot = at(u0, v0 + 1) * (1.0 - tu) + at(u0 + 1, v0 + 1) * tu;
            let g = grey(top * (1.0 - tv) + bot * tv, win);
            c.set(x as i32, y as i32, [g; 3]);
        }
    }
    Ok(Thumbnail {
        canvas: c,
        level,
        corrupt: plane.failed,
    })
}

/// A thumbnail, the level it shows and the bricks whose read failed.
#[derive(Debug, Clone)]
pub struct Thumbnail {
    /// The picture.
    pub canvas: Canvas,
    /// The level read.
    pub level: usize,
    /// Bricks of that level whose read failed.
    pub corrupt: Vec<([u32; 3], String)>,
}
