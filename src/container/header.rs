//! The header block, the brick index and the metadata block, encoded and decoded side by side
//! (docs/container-format.md gives the byte layout).
use super::format::{self, Cursor, PutLe};
use super::{BrickEntry, Codec, ContainerError, ContainerHeader, Histogram1D, Histogram2D};
use std::path::Path;
use volbrick_pyramid::{BrickLayout, BrickSize, Level, Plan, Summary};
use volbrick_source::Header;

/// Serialises the header block: the fixed part, then one record per level.
pub fn encode_header(h: &ContainerHeader) -> Vec<u8> {
    let plan = &h.plan;
    let mut hb = Vec::with_capacity(
        format::HEADER_FIXED_LEN + plan.levels().len() * format::LEVEL_RECORD_LEN,
    );
    for d in h.dims {
        hb.put(d);
    }
    hb.put(format::voxel_type_code(h.voxel_type));
    hb.put(h.components as u8);
    let (codec, level) = match h.codec {
        Codec::None => (format::CODEC_NONE, 0i8),
        Codec::Zstd(l) if h.shuffle => (format::CODEC_ZSTD_SHUFFLE, l as i8),
        Codec::Zstd(l) => (format::CODEC_ZSTD, l as i8),
    };
    hb.put(codec);
    hb.put(level as u8);
    hb.put(plan.layout().brick_size().get());
    hb.put(plan.layout().ghost());
    hb.put(plan.levels().len() as u32);
    for v in h
        .spacing
        .iter()
        .chain(&h.origin)
        .chain(&h.direction)
        .chain(&h.value_range)
    {
        hb.put(*v);
    }
    hb.put(format::filter_code(plan.filter()));
    hb.put(format::halving_code(plan.halving()));
    hb.put(h.value_flags);
    hb.put(format::LEVEL_RECORD_LEN as u32);
    hb.put(format::INDEX_ENTRY_LEN as u32);
    hb.put(0u32);
    debug_assert_eq!(hb.len(), format::HEADER_FIXED_LEN);
    for l in plan.levels() {
        for d in l.dims {
            hb.put(d);
        }
        for g in l.brick_grid {
            hb.put(g);
        }
        for f in l.factor {
            hb.put(f as u32);
        }
        hb.put(l.first_brick);
        hb.put(l.brick_count());
        for v in l.spacing.iter().chain(&l.origin) {
            hb.put(*v);
        }
    }
    hb
}

/// The header of a finished container of a volume with `source`'s header: the plan, the codec
/// and what the builder (`summary`) and the bricks (`entries`) say; `fields` open the metadata.
pub(crate) fn finished_header(
    source: &Header,
    plan: Plan,
    codec: Codec,
    shuffle: bool,
    summary: &Summary,
    entries: &[BrickEntry],
    fields: serde_json::Map<String, serde_json::Value>,
) -> Result<ContainerHeader, ContainerError> {
    let mut value_flags = 0u16;
    if summary.nan_count > 0 || entries.iter().any(|e| e.flags & format::FLAG_HAS_NAN != 0) {
        value_flags |= format::VALUE_FLAG_NAN;
    }
    if summary.inf_count > 0 || entries.iter().any(|e| e.flags & format::FLAG_HAS_INF != 0) {
        value_flags |= format::VALUE_FLAG_INF;
    }
    // The lowest major version that describes the file, so that 1.x readers read what they can.
    let uses_shuffle = entries
        .iter()
        .any(|e| e.codec == format::CODEC_ZSTD_SHUFFLE);
    Ok(ContainerHeader {
        format_major: if uses_shuffle {
            format::VERSION_MAJOR
        } else {
            format::VERSION_MAJOR_OLDEST
        },
        format_minor: format::VERSION_MINOR,
        dims: source.dims,
        voxel_type: source.voxel_type,
        components: source.components,
        spacing: source.spacing,
        origin: source.origin,
        direction: source.direction,
        value_range: summary.value_range,
        value_flags,
        codec,
        shuffle,
        plan,
        histogram: summary.histogram.clone(),
        histogram2d: summary.histogram2d.clone(),
        metadata: metadata(fields, summary)?,
    })
}

