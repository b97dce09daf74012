//! Camera calibration: the extrinsics (and optionally the focal length) of a camera from ≥ 4
//! pixel ↔ site correspondences, as a user clicks them on the image and on the map.
//!
//! The pipeline is [`calibrate`]:
//! 1. check the input (≥ 4 finite correspondences; site points neither at one spot nor on a line,
//!    judged from their covariance eigenvalues in `spread`);
//! 2. undistort the pixels with the known lens into normalised coordinates, where the minimal
//!    solvers work: `epnp` for points spread in 3D, `planar` (homography decomposition) for
//!    (near-)coplanar ones, where EPnP is degenerate;
//! 3. `ransac` over four-point samples scored by reprojection error in pixels;
//! 4. refit on all inliers, then Levenberg–Marquardt (`refine`) on the reprojection error in
//!    *distorted* pixels — the real measurement — re-selecting inliers until they stop changing;
//! 5. refuse results that cannot be trusted (too few inliers, RMSE above the caller's limit).
//!
//! **Support rule**: a pose needs at least 4 inliers *and* at least half of the correspondences.
//! Clicked correspondences are few and chosen; when more than half disagree with the best pose, it
//! is likelier that the intrinsics or the pairing are wrong than that the pose is right.
//!
//! Module names: `pose` holds the shared projection maths and [`pose_difference`]; `options`
//! the settings and result types.

mod epnp;
pub mod from_people;
mod options;
mod planar;
mod pose;
mod ransac;
mod refine;
mod spread;

use nalgebra::{Point3, Vector2};

pub use options::{Calibration, CalibrationOptions, Solver};
pub use pose::pose_difference;

use crate::camera::{Camera, CameraRecord, Correspondence, Extrinsics, Intrinsics};
use crate::error::{Result, TrackingError};
use pose::{Lens, Pose, MIN_DEPTH};
use ransac::{Consensus, Problem};
use spread::{Shape, Spread};

/// Rounds of "refine on the inliers, re-select the inliers" at most.
const MAX_REFINE_ROUNDS: usize = 4;

/// Calibrates one camera of `width`×`height` pixels with known `intrinsics` (distortion included)
/// from its correspondences. Errors ([`TrackingError::Input`]) say what is wrong with the input and
/// what to do about it.
pub fn calibrate(width: u32, height: u32, intrinsics: &Intrinsics, correspondences: &[Correspondence], options: &CalibrationOptions) -> Result<Calibration> {
    options.validate()?;
    let identity = Extrinsics { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation: [0.0; 3] };
    Camera::new(width, height, *intrinsics, identity)?;
    let n = correspondences.len();
    if n < ransac::SAMPLE_SIZE {
        return Err(input(format!("{n} correspondences given, at least 4 are needed: click more points spread over the image")));
    }
    if let Some(i) = correspondences.iter().position(|c| !c.pixel.iter().chain(&c.site).all(|v| v.is_finite())) {
        return Err(input(format!("correspondence {i} has a non-finite pixel or site coordinate")));
    }
    let lens = Lens::new(intrinsics);
    let sites: Vec<Point3<f64>> = correspondences.iter().map(|c| Point3::from(c.site)).collect();
    let pixels: Vec<[f64; 2]> = correspondences.iter().map(|c| c.pixel).collect();
    let normalised = pixels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            lens.normalised(p).ok_or_else(|| {
                input(format!("pixel [{}, {}] of correspondence {i} lies outside the region where the lens distortion can be undone: check it and the distortion coefficients", p[0], p[1]))
            })
        })
        .collect::<Result<Vec<Vector2<f64>>>>()?;
    check_shape(&sites)?;

    let problem = Problem { sites: &sites, pixels: &pixels, normalised: &normalised, lens: &lens };
    let consensus = ransac::ransac(&problem, options.ransac_threshold_px, options.ransac_iterations)
        .ok_or_else(|| input("no four correspondences gave a pose: spread the site points out (not three on a line) and check the pixel↔site pairing".to_string()))?;
    check_support(&problem, &consensus, options.ransac_threshold_px)?;

    let (mut pose, solver) = refit(&problem, &consensus);
    let mut lens_now = lens;
    let mut inliers = consensus.inliers;
    let mut iterations = 0;
    for _ in 0..MAX_REFINE_ROUNDS {
        let chosen: Vec<usize> = (0..n).filter(|&i| inliers[i]).collect();
        let inlier_sites: Vec<Point3<f64>> = chosen.iter().map(|&i| sites[i]).collect();
        let inlier_pixels: Vec<[f64; 2]> = chosen.iter().map(|&i| pixels[i]).collect();
        let refined = refine::refine(pose, &lens, options.refine_focal, &inlier_sites, &inlier_pixels);
        iterations += refined.iterations;
        pose = refined.pose;
        lens_now = refined.lens;
        let rescored = Problem { lens: &lens_now, ..problem };
        let (next, _) = ransac::score(&rescored, &pose, options.ransac_threshold_px);
        if next == inliers {
            break;
        }
        inliers = next;
        check_support(&rescored, &Consensus { pose, solver, inliers: inliers.clone() }, options.ransac_threshold_px)?;
    }

    let residuals_px: Vec<f64> = sites.iter().zip(&pixels).map(|(s, p)| lens_now.residual(&pose, s, p)).collect();
    let inliers: Vec<bool> = residuals_px.iter().map(|r| *r < options.ransac_threshold_px).collect();
    let final_problem = Problem { lens: &lens_now, ..problem };
    check_support(&final_problem, &Consensus { pose, solver, inliers: inliers.clone() }, options.ransac_threshold_px)?;
    let count = inliers.iter().filter(|i| **i).count();
    let sum_sq: f64 = residuals_px.iter().zip(&inliers).filter(|(_, i)| **i).map(|(r, _)| r * r).sum();
    let rmse_px = (sum_sq / count as f64).sqrt();
    if let Some(limit) = options.max_rmse_px.filter(|limit| rmse_px > *limit) {
        return Err(input(format!(
            "reprojection RMSE {rmse_px:.2} px over {count} inliers exceeds the limit of {limit} px: check the intrinsics (or refine the focal length) and re-click the worst points"
        )));
    }
    Ok(Calibration { extrinsics: pose.extrinsics(), intrinsics: lens_now.intrinsics(), rmse_px, residuals_px, inliers, solver, iterations })
}

