//! Streaming decoders for the text and hex encodings.
use std::io::{self, BufRead, Read};
use volbrick_source::VoxelType;

fn invalid(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg)
}

/// Longest number token accepted in text data.
const MAX_TOKEN: usize = 128;

/// Parses white-space- or comma-separated numbers and yields them as little-endian bytes of
/// `voxel_type`.
pub(crate) struct TextDecoder<R> {
    inner: R,
    voxel_type: VoxelType,
    pending: [u8; 8],
    pending_pos: usize,
    pending_len: usize,
    elements: u64,
    token: Vec<u8>,
}

impl<R: BufRead> TextDecoder<R> {
    pub(crate) fn new(inner: R, voxel_type: VoxelType) -> Self {
        TextDecoder {
            inner,
            voxel_type,
            pending: [0; 8],
            pending_pos: 0,
            pending_len: 0,
            elements: 0,
            token: Vec::with_capacity(32),
        }
    }

    /// Reads the next token into `self.token`; false at the end of the input.
    fn next_token(&mut self) -> io::Result<bool> {
        self.token.clear();
        loop {
            let buf = self.inner.fill_buf()?;
            if buf.is_empty() {
                return Ok(!self.token.is_empty());
            }
            let mut used = 0;
            let mut finished = false;
            for &b in buf {
                used += 1;
                let sep = b.is_ascii_whitespace() || b == b',';
                if sep {
                    if !self.token.is_empty() {
                        finished = true;
                        break;
                    }
                } else {
                    if self.token.len() >= MAX_TOKEN {
                        return Err(invalid(format!(
                            "text element {} is longer than {MAX_TOKEN} characters",
                            self.elements
                        )));
                    }
                    self.token.push(b);
                }
            }
            self.inner.consume(used);
            if finished {
                return Ok(true);
            }
        }
    }

    fn encode(&mut self) -> io::Result<()> {
        let s = std::str::from_utf8(&self.token)
            .map_err(|_| invalid(format!("text element {} is not a number", self.elements)))?;
        let bad = |what: &str| {
            invalid(format!(
                "text element {} `{s}` {what} {}",
                self.elements, self.voxel_type
            ))
        };
        let t = self.voxel_type;
        let bytes: ([u8; 8], usize) = if t.is_float() {
            let v: f64 = s.parse().map_err(|_| bad("is not a number of type"))?;
            if t == VoxelType::F32 {
                let f: f32 = s.parse().unwrap_or(v as f32);
                pad(&f.to_le_bytes())
            } else {
                pad(&v.to_le_bytes())
            }
        } else {
            let v: i128 = match s.parse::<i128>() {
                Ok(v) => v,
                Err(_) => {
                    let f: f64 = s.parse().map_err(|_| bad("is not an integer of type"))?;
                    if !f.is_finite() || f.fract() != 0.0 || f.abs() > 1.9e19 {
                        return Err(bad("is not an integer of type"));
                    }
                    f as i128
                }
            };
            let out_of_range = || bad("is out of the range of type");
            match t {
                VoxelType::U8 => pad(&u8::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::I8 => pad(&i8::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::U16 => pad(&u16::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::I16 => pad(&i16::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::U32 => pad(&u32::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::I32 => pad(&i32::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                VoxelType::U64 => pad(&u64::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
                _ => pad(&i64::try_from(v).map_err(|_| out_of_range())?.to_le_bytes()),
            }
        };
        self.pending = bytes.0;
        self.pending_len = bytes.1;
        self.pending_pos = 0;
        self.elements += 1;
        Ok(())
    }
}

fn pad(b: &[u8]) -> ([u8; 8], usize) {
    let mut out = [0u8; 8];
    out[..b.len()].copy_from_slice(b);
    (out, b.len())
}

impl<R: BufRead> Read for TextDecoder<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let mut n = 0;
        while n < out.len() {
            if self.pending_pos == self.pending_len {
                if !self.next_token()? {
                    break;
                }
                self.encode()?;
            }
            let k = (self.pending_len - self.pending_pos).min(out.len() - n);
            out[n..n + k].copy_from_slice(&self.pending[self.pending_pos..self.pending_pos + k]);
            self.pending_pos += k;
            n += k;
        }
        Ok(n)
    }
}

/// Decodes pairs of hexadecimal digits (upper or lower case), ignoring white space.
pub(crate) struct HexDecoder<R> {
    inner: R,
    offset: u64,
}

impl<R: BufRead> HexDecoder<R> {
    pub(crate) fn new(inner: R) -> Self {
        HexDecoder { inner, offset: 0 }
    }
}

fn hex_value(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

impl<R: BufRead> Read for HexDecoder<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let mut n = 0;
        let mut high: Option<u8> = None;
        while n < out.len() {
            let buf = self.inner.fill_buf()?;
            if buf.is_empty() {
                if high.is_some() {
                    return Err(invalid("hex data ends in the middle of a byte".into()));
                }
                break;
            }
            let mut used = 0;
            for &b in buf {
                if n == out.len() && high.is_none() {
                    break;
                }
                used += 1;
                self.offset += 1;
                if b.is_ascii_whitespace() {
                    continue;
                }
                let v = hex_value(b).ok_or_else(|| {
                    invalid(format!(
                        "hex data has the character {:?} at character {}",
                        b as char,
                        self.offset - 1
                    ))
                })?;
                match high.take() {
                    None => high = Some(v),
                    Some(h) => {
                        out[n] = (h << 4) | v;
                        n += 1;
                    }
                }
            }
            self.inner.consume(used);
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_parses_each_type() {
        let mut d = TextDecoder::new(&b"1, -2\n3.0\t 255"[..], VoxelType::I16);
        let mut out = Vec::new();
        d.read_to_end(&mut out).unwrap();
        assert_eq!(out, [1, 0, 0xfe, 0xff, 3, 0, 255, 0]);
        let mut d = TextDecoder::new(&b"256"[..], VoxelType::U8);
        let e = d.read_to_end(&mut Vec::new()).unwrap_err();
        assert!(e.to_string().contains("out of the range"), "{e}");
        let mut d = TextDecoder::new(&b"0.5 nan -inf"[..], VoxelType::F32);
        let mut out = Vec::new();
        d.read_to_end(&mut out).unwrap();
        assert_eq!(f32::from_le_bytes(out[0..4].try_into().unwrap()), 0.5);
        assert!(f32::from_le_bytes(out[4..8].try_into().unwrap()).is_nan());
        assert_eq!(
            f32::from_le_bytes(out[8..12].try_into().unwrap()),
            f32::NEG_INFINITY
        );
    }

    #[test]
    fn hex_skips_white_space() {
        let mut d = HexDecoder::new(&b"0a Ff\n1\n2"[..]);
        let mut out = Vec::new();
        d.read_to_end(&mut out).unwrap();
        assert_eq!(out, [0x0a, 0xff, 0x12]);
        let mut d = HexDecoder::new(&b"0g"[..]);
        assert!(d.read_to_end(&mut Vec::new()).is_err());
    }
}
