//! `extract … -o OUT.ome.zarr`: every level of a container as an OME-NGFF multiscale image.
//!
//! One Zarr array per level (`0`, `1`, …), axes `z, y, x` (C order, so x is fastest: the
//! container's own voxel order, no transpose). One chunk per brick, core voxels only (the ghost
//! layer is dropped), chunk shape = brick size, clipped at the far edges as Zarr does. Bricks are
//! read, cropped, zstd-compressed and stored in parallel, a bounded number at a time, so memory
//! stays at a few bricks per thread whatever the volume size. The whole store is written into a
//! hidden directory beside the output and renamed into place at the end. Format and geometry
//! mapping: docs/zarr.md.
use crate::container::ContainerReader;
use crate::extract::ExtractError;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::Path;
use std::sync::Arc;
use volbrick_output::StagedTree;
use volbrick_source::VoxelType;

/// Which OME-NGFF version (and so which Zarr format) to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NgffVersion {
    /// NGFF 0.4 on Zarr v2 (`.zgroup`, `.zattrs`, `.zarray`).
    V04,
    /// NGFF 0.5 on Zarr v3 (`zarr.json`).
    V05,
}

impl std::str::FromStr for NgffVersion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "0.4" => Ok(NgffVersion::V04),
            "0.5" => Ok(NgffVersion::V05),
            o => Err(format!("unknown NGFF version `{o}` (expected 0.4 or 0.5)")),
        }
    }
}

/// What [`export`] wrote.
#[derive(Debug, Clone)]
pub struct ExportSummary {
    /// Number of levels (arrays) written.
    pub levels: usize,
    /// Chunks (bricks) exported; chunks entirely of the fill value 0 are not stored, as Zarr
    /// allows.
    pub chunks: u64,
    /// Chunk or shard objects written (metadata not counted).
    pub objects: u64,
    /// Whether the direction matrix is not the identity (then NGFF readers lose it).
    pub direction_lost: bool,
}

/// The zstd level of the chunks (zarr-python's and zarrs' default is also moderate).
const ZSTD_LEVEL: i32 = 3;

fn zarr_err(path: &Path, e: impl std::fmt::Display) -> ExtractError {
    ExtractError::Usage(format!("{}: writing Zarr: {e}", path.display()))
}

fn dtype_v2(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "|u1",
        VoxelType::I8 => "|i1",
        VoxelType::U16 => "<u2",
        VoxelType::I16 => "<i2",
        VoxelType::U32 => "<u4",
        VoxelType::I32 => "<i4",
        VoxelType::U64 => "<u8",
        VoxelType::I64 => "<i8",
        VoxelType::F32 => "<f4",
        VoxelType::F64 => "<f8",
    }
}

fn dtype_v3(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "uint8",
        VoxelType::I8 => "int8",
        VoxelType::U16 => "uint16",
        VoxelType::I16 => "int16",
        VoxelType::U32 => "uint32",
        VoxelType::I32 => "int32",
        VoxelType::U64 => "uint64",
        VoxelType::I64 => "int64",
        VoxelType::F32 => "float32",
        VoxelType::F64 => "float64",
    }
}

/// The `multiscales` entry (same shape in 0.4 and 0.5, bar the `version` key).
fn multiscales(h: &crate::container::ContainerHeader, version: Option<&str>) -> Value {
    let datasets: Vec<Value> = h
        .plan
        .levels()
        .iter()
        .enumerate()
        .map(|(i, l)| {
            json!({
                "path": i.to_string(),
                "coordinateTransformations": [
                    {"type": "scale", "scale": [l.spacing[2], l.spacing[1], l.spacing[0]]},
                    {"type": "translation", "translation": [l.origin[2], l.origin[1], l.origin[0]]}
                ]
            })
        })
        .collect();
    let mut m = json!({
        "name": "volbrick",
        "axes": [
            {"name": "z", "type": "space", "unit": "millimeter"},
            {"name": "y", "type": "space", "unit": "millimeter"},
            {"name": "x", "type": "space", "unit": "millimeter"}
        ],
        "datasets": datasets,
        "type": h.plan.filter().name(),
        "metadata": {"description": "pyramid built by volbrick", "filter": h.plan.filter().name(), "halving": h.plan.halving().name()}
    });
    if let Some(v) = version {
        m["version"] = json!(v);
    }
    json!([m])
}

