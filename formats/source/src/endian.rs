//! Byte-order helpers: every payload downstream of a reader is little-endian.

/// Reverses the bytes of every `elem_size`-byte element of `buf` in place (big ↔ little).
/// `elem_size` 1 is a no-op; `buf.len()` must be a multiple of `elem_size`.
pub fn swap_in_place(buf: &mut [u8], elem_size: usize) {
    match elem_size {
        0 | 1 => {}
        2 => buf.chunks_exact_mut(2).for_each(|c| c.swap(0, 1)),
        4 => buf.chunks_exact_mut(4).for_each(|c| {
            let v = u32::from_ne_bytes([c[0], c[1], c[2], c[3]]).swap_bytes();
            c.copy_from_slice(&v.to_ne_bytes());
        }),
        8 => buf.chunks_exact_mut(8).for_each(|c| {
            let v = u64::from_ne_bytes(c.try_into().unwrap()).swap_bytes();
            c.copy_from_slice(&v.to_ne_bytes());
        }),
        n => buf.chunks_exact_mut(n).for_each(|c| c.reverse()),
    }
}

/// The byte order of a file's payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

impl Endian {
    /// Converts `buf` of `elem_size` elements from this byte order to little-endian in place.
    pub fn to_little(self, buf: &mut [u8], elem_size: usize) {
        if self == Endian::Big {
            swap_in_place(buf, elem_size);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn swaps_each_width() {
        let mut b = vec![1, 2, 3, 4, 5, 6, 7, 8];
        swap_in_place(&mut b, 2);
        assert_eq!(b, [2, 1, 4, 3, 6, 5, 8, 7]);
        swap_in_place(&mut b, 2);
        swap_in_place(&mut b, 4);
        assert_eq!(b, [4, 3, 2, 1, 8, 7, 6, 5]);
        swap_in_place(&mut b, 4);
        swap_in_place(&mut b, 8);
        assert_eq!(b, [8, 7, 6, 5, 4, 3, 2, 1]);
    }
}
