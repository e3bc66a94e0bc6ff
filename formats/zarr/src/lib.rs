//! OME-Zarr (OME-NGFF 0.4 on Zarr v2, 0.5 on Zarr v3) and plain 3D Zarr arrays as a
//! [`VolumeSource`].
//!
//! [`open`] reads level 0 (the first dataset of the first multiscale) of an NGFF image, or a
//! plain Zarr array directory. Geometry: the last three axes are z, y, x (C order, x fastest,
//! which is volbrick's voxel order); leading axes (t, c) must have size 1. Spacing is the
//! dataset's `scale` (times the multiscale's own scale, if any), origin its `translation`; the
//! direction comes from the `volbrick` group attribute when present (volbrick's own exports),
//! else identity. Chunks are decoded one row of chunks (all chunks of one chunk-z index) at a
//! time, so memory stays at one chunk row.
//!
//! Every metadata field used (shape, chunk shape, data type, fill value, chunk key separator,
//! codecs) is checked before anything is allocated, sizes with overflow-safe arithmetic; a chunk
//! is at most [`MAX_CHUNK_BYTES`] decoded. The codec chain (`codec`: v2 `compressor` zstd, gzip,
//! zlib or blosc and `order` C/F; v3 `transpose`, `bytes` of either byte order, then zstd, gzip,
//! zlib, blosc, crc32c, or `sharding_indexed` over such a chain) is run here, each step stopping
//! at the size the array declares: zarrs decodes zstd and gzip streams to their end, so 100 KB of
//! concatenated frames would cost gigabytes before a size check. A sharded array's shard index is
//! read by range, then only the byte range of each inner chunk needed. Every byte is read
//! through the opener (`Kind::ZarrMeta`, `Kind::ZarrChunk`).
//!
//! Missing chunks: Zarr v3 always defines `fill_value`, and a missing chunk reads as it. A Zarr
//! v2 array whose `fill_value` is `null` leaves missing chunks undefined; such a chunk is an
//! error naming the chunk's file, never silently zeros. A store in which no chunk exists at all
//! is an error (usually a `dimension_separator` that does not match the files) unless
//! [`ZarrOptions::allow_empty`].
#![deny(missing_docs)]

use serde_json::Value;
use std::ops::Range;
use std::path::{Path, PathBuf};
use volbrick_source::endian::Endian;
use volbrick_source::{Header, SequentialCursor, SourceError, VolumeSource, VoxelType};

mod codec;
pub use codec::{encode_shard, encode_zstd, ShardIndexWriter};
use codec::{is_permutation, BytesCodec, Pipeline, Sharding, BYTES_CODECS, MAX_SHARD_ENTRIES};

/// Whether `path` looks like a Zarr store volbrick reads: a directory whose name ends `.zarr`,
/// or one holding `.zattrs`/`zarr.json` with `multiscales`, or a `.zarray`.
/// An `s3://` prefix is a folder when its key ends in `/` or `.zarr`.
pub fn looks_like_zarr(path: &Path) -> bool {
    if !(volbrick_opener::is_dir(path) || is_remote_store(path)) {
        return false;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".zarr") || volbrick_opener::is_file(&path.join(".zarray")) {
        return true;
    }
    [".zattrs", "zarr.json"].iter().any(|f| {
        volbrick_opener::read_string(&path.join(f), volbrick_opener::Kind::ZarrMeta)
            .is_ok_and(|s| s.contains("multiscales"))
    })
}

/// Whether `path` is an `s3://` URL naming a store by its name (`….zarr`, no trailing `/`).
pub fn is_remote_store(path: &Path) -> bool {
    path.to_str().is_some_and(|s| {
        volbrick_opener::backend::s3_url(path).is_ok_and(|u| u.is_some())
            && s.to_ascii_lowercase().ends_with(".zarr")
    })
}

/// Reads a JSON metadata file; errors name the file (and the line/column of a syntax error).
fn read_json(path: &Path) -> Result<Value, SourceError> {
    // the opener caps metadata at MAX_TEXT_HEADER_BYTES and refuses devices and FIFOs
    let text = volbrick_opener::read_string(path, volbrick_opener::Kind::ZarrMeta)
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    serde_json::from_str(&text)
        .map_err(|e| SourceError::malformed(path, format!("not valid JSON: {e}")))
}

fn num_list(file: &Path, field: &str, v: &Value, n: usize) -> Result<Vec<f64>, SourceError> {
    let a = v
        .as_array()
        .ok_or_else(|| SourceError::field(file, field, "expected a list of numbers"))?;
    if a.len() != n {
        return Err(SourceError::field(
            file,
            field,
            format!("expected {n} numbers, got {}", a.len()),
        ));
    }
    a.iter()
        .map(|x| {
            x.as_f64()
                .filter(|f| f.is_finite())
                .ok_or_else(|| SourceError::field(file, field, format!("`{x}` is not a number")))
        })
        .collect()
}

/// Geometry from the group: dataset path, per-axis scale and translation (array axis order).
struct Multiscale {
    path: String,
    scale: Option<Vec<f64>>,
    translation: Option<Vec<f64>>,
    global_scale: Option<Vec<f64>>,
    global_translation: Option<Vec<f64>>,
    ndim: usize,
    direction: Option<[f64; 9]>,
    version: &'static str,
}

/// A dataset's (scale, translation), each optional, in array axis order.
type Transforms = (Option<Vec<f64>>, Option<Vec<f64>>);

fn transforms(
    file: &Path,
    field: &str,
    v: Option<&Value>,
    n: usize,
) -> Result<Transforms, SourceError> {
    let (mut s, mut t) = (None, None);
    let Some(v) = v else { return Ok((s, t)) };
    let list = v
        .as_array()
        .ok_or_else(|| SourceError::field(file, field, "expected a list of transformations"))?;
    for (i, tr) in list.iter().enumerate() {
        let f = format!("{field}[{i}]");
        match tr.get("type").and_then(Value::as_str) {
            Some("scale") => {
                s = Some(num_list(
                    file,
                    &format!("{f}.scale"),
                    tr.get("scale").unwrap_or(&Value::Null),
                    n,
                )?)
            }
            Some("translation") => {
                t = Some(num_list(
                    file,
                    &format!("{f}.translation"),
                    tr.get("translation").unwrap_or(&Value::Null),
                    n,
                )?)
            }
            Some("identity") => {}
            Some(o) => {
                return Err(SourceError::unsupported(
                    file,
                    format!("{f}: transformation type `{o}`"),
                ))
            }
            None => return Err(SourceError::field(file, format!("{f}.type"), "missing")),
        }
    }
    Ok((s, t))
}

