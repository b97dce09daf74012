//! Georeferencing an SfM reconstruction from its camera centres and the images' GPS positions.
//!
//! An SfM cloud has an arbitrary frame and scale; the GPS fixes of its images (in the site frame)
//! pin it down up to their error. The 7-DoF similarity x_site = s R x_sfm + t is estimated by
//! Umeyama inside RANSAC (minimal samples of 3 cameras, inliers within `inlier_threshold` metres),
//! then refitted on all inliers, so a few wild fixes (multipath, a stale position) are ignored
//! instead of tilting the whole map. The residuals of every camera are reported: their spread is
//! the GPS-level uncertainty that becomes the prior of fine registration.

use nalgebra::Point3;

use crate::error::{RegistrationError, Result};
use crate::estimation::{umeyama, Similarity};

/// Georeferencing options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeorefParams {
    /// A camera is an inlier when the fitted transform puts it within this distance of its GPS
    /// position (default 10 m: drone GNSS is good to σ ≈ 2 m horizontally and 4 m vertically, so a
    /// 3-D residual of 5 m is ordinary and 10 m is ~2.5 σ; wild fixes are tens of metres off).
    pub inlier_threshold: f64,
    /// RANSAC iterations (default 2 000; with ≥ 70 % inliers 50 would do).
    pub iterations: usize,
    /// Seed (default 0).
    pub seed: u64,
}

impl Default for GeorefParams {
    fn default() -> Self {
        GeorefParams { inlier_threshold: 10.0, iterations: 2000, seed: 0 }
    }
}

/// Residual statistics over the inlier cameras, metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ResidualStats {
    /// Root mean square.
    pub rmse: f64,
    /// Median.
    pub median: f64,
    /// Largest.
    pub max: f64,
}

/// The fitted georeference.
#[derive(Debug, Clone, PartialEq)]
pub struct GeorefResult {
    /// SfM frame → site frame.
    pub similarity: Similarity,
    /// Whether each camera is an inlier.
    pub inliers: Vec<bool>,
    /// Distance from each transformed camera centre to its GPS position, metres.
    pub residuals: Vec<f64>,
    /// Statistics over the inliers.
    pub stats: ResidualStats,
}

