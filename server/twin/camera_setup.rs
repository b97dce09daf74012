//! From a posted `cameras.json` entry to the camera the live path uses: the extrinsics in force
//! (given, or calibrated from the correspondences), a report of how well they explain the
//! correspondences, and the ground correspondences a homography can be fitted to.
//!
//! This is pure CPU work (RANSAC and Levenberg–Marquardt), so callers run it on `spawn_blocking`.
//! A refusal is a message a person can act on; nothing is stored by this module.
//!
//! **Ground points without a map.** `sitetwin fuse` picks the ground correspondences with the
//! map's DTM ([`sitetwin_tracking::homography::ground_correspondences`]), but a camera may be added
//! before the site has a map. [`ground_points`] therefore picks them from the correspondences alone:
//! fit a plane `z = a x + b y + c`, drop the point farthest from it, until every point lies within
//! [`GROUND_TOLERANCE_M`] (a lower envelope: points on walls and machines are the ones far from the
//! plane) or fewer than 4 remain. Once a map exists the DTM choice is the better one.

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use sitetwin_tracking::calibration::{CalibrationOptions, calibrate_record};
use sitetwin_tracking::camera::{Camera, CameraRecord, Correspondence, Extrinsics, Intrinsics};
use sitetwin_tracking::homography::GroundHomography;
use utoipa::ToSchema;

/// How far (vertically, metres) a correspondence may lie from the ground plane and still count as
/// ground (the tolerance `sitetwin fuse` uses against the DTM).
pub const GROUND_TOLERANCE_M: f64 = 0.15;

/// The ground homography fitted to a camera's ground correspondences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GroundReport {
    /// Correspondences taken as ground (see the module docs).
    pub points: usize,
    /// Transfer RMSE of the homography on those points, metres.
    pub rmse_m: f64,
}

/// How the camera's pose was obtained and how well it explains the correspondences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CalibrationReport {
    /// `correspondences` (calibrated by the server) or `extrinsics` (given in the entry).
    pub source: String,
    /// The minimal solver that started the refinement (`epnp` or `planar`), when calibrated.
    pub solver: Option<String>,
    /// Number of correspondences in the entry.
    pub correspondences: usize,
    /// Correspondences whose reprojection error is under the inlier gate.
    pub inliers: usize,
    /// The inlier gate, pixels.
    pub inlier_threshold_px: f64,
    /// Reprojection RMSE, pixels: over the inliers when calibrated, over every projecting
    /// correspondence when the extrinsics were given; `null` without correspondences.
    pub rmse_px: Option<f64>,
    /// Reprojection error of each correspondence in entry order, pixels; `null` for a site point
    /// that does not project (behind the camera).
    pub residuals_px: Vec<Option<f64>>,
    /// Whether each correspondence is an inlier, in entry order.
    pub inlier: Vec<bool>,
    /// The RMSE limit the calibration was held to, pixels (`null`: none).
    pub max_rmse_px: Option<f64>,
    /// The ground homography, when at least 4 correspondences lie on the ground.
    pub ground: Option<GroundReport>,
    /// When `source` is `refinement`: how the pose was refined from the people the site's cameras
    /// saw together (`null` otherwise).
    #[serde(default)]
    pub refinement: Option<PoseRefinement>,
}

/// A pose refined from shared sightings ([`crate::twin::refine`]) and what it did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PoseRefinement {
    /// When it was stored (RFC 3339).
    pub refined_at: String,
    /// The `source` of the pose it replaced (`correspondences`, `extrinsics` or `refinement`).
    pub previous_source: String,
    /// Start and end of the window of logged frames it came from, seconds (site clock).
    pub window: [f64; 2],
    /// Shared sightings with a view from this camera.
    pub sightings: usize,
    /// Rotation from the previous pose, degrees.
    pub moved_deg: f64,
    /// Distance of the camera centre from the previous one, metres.
    pub moved_m: f64,
    /// Clicks' reprojection RMSE with the previous pose and with this one, pixels.
    pub click_rmse_px: [f64; 2],
    /// Feet's reprojection RMSE with the previous pose and with this one, pixels.
    pub foot_rmse_px: [f64; 2],
}

/// What [`prepare`] derived from an entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// The intrinsics in force (the entry's, or with a refined focal length).
    pub intrinsics: Intrinsics,
    /// The site → camera transform in force.
    pub extrinsics: Extrinsics,
    /// How they were obtained.
    pub report: CalibrationReport,
    /// The ground correspondences (empty when fewer than 4: no homography).
    pub ground: Vec<Correspondence>,
}

