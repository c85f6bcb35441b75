//! A borrowed image: pixels in memory someone else owns (a shared-memory frame,
//! a YARP image), with its geometry checked once.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    Rgb8,
    Bgr8,
    Mono8,
}

impl Layout {
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Layout::Rgb8 | Layout::Bgr8 => 3,
            Layout::Mono8 => 1,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("image of {width}x{height}: a side is zero or too large")]
    Size { width: usize, height: usize },
    #[error("stride {stride} is less than a row of {row} bytes")]
    Stride { stride: usize, row: usize },
    #[error("{height} rows of stride {stride} need {need} bytes, the buffer holds {have}")]
    Short { height: usize, stride: usize, need: usize, have: usize },
}

#[derive(Clone, Copy, Debug)]
pub struct ImageView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    layout: Layout,
}

/// Longest side accepted, so that pixel coordinates fit the tracker's `u16` runs.
pub const MAX_SIDE: usize = u16::MAX as usize;

impl<'a> ImageView<'a> {
    /// `stride` is the bytes from one row's start to the next; the last row may
    /// end without its padding.
    pub fn new(data: &'a [u8], width: usize, height: usize, stride: usize, layout: Layout) -> Result<Self, ImageError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(ImageError::Size { width, height });
        }
        let row = width * layout.bytes_per_pixel();
        if stride < row {
            return Err(ImageError::Stride { stride, row });
        }
        let need = stride * (height - 1) + row;
        if data.len() < need {
            return Err(ImageError::Short { height, stride, need, have: data.len() });
        }
        Ok(ImageView { data, width, height, stride, layout })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Row `y`'s pixel bytes, without padding.
    pub fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride;
        &self.data[start..start + self.width * self.layout.bytes_per_pixel()]
    }

    /// Pixels `x0..x1` of rows `y0..y1` (none empty) as one slice, from the first
    /// row's `x0` to the last row's `x1`: row `y0 + r` starts at `r * stride()`.
    pub fn rows(&self, x0: usize, x1: usize, y0: usize, y1: usize) -> &'a [u8] {
        let bpp = self.layout.bytes_per_pixel();
        &self.data[y0 * self.stride + x0 * bpp..(y1 - 1) * self.stride + x1 * bpp]
    }

    pub fn stride(&self) -> usize {
        self.stride
    }
}
