//! The map's report, of the kind the paper gives: point density on vertical surfaces before (UAV
//! alone) and after fusion, and the horizontal area the other sources (TLS) added.
//!
//! Vertical surfaces are found on the fused map: each [`super::fuse::REGION_M`] cube with at least
//! [`MIN_POINTS`] points gets the PCA normal of its points (the eigenvector of the smallest
//! eigenvalue of their covariance), and is vertical when that normal is within 30° of horizontal
//! (|n_z| < 0.5). Density is points per m² of surface, taking a cube's surface as one cube face
//! (exact for a plane parallel to a face; a plane at an angle crosses up to √2 times more area, so
//! the figures are upper bounds, equally for before and after). Before counts the UAV points (all of
//! them, before thinning) in the vertical cubes; after, the fused map's. Coverage is the number of
//! occupied square cells of the same side in plan view.

use std::collections::{HashMap, HashSet};

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use serde::Serialize;

use super::fuse::{Fused, Source, region_of};

/// Fewest points for a cube's normal to count.
pub const MIN_POINTS: usize = 10;

/// See the module docs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapReport {
    /// Cube side, metres.
    pub region_m: f64,
    /// Cubes classified vertical.
    pub vertical_cells: usize,
    /// Their surface, m² (one face each).
    pub vertical_area_m2: f64,
    /// UAV points per m² on vertical surfaces before fusion.
    pub vertical_density_before: f64,
    /// Fused points per m² on vertical surfaces.
    pub vertical_density_after: f64,
    /// Plan-view area the UAV clouds cover, m².
    pub uav_coverage_m2: f64,
    /// Plan-view area the fused map covers, m².
    pub fused_coverage_m2: f64,
    /// Area added by the other sources, m².
    pub coverage_added_m2: f64,
    /// The same as a percentage of the UAV coverage (null without UAV).
    pub coverage_added_percent: Option<f64>,
}

fn normal_z(points: &[Point3<f64>]) -> f64 {
    let n = points.len() as f64;
    let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let cov = points.iter().fold(Matrix3::zeros(), |acc, p| {
        let d = p.coords - mean;
        acc + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(cov);
    let (k, _) = eig.eigenvalues.iter().enumerate().fold((0, f64::INFINITY), |b, (i, &v)| if v < b.1 { (i, v) } else { b });
    eig.eigenvectors.column(k)[2].abs()
}

/// The report of `fused`, made from `sources`.
pub fn report(sources: &[Source], fused: &Fused, side: f64) -> MapReport {
    let mut cells: HashMap<[i64; 3], Vec<Point3<f64>>> = HashMap::new();
    for p in &fused.points {
        cells.entry(region_of(p, side)).or_default().push(*p);
    }
    let vertical: HashSet<[i64; 3]> =
        cells.iter().filter(|(_, pts)| pts.len() >= MIN_POINTS && normal_z(pts) < 0.5).map(|(k, _)| *k).collect();
    let area = vertical.len() as f64 * side * side;
    let uav: Vec<&Source> = sources.iter().filter(|s| s.kind == "uav").collect();
    let before = uav.iter().flat_map(|s| &s.points).filter(|p| vertical.contains(&region_of(p, side))).count();
    let after: usize = vertical.iter().map(|k| cells[k].len()).sum();
    let plan = |pts: &mut dyn Iterator<Item = &Point3<f64>>| -> usize {
        pts.map(|p| [(p.x / side).floor() as i64, (p.y / side).floor() as i64]).collect::<HashSet<_>>().len()
    };
    let uav_cells = plan(&mut uav.iter().flat_map(|s| s.points.iter()));
    let fused_cells = plan(&mut fused.points.iter());
    let per = |n: usize| if area > 0.0 { n as f64 / area } else { 0.0 };
    let added = fused_cells.saturating_sub(uav_cells) as f64 * side * side;
    MapReport {
        region_m: side,
        vertical_cells: vertical.len(),
        vertical_area_m2: area,
        vertical_density_before: per(before),
        vertical_density_after: per(after),
        uav_coverage_m2: uav_cells as f64 * side * side,
        fused_coverage_m2: fused_cells as f64 * side * side,
        coverage_added_m2: added,
        coverage_added_percent: (uav_cells > 0).then(|| 100.0 * added / (uav_cells as f64 * side * side)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::fuse::fuse;

    #[test]
    fn a_tls_wall_raises_vertical_density_and_a_strip_adds_coverage() {
        // UAV: ground 0..4 × 0..4 m at 0.25 m, and a sparse wall x = 1.1 (0.25 m, y 0..4, z 0..2).
        let mut uav_pts: Vec<Point3<f64>> = (0..256).map(|k| Point3::new((k % 16) as f64 * 0.25 + 0.01, (k / 16) as f64 * 0.25 + 0.01, 0.01)).collect();
        uav_pts.extend((0..128).map(|k| Point3::new(1.1, (k % 16) as f64 * 0.25 + 0.01, (k / 16) as f64 * 0.25 + 0.3)));
        // TLS: the same wall at 0.05 m, plus ground beyond the UAV (x 4..5).
        let mut tls_pts: Vec<Point3<f64>> = (0..80 * 34).map(|k| Point3::new(1.1, (k % 80) as f64 * 0.05 + 0.01, (k / 80) as f64 * 0.05 + 0.3)).collect();
        tls_pts.extend((0..20 * 80).map(|k| Point3::new(4.0 + (k % 20) as f64 * 0.05 + 0.01, (k / 20) as f64 * 0.05 + 0.01, 0.01)));
        let sources = vec![
            Source { cloud_id: "u".into(), kind: "uav".into(), points: uav_pts, colors: None },
            Source { cloud_id: "t".into(), kind: "tls".into(), points: tls_pts, colors: None },
        ];
        let fused = fuse(&sources, 0.5).unwrap();
        let r = report(&sources, &fused, 0.5);
        // The wall spans 8 cells along y and 4 in z (z 0.3..2.05 → cells 0..4): TLS cubes there.
        assert!(r.vertical_cells >= 24, "{r:?}");
        assert!(r.vertical_density_after > 10.0 * r.vertical_density_before, "{r:?}");
        // UAV covers 8×8 cells of 0.5 m (16 m²); TLS adds x 4..5 → 2×8 cells = 4 m².
        assert!((r.uav_coverage_m2 - 16.0).abs() < 1e-9, "{r:?}");
        assert!((r.coverage_added_m2 - 4.0).abs() < 1e-9, "{r:?}");
        assert!((r.coverage_added_percent.unwrap() - 25.0).abs() < 1e-9);
    }
}
