//! The chunk codecs volbrick decodes, each bounded by the size the array declares.
//!
//! A chunk's codec chain is parsed once per array ([`Pipeline`]); decoding runs the
//! bytes-to-bytes codecs in reverse, then the byte order, then the transpose. Every step knows
//! the most bytes it may yield (exactly the chunk's size for the last decompressor; an upper
//! bound in between), and decoding stops one byte past it, so a small stream that inflates to
//! gigabytes (a "decompression bomb", concatenated zstd frames) costs at most that size.
//!
//! zstd, gzip and zlib are decoded as streams through [`volbrick_source::bounded`]; blosc by
//! `zarrs`' blosc codec (c-blosc built by `blosc-src` with `cc`) once its 16-byte header says
//! the chunk decodes to the expected size, as blosc always writes exactly the size its header
//! declares; crc32c is checked with the `crc32c` crate (the one zarrs uses).
use std::io::Read;
use volbrick_source::bounded::{read_declared, DecodeError};
use volbrick_source::endian::Endian;

/// A bytes-to-bytes codec (a Zarr v2 `compressor`, a Zarr v3 codec after `bytes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BytesCodec {
    Zstd,
    Gzip,
    Zlib,
    Blosc,
    Crc32c,
}

/// The names [`BytesCodec::from_name`] takes, for messages.
pub(crate) const BYTES_CODECS: &str = "zstd, gzip, zlib, blosc, crc32c";

impl BytesCodec {
    /// The codec of a v2 `compressor.id` or v3 codec `name`.
    pub(crate) fn from_name(name: &str) -> Option<BytesCodec> {
        Some(match name {
            "zstd" => BytesCodec::Zstd,
            "gzip" => BytesCodec::Gzip,
            "zlib" => BytesCodec::Zlib,
            "blosc" => BytesCodec::Blosc,
            "crc32c" => BytesCodec::Crc32c,
            _ => return None,
        })
    }

    fn name(self) -> &'static str {
        match self {
            BytesCodec::Zstd => "zstd",
            BytesCodec::Gzip => "gzip",
            BytesCodec::Zlib => "zlib",
            BytesCodec::Blosc => "blosc",
            BytesCodec::Crc32c => "crc32c",
        }
    }

    /// The most bytes `n` input bytes may encode to (each format's worst case, with room).
    fn encoded_bound(self, n: u64) -> u64 {
        match self {
            BytesCodec::Crc32c => n.saturating_add(4),
            // ZSTD_compressBound, deflate's stored blocks, blosc's memcpy fallback: all below this
            _ => n.saturating_add(n / 64).saturating_add(1 << 16),
        }
    }
}

/// What decoding one step must yield: exactly `n` bytes, or at most `n`.
#[derive(Debug, Clone, Copy)]
enum Size {
    Exact(u64),
    AtMost(u64),
}

/// A chunk's codec chain (for a sharded array, that of its inner chunks).
#[derive(Debug, Clone)]
pub(crate) struct Pipeline {
    /// v3 `transpose` (or v2 `order: F`): encoded axis `i` is decoded axis `order[i]`.
    pub transpose: Option<Vec<usize>>,
    /// The byte order of the `bytes` codec (v2: the dtype's).
    pub endian: Endian,
    /// Bytes-to-bytes codecs in encoding order.
    pub bytes: Vec<BytesCodec>,
}

impl Pipeline {
    /// The most bytes an encoded chunk of `decoded` bytes may take.
    pub(crate) fn encoded_bound(&self, decoded: u64) -> u64 {
        self.bytes.iter().fold(decoded, |n, c| c.encoded_bound(n))
    }

    /// A short description for messages ("bytes(little) → zstd").
    pub(crate) fn describe(&self) -> String {
        let mut s = String::new();
        if self.transpose.is_some() {
            s.push_str("transpose → ");
        }
        s.push_str(match self.endian {
            Endian::Little => "bytes(little)",
            Endian::Big => "bytes(big)",
        });
        for c in &self.bytes {
            s.push_str(" → ");
            s.push_str(c.name());
        }
        s
    }

