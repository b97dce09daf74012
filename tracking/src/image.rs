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

/// An 8-bit RGB image, rows top to bottom, pixels interleaved `R, G, B`.
#[derive(Clone, PartialEq, Eq)]
pub struct RgbImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl fmt::Debug for RgbImage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "RgbImage({}×{})", self.width, self.height)
    }
}

impl RgbImage {
    /// An image over `data`, which must hold exactly `3 · width · height` bytes.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ImageSizeError> {
        let expected = 3 * width as usize * height as usize;
        if data.len() != expected {
            return Err(ImageSizeError { expected, actual: data.len() });
        }
        Ok(RgbImage { width, height, data })
    }

    /// An image of one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let data = rgb.iter().copied().cycle().take(3 * width as usize * height as usize).collect();
        RgbImage { width, height, data }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The interleaved bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    /// The interleaved bytes, writable.
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The buffer, given back.
    pub fn into_bytes(self) -> Vec<u8> {
        self.data
    }

    /// The pixel at column `x`, row `y` (panics outside the image, like slice indexing).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Sets the pixel at column `x`, row `y`.
    pub fn set_pixel(&mut self, x: u32, y: u32, rgb: [u8; 3]) {
        let i = 3 * (y as usize * self.width as usize + x as usize);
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
        GrayImage { width: self.width, height: self.height, data }
    }
}

/// An 8-bit single-channel image, rows top to bottom.
#[derive(Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "GrayImage({}×{})", self.width, self.height)
    }
}

impl GrayImage {
    /// An image over `data`, which must hold exactly `width · height` bytes.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ImageSizeError> {
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(ImageSizeError { expected, actual: data.len() });
        }
        Ok(GrayImage { width, height, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The bytes, row by row.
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

    /// The value at column `x`, row `y` (panics outside the image).
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.data[y as usize * self.width as usize + x as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_of_the_wrong_size_is_refused() {
        assert_eq!(RgbImage::new(2, 2, vec![0; 11]).unwrap_err(), ImageSizeError { expected: 12, actual: 11 });
        assert!(GrayImage::new(2, 3, vec![0; 6]).is_ok());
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