fn multiscale(
    file: &Path,
    attrs: &Value,
    version: &'static str,
) -> Result<Multiscale, SourceError> {
    let ms = attrs
        .get("multiscales")
        .and_then(Value::as_array)
        .and_then(|a| a.first())
        .ok_or_else(|| SourceError::field(file, "multiscales", "missing or empty"))?;
    let axes = ms
        .get("axes")
        .and_then(Value::as_array)
        .ok_or_else(|| SourceError::field(file, "multiscales[0].axes", "missing"))?;
    let n = axes.len();
    if n < 3 {
        return Err(SourceError::field(
            file,
            "multiscales[0].axes",
            format!("{n} axes; a volume needs three spatial axes (z, y, x)"),
        ));
    }
    for (i, a) in axes[n - 3..].iter().enumerate() {
        let ty = a.get("type").and_then(Value::as_str);
        if ty.is_some_and(|t| t != "space") {
            return Err(SourceError::unsupported(
                file,
                format!(
                    "multiscales[0].axes[{}] is of type `{}`; the last three axes must be spatial",
                    n - 3 + i,
                    ty.unwrap_or_default()
                ),
            ));
        }
    }
    let ds = ms
        .get("datasets")
        .and_then(Value::as_array)
        .and_then(|a| a.first())
        .ok_or_else(|| SourceError::field(file, "multiscales[0].datasets", "missing or empty"))?;
    let path = ds
        .get("path")
        .and_then(Value::as_str)
        .ok_or_else(|| SourceError::field(file, "multiscales[0].datasets[0].path", "missing"))?
        .to_string();
    if path.split('/').any(|c| c == ".." || c.is_empty()) {
        return Err(SourceError::field(
            file,
            "multiscales[0].datasets[0].path",
            format!("`{path}` is not a relative path inside the store"),
        ));
    }
    let (scale, translation) = transforms(
        file,
        "multiscales[0].datasets[0].coordinateTransformations",
        ds.get("coordinateTransformations"),
        n,
    )?;
    let (global_scale, global_translation) = transforms(
        file,
        "multiscales[0].coordinateTransformations",
        ms.get("coordinateTransformations"),
        n,
    )?;
    let direction = attrs
        .get("volbrick")
        .and_then(|v| v.get("direction"))
        .map(|d| num_list(file, "volbrick.direction", d, 9))
        .transpose()?
        .map(|d| {
            let mut m = [0.0; 9];
            m.copy_from_slice(&d);
            m
        });
    Ok(Multiscale {
        path,
        scale,
        translation,
        global_scale,
        global_translation,
        ndim: n,
        direction,
        version,
    })
}

/// Largest accepted chunk, decoded (1 GiB): a chunk is decoded whole into memory.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Most dimensions an array may have.
const MAX_NDIM: usize = 32;
/// Most codecs a Zarr v3 array may list.
const MAX_CODECS: usize = 16;

/// A v2 `dtype` (`<u2`, `|u1`, …; plain names are accepted too) or a v3 `data_type` (`uint16`):
/// the voxel type and, for v2, the byte order the prefix gives.
fn voxel_type(file: &Path, field: &str, s: &str) -> Result<(VoxelType, Endian), SourceError> {
    let (endian, name) = match s.as_bytes().first() {
        Some(b'>') => (Endian::Big, &s[1..]),
        Some(b'<' | b'|' | b'=') => (Endian::Little, &s[1..]),
        _ => (Endian::Little, s),
    };
    let t = match name {
        "uint8" | "u1" => VoxelType::U8,
        "int8" | "i1" => VoxelType::I8,
        "uint16" | "u2" => VoxelType::U16,
        "int16" | "i2" => VoxelType::I16,
        "uint32" | "u4" => VoxelType::U32,
        "int32" | "i4" => VoxelType::I32,
        "uint64" | "u8" => VoxelType::U64,
        "int64" | "i8" => VoxelType::I64,
        "float32" | "f4" => VoxelType::F32,
        "float64" | "f8" => VoxelType::F64,
        _ => {
            return Err(SourceError::unsupported(
                file,
                format!("{field} `{s}` (volbrick takes u8…u64, i8…i64, f32, f64)"),
            ))
        }
    };
    Ok((t, endian))
}

/// How chunk indices become file names below the array's directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct KeyEncoding {
    /// v3 `default`: keys start with `c`.
    prefix: bool,
    /// `.` or `/`.
    sep: char,
    /// The metadata field that sets the separator, for messages.
    field: &'static str,
}

impl KeyEncoding {
    /// The key of chunk `idx`, relative to the array's directory.
    fn key(&self, idx: &[u64]) -> String {
        let mut k = if self.prefix {
            format!("c{}", self.sep)
        } else {
            String::new()
        };
        for (i, x) in idx.iter().enumerate() {
            if i > 0 {
                k.push(self.sep);
            }
            k.push_str(&x.to_string());
        }
        k
    }

    /// The same encoding with the other separator.
    fn other(&self) -> KeyEncoding {
        KeyEncoding {
            sep: if self.sep == '.' { '/' } else { '.' },
            ..*self
        }
    }

    /// Whether any chunk file of an `n`-dimensional array exists below `dir` under this encoding
    /// (stops at the first one found).
    fn any_chunk(&self, dir: &Path, n: usize) -> bool {
        let index = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if let Ok(Some(url)) = volbrick_opener::backend::s3_url(dir) {
            // an object store: the first keys under the array's prefix (in key order, so the
            // few metadata objects cannot hide every chunk)
            let start = if self.prefix {
                format!("c{}", self.sep)
            } else {
                String::new()
            };
            let keys = volbrick_opener::remote::first_keys(&url, &start, 1000).unwrap_or_default();
            return keys.iter().any(|rel| {
                rel.strip_prefix(&start)
                    .is_some_and(|r| r.split(self.sep).count() == n && r.split(self.sep).all(index))
            });
        }
        let entries = |d: &Path| {
            std::fs::read_dir(d)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        };
        if self.sep == '.' {
            return entries(dir).any(|(name, p)| {
                let rest = if self.prefix {
                    name.strip_prefix("c.")
                } else {
                    Some(name.as_str())
                };
                rest.is_some_and(|r| r.split('.').count() == n && r.split('.').all(index))
                    && p.is_file()
            });
        }
        fn walk(d: &Path, depth: usize, index: &dyn Fn(&str) -> bool) -> bool {
            std::fs::read_dir(d)
                .into_iter()
                .flatten()
                .flatten()
                .filter(|e| index(&e.file_name().to_string_lossy()))
                .any(|e| {
                    let p = e.path();
                    if depth == 1 {
                        p.is_file()
                    } else {
                        p.is_dir() && walk(&p, depth - 1, index)
                    }
                })
        }
        let start = if self.prefix {
            dir.join("c")
        } else {
            dir.to_path_buf()
        };
        walk(&start, n, &index)
    }
}

