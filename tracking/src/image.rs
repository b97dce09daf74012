//! Decoded video frames as the vision stages take them: 8-bit RGB, and the 8-bit grey that the
//! camera-motion estimator tracks corners in.
//!
//! One owned, row-major, tightly packed layout and nothing else: every decoder we take frames from
//! (H.264, JPEG) can write it directly, the detector's letterbox reads it directly, and a stride or
//! a borrowed view would only move the same bugs around. Channel order is R, G, B — what YOLO models
//! exported by ultralytics expect — so a BGR source must be converted before it gets here.

use std::fmt;

/// Why an image could not be made from the given buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageSizeError {
    /// What the buffer should have held.
    pub expected: usize,
    /// What it held.
    pub actual: usize,
}

impl fmt::Display for ImageSizeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "image buffer holds {} bytes, its size needs {}", self.actual, self.expected)
    }
}

impl std::error::Error for ImageSizeError {}

/// An 8-bit image of `C` interleaved channels, rows top to bottom, tightly packed: the one layout
/// behind [`RgbImage`] and [`GrayImage`], which differ only in what a pixel is.
#[derive(Clone, PartialEq, Eq)]
pub struct Image<const C: usize> {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

/// An 8-bit RGB image, rows top to bottom, pixels interleaved `R, G, B`.
pub type RgbImage = Image<3>;

/// An 8-bit single-channel image, rows top to bottom.
pub type GrayImage = Image<1>;

impl<const C: usize> fmt::Debug for Image<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match C {
            1 => "GrayImage",
            3 => "RgbImage",
            _ => "Image",
        };
        write!(f, "{kind}({}×{})", self.width, self.height)
    }
}

impl<const C: usize> Image<C> {
    /// An image over `data`, which must hold exactly `C · width · height` bytes.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ImageSizeError> {
        let expected = C * width as usize * height as usize;
        if data.len() != expected {
            return Err(ImageSizeError { expected, actual: data.len() });
        }
        Ok(Image { width, height, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The bytes, row by row, channels interleaved.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    /// The bytes, writable (the size cannot change through this).
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The buffer, given back (so a per-frame stage can reuse its allocation).
    pub fn into_bytes(self) -> Vec<u8> {
        self.data
    }

    /// Where the pixel at column `x`, row `y` starts in the bytes.
    fn offset(&self, x: u32, y: u32) -> usize {
        C * (y as usize * self.width as usize + x as usize)
    }
}

impl RgbImage {
    /// An image of one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let data = rgb.iter().copied().cycle().take(3 * width as usize * height as usize).collect();
        Image { width, height, data }
    }

    /// The pixel at column `x`, row `y` (panics outside the image, like slice indexing).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = self.offset(x, y);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Sets the pixel at column `x`, row `y`.
    pub fn set_pixel(&mut self, x: u32, y: u32, rgb: [u8; 3]) {
        let i = self.offset(x, y);
        self.data[i..i + 3].copy_from_slice(&rgb);
    }

    /// Luma as OpenCV's `COLOR_RGB2GRAY` computes it (BT.601 weights 0.299, 0.587, 0.114, in the
    /// same 14-bit fixed point, so grey values agree with OpenCV's to the unit).
    pub fn to_gray(&self) -> GrayImage {
        const R: u32 = 4899; // round(0.299 · 2¹⁴)
        const G: u32 = 9617; // round(0.587 · 2¹⁴)
        const B: u32 = 1868; // round(0.114 · 2¹⁴)
        let data = self
            .data
            .chunks_exact(3)
            .map(|p| ((p[0] as u32 * R + p[1] as u32 * G + p[2] as u32 * B + (1 << 13)) >> 14) as u8)
            .collect();
        Image { width: self.width, height: self.height, data }
    }
}

impl GrayImage {
    /// The value at column `x`, row `y` (panics outside the image).
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.data[self.offset(x, y)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_of_the_wrong_size_is_refused() {
        assert_eq!(RgbImage::new(2, 2, vec![0; 11]).unwrap_err(), ImageSizeError { expected: 12, actual: 11 });
        assert!(GrayImage::new(2, 3, vec![0; 6]).is_ok());
        assert_eq!(format!("{:?} {:?}", RgbImage::filled(4, 2, [0; 3]), GrayImage::new(1, 1, vec![0]).unwrap()), "RgbImage(4×2) GrayImage(1×1)");
    }

    #[test]
    fn grey_uses_opencv_weights() {
        let mut img = RgbImage::filled(2, 1, [255, 255, 255]);
        img.set_pixel(1, 0, [255, 0, 0]);
        let g = img.to_gray();
        assert_eq!(g.get(0, 0), 255);
        // OpenCV: cvtColor([[255, 0, 0]], RGB2GRAY) = 76.
        assert_eq!(g.get(1, 0), 76);
        assert_eq!(img.pixel(1, 0), [255, 0, 0]);
    }
}
