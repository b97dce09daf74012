//! Pyramidal Lucas–Kanade (Bouguet's formulation, as OpenCV's `calcOpticalFlowPyrLK` runs it): where
//! did each corner of the previous frame go in the current one?
//!
//! Per point and pyramid level, coarsest first: the window (21×21) around the point in the previous
//! image gives the 2×2 gradient matrix `G = Σ ∇I ∇Iᵀ`; then, up to 30 times, the window at the
//! current guess in the new image gives the mismatch `b = Σ (J − I) ∇I` and the guess moves by
//! `−G⁻¹ b`, until the step is under 0.01 px (or the steps oscillate). The guess doubles into the
//! next finer level. Gradients are OpenCV's Scharr derivatives of the previous image, sampling is
//! bilinear, so the numbers follow OpenCV's closely (ours are floating point, theirs fixed point).
//!
//! A point fails (status `None`) when its window leaves the image at the finest level, or when `G`
//! is nearly singular there (`λmin / window area` under `min_eigen`: a flat patch or a straight
//! edge, where flow is not determined). Coarser levels are padded by reflection, as OpenCV pads
//! them, so a corner near the edge still gets its coarse estimate; a level where it cannot be
//! tracked is skipped, and the finer levels carry on from the estimate so far.

use super::border::reflect_101;
use super::pyramid::Pyramid;

/// Lucas–Kanade parameters; the default is OpenCV's `calcOpticalFlowPyrLK` default, which BoT-SORT uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkConfig {
    /// Window side in pixels, odd. Default 21.
    pub window: usize,
    /// Coarsest pyramid level (0 = no pyramid). Default 3.
    pub max_level: usize,
    /// Iterations per level at most. Default 30.
    pub max_iterations: u32,
    /// Stop a level once a step is shorter than this, pixels. Default 0.01.
    pub epsilon: f32,
    /// Minimum of `λmin(G) / window area`, gradients in grey levels per pixel. Default 0.1024,
    /// which is OpenCV's `minEigThreshold = 1e-4` in its fixed-point units (×32² / 2²⁰ → ×1024).
    pub min_eigen: f32,
}

impl Default for LkConfig {
    fn default() -> Self {
        LkConfig { window: 21, max_level: 3, max_iterations: 30, epsilon: 0.01, min_eigen: 1e-4 * 1024.0 }
    }
}

/// One pyramid level as the tracker reads it: intensities and Scharr gradients (grey levels per
/// pixel) as `f32`, with a reflected border so windows may hang over the edge.
#[derive(Debug, Default)]
struct FlowLevel {
    width: usize,
    height: usize,
    border: usize,
    stride: usize,
    intensity: Vec<f32>,
    grad_x: Vec<f32>,
    grad_y: Vec<f32>,
}

