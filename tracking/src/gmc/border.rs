//! How the image filters of this module read past the edge of an image: OpenCV's
//! `BORDER_REFLECT_101` (`gfedcb|abcdefgh|gfedcba`), its default for Sobel, box filters and
//! `pyrDown`. Sharing one rule keeps our corner scores and pyramids equal to OpenCV's at the edges too.

/// The in-image index that `i` reads under `BORDER_REFLECT_101` in a row (or column) of `len`
/// samples. `len` must be at least 1; a single sample reflects onto itself, as in OpenCV.
pub(crate) fn reflect_101(i: isize, len: usize) -> usize {
    let n = len as isize;
    if n <= 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let mut j = i.rem_euclid(period);
    if j >= n {
        j = period - j;
    }
    j as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflects_without_repeating_the_edge_sample() {
        let got: Vec<usize> = (-3..8).map(|i| reflect_101(i, 5)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
        assert_eq!(reflect_101(-7, 1), 0);
        assert_eq!(reflect_101(2, 2), 0);
    }
}