/// The extra `volbrick` attributes: what NGFF cannot say (documented in docs/zarr.md).
fn volbrick_attrs(h: &crate::container::ContainerHeader) -> Value {
    json!({
        "direction": h.direction,
        "space": "LPS",
        "axis_order": "x fastest; NGFF axes z,y,x",
        "value_range": h.value_range,
        "brick_size": h.plan.layout().brick_size().get(),
    })
}

/// Writes every level of `container` as OME-NGFF `version` to `out` (a directory), atomically,
/// through the publisher ([`crate::tempfiles::Staged::dir`]): into a hidden directory beside it
/// (dead writers' leftovers removed first), published by a no-replace rename at the end. An
/// existing `out` is an error unless `force`; then the new store is swapped in atomically
/// (`RENAME_EXCHANGE`) and the old one removed — only when `out` is a Zarr store or empty. An
/// `s3://` store is written object by object ([`crate::tempfiles::Staged::tree`]), nothing on
/// local disk.
pub fn export(
    container: &Path,
    out: &Path,
    version: NgffVersion,
    shard_bytes: Option<u64>,
    force: bool,
) -> Result<ExportSummary, ExtractError> {
    let publish_err = |e: crate::tempfiles::PublishError| match e {
        crate::tempfiles::PublishError::Io { path, source } => ExtractError::Io { path, source },
        other => ExtractError::Usage(other.to_string()),
    };
    crate::tempfiles::check_target_dir(out, force)
        .map_err(|e| ExtractError::Usage(format!("{} {e}", out.display())))?;
    if force && std::fs::symlink_metadata(out).is_ok() && !replaceable_store(out) {
        return Err(ExtractError::Usage(format!(
            "{}: --force replaces only a Zarr store or an empty folder; this is neither",
            out.display()
        )));
    }
    // the container is checked before anything is staged
    open_single_component(container)?;
    // an `s3://` store: each shard (or chunk) one object, PUT as it is built, nothing staged
    // on local disk; the metadata at the commit, the root's last
    let stage = crate::tempfiles::Staged::tree(out, force).map_err(publish_err)?;
    let summary = export_into(container, &stage, out, version, shard_bytes)?;
    stage.commit().map_err(publish_err)?;
    Ok(summary)
}

/// Writes every level of `container` into `stage`, any backend's staged tree (an object store's
/// included): one `put` per metadata file, chunk or shard. The caller checked the target and
/// commits the stage; `name` (the output) is for messages.
pub fn export_into(
    container: &Path,
    stage: &dyn StagedTree,
    name: &Path,
    version: NgffVersion,
    shard_bytes: Option<u64>,
) -> Result<ExportSummary, ExtractError> {
    let reader = open_single_component(container)?;
    write_store(&reader, stage, name, version, shard_bytes)
}

fn open_single_component(container: &Path) -> Result<Arc<ContainerReader>, ExtractError> {
    let reader = Arc::new(ContainerReader::open(container)?);
    if reader.header().components != 1 {
        return Err(ExtractError::Usage(format!(
            "{}: OME-Zarr export takes single-component volumes (this one has {} components)",
            container.display(),
            reader.header().components
        )));
    }
    Ok(reader)
}

/// Whether `--force` may replace `p`: an empty folder, or a Zarr store (group metadata at its
/// top), never any other folder or file.
fn replaceable_store(p: &Path) -> bool {
    let Ok(mut rd) = std::fs::read_dir(p) else {
        return false;
    };
    if rd.next().is_none() {
        return true;
    }
    [".zgroup", ".zattrs", "zarr.json", ".zarray"]
        .iter()
        .any(|f| p.join(f).is_file())
}

/// Inner chunks of a shard encoded at once (in parallel) before they are written out.
const SHARD_BATCH: usize = 64;

/// The default `--shard-bytes` of an NGFF 0.5 export: 256 MiB of decoded voxels per shard.
pub const DEFAULT_SHARD_BYTES: u64 = 256 << 20;

/// The distinct numbers of chunks per shard along an axis of `g` chunks, `ceil(g / n)` for
/// n = 1, 2, …, largest first.
fn shard_options(g: u64) -> Vec<u64> {
    let mut v = Vec::new();
    let mut n = 1;
    while n <= g {
        let k = g.div_ceil(n);
        v.push(k);
        n = if k > 1 { g.div_ceil(k - 1) } else { g + 1 };
    }
    v
}

