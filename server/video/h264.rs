//! H.264 access units (Annex B) → [`RgbImage`], with Cisco's openh264 built from source.
//!
//! Colour: the decoder gives YUV 4:2:0; we convert with BT.601 coefficients and limited ("TV")
//! range, Y 16–235 and Cb/Cr 16–240. That is what FFmpeg's swscale assumes for SD/HD H.264 whose
//! VUI says nothing about colour, which is what CCTV cameras and x264 send, and what openh264's own
//! encoder writes; detectors trained on frames decoded by FFmpeg/OpenCV see the same pixels. The
//! conversion is integer fixed point (16 fractional bits), rounded, clamped.

use openh264::decoder::Decoder;
use openh264::formats::YUVSource;
use sitetwin_tracking::image::RgbImage;

use super::{VideoError, check_size};

/// A stateful H.264 decoder: feed access units in order, get pictures.
pub struct H264Decoder {
    decoder: Decoder,
}

impl H264Decoder {
    /// A decoder for a new stream.
    pub fn new() -> Result<Self, VideoError> {
        let decoder = Decoder::new().map_err(|e| VideoError::H264(format!("openh264 would not start: {e}")))?;
        Ok(H264Decoder { decoder })
    }

    /// Decodes one access unit (Annex B start codes; SPS/PPS may be included and are remembered).
    /// `Ok(None)` when the data held no picture (parameter sets only, or the decoder waits for more).
    pub fn decode(&mut self, annex_b: &[u8]) -> Result<Option<RgbImage>, VideoError> {
        let Some(yuv) = self.decoder.decode(annex_b).map_err(|e| VideoError::H264(e.to_string()))? else {
            return Ok(None);
        };
        let (width, height) = yuv.dimensions();
        check_size(width as u64, height as u64)?;
        let (y_stride, u_stride, v_stride) = yuv.strides();
        let planes = Yuv420 { y: yuv.y(), u: yuv.u(), v: yuv.v(), y_stride, u_stride, v_stride, width, height };
        planes.to_rgb_bt601_limited().map(Some)
    }
}

/// Borrowed 4:2:0 planes, chroma at half resolution in both directions (rounded up).
pub struct Yuv420<'a> {
    /// Luma, `height` rows of `y_stride` bytes.
    pub y: &'a [u8],
    /// Cb, `⌈height/2⌉` rows of `u_stride` bytes.
    pub u: &'a [u8],
    /// Cr, `⌈height/2⌉` rows of `v_stride` bytes.
    pub v: &'a [u8],
    /// Bytes per luma row.
    pub y_stride: usize,
    /// Bytes per Cb row.
    pub u_stride: usize,
    /// Bytes per Cr row.
    pub v_stride: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
}

// BT.601 limited range, ×2¹⁶: R = 1.164(Y−16) + 1.596(Cr−128), G = 1.164(Y−16) − 0.392(Cb−128)
// − 0.813(Cr−128), B = 1.164(Y−16) + 2.017(Cb−128).
const C_Y: i32 = 76_309; // 255/219
const C_RV: i32 = 104_597; // 1.402 · 255/224
const C_GU: i32 = 25_675; // 0.344136 · 255/224
const C_GV: i32 = 53_279; // 0.714136 · 255/224
const C_BU: i32 = 132_201; // 1.772 · 255/224
const HALF: i32 = 1 << 15;

impl Yuv420<'_> {
    /// RGB with BT.601 limited-range coefficients; an error if the planes are shorter than their
    /// dimensions and strides say.
    pub fn to_rgb_bt601_limited(&self) -> Result<RgbImage, VideoError> {
        let (w, h) = (self.width, self.height);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let short =
            |plane: &[u8], stride: usize, row_len: usize, rows: usize| rows > 0 && (stride < row_len || plane.len() < stride * (rows - 1) + row_len);
        if short(self.y, self.y_stride, w, h) || short(self.u, self.u_stride, cw, ch) || short(self.v, self.v_stride, cw, ch) {
            return Err(VideoError::H264("decoder gave YUV planes shorter than the picture size".into()));
        }
        let mut rgb = vec![0u8; 3 * w * h];
        for (row, out) in rgb.chunks_exact_mut(3 * w).enumerate() {
            let y_row = &self.y[row * self.y_stride..][..w];
            let u_row = &self.u[(row / 2) * self.u_stride..][..cw];
            let v_row = &self.v[(row / 2) * self.v_stride..][..cw];
            // Two pixels share one chroma sample: work in pairs (zip, no indexing, so the loop has
            // no bounds checks), then the odd last column if there is one.
            let pairs = out.chunks_exact_mut(6).zip(y_row.chunks_exact(2)).zip(u_row.iter().zip(v_row));
            for ((px, luma), (&u, &v)) in pairs {
                let chroma = Chroma::new(u, v);
                chroma.write(luma[0], &mut px[0..3]);
                chroma.write(luma[1], &mut px[3..6]);
            }
            if w % 2 == 1 {
                Chroma::new(u_row[cw - 1], v_row[cw - 1]).write(y_row[w - 1], &mut out[3 * (w - 1)..]);
            }
        }
        RgbImage::new(w as u32, h as u32, rgb).map_err(|e| VideoError::H264(e.to_string()))
    }
}

