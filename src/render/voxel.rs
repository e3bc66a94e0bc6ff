//! The voxel types the renderer samples directly (component 0 of a brick, each value exact in
//! f32), and the one place a frame dispatches on them ([`with_voxel_type!`]).
//!
//! A new voxel type is one `impl Voxel` here plus its line in [`resident_voxels!`], from which
//! [`Voxels`], the decoding of a container's bricks ([`Voxels::from_le`]) and
//! [`with_voxel_type!`] are generated.

use std::sync::Arc;
use volbrick_source::VoxelType;

/// The registry of the voxel types the renderer keeps resident: one line per type,
/// `Variant(type)`, the variant of [`Voxels`] and of the container's [`VoxelType`] (bricks of
/// that type with one component are kept in it; every other type is converted to f32).
/// `resident_voxels!(generator)` invokes `generator! { Variant(type), … }` (tokens after the
/// generator's name come first).
macro_rules! resident_voxels {
    ($generator:ident $($pre:tt)*) => {
        $generator! { $($pre)*
            U8(u8),
            U16(u16),
            I16(i16),
            F32(f32),
        }
    };
}

/// [`Voxels`] and [`with_voxel_type!`] from the registry.
macro_rules! voxels_enum {
    ($d:tt $($variant:ident($ty:ident),)*) => {
        /// The scalar channel of one brick (component 0, or the luminance or alpha of colour,
        /// [`crate::colour`]) (ghost layer included, x fastest) in the type the sampler reads
        /// directly: the types of [`resident_voxels!`] stay in their own type (each value
        /// converts to f32 exactly, so samples equal those of an f32 copy at a fraction of the
        /// memory); every other type is converted to f32.
        #[derive(Debug, Clone)]
        pub enum Voxels {
            $(
                #[doc = concat!("`", stringify!($ty), "` voxels.")]
                $variant(Arc<Vec<$ty>>),
            )*
        }

        impl Voxels {
            /// Number of voxels.
            pub fn len(&self) -> usize {
                match self {
                    $(Voxels::$variant(v) => v.len(),)*
                }
            }
            /// Bytes held.
            pub fn bytes(&self) -> u64 {
                match self {
                    $(Voxels::$variant(v) => (v.len() * std::mem::size_of::<$ty>()) as u64,)*
                }
            }
            /// Bytes per voxel when bricks of type `t` (one component) are kept resident in
            /// their own type; `None` when they are converted to f32.
            pub fn resident_size(t: VoxelType) -> Option<u64> {
                match t {
                    $(VoxelType::$variant => Some(std::mem::size_of::<$ty>() as u64),)*
                    #[allow(unreachable_patterns)]
                    _ => None,
                }
            }
            /// The little-endian voxels `bytes` of type `t` (one component), kept in their own
            /// type; `None` when `t` is not resident ([`Voxels::resident_size`]).
            pub fn from_le(t: VoxelType, bytes: Vec<u8>) -> Option<Voxels> {
                match t {
                    $(VoxelType::$variant => Some(Voxels::$variant(Arc::new(<$ty as Voxel>::from_le(bytes)))),)*
                    #[allow(unreachable_patterns)]
                    _ => None,
                }
            }
        }

        /// `with_voxel_type!(voxels, T, v => expr)`: evaluates `expr` with the type alias `T`
        /// set to the voxel type `voxels` (a [`Voxels`]) holds and `v` bound to its slice — the
        /// one dispatch on voxel type; everything below it is generic.
        macro_rules! with_voxel_type {
            ($d voxels:expr, $d T:ident, $d v:ident => $d body:expr) => {
                match $d voxels {
                    $(
                        $crate::voxel::Voxels::$variant($d v) => {
                            #[allow(dead_code)]
                            type $d T = $ty;
                            $d body
                        }
                    )*
                }
            };
        }
    };
}
resident_voxels!(voxels_enum $);
pub(crate) use with_voxel_type;