/// [`calibrate`] for one `cameras.json` record; errors name the camera.
pub fn calibrate_record(record: &CameraRecord, options: &CalibrationOptions) -> Result<Calibration> {
    calibrate(record.width, record.height, &record.intrinsics, &record.correspondences, options)
        .map_err(|e| input(format!("camera {:?}: {e}", record.id)))
}

fn input(message: String) -> TrackingError {
    TrackingError::Input(message)
}

/// Refuses site points that fix no pose: all at one spot, or on one line (a pose could still spin
/// about that line).
fn check_shape(sites: &[Point3<f64>]) -> Result<()> {
    let spread = Spread::of(sites.iter())
        .ok_or_else(|| input("site coordinates are too large to calibrate with: use site-frame metres (a local origin), not global coordinates".into()))?;
    match spread.shape() {
        Shape::Identical => Err(input(format!(
            "all {} site points are at (nearly) the same place: click points spread over the scene",
            sites.len()
        ))),
        Shape::Collinear => Err(input(format!(
            "the {} site points lie on one line (spread {:.3} m along it, {:.2e} m across): add correspondences off the line",
            sites.len(),
            spread.sigma[0],
            spread.sigma[1]
        ))),
        Shape::Planar | Shape::General => Ok(()),
    }
}

/// The initial pose for refinement: the solver refitted on all inliers, or the RANSAC hypothesis
/// when that explains the inliers better.
fn refit(problem: &Problem, consensus: &Consensus) -> (Pose, Solver) {
    let chosen: Vec<usize> = (0..problem.sites.len()).filter(|&i| consensus.inliers[i]).collect();
    let inlier_cost = |pose: &Pose| {
        chosen.iter().map(|&i| problem.lens.residual(pose, &problem.sites[i], &problem.pixels[i]).powi(2)).sum::<f64>()
    };
    match ransac::initial_pose(problem, &chosen) {
        Some((pose, solver)) if inlier_cost(&pose) < inlier_cost(&consensus.pose) => (pose, solver),
        _ => (consensus.pose, consensus.solver),
    }
}

/// Enforces the support rule (module docs); when it fails because correspondences would fit only
/// behind the camera, says so.
fn check_support(problem: &Problem, consensus: &Consensus, threshold_px: f64) -> Result<()> {
    let n = problem.sites.len();
    let count = consensus.count();
    let needed = ransac::SAMPLE_SIZE.max(n.div_ceil(2));
    if count >= needed {
        return Ok(());
    }
    // A point behind the camera whose mirror image through the centre reprojects within the gate
    // fits the pose's ray but on the wrong side: a wrong pairing or a flipped axis.
    let behind = (0..n)
        .filter(|&i| {
            let c = consensus.pose.to_camera(&problem.sites[i]);
            c.z < -MIN_DEPTH
                && problem.lens.project_camera_point(&-c).is_some_and(|p| (p - Vector2::from(problem.pixels[i])).norm() < threshold_px)
        })
        .count();
    if behind > 0 {
        return Err(input(format!(
            "{behind} of {n} correspondences fit the best pose only behind the camera (z_cam < 0) and {count} in front: \
             check that each pixel belongs to its site point and the site axes (x east, y north, z up)"
        )));
    }
    Err(input(format!(
        "only {count} of {n} correspondences agree on one pose within {threshold_px} px (need {needed}: at least 4 and half of them): \
         check for mistyped or swapped points, the intrinsics, or raise the RANSAC threshold"
    )))
}