    /// Decodes `enc` into `out`: exactly `want` bytes, little-endian, C order over `shape`
    /// (`vb` bytes per voxel). The error text says which codec failed and how.
    pub(crate) fn decode(
        &self,
        enc: Vec<u8>,
        out: &mut Vec<u8>,
        want: u64,
        shape: &[u64],
        vb: usize,
    ) -> Result<(), String> {
        // the size each codec's output may have, from the innermost (`bytes`) outwards
        let mut sizes = Vec::with_capacity(self.bytes.len());
        let mut exact = true;
        let mut n = want;
        for c in &self.bytes {
            sizes.push(if exact {
                Size::Exact(n)
            } else {
                Size::AtMost(n)
            });
            exact &= *c == BytesCodec::Crc32c;
            n = c.encoded_bound(n);
        }
        if enc.len() as u64 > n {
            return Err(format!(
                "is {} bytes; {} of a {want}-byte chunk takes at most {n}",
                enc.len(),
                self.describe()
            ));
        }
        let mut cur = enc;
        for (c, size) in self.bytes.iter().zip(sizes).rev() {
            cur = decode_one(*c, cur, size).map_err(|e| format!("{}: {e}", c.name()))?;
        }
        if cur.len() as u64 != want {
            return Err(format!(
                "decodes to {} bytes; a chunk of shape {shape:?} holds {want}",
                cur.len()
            ));
        }
        self.endian.to_little(&mut cur, vb);
        match &self.transpose {
            Some(order) => untranspose(&cur, shape, order, vb, out),
            None => *out = cur,
        }
        Ok(())
    }
}

fn decode_err(e: DecodeError) -> String {
    match e {
        DecodeError::Short { got } => format!("decodes to {got} bytes"),
        DecodeError::Long => "decodes to more bytes (decoding stopped there)".into(),
        DecodeError::Io(e) => format!("does not decode: {e}"),
    }
}

/// Decodes a stream to `size`, stopping one byte past it.
fn bounded(r: impl Read, size: Size) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    match size {
        Size::Exact(n) => {
            let n = usize::try_from(n).map_err(|_| "too large for this machine".to_string())?;
            read_declared(r, &mut out, n)
                .map_err(|e| format!("{}, expected {n}", decode_err(e)))?;
        }
        Size::AtMost(n) => {
            std::io::copy(&mut r.take(n.saturating_add(1)), &mut out)
                .map_err(|e| format!("does not decode: {e}"))?;
            if out.len() as u64 > n {
                return Err(format!(
                    "decodes to more than {n} bytes (decoding stopped there)"
                ));
            }
        }
    }
    Ok(out)
}

fn decode_one(c: BytesCodec, enc: Vec<u8>, size: Size) -> Result<Vec<u8>, String> {
    let r = std::io::Cursor::new(&enc[..]);
    match c {
        BytesCodec::Zstd => {
            let d = zstd::stream::read::Decoder::new(r).map_err(|e| e.to_string())?;
            bounded(d, size)
        }
        BytesCodec::Gzip => bounded(flate2::read::MultiGzDecoder::new(r), size),
        BytesCodec::Zlib => bounded(flate2::read::ZlibDecoder::new(r), size),
        BytesCodec::Crc32c => {
            let Some(split) = enc.len().checked_sub(4) else {
                return Err(format!("{} bytes; a checksum takes 4", enc.len()));
            };
            let (data, sum) = enc.split_at(split);
            let want = u32::from_le_bytes([sum[0], sum[1], sum[2], sum[3]]);
            let got = crc32c::crc32c(data);
            if got != want {
                return Err(format!(
                    "checksum mismatch (stored {want:#010x}, computed {got:#010x})"
                ));
            }
            let mut v = enc;
            v.truncate(split);
            Ok(v)
        }
        BytesCodec::Blosc => blosc(&enc, size),
    }
}