impl FlowLevel {
    fn fill(&mut self, img: &crate::image::GrayImage, border: usize) {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let (pw, ph) = (w + 2 * border, h + 2 * border);
        let same_layout = self.stride == pw && self.intensity.len() == pw * ph;
        *self = FlowLevel {
            width: w,
            height: h,
            border,
            stride: pw,
            intensity: std::mem::take(&mut self.intensity),
            grad_x: std::mem::take(&mut self.grad_x),
            grad_y: std::mem::take(&mut self.grad_y),
        };
        // Intensities are all written below, and gradients everywhere but the outer ring, which
        // stays zero from the first fill at this size.
        for v in [&mut self.intensity, &mut self.grad_x, &mut self.grad_y] {
            if !same_layout {
                v.clear();
                v.resize(pw * ph, 0.0);
            }
        }
        if w == 0 || h == 0 {
            return;
        }
        let px = img.as_bytes();
        let left: Vec<usize> = (0..border).map(|x| reflect_101(x as isize - border as isize, w)).collect();
        let right: Vec<usize> = (0..border).map(|x| reflect_101((w + x) as isize, w)).collect();
        for y in 0..ph {
            let src = &px[reflect_101(y as isize - border as isize, h) * w..][..w];
            let dst = &mut self.intensity[y * pw..(y + 1) * pw];
            for (d, &c) in dst[..border].iter_mut().zip(&left) {
                *d = src[c] as f32;
            }
            for (d, &v) in dst[border..border + w].iter_mut().zip(src) {
                *d = v as f32;
            }
            for (d, &c) in dst[border + w..].iter_mut().zip(&right) {
                *d = src[c] as f32;
            }
        }
        // Scharr, divided by its gain of 32 so gradients are grey levels per pixel; row slices of
        // equal length so the loop vectorises.
        let i = &self.intensity;
        let m = pw - 2;
        for y in 1..ph.saturating_sub(1) {
            let (u, c, d) = (&i[(y - 1) * pw..y * pw], &i[y * pw..(y + 1) * pw], &i[(y + 1) * pw..(y + 2) * pw]);
            let (ul, uc, ur) = (&u[..m], &u[1..m + 1], &u[2..]);
            let (cl, cr) = (&c[..m], &c[2..]);
            let (dl, dc, dr) = (&d[..m], &d[1..m + 1], &d[2..]);
            let gx = &mut self.grad_x[y * pw + 1..y * pw + 1 + m];
            for k in 0..m {
                gx[k] = (3.0 * (ur[k] - ul[k]) + 10.0 * (cr[k] - cl[k]) + 3.0 * (dr[k] - dl[k])) / 32.0;
            }
            let gy = &mut self.grad_y[y * pw + 1..y * pw + 1 + m];
            for k in 0..m {
                gy[k] = (3.0 * (dl[k] - ul[k]) + 10.0 * (dc[k] - uc[k]) + 3.0 * (dr[k] - ur[k])) / 32.0;
            }
        }
    }

    /// Whether a window of `side` pixels with top-left sample `(x, y)` (integer part) can be read
    /// bilinearly, allowing `margin` pixels of the reflected border.
    fn window_fits(&self, x: f32, y: f32, side: usize, margin: usize) -> bool {
        let lo = -(margin as f32);
        x.is_finite()
            && y.is_finite()
            && x >= lo
            && y >= lo
            && x + (side + 1) as f32 <= (self.width + margin) as f32
            && y + (side + 1) as f32 <= (self.height + margin) as f32
    }

    /// Index of integer pixel `(x, y)` (may be inside the border).
    fn index(&self, x: isize, y: isize) -> usize {
        (y + self.border as isize) as usize * self.stride + (x + self.border as isize) as usize
    }
}

/// A frame prepared for tracking: every pyramid level with its gradients. Built once per frame,
/// it serves as the "current" image of one call and the "previous" image of the next.
#[derive(Debug, Default)]
pub struct FlowPyramid {
    levels: Vec<FlowLevel>,
}

impl FlowPyramid {
    /// An empty one; [`FlowPyramid::build`] fills it.
    pub fn new() -> Self {
        FlowPyramid::default()
    }

    /// Prepares `pyramid` for windows of `cfg.window` pixels, reusing this one's buffers.
    pub fn build(&mut self, pyramid: &Pyramid, cfg: &LkConfig) {
        let border = cfg.window / 2 + 2;
        let levels = pyramid.levels();
        self.levels.resize_with(levels.len(), FlowLevel::default);
        for (dst, src) in self.levels.iter_mut().zip(levels) {
            dst.fill(src, border);
        }
    }

    /// Size of the finest level.
    pub fn size(&self) -> Option<(usize, usize)> {
        self.levels.first().map(|l| (l.width, l.height))
    }
}

/// Window sums are taken in this many independent partial sums: one running sum is a chain of
/// dependent additions the compiler may not reorder, eight are eight vector lanes.
const LANES: usize = 8;

/// `out[c]` = the bilinear sample between `top[c], top[c + 1], bottom[c], bottom[c + 1]`.
/// `top` and `bottom` hold one sample more than `out`.
fn bilinear_row(w: &[f32; 4], top: &[f32], bottom: &[f32], out: &mut [f32]) {
    let n = out.len();
    let (t0, t1, b0, b1) = (&top[..n], &top[1..=n], &bottom[..n], &bottom[1..=n]);
    for c in 0..n {
        out[c] = w[0] * t0[c] + w[1] * t1[c] + w[2] * b0[c] + w[3] * b1[c];
    }
}

