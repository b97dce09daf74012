//! One Gauss–Newton step of point-to-plane alignment (Chen & Medioni; Low 2004's linearisation).
//!
//! For a source point p (already moved by the current estimate), its target match q with normal n and
//! a weight w, the residual is r = n·(p − q). Rotating by a small ω and translating by τ changes it
//! to r + ω·(p × n) + τ·n, so J = [p × n; n] and the step solves (Σ w J Jᵀ) x = −Σ w J r. The step is
//! applied as the exact rotation exp(ω) and τ.
//!
//! The 6×6 normal matrix also says how well-posed the problem is: after scaling its rotational block
//! by the spread of the points (so rotation and translation share units), the ratio of its smallest
//! to largest eigenvalue is near zero when some motion (sliding along a plane, spinning about a
//! cylinder's axis) leaves every residual unchanged.

use nalgebra::{Isometry3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

/// The result of one linearised step.
#[derive(Debug, Clone, Copy)]
pub struct PlaneStep {
    /// The increment, to be applied on the left of the current estimate.
    pub delta: Isometry3<f64>,
    /// Smallest over largest eigenvalue of the scaled normal matrix (0 = unconstrained motion).
    pub conditioning: f64,
}

/// Solves one step from `(moved source point, target point, target normal, weight)` tuples. `None`
/// when fewer than six tuples or the normal matrix is singular.
pub fn point_to_plane_step(
    terms: impl Iterator<Item = (Point3<f64>, Point3<f64>, Vector3<f64>, f64)> + Clone,
) -> Option<PlaneStep> {
    let (mut h, mut b) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
    let mut centroid = Vector3::zeros();
    let mut n = 0usize;
    let mut wsum = 0.0;
    for (p, _, _, w) in terms.clone() {
        centroid += p.coords * w;
        wsum += w;
        n += 1;
    }
    if n < 6 || wsum <= 0.0 {
        return None;
    }
    centroid /= wsum;
    // Linearise about the weighted centroid: better conditioned than about the origin.
    let mut spread = 0.0;
    for (p, q, nrm, w) in terms {
        let pc = p.coords - centroid;
        let r = nrm.dot(&(p - q));
        let c = pc.cross(&nrm);
        let j = Vector6::new(c.x, c.y, c.z, nrm.x, nrm.y, nrm.z);
        h += j * j.transpose() * w;
        b += j * (r * w);
        spread += pc.norm_squared() * w;
    }
    let spread = (spread / wsum).sqrt().max(1e-12);
    let x = h.cholesky()?.solve(&(-b));
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut scale = Matrix6::identity();
    for i in 0..3 {
        scale[(i, i)] = 1.0 / spread;
    }
    let hs = scale * h * scale;
    let eig = hs.symmetric_eigen().eigenvalues;
    let (mn, mx) = eig.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    let conditioning = if mx > 0.0 { (mn / mx).max(0.0) } else { 0.0 };
    let omega = Vector3::new(x[0], x[1], x[2]);
    let tau = Vector3::new(x[3], x[4], x[5]);
    let rot = Rotation3::new(omega);
    // p' = R (p − c) + c + τ  ⇒  translation = c − R c + τ.
    let t = centroid - rot * centroid + tau;
    Some(PlaneStep {
        delta: Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&rot)),
        conditioning,
    })
}
