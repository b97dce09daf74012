//! SplitMix64 (Steele, Lea, Flood 2014): the one small seeded generator the project's samplers
//! share (RANSAC here, calibration RANSAC and the WILDTRACK importer's drop-out in `tracking`).
//! Ours rather than a crate's so a seed gives the same samples on every platform and dependency
//! version, which keeps runs and test fixtures reproducible.

/// The generator; the state is the seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`, 53 bits.
    #[inline]
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// In `0..n` by scaling a unit draw (fast; a bias of order `n / 2⁵³`). `n = 0` gives 0.
    #[inline]
    pub fn below_scaled(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }

    /// Uniform in `0..n` by rejection, so no value is favoured. `n = 0` gives 0.
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            return 0;
        }
        let n = n as u64;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let v = self.next_u64();
            if v < zone {
                return (v % n) as usize;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_stream_and_stays_in_range() {
        // First outputs of SplitMix64 seeded with 0 (the published reference values).
        let mut r = SplitMix64(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        for n in [1, 2, 7, 1000] {
            assert!((0..1000).all(|_| r.below(n) < n && r.below_scaled(n) < n));
        }
        assert_eq!(r.below(0), 0);
    }
}
