//! Byte layout of container format v1 (the normative description is docs/container-format.md).
//! Every multi-byte value is little-endian; every offset is u64.
use super::ContainerError;
use volbrick_source::VoxelType;

/// File magic: 8 bytes, PNG-style so that text-mode transfers and truncation to 7 bits show.
pub const MAGIC: [u8; 8] = *b"\x89VBK\r\n\x1a\n";
/// Major format version: readers refuse other majors.
pub const VERSION_MAJOR: u16 = 1;
/// Minor format version: readers accept any minor of their major (newer minors only append).
pub const VERSION_MINOR: u16 = 0;
/// Bytes reserved for the superblock at offset 0 (the first payload starts after it).
pub const SUPERBLOCK_RESERVED: u64 = 4096;
/// Bytes of the v1.0 superblock (including its own checksum).
pub const SUPERBLOCK_LEN: usize = 104;
/// Bytes of the fixed part of the v1.0 header block.
pub const HEADER_FIXED_LEN: usize = 192;
/// Bytes of one v1.0 level record.
pub const LEVEL_RECORD_LEN: usize = 112;
/// Bytes of one v1.0 brick index entry.
pub const INDEX_ENTRY_LEN: usize = 136;
/// Payloads start at multiples of this.
pub const PAYLOAD_ALIGN: u64 = 4096;

/// Per-brick codec ids.
pub const CODEC_NONE: u8 = 0;
/// zstd frame.
pub const CODEC_ZSTD: u8 = 1;
/// No payload: the brick is constant and its voxel is stored in the index entry.
pub const CODEC_CONSTANT: u8 = 2;

/// xxHash3 64-bit with seed 0: the checksum algorithm of every block and payload.
pub fn checksum(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}

/// The superblock at offset 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Superblock {
    /// Minor version of the writer.
    pub minor: u16,
    /// Header block offset and length.
    pub header: (u64, u64),
    /// Brick index offset and length.
    pub index: (u64, u64),
    /// Metadata (JSON) offset and length.
    pub meta: (u64, u64),
    /// Total file length.
    pub file_len: u64,
    /// Checksums of header, index and metadata blocks.
    pub sums: [u64; 3],
}

impl Superblock {
    /// Serialises to [`SUPERBLOCK_LEN`] bytes, the checksum last.
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(SUPERBLOCK_LEN);
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
        b.extend_from_slice(&self.minor.to_le_bytes());
        b.extend_from_slice(&(SUPERBLOCK_LEN as u32).to_le_bytes());
        for v in [
            self.header.0,
            self.header.1,
            self.index.0,
            self.index.1,
            self.meta.0,
            self.meta.1,
            self.file_len,
            self.sums[0],
            self.sums[1],
            self.sums[2],
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let s = checksum(&b);
        b.extend_from_slice(&s.to_le_bytes());
        debug_assert_eq!(b.len(), SUPERBLOCK_LEN);
        b
    }

    /// Parses and checks magic, version and checksum.
    pub fn decode(b: &[u8]) -> Result<Superblock, ContainerError> {
        if b.len() < 16 || b[..8] != MAGIC {
            return Err(ContainerError::NotAContainer);
        }
        let major = u16::from_le_bytes([b[8], b[9]]);
        let minor = u16::from_le_bytes([b[10], b[11]]);
        if major != VERSION_MAJOR {
            return Err(ContainerError::Version { major, minor });
        }
        let len = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
        if len < SUPERBLOCK_LEN || len as u64 > SUPERBLOCK_RESERVED || b.len() < len {
            return Err(ContainerError::Corrupt(format!(
                "superblock length {len} is invalid"
            )));
        }
        let stored = u64::from_le_bytes(b[len - 8..len].try_into().unwrap());
        if checksum(&b[..len - 8]) != stored {
            return Err(ContainerError::Corrupt(
                "superblock checksum mismatch".into(),
            ));
        }
        let u = |i: usize| u64::from_le_bytes(b[16 + 8 * i..24 + 8 * i].try_into().unwrap());
        Ok(Superblock {
            minor,
            header: (u(0), u(1)),
            index: (u(2), u(3)),
            meta: (u(4), u(5)),
            file_len: u(6),
            sums: [u(7), u(8), u(9)],
        })
    }
}

/// Little-endian cursor over a block, with bounds checks that report the block name.
pub struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Cursor<'a> {
    /// A cursor at the start of `b`; `what` names the block in errors.
    pub fn new(b: &'a [u8], what: &'static str) -> Self {
        Cursor { b, pos: 0, what }
    }
    /// Moves to an absolute position.
    pub fn seek(&mut self, pos: usize) {
        self.pos = pos;
    }
    /// Takes `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], ContainerError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| {
                ContainerError::Corrupt(format!(
                    "{} block is too short (needs byte {})",
                    self.what,
                    self.pos + n
                ))
            })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    /// Reads a u8.
    pub fn u8(&mut self) -> Result<u8, ContainerError> {
        Ok(self.take(1)?[0])
    }
    /// Reads a u16.
    pub fn u16(&mut self) -> Result<u16, ContainerError> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }
    /// Reads a u32.
    pub fn u32(&mut self) -> Result<u32, ContainerError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    /// Reads a u64.
    pub fn u64(&mut self) -> Result<u64, ContainerError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    /// Reads an f64.
    pub fn f64(&mut self) -> Result<f64, ContainerError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
}

/// Appends little-endian values.
pub trait PutLe {
    /// Appends a value.
    fn put<T: LeBytes>(&mut self, v: T);
}

/// Types with a little-endian byte form.
pub trait LeBytes {
    /// The bytes.
    fn le(self) -> Vec<u8>;
}
macro_rules! le {
    ($($t:ty),*) => {$(impl LeBytes for $t { fn le(self) -> Vec<u8> { self.to_le_bytes().to_vec() } })*};
}
le!(u8, u16, u32, u64, f64);

impl PutLe for Vec<u8> {
    fn put<T: LeBytes>(&mut self, v: T) {
        self.extend_from_slice(&v.le());
    }
}

/// Decodes a voxel type code, naming the field on error.
pub fn voxel_type(code: u8) -> Result<VoxelType, ContainerError> {
    VoxelType::from_code(code)
        .ok_or_else(|| ContainerError::Corrupt(format!("header: unknown voxel type code {code}")))
}