/// How many chunks each shard of a level holds along x, y and z: the fewest shards such that
/// no shard covers more than `target` bytes of the level's voxels (`dims`, x first, `vb` bytes
/// each; padding past the level's edge not counted), at least one chunk each; among equals the
/// longest along x, then y, then z. A level of at most `target` bytes is one shard.
pub fn shard_chunks(dims: [u64; 3], chunk: [u64; 3], vb: u64, target: u64) -> [u64; 3] {
    let g: Vec<u64> = (0..3).map(|a| dims[a].div_ceil(chunk[a]).max(1)).collect();
    let covered = |a: usize, k: u64| (k * chunk[a]).min(dims[a]).max(1);
    let (ox, oy, oz) = (
        shard_options(g[0]),
        shard_options(g[1]),
        shard_options(g[2]),
    );
    let mut best = ([1, 1, 1], g[0] * g[1] * g[2]);
    for &kx in &ox {
        let ex = covered(0, kx).saturating_mul(vb);
        if ex > target && kx > 1 {
            continue;
        }
        for &ky in &oy {
            let ey = ex.saturating_mul(covered(1, ky));
            if ey > target && ky > 1 {
                continue;
            }
            let fits = oz
                .iter()
                .copied()
                .find(|&kz| ey.saturating_mul(covered(2, kz)) <= target);
            let Some(kz) = fits.or((kx == 1 && ky == 1).then_some(1)) else {
                continue;
            };
            let n = g[0].div_ceil(kx) * g[1].div_ceil(ky) * g[2].div_ceil(kz);
            // options come largest first, so the first of a count is the longest along x, y, z
            if n < best.1 {
                best = ([kx, ky, kz], n);
            }
        }
    }
    best.0
}

/// The chunk encoding both layouts use: `bytes` (little-endian), then zstd.
fn chunk_codecs() -> Value {
    json!([
        {"name": "bytes", "configuration": {"endian": "little"}},
        {"name": "zstd", "configuration": {"level": ZSTD_LEVEL, "checksum": false}}
    ])
}

