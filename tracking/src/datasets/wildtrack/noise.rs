//! A small seeded generator for the importer's box drop-out and jitter: SplitMix64 (Steele et al.
//! 2014) and Box–Muller normals. Ours rather than a crate's so an import with a given seed gives
//! the same files on every platform and every dependency version.

use sitetwin_registration::rng::SplitMix64;

/// Seeded pseudo-random numbers.
pub(crate) struct Noise(SplitMix64);

impl Noise {
    pub fn new(seed: u64) -> Self {
        Noise(SplitMix64(seed))
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0.unit()
    }

    /// Standard normal (Box–Muller; one of the pair is discarded, which keeps the draw count per
    /// call fixed and the stream easy to reason about).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_are_right() {
        let mut n = Noise::new(7);
        let k = 100_000;
        let (mut s, mut s2, mut u) = (0.0, 0.0, 0.0);
        for _ in 0..k {
            let x = n.normal();
            s += x;
            s2 += x * x;
            u += n.uniform();
        }
        let kf = k as f64;
        assert!((s / kf).abs() < 0.02 && (s2 / kf - 1.0).abs() < 0.02 && (u / kf - 0.5).abs() < 0.01);
    }
}