/// Facts checked from the array's own metadata file: every field volbrick uses is validated
/// here, sizes with overflow-safe arithmetic, before anything sized by them is allocated.
struct ArrayFacts {
    file: PathBuf,
    dir: PathBuf,
    shape: Vec<u64>,
    /// Chunk shape, same axes as `shape`.
    chunks: Vec<u64>,
    /// Bytes of one decoded chunk (all axes), at most [`MAX_CHUNK_BYTES`].
    chunk_bytes: u64,
    voxel_type: VoxelType,
    /// The codecs of a chunk (for a sharded array, of an inner chunk).
    pipeline: Pipeline,
    /// `sharding_indexed`: `chunks` is then the inner chunk shape, and files hold shards.
    sharding: Option<Sharding>,
    keys: KeyEncoding,
    /// The fill value of one voxel, little-endian; `None` when undefined (v2 `null`).
    fill: Option<Vec<u8>>,
}

fn u64_list(file: &Path, field: &str, v: Option<&Value>) -> Result<Vec<u64>, SourceError> {
    let a = v
        .and_then(Value::as_array)
        .ok_or_else(|| SourceError::field(file, field, "missing or not a list"))?;
    if a.is_empty() || a.len() > MAX_NDIM {
        return Err(SourceError::field(
            file,
            field,
            format!("{} entries; 1 to {MAX_NDIM} are accepted", a.len()),
        ));
    }
    a.iter()
        .map(|x| {
            x.as_u64()
                .ok_or_else(|| SourceError::field(file, field, format!("`{x}` is not a size")))
        })
        .collect()
}

/// The fill value `v` of type `t` as little-endian bytes (`None` for `null`).
fn fill_bytes(
    file: &Path,
    v: &Value,
    t: VoxelType,
    v3: bool,
) -> Result<Option<Vec<u8>>, SourceError> {
    let bad = |why: &str| SourceError::field(file, "fill_value", format!("`{v}` {why}"));
    if v.is_null() {
        return Ok(None);
    }
    if t.is_float() {
        let x = match v {
            Value::Number(n) => n.as_f64().ok_or_else(|| bad("is not a number"))?,
            Value::String(s) => match s.as_str() {
                "NaN" => f64::NAN,
                "Infinity" => f64::INFINITY,
                "-Infinity" => f64::NEG_INFINITY,
                h if v3 && h.starts_with("0x") => {
                    let digits = &h[2..];
                    let want = 2 * t.size();
                    if digits.len() != want || !digits.bytes().all(|b| b.is_ascii_hexdigit()) {
                        return Err(bad(&format!(
                            "is not a {}-digit hexadecimal bit pattern",
                            want
                        )));
                    }
                    let bits = u64::from_str_radix(digits, 16).map_err(|_| bad("is not hex"))?;
                    return Ok(Some(if t == VoxelType::F32 {
                        (bits as u32).to_le_bytes().to_vec()
                    } else {
                        bits.to_le_bytes().to_vec()
                    }));
                }
                _ => return Err(bad("is not a number, NaN, Infinity or -Infinity")),
            },
            _ => return Err(bad("is not a number")),
        };
        return Ok(Some(if t == VoxelType::F32 {
            let y = x as f32;
            if x.is_finite() && !y.is_finite() {
                return Err(bad("does not fit float32"));
            }
            y.to_le_bytes().to_vec()
        } else {
            x.to_le_bytes().to_vec()
        }));
    }
    let x: i128 = match v {
        Value::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => i.into(),
            (_, Some(u), _) => u.into(),
            (_, _, Some(f)) if f.fract() == 0.0 && f.abs() < 1.9e19 => f as i128,
            _ => return Err(bad("is not an integer")),
        },
        _ => {
            return Err(bad(&format!(
                "is not an integer (the type is {})",
                t.name()
            )))
        }
    };
    let (lo, hi): (i128, i128) = match t {
        VoxelType::U8 => (0, u8::MAX.into()),
        VoxelType::I8 => (i8::MIN.into(), i8::MAX.into()),
        VoxelType::U16 => (0, u16::MAX.into()),
        VoxelType::I16 => (i16::MIN.into(), i16::MAX.into()),
        VoxelType::U32 => (0, u32::MAX.into()),
        VoxelType::I32 => (i32::MIN.into(), i32::MAX.into()),
        VoxelType::U64 => (0, u64::MAX.into()),
        _ => (i64::MIN.into(), i64::MAX.into()),
    };
    if !(lo..=hi).contains(&x) {
        return Err(bad(&format!("is outside the range of {}", t.name())));
    }
    Ok(Some(x.to_le_bytes()[..t.size()].to_vec()))
}

/// The v2 `compressor`, `filters` and `order` (`F` reads as a transpose reversing the axes).
fn v2_pipeline(file: &Path, m: &Value, endian: Endian, n: usize) -> Result<Pipeline, SourceError> {
    match m.get("filters") {
        None | Some(Value::Null) => {}
        Some(Value::Array(a)) if a.is_empty() => {}
        Some(f) => {
            return Err(SourceError::unsupported(
                file,
                format!("`filters` {f} (volbrick reads chunks without filters)"),
            ))
        }
    }
    let bytes = match m.get("compressor") {
        None | Some(Value::Null) => Vec::new(),
        Some(c) => match c.get("id").and_then(Value::as_str) {
            Some(id) => match BytesCodec::from_name(id) {
                Some(b) => vec![b],
                None => {
                    return Err(SourceError::unsupported(
                        file,
                        format!(
                            "`compressor.id` `{id}` (volbrick reads {BYTES_CODECS} or uncompressed chunks)"
                        ),
                    ))
                }
            },
            None => {
                return Err(SourceError::field(
                    file,
                    "compressor.id",
                    "missing or not a string",
                ))
            }
        },
    };
    let transpose = match m.get("order") {
        None => None,
        Some(o) if o.as_str() == Some("C") => None,
        Some(o) if o.as_str() == Some("F") => Some((0..n).rev().collect()),
        Some(o) => {
            return Err(SourceError::field(
                file,
                "order",
                format!("`{o}`: expected `C` or `F`"),
            ))
        }
    };
    Ok(Pipeline {
        transpose,
        endian,
        bytes,
    })
}