impl Voxels {
    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How the 8-wide kernel cuts a voxel and its x-neighbour from one gathered dword.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum PairKind {
    /// Bytes: the dword at `idx − 2` holds `v[idx]`, `v[idx + 1]` in its upper half.
    U8,
    /// Unsigned 16-bit: the dword at `idx` is the pair.
    U16,
    /// Signed 16-bit: the dword at `idx` is the pair (sign-extended).
    I16,
    /// f32: two gathers, at `idx` and `idx + 1`; NaN and ±Inf follow the scalar rules (a lerp
    /// weight of exactly 0 does not read its corner; NaN samples do not contribute).
    F32,
}

/// A voxel type the sampler reads directly (each value converts to f32 exactly).
pub trait Voxel: Copy + Send + Sync + 'static {
    /// True when every value is finite (integer types): the NaN rule's zero-weight test of the
    /// trilinear kernel is then not needed (for finite corners `a·1 + b·0 = a` exactly).
    const FINITE: bool;
    /// How the 8-wide kernel gathers this type.
    const PAIR: PairKind;
    /// Start value of a running minimum (+inf for floats).
    const HIGHEST: Self;
    /// Start value of a running maximum (−inf for floats).
    const LOWEST: Self;
    /// The value as f32.
    fn to_f32(self) -> f32;
    /// The slice, when `v` holds this type.
    fn slice(v: &Voxels) -> Option<&[Self]>;
    /// Minimum ignoring NaN.
    fn vmin(a: Self, b: Self) -> Self;
    /// Maximum ignoring NaN.
    fn vmax(a: Self, b: Self) -> Self;
    /// The voxels of little-endian `bytes` (a partial last voxel is ignored).
    fn from_le(bytes: Vec<u8>) -> Vec<Self>;
}

macro_rules! int_voxel {
    ($t:ty, $var:ident, $pair:ident, $from_le:expr) => {
        impl Voxel for $t {
            const FINITE: bool = true;
            const PAIR: PairKind = PairKind::$pair;
            const HIGHEST: Self = <$t>::MAX;
            const LOWEST: Self = <$t>::MIN;
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn slice(v: &Voxels) -> Option<&[Self]> {
                match v {
                    Voxels::$var(x) => Some(x),
                    _ => None,
                }
            }
            #[inline(always)]
            fn vmin(a: Self, b: Self) -> Self {
                a.min(b)
            }
            #[inline(always)]
            fn vmax(a: Self, b: Self) -> Self {
                a.max(b)
            }
            fn from_le(bytes: Vec<u8>) -> Vec<Self> {
                $from_le(bytes)
            }
        }
    };
}
int_voxel!(u8, U8, U8, |b| b);
int_voxel!(u16, U16, U16, |b: Vec<u8>| le_words(&b, u16::from_le_bytes));
int_voxel!(i16, I16, I16, |b: Vec<u8>| le_words(&b, i16::from_le_bytes));

impl Voxel for f32 {
    const FINITE: bool = false;
    const PAIR: PairKind = PairKind::F32;
    const HIGHEST: Self = f32::INFINITY;
    const LOWEST: Self = f32::NEG_INFINITY;
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline(always)]
    fn slice(v: &Voxels) -> Option<&[Self]> {
        match v {
            Voxels::F32(x) => Some(x),
            _ => None,
        }
    }
    // f32::min/max ignore a NaN operand
    #[inline(always)]
    fn vmin(a: Self, b: Self) -> Self {
        a.min(b)
    }
    #[inline(always)]
    fn vmax(a: Self, b: Self) -> Self {
        a.max(b)
    }
    fn from_le(bytes: Vec<u8>) -> Vec<Self> {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}

/// The little-endian 16-bit words of `bytes` (an odd last byte is ignored), written once without
/// a zero fill first: one copy on a little-endian host, a byte swap per word elsewhere.
fn le_words<T: bytemuck::Pod>(bytes: &[u8], from_le: fn([u8; 2]) -> T) -> Vec<T> {
    const { assert!(std::mem::size_of::<T>() == 2) };
    let n = bytes.len() / 2;
    if cfg!(target_endian = "little") {
        let mut v: Vec<T> = Vec::with_capacity(n);
        // SAFETY: the allocation holds n elements of 2 bytes; the copy initialises all 2·n bytes
        // before the length is set, and T is plain data with the host (= file) byte order
        unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), v.as_mut_ptr() as *mut u8, 2 * n);
            v.set_len(n);
        }
        v
    } else {
        bytes
            .chunks_exact(2)
            .map(|c| from_le([c[0], c[1]]))
            .collect()
    }
}