/// Checks blosc's header (16 bytes: version, format version, flags, type size, then the
/// decoded size, block size and encoded size, little-endian u32) against `size` before zarrs'
/// codec decodes it.
fn blosc(enc: &[u8], size: Size) -> Result<Vec<u8>, String> {
    if enc.len() < 16 {
        return Err(format!("{} bytes; a blosc header takes 16", enc.len()));
    }
    let word = |i: usize| u32::from_le_bytes([enc[i], enc[i + 1], enc[i + 2], enc[i + 3]]) as u64;
    let (nbytes, cbytes) = (word(4), word(12));
    let ok = match size {
        Size::Exact(n) => nbytes == n,
        Size::AtMost(n) => nbytes <= n,
    };
    if !ok {
        return Err(format!(
            "the header declares {nbytes} decoded bytes, expected {}",
            match size {
                Size::Exact(n) => n.to_string(),
                Size::AtMost(n) => format!("at most {n}"),
            }
        ));
    }
    if cbytes != enc.len() as u64 {
        return Err(format!(
            "the header declares {cbytes} encoded bytes, the chunk has {}",
            enc.len()
        ));
    }
    use zarrs::array::codec::{
        BloscCodec, BloscCompressionLevel, BloscCompressor, BloscShuffleMode,
        BytesToBytesCodecTraits, CodecOptions,
    };
    use zarrs::array::BytesRepresentation;
    // decoding reads everything from the header; the configuration only matters for encoding
    let level = BloscCompressionLevel::try_from(5u8).map_err(|e| e.to_string())?;
    let codec = BloscCodec::new(
        BloscCompressor::BloscLZ,
        level,
        None,
        BloscShuffleMode::NoShuffle,
        None,
    )
    .map_err(|e| e.to_string())?;
    let out = codec
        .decode(
            std::borrow::Cow::Borrowed(enc),
            &BytesRepresentation::FixedSize(nbytes),
            &CodecOptions::default(),
        )
        .map_err(|e| e.to_string())?;
    if out.len() as u64 != nbytes {
        return Err(format!(
            "decodes to {} bytes, its header says {nbytes}",
            out.len()
        ));
    }
    Ok(out.into_owned())
}

/// Undoes a transpose: `enc` is C order over the encoded shape (encoded axis `i` is decoded
/// axis `order[i]`); `out` becomes C order over `shape`.
fn untranspose(enc: &[u8], shape: &[u64], order: &[usize], vb: usize, out: &mut Vec<u8>) {
    let n = shape.len();
    let mut dstride = vec![0usize; n];
    let mut s = 1usize;
    for i in (0..n).rev() {
        dstride[i] = s;
        s *= shape[i] as usize;
    }
    let eshape: Vec<usize> = order.iter().map(|&o| shape[o] as usize).collect();
    let estride: Vec<usize> = order.iter().map(|&o| dstride[o]).collect();
    out.clear();
    out.resize(enc.len(), 0);
    let mut idx = vec![0usize; n];
    let mut off = 0usize;
    for e in enc.chunks_exact(vb) {
        out[off * vb..(off + 1) * vb].copy_from_slice(e);
        for a in (0..n).rev() {
            idx[a] += 1;
            off += estride[a];
            if idx[a] < eshape[a] {
                break;
            }
            off -= estride[a] * eshape[a];
            idx[a] = 0;
        }
    }
}

/// Whether `order` is a permutation of `0..n`.
pub(crate) fn is_permutation(order: &[usize], n: usize) -> bool {
    let mut seen = vec![false; n];
    order.len() == n
        && order
            .iter()
            .all(|&o| o < n && !std::mem::replace(&mut seen[o], true))
}

/// The Zarr v3 `sharding_indexed` layout of an array: shards of `ratio` inner chunks per axis,
/// each ending (or starting) with an index of (offset, size) pairs, u64 each.
#[derive(Debug, Clone)]
pub(crate) struct Sharding {
    /// Inner chunks per shard along each axis.
    pub ratio: Vec<u64>,
    /// Inner chunks per shard.
    pub entries: u64,
    /// The index's byte order (its `bytes` codec).
    pub index_endian: Endian,
    /// Whether the index ends with a crc32c checksum.
    pub index_crc: bool,
    /// `index_location: start`.
    pub index_at_start: bool,
}

