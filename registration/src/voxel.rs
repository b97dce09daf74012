//! Voxel downsampling: one point per occupied voxel, at the centroid of the points it holds.
//!
//! This is Open3D's `VoxelDownSample`: the grid is anchored at `min_bound - voxel/2` (so a point on
//! the minimum corner sits mid-voxel), a point's voxel is `floor((p - anchor) / voxel)` per axis, and
//! the output point is the arithmetic mean of the voxel's points. Unlike Open3D, whose output order
//! follows a hash map, ours is sorted by voxel index (x, then y, then z), so runs are reproducible.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::error::{RegistrationError, Result};

/// Downsamples `points` to one centroid per voxel of edge `voxel` metres.
///
/// Errors on a voxel that is not a positive finite number, or so small against the cloud's extent
/// that voxel indices would overflow. An empty input gives an empty output. A voxel larger than the
/// cloud is valid and gives a single point: callers that need a minimum count check it.
pub fn voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Result<Vec<Point3<f64>>> {
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(RegistrationError::InvalidParameter(format!("voxel size must be a positive number, got {voxel}")));
    }
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        min = min.inf(&p.coords);
        max = max.sup(&p.coords);
    }
    let extent = (max - min).max();
    if !extent.is_finite() {
        return Err(RegistrationError::InvalidInput("cloud has non-finite coordinates".into()));
    }
    if extent / voxel > 1e12 {
        return Err(RegistrationError::InvalidParameter(format!(
            "voxel {voxel} m is too small for a cloud {extent:.1} m across"
        )));
    }
    if u32::try_from(points.len()).is_err() {
        return Err(RegistrationError::InvalidInput(format!("{} points are more than one downsampling pass takes (2^32)", points.len())));
    }
    let anchor = min - Vector3::repeat(voxel * 0.5);
    // Cells are found by one parallel sort of (cell key, point index) instead of a hash map: the
    // sort runs on every core, and sorting by index within a cell keeps the input order of each
    // cell's sum, so the centroids do not depend on the thread count. Indices are below 2^41
    // (extent / voxel ≤ 1e12), so three fit a u128 key whose order is (x, then y, then z).
    let key_of = |p: &Point3<f64>| {
        let r = (p.coords - anchor) / voxel;
        ((r.x.floor() as u128) << 84) | ((r.y.floor() as u128) << 42) | r.z.floor() as u128
    };
    let mut keyed: Vec<(u128, u32)> = points.par_iter().enumerate().map(|(i, p)| (key_of(p), i as u32)).collect();
    keyed.par_sort_unstable();
    let mut runs = Vec::new();
    let mut start = 0;
    for i in 1..=keyed.len() {
        if i == keyed.len() || keyed[i].0 != keyed[start].0 {
            runs.push((start, i));
            start = i;
        }
    }
    Ok(runs
        .par_iter()
        .map(|&(a, b)| {
            // Accumulate relative to the anchor: keeps UTM-sized coordinates exact in the sum.
            let mut sum = Vector3::zeros();
            for e in &keyed[a..b] {
                sum += points[e.1 as usize].coords - anchor;
            }
            Point3::from(anchor + sum / (b - a) as f64)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroid_per_voxel() {
        // Two clusters a voxel apart: anchor = (0,0,0) - 0.5, so [0,1) and [1,2) map to cells 0 and 1
        // only after the half-voxel shift: points at 0.1 and 0.3 share a cell, 1.2 is in the next.
        let pts = vec![Point3::new(0.1, 0.0, 0.0), Point3::new(0.3, 0.0, 0.0), Point3::new(1.2, 0.0, 0.0)];
        let out = voxel_downsample(&pts, 1.0).unwrap();
        // min = 0.1, anchor = -0.4: 0.1 -> 0.5 (cell 0), 0.3 -> 0.7 (cell 0), 1.2 -> 1.6 (cell 1).
        assert_eq!(out.len(), 2);
        assert!((out[0].x - 0.2).abs() < 1e-12);
        assert!((out[1].x - 1.2).abs() < 1e-12);
    }

    #[test]
    fn utm_sized_coordinates_keep_precision() {
        let base = Vector3::new(373_000.0, 4_300_000.0, 10.0);
        let pts: Vec<Point3<f64>> = (0..10).map(|i| Point3::from(base + Vector3::new(i as f64 * 0.001, 0.0, 0.0))).collect();
        let out = voxel_downsample(&pts, 1.0).unwrap();
        assert_eq!(out.len(), 1);
        assert!((out[0].x - (373_000.0 + 0.0045)).abs() < 1e-9);
    }

    #[test]
    fn bad_voxel_sizes_are_errors() {
        let pts = vec![Point3::origin()];
        assert!(voxel_downsample(&pts, 0.0).is_err());
        assert!(voxel_downsample(&pts, -1.0).is_err());
        assert!(voxel_downsample(&pts, f64::NAN).is_err());
        assert_eq!(voxel_downsample(&pts, 1e6).unwrap().len(), 1);
        assert!(voxel_downsample(&[], 1.0).unwrap().is_empty());
    }
}
