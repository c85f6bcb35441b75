//! `yarp::sig::Image` on the wire: a 60-byte header that reads as the Bottle
//! `[mat] [rgb] (depth imgSize quantum width height) {blob}`, then the pixels,
//! each row padded to a multiple of `quantum` bytes.

use bytes::{BufMut, BytesMut};

use crate::bottle::{tag, vocab};
use crate::error::{Result, WireError};

pub const HEADER_LEN: usize = 60;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelCode {
    Rgb,
    Bgr,
    Rgba,
    Mono,
}

impl PixelCode {
    pub fn vocab(self) -> u32 {
        vocab(self.name())
    }

    pub fn name(self) -> &'static str {
        match self {
            PixelCode::Rgb => "rgb",
            PixelCode::Bgr => "bgr",
            PixelCode::Rgba => "rgba",
            PixelCode::Mono => "mono",
        }
    }

    pub fn from_vocab(v: u32) -> Option<Self> {
        [PixelCode::Rgb, PixelCode::Bgr, PixelCode::Rgba, PixelCode::Mono].into_iter().find(|p| p.vocab() == v)
    }

    /// Bytes a pixel.
    pub fn depth(self) -> usize {
        match self {
            PixelCode::Rgb | PixelCode::Bgr => 3,
            PixelCode::Rgba => 4,
            PixelCode::Mono => 1,
        }
    }
}

/// What the header says of the pixels that follow it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageHeader {
    pub code: PixelCode,
    pub width: usize,
    pub height: usize,
    /// Rows are padded to a multiple of this many bytes (1: no padding).
    pub quantum: usize,
}

impl ImageHeader {
    /// Bytes a row, padding included.
    pub fn row_bytes(&self) -> usize {
        let raw = self.width * self.code.depth();
        raw.div_ceil(self.quantum) * self.quantum
    }

    /// Bytes of pixel data after the header.
    pub fn image_bytes(&self) -> usize {
        self.row_bytes() * self.height
    }

    pub fn encode(&self, out: &mut BytesMut) {
        out.put_i32_le(tag::LIST);
        out.put_i32_le(4);
        out.put_i32_le(tag::VOCAB32);
        out.put_u32_le(vocab("mat"));
        out.put_i32_le(tag::VOCAB32);
        out.put_u32_le(self.code.vocab());
        out.put_i32_le(tag::LIST | tag::INT32);
        out.put_i32_le(5);
        out.put_i32_le(self.code.depth() as i32);
        out.put_i32_le(self.image_bytes() as i32);
        out.put_i32_le(self.quantum as i32);
        out.put_i32_le(self.width as i32);
        out.put_i32_le(self.height as i32);
        out.put_i32_le(tag::BLOB);
        out.put_i32_le(self.image_bytes() as i32);
    }