/// Most inner chunks one shard may hold (its index then takes 64 MiB).
pub(crate) const MAX_SHARD_ENTRIES: u64 = 1 << 22;

/// "no chunk here" in a shard index.
const MISSING: u64 = u64::MAX;

impl Sharding {
    /// Bytes of the encoded index.
    pub(crate) fn index_bytes(&self) -> u64 {
        self.entries * 16 + if self.index_crc { 4 } else { 0 }
    }

    /// Decodes an index read from a shard of `shard_len` bytes: (offset, size) per inner chunk
    /// in C order, `None` for an absent one. Every present chunk lies inside the shard.
    pub(crate) fn decode_index(
        &self,
        raw: Vec<u8>,
        shard_len: u64,
    ) -> Result<Vec<Option<(u64, u64)>>, String> {
        let raw = if self.index_crc {
            decode_one(BytesCodec::Crc32c, raw, Size::Exact(self.entries * 16))
                .map_err(|e| format!("shard index: crc32c: {e}"))?
        } else {
            raw
        };
        let word = |b: &[u8]| {
            let a: [u8; 8] = b.try_into().unwrap_or_default();
            match self.index_endian {
                Endian::Little => u64::from_le_bytes(a),
                Endian::Big => u64::from_be_bytes(a),
            }
        };
        raw.chunks_exact(16)
            .enumerate()
            .map(|(i, e)| {
                let (off, len) = (word(&e[..8]), word(&e[8..]));
                if off == MISSING && len == MISSING {
                    return Ok(None);
                }
                match off.checked_add(len) {
                    Some(end) if end <= shard_len => Ok(Some((off, len))),
                    _ => Err(format!(
                        "shard index entry {i}: {len} bytes at offset {off} lie outside the \
                         shard of {shard_len} bytes"
                    )),
                }
            })
            .collect()
    }
}

/// Encodes one chunk (already little-endian, C order) with zstd at `level`: the writer's side of
/// `bytes` + `zstd` (Zarr v3) and of compressor `zstd` (Zarr v2).
/// The result holds only its bytes (the compressor's worst-case capacity is given back, so a
/// shard's chunks held until it is assembled cost their compressed size).
pub fn encode_zstd(raw: &[u8], level: i32) -> std::io::Result<Vec<u8>> {
    let mut v = zstd::bulk::compress(raw, level)?;
    v.shrink_to_fit();
    Ok(v)
}

/// The index of a shard being written chunk by chunk (the writer's side of [`Sharding`]):
/// [`ShardIndexWriter::push`] each inner chunk in C order as its bytes are appended to the shard,
/// then append [`ShardIndexWriter::finish`] (`index_codecs` `bytes` + `crc32c`, `index_location:
/// end`), so that a shard can be written out while its later chunks are still being encoded.
#[derive(Debug, Default)]
pub struct ShardIndexWriter {
    index: Vec<u8>,
    at: u64,
}

impl ShardIndexWriter {
    /// An index for `chunks` inner chunks.
    pub fn new(chunks: usize) -> ShardIndexWriter {
        ShardIndexWriter {
            index: Vec::with_capacity(chunks * 16 + 4),
            at: 0,
        }
    }

    /// Records the next inner chunk: `Some(len)` for one whose `len` bytes follow the ones
    /// recorded so far, `None` for one that is all fill value and not stored.
    pub fn push(&mut self, len: Option<usize>) {
        let (off, n) = match len {
            Some(n) => {
                let off = self.at;
                self.at += n as u64;
                (off, n as u64)
            }
            None => (MISSING, MISSING),
        };
        self.index.extend_from_slice(&off.to_le_bytes());
        self.index.extend_from_slice(&n.to_le_bytes());
    }

    /// The bytes of chunk data recorded so far.
    pub fn data_bytes(&self) -> u64 {
        self.at
    }