/// Fits the similarity taking `sfm[i]` to `site[i]`. Errors with fewer than 3 cameras, mismatched
/// lengths, non-finite values, collinear camera centres, or no consensus of at least 3 cameras.
pub fn georeference(sfm: &[Point3<f64>], site: &[Point3<f64>], params: &GeorefParams) -> Result<GeorefResult> {
    if sfm.len() != site.len() {
        return Err(RegistrationError::InvalidInput(format!("{} camera centres but {} GPS positions", sfm.len(), site.len())));
    }
    if sfm.len() < 3 {
        return Err(RegistrationError::InvalidInput(format!("georeferencing needs at least 3 cameras with GPS, got {}", sfm.len())));
    }
    if sfm.iter().chain(site).any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(RegistrationError::InvalidInput("a camera centre or GPS position is not finite".into()));
    }
    if params.inlier_threshold.is_nan() || params.inlier_threshold <= 0.0 {
        return Err(RegistrationError::InvalidParameter("inlier threshold must be positive".into()));
    }
    let n = sfm.len();
    let mut state = params.seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut rnd = |m: usize| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as usize) % m
    };
    let count = |s: &Similarity| (0..n).filter(|&i| (s.apply(&sfm[i]) - site[i]).norm() <= params.inlier_threshold).count();
    let mut best: Option<(usize, Similarity)> = umeyama(sfm, site, true).map(|s| (count(&s), s));
    for _ in 0..params.iterations {
        let (a, b, c) = (rnd(n), rnd(n), rnd(n));
        if a == b || b == c || a == c {
            continue;
        }
        let Some(s) = umeyama(&[sfm[a], sfm[b], sfm[c]], &[site[a], site[b], site[c]], true) else { continue };
        if !(s.scale > 0.0 && s.scale.is_finite()) {
            continue;
        }
        let k = count(&s);
        if best.as_ref().is_none_or(|(bk, _)| k > *bk) {
            best = Some((k, s));
        }
    }
    let (k, mut sim) = best.ok_or_else(|| RegistrationError::InvalidInput("camera centres are collinear or identical: the rotation is not determined".into()))?;
    if k < 3 {
        return Err(RegistrationError::Numerical(format!("no 3 cameras agree within {} m", params.inlier_threshold)));
    }
    // Refit on inliers until the set is stable.
    for _ in 0..5 {
        let idx: Vec<usize> = (0..n).filter(|&i| (sim.apply(&sfm[i]) - site[i]).norm() <= params.inlier_threshold).collect();
        let a: Vec<_> = idx.iter().map(|&i| sfm[i]).collect();
        let b: Vec<_> = idx.iter().map(|&i| site[i]).collect();
        match umeyama(&a, &b, true) {
            Some(s) => sim = s,
            None => break,
        }
    }
    let residuals: Vec<f64> = (0..n).map(|i| (sim.apply(&sfm[i]) - site[i]).norm()).collect();
    let inliers: Vec<bool> = residuals.iter().map(|r| *r <= params.inlier_threshold).collect();
    let mut inl: Vec<f64> = residuals.iter().zip(&inliers).filter(|(_, k)| **k).map(|(r, _)| *r).collect();
    if inl.len() < 3 {
        return Err(RegistrationError::Numerical(format!("no 3 cameras agree within {} m", params.inlier_threshold)));
    }
    inl.sort_by(|a, b| a.total_cmp(b));
    let rmse = (inl.iter().map(|r| r * r).sum::<f64>() / inl.len() as f64).sqrt();
    let median = inl[inl.len() / 2];
    let max = *inl.last().unwrap_or(&0.0);
    Ok(GeorefResult { similarity: sim, inliers, residuals, stats: ResidualStats { rmse, median, max } })
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Vector3};

    use super::*;

    #[test]
    fn wild_fixes_are_rejected_and_the_similarity_recovered() {
        let r = Rotation3::from_euler_angles(0.02, -0.01, 1.2);
        let (s, t) = (23.5, Vector3::new(120.0, -40.0, 35.0));
        let sfm: Vec<Point3<f64>> = (0..40).map(|i| {
            let f = i as f64;
            Point3::new((f * 0.3).cos() * 4.0, (f * 0.3).sin() * 4.0, 1.0 + 0.05 * (f * 0.7).sin())
        }).collect();
        let mut site: Vec<Point3<f64>> = sfm.iter().map(|p| Point3::from(r * p.coords * s + t)).collect();
        // Small GPS noise everywhere, three wild fixes.
        for (i, p) in site.iter_mut().enumerate() {
            p.x += 0.5 * ((i as f64) * 1.7).sin();
            p.y += 0.5 * ((i as f64) * 2.3).cos();
        }
        site[3].x += 60.0;
        site[17].z -= 45.0;
        site[29].y += 80.0;
        let g = georeference(&sfm, &site, &GeorefParams::default()).unwrap();
        assert!(!g.inliers[3] && !g.inliers[17] && !g.inliers[29]);
        assert_eq!(g.inliers.iter().filter(|k| **k).count(), 37);
        assert!((g.similarity.scale - s).abs() / s < 0.01);
        assert!(crate::pose::rotation_angle(&(g.similarity.rotation.transpose() * r.matrix())).to_degrees() < 0.5);
        assert!(g.stats.rmse < 1.0 && g.stats.max < 2.0);
    }

    #[test]
    fn too_few_or_collinear_cameras_are_errors() {
        let a = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        assert!(georeference(&a, &a, &GeorefParams::default()).is_err());
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(georeference(&line, &line, &GeorefParams::default()).is_err());
    }
}
