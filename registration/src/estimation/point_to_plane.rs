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
    let first = terms.clone().next()?.0;
    let mut system = PlaneSystem::new(first);
    for (p, q, n, w) in terms {
        system.add(&p, &q, &n, w);
    }
    system.solve()
}

/// The sums of one point-to-plane linearisation, for callers that gather terms in parallel (fold
/// per thread, [`PlaneSystem::merge`], then [`PlaneSystem::solve`]) instead of collecting them.
///
/// Terms are summed about a fixed reference point (any point near the source, for precision);
/// [`PlaneSystem::solve`] moves the sums exactly to the weighted centroid (J about c equals
/// M · J about c′ with M = [[I, [c′ − c]×], [0, I]], so H = M H′ Mᵀ and b = M b′) and solves there,
/// as [`point_to_plane_step`] does.
#[derive(Debug, Clone, Copy)]
pub struct PlaneSystem {
    reference: Vector3<f64>,
    h: Matrix6<f64>,
    b: Vector6<f64>,
    count: usize,
    wsum: f64,
    /// Σ w (p − reference).
    wp: Vector3<f64>,
    /// Σ w |p − reference|².
    wpp: f64,
}

impl PlaneSystem {
    /// An empty system summing about `reference`.
    pub fn new(reference: Point3<f64>) -> Self {
        PlaneSystem { reference: reference.coords, h: Matrix6::zeros(), b: Vector6::zeros(), count: 0, wsum: 0.0, wp: Vector3::zeros(), wpp: 0.0 }
    }

    /// Adds the term of moved source point `p`, target point `q`, normal `n`, weight `w`.
    #[inline]
    pub fn add(&mut self, p: &Point3<f64>, q: &Point3<f64>, n: &Vector3<f64>, w: f64) {
        let pc = p.coords - self.reference;
        let r = n.dot(&(p - q));
        let c = pc.cross(n);
        let j = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        self.h += j * j.transpose() * w;
        self.b += j * (r * w);
        self.count += 1;
        self.wsum += w;
        self.wp += pc * w;
        self.wpp += pc.norm_squared() * w;
    }

    /// The sum of two systems with the same reference point.
    pub fn merge(mut self, other: &PlaneSystem) -> PlaneSystem {
        debug_assert_eq!(self.reference, other.reference);
        self.h += other.h;
        self.b += other.b;
        self.count += other.count;
        self.wsum += other.wsum;
        self.wp += other.wp;
        self.wpp += other.wpp;
        self
    }

    /// Terms added.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True when no term was added.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Solves the step, linearised about the weighted centroid. `None` when fewer than six terms
    /// or the normal matrix is singular.
    pub fn solve(&self) -> Option<PlaneStep> {
        if self.count < 6 || self.wsum <= 0.0 {
            return None;
        }
        // Linearise about the weighted centroid: better conditioned than about the origin.
        let offset = self.wp / self.wsum;
        let centroid = self.reference + offset;
        let mut m = Matrix6::identity();
        let skew = (-offset).cross_matrix();
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew);
        let h = m * self.h * m.transpose();
        let b = m * self.b;
        let spread = (self.wpp / self.wsum - offset.norm_squared()).max(0.0).sqrt().max(1e-12);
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_moved_to_the_centroid_equal_sums_taken_there() {
        // Three tilted planes; the same terms summed serially about the first point, and in two
        // halves about a far point, then merged.
        let mut terms = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (u, v) = (i as f64 * 0.3, j as f64 * 0.2);
                for (p, n) in [
                    (Point3::new(u, v, 0.1 * u + 0.01), Vector3::new(-0.1, 0.0, 1.0).normalize()),
                    (Point3::new(0.02, u, v), Vector3::new(1.0, 0.0, 0.0)),
                    (Point3::new(u, -0.03, v), Vector3::new(0.0, 1.0, 0.1).normalize()),
                ] {
                    terms.push((p, p - n * 0.01 * (i as f64 - 4.5), n, 1.0 / (1.0 + j as f64)));
                }
            }
        }
        let serial = point_to_plane_step(terms.iter().copied()).unwrap();
        let mut far = PlaneSystem::new(Point3::new(50.0, -20.0, 7.0));
        let (a, b) = terms.split_at(100);
        let mut other = PlaneSystem::new(Point3::new(50.0, -20.0, 7.0));
        a.iter().for_each(|(p, q, n, w)| far.add(p, q, n, *w));
        b.iter().for_each(|(p, q, n, w)| other.add(p, q, n, *w));
        let merged = far.merge(&other).solve().unwrap();
        assert!((serial.delta.to_homogeneous() - merged.delta.to_homogeneous()).abs().max() < 1e-9);
        assert!((serial.conditioning - merged.conditioning).abs() < 1e-9 * serial.conditioning.max(1.0));
    }
}
