//! Refining the cameras' extrinsics from the people several of them saw at once.
//!
//! A camera calibrated from 8–12 clicks with 1.5 px of noise is good to a few tenths of a degree,
//! and that is not good enough for a foot ray: a camera 9 m up sees a worker 50 m away at 10°,
//! where a tilt error of 0.05° moves the foot 0.25 m along the ray. On the synthetic site, single
//! camera positions were 0.34–0.49 m off with calibrated cameras against 0.16–0.26 m with the
//! true ones, while positions seen by two cameras were 0.09–0.15 m off either way.
//!
//! The people themselves carry the missing information. Whenever two cameras see one person's
//! feet at one time, the two foot rays must meet on the ground; over hundreds of such moments the
//! cameras' poses are pinned far better than by the clicks alone. This module solves that jointly
//! (a small bundle adjustment): unknowns are the pose of every camera with enough shared sightings
//! and the ground position (x, y; z from the terrain model) of every sighting; residuals are the
//! reprojection errors of the clicks (which keep the site frame: without them the poses could drift
//! together) and of the feet, each over its own standard deviation. The feet's residuals go
//! through a Huber loss, since a sighting is only as good as the fusion's association behind it.
//!
//! Levenberg–Marquardt on the dense normal equations (at most a few hundred sightings and a
//! handful of cameras: a matrix of a few hundred rows); Jacobians by central differences, per
//! residual block. A camera is moved only when the result still explains its clicks
//! ([`JointOptions::max_click_rmse_px`]); otherwise it keeps its pose and the report says why.

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x6, Point3, Vector2, Vector3};

use super::pose::{Lens, Pose};
use crate::camera::{Correspondence, Extrinsics, Intrinsics};
use crate::error::{Result, TrackingError};

/// One camera as the refinement sees it.
#[derive(Debug, Clone, Copy)]
pub struct JointCamera<'a> {
    /// Intrinsics (distortion included), held fixed.
    pub intrinsics: Intrinsics,
    /// The starting extrinsics (from the clicks).
    pub extrinsics: Extrinsics,
    /// Its clicked correspondences.
    pub clicks: &'a [Correspondence],
}

/// One camera's view of a person's feet at a sighting's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootView {
    /// Camera index into the refinement's cameras.
    pub camera: usize,
    /// Foot pixel, distorted image coordinates.
    pub pixel: [f64; 2],
    /// Its standard deviation, pixels.
    pub std_px: f64,
}

/// A person's feet seen by two or more cameras at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedSighting {
    /// The views (distinct cameras).
    pub views: Vec<FootView>,
    /// Starting ground position (x, y), site frame: the fused position.
    pub start: [f64; 2],
}

/// Settings. `Default` gives the values below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointOptions {
    /// Smallest standard deviation of a click, pixels. Default 1.5. A camera's clicks count with
    /// the larger of this and the spread the starting pose leaves on them (σ per axis from its
    /// residuals, over 2n − 6 degrees of freedom): clicks that the given pose fits to 20 px —
    /// WILDTRACK's shipped calibration against clicks taken from its annotations — are not held to 1.5.
    pub click_std_px: f64,
    /// Huber threshold on a foot's normalised residual. Default 2.5.
    pub huber: f64,
    /// Fewest sightings a camera needs before its pose is refined. Default 30.
    pub min_sightings: usize,
    /// A refined camera whose clicks' RMSE exceeds this and 1.5 × the starting one keeps its
    /// pose, pixels. Default 3.0.
    pub max_click_rmse_px: f64,
    /// Iteration limit. Default 30.
    pub max_iterations: usize,
}

impl Default for JointOptions {
    fn default() -> Self {
        JointOptions { click_std_px: 1.5, huber: 2.5, min_sightings: 30, max_click_rmse_px: 3.0, max_iterations: 30 }
    }
}