/// Parses and checks the header block of a file of format `major.minor`; `meta` is the parsed
/// metadata block (histograms and provenance). Returns the header and the length of one brick
/// index entry.
pub fn decode_header(
    hb: &[u8],
    major: u16,
    minor: u16,
    meta: serde_json::Value,
) -> Result<(ContainerHeader, usize), ContainerError> {
    let mut c = Cursor::new(hb, "header");
    let dims = [c.u64()?, c.u64()?, c.u64()?];
    let voxel_type = format::voxel_type(c.u8()?)?;
    let components = c.u8()? as u32;
    let codec_id = c.u8()?;
    let codec_level = c.u8()? as i8 as i32;
    let brick_size = c.u32()?;
    let ghost = c.u32()?;
    let nlevels = c.u32()? as usize;
    let mut f = [0f64; 3 + 3 + 9 + 2];
    for v in f.iter_mut() {
        *v = c.f64()?;
    }
    let filter = c.u8()?;
    let halving = c.u8()?;
    let value_flags = c.u16()?;
    let level_len = c.u32()? as usize;
    let entry_len = c.u32()? as usize;
    let corrupt = |m: String| ContainerError::Corrupt(format!("header: {m}"));
    if !(1..=4).contains(&components) {
        return Err(corrupt(format!("components {components}")));
    }
    let layout = BrickSize::new(brick_size)
        .and_then(|b| BrickLayout::new(b, ghost))
        .map_err(|_| corrupt(format!("brick size {brick_size} / ghost {ghost}")))?;
    if nlevels == 0
        || nlevels > 64
        || level_len < format::LEVEL_RECORD_LEN
        || entry_len < format::INDEX_ENTRY_LEN
    {
        return Err(corrupt(format!(
            "{nlevels} levels, record {level_len}, entry {entry_len} bytes"
        )));
    }
    let (filter, halving) = (format::filter(filter)?, format::halving(halving)?);
    volbrick_source::limits::check_volume(
        Path::new("container"),
        dims,
        voxel_type.size() as u64 * components as u64,
    )
    .map_err(|e| corrupt(e.to_string()))?;
    let mut levels = Vec::with_capacity(nlevels);
    let mut expect_first = 0u64;
    for l in 0..nlevels {
        c.seek(format::HEADER_FIXED_LEN + l * level_len);
        let ld = [c.u64()?, c.u64()?, c.u64()?];
        let grid = [c.u32()?, c.u32()?, c.u32()?];
        let factor = [c.u32()?, c.u32()?, c.u32()?];
        let first_brick = c.u64()?;
        let count = c.u64()?;
        let mut g = [0f64; 6];
        for v in g.iter_mut() {
            *v = c.f64()?;
        }
        let level = Level {
            dims: ld,
            spacing: [g[0], g[1], g[2]],
            origin: [g[3], g[4], g[5]],
            factor: factor.map(u64::from),
            brick_grid: grid,
            first_brick,
        };
        if ld.iter().zip(&dims).any(|(a, b)| *a == 0 || a > b)
            || grid != layout.grid(ld)
            || count != level.brick_count()
            || first_brick != expect_first
        {
            return Err(corrupt(format!("level {l} record is inconsistent")));
        }
        expect_first += count;
        levels.push(level);
    }
    if levels[0].dims != dims {
        return Err(corrupt("level 0 dims differ from the volume dims".into()));
    }
    let plan =
        Plan::from_levels(layout, filter, halving, levels).map_err(|e| corrupt(e.to_string()))?;
    let header = ContainerHeader {
        format_major: major,
        format_minor: minor,
        dims,
        voxel_type,
        components,
        spacing: [f[0], f[1], f[2]],
        origin: [f[3], f[4], f[5]],
        direction: f[6..15].try_into().expect("9 values"),
        value_range: [f[15], f[16]],
        value_flags,
        codec: if codec_id == format::CODEC_ZSTD || codec_id == format::CODEC_ZSTD_SHUFFLE {
            Codec::Zstd(codec_level)
        } else {
            Codec::None
        },
        shuffle: codec_id == format::CODEC_ZSTD_SHUFFLE,
        plan,
        histogram: hist1d(&meta),
        histogram2d: hist2d(&meta),
        metadata: meta,
    };
    Ok((header, entry_len))
}

/// Serialises the brick index (entries in pyramid order).
pub fn encode_index(entries: &[BrickEntry]) -> Vec<u8> {
    let mut ib = Vec::with_capacity(entries.len() * format::INDEX_ENTRY_LEN);
    for e in entries {
        ib.put(e.offset);
        ib.put(e.stored_len);
        ib.put(e.raw_len);
        ib.put(e.checksum);
        ib.put(e.codec);
        ib.put(e.flags as u8);
        ib.put(0u16);
        ib.put(0u32);
        for v in e.min.iter().chain(&e.max) {
            ib.put(*v);
        }
        ib.extend_from_slice(&e.constant);
    }
    ib
}

