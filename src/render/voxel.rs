//! The voxel types the renderer samples directly (component 0 of a brick, each value exact in
//! f32), and the one place a frame dispatches on them ([`with_voxel_type!`]).
//!
//! A new voxel type is one `impl Voxel` here plus its arm in [`with_voxel_type!`] (and its
//! [`Voxels`] variant in the source).

pub use super::source::Voxels;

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
}

macro_rules! int_voxel {
    ($t:ty, $var:ident, $pair:ident) => {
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
        }
    };
}
int_voxel!(u8, U8, U8);
int_voxel!(u16, U16, U16);
int_voxel!(i16, I16, I16);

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
}

/// `with_voxel_type!(voxels, T, v => expr)`: evaluates `expr` with the type alias `T` set to
/// the voxel type `voxels` (a [`Voxels`]) holds and `v` bound to its slice — the one dispatch
/// on voxel type; everything below it is generic.
macro_rules! with_voxel_type {
    ($voxels:expr, $T:ident, $v:ident => $body:expr) => {
        match $voxels {
            $crate::voxel::Voxels::U8($v) => {
                #[allow(dead_code)]
                type $T = u8;
                $body
            }
            $crate::voxel::Voxels::U16($v) => {
                #[allow(dead_code)]
                type $T = u16;
                $body
            }
            $crate::voxel::Voxels::I16($v) => {
                #[allow(dead_code)]
                type $T = i16;
                $body
            }
            $crate::voxel::Voxels::F32($v) => {
                #[allow(dead_code)]
                type $T = f32;
                $body
            }
        }
    };
}
pub(crate) use with_voxel_type;