/// The byte order of a v3 `bytes` codec (`configuration.endian`, optional for 1-byte types).
fn v3_endian(file: &Path, f: &str, c: &Value, size: usize) -> Result<Endian, SourceError> {
    let e = c.get("configuration").and_then(|c| c.get("endian"));
    match e.and_then(Value::as_str) {
        Some("little") => Ok(Endian::Little),
        Some("big") => Ok(Endian::Big),
        None if e.is_none() && size == 1 => Ok(Endian::Little),
        _ => Err(SourceError::field(
            file,
            format!("{f}.configuration.endian"),
            "expected `little` or `big`",
        )),
    }
}

fn codec_list<'a>(
    file: &Path,
    field: &str,
    v: Option<&'a Value>,
) -> Result<&'a Vec<Value>, SourceError> {
    let list = v
        .and_then(Value::as_array)
        .ok_or_else(|| SourceError::field(file, field, "missing or not a list"))?;
    if list.len() > MAX_CODECS {
        return Err(SourceError::field(
            file,
            field,
            format!("{} codecs; at most {MAX_CODECS} are accepted", list.len()),
        ));
    }
    Ok(list)
}

fn codec_name<'a>(file: &Path, f: &str, c: &'a Value) -> Result<&'a str, SourceError> {
    c.as_str()
        .or_else(|| c.get("name").and_then(Value::as_str))
        .ok_or_else(|| SourceError::field(file, format!("{f}.name"), "missing"))
}

/// A sharded array's inner chunk shape and shard layout.
type InnerChunks = (Vec<u64>, Sharding);

/// The codecs a v3 array reads: `[transpose]`, `bytes`, then bytes-to-bytes codecs; or a single
/// `sharding_indexed` (when `outer`) whose inner chunks have such a chain. `chunk` is the shape
/// this chain encodes (the array's chunk, or a shard's inner chunk). Returns the inner chunk
/// shape and layout when sharded.
fn v3_pipeline(
    file: &Path,
    field: &str,
    v: Option<&Value>,
    t: VoxelType,
    chunk: &[u64],
    outer: bool,
) -> Result<(Pipeline, Option<InnerChunks>), SourceError> {
    let list = codec_list(file, field, v)?;
    let n = chunk.len();
    let reads =
        "volbrick reads [transpose,] bytes, then zstd/gzip/zlib/blosc/crc32c; or sharding_indexed";
    let (mut transpose, mut endian, mut bytes, mut sharded) = (None, None, Vec::new(), None);
    for (i, c) in list.iter().enumerate() {
        let f = format!("{field}[{i}]");
        let name = codec_name(file, &f, c)?;
        let conf = c.get("configuration");
        let misplaced =
            || SourceError::unsupported(file, format!("{f}: `{name}` out of place ({reads})"));
        if sharded.is_some() {
            return Err(SourceError::unsupported(
                file,
                format!("{f}: codec `{name}` after `sharding_indexed` ({reads})"),
            ));
        }
        match name {
            "transpose" => {
                if endian.is_some() || transpose.is_some() {
                    return Err(misplaced());
                }
                let order: Vec<usize> = conf
                    .and_then(|c| c.get("order"))
                    .and_then(Value::as_array)
                    .map(|a| a.iter().map(|x| x.as_u64().map(|x| x as usize)).collect())
                    .unwrap_or(None)
                    .filter(|o: &Vec<usize>| is_permutation(o, n))
                    .ok_or_else(|| {
                        SourceError::field(
                            file,
                            format!("{f}.configuration.order"),
                            format!("expected a permutation of 0..{n}"),
                        )
                    })?;
                transpose = Some(order);
            }
            "bytes" => {
                if endian.is_some() {
                    return Err(misplaced());
                }
                endian = Some(v3_endian(file, &f, c, t.size())?);
            }
            "sharding_indexed" => {
                if !outer || endian.is_some() || transpose.is_some() {
                    return Err(misplaced());
                }
                let cf = format!("{f}.configuration.chunk_shape");
                let inner = u64_list(file, &cf, conf.and_then(|c| c.get("chunk_shape")))?;
                if inner.len() != n
                    || inner.contains(&0)
                    || chunk.iter().zip(&inner).any(|(s, i)| s % i != 0)
                {
                    return Err(SourceError::field(
                        file,
                        cf,
                        format!("{inner:?} must divide the shard shape {chunk:?} on every axis"),
                    ));
                }
                let ratio: Vec<u64> = chunk.iter().zip(&inner).map(|(s, i)| s / i).collect();
                let entries = ratio
                    .iter()
                    .try_fold(1u64, |a, &r| a.checked_mul(r))
                    .filter(|&e| e <= MAX_SHARD_ENTRIES)
                    .ok_or_else(|| SourceError::Limit {
                        path: file.to_path_buf(),
                        message: format!(
                            "header field `{cf}`: shards of {ratio:?} inner chunks hold more than \
                             {MAX_SHARD_ENTRIES}"
                        ),
                    })?;
                let (ip, nested) = v3_pipeline(
                    file,
                    &format!("{f}.configuration.codecs"),
                    conf.and_then(|c| c.get("codecs")),
                    t,
                    &inner,
                    false,
                )?;
                debug_assert!(nested.is_none());
                let xf = format!("{f}.configuration.index_codecs");
                let ix = codec_list(file, &xf, conf.and_then(|c| c.get("index_codecs")))?;
                let index_err = || {
                    SourceError::unsupported(
                        file,
                        format!("{xf}: volbrick reads a shard index of `bytes`, then optionally `crc32c`"),
                    )
                };
                let mut names = Vec::new();
                for (j, x) in ix.iter().enumerate() {
                    names.push(codec_name(file, &format!("{xf}[{j}]"), x)?);
                }
                let (index_endian, index_crc) = match names.as_slice() {
                    ["bytes"] | ["bytes", "crc32c"] => (
                        v3_endian(file, &format!("{xf}[0]"), &ix[0], 8)?,
                        names.len() == 2,
                    ),
                    _ => return Err(index_err()),
                };
                let index_at_start = match conf.and_then(|c| c.get("index_location")) {
                    None => false,
                    Some(l) if l.as_str() == Some("end") => false,
                    Some(l) if l.as_str() == Some("start") => true,
                    Some(l) => {
                        return Err(SourceError::field(
                            file,
                            format!("{f}.configuration.index_location"),
                            format!("`{l}`: expected `start` or `end`"),
                        ))
                    }
                };
                sharded = Some((
                    ip,
                    inner,
                    Sharding {
                        ratio,
                        entries,
                        index_endian,
                        index_crc,
                        index_at_start,
                    },
                ));
            }
            other => match BytesCodec::from_name(other) {
                Some(b) if endian.is_some() => bytes.push(b),
                Some(_) => return Err(misplaced()),
                None => {
                    return Err(SourceError::unsupported(
                        file,
                        format!("{f}: codec `{other}` ({reads})"),
                    ))
                }
            },
        }
    }
    if let Some((ip, inner, sh)) = sharded {
        return Ok((ip, Some((inner, sh))));
    }
    let endian = endian.ok_or_else(|| {
        SourceError::field(file, field, "no `bytes` codec (the array-to-bytes codec)")
    })?;
    Ok((
        Pipeline {
            transpose,
            endian,
            bytes,
        },
        None,
    ))
}

