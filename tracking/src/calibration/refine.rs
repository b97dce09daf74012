//! Levenberg–Marquardt on the reprojection error in distorted pixels — the quantity the user
//! actually measured by clicking — over the inlier correspondences.
//!
//! Parameters: a rotation increment ω (axis-angle, applied on the left: `R ← exp(ω) R`, so there is
//! no singularity at 180° and the Jacobian is `−[R X]ₓ`), the translation, and with `refine_focal`
//! a scale `s` on both focal lengths (aspect and principal point kept). The Jacobian is analytic:
//! `∂pixel/∂x_cam = diag(fx, fy) · J_distortion(n) · ∂n/∂x_cam` with `n = (x/z, y/z)`. Damping is
//! Marquardt's (`JᵀJ + μ diag(JᵀJ)`), μ divided by 3 after an accepted step and multiplied by 4
//! after a rejected one; a step that would put an inlier behind the camera is rejected. It stops
//! when the cost falls by less than [`RELATIVE_COST_TOLERANCE`] of itself, when the cost or the
//! step is at rounding level, when μ grows past [`MAX_DAMPING`], or after [`MAX_ITERATIONS`].

use nalgebra::{DMatrix, DVector, Matrix2x3, Point3, Vector2, Vector3};

use super::pose::{Lens, Pose};

/// Stop when an accepted step lowers the cost by less than this fraction of it.
pub(crate) const RELATIVE_COST_TOLERANCE: f64 = 1e-14;
/// Stop when a step is smaller than this fraction of the parameters' size (|t| + 1).
const STEP_TOLERANCE: f64 = 1e-15;
/// Iteration limit (accepted and rejected steps both count).
pub(crate) const MAX_ITERATIONS: usize = 200;
/// Damping beyond which no useful step is left.
const MAX_DAMPING: f64 = 1e16;
/// Initial damping, relative to the diagonal of JᵀJ.
const INITIAL_DAMPING: f64 = 1e-3;

/// The refined pose and lens and how many iterations it took.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Refined {
    pub pose: Pose,
    pub lens: Lens,
    pub iterations: usize,
}

/// Sum of squared pixel residuals; infinite when a point does not project.
pub(crate) fn cost(pose: &Pose, lens: &Lens, sites: &[Point3<f64>], pixels: &[[f64; 2]]) -> f64 {
    sites.iter().zip(pixels).map(|(s, p)| lens.residual(pose, s, p).powi(2)).sum()
}

/// Refines `pose` (and the focal scale of `lens` when `refine_focal`) from a starting point where
/// every point projects.
pub(crate) fn refine(pose: Pose, lens: &Lens, refine_focal: bool, sites: &[Point3<f64>], pixels: &[[f64; 2]]) -> Refined {
    let base = *lens;
    let dims = if refine_focal { 7 } else { 6 };
    let mut state = (pose, 1.0f64);
    let mut current = cost(&pose, lens, sites, pixels);
    let mut damping = INITIAL_DAMPING;
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS && current.is_finite() && current > 1e-28 * sites.len() as f64 {
        iterations += 1;
        let lens_now = base.with_focal_scale(state.1);
        let Some((jtj, jtr)) = normal_equations(&state.0, &lens_now, &base, dims, sites, pixels) else { break };
        let mut damped = jtj.clone();
        for i in 0..dims {
            damped[(i, i)] += damping * jtj[(i, i)].max(1e-12);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-&jtr))) else {
            damping *= 4.0;
            if damping > MAX_DAMPING { break }
            continue;
        };
        // A step below rounding level of the parameters cannot lower the cost any more.
        let size = state.0.translation.norm() + 1.0;
        if step.norm() < STEP_TOLERANCE * size {
            break;
        }
        let omega = Vector3::new(step[0], step[1], step[2]);
        let dt = Vector3::new(step[3], step[4], step[5]);
        let scale = if refine_focal { state.1 + step[6] } else { state.1 };
        let candidate = (state.0.perturbed(&omega, &dt), scale);
        let candidate_cost = if scale > 0.0 { cost(&candidate.0, &base.with_focal_scale(scale), sites, pixels) } else { f64::INFINITY };
        if candidate_cost < current {
            let gain = (current - candidate_cost) / current;
            state = candidate;
            current = candidate_cost;
            damping = (damping / 3.0).max(1e-12);
            if gain < RELATIVE_COST_TOLERANCE {
                break;
            }
        } else {
            damping *= 4.0;
            if damping > MAX_DAMPING {
                break;
            }
        }
    }
    Refined { pose: state.0, lens: base.with_focal_scale(state.1), iterations }
}