    /// The index with its checksum: the shard's last bytes.
    pub fn finish(mut self) -> Vec<u8> {
        let sum = crc32c::crc32c(&self.index);
        self.index.extend_from_slice(&sum.to_le_bytes());
        self.index
    }
}

/// Builds one shard whole: the encoded inner chunks in C order (`None` for one that is all
/// fill value and not stored), then their [`ShardIndexWriter`].
pub fn encode_shard(chunks: &[Option<Vec<u8>>]) -> Vec<u8> {
    let data: usize = chunks.iter().flatten().map(Vec::len).sum();
    let mut out = Vec::with_capacity(data + chunks.len() * 16 + 4);
    let mut index = ShardIndexWriter::new(chunks.len());
    for c in chunks {
        index.push(c.as_ref().map(Vec::len));
        if let Some(b) = c {
            out.extend_from_slice(b);
        }
    }
    out.extend_from_slice(&index.finish());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untranspose_reverses_axes() {
        // decoded shape [2, 3] (C order 0..6); encoded with order [1, 0] is its transpose
        let enc = [0u8, 3, 1, 4, 2, 5];
        let mut out = Vec::new();
        untranspose(&enc, &[2, 3], &[1, 0], 1, &mut out);
        assert_eq!(out, [0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn concatenated_zstd_frames_stop_at_the_declared_size() {
        let frame = zstd::bulk::compress(&vec![7u8; 1 << 20], 3).unwrap();
        let many: Vec<u8> = (0..64).flat_map(|_| frame.clone()).collect();
        let p = Pipeline {
            transpose: None,
            endian: Endian::Little,
            bytes: vec![BytesCodec::Zstd],
        };
        let mut out = Vec::new();
        let e = p
            .decode(many, &mut out, 1 << 20, &[1 << 20], 1)
            .unwrap_err();
        assert!(e.contains("more bytes"), "{e}");
    }

    #[test]
    fn gzip_members_past_the_chunk_stop_one_byte_past_it() {
        use std::io::Write;
        // best compression: 8 MiB of zeros stays far below the compressed-size bound with either
        // flate2 backend (zlib-rs's fast level would exceed it and be refused earlier)
        let member = |n: usize| {
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
            gz.write_all(&vec![0u8; n]).unwrap();
            gz.finish().unwrap()
        };
        let p = Pipeline {
            transpose: None,
            endian: Endian::Little,
            bytes: vec![BytesCodec::Gzip],
        };
        let mut out = Vec::new();
        // one member of the right size decodes; a second member (concatenated) is refused
        p.decode(member(4096), &mut out, 4096, &[4096], 1).unwrap();
        assert_eq!(out, vec![0u8; 4096]);
        let two = [member(4096), member(4096)].concat();
        let e = p.decode(two, &mut out, 4096, &[4096], 1).unwrap_err();
        assert!(e.starts_with("gzip: decodes to more bytes"), "{e}");
        // a small stream of 8 MiB of zeros for a 4 KiB chunk
        let e = p
            .decode(member(8 << 20), &mut out, 4096, &[4096], 1)
            .unwrap_err();
        assert!(e.contains("more bytes"), "{e}");
    }

    #[test]
    fn a_shard_reads_back_and_a_bad_checksum_is_named() {
        let s = encode_shard(&[Some(vec![1, 2, 3]), None, Some(vec![9])]);
        let sh = Sharding {
            ratio: vec![3],
            entries: 3,
            index_endian: Endian::Little,
            index_crc: true,
            index_at_start: false,
        };
        let n = sh.index_bytes() as usize;
        let idx = sh
            .decode_index(s[s.len() - n..].to_vec(), s.len() as u64)
            .unwrap();
        assert_eq!(idx, [Some((0, 3)), None, Some((3, 1))]);
        let mut bad = s[s.len() - n..].to_vec();
        bad[0] ^= 1;
        let e = sh.decode_index(bad, s.len() as u64).unwrap_err();
        assert!(e.contains("checksum mismatch"), "{e}");
    }
}
