//! Camera motion from the video itself, as BoT-SORT's `sparseOptFlow` GMC measures it: corners of
//! the previous frame, followed into the current frame by pyramidal Lucas–Kanade, and a robust
//! rotation + scale + translation through the pairs.
//!
//! Per frame: the grey image is shrunk by `downscale` (2, as BoT-SORT: a quarter of the pixels,
//! and site motion is large enough that half resolution loses nothing at the 0.5 px bar), the
//! pyramid is built, last frame's corners are tracked into it, pairs whose tracked point lands in
//! a current detection box are dropped, and [`estimate_partial_affine`] fits the motion; then this
//! frame's corners are found for the next call. Unlike BoT-SORT's `sparseOptFlow`, the corners are
//! masked: detection boxes (people and machines move on their own, and a textured vest outscores
//! the gravel around it) and a thin frame border (where windows leave the image) get none.
//!
//! Anything that leaves no trustworthy estimate — the first frame, a flat or tiny image, too few
//! tracked corners, a frame of another size than the last (a camera that reconnected at another
//! resolution) — gives the identity and re-seeds from this frame: a missed compensation costs the
//! tracker one frame of prediction, a wrong one would throw every track off.
//!
//! Everything the per-frame work needs is kept between calls (two prepared pyramids that swap
//! roles, corner buffers, mask), so a steady stream allocates next to nothing; all on one thread.

use super::Affine2;
use super::corners::{CornerConfig, CornerDetector};
use super::lucas_kanade::{FlowPyramid, LkConfig, LucasKanade};
use super::partial_affine::{RansacConfig, estimate_partial_affine};
use super::pyramid::Pyramid;
use crate::detection::BBox;
use crate::image::{GrayImage, RgbImage};

/// Settings of [`SparseFlow`]; the default follows BoT-SORT's `sparseOptFlow` where it has one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseFlowConfig {
    /// Integer shrink factor applied before everything else (1 = full resolution). Default 2.
    pub downscale: u32,
    /// Corner selection, in downscaled pixels. Default: 1000 corners, quality 0.01, spacing 1.
    pub corners: CornerConfig,
    /// Lucas–Kanade. Default: window 21, 3 levels, 30 iterations, ε 0.01.
    pub lk: LkConfig,
    /// RANSAC; its threshold is in downscaled pixels, as in BoT-SORT (3 px there = 6 px here).
    pub ransac: RansacConfig,
    /// Fraction of the width (height) left without corners along the left and right (top and
    /// bottom) edges. Default 0.02, the margin BoT-SORT's feature-based GMC masks.
    pub border: f32,
    /// Detection boxes are grown by this many full-resolution pixels on every side before masking,
    /// and tracked corners landing in a grown box of the current frame are dropped. Default 20:
    /// half the 21-px window at downscale 2, so no corner's window reaches into the object (in the
    /// masking test a 4 px margin left 0.38 px of error from windows half on the object, 20 px 0.01).
    pub box_margin: f64,
    /// Fewer tracked pairs than this → identity. Default 5 (BoT-SORT fits only above 4).
    pub min_pairs: usize,
}

impl Default for SparseFlowConfig {
    fn default() -> Self {
        SparseFlowConfig {
            downscale: 2,
            corners: CornerConfig::default(),
            lk: LkConfig::default(),
            ransac: RansacConfig::default(),
            border: 0.02,
            box_margin: 20.0,
            min_pairs: 5,
        }
    }
}

/// What is kept of one frame for the next: its prepared pyramid and its corners.
#[derive(Debug, Default)]
struct Keyframe {
    /// Full-resolution size and the shrink factor used, to notice size changes.
    size: (u32, u32),
    factor: u32,
    flow: FlowPyramid,
    corners: Vec<[f32; 2]>,
}

/// The estimator: feed it every frame of one camera in order (see the module doc).
#[derive(Debug)]
pub struct SparseFlow {
    cfg: SparseFlowConfig,
    previous: Option<Keyframe>,
    current: Keyframe,
    small: GrayImage,
    mask: GrayImage,
    pyramid: Pyramid,
    detector: CornerDetector,
    lk: LucasKanade,
    tracked: Vec<Option<[f32; 2]>>,
    src: Vec<[f64; 2]>,
    dst: Vec<[f64; 2]>,
}

impl Default for SparseFlow {
    fn default() -> Self {
        SparseFlow::new(SparseFlowConfig::default())
    }
}

fn empty_image() -> GrayImage {
    GrayImage::new(0, 0, Vec::new()).expect("an empty image is valid")
}

impl SparseFlow {
    /// An estimator that has seen no frame yet.
    pub fn new(cfg: SparseFlowConfig) -> Self {
        SparseFlow {
            cfg,
            previous: None,
            current: Keyframe::default(),
            small: empty_image(),
            mask: empty_image(),
            pyramid: Pyramid::new(),
            detector: CornerDetector::new(),
            lk: LucasKanade::new(),
            tracked: Vec::new(),
            src: Vec::new(),
            dst: Vec::new(),
        }
    }