/// `(Σ gx², Σ gx·gy, Σ gy²)` over a window.
fn gradient_matrix(gx: &[f32], gy: &[f32]) -> (f32, f32, f32) {
    let (mut xx, mut xy, mut yy) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
    let (cx, cy) = (gx.chunks_exact(LANES), gy.chunks_exact(LANES));
    let (rx, ry) = (cx.remainder(), cy.remainder());
    for (x, y) in cx.zip(cy) {
        for l in 0..LANES {
            xx[l] += x[l] * x[l];
            xy[l] += x[l] * y[l];
            yy[l] += y[l] * y[l];
        }
    }
    for (l, (x, y)) in rx.iter().zip(ry).enumerate() {
        xx[l] += x * x;
        xy[l] += x * y;
        yy[l] += y * y;
    }
    (xx.iter().sum(), xy.iter().sum(), yy.iter().sum())
}

/// `(Σ (j − i)·gx, Σ (j − i)·gy)` over a window.
fn mismatch(j: &[f32], i: &[f32], gx: &[f32], gy: &[f32]) -> (f32, f32) {
    let (mut bx, mut by) = ([0.0f32; LANES], [0.0f32; LANES]);
    let (cj, ci, cx, cy) = (j.chunks_exact(LANES), i.chunks_exact(LANES), gx.chunks_exact(LANES), gy.chunks_exact(LANES));
    let rest = (cj.remainder(), ci.remainder(), cx.remainder(), cy.remainder());
    for (((j, i), x), y) in cj.zip(ci).zip(cx).zip(cy) {
        for l in 0..LANES {
            let d = j[l] - i[l];
            bx[l] += d * x[l];
            by[l] += d * y[l];
        }
    }
    for l in 0..rest.0.len() {
        let d = rest.0[l] - rest.1[l];
        bx[l] += d * rest.2[l];
        by[l] += d * rest.3[l];
    }
    (bx.iter().sum(), by.iter().sum())
}

/// The tracker and its window buffers.
#[derive(Debug, Default)]
pub struct LucasKanade {
    window_i: Vec<f32>,
    window_ix: Vec<f32>,
    window_iy: Vec<f32>,
    window_j: Vec<f32>,
}

