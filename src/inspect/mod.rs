//! Pictures of a container: the brick map of a slice ([`map`]), the histograms ([`histogram`])
//! and one self-contained HTML page with both and the level and brick tables ([`html`]).
//!
//! Everything but the map's background slice and the page's thumbnail comes from the index and
//! the metadata block; those two read voxels from a level coarse enough for the picture's size,
//! brick by brick. docs/inspect.md explains every mark and colour.
pub mod histogram;
pub mod html;
pub mod map;
pub mod raster;

use crate::container::{
    format, BrickEntry, ContainerError, ContainerReader, FLAG_CONSTANT, FLAG_HAS_INF, FLAG_HAS_NAN,
};
use crate::tempfiles::PublishError;
use std::path::PathBuf;

/// What went wrong making a picture.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The options do not fit this container (level, slice out of range): a usage error.
    #[error("{0}")]
    Usage(String),
    /// The container could not be read.
    #[error("{path}: {message}")]
    Container {
        /// The container.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The output could not be published.
    #[error(transparent)]
    Publish(#[from] PublishError),
}

impl InspectError {
    /// A container error, named after the file.
    pub fn container(r: &ContainerReader, e: &ContainerError) -> InspectError {
        InspectError::Container {
            path: r.path().to_path_buf(),
            message: e.to_string(),
        }
    }
}

/// The axis a map slice is perpendicular to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Axis {
    /// A y–z plane.
    X,
    /// An x–z plane.
    Y,
    /// An x–y plane (the default).
    #[default]
    Z,
}

impl Axis {
    /// 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The in-plane axes `(across, down)` of the picture.
    pub fn plane(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        }
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

impl std::str::FromStr for Axis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "x" => Ok(Axis::X),
            "y" => Ok(Axis::Y),
            "z" => Ok(Axis::Z),
            _ => Err(format!("unknown axis `{s}` (expected x, y or z)")),
        }
    }
}

/// The per-brick statistic a map tints bricks by (`--by`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stat {
    /// Stored payload bytes (0 for bricks without a payload).
    #[default]
    Bytes,
    /// Compression ratio: logical bytes (core voxels) / stored bytes.
    Ratio,
    /// Minimum value (component 0, ghosts included).
    Min,
    /// Maximum value.
    Max,
    /// Maximum − minimum.
    Range,
    /// Constant or not.
    Constant,
    /// The NaN / ±Inf flags.
    Flags,
}

impl Stat {
    /// The CLI spelling.
    pub fn name(self) -> &'static str {
        match self {
            Stat::Bytes => "bytes",
            Stat::Ratio => "ratio",
            Stat::Min => "min",
            Stat::Max => "max",
            Stat::Range => "range",
            Stat::Constant => "constant",
            Stat::Flags => "flags",
        }
    }

    /// What the legend calls it.
    pub fn title(self) -> &'static str {
        match self {
            Stat::Bytes => "stored bytes per brick",
            Stat::Ratio => "compression ratio (logical / stored)",
            Stat::Min => "brick minimum",
            Stat::Max => "brick maximum",
            Stat::Range => "brick range (max - min)",
            Stat::Constant => "constant or varying",
            Stat::Flags => "NaN / Inf flags",
        }
    }

    /// True for the statistics shown as classes instead of a ramp.
    pub fn categorical(self) -> bool {
        matches!(self, Stat::Constant | Stat::Flags)
    }

    /// The statistic of one brick: a number for the ramp statistics, a category index for the
    /// categorical ones; `None` where it is undefined (the ratio of a brick with no payload,
    /// the minimum of an all-NaN brick).
    pub fn value(self, e: &BrickEntry, logical_bytes: u64) -> Option<f64> {
        let finite = |v: f64| if v.is_nan() { None } else { Some(v) };
        match self {
            Stat::Bytes => Some(e.stored_len as f64),
            Stat::Ratio => (e.stored_len > 0).then(|| logical_bytes as f64 / e.stored_len as f64),
            Stat::Min => finite(e.min[0]),
            Stat::Max => finite(e.max[0]),
            Stat::Range => finite(e.max[0] - e.min[0]),
            Stat::Constant => Some(if e.flags & FLAG_CONSTANT != 0 {
                1.0
            } else {
                0.0
            }),
            Stat::Flags => Some(
                (if e.flags & FLAG_HAS_NAN != 0 {
                    1.0
                } else {
                    0.0
                }) + (if e.flags & FLAG_HAS_INF != 0 {
                    2.0
                } else {
                    0.0
                }),
            ),
        }
    }

    /// Names and colours of the categories of a categorical statistic.
    pub fn categories(self) -> &'static [(&'static str, raster::Rgb)] {
        match self {
            Stat::Constant => &[("varying", [0, 114, 178]), ("constant", [230, 159, 0])],
            Stat::Flags => &[
                ("finite only", [86, 180, 233]),
                ("has NaN", [213, 94, 0]),
                ("has Inf", [204, 121, 167]),
                ("NaN and Inf", [240, 228, 66]),
            ],
            _ => &[],
        }
    }
}

impl std::str::FromStr for Stat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "bytes" => Stat::Bytes,
            "ratio" => Stat::Ratio,
            "min" => Stat::Min,
            "max" => Stat::Max,
            "range" => Stat::Range,
            "constant" => Stat::Constant,
            "flags" => Stat::Flags,
            _ => {
                return Err(format!(
                    "unknown statistic `{s}` (expected bytes, ratio, min, max, range, constant or flags)"
                ))
            }
        })
    }
}