/// JᵀJ and Jᵀr of the stacked pixel residuals; `None` if a point does not project.
fn normal_equations(pose: &Pose, lens: &Lens, base: &Lens, dims: usize, sites: &[Point3<f64>], pixels: &[[f64; 2]]) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let mut jtj = DMatrix::<f64>::zeros(dims, dims);
    let mut jtr = DVector::<f64>::zeros(dims);
    for (site, pixel) in sites.iter().zip(pixels) {
        let rotated = pose.rotation * site.coords;
        let c = rotated + pose.translation;
        let n = lens.normalised_of_camera_point(&c)?;
        let d = lens.distortion.distort(n);
        let residual = Vector2::new(lens.fx * d.x + lens.cx - pixel[0], lens.fy * d.y + lens.cy - pixel[1]);
        let dn_dc = Matrix2x3::new(1.0 / c.z, 0.0, -c.x / (c.z * c.z), 0.0, 1.0 / c.z, -c.y / (c.z * c.z));
        let mut dd_dc = lens.distortion.jacobian(n) * dn_dc;
        dd_dc.row_mut(0).scale_mut(lens.fx);
        dd_dc.row_mut(1).scale_mut(lens.fy);
        // ∂c/∂ω = −[R X]ₓ, ∂c/∂t = I.
        let d_omega = dd_dc * (-rotated.cross_matrix());
        let mut jac = DMatrix::<f64>::zeros(2, dims);
        jac.view_mut((0, 0), (2, 3)).copy_from(&d_omega);
        jac.view_mut((0, 3), (2, 3)).copy_from(&dd_dc);
        if dims == 7 {
            jac[(0, 6)] = base.fx * d.x;
            jac[(1, 6)] = base.fy * d.y;
        }
        jtj += jac.transpose() * &jac;
        jtr += jac.transpose() * residual;
    }
    Some((jtj, jtr))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Extrinsics, Intrinsics};

    #[test]
    fn converges_back_to_the_true_pose_and_focal() {
        let k = Intrinsics { fx: 1000.0, fy: 990.0, cx: 960.0, cy: 540.0, distortion: Distortion([-0.15, 0.03, 2e-4, -1e-4, 0.0]) };
        let truth = Pose::from_extrinsics(&Extrinsics::look_at(&Point3::new(-8.0, -10.0, 6.0), &Point3::new(4.0, 4.0, 0.0)).unwrap());
        let lens = Lens::new(&k);
        let sites: Vec<Point3<f64>> = (0..30).map(|i| Point3::new((i % 6) as f64 * 1.7, (i / 6) as f64 * 2.1, ((i * 7) % 5) as f64 * 0.6)).collect();
        let pixels: Vec<[f64; 2]> = sites.iter().map(|s| { let p = lens.project_camera_point(&truth.to_camera(s)).unwrap(); [p.x, p.y] }).collect();
        let start = truth.perturbed(&Vector3::new(0.02, -0.01, 0.015), &Vector3::new(0.3, -0.2, 0.4));
        let wrong_focal = Lens::new(&Intrinsics { fx: 1050.0, fy: 1039.5, ..k });
        let r = refine(start, &wrong_focal, true, &sites, &pixels);
        assert!((r.pose.rotation - truth.rotation).abs().max() < 1e-10, "{} iterations", r.iterations);
        assert!((r.pose.translation - truth.translation).norm() < 1e-8);
        assert!((r.lens.fx - 1000.0).abs() < 1e-6 && (r.lens.fy - 990.0).abs() < 1e-6, "{} {}", r.lens.fx, r.lens.fy);
        assert!(cost(&r.pose, &r.lens, &sites, &pixels) < 1e-16);
    }
}
