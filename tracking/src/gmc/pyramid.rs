//! The image pyramid Lucas–Kanade tracks through, built as OpenCV's `buildOpticalFlowPyramid`
//! builds it from `pyrDown`: each level is the previous one blurred with the separable 5-tap
//! binomial kernel `[1 4 6 4 1] / 16` (reflect-101 border), then every second pixel kept, size
//! `((w + 1) / 2, (h + 1) / 2)`, rounded back to 8 bits as OpenCV rounds.
//!
//! Matching OpenCV here, not just "some Gaussian", means a cross-check against
//! `calcOpticalFlowPyrLK` compares the tracker and not two different pyramids. Levels stop early
//! when the next one would not be larger than the tracking window, as OpenCV's do: a level smaller
//! than the window carries no usable structure.

use super::border::reflect_101;
use crate::image::GrayImage;

/// One `pyrDown` step: `src` blurred and halved. `spare` donates its buffer (any size), so a caller
/// that rebuilds a pyramid every frame does not allocate. An empty `src` gives an empty image.
pub fn pyr_down(src: &GrayImage, spare: GrayImage) -> GrayImage {
    let (w, h) = (src.width() as usize, src.height() as usize);
    let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
    let mut out = spare.into_bytes();
    out.clear();
    out.resize(dw * dh, 0);
    if dw > 0 && dh > 0 {
        let s = src.as_bytes();
        // Source columns of each output column, the border already resolved.
        let cols: Vec<[usize; 5]> = (0..dw).map(|x| std::array::from_fn(|k| reflect_101(2 * x as isize + k as isize - 2, w))).collect();
        let mut rows = [vec![0u32; dw], vec![0u32; dw], vec![0u32; dw], vec![0u32; dw], vec![0u32; dw]];
        for y in 0..dh {
            for (k, row) in rows.iter_mut().enumerate() {
                let sy = reflect_101(2 * y as isize + k as isize - 2, h);
                let line = &s[sy * w..(sy + 1) * w];
                for (acc, c) in row.iter_mut().zip(&cols) {
                    *acc = binomial(line[c[0]] as u32, line[c[1]] as u32, line[c[2]] as u32, line[c[3]] as u32, line[c[4]] as u32);
                }
            }
            let dst = &mut out[y * dw..(y + 1) * dw];
            for (x, d) in dst.iter_mut().enumerate() {
                let v = binomial(rows[0][x], rows[1][x], rows[2][x], rows[3][x], rows[4][x]);
                *d = ((v + 128) >> 8) as u8;
            }
        }
    }
    GrayImage::new(dw as u32, dh as u32, out).expect("pyr_down sized its buffer for its own dimensions")
}

fn binomial(a: u32, b: u32, c: u32, d: u32, e: u32) -> u32 {
    a + 4 * b + 6 * c + 4 * d + e
}

/// Levels 0 (the image itself) to at most `max_level`, each half the size of the one before.
#[derive(Debug, Default)]
pub struct Pyramid {
    levels: Vec<GrayImage>,
}

impl Pyramid {
    /// An empty pyramid; [`Pyramid::build`] fills it.
    pub fn new() -> Self {
        Pyramid::default()
    }

    /// Rebuilds the pyramid over `base`, reusing this pyramid's buffers. Stops before `max_level`
    /// when the next level would be `window` pixels or less in width or height (OpenCV's rule).
    pub fn build(&mut self, base: &GrayImage, max_level: usize, window: u32) {
        let mut old = std::mem::take(&mut self.levels).into_iter();
        let mut first = old.next().map(GrayImage::into_bytes).unwrap_or_default();
        first.clear();
        first.extend_from_slice(base.as_bytes());
        self.levels.push(GrayImage::new(base.width(), base.height(), first).expect("a copy has its source's size"));
        for _ in 0..max_level {
            let last = &self.levels[self.levels.len() - 1];
            if last.width().div_ceil(2) <= window || last.height().div_ceil(2) <= window {
                break;
            }
            let spare = old.next().unwrap_or_else(|| GrayImage::new(0, 0, Vec::new()).expect("an empty image is valid"));
            let next = pyr_down(last, spare);
            self.levels.push(next);
        }
    }

    /// The levels, finest first.
    pub fn levels(&self) -> &[GrayImage] {
        &self.levels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> GrayImage {
        GrayImage::new(w, h, (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| f(x, y)).collect()).unwrap()
    }

    #[test]
    fn pyr_down_matches_the_binomial_kernel_with_reflected_borders() {
        // A single bright pixel at (2, 2) of a 5×5 image. Output (1, 1) sees it at kernel offset
        // (0, 0): weight 6·6. Outputs (0, 0) and (2, 2) (sources (0, 0), (4, 4)) see it at offset
        // ±2 and, reflected, at ∓2 on each axis: weight (1 + 1)².
        let img = image(5, 5, |x, y| if (x, y) == (2, 2) { 255 } else { 0 });
        let d = pyr_down(&img, GrayImage::new(0, 0, Vec::new()).unwrap());
        assert_eq!((d.width(), d.height()), (3, 3));
        assert_eq!(d.get(1, 1), ((36 * 255 + 128) >> 8) as u8);
        assert_eq!(d.get(0, 0), ((4 * 255 + 128) >> 8) as u8);
        assert_eq!(d.get(2, 2), d.get(0, 0));
        // Output (0, 1): the reflected column weight (1 + 1) times the centre row weight 6.
        assert_eq!(d.get(0, 1), ((6 * 2 * 255 + 128) >> 8) as u8);
        // A constant image stays constant, whatever its (odd) size.
        let flat = pyr_down(&image(7, 3, |_, _| 77), GrayImage::new(0, 0, Vec::new()).unwrap());
        assert_eq!((flat.width(), flat.height()), (4, 2));
        assert!(flat.as_bytes().iter().all(|&v| v == 77));
    }

    #[test]
    fn pyramid_stops_before_levels_smaller_than_the_window() {
        let mut p = Pyramid::new();
        p.build(&image(200, 100, |x, y| (x ^ y) as u8), 3, 21);
        // 200×100 → 100×50 → 50×25, and no 25×13: 13 rows are fewer than the 21-pixel window.
        let sizes: Vec<(u32, u32)> = p.levels().iter().map(|l| (l.width(), l.height())).collect();
        assert_eq!(sizes, vec![(200, 100), (100, 50), (50, 25)]);
        p.build(&image(1, 1, |_, _| 9), 3, 21);
        assert_eq!(p.levels().len(), 1);
        assert_eq!(p.levels()[0].as_bytes(), &[9]);
    }
}