    /// Its settings.
    pub fn config(&self) -> &SparseFlowConfig {
        &self.cfg
    }

    /// Forgets the previous frame: the next call returns the identity and starts over (after a
    /// cut, a stream restart, or when frames were skipped).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// [`SparseFlow::estimate`] on the frame's grey (OpenCV's weights).
    pub fn estimate_rgb(&mut self, frame: &RgbImage, detections: &[BBox]) -> Affine2 {
        self.estimate(&frame.to_gray(), detections)
    }

    /// The motion from the previous frame to `frame`, in full-resolution pixels of `frame`: a point
    /// of the static scene at `p` in the previous frame is at `A·[p, 1]` now. `detections` are this
    /// frame's boxes (full-resolution pixels); their insides are not used to measure the camera.
    /// The identity when there is nothing trustworthy to measure (see the module doc).
    pub fn estimate(&mut self, frame: &GrayImage, detections: &[BBox]) -> Affine2 {
        let size = (frame.width(), frame.height());
        // A frame smaller than the factor would shrink to nothing: use it as it is.
        let factor = self.cfg.downscale.max(1).min(size.0.max(1)).min(size.1.max(1));
        let small = std::mem::replace(&mut self.small, empty_image());
        self.small = shrink(frame, factor, small);
        self.pyramid.build(&self.small, self.cfg.lk.max_level, self.cfg.lk.window as u32);
        self.current.flow.build(&self.pyramid, &self.cfg.lk);
        self.current.size = size;
        self.current.factor = factor;
        self.build_mask(detections, factor);

        let previous = self.previous.take();
        let motion = match &previous {
            Some(prev) if prev.size == size && prev.factor == factor => self.measure(prev, detections, factor),
            _ => None,
        };
        let mut corners = std::mem::take(&mut self.current.corners);
        if self.detector.detect(&self.small, Some(&self.mask), &self.cfg.corners, &mut corners).is_err() {
            corners.clear(); // unreachable: the mask is built at the image's size
        }
        self.current.corners = corners;
        // The previous keyframe's buffers become the next call's "current" one.
        let mut next = previous.unwrap_or_default();
        std::mem::swap(&mut next, &mut self.current);
        self.previous = Some(next);
        motion.unwrap_or(Affine2::IDENTITY)
    }

    /// Tracks `prev`'s corners into the current pyramid and fits the motion, full resolution.
    fn measure(&mut self, prev: &Keyframe, detections: &[BBox], factor: u32) -> Option<Affine2> {
        self.lk.track(&prev.flow, &self.current.flow, &prev.corners, &self.cfg.lk, &mut self.tracked);
        self.src.clear();
        self.dst.clear();
        let f = factor as f64;
        let offset = (f - 1.0) / 2.0;
        let boxes = detections.iter().map(|b| grown(b, self.cfg.box_margin));
        let boxes: Vec<BBox> = boxes.collect();
        for (p, q) in prev.corners.iter().zip(&self.tracked) {
            let Some(q) = q else { continue };
            // Back to full-resolution coordinates: small pixel centre x ↔ full f·x + (f − 1)/2.
            let full = [f * q[0] as f64 + offset, f * q[1] as f64 + offset];
            if boxes.iter().any(|b| full[0] >= b.x1 && full[0] <= b.x2 && full[1] >= b.y1 && full[1] <= b.y2) {
                continue;
            }
            self.src.push([p[0] as f64, p[1] as f64]);
            self.dst.push([q[0] as f64, q[1] as f64]);
        }
        if self.src.len() < self.cfg.min_pairs.max(2) {
            return None;
        }
        let fit = estimate_partial_affine(&self.src, &self.dst, &self.cfg.ransac)?;
        let m = fit.affine.0;
        // q_small = R p_small + t'  with  p_small = (p − c)/f, q_full = f q_small + c  ⇒
        // t = f t' + (I − R) c, c = (f − 1)/2 on both axes.
        let tx = f * m[0][2] + offset * (1.0 - m[0][0] - m[0][1]);
        let ty = f * m[1][2] + offset * (1.0 - m[1][0] - m[1][1]);
        let full = Affine2([[m[0][0], m[0][1], tx], [m[1][0], m[1][1], ty]]);
        full.0.iter().flatten().all(|v| v.is_finite()).then_some(full)
    }

