//! The robust kernel's scale, measured from the residuals themselves.
//!
//! With a fixed scale (the stage's correspondence distance, as Open3D's tutorial uses it) a point
//! that matched the wrong surface keeps most of its weight as long as it lies within that distance.
//! That is what tilted a terrestrial scan registered to a sparse UAV cloud: a TLS point on a wall
//! the UAV barely saw finds the ground or a roof edge 0.2–0.5 m away, and with the last stage at
//! ½ voxel (0.6 m) thousands of such pairs pulled the scan 0.5–0.8° out of level. Shrinking the
//! distance alone does not help where the nearest *point* of a sparse surface is itself far away.
//!
//! The scale is taken instead from the residual distribution of the previous iteration: `sigmas`
//! × its robust standard deviation (1.4826 × the median |r|, which is σ for Gaussian noise), never
//! above the stage's fixed scale. Pairs on the right surface have residuals of the order of the
//! clouds' noise and keep their weight; pairs on the wrong one are several σ out and drop. The
//! choice of 4.685 σ is Tukey's: 95 % efficiency on Gaussian residuals.
//!
//! The median comes from a histogram with logarithmic bins below the stage's distance, so a
//! thread adds a residual with one `log2` and a few integer operations, and the histograms of the
//! chunks an iteration is summed in merge by addition, as the normal equations do.

/// Bins per octave of the histogram (a bin spans 2^(1/16) − 1 ≈ 4.4 % of its lower edge).
const BINS_PER_OCTAVE: usize = 16;
/// Octaves below the top distance that get their own bins; smaller residuals share the first bin.
const OCTAVES: usize = 20;
/// Number of bins.
pub const BINS: usize = BINS_PER_OCTAVE * OCTAVES;
/// Fewest residuals for a median worth using; below it the fixed scale stays.
pub const MIN_RESIDUALS: u64 = 30;
/// Robust standard deviation per unit of median absolute residual, for Gaussian residuals.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// How ICP sets its robust kernel's scale in each iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KernelScale {
    /// `kernel_ratio` × the stage's correspondence distance throughout (Open3D's usage).
    Distance,
    /// `sigmas` × the robust σ of the previous iteration's residuals, at most `kernel_ratio` × the
    /// stage's distance (see the module docs); the default, with [`TUKEY_SIGMAS`].
    Adaptive {
        /// Kernel scale in robust standard deviations.
        sigmas: f64,
    },
}

/// Tukey's biweight constant: 95 % efficiency on Gaussian residuals.
pub const TUKEY_SIGMAS: f64 = 4.685;

impl Default for KernelScale {
    fn default() -> Self {
        KernelScale::Adaptive { sigmas: TUKEY_SIGMAS }
    }
}

/// Counts of |residual| in logarithmic bins below `top` (see the module docs).
#[derive(Debug, Clone)]
pub struct ResidualHistogram {
    top: f64,
    counts: Box<[u32; BINS]>,
    total: u64,
}

impl ResidualHistogram {
    /// An empty histogram for residuals up to `top` (larger ones count in the last bin).
    pub fn new(top: f64) -> Self {
        ResidualHistogram { top, counts: Box::new([0; BINS]), total: 0 }
    }

    /// Bin of |r|: bin `BINS − 1` ends at `top`, each octave below it has [`BINS_PER_OCTAVE`] bins.
    #[inline]
    fn bin(&self, r: f64) -> usize {
        let a = r.abs();
        if !(a > 0.0) || !a.is_finite() {
            return if a.is_finite() { 0 } else { BINS - 1 };
        }
        let below_top = (self.top / a).log2() * BINS_PER_OCTAVE as f64;
        if below_top <= 0.0 {
            return BINS - 1;
        }
        BINS - 1 - (below_top as usize).min(BINS - 1)
    }

    /// Upper edge of bin `i`.
    fn upper_edge(&self, i: usize) -> f64 {
        self.top * (-((BINS - 1 - i) as f64) / BINS_PER_OCTAVE as f64).exp2()
    }

    /// Counts one residual.
    #[inline]
    pub fn add(&mut self, r: f64) {
        let b = self.bin(r);
        self.counts[b] += 1;
        self.total += 1;
    }