/// What happened to one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraOutcome {
    /// The extrinsics to use: refined, or the starting ones.
    pub extrinsics: Extrinsics,
    /// Whether they were refined.
    pub refined: bool,
    /// Sightings that had a view from this camera.
    pub sightings: usize,
    /// Clicks' RMSE before and after, pixels.
    pub click_rmse_px: (f64, f64),
    /// Feet's RMSE before and after (of this camera's views), pixels.
    pub foot_rmse_px: (f64, f64),
    /// Why it was not refined, when it was not.
    pub kept_because: Option<String>,
}

/// The refinement's result.
#[derive(Debug, Clone, PartialEq)]
pub struct JointResult {
    /// Per camera, in the input's order.
    pub cameras: Vec<CameraOutcome>,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
}

/// Step of the central differences: radians for rotations, metres for translations and ground positions.
const DIFF_STEP: f64 = 1e-6;

/// See the module docs. `ground` gives the terrain height at (x, y).
pub fn refine_from_people(
    cameras: &[JointCamera<'_>],
    sightings: &[SharedSighting],
    ground: &dyn Fn(f64, f64) -> Option<f64>,
    options: &JointOptions,
) -> Result<JointResult> {
    if !(options.click_std_px > 0.0 && options.huber > 0.0 && options.max_click_rmse_px > 0.0) {
        return Err(TrackingError::Input("joint refinement: standard deviations and limits must be positive".into()));
    }
    if let Some(v) =
        sightings.iter().flat_map(|s| &s.views).find(|v| v.camera >= cameras.len() || !(v.std_px > 0.0) || !v.pixel.iter().all(|p| p.is_finite()))
    {
        return Err(TrackingError::Input(format!(
            "joint refinement: a foot view of camera {} is invalid (unknown camera, non-positive std or non-finite pixel)",
            v.camera
        )));
    }
    let lenses: Vec<Lens> = cameras.iter().map(|c| Lens::new(&c.intrinsics)).collect();
    let start: Vec<Pose> =
        cameras.iter().map(|c| Pose { rotation: c.extrinsics.rotation_matrix(), translation: c.extrinsics.translation_vector() }).collect();
    // Views that do not project at the starting poses (behind a camera, outside its lens model) or
    // sightings with no ground under them cannot be scored; a sighting needs two usable views.
    let sightings: Vec<SharedSighting> = sightings
        .iter()
        .filter_map(|s| {
            let z = ground(s.start[0], s.start[1])?;
            let x = Point3::new(s.start[0], s.start[1], z);
            let views: Vec<FootView> = s.views.iter().filter(|v| lenses[v.camera].project_camera_point(&start[v.camera].to_camera(&x)).is_some()).copied().collect();
            (views.len() >= 2).then(|| SharedSighting { views, start: s.start })
        })
        .collect();
    let sightings = &sightings[..];
    let counts: Vec<usize> = (0..cameras.len()).map(|c| sightings.iter().filter(|s| s.views.iter().any(|v| v.camera == c)).count()).collect();
    // Cameras with enough sightings and clicks move; the others are fixed anchors.
    let slot: Vec<Option<usize>> = {
        let mut next = 0;
        (0..cameras.len())
            .map(|c| {
                (counts[c] >= options.min_sightings && cameras[c].clicks.len() >= 4).then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect()
    };
    let moving = slot.iter().flatten().count();
    let mut problem = Problem { cameras, lenses: &lenses, sightings, ground, options, slot: &slot, moving, click_std: Vec::new() };
    problem.click_std = (0..cameras.len())
        .map(|c| {
            let n = cameras[c].clicks.len() as f64;
            let spread = if n > 3.0 { problem.click_rmse(c, &start[c]) * (n / (2.0 * n - 6.0)).sqrt() } else { 0.0 };
            if spread.is_finite() { spread.max(options.click_std_px) } else { options.click_std_px }
        })
        .collect();
    let start_points: Vec<[f64; 2]> = sightings.iter().map(|s| s.start).collect();
    let mut state = State { poses: start.clone(), points: start_points.clone() };
    let mut iterations = 0;
    if moving > 0 {
        iterations = problem.solve(&mut state);
    }
    let outcomes = (0..cameras.len())
        .map(|c| {
            let before = (problem.click_rmse(c, &start[c]), problem.foot_rmse(c, &start, &start_points));
            let after = (problem.click_rmse(c, &state.poses[c]), problem.foot_rmse(c, &state.poses, &state.points));
            let kept_because = if slot[c].is_none() {
                Some(format!("{} shared sightings and {} clicks (needs {} and 4)", counts[c], cameras[c].clicks.len(), options.min_sightings))
            } else if !(after.0 <= options.max_click_rmse_px.max(1.5 * before.0)) {
                Some(format!("refined pose explains the clicks to {:.2} px only (given pose {:.2}, limit {:.2})", after.0, before.0, options.max_click_rmse_px))
            } else if !(after.1 < before.1) {
                Some(format!("feet not better explained ({:.2} px against {:.2})", after.1, before.1))
            } else {
                None
            };
            let refined = kept_because.is_none();
            let pose = if refined { state.poses[c] } else { start[c] };
            CameraOutcome {
                extrinsics: pose.extrinsics(),
                refined,
                sightings: counts[c],
                click_rmse_px: (before.0, after.0),
                foot_rmse_px: (before.1, after.1),
                kept_because,
            }
        })
        .collect();
    Ok(JointResult { cameras: outcomes, iterations })
}

struct Problem<'a> {
    cameras: &'a [JointCamera<'a>],
    lenses: &'a [Lens],
    sightings: &'a [SharedSighting],
    ground: &'a dyn Fn(f64, f64) -> Option<f64>,
    options: &'a JointOptions,
    slot: &'a [Option<usize>],
    moving: usize,
    /// Per camera, the σ its clicks count with.
    click_std: Vec<f64>,
}

#[derive(Clone)]
struct State {
    poses: Vec<Pose>,
    points: Vec<[f64; 2]>,
}

impl Problem<'_> {
    fn site(&self, p: &[f64; 2]) -> Option<Point3<f64>> {
        (self.ground)(p[0], p[1]).map(|z| Point3::new(p[0], p[1], z))
    }

    /// Pixel residual (projection − measurement), `None` when the point does not project.
    fn residual(&self, camera: usize, pose: &Pose, x: &Point3<f64>, pixel: &[f64; 2]) -> Option<Vector2<f64>> {
        self.lenses[camera].project_camera_point(&pose.to_camera(x)).map(|p| p - Vector2::new(pixel[0], pixel[1]))
    }

    fn click_rmse(&self, c: usize, pose: &Pose) -> f64 {
        let clicks = self.cameras[c].clicks;
        let sum: f64 =
            clicks.iter().map(|k| self.residual(c, pose, &Point3::from(k.site), &k.pixel).map_or(f64::INFINITY, |r| r.norm_squared())).sum();
        (sum / clicks.len().max(1) as f64).sqrt()
    }

    fn foot_rmse(&self, c: usize, poses: &[Pose], points: &[[f64; 2]]) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for (s, p) in self.sightings.iter().zip(points) {
            let Some(x) = self.site(p) else { continue };
            for v in s.views.iter().filter(|v| v.camera == c) {
                if let Some(r) = self.residual(c, &poses[c], &x, &v.pixel) {
                    sum += r.norm_squared();
                    n += 1;
                }
            }
        }
        if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() }
    }

    /// The robust cost: clicks squared over their σ², feet through Huber.
    fn cost(&self, state: &State) -> f64 {
        let mut cost = 0.0;
        for (c, pose) in state.poses.iter().enumerate().filter(|(c, _)| self.slot[*c].is_some()) {
            for k in self.cameras[c].clicks {
                cost += self.residual(c, pose, &Point3::from(k.site), &k.pixel).map_or(f64::INFINITY, |r| r.norm_squared())
                    / self.click_std[c].powi(2);
            }
        }
        for (s, p) in self.sightings.iter().zip(&state.points) {
            let Some(x) = self.site(p) else { continue };
            for v in &s.views {
                match self.residual(v.camera, &state.poses[v.camera], &x, &v.pixel) {
                    Some(r) => cost += huber(r.norm() / v.std_px, self.options.huber),
                    None => return f64::INFINITY,
                }
            }
        }
        cost
    }

    /// Normal equations JᵀWJ, JᵀWr at `state`; parameters: 6 per moving camera, then 2 per sighting.
    fn normal_equations(&self, state: &State) -> (DMatrix<f64>, DVector<f64>) {
        let n = 6 * self.moving + 2 * self.sightings.len();
        let (mut h, mut g) = (DMatrix::zeros(n, n), DVector::zeros(n));
        let pose_jacobian = |c: usize, x: &Point3<f64>, pixel: &[f64; 2]| -> Option<Matrix2x6<f64>> {
            let mut j = Matrix2x6::zeros();
            for k in 0..6 {
                let mut d = [0.0; 6];
                d[k] = DIFF_STEP;
                let (w, t) = (Vector3::new(d[0], d[1], d[2]), Vector3::new(d[3], d[4], d[5]));
                let plus = self.residual(c, &state.poses[c].perturbed(&w, &t), x, pixel)?;
                let minus = self.residual(c, &state.poses[c].perturbed(&-w, &-t), x, pixel)?;
                j.set_column(k, &((plus - minus) / (2.0 * DIFF_STEP)));
            }
            Some(j)
        };
        for (c, pose) in state.poses.iter().enumerate() {
            let Some(slot) = self.slot[c] else { continue };
            let w = 1.0 / self.click_std[c].powi(2);
            for k in self.cameras[c].clicks {
                let x = Point3::from(k.site);
                let (Some(r), Some(j)) = (self.residual(c, pose, &x, &k.pixel), pose_jacobian(c, &x, &k.pixel)) else { continue };
                let o = 6 * slot;
                h.view_mut((o, o), (6, 6)).add_assign(j.transpose() * j * w);
                g.rows_mut(o, 6).add_assign(j.transpose() * r * w);
            }
        }
        for (i, (s, p)) in self.sightings.iter().zip(&state.points).enumerate() {
            let Some(x) = self.site(p) else { continue };
            let po = 6 * self.moving + 2 * i;
            for v in &s.views {
                let pose = &state.poses[v.camera];
                let Some(r) = self.residual(v.camera, pose, &x, &v.pixel) else { continue };
                // Ground-position Jacobian (x, y; z follows the terrain).
                let mut jp = Matrix2::zeros();
                let mut ok = true;
                for k in 0..2 {
                    let mut a = *p;
                    let mut b = *p;
                    a[k] += DIFF_STEP * 100.0;
                    b[k] -= DIFF_STEP * 100.0;
                    match (
                        self.site(&a).and_then(|xa| self.residual(v.camera, pose, &xa, &v.pixel)),
                        self.site(&b).and_then(|xb| self.residual(v.camera, pose, &xb, &v.pixel)),
                    ) {
                        (Some(ra), Some(rb)) => jp.set_column(k, &((ra - rb) / (2.0 * DIFF_STEP * 100.0))),
                        _ => ok = false,
                    }
                }
                if !ok {
                    continue;
                }
                // Huber as iteratively re-weighted least squares.
                let e = r.norm() / v.std_px;
                let w = huber_weight(e, self.options.huber) / v.std_px.powi(2);
                h.view_mut((po, po), (2, 2)).add_assign(jp.transpose() * jp * w);
                g.rows_mut(po, 2).add_assign(jp.transpose() * r * w);
                if let Some(slot) = self.slot[v.camera] {
                    let Some(jc) = pose_jacobian(v.camera, &x, &v.pixel) else { continue };
                    let o = 6 * slot;
                    h.view_mut((o, o), (6, 6)).add_assign(jc.transpose() * jc * w);
                    g.rows_mut(o, 6).add_assign(jc.transpose() * r * w);
                    let cross = jc.transpose() * jp * w;
                    h.view_mut((o, po), (6, 2)).add_assign(&cross);
                    h.view_mut((po, o), (2, 6)).add_assign(cross.transpose());
                }
            }
        }
        (h, g)
    }

    fn apply(&self, state: &State, step: &DVector<f64>) -> State {
        let mut next = state.clone();
        for (c, slot) in self.slot.iter().enumerate() {
            if let Some(s) = slot {
                let d = step.rows(6 * s, 6);
                next.poses[c] = state.poses[c].perturbed(&Vector3::new(d[0], d[1], d[2]), &Vector3::new(d[3], d[4], d[5]));
            }
        }
        for (i, p) in next.points.iter_mut().enumerate() {
            let o = 6 * self.moving + 2 * i;
            p[0] += step[o];
            p[1] += step[o + 1];
        }
        next
    }

    /// Levenberg–Marquardt (Marquardt damping); returns the iterations taken.
    fn solve(&self, state: &mut State) -> usize {
        let mut current = self.cost(state);
        let mut damping = 1e-3;
        let mut iterations = 0;
        while iterations < self.options.max_iterations && current.is_finite() {
            iterations += 1;
            let (h, g) = self.normal_equations(state);
            let mut damped = h.clone();
            for i in 0..h.nrows() {
                damped[(i, i)] += damping * h[(i, i)].max(1e-9);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-&g))) else {
                damping *= 4.0;
                continue;
            };
            let next = self.apply(state, &step);
            let cost = self.cost(&next);
            if cost < current {
                let gain = current - cost;
                *state = next;
                current = cost;
                damping = (damping / 3.0).max(1e-12);
                if gain < 1e-9 * current {
                    break;
                }
            } else {
                damping *= 4.0;
                if damping > 1e12 {
                    break;
                }
            }
        }
        iterations
    }
}

