//! Letterboxing a frame into the model's input as ultralytics does, and mapping the model's boxes
//! and keypoints back into the frame.
//!
//! A YOLO model sees the frame scaled by `r = min(H_in / h, W_in / w)` (up or down), centred, with
//! grey (114) bars. Everything is reproduced from ultralytics' `LetterBox` and `scale_boxes`,
//! including their rounding, because a half-pixel shift of the pad moves every box by half a pixel:
//! - resized size `round(w·r) × round(h·r)` with ties to even (Python's `round`);
//! - pads `left = round(dw/2 − 0.1)`, `right = round(dw/2 + 0.1)` (an odd total puts the extra
//!   pixel right / bottom), the same integers subtracted on the way back, then divided by `r` (not
//!   by the realised ratio `round(w·r)/w`), then clipped to `[0, w] × [0, h]`;
//! - the resize is OpenCV's `INTER_LINEAR` on 8-bit pixels: half-pixel centres
//!   (`src = (dst + 0.5)·scale − 0.5`), edge pixels replicated, and OpenCV's fixed-point arithmetic
//!   (11-bit weights, its SIMD rounding of the vertical pass), so the bytes the model sees are the
//!   bytes `cv2.resize` gives (`tests/detector_vs_numpy.rs` checks this), and then `/255` as f32.

use crate::detection::BBox;
use crate::image::RgbImage;

/// The grey ultralytics pads with.
pub const PAD_VALUE: u8 = 114;

/// OpenCV's `INTER_RESIZE_COEF_BITS`: interpolation weights are integers out of 2¹¹.
const COEF_BITS: u32 = 11;
const COEF_SCALE: f32 = (1 << COEF_BITS) as f32;

/// Where a frame lands in the model input: the scale and the integer pads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Frame width in pixels.
    pub frame_width: u32,
    /// Frame height in pixels.
    pub frame_height: u32,
    /// Model input width.
    pub input_width: u32,
    /// Model input height.
    pub input_height: u32,
    /// `min(input_height / frame_height, input_width / frame_width)`.
    pub scale: f64,
    /// Width of the resized frame inside the input.
    pub resized_width: u32,
    /// Height of the resized frame inside the input.
    pub resized_height: u32,
    /// Grey columns on the left.
    pub pad_left: u32,
    /// Grey rows on top.
    pub pad_top: u32,
}

impl Letterbox {
    /// The geometry for a `frame_width × frame_height` frame in an `input_width × input_height`
    /// input. `None` when either size is zero.
    pub fn new(frame_width: u32, frame_height: u32, input_width: u32, input_height: u32) -> Option<Self> {
        if frame_width == 0 || frame_height == 0 || input_width == 0 || input_height == 0 {
            return None;
        }
        let scale = (input_height as f64 / frame_height as f64).min(input_width as f64 / frame_width as f64);
        // Python's round() ties to even; clamp guards against a 1-pixel overshoot from f64 error.
        let resized_width = ((frame_width as f64 * scale).round_ties_even() as u32).clamp(1, input_width);
        let resized_height = ((frame_height as f64 * scale).round_ties_even() as u32).clamp(1, input_height);
        let half_dw = (input_width - resized_width) as f64 / 2.0;
        let half_dh = (input_height - resized_height) as f64 / 2.0;
        Some(Letterbox {
            frame_width,
            frame_height,
            input_width,
            input_height,
            scale,
            resized_width,
            resized_height,
            pad_left: (half_dw - 0.1).round_ties_even() as u32,
            pad_top: (half_dh - 0.1).round_ties_even() as u32,
        })
    }

    /// A frame point `(x, y)` (continuous coordinates, 0 at the top-left pixel's outer corner) in
    /// input pixels.
    pub fn frame_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        (x * self.scale + self.pad_left as f64, y * self.scale + self.pad_top as f64)
    }

    /// An input point back in the frame, clipped to `[0, width] × [0, height]` as ultralytics clips.
    pub fn input_to_frame(&self, x: f64, y: f64) -> (f64, f64) {
        let fx = (x - self.pad_left as f64) / self.scale;
        let fy = (y - self.pad_top as f64) / self.scale;
        (fx.clamp(0.0, self.frame_width as f64), fy.clamp(0.0, self.frame_height as f64))
    }

    /// A box `[x1, y1, x2, y2]` in input pixels back in the frame, clipped.
    pub fn box_to_frame(&self, xyxy: [f32; 4]) -> BBox {
        let (x1, y1) = self.input_to_frame(xyxy[0] as f64, xyxy[1] as f64);
        let (x2, y2) = self.input_to_frame(xyxy[2] as f64, xyxy[3] as f64);
        BBox { x1, y1, x2, y2 }
    }

    /// The letterboxed input as interleaved RGB bytes (`input_width × input_height`).
    pub fn apply(&self, frame: &RgbImage) -> Vec<u8> {
        let resized = resize_linear(frame, self.resized_width, self.resized_height);
        let (iw, ih) = (self.input_width as usize, self.input_height as usize);
        let mut out = vec![PAD_VALUE; 3 * iw * ih];
        let row_bytes = 3 * self.resized_width as usize;
        for (y, row) in resized.as_bytes().chunks_exact(row_bytes).enumerate() {
            let start = 3 * ((y + self.pad_top as usize) * iw + self.pad_left as usize);
            out[start..start + row_bytes].copy_from_slice(row);
        }
        out
    }
}

