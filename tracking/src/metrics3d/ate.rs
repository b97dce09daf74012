//! Summary statistics of trajectory errors (distances between matched hypothesis and truth).

use serde::Serialize;

/// Distribution of one set of matched-pair distances, metres. Every field is NaN (`null` in JSON)
/// when there are no pairs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AteStats {
    /// Number of matched pairs.
    pub count: u64,
    /// Mean distance.
    pub mean: f64,
    /// Root mean square distance.
    pub rmse: f64,
    /// Median (linear interpolation between closest ranks, as NumPy's default percentile).
    pub median: f64,
    /// 90th percentile (same interpolation).
    pub p90: f64,
    /// Largest distance.
    pub max: f64,
    /// Mean distance in the ground plane (x, y only).
    pub mean_xy: f64,
}

/// Distances collected for one [`AteStats`]: `(distance, horizontal distance)` pairs.
#[derive(Debug, Clone, Default)]
pub(crate) struct Samples {
    d: Vec<f64>,
    xy: Vec<f64>,
}

impl Samples {
    pub fn push(&mut self, d: f64, xy: f64) {
        self.d.push(d);
        self.xy.push(xy);
    }

    pub fn stats(&self) -> AteStats {
        let n = self.d.len();
        if n == 0 {
            return AteStats { count: 0, mean: f64::NAN, rmse: f64::NAN, median: f64::NAN, p90: f64::NAN, max: f64::NAN, mean_xy: f64::NAN };
        }
        let mut sorted = self.d.clone();
        sorted.sort_by(f64::total_cmp);
        AteStats {
            count: n as u64,
            mean: mean(&self.d),
            rmse: rmse(&self.d),
            median: percentile(&sorted, 0.5),
            p90: percentile(&sorted, 0.9),
            max: sorted[n - 1],
            mean_xy: mean(&self.xy),
        }
    }
}

/// Arithmetic mean; NaN when empty.
pub(crate) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// Root mean square; NaN when empty.
pub(crate) fn rmse(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() }
}

/// Percentile `q ∈ [0, 1]` of non-empty sorted data, interpolating between closest ranks.
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_match_numpy_linear() {
        let mut s = Samples::default();
        for v in [4.0, 1.0, 3.0, 2.0] {
            s.push(v, v);
        }
        let st = s.stats();
        // numpy.percentile([1,2,3,4], [50, 90]) = [2.5, 3.7]
        assert!((st.median - 2.5).abs() < 1e-12 && (st.p90 - 3.7).abs() < 1e-12);
        assert!((st.rmse - 7.5f64.sqrt()).abs() < 1e-12 && st.max == 4.0 && st.mean == 2.5);
        assert!(Samples::default().stats().mean.is_nan());
    }
}