/// The separator of a v2 `dimension_separator` or v3 `chunk_key_encoding`.
fn separator(file: &Path, field: &str, v: Option<&Value>, dflt: char) -> Result<char, SourceError> {
    match v {
        None => Ok(dflt),
        Some(s) => match s.as_str() {
            Some(".") => Ok('.'),
            Some("/") => Ok('/'),
            _ => Err(SourceError::field(
                file,
                field,
                format!("`{s}`: expected `.` or `/`"),
            )),
        },
    }
}

fn v3_keys(file: &Path, m: &Value) -> Result<KeyEncoding, SourceError> {
    let e = m
        .get("chunk_key_encoding")
        .ok_or_else(|| SourceError::field(file, "chunk_key_encoding", "missing"))?;
    let conf = e.get("configuration").and_then(|c| c.get("separator"));
    const FIELD: &str = "chunk_key_encoding.configuration.separator";
    match e.get("name").and_then(Value::as_str) {
        Some("default") => Ok(KeyEncoding {
            prefix: true,
            sep: separator(file, FIELD, conf, '/')?,
            field: FIELD,
        }),
        Some("v2") => Ok(KeyEncoding {
            prefix: false,
            sep: separator(file, FIELD, conf, '.')?,
            field: FIELD,
        }),
        Some(o) => Err(SourceError::unsupported(
            file,
            format!("chunk_key_encoding `{o}` (volbrick reads `default` and `v2`)"),
        )),
        None => Err(SourceError::field(
            file,
            "chunk_key_encoding.name",
            "missing or not a string",
        )),
    }
}

/// The top-level keys of a Zarr v3 array's `zarr.json` that volbrick knows.
const V3_KEYS: &[&str] = &[
    "zarr_format",
    "node_type",
    "shape",
    "data_type",
    "chunk_grid",
    "chunk_key_encoding",
    "fill_value",
    "codecs",
    "attributes",
    "dimension_names",
    "storage_transformers",
];

fn array_facts(dir: &Path) -> Result<ArrayFacts, SourceError> {
    let (file, v3) = if volbrick_opener::is_file(&dir.join(".zarray")) {
        (dir.join(".zarray"), false)
    } else if volbrick_opener::is_file(&dir.join("zarr.json")) {
        (dir.join("zarr.json"), true)
    } else {
        return Err(SourceError::malformed(
            dir,
            "no Zarr array here (neither .zarray nor zarr.json)",
        ));
    };
    let m = read_json(&file)?;
    if !m.is_object() {
        return Err(SourceError::malformed(&file, "expected a JSON object"));
    }
    let format = if v3 { 3 } else { 2 };
    if m.get("zarr_format").and_then(Value::as_u64) != Some(format) {
        return Err(SourceError::field(
            &file,
            "zarr_format",
            format!("expected {format}"),
        ));
    }
    if v3 {
        if m.get("node_type").and_then(Value::as_str) != Some("array") {
            return Err(SourceError::field(&file, "node_type", "expected `array`"));
        }
        if let Some(obj) = m.as_object() {
            for (k, v) in obj {
                let optional = v.get("must_understand") == Some(&Value::Bool(false));
                if !V3_KEYS.contains(&k.as_str()) && !optional {
                    return Err(SourceError::unsupported(
                        &file,
                        format!("extension field `{k}` (volbrick does not understand it)"),
                    ));
                }
            }
        }
        match m.get("storage_transformers") {
            None => {}
            Some(Value::Array(a)) if a.is_empty() => {}
            Some(_) => {
                return Err(SourceError::unsupported(&file, "storage_transformers"));
            }
        }
    }
    let shape = u64_list(&file, "shape", m.get("shape"))?;
    let (chunk_field, chunks) = if v3 {
        let g = m.get("chunk_grid");
        match g.and_then(|g| g.get("name")).and_then(Value::as_str) {
            Some("regular") => {}
            Some(o) => {
                return Err(SourceError::unsupported(
                    &file,
                    format!("chunk_grid `{o}` (volbrick reads `regular`)"),
                ))
            }
            None => {
                return Err(SourceError::field(&file, "chunk_grid.name", "missing"));
            }
        }
        let f = "chunk_grid.configuration.chunk_shape";
        let c = g
            .and_then(|g| g.get("configuration"))
            .and_then(|c| c.get("chunk_shape"));
        (f, u64_list(&file, f, c)?)
    } else {
        ("chunks", u64_list(&file, "chunks", m.get("chunks"))?)
    };
    if chunks.len() != shape.len() {
        return Err(SourceError::field(
            &file,
            chunk_field,
            format!("{} entries, but `shape` has {}", chunks.len(), shape.len()),
        ));
    }
    if chunks.contains(&0) {
        return Err(SourceError::field(
            &file,
            chunk_field,
            format!("{chunks:?}: a chunk edge of 0"),
        ));
    }
    let dt_field = if v3 { "data_type" } else { "dtype" };
    let dt = m
        .get(dt_field)
        .and_then(Value::as_str)
        .ok_or_else(|| SourceError::field(&file, dt_field, "missing or not a string"))?;
    let (voxel_type, dtype_endian) = voxel_type(&file, dt_field, dt)?;
    let n = shape.len();
    let (pipeline, sharding, chunks, keys) = if v3 {
        let (p, sh) = v3_pipeline(&file, "codecs", m.get("codecs"), voxel_type, &chunks, true)?;
        let keys = v3_keys(&file, &m)?;
        match sh {
            Some((inner, sh)) => (p, Some(sh), inner, keys),
            None => (p, None, chunks, keys),
        }
    } else {
        let keys = KeyEncoding {
            prefix: false,
            sep: separator(
                &file,
                "dimension_separator",
                m.get("dimension_separator"),
                '.',
            )?,
            field: "dimension_separator",
        };
        (v2_pipeline(&file, &m, dtype_endian, n)?, None, chunks, keys)
    };
    let chunk_bytes = chunks
        .iter()
        .try_fold(voxel_type.size() as u64, |a, &c| a.checked_mul(c))
        .filter(|&b| b <= MAX_CHUNK_BYTES)
        .ok_or_else(|| SourceError::Limit {
            path: file.clone(),
            message: format!(
                "header field `{chunk_field}`: chunks of {chunks:?} {} voxels hold more than the limit of {MAX_CHUNK_BYTES} bytes",
                voxel_type.name()
            ),
        })?;
    let fill = match m.get("fill_value") {
        None | Some(Value::Null) if v3 => {
            return Err(SourceError::field(
                &file,
                "fill_value",
                "missing (Zarr v3 requires it)",
            ))
        }
        None => None,
        Some(v) => fill_bytes(&file, v, voxel_type, v3)?,
    };
    Ok(ArrayFacts {
        file,
        dir: dir.to_path_buf(),
        shape,
        chunks,
        chunk_bytes,
        voxel_type,
        pipeline,
        sharding,
        keys,
        fill,
    })
}