/// Interleaved RGB bytes into planar `R, G, B` f32 in `[0, 1]` (one image of an NCHW tensor).
/// `out` holds `3 · pixels` values.
pub fn rgb_to_planar(rgb: &[u8], out: &mut [f32], mean: [f32; 3], std: [f32; 3]) {
    let pixels = rgb.len() / 3;
    debug_assert_eq!(out.len(), 3 * pixels);
    let (r, rest) = out.split_at_mut(pixels);
    let (g, b) = rest.split_at_mut(pixels);
    for (i, p) in rgb.chunks_exact(3).enumerate() {
        r[i] = (p[0] as f32 / 255.0 - mean[0]) / std[0];
        g[i] = (p[1] as f32 / 255.0 - mean[1]) / std[1];
        b[i] = (p[2] as f32 / 255.0 - mean[2]) / std[2];
    }
}

/// One output coordinate's source index pair and fixed-point weights.
#[derive(Clone, Copy)]
struct Tap {
    first: usize,
    second: usize,
    w_first: i32,
    w_second: i32,
}

/// OpenCV's linear taps for `dst` outputs from `src` inputs (`resize.cpp`, `INTER_LINEAR`).
/// Columns and rows treat the edges differently there, and the rounding shows it: a column left
/// or right of the image takes the edge pixel with weight 1 (`fx = 0`), a row above or below keeps
/// its fractional weights on two copies of the edge row (`clip(sy)`, `clip(sy + 1)`).
fn taps(src: u32, dst: u32, axis: Axis) -> Vec<Tap> {
    // OpenCV: inv_scale = dst/src, then scale = 1/inv_scale, both in double.
    let scale = 1.0 / (dst as f64 / src as f64);
    let last = src as i64 - 1;
    (0..dst)
        .map(|d| {
            let mut f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let floor = f.floor();
            f -= floor;
            let mut s = floor as i64;
            if axis == Axis::Columns {
                if s < 0 {
                    s = 0;
                    f = 0.0;
                }
                if s >= last {
                    s = last;
                    f = 0.0;
                }
            }
            // saturate_cast<short>(float) rounds half to even, as cvRound does.
            let w_first = ((1.0 - f) * COEF_SCALE).round_ties_even() as i32;
            let w_second = (f * COEF_SCALE).round_ties_even() as i32;
            Tap { first: s.clamp(0, last) as usize, second: (s + 1).clamp(0, last) as usize, w_first, w_second }
        })
        .collect()
}

/// Which way [`taps`] interpolates.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Axis {
    Columns,
    Rows,
}

/// `cv2.resize(src, (width, height), interpolation=cv2.INTER_LINEAR)` on 8-bit RGB.
pub fn resize_linear(src: &RgbImage, width: u32, height: u32) -> RgbImage {
    if src.width() == width && src.height() == height {
        return src.clone();
    }
    if src.width() == 0 || src.height() == 0 || width == 0 || height == 0 {
        return RgbImage::filled(width, height, [0; 3]);
    }
    let xs = taps(src.width(), width, Axis::Columns);
    let ys = taps(src.height(), height, Axis::Rows);
    let (sw, dw) = (src.width() as usize, width as usize);
    let bytes = src.as_bytes();
    // Horizontal pass of one source row into fixed-point values scaled by 2¹¹.
    let horizontal = |row: usize, out: &mut [i32]| {
        let line = &bytes[3 * sw * row..3 * sw * (row + 1)];
        for (px, t) in out.chunks_exact_mut(3).zip(&xs) {
            let (a, b) = (&line[3 * t.first..3 * t.first + 3], &line[3 * t.second..3 * t.second + 3]);
            for c in 0..3 {
                px[c] = a[c] as i32 * t.w_first + b[c] as i32 * t.w_second;
            }
        }
    };
    let mut upper = vec![0i32; 3 * dw];
    let mut lower = vec![0i32; 3 * dw];
    let mut cached = (usize::MAX, usize::MAX);
    let mut data = vec![0u8; 3 * dw * height as usize];
    for (dy, t) in ys.iter().enumerate() {
        if cached.0 != t.first {
            if cached.1 == t.first {
                std::mem::swap(&mut upper, &mut lower);
            } else {
                horizontal(t.first, &mut upper);
            }
        }
        if cached.1 != t.second || cached.0 != t.first {
            horizontal(t.second, &mut lower);
        }
        cached = (t.first, t.second);
        vertical(&upper, &lower, t.w_first, t.w_second, &mut data[3 * dw * dy..3 * dw * (dy + 1)]);
    }
    RgbImage::new(width, height, data).expect("the buffer is sized for width × height")
}