/// Calibrates `record` when it has no extrinsics (else checks the given ones against its
/// correspondences) and fits the ground homography. `Err` is a refusal message for the client.
pub fn prepare(record: &CameraRecord, options: &CalibrationOptions) -> Result<Prepared, String> {
    let n = record.correspondences.len();
    let (intrinsics, extrinsics, mut report) = match record.extrinsics {
        None => {
            let cal = calibrate_record(record, options).map_err(|e| format!("{e} (or give the camera's extrinsics in the entry)"))?;
            let report = CalibrationReport {
                source: "correspondences".into(),
                solver: Some(cal.solver.to_string()),
                correspondences: n,
                inliers: cal.inlier_count(),
                inlier_threshold_px: options.ransac_threshold_px,
                rmse_px: Some(cal.rmse_px),
                residuals_px: cal.residuals_px.iter().map(|r| r.is_finite().then_some(*r)).collect(),
                inlier: cal.inliers.clone(),
                max_rmse_px: options.max_rmse_px,
                ground: None,
                refinement: None,
            };
            (cal.intrinsics, cal.extrinsics, report)
        }
        Some(extrinsics) => {
            let camera = Camera::new(record.width, record.height, record.intrinsics, extrinsics).map_err(|e| format!("camera {:?}: {e}", record.id))?;
            (record.intrinsics, extrinsics, reprojection_report(&camera, &record.correspondences, options))
        }
    };
    let ground = ground_points(&record.correspondences);
    let ground = match GroundHomography::fit(&intrinsics, &ground) {
        Ok(h) => {
            report.ground = Some(GroundReport { points: ground.len(), rmse_m: h.rmse_m() });
            ground
        }
        _ => Vec::new(),
    };
    Ok(Prepared { intrinsics, extrinsics, report, ground })
}

/// How well given extrinsics explain the correspondences.
pub fn reprojection_report(camera: &Camera, correspondences: &[Correspondence], options: &CalibrationOptions) -> CalibrationReport {
    let residuals: Vec<Option<f64>> = correspondences
        .iter()
        .map(|c| camera.project(&Point3::from(c.site)).map(|p| (p - nalgebra::Vector2::from(c.pixel)).norm()).filter(|r| r.is_finite()))
        .collect();
    let finite: Vec<f64> = residuals.iter().flatten().copied().collect();
    let rmse = (!finite.is_empty()).then(|| (finite.iter().map(|r| r * r).sum::<f64>() / finite.len() as f64).sqrt());
    let inlier: Vec<bool> = residuals.iter().map(|r| r.is_some_and(|r| r < options.ransac_threshold_px)).collect();
    CalibrationReport {
        source: "extrinsics".into(),
        solver: None,
        correspondences: correspondences.len(),
        inliers: inlier.iter().filter(|i| **i).count(),
        inlier_threshold_px: options.ransac_threshold_px,
        rmse_px: rmse,
        residuals_px: residuals,
        inlier,
        max_rmse_px: None,
        ground: None,
        refinement: None,
    }
}

/// The correspondences on the ground, chosen without a map (module docs); empty when fewer than 4.
pub fn ground_points(correspondences: &[Correspondence]) -> Vec<Correspondence> {
    let mut kept: Vec<Correspondence> = correspondences.to_vec();
    while kept.len() >= 4 {
        let Some(plane) = fit_plane(&kept) else { return Vec::new() };
        let off = |c: &Correspondence| (c.site[2] - (plane[0] * c.site[0] + plane[1] * c.site[1] + plane[2])).abs();
        let (worst, distance) = kept.iter().enumerate().map(|(i, c)| (i, off(c))).fold((0, -1.0), |a, b| if b.1 > a.1 { b } else { a });
        if distance <= GROUND_TOLERANCE_M {
            return kept;
        }
        kept.swap_remove(worst);
    }
    Vec::new()
}

/// Least-squares `z = a x + b y + c` (centred for conditioning); `None` when the points' x–y
/// positions are (nearly) collinear, e.g. all on one vertical wall.
fn fit_plane(points: &[Correspondence]) -> Option<[f64; 3]> {
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |s, k| s + Vector3::from(k.site)) / n;
    let mut m = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for k in points {
        let v = Vector3::new(k.site[0] - c.x, k.site[1] - c.y, 1.0);
        m += v * v.transpose();
        r += v * (k.site[2] - c.z);
    }
    // Relative conditioning check: a 2-D spread that is flat in one direction fixes no plane.
    let eig = nalgebra::Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]).symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.max());
    if !(hi > 0.0 && lo > 1e-6 * hi) {
        return None;
    }
    let abc = m.try_inverse()? * r;
    Some([abc.x, abc.y, c.z + abc.z - abc.x * c.x - abc.y * c.y])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64) -> Correspondence {
        Correspondence { pixel: [0.0, 0.0], site: [x, y, z] }
    }

    #[test]
    fn ground_points_drop_the_wall_and_keep_a_sloped_ground() {
        // Ground on the plane z = 0.1 x − 0.05 y + 2, plus three points high on a wall.
        let ground = |x: f64, y: f64| at(x, y, 0.1 * x - 0.05 * y + 2.0);
        let mut points = vec![ground(0.0, 0.0), ground(10.0, 0.0), ground(0.0, 10.0), ground(10.0, 10.0), ground(5.0, 3.0)];
        points.extend([at(5.0, 12.0, 5.0), at(6.0, 12.0, 7.5), at(7.0, 12.0, 4.0)]);
        let kept = ground_points(&points);
        assert_eq!(kept.len(), 5);
        assert!(kept.iter().all(|c| c.site[1] < 11.0), "{kept:?}");
    }

    #[test]
    fn ground_points_refuse_a_wall_and_too_few() {
        let wall: Vec<_> = (0..6).map(|i| at(i as f64, 3.0, (i % 3) as f64)).collect();
        assert!(ground_points(&wall).is_empty());
        assert!(ground_points(&[at(0.0, 0.0, 0.0), at(1.0, 0.0, 0.0), at(0.0, 1.0, 0.0)]).is_empty());
    }
}
