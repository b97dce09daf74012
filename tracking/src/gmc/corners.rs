//! Corners worth tracking: Shi–Tomasi "good features to track", as OpenCV's `goodFeaturesToTrack`
//! (with `useHarrisDetector = false`, block size 3) picks them, because that is what BoT-SORT's
//! `sparseOptFlow` feeds to Lucas–Kanade.
//!
//! A pixel's score is the smaller eigenvalue of its structure tensor — the 3×3 box sum of
//! `[Ix², IxIy; IxIy, Iy²]` over 3×3 Sobel gradients — because Lucas–Kanade solves exactly that 2×2
//! system: a small minimum eigenvalue means an edge or a flat patch, where flow is ambiguous. Scores
//! use OpenCV's scaling (Sobel divided by `4 · 3 · 255`) so they can be compared with
//! `cornerMinEigenVal`. Kept are the local maxima (3×3) above `quality_level` times the best score
//! inside the mask, strongest first, at least `min_distance` apart, at most `max_corners`. The mask
//! is how the caller keeps corners off things that move on their own (detected people, machines).

use crate::image::{GrayImage, ImageSizeError};

use super::border::reflect_101;

/// Which corners [`CornerDetector::detect`] keeps. The default is BoT-SORT's `sparseOptFlow` setting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerConfig {
    /// At most this many corners, the strongest.
    pub max_corners: usize,
    /// A corner's score must exceed this fraction of the best score in the mask. Default 0.01.
    pub quality_level: f32,
    /// Kept corners are at least this many pixels apart (below 1: no spacing rule). Default 1.
    pub min_distance: f32,
}

impl Default for CornerConfig {
    fn default() -> Self {
        CornerConfig { max_corners: 1000, quality_level: 0.01, min_distance: 1.0 }
    }
}

/// The corner detector with its work buffers, kept between frames so detection does not allocate.
#[derive(Debug, Default)]
pub struct CornerDetector {
    dx: Vec<f32>,
    dy: Vec<f32>,
    row_xx: Vec<f32>,
    row_xy: Vec<f32>,
    row_yy: Vec<f32>,
    score: Vec<f32>,
    candidates: Vec<(f32, u32)>,
    grid: Vec<Vec<[f32; 2]>>,
}

impl CornerDetector {
    /// A detector with empty buffers.
    pub fn new() -> Self {
        CornerDetector::default()
    }

    /// The Shi–Tomasi score (minimum eigenvalue of the 3×3 structure tensor) of every pixel, row-major.
    pub fn min_eigen_values(&mut self, img: &GrayImage) -> &[f32] {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let n = w * h;
        for v in [&mut self.dx, &mut self.dy, &mut self.row_xx, &mut self.row_xy, &mut self.row_yy, &mut self.score] {
            v.clear();
            v.resize(n, 0.0);
        }
        if n == 0 {
            return &self.score;
        }
        let px = img.as_bytes();
        let scale = 1.0 / (4.0 * 3.0 * 255.0);
        let side = |x: usize, d: isize| reflect_101(x as isize + d, w);
        for y in 0..h {
            let (up, down) = (reflect_101(y as isize - 1, h) * w, reflect_101(y as isize + 1, h) * w);
            let mid = y * w;
            for x in 0..w {
                let (l, r) = if x > 0 && x + 1 < w { (x - 1, x + 1) } else { (side(x, -1), side(x, 1)) };
                let p = |row: usize, col: usize| px[row + col] as f32;
                let gx = (p(up, r) - p(up, l)) + 2.0 * (p(mid, r) - p(mid, l)) + (p(down, r) - p(down, l));
                let gy = (p(down, l) - p(up, l)) + 2.0 * (p(down, x) - p(up, x)) + (p(down, r) - p(up, r));
                self.dx[mid + x] = gx * scale;
                self.dy[mid + x] = gy * scale;
            }
        }
        // Box sums along rows, then along columns, both reflect-101 like OpenCV's boxFilter.
        for y in 0..h {
            let row = y * w;
            for x in 0..w {
                let (l, r) = if x > 0 && x + 1 < w { (x - 1, x + 1) } else { (side(x, -1), side(x, 1)) };
                let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
                for c in [l, x, r] {
                    let (gx, gy) = (self.dx[row + c], self.dy[row + c]);
                    xx += gx * gx;
                    xy += gx * gy;
                    yy += gy * gy;
                }
                self.row_xx[row + x] = xx;
                self.row_xy[row + x] = xy;
                self.row_yy[row + x] = yy;
            }
        }
        for y in 0..h {
            let (up, down) = (reflect_101(y as isize - 1, h) * w, reflect_101(y as isize + 1, h) * w);
            let mid = y * w;
            for x in 0..w {
                let sum = |v: &[f32]| v[up + x] + v[mid + x] + v[down + x];
                let a = 0.5 * sum(&self.row_xx);
                let b = sum(&self.row_xy);
                let c = 0.5 * sum(&self.row_yy);
                self.score[mid + x] = (a + c) - ((a - c) * (a - c) + b * b).sqrt();
            }
        }
        &self.score
    }