/// Huber's loss of a normalised residual `e` with threshold `k` (½e² inside, linear outside),
/// times two so that it equals e² inside.
fn huber(e: f64, k: f64) -> f64 {
    if e <= k { e * e } else { 2.0 * k * e - k * k }
}

/// The IRLS weight of Huber's loss.
fn huber_weight(e: f64, k: f64) -> f64 {
    if e <= k { 1.0 } else { k / e }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Distortion};

    fn intrinsics() -> Intrinsics {
        Intrinsics { fx: 1400.0, fy: 1400.0, cx: 959.5, cy: 539.5, distortion: Distortion::none() }
    }

    /// Deterministic normal noise.
    fn noise(seed: &mut u64) -> f64 {
        let mut u = || {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            ((*seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }

    #[test]
    fn two_cameras_calibrated_from_noisy_clicks_place_feet_better_after_the_people_they_share() {
        let truth = [
            Extrinsics::look_at(&Point3::new(-30.0, -30.0, 9.0), &Point3::new(0.0, 0.0, 0.0)).unwrap(),
            Extrinsics::look_at(&Point3::new(30.0, -30.0, 9.0), &Point3::new(0.0, 0.0, 0.0)).unwrap(),
        ];
        let cams: Vec<Camera> = truth.iter().map(|e| Camera::new(1920, 1080, intrinsics(), *e).unwrap()).collect();
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        // Clicks: eight ground-level marks and posts per camera, exact here (the start is perturbed instead).
        let marks: Vec<Point3<f64>> =
            (0..8).map(|k| Point3::new(-12.0 + 3.5 * k as f64, -6.0 + 2.0 * (k % 4) as f64, if k % 3 == 0 { 2.5 } else { 0.0 })).collect();
        let clicks: Vec<Vec<Correspondence>> = cams
            .iter()
            .map(|c| {
                marks
                    .iter()
                    .map(|m| {
                        let p = c.project(m).unwrap();
                        Correspondence { pixel: [p.x + 1.5 * noise(&mut seed), p.y + 1.5 * noise(&mut seed)], site: [m.x, m.y, m.z] }
                    })
                    .collect()
            })
            .collect();
        // Shared sightings of feet on flat ground, 2 px of noise.
        let sightings: Vec<SharedSighting> = (0..200)
            .map(|k| {
                let x = Point3::new(-15.0 + 30.0 * ((k * 37) % 200) as f64 / 200.0, -5.0 + 25.0 * ((k * 91) % 200) as f64 / 200.0, 0.0);
                let views = cams
                    .iter()
                    .enumerate()
                    .map(|(c, cam)| {
                        let p = cam.project(&x).unwrap();
                        FootView { camera: c, pixel: [p.x + 2.0 * noise(&mut seed), p.y + 2.0 * noise(&mut seed)], std_px: 2.0 }
                    })
                    .collect();
                SharedSighting { views, start: [x.x + 0.3, x.y - 0.3] }
            })
            .collect();
        // Starting poses: each camera calibrated from its clicks alone.
        let start: Vec<Extrinsics> = clicks
            .iter()
            .map(|k| {
                crate::calibration::calibrate(1920, 1080, &intrinsics(), k, &crate::calibration::CalibrationOptions::default()).unwrap().extrinsics
            })
            .collect();
        let joint: Vec<JointCamera> = (0..2).map(|c| JointCamera { intrinsics: intrinsics(), extrinsics: start[c], clicks: &clicks[c] }).collect();
        let flat = |_: f64, _: f64| Some(0.0);
        let result = refine_from_people(&joint, &sightings, &flat, &JointOptions::default()).unwrap();
        // What matters is where a foot pixel lands: back-project the true image of ground points
        // 20–50 m from the cameras onto z = 0 through each pose.
        let ground_error = |c: usize, e: &Extrinsics| -> f64 {
            let cam = Camera::new(1920, 1080, intrinsics(), *e).unwrap();
            let probes: Vec<Point3<f64>> = (0..49).map(|k| Point3::new(-12.0 + 4.0 * (k % 7) as f64, -8.0 + 4.0 * (k / 7) as f64, 0.0)).collect();
            let errors: Vec<f64> = probes
                .iter()
                .map(|x| {
                    let (o, d) = cam.pixel_to_ray(&cams[c].project(x).unwrap()).unwrap();
                    let hit = o + d * (-o.z / d.z);
                    (hit - x).norm()
                })
                .collect();
            errors.iter().sum::<f64>() / errors.len() as f64
        };
        for (c, out) in result.cameras.iter().enumerate() {
            assert!(out.refined, "{out:?}");
            let (before, after) = (ground_error(c, &start[c]), ground_error(c, &out.extrinsics));
            // Measured: 0.130 → 0.089 m and 0.615 → 0.099 m; what is left is mostly the clicks' own
            // limit on where the pair of cameras sits in the site frame, which shared feet cannot see.
            assert!(after < 0.8 * before, "camera {c}: feet {before:.3} m → {after:.3} m off ({} iterations)", result.iterations);
            assert!(out.foot_rmse_px.1 < 2.5 && out.click_rmse_px.1 < 2.5, "{out:?}");
        }
    }

    #[test]
    fn a_camera_with_too_few_sightings_keeps_its_pose_and_says_why() {
        let e = Extrinsics::look_at(&Point3::new(0.0, -30.0, 9.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
        let joint = [JointCamera { intrinsics: intrinsics(), extrinsics: e, clicks: &[] }];
        let result = refine_from_people(&joint, &[], &|_, _| Some(0.0), &JointOptions::default()).unwrap();
        assert!(!result.cameras[0].refined);
        assert_eq!(result.cameras[0].extrinsics, e);
        assert!(result.cameras[0].kept_because.as_deref().unwrap().contains("0 shared sightings"));
    }

    #[test]
    fn invalid_views_are_refused() {
        let e = Extrinsics::look_at(&Point3::new(0.0, -30.0, 9.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
        let joint = [JointCamera { intrinsics: intrinsics(), extrinsics: e, clicks: &[] }];
        let s = [SharedSighting { views: vec![FootView { camera: 3, pixel: [1.0, 1.0], std_px: 2.0 }], start: [0.0, 0.0] }];
        assert!(refine_from_people(&joint, &s, &|_, _| Some(0.0), &JointOptions::default()).is_err());
    }
}