/// Bilinear weights of the fractional part `(a, b)`: top-left, top-right, bottom-left, bottom-right.
fn weights(a: f32, b: f32) -> [f32; 4] {
    [(1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b]
}

impl LucasKanade {
    /// A tracker with empty buffers.
    pub fn new() -> Self {
        LucasKanade::default()
    }

    /// Tracks `points` (pixels of `prev`'s finest level) into `next`: `out[k]` is where point `k`
    /// went, or `None` when it could not be tracked. Pyramids of different sizes track nothing.
    pub fn track(&mut self, prev: &FlowPyramid, next: &FlowPyramid, points: &[[f32; 2]], cfg: &LkConfig, out: &mut Vec<Option<[f32; 2]>>) {
        out.clear();
        let same_size = prev.size().is_some() && prev.size() == next.size() && cfg.window % 2 == 1;
        if !same_size {
            out.resize(points.len(), None);
            return;
        }
        let n = cfg.window * cfg.window;
        for v in [&mut self.window_i, &mut self.window_ix, &mut self.window_iy, &mut self.window_j] {
            v.clear();
            v.resize(n, 0.0);
        }
        let levels = prev.levels.len().min(next.levels.len()).min(cfg.max_level + 1);
        out.extend(points.iter().map(|&p| self.track_point(prev, next, p, levels, cfg)));
    }

    fn track_point(&mut self, prev: &FlowPyramid, next: &FlowPyramid, point: [f32; 2], levels: usize, cfg: &LkConfig) -> Option<[f32; 2]> {
        let side = cfg.window;
        let half = (side / 2) as f32;
        let area = (side * side) as f32;
        let eps2 = cfg.epsilon * cfg.epsilon;
        let mut centre = [0.0f32; 2];
        for level in (0..levels).rev() {
            let (li, lj) = (&prev.levels[level], &next.levels[level]);
            // Only the finest level must stay inside the real image; coarser ones may use the border.
            let margin = if level == 0 { 0 } else { li.border - 1 };
            let scale = 1.0 / (1u32 << level) as f32;
            let p = [point[0] * scale - half, point[1] * scale - half];
            centre = if level + 1 == levels { [point[0] * scale, point[1] * scale] } else { [centre[0] * 2.0, centre[1] * 2.0] };
            if !li.window_fits(p[0], p[1], side, margin) {
                if level == 0 {
                    return None;
                }
                continue;
            }
            let (ix, iy) = (p[0].floor(), p[1].floor());
            let wi = weights(p[0] - ix, p[1] - iy);
            for row in 0..side {
                let k = li.index(ix as isize, iy as isize + row as isize);
                let (top, bottom) = (k..k + side + 1, k + li.stride..k + li.stride + side + 1);
                let w = row * side..(row + 1) * side;
                bilinear_row(&wi, &li.intensity[top.clone()], &li.intensity[bottom.clone()], &mut self.window_i[w.clone()]);
                bilinear_row(&wi, &li.grad_x[top.clone()], &li.grad_x[bottom.clone()], &mut self.window_ix[w.clone()]);
                bilinear_row(&wi, &li.grad_y[top], &li.grad_y[bottom], &mut self.window_iy[w]);
            }
            let (a11, a12, a22) = gradient_matrix(&self.window_ix, &self.window_iy);
            let min_eigen = (a11 + a22 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt()) / (2.0 * area);
            let det = a11 * a22 - a12 * a12;
            if min_eigen.is_nan() || min_eigen < cfg.min_eigen || det <= f32::EPSILON {
                if level == 0 {
                    return None;
                }
                continue;
            }
            let inv_det = 1.0 / det;
            let mut q = [centre[0] - half, centre[1] - half];
            let mut prev_step = [0.0f32; 2];
            for iteration in 0..cfg.max_iterations {
                if !lj.window_fits(q[0], q[1], side, margin) {
                    if level == 0 {
                        return None;
                    }
                    break;
                }
                let (jx, jy) = (q[0].floor(), q[1].floor());
                let wj = weights(q[0] - jx, q[1] - jy);
                for row in 0..side {
                    let k = lj.index(jx as isize, jy as isize + row as isize);
                    let (top, bottom) = (&lj.intensity[k..k + side + 1], &lj.intensity[k + lj.stride..k + lj.stride + side + 1]);
                    bilinear_row(&wj, top, bottom, &mut self.window_j[row * side..(row + 1) * side]);
                }
                let (b1, b2) = mismatch(&self.window_j, &self.window_i, &self.window_ix, &self.window_iy);
                let step = [(a12 * b2 - a22 * b1) * inv_det, (a12 * b1 - a11 * b2) * inv_det];
                q = [q[0] + step[0], q[1] + step[1]];
                centre = [q[0] + half, q[1] + half];
                if step[0] * step[0] + step[1] * step[1] <= eps2 {
                    break;
                }
                // Steps that undo each other: the answer is between them (OpenCV's rule).
                if iteration > 0 && (step[0] + prev_step[0]).abs() < 0.01 && (step[1] + prev_step[1]).abs() < 0.01 {
                    centre = [centre[0] - 0.5 * step[0], centre[1] - 0.5 * step[1]];
                    break;
                }
                prev_step = step;
            }
        }
        let last = &next.levels[0];
        let fits = last.window_fits(centre[0] - half, centre[1] - half, side, 0);
        fits.then_some(centre)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::GrayImage;

    /// A smooth random texture (value noise: hashed lattice values at 9 and 4 px spacing, smoothly
    /// interpolated), shifted by `(sx, sy)`. A continuous function, so shifts are exact, and not
    /// periodic, so there is one right answer.
    fn texture(w: u32, h: u32, sx: f32, sy: f32) -> GrayImage {
        let lattice = |i: i64, j: i64| {
            let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
            z = (z ^ (z >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            ((z >> 40) & 0xFF) as f32
        };
        let noise = |x: f32, y: f32, cell: f32| {
            let (gx, gy) = (x / cell, y / cell);
            let (i, j) = (gx.floor(), gy.floor());
            let s = |t: f32| t * t * (3.0 - 2.0 * t);
            let (a, b) = (s(gx - i), s(gy - j));
            let (i, j) = (i as i64, j as i64);
            let top = lattice(i, j) * (1.0 - a) + lattice(i + 1, j) * a;
            let bottom = lattice(i, j + 1) * (1.0 - a) + lattice(i + 1, j + 1) * a;
            top * (1.0 - b) + bottom * b
        };
        let f = |x: f32, y: f32| 0.7 * noise(x - sx + 1000.0, y - sy + 1000.0, 9.0) + 0.3 * noise(x - sx + 1000.0, y - sy + 1000.0, 4.0);
        GrayImage::new(w, h, (0..h).flat_map(|y| (0..w).map(move |x| f(x as f32, y as f32).round().clamp(0.0, 255.0) as u8)).collect()).unwrap()
    }

    fn prepared(img: &GrayImage, cfg: &LkConfig) -> FlowPyramid {
        let mut p = Pyramid::new();
        p.build(img, cfg.max_level, cfg.window as u32);
        let mut f = FlowPyramid::new();
        f.build(&p, cfg);
        f
    }

    #[test]
    fn follows_a_sub_pixel_shift_and_a_large_one_through_the_pyramid() {
        let cfg = LkConfig::default();
        let a = prepared(&texture(320, 240, 0.0, 0.0), &cfg);
        let points: Vec<[f32; 2]> = (0..5).flat_map(|i| (0..4).map(move |j| [60.0 + 50.0 * i as f32, 50.0 + 45.0 * j as f32])).collect();
        let mut lk = LucasKanade::new();
        let mut out = Vec::new();
        for (sx, sy) in [(0.37f32, -0.61f32), (13.2, 7.9)] {
            let b = prepared(&texture(320, 240, sx, sy), &cfg);
            lk.track(&a, &b, &points, &cfg, &mut out);
            for (p, q) in points.iter().zip(&out) {
                let q = q.unwrap_or_else(|| panic!("lost {p:?} for shift ({sx}, {sy})"));
                let err = (q[0] - p[0] - sx).hypot(q[1] - p[1] - sy);
                assert!(err < 0.1, "{p:?} → {q:?}, shift ({sx}, {sy}): error {err}");
            }
        }
    }

    #[test]
    fn flat_patches_windows_off_the_image_and_mismatched_sizes_fail() {
        let cfg = LkConfig::default();
        let flat = GrayImage::new(100, 100, vec![90; 100 * 100]).unwrap();
        let mut lk = LucasKanade::new();
        let mut out = Vec::new();
        let (a, b) = (prepared(&flat, &cfg), prepared(&flat, &cfg));
        lk.track(&a, &b, &[[50.0, 50.0]], &cfg, &mut out);
        assert_eq!(out, vec![None]);
        let t = prepared(&texture(100, 100, 0.0, 0.0), &cfg);
        lk.track(&t, &t, &[[3.0, 50.0], [50.0, 50.0], [50.0, 95.0]], &cfg, &mut out);
        assert_eq!(out[0], None);
        assert!(out[1].is_some_and(|q| (q[0] - 50.0).abs() < 0.01 && (q[1] - 50.0).abs() < 0.01), "{:?}", out[1]);
        assert_eq!(out[2], None);
        let small = prepared(&texture(60, 60, 0.0, 0.0), &cfg);
        lk.track(&t, &small, &[[30.0, 30.0]], &cfg, &mut out);
        assert_eq!(out, vec![None]);
    }
}
