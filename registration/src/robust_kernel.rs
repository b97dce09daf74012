//! Robust kernels: a weight for a residual, as Open3D's `RobustKernel` (iteratively reweighted least
//! squares). Each kernel has a scale `k` in metres.

/// The kernel applied to correspondence residuals in ICP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustKernel {
    /// Plain least squares: weight 1.
    L2,
    /// Huber: 1 inside k, k/|r| outside.
    Huber(f64),
    /// Tukey's biweight: (1 − (r/k)²)² inside k, 0 outside.
    Tukey(f64),
    /// Geman–McClure as Open3D (`GMLoss`): k / (k + r²)².
    GemanMcClure(f64),
}

impl RobustKernel {
    /// IRLS weight of residual `r`.
    #[inline]
    pub fn weight(&self, r: f64) -> f64 {
        match *self {
            RobustKernel::L2 => 1.0,
            RobustKernel::Huber(k) => {
                let a = r.abs();
                if a <= k { 1.0 } else { k / a }
            }
            RobustKernel::Tukey(k) => {
                if r.abs() >= k {
                    0.0
                } else {
                    let u = r / k;
                    let v = 1.0 - u * u;
                    v * v
                }
            }
            RobustKernel::GemanMcClure(k) => {
                let d = k + r * r;
                k / (d * d)
            }
        }
    }

    /// The same kernel with its scale replaced (used by the coarse-to-fine schedule).
    pub fn with_scale(&self, k: f64) -> RobustKernel {
        match self {
            RobustKernel::L2 => RobustKernel::L2,
            RobustKernel::Huber(_) => RobustKernel::Huber(k),
            RobustKernel::Tukey(_) => RobustKernel::Tukey(k),
            RobustKernel::GemanMcClure(_) => RobustKernel::GemanMcClure(k),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_match_their_formulas() {
        assert_eq!(RobustKernel::L2.weight(5.0), 1.0);
        assert_eq!(RobustKernel::Huber(1.0).weight(0.5), 1.0);
        assert!((RobustKernel::Huber(1.0).weight(4.0) - 0.25).abs() < 1e-15);
        assert_eq!(RobustKernel::Tukey(1.0).weight(1.5), 0.0);
        assert!((RobustKernel::Tukey(2.0).weight(1.0) - 0.5625).abs() < 1e-15);
        assert!((RobustKernel::GemanMcClure(1.0).weight(1.0) - 0.25).abs() < 1e-15);
    }
}
