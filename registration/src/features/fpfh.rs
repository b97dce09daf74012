//! Fast Point Feature Histograms (Rusu et al. 2009), weighted **as Open3D computes them**.
//!
//! For each point p with normal n, its neighbours q (within `radius`, at most `max_nn`, p itself
//! excluded) give the pair features of Open3D's `ComputePairFeatures`: the Darboux frame is anchored
//! at whichever of the two points has the smaller angle between its normal and the line joining them,
//! giving (α = atan2(w·n₂, u·n₂), φ = v·n₂, θ = u·d/|d|). Each is put in one of 11 equal bins over
//! [-π, π], [-1, 1], [-1, 1]; every pair adds 100/(k) to its three bins (the SPFH, summing to 100 per
//! feature).
//!
//! The FPFH of p is then, per feature block, the neighbour SPFHs weighted by **1 / squared distance**
//! (Open3D divides by the squared distance its k-d tree returns; the paper and PCL use the distance),
//! renormalised so each block sums to 100, plus p's own SPFH. PCL instead weights by 1/distance and
//! normalises differently; we follow Open3D so that its numbers are our reference (the unit test
//! compares against a fixture recorded from Open3D 0.20 by `scripts/reg_record_fpfh.py`).

use std::f64::consts::PI;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::{Fpfh, FPFH_BINS};
use crate::search::KdTree;

/// Neighbourhood of the FPFH.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FpfhParams {
    /// Search radius in metres (default 2.5; the pipeline uses 5 × voxel, as Open3D's tutorial).
    pub radius: f64,
    /// Most neighbours (default 100, as Open3D's tutorial).
    pub max_nn: usize,
}

impl Default for FpfhParams {
    fn default() -> Self {
        FpfhParams { radius: 2.5, max_nn: 100 }
    }
}

/// FPFH descriptors of every point; `tree` must be built over `points`. Points with no neighbour
/// other than themselves get the all-zero descriptor, as in Open3D.
pub fn compute_fpfh(points: &[Point3<f64>], normals: &[Vector3<f64>], tree: &KdTree, params: &FpfhParams) -> Vec<Fpfh> {
    let neighbourhoods: Vec<Vec<(usize, f64)>> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut nb = tree.knn_within(p, params.max_nn, params.radius);
            // Open3D skips the first result as "the point itself"; we drop the point by index, which is
            // the same unless duplicates tie at distance 0.
            if let Some(pos) = nb.iter().position(|n| n.index == i) {
                nb.remove(pos);
            } else {
                nb.pop();
            }
            nb.into_iter().map(|n| (n.index, n.dist_sq)).collect()
        })
        .collect();
    let spfh: Vec<[f64; FPFH_BINS]> = (0..points.len())
        .into_par_iter()
        .map(|i| {
            let mut h = [0.0; FPFH_BINS];
            let nb = &neighbourhoods[i];
            if nb.is_empty() {
                return h;
            }
            let incr = 100.0 / nb.len() as f64;
            for &(j, _) in nb {
                let f = pair_features(&points[i], &normals[i], &points[j], &normals[j]);
                h[bin(f[0] + PI, 2.0 * PI)] += incr;
                h[11 + bin(f[1] + 1.0, 2.0)] += incr;
                h[22 + bin(f[2] + 1.0, 2.0)] += incr;
            }
            h
        })
        .collect();
    (0..points.len())
        .into_par_iter()
        .map(|i| {
            let mut out = [0.0f32; FPFH_BINS];
            let nb = &neighbourhoods[i];
            if nb.is_empty() {
                return out;
            }
            let mut acc = [0.0f64; FPFH_BINS];
            let mut sum = [0.0f64; 3];
            for &(j, d2) in nb {
                if d2 == 0.0 {
                    continue;
                }
                for b in 0..FPFH_BINS {
                    let v = spfh[j][b] / d2;
                    sum[b / 11] += v;
                    acc[b] += v;
                }
            }
            for s in &mut sum {
                if *s != 0.0 {
                    *s = 100.0 / *s;
                }
            }
            for b in 0..FPFH_BINS {
                out[b] = (acc[b] * sum[b / 11] + spfh[i][b]) as f32;
            }
            out
        })
        .collect()
}

/// Bin of `x` in [0, range) split into 11, clamped to the end bins.
#[inline]
fn bin(x: f64, range: f64) -> usize {
    let b = (11.0 * x / range).floor();
    if b < 0.0 { 0 } else if b >= 11.0 { 10 } else { b as usize }
}

/// Open3D's pair features (α, φ, θ, distance); all zero for coincident points or a degenerate frame.
pub fn pair_features(p1: &Point3<f64>, n1: &Vector3<f64>, p2: &Point3<f64>, n2: &Vector3<f64>) -> [f64; 4] {
    let mut d = p2 - p1;
    let dist = d.norm();
    if dist == 0.0 {
        return [0.0; 4];
    }
    let a1 = n1.dot(&d) / dist;
    let a2 = n2.dot(&d) / dist;
    let (u, nt, theta) = if a1.abs().acos() > a2.abs().acos() {
        d = -d;
        (n2, n1, -a2)
    } else {
        (n1, n2, a1)
    };
    let v = d.cross(u);
    let vn = v.norm();
    if vn == 0.0 {
        return [0.0; 4];
    }
    let v = v / vn;
    let w = u.cross(&v);
    let phi = v.dot(nt);
    let alpha = w.dot(nt).atan2(u.dot(nt));
    [alpha, phi, theta, dist]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_sum_to_two_hundred() {
        // FPFH = normalised neighbour sum (100 per block) + own SPFH (100 per block).
        let mut pts = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
                pts.push(Point3::new(x, y, (x * 3.0).sin() * 0.2 + y * y * 0.3));
            }
        }
        let tree = KdTree::new(&pts);
        let normals = crate::normals::estimate_normals(
            &pts,
            &tree,
            &crate::normals::NormalParams { radius: 0.25, ..Default::default() },
        );
        let f = compute_fpfh(&pts, &normals, &tree, &FpfhParams { radius: 0.3, max_nn: 100 });
        for d in &f {
            for b in 0..3 {
                let s: f32 = d[b * 11..(b + 1) * 11].iter().sum();
                assert!((s - 200.0).abs() < 1e-3, "{s}");
            }
        }
    }
}