/// How to open a store.
#[derive(Debug, Clone, Default)]
pub struct ZarrOptions {
    /// Read a store in which no chunk exists at all as all fill values, instead of refusing it
    /// (such a store is usually one whose chunk key separator does not match its files).
    pub allow_empty: bool,
}

/// Most shard-index entries the reader keeps in memory (24 bytes each).
const MAX_CACHED_ENTRIES: u64 = 1 << 24;

/// A shard's index: (offset, size) of each inner chunk in C order, `None` when absent.
type ShardIndex = Vec<Option<(u64, u64)>>;

/// Level 0 of an OME-Zarr image (or a plain Zarr array) as a forward z-slab source.
pub struct ZarrSource {
    header: Header,
    facts: ArrayFacts,
    /// Leading axes of size 1 in front of z, y, x.
    lead: usize,
    cursor: SequentialCursor,
    /// The decoded chunk row in memory: its chunk-z index, first slice and voxels.
    row: Option<(u64, u64, Vec<u8>)>,
    /// One decoded chunk.
    chunk_buf: Vec<u8>,
    /// The indexes of the shards of the current chunk row (sharded arrays; `None`: no shard).
    /// Each kept open, so that an inner chunk costs one ranged read (no `HEAD` per chunk).
    shards: std::collections::HashMap<Vec<u64>, Option<(ShardIndex, volbrick_opener::Source)>>,
    chunk: [u64; 3],
    version: &'static str,
}

/// Opens `path` (an OME-Zarr group, or a plain 3D Zarr array directory) with default options.
pub fn open(path: &Path) -> Result<ZarrSource, SourceError> {
    open_with(path, &ZarrOptions::default())
}

/// Opens `path` (an OME-Zarr group, or a plain 3D Zarr array directory).
pub fn open_with(path: &Path, opts: &ZarrOptions) -> Result<ZarrSource, SourceError> {
    let is_file = |f: &str| volbrick_opener::is_file(&path.join(f));
    let (ms, array_dir) = if is_file(".zattrs") && !is_file(".zarray") {
        let f = path.join(".zattrs");
        let ms = multiscale(&f, &read_json(&f)?, "OME-NGFF 0.4 (Zarr v2)")?;
        let d = path.join(&ms.path);
        (Some(ms), d)
    } else if is_file("zarr.json") {
        let f = path.join("zarr.json");
        let g = read_json(&f)?;
        match g.get("node_type").and_then(Value::as_str) {
            Some("group") => {
                let attrs = g.get("attributes").cloned().unwrap_or(Value::Null);
                let ome = attrs.get("ome").cloned().ok_or_else(|| {
                    SourceError::field(&f, "attributes.ome", "missing (not an OME-NGFF 0.5 image)")
                })?;
                let mut ms = multiscale(&f, &ome, "OME-NGFF 0.5 (Zarr v3)")?;
                if ms.direction.is_none() {
                    if let Some(d) = attrs.get("volbrick").and_then(|v| v.get("direction")) {
                        let d = num_list(&f, "attributes.volbrick.direction", d, 9)?;
                        let mut m = [0.0; 9];
                        m.copy_from_slice(&d);
                        ms.direction = Some(m);
                    }
                }
                let d = path.join(&ms.path);
                (Some(ms), d)
            }
            Some("array") => (None, path.to_path_buf()),
            _ => {
                return Err(SourceError::field(
                    &f,
                    "node_type",
                    "expected `group` or `array`",
                ))
            }
        }
    } else {
        (None, path.to_path_buf())
    };
    let facts = array_facts(&array_dir)?;
    let n = facts.shape.len();
    if let Some(ms) = &ms {
        if ms.ndim != n {
            return Err(SourceError::field(
                &facts.file,
                "shape",
                format!("{n} dimensions, but the multiscale has {} axes", ms.ndim),
            ));
        }
    }
    if n < 3 || facts.shape[..n - 3].iter().any(|&s| s != 1) {
        return Err(SourceError::unsupported(
            &facts.file,
            format!(
                "shape {:?}: volbrick reads 3D volumes (axes before z, y, x must have size 1)",
                facts.shape
            ),
        ));
    }
    let lead = n - 3;
    let dims = [facts.shape[n - 1], facts.shape[n - 2], facts.shape[n - 3]];
    let mut header = Header::new(dims, facts.voxel_type, 1);
    let version = match &ms {
        Some(ms) => {
            let pick = |v: &Option<Vec<f64>>, d: f64| -> [f64; 3] {
                match v {
                    Some(v) => [v[n - 1], v[n - 2], v[n - 3]],
                    None => [d; 3],
                }
            };
            let (s, t) = (pick(&ms.scale, 1.0), pick(&ms.translation, 0.0));
            let (gs, gt) = (
                pick(&ms.global_scale, 1.0),
                pick(&ms.global_translation, 0.0),
            );
            for i in 0..3 {
                header.spacing[i] = s[i] * gs[i];
                header.origin[i] = t[i] * gs[i] + gt[i];
            }
            if let Some(d) = ms.direction {
                header.direction = d;
            }
            header
                .metadata
                .insert("ngff_dataset".into(), ms.path.clone());
            ms.version
        }
        None => "Zarr array",
    };
    header.metadata.insert("zarr_format".into(), version.into());
    header.validate(&facts.file)?;
    let cs = &facts.chunks;
    let chunk = [cs[n - 1], cs[n - 2], cs[n - 3]];
    let row_bytes = chunk[2].min(dims[2]).saturating_mul(header.slice_bytes());
    if row_bytes > 4 * volbrick_source::limits::MAX_SLICE_BYTES {
        return Err(SourceError::Limit {
            path: facts.file.clone(),
            message: format!("one row of chunks holds {row_bytes} bytes; the limit is 4 GiB"),
        });
    }
    if !opts.allow_empty && !facts.keys.any_chunk(&facts.dir, n) {
        let k = facts.keys;
        let like = facts.dir.join(k.key(&vec![0; n]));
        let hint = if k.other().any_chunk(&facts.dir, n) {
            format!(
                "; chunk files with the separator `{}` exist, but `{}` in {} says `{}`",
                k.other().sep,
                k.field,
                facts.file.display(),
                k.sep
            )
        } else {
            String::new()
        };
        return Err(SourceError::malformed(
            path,
            format!(
                "no chunk of the array exists (expected chunk files like {}){hint}; convert's \
                 --allow-empty reads a store without chunks as all fill values",
                like.display()
            ),
        ));
    }
    Ok(ZarrSource {
        header,
        facts,
        lead,
        cursor: SequentialCursor::default(),
        row: None,
        chunk_buf: Vec::new(),
        shards: Default::default(),
        chunk,
        version,
    })
}

