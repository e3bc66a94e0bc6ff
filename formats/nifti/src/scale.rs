//! `scl_slope` / `scl_inter` handling.
//!
//! The rule (the same one the DICOM reader uses for rescale slope/intercept): when the slope is
//! nonzero and finite and (slope, intercept) is not (1, 0), the stored values are replaced by
//! `slope × value + intercept`. If both are whole numbers and the raw type is an integer type, the
//! result is exact and stored in the narrowest integer type that holds every possible result
//! (unsigned preferred when no result is negative); otherwise it is computed in f64 and stored as
//! f32 (f64 for f64 input), which is what ITK/SimpleITK produce.
use volbrick_source::VoxelType;

/// How stored values become output values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Type in the file.
    pub raw: VoxelType,
    /// Type delivered.
    pub out: VoxelType,
    /// Slope (as f64 of the stored f32).
    pub slope: f64,
    /// Intercept (as f64 of the stored f32).
    pub inter: f64,
    /// Exact integer arithmetic (both whole, raw integer).
    pub exact: bool,
}

fn int_range(t: VoxelType) -> (i128, i128) {
    match t {
        VoxelType::U8 => (0, u8::MAX as i128),
        VoxelType::I8 => (i8::MIN as i128, i8::MAX as i128),
        VoxelType::U16 => (0, u16::MAX as i128),
        VoxelType::I16 => (i16::MIN as i128, i16::MAX as i128),
        VoxelType::U32 => (0, u32::MAX as i128),
        VoxelType::I32 => (i32::MIN as i128, i32::MAX as i128),
        VoxelType::U64 => (0, u64::MAX as i128),
        VoxelType::I64 => (i64::MIN as i128, i64::MAX as i128),
        VoxelType::F32 | VoxelType::F64 => (0, 0),
    }
}

/// Decides whether and how to scale. Returns `None` when the values stay as stored.
pub fn decide(raw: VoxelType, slope: f32, inter: f32) -> Option<Scaling> {
    if slope == 0.0 || !slope.is_finite() || !inter.is_finite() {
        return None;
    }
    if slope == 1.0 && inter == 0.0 {
        return None;
    }
    let (s, i) = (slope as f64, inter as f64);
    let whole = |v: f64| v.fract() == 0.0 && v.abs() < 9.0e15;
    if !raw.is_float() && whole(s) && whole(i) {
        let (lo, hi) = int_range(raw);
        let (a, b) = (lo * s as i128 + i as i128, hi * s as i128 + i as i128);
        let (lo, hi) = (a.min(b), a.max(b));
        let candidates = [
            VoxelType::U8,
            VoxelType::I8,
            VoxelType::U16,
            VoxelType::I16,
            VoxelType::U32,
            VoxelType::I32,
            VoxelType::U64,
            VoxelType::I64,
        ];
        if let Some(&out) = candidates.iter().find(|&&t| {
            let (tl, th) = int_range(t);
            tl <= lo && hi <= th
        }) {
            return Some(Scaling {
                raw,
                out,
                slope: s,
                inter: i,
                exact: true,
            });
        }
    }
    let out = if raw == VoxelType::F64 {
        VoxelType::F64
    } else {
        VoxelType::F32
    };
    Some(Scaling {
        raw,
        out,
        slope: s,
        inter: i,
        exact: false,
    })
}

fn read_int(t: VoxelType, b: &[u8]) -> i128 {
    match t {
        VoxelType::U8 => b[0] as i128,
        VoxelType::I8 => b[0] as i8 as i128,
        VoxelType::U16 => u16::from_le_bytes([b[0], b[1]]) as i128,
        VoxelType::I16 => i16::from_le_bytes([b[0], b[1]]) as i128,
        VoxelType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i128,
        VoxelType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i128,
        VoxelType::U64 => u64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8])) as i128,
        VoxelType::I64 => i64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8])) as i128,
        VoxelType::F32 | VoxelType::F64 => 0,
    }
}

fn write_int(t: VoxelType, v: i128, out: &mut [u8]) {
    // `decide` guarantees the value fits.
    match t {
        VoxelType::U8 => out[0] = v as u8,
        VoxelType::I8 => out[0] = v as i8 as u8,
        VoxelType::U16 => out.copy_from_slice(&(v as u16).to_le_bytes()),
        VoxelType::I16 => out.copy_from_slice(&(v as i16).to_le_bytes()),
        VoxelType::U32 => out.copy_from_slice(&(v as u32).to_le_bytes()),
        VoxelType::I32 => out.copy_from_slice(&(v as i32).to_le_bytes()),
        VoxelType::U64 => out.copy_from_slice(&(v as u64).to_le_bytes()),
        VoxelType::I64 => out.copy_from_slice(&(v as i64).to_le_bytes()),
        VoxelType::F32 | VoxelType::F64 => {}
    }
}

impl Scaling {
    /// Converts little-endian raw scalars `src` to little-endian output scalars `dst`
    /// (`dst.len() / out.size() == src.len() / raw.size()`).
    pub fn apply(&self, src: &[u8], dst: &mut [u8]) {
        let (rs, os) = (self.raw.size(), self.out.size());
        let it = src.chunks_exact(rs).zip(dst.chunks_exact_mut(os));
        if self.exact {
            let (s, i) = (self.slope as i128, self.inter as i128);
            for (a, b) in it {
                write_int(self.out, read_int(self.raw, a) * s + i, b);
            }
        } else if self.out == VoxelType::F64 {
            for (a, b) in it {
                let v = self.raw.read_f64_le(a) * self.slope + self.inter;
                b.copy_from_slice(&v.to_le_bytes());
            }
        } else {
            for (a, b) in it {
                let v = (self.raw.read_f64_le(a) * self.slope + self.inter) as f32;
                b.copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrowest_integer_types() {
        let d = |t, s, i| decide(t, s, i).map(|x| (x.out, x.exact));
        assert_eq!(d(VoxelType::U8, 1.0, 0.0), None);
        assert_eq!(d(VoxelType::U8, 0.0, 5.0), None);
        assert_eq!(d(VoxelType::U8, f32::NAN, 5.0), None);
        assert_eq!(d(VoxelType::U8, 1.0, 100.0), Some((VoxelType::U16, true)));
        assert_eq!(d(VoxelType::U8, 1.0, -128.0), Some((VoxelType::I8, true)));
        assert_eq!(
            d(VoxelType::U16, 1.0, -1024.0),
            Some((VoxelType::I32, true))
        );
        assert_eq!(
            d(VoxelType::I16, 1.0, -1024.0),
            Some((VoxelType::I32, true))
        );
        assert_eq!(d(VoxelType::I16, -1.0, 0.0), Some((VoxelType::I32, true)));
        assert_eq!(d(VoxelType::U16, 0.5, 0.0), Some((VoxelType::F32, false)));
        assert_eq!(d(VoxelType::F64, 2.0, 0.0), Some((VoxelType::F64, false)));
        assert_eq!(d(VoxelType::F32, 2.0, 0.0), Some((VoxelType::F32, false)));
        assert_eq!(d(VoxelType::U64, 2.0, 0.0), Some((VoxelType::F32, false)));
    }

    #[test]
    fn applies_exactly() {
        let s = decide(VoxelType::I16, 3.0, -7.0).unwrap();
        let src: Vec<u8> = [-5i16, 0, 32767]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut dst = vec![0u8; 12];
        s.apply(&src, &mut dst);
        let got: Vec<i32> = dst
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(got, [-22, -7, 98294]);
    }
}