/// The four kinds of brick a map tells apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BrickClass {
    /// No payload, and uniform at the volume's minimum value: background, nothing stored.
    Absent,
    /// No payload: uniform at another value, kept in the index entry.
    Constant,
    /// A payload in the file (compressed or not).
    Stored,
    /// Its checksum (or decoding) failed when it was read.
    Corrupt,
}

impl BrickClass {
    /// The name used in legends, tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            BrickClass::Absent => "absent",
            BrickClass::Constant => "constant",
            BrickClass::Stored => "stored",
            BrickClass::Corrupt => "corrupt",
        }
    }

    /// All four, in legend order.
    pub const ALL: [BrickClass; 4] = [
        BrickClass::Stored,
        BrickClass::Constant,
        BrickClass::Absent,
        BrickClass::Corrupt,
    ];

    /// The class the index gives a brick (a read can still find it [`BrickClass::Corrupt`]).
    pub fn of(e: &BrickEntry, background: f64) -> BrickClass {
        if e.codec == format::CODEC_CONSTANT || e.flags & FLAG_CONSTANT != 0 {
            if e.min[0] == background && e.max[0] == background {
                BrickClass::Absent
            } else {
                BrickClass::Constant
            }
        } else {
            BrickClass::Stored
        }
    }
}

/// Byte accounting of one level, kept apart so that no ratio misleads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LevelBytes {
    /// Core voxels × voxel size: what the level holds, once.
    pub logical: u64,
    /// Decoded bricks with their ghost layers (the index's raw lengths).
    pub raw: u64,
    /// Payload bytes after the codec (ghosts included).
    pub stored: u64,
    /// Payload bytes with the 4 KiB alignment padding each payload starts on.
    pub on_disk: u64,
    /// Bricks of each class from the index: absent, constant, stored.
    pub absent: u64,
    /// Constant bricks.
    pub constant: u64,
    /// Bricks with a payload.
    pub stored_bricks: u64,
}

impl LevelBytes {
    /// Logical / stored (∞ when nothing is stored).
    pub fn ratio(&self) -> f64 {
        if self.stored == 0 {
            f64::INFINITY
        } else {
            self.logical as f64 / self.stored as f64
        }
    }
}

/// Core (logical) bytes of brick `grid` of `level`: its voxels without ghosts.
pub fn brick_logical_bytes(r: &ContainerReader, level: usize, grid: [u32; 3]) -> u64 {
    let h = r.header();
    let dims = h.plan.levels()[level].dims;
    h.plan
        .layout()
        .core_dims(dims, grid)
        .iter()
        .product::<u64>()
        * h.voxel_bytes()
}

/// Grid position of the `i`-th entry of a level (x fastest).
pub fn grid_of(i: usize, g: [u32; 3]) -> [u32; 3] {
    let (gx, gy) = (g[0] as usize, g[1] as usize);
    [
        (i % gx) as u32,
        ((i / gx) % gy) as u32,
        (i / (gx * gy)) as u32,
    ]
}

/// The byte accounting of `level`, from the index alone.
pub fn level_bytes(r: &ContainerReader, level: usize) -> LevelBytes {
    let h = r.header();
    let lv = &h.plan.levels()[level];
    let bg = h.value_range[0];
    let mut out = LevelBytes {
        logical: lv.dims.iter().product::<u64>() * h.voxel_bytes(),
        ..Default::default()
    };
    for e in r.level_entries(level) {
        out.raw += e.raw_len;
        out.stored += e.stored_len;
        out.on_disk += e.stored_len.next_multiple_of(format::PAYLOAD_ALIGN);
        match BrickClass::of(e, bg) {
            BrickClass::Absent => out.absent += 1,
            BrickClass::Constant => out.constant += 1,
            _ => out.stored_bricks += 1,
        }
    }
    out
}

/// Why the pyramid of `r` ends at its last level (the builder's rule, from its plan).
pub fn stop_explanation(r: &ContainerReader) -> String {
    let plan = &r.header().plan;
    let last = plan.levels().len() - 1;
    let lv = &plan.levels()[last];
    let b = plan.layout().edge();
    match plan.stop_reason() {
        Some(reason) => reason.explain(last, lv.dims, b),
        None => format!(
            "the container ends at level {last} before the builder's rule would stop it \
             (its {}×{}×{} voxels do not fit in one {b}³ brick)",
            lv.dims[0], lv.dims[1], lv.dims[2]
        ),
    }
}

/// Voxel-to-display window: the 0.5th and 99.5th percentiles of the stored histogram (the value
/// range when the histogram is empty).
pub fn display_window(r: &ContainerReader) -> [f64; 2] {
    let h = r.header();
    let hist = &h.histogram;
    let total: u64 = hist.counts.iter().sum();
    if total == 0 || hist.counts.is_empty() {
        return h.value_range;
    }
    let w = (hist.range[1] - hist.range[0]) / hist.counts.len() as f64;
    let at = |q: f64| {
        let want = (total as f64 * q).ceil() as u64;
        let mut acc = 0u64;
        for (i, &c) in hist.counts.iter().enumerate() {
            acc += c;
            if acc >= want.max(1) {
                return hist.range[0] + (i as f64 + 0.5) * w;
            }
        }
        hist.range[1]
    };
    let (lo, hi) = (at(0.005), at(0.995));
    if hi > lo {
        [lo, hi]
    } else {
        h.value_range
    }
}
