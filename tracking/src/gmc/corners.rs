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
    /// Kept corners are at least this many pixels apart (1 or less: no spacing rule). Default 1.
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
        // Every element is written below, so a buffer of the right size is not cleared first.
        for v in [&mut self.dx, &mut self.dy, &mut self.row_xx, &mut self.row_xy, &mut self.row_yy, &mut self.score] {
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
            let (ru, rm, rd) = (&px[up..up + w], &px[mid..mid + w], &px[down..down + w]);
            let (dx, dy) = (&mut self.dx[mid..mid + w], &mut self.dy[mid..mid + w]);
            let p = |r: &[u8], c: usize| r[c] as f32;
            let mut gradient = |x: usize, l: usize, r: usize| {
                let gx = (p(ru, r) - p(ru, l)) + 2.0 * (p(rm, r) - p(rm, l)) + (p(rd, r) - p(rd, l));
                let gy = (p(rd, l) - p(ru, l)) + 2.0 * (p(rd, x) - p(ru, x)) + (p(rd, r) - p(ru, r));
                dx[x] = gx * scale;
                dy[x] = gy * scale;
            };
            gradient(0, side(0, -1), side(0, 1));
            if w > 1 {
                gradient(w - 1, side(w - 1, -1), side(w - 1, 1));
            }
            // The interior in equal-length slices: no bounds checks, so the loop vectorises.
            if w > 2 {
                let m = w - 2;
                let (ul, uc, ur) = (&ru[..m], &ru[1..m + 1], &ru[2..]);
                let (ml, mr) = (&rm[..m], &rm[2..]);
                let (dl, dc, dr) = (&rd[..m], &rd[1..m + 1], &rd[2..]);
                let (ox, oy) = (&mut dx[1..m + 1], &mut dy[1..m + 1]);
                let f = |v: u8| v as f32;
                for k in 0..m {
                    ox[k] = ((f(ur[k]) - f(ul[k])) + 2.0 * (f(mr[k]) - f(ml[k])) + (f(dr[k]) - f(dl[k]))) * scale;
                    oy[k] = ((f(dl[k]) - f(ul[k])) + 2.0 * (f(dc[k]) - f(uc[k])) + (f(dr[k]) - f(ur[k]))) * scale;
                }
            }
        }
        // Box sums along rows, then along columns, both reflect-101 like OpenCV's boxFilter.
        for y in 0..h {
            let row = y * w;
            let (dx, dy) = (&self.dx[row..row + w], &self.dy[row..row + w]);
            let (xx, xy, yy) = (&mut self.row_xx[row..row + w], &mut self.row_xy[row..row + w], &mut self.row_yy[row..row + w]);
            let mut sums = |x: usize, l: usize, r: usize| {
                xx[x] = dx[l] * dx[l] + dx[x] * dx[x] + dx[r] * dx[r];
                xy[x] = dx[l] * dy[l] + dx[x] * dy[x] + dx[r] * dy[r];
                yy[x] = dy[l] * dy[l] + dy[x] * dy[x] + dy[r] * dy[r];
            };
            sums(0, side(0, -1), side(0, 1));
            if w > 1 {
                sums(w - 1, side(w - 1, -1), side(w - 1, 1));
            }
            if w > 2 {
                let m = w - 2;
                let (xl, xc, xr) = (&dx[..m], &dx[1..m + 1], &dx[2..]);
                let (yl, yc, yr) = (&dy[..m], &dy[1..m + 1], &dy[2..]);
                let (oxx, oxy, oyy) = (&mut xx[1..m + 1], &mut xy[1..m + 1], &mut yy[1..m + 1]);
                for k in 0..m {
                    oxx[k] = xl[k] * xl[k] + xc[k] * xc[k] + xr[k] * xr[k];
                    oxy[k] = xl[k] * yl[k] + xc[k] * yc[k] + xr[k] * yr[k];
                    oyy[k] = yl[k] * yl[k] + yc[k] * yc[k] + yr[k] * yr[k];
                }
            }
        }
        for y in 0..h {
            let (up, down) = (reflect_101(y as isize - 1, h) * w, reflect_101(y as isize + 1, h) * w);
            let mid = y * w;
            let (xu, xm, xd) = (&self.row_xx[up..up + w], &self.row_xx[mid..mid + w], &self.row_xx[down..down + w]);
            let (cu, cm, cd) = (&self.row_xy[up..up + w], &self.row_xy[mid..mid + w], &self.row_xy[down..down + w]);
            let (yu, ym, yd) = (&self.row_yy[up..up + w], &self.row_yy[mid..mid + w], &self.row_yy[down..down + w]);
            for (x, out) in self.score[mid..mid + w].iter_mut().enumerate() {
                let a = 0.5 * (xu[x] + xm[x] + xd[x]);
                let b = cu[x] + cm[x] + cd[x];
                let c = 0.5 * (yu[x] + ym[x] + yd[x]);
                *out = (a + c) - ((a - c) * (a - c) + b * b).sqrt();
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
        let best = match mask {
            None => self.score.iter().copied().fold(0.0f32, f32::max),
            Some(m) => self.score.iter().zip(m.as_bytes()).filter(|(_, m)| **m != 0).map(|(s, _)| *s).fold(0.0f32, f32::max),
        };
        let threshold = (best * cfg.quality_level).max(0.0);
        self.candidates.clear();
        for y in 1..h - 1 {
            let (up, mid, down) = (&self.score[(y - 1) * w..y * w], &self.score[y * w..(y + 1) * w], &self.score[(y + 1) * w..(y + 2) * w]);
            for x in 1..w - 1 {
                let v = mid[x];
                if v <= threshold || !allowed(y * w + x) {
                    continue;
                }
                let local_max = up[x - 1] <= v
                    && up[x] <= v
                    && up[x + 1] <= v
                    && mid[x - 1] <= v
                    && mid[x + 1] <= v
                    && down[x - 1] <= v
                    && down[x] <= v
                    && down[x + 1] <= v;
                if local_max {
                    self.candidates.push((v, (y * w + x) as u32));
                }
            }
        }
        // Strongest first; equal scores in raster order so the result does not depend on the sort.
        let order = |a: &(f32, u32), b: &(f32, u32)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
        // Distinct pixels are at least 1 apart, so only a larger spacing can reject anything.
        let spaced = cfg.min_distance > 1.0;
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