/// Reads the index of the shard at `path` by range (`None` when the shard does not exist); the
/// shard stays open for its inner chunks.
fn shard_index(
    path: &Path,
    sh: &Sharding,
) -> Result<Option<(ShardIndex, volbrick_opener::Source)>, SourceError> {
    let file = match volbrick_opener::open(path, volbrick_opener::Kind::ZarrChunk) {
        Ok(s) => s,
        Err(e) if e.is_not_found() => return Ok(None),
        Err(e) => return Err(SourceError::io(path, e.into_io())),
    };
    let len = file.len().unwrap_or(0);
    let n = sh.index_bytes();
    if len < n {
        return Err(SourceError::malformed(
            path,
            format!(
                "shard of {len} bytes; its index of {} inner chunks takes {n}",
                sh.entries
            ),
        ));
    }
    let at = if sh.index_at_start { 0 } else { len - n };
    let mut raw = vec![0u8; n as usize];
    file.read_at(at, &mut raw)
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    sh.decode_index(raw, len)
        .map(|i| Some((i, file)))
        .map_err(|e| SourceError::malformed(path, e))
}

impl ZarrSource {
    /// Which flavour was read (`OME-NGFF 0.4 (Zarr v2)`, …).
    pub fn version(&self) -> &'static str {
        self.version
    }

    /// Reads and decodes chunk `idx` (for a sharded array, inner chunk `idx`) into
    /// `self.chunk_buf` (exactly `chunk_bytes`, little-endian, C order); `Ok(false)` when it is
    /// not stored. Only its own bytes are read: a whole chunk file, or one inner chunk's range of
    /// a shard (after that shard's index, read once per chunk row).
    fn read_chunk(&mut self, idx: &[u64]) -> Result<bool, SourceError> {
        let f = &self.facts;
        let want = f.chunk_bytes;
        let cap = f.pipeline.encoded_bound(want);
        // refuses a stored chunk larger than the codecs allow, before reading it
        let check = |path: &Path, what: &str, len: u64| {
            if len > cap {
                return Err(SourceError::malformed(
                    path,
                    format!(
                        "{what} is {len} bytes; with the codecs {} a chunk of {want} bytes takes at most {cap}",
                        f.pipeline.describe()
                    ),
                ));
            }
            Ok(vec![0u8; len as usize])
        };
        let (path, what, enc) = match &f.sharding {
            None => {
                let path = f.dir.join(f.keys.key(idx));
                let file = match volbrick_opener::open(&path, volbrick_opener::Kind::ZarrChunk) {
                    Ok(s) => s,
                    Err(e) if e.is_not_found() => return Ok(false),
                    Err(e) => return Err(SourceError::io(&path, e.into_io())),
                };
                let what = format!("chunk {idx:?}");
                let mut enc = check(&path, &what, file.len().unwrap_or(0))?;
                file.read_at(0, &mut enc)
                    .map_err(|e| SourceError::io(&path, e.into_io()))?;
                (path, what, enc)
            }
            Some(sh) => {
                let shard: Vec<u64> = idx.iter().zip(&sh.ratio).map(|(i, r)| i / r).collect();
                let local = idx
                    .iter()
                    .zip(&sh.ratio)
                    .fold(0u64, |a, (i, r)| a * r + i % r);
                let path = f.dir.join(f.keys.key(&shard));
                if !self.shards.contains_key(&shard) {
                    let index = shard_index(&path, sh)?;
                    // memory: at most MAX_CACHED_ENTRIES index entries are kept (more are read
                    // again when needed)
                    if (self.shards.len() as u64 + 1) * sh.entries > MAX_CACHED_ENTRIES {
                        self.shards.clear();
                    }
                    self.shards.insert(shard.clone(), index);
                }
                let Some((index, file)) = &self.shards[&shard] else {
                    return Ok(false);
                };
                let Some((offset, len)) = index[local as usize] else {
                    return Ok(false);
                };
                let what = format!("inner chunk {idx:?} ({len} bytes at offset {offset})");
                let mut enc = check(&path, &what, len)?;
                file.read_at(offset, &mut enc)
                    .map_err(|e| SourceError::io(&path, e.into_io()))?;
                (path, what, enc)
            }
        };
        let vb = f.voxel_type.size();
        f.pipeline
            .decode(enc, &mut self.chunk_buf, want, &f.chunks, vb)
            .map_err(|e| {
                SourceError::malformed(
                    &path,
                    format!(
                        "{what} {e} (array {}, codecs {}, a chunk of shape {:?} {} holds {want} bytes)",
                        f.file.display(),
                        f.pipeline.describe(),
                        f.chunks,
                        f.voxel_type.name()
                    ),
                )
            })?;
        Ok(true)
    }

    /// Decodes chunk row `cz` (slices `cz*chunk_z ..`) into one x-fastest buffer.
    fn load_row(&mut self, cz: u64) -> Result<(), SourceError> {
        let d = self.header.dims;
        let vb = self.header.voxel_bytes() as usize;
        let [cx, cy, czs] = self.chunk;
        let z0 = cz * czs;
        let nz = czs.min(d[2] - z0);
        if let Some(sh) = &self.facts.sharding {
            let rz = sh.ratio[self.lead];
            if self.row.as_ref().is_none_or(|r| r.0 / rz != cz / rz) {
                self.shards.clear();
            }
        }
        let mut buf = match self.row.take() {
            Some((_, _, b)) => b,
            None => Vec::new(),
        };
        buf.clear();
        buf.resize((nz * self.header.slice_bytes()) as usize, 0);
        for gy in 0..d[1].div_ceil(cy) {
            for gx in 0..d[0].div_ceil(cx) {
                let mut idx = vec![0u64; self.lead];
                idx.extend([cz, gy, gx]);
                let found = self.read_chunk(&idx)?;
                let fill = match (&self.facts.fill, found) {
                    (_, true) => None,
                    (Some(f), false) => Some(f.as_slice()),
                    (None, false) => {
                        let key = self.facts.dir.join(self.facts.keys.key(&idx));
                        return Err(SourceError::malformed(
                            key,
                            format!(
                                "chunk {idx:?} is missing and {} has `fill_value: null`, so its voxels are undefined",
                                self.facts.file.display()
                            ),
                        ));
                    }
                };
                // The chunk's first block along the leading axes (all of size 1) is z, y, x.
                let (x0, y0) = (gx * cx, gy * cy);
                let w = cx.min(d[0] - x0) as usize * vb;
                for z in 0..nz {
                    for y in 0..cy.min(d[1] - y0) {
                        let dst = ((z * d[1] + y0 + y) * d[0] + x0) as usize * vb;
                        let out = &mut buf[dst..dst + w];
                        match fill {
                            Some(f) => out.chunks_exact_mut(vb).for_each(|v| v.copy_from_slice(f)),
                            None => {
                                let src = ((z * cy + y) * cx) as usize * vb;
                                out.copy_from_slice(&self.chunk_buf[src..src + w]);
                            }
                        }
                    }
                }
            }
        }
        self.row = Some((cz, z0, buf));
        Ok(())
    }
}