    /// Finds the corners of `img` into `out` (cleared first), strongest first, as `[x, y]` pixel
    /// centres. Pixels where `mask` is 0 are never corners; a mask of another size than the image
    /// is an error. The outermost pixel ring is never a corner (its 3×3 neighbourhood is partly
    /// outside), so images under 3×3 have none.
    pub fn detect(&mut self, img: &GrayImage, mask: Option<&GrayImage>, cfg: &CornerConfig, out: &mut Vec<[f32; 2]>) -> Result<(), ImageSizeError> {
        out.clear();
        let (w, h) = (img.width() as usize, img.height() as usize);
        if let Some(m) = mask
            && (m.width(), m.height()) != (img.width(), img.height())
        {
            return Err(ImageSizeError { expected: w * h, actual: m.as_bytes().len() });
        }
        self.min_eigen_values(img);
        if w < 3 || h < 3 || cfg.max_corners == 0 {
            return Ok(());
        }
        let allowed = |i: usize| mask.is_none_or(|m| m.as_bytes()[i] != 0);
        let best = (0..w * h).filter(|&i| allowed(i)).map(|i| self.score[i]).fold(0.0f32, f32::max);
        let threshold = best * cfg.quality_level;
        self.candidates.clear();
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let i = y * w + x;
                let v = self.score[i];
                if v <= threshold || v <= 0.0 || !allowed(i) {
                    continue;
                }
                let s = &self.score;
                let local_max = [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1].iter().all(|&j| s[j] <= v);
                if local_max {
                    self.candidates.push((v, i as u32));
                }
            }
        }
        // Strongest first; equal scores in raster order so the result does not depend on the sort.
        let order = |a: &(f32, u32), b: &(f32, u32)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
        let spaced = cfg.min_distance >= 1.0;
        if !spaced && self.candidates.len() > cfg.max_corners {
            self.candidates.select_nth_unstable_by(cfg.max_corners, order);
            self.candidates.truncate(cfg.max_corners);
        }
        self.candidates.sort_unstable_by(order);
        let at = |i: u32| [(i as usize % w) as f32, (i as usize / w) as f32];
        if !spaced {
            out.extend(self.candidates.iter().take(cfg.max_corners).map(|&(_, i)| at(i)));
            return Ok(());
        }
        // OpenCV's spacing rule: a grid of min_distance cells, each corner checked against the
        // kept corners of its own and the eight neighbouring cells.
        let cell = cfg.min_distance.round().max(1.0) as usize;
        let (gw, gh) = (w.div_ceil(cell), h.div_ceil(cell));
        self.grid.resize_with(gw * gh, Vec::new);
        self.grid.iter_mut().for_each(Vec::clear);
        let min_d2 = cfg.min_distance * cfg.min_distance;
        for &(_, i) in &self.candidates {
            let p = at(i);
            let (cx, cy) = (p[0] as usize / cell, p[1] as usize / cell);
            let near = (cy.saturating_sub(1)..(cy + 2).min(gh)).any(|gy| {
                (cx.saturating_sub(1)..(cx + 2).min(gw))
                    .any(|gx| self.grid[gy * gw + gx].iter().any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) < min_d2))
            });
            if near {
                continue;
            }
            self.grid[cy * gw + cx].push(p);
            out.push(p);
            if out.len() == cfg.max_corners {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> GrayImage {
        GrayImage::new(w, h, (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| f(x, y)).collect()).unwrap()
    }

    /// A bright square on black: its four corners are corners, its edges and the flat parts not.
    fn square() -> GrayImage {
        image(40, 40, |x, y| if (10..30).contains(&x) && (10..30).contains(&y) { 200 } else { 0 })
    }

    #[test]
    fn a_square_has_four_corners_and_edges_score_nothing() {
        let mut d = CornerDetector::new();
        let img = square();
        let score = d.min_eigen_values(&img).to_vec();
        // Mid-edge: the gradient has one direction, the smaller eigenvalue is zero.
        assert!(score[20 * 40 + 10].abs() < 1e-6, "edge score {}", score[20 * 40 + 10]);
        assert!(score[5 * 40 + 5].abs() < 1e-9);
        let mut out = Vec::new();
        d.detect(&img, None, &CornerConfig { max_corners: 10, quality_level: 0.1, min_distance: 5.0 }, &mut out).unwrap();
        assert_eq!(out.len(), 4, "{out:?}");
        for c in [[9.5, 9.5], [29.5, 9.5], [9.5, 29.5], [29.5, 29.5]] {
            assert!(out.iter().any(|p| (p[0] - c[0]).abs() <= 1.0 && (p[1] - c[1]).abs() <= 1.0), "no corner near {c:?}: {out:?}");
        }
    }

    #[test]
    fn spacing_count_and_mask_are_honoured() {
        let mut d = CornerDetector::new();
        // A fine checkerboard: a corner candidate at every 4th pixel.
        let img = image(64, 64, |x, y| if (x / 4 + y / 4) % 2 == 0 { 255 } else { 0 });
        let mut out = Vec::new();
        let cfg = CornerConfig { max_corners: 1000, quality_level: 0.01, min_distance: 10.0 };
        d.detect(&img, None, &cfg, &mut out).unwrap();
        assert!(out.len() > 10);
        for (k, p) in out.iter().enumerate() {
            for q in &out[..k] {
                assert!((p[0] - q[0]).hypot(p[1] - q[1]) >= 10.0, "{p:?} and {q:?} too close");
            }
        }
        d.detect(&img, None, &CornerConfig { max_corners: 3, ..cfg }, &mut out).unwrap();
        assert_eq!(out.len(), 3);
        // Only the left half allowed.
        let mask = image(64, 64, |x, _| if x < 32 { 255 } else { 0 });
        d.detect(&img, Some(&mask), &CornerConfig { min_distance: 0.0, ..cfg }, &mut out).unwrap();
        assert!(!out.is_empty() && out.iter().all(|p| p[0] < 32.0));
        assert!(d.detect(&img, Some(&image(3, 3, |_, _| 1)), &cfg, &mut out).is_err());
    }

    #[test]
    fn flat_and_tiny_images_have_no_corners() {
        let mut d = CornerDetector::new();
        let mut out = vec![[1.0, 1.0]];
        d.detect(&image(30, 20, |_, _| 128), None, &CornerConfig::default(), &mut out).unwrap();
        assert!(out.is_empty());
        for (w, h) in [(1, 1), (2, 5), (0, 0)] {
            d.detect(&image(w, h, |x, y| (x * 90 + y * 50) as u8), None, &CornerConfig::default(), &mut out).unwrap();
            assert!(out.is_empty());
        }
    }
}
