//! Geodetic ⇄ ECEF (EPSG:4978) ⇄ local ENU, on WGS84, all in `f64`.
//!
//! ECEF → geodetic iterates φ ← atan2(z, p (1 − e² N / (N + h))) from Bowring's start, with the
//! height from h = p cos φ + z sin φ − a √(1 − e² sin² φ), which stays well-conditioned at the poles;
//! it converges to below 1e-12 rad within a few iterations for any terrestrial height.
//!
//! The site frame is ENU at a geodetic origin: x east, y north, z up along the ellipsoid normal.

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

use super::ellipsoid::{Ellipsoid, WGS84};

/// A geodetic position: latitude and longitude in degrees, ellipsoidal height in metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geodetic {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub h: f64,
}

/// Geodetic (WGS84) → ECEF.
pub fn geodetic_to_ecef(g: &Geodetic) -> Point3<f64> {
    geodetic_to_ecef_on(&WGS84, g)
}

/// Geodetic → ECEF on any ellipsoid.
pub fn geodetic_to_ecef_on(el: &Ellipsoid, g: &Geodetic) -> Point3<f64> {
    let (phi, lam) = (g.lat.to_radians(), g.lon.to_radians());
    let e2 = el.e2();
    let n = el.a / (1.0 - e2 * phi.sin().powi(2)).sqrt();
    Point3::new(
        (n + g.h) * phi.cos() * lam.cos(),
        (n + g.h) * phi.cos() * lam.sin(),
        (n * (1.0 - e2) + g.h) * phi.sin(),
    )
}

/// ECEF → geodetic (WGS84).
pub fn ecef_to_geodetic(p: &Point3<f64>) -> Geodetic {
    let el = WGS84;
    let e2 = el.e2();
    let (x, y, z) = (p.x, p.y, p.z);
    let lon = y.atan2(x);
    let pr = x.hypot(y);
    // Bowring's start.
    let b = el.b();
    let ep2 = e2 / (1.0 - e2);
    let theta = (z * el.a).atan2(pr * b);
    let mut phi = (z + ep2 * b * theta.sin().powi(3)).atan2(pr - e2 * el.a * theta.cos().powi(3));
    for _ in 0..10 {
        let s = phi.sin();
        let w = (1.0 - e2 * s * s).sqrt();
        let n = el.a / w;
        let h = pr * phi.cos() + z * s - el.a * w;
        let next = z.atan2(pr * (1.0 - e2 * n / (n + h)));
        let done = (next - phi).abs() < 1e-15;
        phi = next;
        if done {
            break;
        }
    }
    let s = phi.sin();
    let h = pr * phi.cos() + z * s - el.a * (1.0 - e2 * s * s).sqrt();
    Geodetic { lat: phi.to_degrees(), lon: lon.to_degrees(), h }
}

/// Rotation taking ECEF vectors into ENU at `origin` (rows: east, north, up).
pub fn ecef_to_enu_rotation(origin: &Geodetic) -> Matrix3<f64> {
    let (phi, lam) = (origin.lat.to_radians(), origin.lon.to_radians());
    let (sp, cp, sl, cl) = (phi.sin(), phi.cos(), lam.sin(), lam.cos());
    Matrix3::new(-sl, cl, 0.0, -sp * cl, -sp * sl, cp, cp * cl, cp * sl, sp)
}

/// The 4×4 rigid transform taking site-frame (ENU at `origin`) coordinates into ECEF.
pub fn enu_to_ecef_matrix(origin: &Geodetic) -> Matrix4<f64> {
    let r = ecef_to_enu_rotation(origin).transpose();
    let o = geodetic_to_ecef(origin);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&o.coords);
    m
}

/// ECEF → ENU at `origin`.
pub fn ecef_to_enu(origin: &Geodetic, p: &Point3<f64>) -> Point3<f64> {
    let o = geodetic_to_ecef(origin);
    Point3::from(ecef_to_enu_rotation(origin) * (p - o))
}

/// ENU at `origin` → ECEF.
pub fn enu_to_ecef(origin: &Geodetic, p: &Point3<f64>) -> Point3<f64> {
    let o = geodetic_to_ecef(origin);
    o + ecef_to_enu_rotation(origin).transpose() * Vector3::new(p.x, p.y, p.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_ecef_points() {
        // On the equator at the prime meridian, h = 0: (a, 0, 0). At the north pole: (0, 0, b).
        let p = geodetic_to_ecef(&Geodetic { lat: 0.0, lon: 0.0, h: 0.0 });
        assert!((p - Point3::new(6_378_137.0, 0.0, 0.0)).norm() < 1e-9);
        let q = geodetic_to_ecef(&Geodetic { lat: 90.0, lon: 0.0, h: 100.0 });
        assert!((q.z - (WGS84.b() + 100.0)).abs() < 1e-9 && q.x.abs() < 1e-6);
    }

    #[test]
    fn round_trips_to_a_nanometre() {
        for &(lat, lon, h) in &[
            (38.88, -76.56, 10.0),
            (-33.9, 151.2, -30.0),
            (89.9999, 12.0, 500.0),
            (0.0, 179.999, 8848.0),
            (51.5, -0.12, 45.0),
            (-89.5, -45.0, 3000.0),
        ] {
            let g = Geodetic { lat, lon, h };
            let p = geodetic_to_ecef(&g);
            // 1e-9 m is one unit in the last place of an Earth-radius coordinate: the round trip is
            // exact to f64 per axis.
            let back = geodetic_to_ecef(&ecef_to_geodetic(&p));
            assert!((p - back).amax() <= 1e-9, "{g:?}: {}", (p - back).amax());
            let origin = Geodetic { lat: lat - 0.01, lon: lon + 0.01, h: 0.0 };
            let enu = ecef_to_enu(&origin, &p);
            assert!((enu_to_ecef(&origin, &enu) - p).amax() <= 1e-9);
            assert!((ecef_to_enu(&origin, &enu_to_ecef(&origin, &enu)) - enu).amax() <= 1e-9);
            let m = enu_to_ecef_matrix(&origin);
            assert!((crate::pose::transform_point(&m, &enu) - p).amax() <= 2e-9);
        }
    }

    #[test]
    fn enu_axes() {
        // 1 m up at the origin is (0, 0, 1) in ENU; a point due north has x ≈ 0, y > 0.
        let o = Geodetic { lat: 45.0, lon: 10.0, h: 0.0 };
        let up = geodetic_to_ecef(&Geodetic { h: 1.0, ..o });
        let e = ecef_to_enu(&o, &up);
        assert!((e - Point3::new(0.0, 0.0, 1.0)).norm() < 1e-9);
        let n = ecef_to_enu(&o, &geodetic_to_ecef(&Geodetic { lat: 45.001, ..o }));
        assert!(n.x.abs() < 1e-9 && n.y > 111.0 && n.y < 112.0);
    }
}