    /// Parses a header and checks it against itself and `max_bytes`: the size it
    /// claims must be what width, height, depth and quantum give.
    pub fn decode(bytes: &[u8], max_bytes: usize) -> Result<Self> {
        if bytes.len() < HEADER_LEN {
            return Err(WireError::Truncated { what: "image header", need: HEADER_LEN - bytes.len() });
        }
        let word = |i: usize| i32::from_le_bytes([bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]]);
        let bad = |detail: String| WireError::Malformed { what: "image header", detail };
        let expect = [(0, tag::LIST), (1, 4), (2, tag::VOCAB32), (4, tag::VOCAB32), (6, tag::LIST | tag::INT32), (7, 5), (13, tag::BLOB)];
        for (i, want) in expect {
            if word(i) != want {
                return Err(bad(format!("word {i} is {:#x}, expected {want:#x}", word(i))));
            }
        }
        if word(3) as u32 != vocab("mat") {
            return Err(bad(format!("not an image: [{}]", crate::bottle::vocab_str(word(3) as u32))));
        }
        let code =
            PixelCode::from_vocab(word(5) as u32).ok_or_else(|| bad(format!("unsupported pixel code [{}]", crate::bottle::vocab_str(word(5) as u32))))?;
        let (depth, size, width, height, blob) = (word(8), word(9), word(11), word(12), word(14));
        // Only the low half of the quantum word is the quantum.
        let quantum = (word(10) & 0xffff) as usize;
        if depth as usize != code.depth() {
            return Err(bad(format!("depth {depth} for [{}]", code.name())));
        }
        if width <= 0 || height <= 0 || quantum == 0 {
            return Err(bad(format!("width {width}, height {height}, quantum {quantum}")));
        }
        let header = ImageHeader { code, width: width as usize, height: height as usize, quantum };
        // In u128 the product of two i32s, a depth and a quantum cannot overflow.
        let q = quantum as u128;
        let want = (width as u128 * code.depth() as u128).div_ceil(q) * q * height as u128;
        if want > max_bytes as u128 {
            return Err(WireError::TooLong { what: "image", len: u64::try_from(want).unwrap_or(u64::MAX), limit: max_bytes as u64 });
        }
        let want = want as u64;
        if size as u64 != want || blob as u64 != want {
            return Err(bad(format!("size {size} and blob {blob} disagree with {width}x{height} [{}] quantum {quantum} ({want} bytes)", code.name())));
        }
        Ok(header)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trips_and_has_yarps_layout() {
        let h = ImageHeader { code: PixelCode::Rgb, width: 640, height: 480, quantum: 8 };
        let mut out = BytesMut::new();
        h.encode(&mut out);
        assert_eq!(out.len(), HEADER_LEN);
        assert_eq!(&out[..8], &[0, 1, 0, 0, 4, 0, 0, 0]);
        assert_eq!(h.image_bytes(), 921_600);
        assert_eq!(ImageHeader::decode(&out, 64 << 20).unwrap(), h);
    }

    #[test]
    fn rows_are_padded_to_the_quantum() {
        let h = ImageHeader { code: PixelCode::Rgb, width: 5, height: 2, quantum: 8 };
        assert_eq!(h.row_bytes(), 16);
        assert_eq!(h.image_bytes(), 32);
    }

    #[test]
    fn headers_that_disagree_with_themselves_are_refused() {
        let h = ImageHeader { code: PixelCode::Mono, width: 10, height: 10, quantum: 1 };
        let mut out = BytesMut::new();
        h.encode(&mut out);
        let mut lie = out.to_vec();
        lie[36..40].copy_from_slice(&99i32.to_le_bytes());
        assert!(ImageHeader::decode(&lie, 1 << 20).is_err());
        let mut huge = out.to_vec();
        huge[44..48].copy_from_slice(&100_000i32.to_le_bytes());
        huge[48..52].copy_from_slice(&100_000i32.to_le_bytes());
        assert!(matches!(ImageHeader::decode(&huge, 64 << 20), Err(WireError::TooLong { .. })));
        // a geometry whose size passes u64 (rgba rows rounded up to a quantum of 65521): no overflow
        let mut most = out.to_vec();
        most[20..24].copy_from_slice(&vocab("rgba").to_le_bytes());
        most[32..36].copy_from_slice(&4i32.to_le_bytes());
        most[40..44].copy_from_slice(&65521i32.to_le_bytes());
        most[44..48].copy_from_slice(&i32::MAX.to_le_bytes());
        most[48..52].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(matches!(ImageHeader::decode(&most, usize::MAX), Err(WireError::TooLong { .. })));
        assert!(matches!(ImageHeader::decode(&out[..20], 1 << 20), Err(WireError::Truncated { .. })));
        let mut code = out.to_vec();
        code[20..24].copy_from_slice(&vocab("yuv").to_le_bytes());
        assert!(ImageHeader::decode(&code, 1 << 20).is_err());
        // the high half of the quantum word is not the quantum
        let mut high = out.to_vec();
        high[40..44].copy_from_slice(&(1i32 | (1 << 16)).to_le_bytes());
        assert_eq!(ImageHeader::decode(&high, 1 << 20).unwrap(), h);
    }
}