/// The chroma terms of one Cb/Cr sample, shared by the pixels it covers.
struct Chroma {
    r: i32,
    g: i32,
    b: i32,
}

impl Chroma {
    fn new(u: u8, v: u8) -> Self {
        let (u, v) = (i32::from(u) - 128, i32::from(v) - 128);
        Chroma { r: C_RV * v, g: -C_GU * u - C_GV * v, b: C_BU * u }
    }

    fn write(&self, luma: u8, px: &mut [u8]) {
        let y = (i32::from(luma) - 16) * C_Y + HALF;
        px[0] = clamp_u8((y + self.r) >> 16);
        px[1] = clamp_u8((y + self.g) >> 16);
        px[2] = clamp_u8((y + self.b) >> 16);
    }
}

fn clamp_u8(x: i32) -> u8 {
    x.clamp(0, 255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn convert_one(y: u8, u: u8, v: u8) -> [u8; 3] {
        let (ys, us, vs) = ([y; 4], [u], [v]);
        let planes = Yuv420 { y: &ys, u: &us, v: &vs, y_stride: 2, u_stride: 1, v_stride: 1, width: 2, height: 2 };
        planes.to_rgb_bt601_limited().unwrap().pixel(1, 1)
    }

    #[test]
    fn limited_range_black_white_and_primaries() {
        assert_eq!(convert_one(16, 128, 128), [0, 0, 0]);
        assert_eq!(convert_one(235, 128, 128), [255, 255, 255]);
        assert_eq!(convert_one(126, 128, 128), [128, 128, 128]);
        // BT.601 limited-range codes of the 100 % primaries (as FFmpeg's rgb→yuv writes them).
        let red = convert_one(81, 90, 240);
        let green = convert_one(145, 54, 34);
        let blue = convert_one(41, 240, 110);
        for (got, want) in [(red, [255u8, 0, 0]), (green, [0, 255, 0]), (blue, [0, 0, 255])] {
            for c in 0..3 {
                assert!((i32::from(got[c]) - i32::from(want[c])).abs() <= 2, "{got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn odd_sizes_use_the_last_chroma_sample() {
        // 3×3: chroma 2×2; the last column and row take the second sample.
        let y = [126u8; 9];
        let (u, v) = ([128u8, 128, 128, 90], [128u8, 128, 128, 240]);
        let planes = Yuv420 { y: &y, u: &u, v: &v, y_stride: 3, u_stride: 2, v_stride: 2, width: 3, height: 3 };
        let image = planes.to_rgb_bt601_limited().unwrap();
        assert_eq!(image.pixel(0, 0), [128, 128, 128]);
        assert_eq!(image.pixel(1, 1), [128, 128, 128]);
        // Cb 90, Cr 240 on mid grey: R saturates, B = 128 − 2.017·38 ≈ 51.
        let corner = image.pixel(2, 2);
        assert!(corner[0] == 255 && (corner[2] as i32 - 51).abs() <= 1, "{corner:?}");
        assert_eq!(image.pixel(2, 0), [128, 128, 128]);
    }

    #[test]
    fn short_planes_are_an_error() {
        let planes = Yuv420 { y: &[0; 3], u: &[0], v: &[0], y_stride: 2, u_stride: 1, v_stride: 1, width: 2, height: 2 };
        assert!(planes.to_rgb_bt601_limited().is_err());
    }

    #[test]
    fn garbage_is_an_error_or_no_picture_never_a_panic() {
        let mut decoder = H264Decoder::new().unwrap();
        let garbage: Vec<u8> = [0, 0, 0, 1, 0x65].into_iter().chain((0..4000u32).map(|i| (i * 7919 % 251) as u8)).collect();
        assert!(!matches!(decoder.decode(&garbage), Ok(Some(_))));
    }

    #[test]
    fn openh264_round_trip_keeps_colours() {
        use openh264::encoder::Encoder;
        use openh264::formats::{RgbSliceU8, YUVBuffer};
        let (w, h) = (64usize, 48usize);
        let mut rgb = vec![0u8; 3 * w * h];
        for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
            let (x, y) = (i % w, i / w);
            px.copy_from_slice(if x < 32 && y < 24 { &[220, 40, 40] } else { &[30, 30, 160] });
        }
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (w, h)));
        let mut encoder = Encoder::new().unwrap();
        let bitstream = encoder.encode(&yuv).unwrap().to_vec();
        let mut decoder = H264Decoder::new().unwrap();
        let image = decoder.decode(&bitstream).unwrap().expect("a picture");
        assert_eq!((image.width(), image.height()), (64, 48));
        for (x, y, want) in [(8, 8, [220u8, 40, 40]), (50, 40, [30, 30, 160])] {
            let got = image.pixel(x, y);
            for c in 0..3 {
                assert!((i32::from(got[c]) - i32::from(want[c])).abs() <= 8, "({x},{y}) {got:?} vs {want:?}");
            }
        }
    }
}