    /// 255 where corners may be, 0 on the border strip and inside (grown) detection boxes.
    fn build_mask(&mut self, detections: &[BBox], factor: u32) {
        let (w, h) = (self.small.width() as usize, self.small.height() as usize);
        let mut data = std::mem::replace(&mut self.mask, empty_image()).into_bytes();
        data.clear();
        data.resize(w * h, 0);
        let (bx, by) = ((self.cfg.border * w as f32).ceil() as usize, (self.cfg.border * h as f32).ceil() as usize);
        for y in by..h.saturating_sub(by) {
            data[y * w + bx..y * w + w.saturating_sub(bx).max(bx)].fill(255);
        }
        let f = factor as f64;
        let offset = (f - 1.0) / 2.0;
        for b in detections {
            let b = grown(b, self.cfg.box_margin);
            if ![b.x1, b.y1, b.x2, b.y2].iter().all(|v| v.is_finite()) {
                continue;
            }
            // Small pixels whose full-resolution centre lies in the box, rounded outwards.
            let to_small = |v: f64| (v - offset) / f;
            let clamp = |v: f64, n: usize| v.clamp(0.0, n as f64) as usize;
            let (x0, x1) = (clamp(to_small(b.x1).floor(), w), clamp(to_small(b.x2).ceil() + 1.0, w));
            let (y0, y1) = (clamp(to_small(b.y1).floor(), h), clamp(to_small(b.y2).ceil() + 1.0, h));
            for y in y0..y1 {
                if x0 < x1 {
                    data[y * w + x0..y * w + x1].fill(0);
                }
            }
        }
        self.mask = GrayImage::new(w as u32, h as u32, data).expect("mask sized for the small image");
    }
}

fn grown(b: &BBox, margin: f64) -> BBox {
    BBox { x1: b.x1 - margin, y1: b.y1 - margin, x2: b.x2 + margin, y2: b.y2 + margin }
}

/// `frame` shrunk by an integer factor, each output pixel the rounded mean of its `factor²` block
/// (for factor 2 the same as OpenCV's `resize(…, INTER_LINEAR)` to half size, which BoT-SORT uses;
/// `INTER_AREA` for other factors). Leftover rows and columns are dropped, as `w // factor` does;
/// `spare` donates its buffer.
pub fn shrink(frame: &GrayImage, factor: u32, spare: GrayImage) -> GrayImage {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let f = factor.max(1) as usize;
    let (sw, sh) = (w / f, h / f);
    let mut out = spare.into_bytes();
    out.clear();
    if f == 1 {
        out.extend_from_slice(frame.as_bytes());
    } else {
        out.resize(sw * sh, 0);
        let px = frame.as_bytes();
        let n = (f * f) as u32;
        let mut sums = vec![0u32; sw];
        for y in 0..sh {
            sums.fill(0);
            for row in px[y * f * w..(y * f + f) * w].chunks_exact(w) {
                for (s, block) in sums.iter_mut().zip(row.chunks_exact(f)) {
                    *s += block.iter().map(|&v| v as u32).sum::<u32>();
                }
            }
            for (d, s) in out[y * sw..(y + 1) * sw].iter_mut().zip(&sums) {
                *d = ((s + n / 2) / n) as u8;
            }
        }
    }
    let (ow, oh) = if f == 1 { (w, h) } else { (sw, sh) };
    GrayImage::new(ow as u32, oh as u32, out).expect("shrink sized its buffer for its own dimensions")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrinking_averages_blocks_and_drops_leftovers() {
        let img = GrayImage::new(5, 3, vec![0, 2, 10, 20, 99, 4, 6, 30, 41, 99, 99, 99, 99, 99, 99]).unwrap();
        let s = shrink(&img, 2, empty_image());
        assert_eq!((s.width(), s.height()), (2, 1));
        // (0 + 2 + 4 + 6) / 4 = 3; (10 + 20 + 30 + 41) / 4 = 25.25 → 25.
        assert_eq!(s.as_bytes(), &[3, 25]);
        assert_eq!(shrink(&img, 1, empty_image()), img);
    }

    #[test]
    fn the_mask_covers_border_and_grown_boxes_in_small_pixels() {
        let mut flow = SparseFlow::new(SparseFlowConfig { border: 0.1, box_margin: 2.0, ..SparseFlowConfig::default() });
        flow.small = GrayImage::new(100, 50, vec![0; 5000]).unwrap();
        flow.build_mask(&[BBox { x1: 40.0, y1: 20.0, x2: 60.0, y2: 40.0 }, BBox { x1: f64::NAN, y1: 0.0, x2: 1.0, y2: 1.0 }], 2);
        let m = &flow.mask;
        assert_eq!(m.get(5, 25), 0, "left border");
        assert_eq!(m.get(10, 25), 255);
        assert_eq!(m.get(50, 2), 0, "top border");
        // Box 38..62 × 18..42 full → small ≈ 18.75..30.75 × 8.75..20.75, rounded outwards.
        assert_eq!(m.get(25, 15), 0);
        assert_eq!(m.get(18, 15), 0);
        assert_eq!(m.get(31, 15), 0);
        assert_eq!(m.get(33, 15), 255);
        assert_eq!(m.get(25, 23), 255);
    }
}