    /// Adds another histogram's counts (same `top`).
    pub fn merge(mut self, other: &ResidualHistogram) -> ResidualHistogram {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.total += other.total;
        self
    }

    /// Residuals counted.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// True when nothing was counted.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Median |residual|, interpolated within its bin (geometrically, as the bins are); `None`
    /// under [`MIN_RESIDUALS`].
    pub fn median(&self) -> Option<f64> {
        if self.total < MIN_RESIDUALS {
            return None;
        }
        let half = self.total as f64 / 2.0;
        let mut below = 0u64;
        for (i, &c) in self.counts.iter().enumerate() {
            if c > 0 && (below + c as u64) as f64 >= half {
                let hi = self.upper_edge(i);
                let lo = if i == 0 { 0.0 } else { self.upper_edge(i - 1) };
                let f = ((half - below as f64) / c as f64).clamp(0.0, 1.0);
                return Some(if lo > 0.0 { lo * (hi / lo).powf(f) } else { hi * f });
            }
            below += c as u64;
        }
        None
    }

    /// The kernel scale these residuals call for: `sigmas` × their robust σ, at most `cap`
    /// (`cap` when there are too few to say).
    pub fn kernel_scale(&self, sigmas: f64, cap: f64) -> f64 {
        self.median().map_or(cap, |m| (sigmas * MAD_TO_SIGMA * m).min(cap))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// A standard normal variate (Box–Muller).
    fn normal(rng: &mut SplitMix64) -> f64 {
        let u = rng.unit().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * rng.unit()).cos()
    }

    #[test]
    fn median_of_gaussian_residuals_gives_their_sigma() {
        let mut rng = SplitMix64(7);
        for sigma in [0.002, 0.03, 0.4] {
            let mut h = ResidualHistogram::new(2.0);
            for _ in 0..200_000 {
                h.add(sigma * normal(&mut rng));
            }
            let s = MAD_TO_SIGMA * h.median().unwrap();
            assert!((s / sigma - 1.0).abs() < 0.02, "sigma {sigma}: estimated {s}");
        }
    }

    #[test]
    fn outliers_beyond_half_do_not_move_the_median_far() {
        let mut h = ResidualHistogram::new(1.0);
        for i in 0..700 {
            h.add(0.01 * (i as f64 / 700.0));
        }
        for _ in 0..300 {
            h.add(0.9);
        }
        // 700 residuals uniform in [0, 0.01): the median of all 1 000 is the 500th, about 0.0071.
        let m = h.median().unwrap();
        assert!((m - 0.5 / 0.7 * 0.01).abs() < 0.0005, "{m}");
    }

    #[test]
    fn scale_is_capped_and_needs_enough_residuals() {
        let mut h = ResidualHistogram::new(1.0);
        for _ in 0..(MIN_RESIDUALS - 1) {
            h.add(0.5);
        }
        assert_eq!(h.median(), None);
        assert_eq!(h.kernel_scale(4.685, 0.25), 0.25);
        h.add(0.5);
        assert!(h.median().is_some());
        assert_eq!(h.kernel_scale(4.685, 0.25), 0.25);
        assert!(h.kernel_scale(0.1, 0.25) < 0.1);
    }

    #[test]
    fn zero_huge_and_non_finite_residuals_land_in_the_end_bins() {
        let mut a = ResidualHistogram::new(1.0);
        let mut b = ResidualHistogram::new(1.0);
        a.add(0.0);
        a.add(1e-30);
        b.add(5.0);
        b.add(f64::NAN);
        b.add(f64::INFINITY);
        let m = a.merge(&b);
        assert_eq!(m.len(), 5);
        assert_eq!(m.counts[0], 2);
        assert_eq!(m.counts[BINS - 1], 3);
    }

    #[test]
    fn bins_are_monotonic_and_edges_contain_their_values() {
        let h = ResidualHistogram::new(0.3);
        let mut last = 0;
        for k in 1..2000 {
            let r = 0.3 * (k as f64 / 2000.0).powi(3);
            let b = h.bin(r);
            assert!(b >= last);
            assert!(r <= h.upper_edge(b) * (1.0 + 1e-12), "{r} above bin {b}'s edge {}", h.upper_edge(b));
            if b > 0 {
                assert!(r > h.upper_edge(b - 1) * (1.0 - 1e-12));
            }
            last = b;
        }
    }
}
