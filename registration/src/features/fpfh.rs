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
use crate::error::{RegistrationError, Result};
use crate::search::{Neighbour, Neighbourhoods};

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

/// FPFH descriptors of every point, each point's `max_nn` nearest within `radius` taken from
/// `neighbourhoods` (searched over the same `points`). Points with no neighbour other than
/// themselves get the all-zero descriptor, as in Open3D.
///
/// Errors when `neighbourhoods` do not cover `params`, or `normals` or `neighbourhoods` do not have
/// one entry per point.
pub fn compute_fpfh(points: &[Point3<f64>], normals: &[Vector3<f64>], neighbourhoods: &Neighbourhoods, params: &FpfhParams) -> Result<Vec<Fpfh>> {
    if !neighbourhoods.covers(params.radius, params.max_nn) || neighbourhoods.len() != points.len() || normals.len() != points.len() {
        return Err(RegistrationError::InvalidParameter(format!(
            "FPFH of {} points ({} normals) within {} m (≤ {}) from neighbourhoods of {} points within {} m (≤ {})",
            points.len(),
            normals.len(),
            params.radius,
            params.max_nn,
            neighbourhoods.len(),
            neighbourhoods.radius(),
            neighbourhoods.max_nn()
        )));
    }
    let (k, radius) = (params.max_nn, params.radius);
    let spfh: Vec<[f64; FPFH_BINS]> = (0..points.len())
        .into_par_iter()
        .with_min_len(PARALLEL_CHUNK)
        .map_init(Vec::new, |scratch, i| {
            // Bin counts, scaled once: each pair adds 100 / (its number of pairs) to three bins.
            let mut counts = [0u32; FPFH_BINS];
            let mut pairs = 0usize;
            for n in others(neighbourhoods.nearest(i, k, radius, scratch), i) {
                let j = n.index;
                let f = pair_features(&points[i], &normals[i], &points[j], &normals[j]);
                counts[bin(f[0] + PI, 2.0 * PI)] += 1;
                counts[11 + bin(f[1] + 1.0, 2.0)] += 1;
                counts[22 + bin(f[2] + 1.0, 2.0)] += 1;
                pairs += 1;
            }
            let incr = if pairs == 0 { 0.0 } else { 100.0 / pairs as f64 };
            counts.map(|c| c as f64 * incr)
        })
        .collect();
    Ok((0..points.len())
        .into_par_iter()
        .with_min_len(PARALLEL_CHUNK)
        .map_init(Vec::new, |scratch, i| {
            let mut out = [0.0f32; FPFH_BINS];
            let mut acc = [0.0f64; FPFH_BINS];
            let mut any = false;
            for n in others(neighbourhoods.nearest(i, k, radius, scratch), i) {
                any = true;
                if n.dist_sq == 0.0 {
                    continue;
                }
                let w = 1.0 / n.dist_sq;
                for (a, s) in acc.iter_mut().zip(&spfh[n.index]) {
                    *a += s * w;
                }
            }
            if !any {
                return out;
            }
            for block in 0..3 {
                let b = block * 11..(block + 1) * 11;
                let sum: f64 = acc[b.clone()].iter().sum();
                let scale = if sum != 0.0 { 100.0 / sum } else { 0.0 };
                for x in b {
                    out[x] = (acc[x] * scale + spfh[i][x]) as f32;
                }
            }
            out
        })
        .collect())
}

/// Fewest points a parallel job gets.
const PARALLEL_CHUNK: usize = 64;

/// The neighbours of point `i` in its list `nb`, without `i` itself. Open3D skips its nearest
/// result as "the point itself"; we drop the point by index, which is the same unless copies tie at
/// distance 0 (and drop the farthest, as Open3D in effect does, when the point is not in its own
/// list: more copies of it than the list holds, all at distance 0).
#[inline]
fn others(nb: &[Neighbour], i: usize) -> impl Iterator<Item = &Neighbour> {
    let farthest = || (0..nb.len()).max_by(|&a, &b| nb[a].dist_sq.total_cmp(&nb[b].dist_sq).then(nb[a].index.cmp(&nb[b].index)));
    let skip = nb.iter().position(|n| n.index == i).or_else(farthest).unwrap_or(0);
    nb.iter().enumerate().filter(move |&(s, _)| s != skip).map(|(_, n)| n)
}

/// Bin of `x` in [0, range) split into 11, clamped to the end bins (NaN to the first, as Open3D's
/// `floor` then `int` cast). The saturating cast truncates, which is the floor for x ≥ 0 and clamps
/// below 0 to bin 0 like the floor would (`floor` is a library call on the baseline x86-64 target).
#[inline]
fn bin(x: f64, range: f64) -> usize {
    ((11.0 * x / range) as usize).min(10)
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
    // Open3D swaps when acos(|a1|) > acos(|a2|). acos is decreasing, so that is |a1| < |a2|, and
    // never when rounding puts |a2| past 1 (acos gives NaN there; NaN compares false).
    let (u, nt, theta) = if a1.abs() < a2.abs() && a2.abs() <= 1.0 {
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
        let tree = crate::search::KdTree::new(&pts);
        let normals = crate::normals::estimate_normals(
            &pts,
            &tree,
            &crate::normals::NormalParams { radius: 0.25, ..Default::default() },
        );
        let params = FpfhParams { radius: 0.3, max_nn: 100 };
        let f = compute_fpfh(&pts, &normals, &Neighbourhoods::new(&pts, 0.3, 100).unwrap(), &params).unwrap();
        for d in &f {
            for b in 0..3 {
                let s: f32 = d[b * 11..(b + 1) * 11].iter().sum();
                assert!((s - 200.0).abs() < 1e-3, "{s}");
            }
        }
    }
}
