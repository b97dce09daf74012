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
                for b in pair_bins(&points[i], &normals[i], &points[n.index], &normals[n.index]) {
                    counts[b] += 1;
                }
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
                return [0.0f32; FPFH_BINS];
            }
            // Each block of the weighted sum renormalised to 100, plus the point's own SPFH.
            let mut out = [0.0f32; FPFH_BINS];
            for (o, (a, s)) in out.chunks_exact_mut(11).zip(acc.chunks_exact(11).zip(spfh[i].chunks_exact(11))) {
                let sum: f64 = a.iter().sum();
                let scale = if sum != 0.0 { 100.0 / sum } else { 0.0 };
                for (o, (a, s)) in o.iter_mut().zip(a.iter().zip(s)) {
                    *o = (a * scale + s) as f32;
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
    match darboux(p1, n1, p2, n2) {
        Some(f) => [f.alpha_y.atan2(f.alpha_x), f.phi, f.theta, f.dist],
        None => [0.0; 4],
    }
}

/// The three histogram bins (α, φ, θ) of a pair's features, as [`pair_features`] then binning
/// would give, without the `atan2`.
#[inline]
fn pair_bins(p1: &Point3<f64>, n1: &Vector3<f64>, p2: &Point3<f64>, n2: &Vector3<f64>) -> [usize; 3] {
    match darboux(p1, n1, p2, n2) {
        Some(f) => [alpha_bin(f.alpha_x, f.alpha_y), 11 + bin(f.phi + 1.0, 2.0), 22 + bin(f.theta + 1.0, 2.0)],
        None => [bin(PI, 2.0 * PI), 11 + bin(1.0, 2.0), 22 + bin(1.0, 2.0)],
    }
}

/// A pair's features before the angle α = atan2(`alpha_y`, `alpha_x`) is taken.
struct Darboux {
    alpha_x: f64,
    alpha_y: f64,
    phi: f64,
    theta: f64,
    dist: f64,
}

/// Open3D's `ComputePairFeatures` up to α's `atan2`; `None` where it returns all zeros.
#[inline]
fn darboux(p1: &Point3<f64>, n1: &Vector3<f64>, p2: &Point3<f64>, n2: &Vector3<f64>) -> Option<Darboux> {
    let mut d = p2 - p1;
    let dist = d.norm();
    if dist == 0.0 {
        return None;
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
        return None;
    }
    let v = v / vn;
    let w = u.cross(&v);
    Some(Darboux { alpha_x: u.dot(nt), alpha_y: w.dot(nt), phi: v.dot(nt), theta, dist })
}

/// (cos γ, sin γ) of γ = π/11, 3π/11, …, 9π/11: α's bin edges are ±γ (bin b of α + π ∈ [0, 2π)
/// starts at α = −π + 2πb/11).
const EDGES: [(f64, f64); 5] = [
    (0.9594929736144974, 0.28173255684142967),
    (0.6548607339452851, 0.7557495743542583),
    (0.14231483827328512, 0.9898214418809327),
    (-0.4154150130018863, 0.9096319953545184),
    (-0.8412535328311811, 0.5406408174555978),
];

/// `bin(atan2(y, x) + π, 2π)` by which side of each bin edge the direction (x, y) lies, the sign of
/// a cross product, instead of the angle: the two differ only for a direction within rounding of an
/// edge. With y > 0, α ∈ (0, π) lies in bin 5 plus the number of edges γ it is past
/// (sin(α − γ) ≥ 0); with y < 0, in bin 5 minus the number of edges −γ it is short of. Zero,
/// infinite and NaN inputs (where `atan2` has its own conventions) take `atan2`.
#[inline]
fn alpha_bin(x: f64, y: f64) -> usize {
    if !(x.is_finite() && y.is_finite()) || y == 0.0 {
        return bin(y.atan2(x) + PI, 2.0 * PI);
    }
    if y > 0.0 {
        5 + EDGES.iter().filter(|&&(c, s)| y * c - x * s >= 0.0).count()
    } else {
        5 - EDGES.iter().filter(|&&(c, s)| y * c + x * s < 0.0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_bins_match_atan2_away_from_the_edges() {
        for (m, &(c, s)) in EDGES.iter().enumerate() {
            let g = (2 * m + 1) as f64 * PI / 11.0;
            assert!((c - g.cos()).abs() < 1e-15 && (s - g.sin()).abs() < 1e-15);
        }
        let mut state = 99u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut seen = [false; 11];
        for _ in 0..200_000 {
            let (x, y) = (rnd() * 3.0, rnd() * 3.0);
            let t = 11.0 * (y.atan2(x) + PI) / (2.0 * PI);
            if (t - t.round()).abs() > 1e-9 {
                let b = alpha_bin(x, y);
                assert_eq!(b, bin(y.atan2(x) + PI, 2.0 * PI), "({x}, {y})");
                seen[b] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
        // On and next to the axes, and where atan2's conventions decide.
        for (x, y) in [(1.0, 0.0), (-1.0, 0.0), (-1.0, -0.0), (0.0, 1.0), (0.0, -1.0), (-0.0, -0.0), (-1.0, 1e-300), (-1.0, -1e-300), (f64::NAN, 1.0), (f64::INFINITY, 1.0)] {
            assert_eq!(alpha_bin(x, y), bin(y.atan2(x) + PI, 2.0 * PI), "({x}, {y})");
        }
    }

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
