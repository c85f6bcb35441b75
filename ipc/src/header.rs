//! The header every frame carries beside its pixels, and the checks a
//! subscriber makes before it trusts them.

use iceoryx2::prelude::ZeroCopySend;

/// The layout of [`FrameHeader`]; a subscriber drops frames of any other.
pub const VERSION: u32 = 1;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    Rgb8 = 1,
    Bgr8 = 2,
    Rgba8 = 3,
    Mono8 = 4,
}

impl PixelFormat {
    pub fn from_code(code: u32) -> Option<Self> {
        [Self::Rgb8, Self::Bgr8, Self::Rgba8, Self::Mono8].into_iter().find(|f| *f as u32 == code)
    }

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 => 4,
            Self::Mono8 => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb8",
            Self::Bgr8 => "bgr8",
            Self::Rgba8 => "rgba8",
            Self::Mono8 => "mono8",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        [Self::Rgb8, Self::Bgr8, Self::Rgba8, Self::Mono8].into_iter().find(|f| f.name() == name)
    }
}

/// What a camera says about one frame. `stride` is the bytes from one row's
/// start to the next (at least `width × bytes per pixel`); the payload holds
/// `stride × height` bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct FrameHeader {
    pub version: u32,
    pub width: u32,
    pub height: u32,
    pub stride: u32,
    /// A [`PixelFormat`] code.
    pub format: u32,
    pub camera: u32,
    pub sequence: u64,
    /// Capture time, nanoseconds of CLOCK_MONOTONIC (the same clock in every process of the host).
    pub capture_ns: u64,
}

/// The widest and tallest frame accepted, in pixels (a 16K sensor fits).
pub const MAX_SIDE: u32 = 16_384;

/// Why a frame was not trusted.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BadFrame {
    #[error("header version {0}, expected {VERSION}")]
    Version(u32),
    #[error("unknown pixel format code {0}")]
    Format(u32),
    #[error("stride {stride} is less than {width} pixels of {bpp} bytes")]
    Stride { stride: u32, width: u32, bpp: usize },
    #[error("the header describes {expected} bytes, the payload holds {actual}")]
    Length { expected: u64, actual: usize },
    #[error("{width}x{height} pixels: width and height must be 1 to {MAX_SIDE}")]
    Size { width: u32, height: u32 },
}

impl FrameHeader {
    /// A header for a frame of this geometry (tightly packed rows when `stride` is `None`).
    pub fn new(width: u32, height: u32, stride: Option<u32>, format: PixelFormat, camera: u32) -> Self {
        let stride = stride.unwrap_or(width.saturating_mul(format.bytes_per_pixel() as u32));
        FrameHeader { version: VERSION, width, height, stride, format: format as u32, camera, sequence: 0, capture_ns: 0 }
    }

    /// Bytes of pixels the header describes.
    pub fn payload_len(&self) -> u64 {
        u64::from(self.stride) * u64::from(self.height)
    }

    /// Checks the header against itself and against the payload it came with.
    pub fn check(&self, payload_len: usize) -> Result<PixelFormat, BadFrame> {
        if self.version != VERSION {
            return Err(BadFrame::Version(self.version));
        }
        let format = PixelFormat::from_code(self.format).ok_or(BadFrame::Format(self.format))?;
        if !(1..=MAX_SIDE).contains(&self.width) || !(1..=MAX_SIDE).contains(&self.height) {
            return Err(BadFrame::Size { width: self.width, height: self.height });
        }
        let bpp = format.bytes_per_pixel();
        if u64::from(self.stride) < u64::from(self.width) * bpp as u64 {
            return Err(BadFrame::Stride { stride: self.stride, width: self.width, bpp });
        }
        if self.payload_len() != payload_len as u64 {
            return Err(BadFrame::Length { expected: self.payload_len(), actual: payload_len });
        }
        Ok(format)
    }
}

/// Now on CLOCK_MONOTONIC, in nanoseconds, as [`FrameHeader::capture_ns`] counts.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_good_header_passes_and_every_bad_one_says_why() {
        let h = FrameHeader::new(640, 480, None, PixelFormat::Rgb8, 0);
        assert_eq!(h.check(640 * 480 * 3), Ok(PixelFormat::Rgb8));
        let padded = FrameHeader::new(5, 2, Some(16), PixelFormat::Mono8, 0);
        assert_eq!(padded.check(32), Ok(PixelFormat::Mono8));
        assert_eq!(h.check(10), Err(BadFrame::Length { expected: 640 * 480 * 3, actual: 10 }));
        assert_eq!(FrameHeader { version: 9, ..h }.check(640 * 480 * 3), Err(BadFrame::Version(9)));
        assert_eq!(FrameHeader { format: 77, ..h }.check(640 * 480 * 3), Err(BadFrame::Format(77)));
        assert!(matches!(FrameHeader { stride: 100, ..h }.check(48_000), Err(BadFrame::Stride { .. })));
        // sizes that overflow 32 bits are compared in 64
        let huge = FrameHeader { stride: u32::MAX, height: MAX_SIDE, ..h };
        assert!(matches!(huge.check(0), Err(BadFrame::Length { .. })));
        // no frame without pixels, none past the largest sensor
        for (w, h2) in [(0, 480), (640, 0), (MAX_SIDE + 1, 480), (100_000, 100_000), (u32::MAX, 1)] {
            let bad = FrameHeader::new(w, h2, None, PixelFormat::Rgb8, 0);
            assert_eq!(bad.check(bad.payload_len() as usize), Err(BadFrame::Size { width: w, height: h2 }));
        }
    }
}