/// Parses and checks the brick index of a file of `file_len` bytes against its header.
pub fn decode_index(
    ib: &[u8],
    header: &ContainerHeader,
    entry_len: usize,
    file_len: u64,
) -> Result<Vec<BrickEntry>, ContainerError> {
    let plan = &header.plan;
    let total = plan.brick_count();
    if (ib.len() / entry_len) as u64 != total || ib.len() % entry_len != 0 {
        return Err(ContainerError::Corrupt(format!(
            "brick index holds {} bytes, the levels need {total} entries of {entry_len} bytes",
            ib.len()
        )));
    }
    let vb = header.voxel_bytes();
    let known = if header.format_major >= 2 {
        format::CODEC_ZSTD_SHUFFLE
    } else {
        format::CODEC_CONSTANT
    };
    let mut entries = Vec::with_capacity(total as usize);
    for (l, lv) in plan.levels().iter().enumerate() {
        for k in 0..lv.brick_grid[2] {
            for j in 0..lv.brick_grid[1] {
                for i in 0..lv.brick_grid[0] {
                    let n = entries.len();
                    let mut c = Cursor::new(&ib[n * entry_len..(n + 1) * entry_len], "brick index");
                    let offset = c.u64()?;
                    let stored_len = c.u64()?;
                    let raw_len = c.u64()?;
                    let checksum = c.u64()?;
                    let codec = c.u8()?;
                    let flags = c.u8()? as u32;
                    c.take(6)?;
                    let mut mm = [0f64; 8];
                    for v in mm.iter_mut() {
                        *v = c.f64()?;
                    }
                    let constant: [u8; 32] = c.take(32)?.try_into().expect("32 bytes");
                    let bd = plan.brick_dims(l, [i, j, k]);
                    let want_raw = bd[0] * bd[1] * bd[2] * vb;
                    let fits = offset
                        .checked_add(stored_len)
                        .is_some_and(|e| e <= file_len);
                    if raw_len != want_raw || !fits || codec > known {
                        return Err(ContainerError::Corrupt(format!(
                            "brick index entry of level {l} grid [{i},{j},{k}] is inconsistent"
                        )));
                    }
                    entries.push(BrickEntry {
                        offset,
                        stored_len,
                        raw_len,
                        checksum,
                        codec,
                        flags,
                        min: mm[..4].try_into().expect("4 values"),
                        max: mm[4..].try_into().expect("4 values"),
                        constant,
                    });
                }
            }
        }
    }
    Ok(entries)
}

/// The metadata block's JSON: the writer's `fields` (provenance and the like, in their order),
/// then the builder's counts and histograms (read back by [`decode_header`]).
pub fn metadata(
    mut fields: serde_json::Map<String, serde_json::Value>,
    summary: &Summary,
) -> Result<serde_json::Value, ContainerError> {
    let bad = |e: serde_json::Error| ContainerError::Request(e.to_string());
    fields.insert(
        "counts".into(),
        serde_json::json!({"nan": summary.nan_count, "inf": summary.inf_count}),
    );
    fields.insert(
        "histogram".into(),
        serde_json::to_value(&summary.histogram).map_err(bad)?,
    );
    fields.insert(
        "histogram2d".into(),
        serde_json::to_value(&summary.histogram2d).map_err(bad)?,
    );
    Ok(serde_json::Value::Object(fields))
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default()
}

fn u64s(v: &serde_json::Value) -> Vec<u64> {
    v.as_array()
        .map(|a| a.iter().filter_map(|x| x.as_u64()).collect())
        .unwrap_or_default()
}

fn pair(v: &[f64]) -> [f64; 2] {
    [
        v.first().copied().unwrap_or(0.0),
        v.get(1).copied().unwrap_or(0.0),
    ]
}

/// The level-0 histogram of a metadata block (empty where it has none).
fn hist1d(meta: &serde_json::Value) -> Histogram1D {
    let h = &meta["histogram"];
    Histogram1D {
        range: pair(&f64s(&h["range"])),
        counts: u64s(&h["counts"]),
    }
}

/// The 2D histogram of a metadata block (empty where it has none).
fn hist2d(meta: &serde_json::Value) -> Histogram2D {
    let h = &meta["histogram2d"];
    let b = u64s(&h["bins"]);
    Histogram2D {
        value_range: pair(&f64s(&h["value_range"])),
        grad_range: pair(&f64s(&h["grad_range"])),
        bins: [
            b.first().copied().unwrap_or(0) as u32,
            b.get(1).copied().unwrap_or(0) as u32,
        ],
        counts: u64s(&h["counts"]),
    }
}