impl VolumeSource for ZarrSource {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        volbrick_source::check_slab_request(&self.header, &z, buf.len())?;
        self.cursor.advance(&z)?;
        let sb = self.header.slice_bytes() as usize;
        let mut out = 0;
        let mut s = z.start;
        while s < z.end {
            let cz = s / self.chunk[2];
            if self.row.as_ref().map(|r| r.0) != Some(cz) {
                self.load_row(cz)?;
            }
            let Some((_, z0, row)) = &self.row else {
                return Err(SourceError::BadRequest("chunk row not loaded".into()));
            };
            let row_end = z0 + (row.len() / sb) as u64;
            let e = z.end.min(row_end);
            let n = ((e - s) as usize) * sb;
            let from = ((s - z0) as usize) * sb;
            buf[out..out + n].copy_from_slice(&row[from..from + n]);
            out += n;
            s = e;
        }
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        "zarr"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plain v2 array `shape` [2, 2, 3] (z, y, x), one chunk [1, 2, 3] per z, uncompressed.
    fn v2_store(dir: &Path, dtype: &str, fill: Value, chunks: &[(&str, Vec<u8>)]) -> PathBuf {
        let a = dir.join("a.zarr");
        std::fs::create_dir_all(&a).unwrap();
        let meta = serde_json::json!({
            "zarr_format": 2, "shape": [2, 2, 3], "chunks": [1, 2, 3], "dtype": dtype,
            "fill_value": fill, "order": "C", "filters": null, "compressor": null,
        });
        std::fs::write(a.join(".zarray"), meta.to_string()).unwrap();
        for (k, b) in chunks {
            std::fs::write(a.join(k), b).unwrap();
        }
        a
    }

    fn all(s: &mut ZarrSource) -> Vec<u8> {
        let mut b = vec![0u8; s.header().total_bytes() as usize];
        s.read_slab(0..2, &mut b).unwrap();
        b
    }

    #[test]
    fn big_endian_chunks_and_the_fill_value_read_little_endian() {
        let t = tempfile::tempdir().unwrap();
        let be: Vec<u8> = (1..=6u16).flat_map(|v| v.to_be_bytes()).collect();
        let a = v2_store(t.path(), ">u2", Value::from(513), &[("0.0.0", be)]);
        let mut s = open(&a).unwrap();
        let got: Vec<u16> = all(&mut s)
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        // z = 0 from the chunk, z = 1 (no file) the fill value
        assert_eq!(got, [1, 2, 3, 4, 5, 6, 513, 513, 513, 513, 513, 513]);
    }

    #[test]
    fn uncompressed_chunk_of_the_wrong_size_is_refused() {
        let t = tempfile::tempdir().unwrap();
        let a = v2_store(t.path(), "|u1", Value::from(0), &[("0.0.0", vec![9; 7])]);
        let e = open(&a).unwrap().read_slab(0..2, &mut [0u8; 12]);
        let e = e.unwrap_err().to_string();
        assert!(e.contains("0.0.0") && e.contains("7 bytes"), "{e}");
        let a = v2_store(t.path(), "|u1", Value::from(0), &[("0.0.0", vec![9; 5])]);
        let e = open(&a).unwrap().read_slab(0..2, &mut [0u8; 12]);
        assert!(e.unwrap_err().to_string().contains("decodes to 5 bytes"));
    }

    #[test]
    fn fill_values_of_each_kind() {
        let f = Path::new("x");
        let b = |v: Value, t, v3| fill_bytes(f, &v, t, v3);
        assert_eq!(
            b(Value::from(-2), VoxelType::I16, false).unwrap(),
            Some(vec![0xfe, 0xff])
        );
        assert_eq!(
            b("NaN".into(), VoxelType::F32, false).unwrap(),
            Some(f32::NAN.to_le_bytes().to_vec())
        );
        assert_eq!(
            b("0x3f800000".into(), VoxelType::F32, true).unwrap(),
            Some(1.0f32.to_le_bytes().to_vec())
        );
        assert_eq!(b(Value::Null, VoxelType::U8, false).unwrap(), None);
        assert!(b(Value::from(256), VoxelType::U8, false).is_err());
        assert!(b(Value::from(-1), VoxelType::U64, false).is_err());
        assert!(b("0x3f80".into(), VoxelType::F32, true).is_err());
        assert!(b("0x3f800000".into(), VoxelType::F32, false).is_err());
        assert!(b(Value::from(1e300), VoxelType::F32, false).is_err());
        assert!(b(Value::Bool(true), VoxelType::U8, false).is_err());
    }
}
