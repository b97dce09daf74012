//! JPEG → [`RgbImage`], for MJPEG streams and frames pushed by cameras.
//!
//! zune-jpeg decodes a truncated file without complaint (the missing rows come out grey), which
//! would hand the detector half a picture. So a JPEG must end with its EOI marker (trailing padding
//! that some cameras add is allowed) and decode in strict mode; the size is checked from the header
//! before any pixel buffer is allocated.

use sitetwin_tracking::image::RgbImage;
use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

use super::{MAX_PIXELS, VideoError, check_size};

/// Decodes a baseline or progressive JPEG to RGB. Truncated data, garbage, and pictures over
/// [`MAX_PIXELS`] are errors.
pub fn decode_jpeg(bytes: &[u8]) -> Result<RgbImage, VideoError> {
    if bytes.len() < 4 || bytes[0..2] != [0xFF, 0xD8] {
        return Err(VideoError::Jpeg("not a JPEG (no start-of-image marker)".into()));
    }
    if !ends_with_eoi(bytes) {
        return Err(VideoError::Jpeg("truncated (no end-of-image marker)".into()));
    }
    // zune's own limits are per side; ours is on the pixel count, checked below from the header.
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_strict_mode(true)
        .set_max_width(MAX_PIXELS as usize)
        .set_max_height(MAX_PIXELS as usize);
    let mut decoder = JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    decoder.decode_headers().map_err(|e| VideoError::Jpeg(e.to_string()))?;
    let info = decoder.info().ok_or_else(|| VideoError::Jpeg("no frame header".into()))?;
    let (width, height) = (u32::from(info.width), u32::from(info.height));
    check_size(width.into(), height.into())?;
    let pixels = decoder.decode().map_err(|e| VideoError::Jpeg(e.to_string()))?;
    RgbImage::new(width, height, pixels).map_err(|e| VideoError::Jpeg(format!("decoder gave a wrong-sized buffer: {e}")))
}

/// Whether the last marker is EOI (`FF D9`), allowing up to 64 bytes of trailing padding
/// (zeros, CR/LF) after it.
fn ends_with_eoi(bytes: &[u8]) -> bool {
    let tail_start = bytes.len().saturating_sub(66);
    let tail = &bytes[tail_start..];
    match tail.windows(2).rposition(|w| w == [0xFF, 0xD9]) {
        Some(i) => tail[i + 2..].iter().all(|&b| matches!(b, 0 | b'\r' | b'\n' | b' ')),
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn garbage_and_empty_are_errors() {
        assert!(decode_jpeg(b"").is_err());
        assert!(decode_jpeg(b"hello world, not a jpeg").is_err());
        assert!(decode_jpeg(&[0xFF, 0xD8, 0xFF, 0xD9]).is_err());
        let mut noise = vec![0xFF, 0xD8];
        noise.extend((0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8));
        noise.extend([0xFF, 0xD9]);
        assert!(decode_jpeg(&noise).is_err());
    }

    #[test]
    fn eoi_with_padding_is_accepted_without_it_refused() {
        assert!(ends_with_eoi(&[0xFF, 0xD8, 1, 2, 0xFF, 0xD9]));
        assert!(ends_with_eoi(&[0xFF, 0xD8, 1, 2, 0xFF, 0xD9, b'\r', b'\n', 0]));
        assert!(!ends_with_eoi(&[0xFF, 0xD8, 1, 2, 0xFF, 0xD9, 7]));
        assert!(!ends_with_eoi(&[0xFF, 0xD8, 1, 2, 3]));
    }
}