/// OpenCV's vertical pass for 8-bit output (`VResizeLinearVec_32s8u` then the scalar tail): the
/// SIMD lanes compute `((a>>4)·b0 >> 16) + ((c>>4)·b1 >> 16)` rounded by `(+2) >> 2`, the last few
/// values `(a·b0 + c·b1 + 2²¹) >> 22`. The split is SSE's (16 bytes, then 8 while more than 8 remain),
/// the baseline opencv-python's x86-64 wheels are built for; the two roundings differ by at most 1.
fn vertical(upper: &[i32], lower: &[i32], b0: i32, b1: i32, out: &mut [u8]) {
    let n = out.len();
    let mut simd_end = 0;
    while simd_end + 16 <= n {
        simd_end += 16;
    }
    while simd_end + 8 < n {
        simd_end += 8;
    }
    for x in 0..simd_end {
        let v = (((upper[x] >> 4) * b0) >> 16) + (((lower[x] >> 4) * b1) >> 16);
        out[x] = ((v + 2) >> 2).clamp(0, 255) as u8;
    }
    for x in simd_end..n {
        out[x] = ((upper[x] * b0 + lower[x] * b1 + (1 << 21)) >> 22).clamp(0, 255) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hd_frame_is_halved_and_centred_with_ultralytics_pads() {
        let lb = Letterbox::new(1280, 720, 640, 640).unwrap();
        assert_eq!((lb.scale, lb.resized_width, lb.resized_height), (0.5, 640, 360));
        assert_eq!((lb.pad_left, lb.pad_top), (0, 140));
        // An odd total pad: ultralytics puts the smaller half on top (round(0.5 - 0.1) = 0).
        let lb = Letterbox::new(640, 639, 640, 640).unwrap();
        assert_eq!((lb.resized_height, lb.pad_top), (639, 0));
        let lb = Letterbox::new(480, 640, 640, 640).unwrap();
        assert_eq!((lb.resized_width, lb.pad_left, lb.pad_top), (480, 80, 0));
        assert!(Letterbox::new(0, 10, 640, 640).is_none());
    }

    #[test]
    fn points_round_trip_through_the_input() {
        for (w, h) in [(1280, 720), (480, 640), (333, 777), (64, 48)] {
            let lb = Letterbox::new(w, h, 640, 640).unwrap();
            for (x, y) in [(0.0, 0.0), (w as f64, h as f64), (w as f64 * 0.3, h as f64 * 0.7)] {
                let (ix, iy) = lb.frame_to_input(x, y);
                assert!((0.0..=640.0).contains(&ix) && (0.0..=640.0).contains(&iy));
                let (bx, by) = lb.input_to_frame(ix, iy);
                assert!((bx - x).abs() < 1e-9 && (by - y).abs() < 1e-9, "{w}×{h}: ({x}, {y}) → ({bx}, {by})");
            }
            // Points in the grey bars clip to the frame's edge.
            assert_eq!(lb.input_to_frame(-5.0, 700.0), (0.0, h as f64));
        }
    }

    #[test]
    fn the_resized_frame_sits_between_the_bars() {
        let frame = RgbImage::filled(100, 50, [200, 10, 20]);
        let lb = Letterbox::new(100, 50, 64, 64).unwrap();
        let input = lb.apply(&frame);
        assert_eq!((lb.resized_width, lb.resized_height, lb.pad_top), (64, 32, 16));
        let at = |x: usize, y: usize| &input[3 * (y * 64 + x)..3 * (y * 64 + x) + 3];
        assert_eq!(at(10, 15), [PAD_VALUE; 3]);
        assert_eq!(at(10, 16), [200, 10, 20]);
        assert_eq!(at(63, 47), [200, 10, 20]);
        assert_eq!(at(0, 48), [PAD_VALUE; 3]);
    }

    #[test]
    fn linear_resize_uses_half_pixel_centres() {
        // Two columns 0 and 200 upscaled to four: centres at source x = -0.25, 0.25, 0.75, 1.25,
        // so OpenCV gives 0, 50, 150, 200 (replicated edges, weights 3/4 : 1/4).
        let mut src = RgbImage::filled(2, 1, [0; 3]);
        src.set_pixel(1, 0, [200, 200, 200]);
        let up = resize_linear(&src, 4, 1);
        let row: Vec<u8> = (0..4).map(|x| up.pixel(x, 0)[0]).collect();
        assert_eq!(row, [0, 50, 150, 200]);
        // Halving averages 2×2 blocks, rounding half up, as cv2.resize does.
        let mut src = RgbImage::filled(2, 2, [0; 3]);
        src.set_pixel(0, 0, [1, 2, 255]);
        assert_eq!(resize_linear(&src, 1, 1).pixel(0, 0), [0, 1, 64]);
    }

    #[test]
    fn planar_conversion_scales_and_splits_channels() {
        let mut out = [0.0f32; 6];
        rgb_to_planar(&[255, 0, 51, 0, 255, 102], &mut out, [0.0; 3], [1.0; 3]);
        assert_eq!(out, [1.0, 0.0, 0.0, 1.0, 0.2, 0.4]);
    }
}