/// Writes the store into `stage` (one `put` per metadata file, chunk or shard); errors name
/// `name` (the output). `shard_bytes` shards an NGFF 0.5 export.
fn write_store(
    reader: &ContainerReader,
    stage: &dyn StagedTree,
    name: &Path,
    version: NgffVersion,
    shard_bytes: Option<u64>,
) -> Result<ExportSummary, ExtractError> {
    let h = reader.header();
    let b = h.plan.layout().edge();
    let publish_err = |e: crate::tempfiles::PublishError| match e {
        crate::tempfiles::PublishError::Io { path, source } => ExtractError::Io { path, source },
        other => ExtractError::Usage(other.to_string()),
    };
    let put_json = |key: &str, v: &Value| -> Result<(), ExtractError> {
        let text = serde_json::to_vec_pretty(v).map_err(|e| zarr_err(name, e))?;
        stage.put(key, &text).map_err(publish_err)
    };
    match version {
        NgffVersion::V04 => {
            put_json(".zgroup", &json!({"zarr_format": 2}))?;
            put_json(
                ".zattrs",
                &json!({"multiscales": multiscales(h, Some("0.4")), "volbrick": volbrick_attrs(h)}),
            )?;
        }
        NgffVersion::V05 => put_json(
            "zarr.json",
            &json!({
                "zarr_format": 3,
                "node_type": "group",
                "attributes": {
                    "ome": {"version": "0.5", "multiscales": multiscales(h, None)},
                    "volbrick": volbrick_attrs(h)
                }
            }),
        )?,
    }
    let vb = h.voxel_bytes() as usize;
    let ghost = h.plan.layout().ghost() as usize;
    let (mut chunks, mut objects) = (0u64, 0u64);
    for (li, l) in h.plan.levels().iter().enumerate() {
        let shape = [l.dims[2], l.dims[1], l.dims[0]];
        let chunk = [b.min(shape[0]), b.min(shape[1]), b.min(shape[2])];
        let g = l.brick_grid;
        let grid = [g[0] as u64, g[1] as u64, g[2] as u64];
        // chunks per shard along x, y, z (one per object when not sharded)
        let k = match shard_bytes {
            Some(t) => shard_chunks(l.dims, [chunk[2], chunk[1], chunk[0]], vb as u64, t),
            None => [1, 1, 1],
        };
        let meta = match (version, shard_bytes) {
            (NgffVersion::V04, _) => json!({
                "zarr_format": 2,
                "shape": shape,
                "chunks": chunk,
                "dtype": dtype_v2(h.voxel_type),
                "compressor": {"id": "zstd", "level": ZSTD_LEVEL},
                "fill_value": 0,
                "order": "C",
                "filters": null,
                "dimension_separator": "/"
            }),
            (NgffVersion::V05, s) => {
                let (grid_shape, codecs) = match s {
                    None => (chunk, chunk_codecs()),
                    Some(_) => (
                        [chunk[0] * k[2], chunk[1] * k[1], chunk[2] * k[0]],
                        json!([{"name": "sharding_indexed", "configuration": {
                            "chunk_shape": chunk,
                            "codecs": chunk_codecs(),
                            "index_codecs": [
                                {"name": "bytes", "configuration": {"endian": "little"}},
                                {"name": "crc32c"}
                            ],
                            "index_location": "end"
                        }}]),
                    ),
                };
                json!({
                    "zarr_format": 3,
                    "node_type": "array",
                    "shape": shape,
                    "data_type": dtype_v3(h.voxel_type),
                    "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": grid_shape}},
                    "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
                    "fill_value": 0,
                    "codecs": codecs,
                    "dimension_names": ["z", "y", "x"],
                    "attributes": {}
                })
            }
        };
        let meta_key = match version {
            NgffVersion::V04 => format!("{li}/.zarray"),
            NgffVersion::V05 => format!("{li}/zarr.json"),
        };
        put_json(&meta_key, &meta)?;
        // One brick as a stored chunk: its core voxels, padded with 0 to the full chunk shape
        // at the far edges (Zarr's rule), zstd-compressed; `None` when all 0 (the fill value).
        let encode = |grid_xyz: [u32; 3]| -> Result<Option<Vec<u8>>, ExtractError> {
            let stored = reader.read_brick(li, grid_xyz)?;
            let sd = reader.brick_dims(li, grid_xyz);
            let core: Vec<usize> = sd.iter().map(|&d| d as usize - 2 * ghost).collect();
            let (sx, sy) = (sd[0] as usize, sd[1] as usize);
            let full = [chunk[2] as usize, chunk[1] as usize, chunk[0] as usize];
            let mut out = vec![0u8; full[0] * full[1] * full[2] * vb];
            for z in 0..core[2] {
                for y in 0..core[1] {
                    let src = (((z + ghost) * sy + y + ghost) * sx + ghost) * vb;
                    let dst = (z * full[1] + y) * full[0] * vb;
                    out[dst..dst + core[0] * vb].copy_from_slice(&stored[src..src + core[0] * vb]);
                }
            }
            if out.iter().all(|&v| v == 0) {
                return Ok(None);
            }
            volbrick_zarr::encode_zstd(&out, ZSTD_LEVEL)
                .map(Some)
                .map_err(|e| zarr_err(name, e))
        };
        let key = |idx: [u64; 3]| match version {
            NgffVersion::V04 => format!("{li}/{}/{}/{}", idx[0], idx[1], idx[2]),
            NgffVersion::V05 => format!("{li}/c/{}/{}/{}", idx[0], idx[1], idx[2]),
        };
        let n = (grid[0] * grid[1] * grid[2]) as usize;
        match shard_bytes {
            None => {
                // Bricks in grid order, in parallel, each chunk its own object: the output does
                // not depend on the thread count.
                let written: u64 = (0..n)
                    .into_par_iter()
                    .map(|i| -> Result<u64, ExtractError> {
                        let gi = [
                            (i as u64 % grid[0]) as u32,
                            ((i as u64 / grid[0]) % grid[1]) as u32,
                            (i as u64 / (grid[0] * grid[1])) as u32,
                        ];
                        match encode(gi)? {
                            Some(bytes) => {
                                stage
                                    .put(&key([gi[2] as u64, gi[1] as u64, gi[0] as u64]), &bytes)
                                    .map_err(publish_err)?;
                                Ok(1)
                            }
                            None => Ok(0),
                        }
                    })
                    .try_reduce(|| 0, |a, b| Ok(a + b))?;
                objects += written;
            }
            Some(_) => {
                // Shards one after another, each written out as it is built: its chunks in C
                // order, encoded SHARD_BATCH at a time in parallel, each batch appended to the
                // shard's file (on object storage: the parts of its upload go up meanwhile),
                // then the index. A shard of fill values only is not stored. Memory: one batch
                // and the upload's parts in flight.
                let sg = [
                    grid[0].div_ceil(k[0]),
                    grid[1].div_ceil(k[1]),
                    grid[2].div_ceil(k[2]),
                ];
                let inner = (k[0] * k[1] * k[2]) as usize;
                for sz in 0..sg[2] {
                    for sy in 0..sg[1] {
                        for sx in 0..sg[0] {
                            let mut index = volbrick_zarr::ShardIndexWriter::new(inner);
                            let mut file: Option<Box<dyn volbrick_output::TreeFile + '_>> = None;
                            for start in (0..inner).step_by(SHARD_BATCH) {
                                let end = (start + SHARD_BATCH).min(inner);
                                let parts: Vec<Option<Vec<u8>>> = (start..end)
                                    .into_par_iter()
                                    .map(|j| {
                                        let j = j as u64;
                                        let c = [
                                            sx * k[0] + j % k[0],
                                            sy * k[1] + (j / k[0]) % k[1],
                                            sz * k[2] + j / (k[0] * k[1]),
                                        ];
                                        if c[0] >= grid[0] || c[1] >= grid[1] || c[2] >= grid[2] {
                                            return Ok(None);
                                        }
                                        encode([c[0] as u32, c[1] as u32, c[2] as u32])
                                    })
                                    .collect::<Result<_, ExtractError>>()?;
                                for part in &parts {
                                    index.push(part.as_ref().map(Vec::len));
                                    let Some(bytes) = part else { continue };
                                    let f = match &mut file {
                                        Some(f) => f,
                                        None => file.insert(
                                            stage.open(&key([sz, sy, sx])).map_err(publish_err)?,
                                        ),
                                    };
                                    f.write(bytes).map_err(publish_err)?;
                                }
                            }
                            if let Some(mut f) = file {
                                f.write(&index.finish()).map_err(publish_err)?;
                                f.finish().map_err(publish_err)?;
                                objects += 1;
                            }
                        }
                    }
                }
            }
        }
        chunks += n as u64;
    }
    Ok(ExportSummary {
        levels: h.plan.levels().len(),
        chunks,
        objects,
        direction_lost: h.direction != volbrick_source::IDENTITY_DIRECTION,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_options_are_the_distinct_ceilings() {
        assert_eq!(shard_options(1), [1]);
        assert_eq!(shard_options(10), [10, 5, 4, 3, 2, 1]);
    }

    /// The bound with the default: at most one object per 64 MiB of level-0 data (one
    /// for a level below 64 MiB), over awkward sizes (a brick plus one voxel), brick sizes and
    /// voxel types whose bricks hold at most 64 MiB (the default 64³ bricks of any type; not
    /// 256³ f64 or 512³ bricks, where one brick is already more); no shard covers more than the
    /// target unless it is one chunk.
    #[test]
    fn default_shards_keep_one_object_per_64_mib_at_most() {
        let sizes = [1u64, 31, 65, 129, 257, 513, 1000, 1025, 2049, 4097, 6000];
        for b in [16u64, 64, 128, 256, 512] {
            for vb in [1u64, 2, 4, 8] {
                if b * b * b * vb > 64 << 20 {
                    continue;
                }
                for &x in &sizes {
                    for &y in &sizes[..8] {
                        for &z in &sizes[..8] {
                            let d = [x, y, z];
                            let c = d.map(|n| n.min(b));
                            let k = shard_chunks(d, c, vb, DEFAULT_SHARD_BYTES);
                            let n: u64 =
                                (0..3).map(|a| d[a].div_ceil(c[a]).div_ceil(k[a])).product();
                            let data = x * y * z * vb;
                            let allowed = data.div_ceil(64 << 20).max(1);
                            assert!(n <= allowed, "{d:?} b {b} vb {vb}: {n} shards > {allowed}");
                            let covered: u64 = (0..3).map(|a| (k[a] * c[a]).min(d[a])).product();
                            assert!(covered * vb <= DEFAULT_SHARD_BYTES || k == [1, 1, 1]);
                        }
                    }
                }
            }
        }
    }
}
