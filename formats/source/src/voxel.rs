use std::fmt;
use std::str::FromStr;

/// The ten voxel types of the command-line contract (`u8 i8 u16 i16 u32 i32 u64 i64 f32 f64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelType {
    /// Unsigned 8-bit integer.
    U8,
    /// Signed 8-bit integer.
    I8,
    /// Unsigned 16-bit integer.
    U16,
    /// Signed 16-bit integer.
    I16,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 32-bit integer.
    I32,
    /// Unsigned 64-bit integer.
    U64,
    /// Signed 64-bit integer.
    I64,
    /// IEEE 754 binary32.
    F32,
    /// IEEE 754 binary64.
    F64,
}

impl VoxelType {
    /// All ten types (the container numbers them in this order, see its `format` module).
    pub const ALL: [VoxelType; 10] = [
        VoxelType::U8,
        VoxelType::I8,
        VoxelType::U16,
        VoxelType::I16,
        VoxelType::U32,
        VoxelType::I32,
        VoxelType::U64,
        VoxelType::I64,
        VoxelType::F32,
        VoxelType::F64,
    ];

    /// Bytes per scalar.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::U32 | VoxelType::I32 | VoxelType::F32 => 4,
            VoxelType::U64 | VoxelType::I64 | VoxelType::F64 => 8,
        }
    }

    /// The contract's name (`u16`, `f32`, …).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I8 => "i8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::U32 => "u32",
            VoxelType::I32 => "i32",
            VoxelType::U64 => "u64",
            VoxelType::I64 => "i64",
            VoxelType::F32 => "f32",
            VoxelType::F64 => "f64",
        }
    }

    /// True for `f32` and `f64`.
    pub fn is_float(self) -> bool {
        matches!(self, VoxelType::F32 | VoxelType::F64)
    }

    /// True for the signed integer types and the floats.
    pub fn is_signed(self) -> bool {
        matches!(
            self,
            VoxelType::I8
                | VoxelType::I16
                | VoxelType::I32
                | VoxelType::I64
                | VoxelType::F32
                | VoxelType::F64
        )
    }

    /// Decodes one little-endian scalar from the start of `b` as f64 (64-bit integers beyond 2^53
    /// lose precision, as f64 must).
    pub fn read_f64_le(self, b: &[u8]) -> f64 {
        match self {
            VoxelType::U8 => b[0] as f64,
            VoxelType::I8 => b[0] as i8 as f64,
            VoxelType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            VoxelType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            VoxelType::U32 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            VoxelType::I32 => i32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            VoxelType::U64 => u64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            VoxelType::I64 => i64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            VoxelType::F32 => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            VoxelType::F64 => f64::from_le_bytes(b[..8].try_into().unwrap()),
        }
    }
}

impl fmt::Display for VoxelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for VoxelType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        VoxelType::ALL
            .iter()
            .copied()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("unknown voxel type `{s}` (expected one of u8 i8 u16 i16 u32 i32 u64 i64 f32 f64)"))
    }
}
