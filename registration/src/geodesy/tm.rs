//! Transverse Mercator by Krüger's series in n to sixth order, in Karney's (2011) formulation
//! ("Transverse Mercator with an accuracy of a few nanometers", J. Geodesy 85).
//!
//! Forward: τ = tan φ → conformal τ' (via σ = sinh(e atanh(e τ/√(1+τ²)))), then the spherical
//! Gauss–Schreiber coordinates ξ' = atan2(τ', cos λ), η' = asinh(sin λ / √(τ'² + cos² λ)), then
//! ξ = ξ' + Σ αⱼ sin 2jξ' cosh 2jη', η = η' + Σ αⱼ cos 2jξ' sinh 2jη'; x = k₀ A η, y = k₀ A ξ with
//! the rectifying radius A. Inverse: the β series back to (ξ', η'), then τ from τ' by Newton's
//! method (Karney eq. 19–21), which converges to machine precision in two or three steps.
//! A latitude of origin φ₀ ≠ 0 subtracts the northing of (φ₀, λ₀).

use super::ellipsoid::Ellipsoid;

/// A Transverse Mercator projection (UTM is one with k₀ = 0.9996, E₀ = 500 km, N₀ = 0 or 10 000 km).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransverseMercator {
    ellipsoid: Ellipsoid,
    lat0: f64,
    lon0: f64,
    k0: f64,
    false_easting: f64,
    false_northing: f64,
    n_a: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
    e: f64,
    y0: f64,
}

impl TransverseMercator {
    /// A projection on `ellipsoid` with latitude of origin and central meridian (degrees), scale
    /// factor on the central meridian, false easting and northing (metres).
    pub fn new(ellipsoid: Ellipsoid, lat0_deg: f64, lon0_deg: f64, k0: f64, false_easting: f64, false_northing: f64) -> Self {
        let n = ellipsoid.f / (2.0 - ellipsoid.f);
        let (n2, n3) = (n * n, n * n * n);
        let (n4, n5, n6) = (n3 * n, n3 * n2, n3 * n3);
        let n_a = ellipsoid.a / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
        let alpha = [
            n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0 - 127.0 * n5 / 288.0 + 7891.0 * n6 / 37800.0,
            13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0 + 281.0 * n5 / 630.0 - 1983433.0 * n6 / 1935360.0,
            61.0 * n3 / 240.0 - 103.0 * n4 / 140.0 + 15061.0 * n5 / 26880.0 + 167603.0 * n6 / 181440.0,
            49561.0 * n4 / 161280.0 - 179.0 * n5 / 168.0 + 6601661.0 * n6 / 7257600.0,
            34729.0 * n5 / 80640.0 - 3418889.0 * n6 / 1995840.0,
            212378941.0 * n6 / 319334400.0,
        ];
        let beta = [
            n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0 - 81.0 * n5 / 512.0 + 96199.0 * n6 / 604800.0,
            n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0 + 46.0 * n5 / 105.0 - 1118711.0 * n6 / 3870720.0,
            17.0 * n3 / 480.0 - 37.0 * n4 / 840.0 - 209.0 * n5 / 4480.0 + 5569.0 * n6 / 90720.0,
            4397.0 * n4 / 161280.0 - 11.0 * n5 / 504.0 - 830251.0 * n6 / 7257600.0,
            4583.0 * n5 / 161280.0 - 108847.0 * n6 / 3991680.0,
            20648693.0 * n6 / 638668800.0,
        ];
        let mut tm = TransverseMercator {
            ellipsoid,
            lat0: lat0_deg,
            lon0: lon0_deg,
            k0,
            false_easting,
            false_northing,
            n_a,
            alpha,
            beta,
            e: ellipsoid.e2().sqrt(),
            y0: 0.0,
        };
        tm.y0 = tm.project_raw(lat0_deg.to_radians(), 0.0).1;
        tm
    }

    /// UTM zone `zone` (1–60) on WGS84, northern or southern hemisphere.
    pub fn utm(zone: u8, north: bool) -> Self {
        let lon0 = -183.0 + 6.0 * zone as f64;
        TransverseMercator::new(super::ellipsoid::WGS84, 0.0, lon0, 0.9996, 500_000.0, if north { 0.0 } else { 10_000_000.0 })
    }

    /// The central meridian, degrees.
    pub fn central_meridian(&self) -> f64 {
        self.lon0
    }

    /// The ellipsoid.
    pub fn ellipsoid(&self) -> Ellipsoid {
        self.ellipsoid
    }

    /// Geodetic (degrees) → (easting, northing) metres.
    pub fn forward(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let dlon = wrap180(lon_deg - self.lon0).to_radians();
        let (x, y) = self.project_raw(lat_deg.to_radians(), dlon);
        (self.false_easting + x, self.false_northing + y - self.y0)
    }

    /// (easting, northing) metres → geodetic (latitude, longitude) degrees.
    pub fn inverse(&self, easting: f64, northing: f64) -> (f64, f64) {
        let xi = (northing - self.false_northing + self.y0) / (self.k0 * self.n_a);
        let eta = (easting - self.false_easting) / (self.k0 * self.n_a);
        let (mut xip, mut etap) = (xi, eta);
        for (j, b) in self.beta.iter().enumerate() {
            let k = 2.0 * (j + 1) as f64;
            xip -= b * (k * xi).sin() * (k * eta).cosh();
            etap -= b * (k * xi).cos() * (k * eta).sinh();
        }
        let s = etap.sinh();
        let c = xip.cos();
        let r = s.hypot(c);
        let lam = s.atan2(c);
        // τ' = tan χ, with sin χ = sin ξ' / cosh η'.
        let taup = xip.sin() / r;
        let tau = self.tau_from_taup(taup);
        (tau.atan().to_degrees(), wrap180(self.lon0 + lam.to_degrees()))
    }

    fn project_raw(&self, phi: f64, lam: f64) -> (f64, f64) {
        let tau = phi.tan();
        let taup = if phi.abs() >= std::f64::consts::FRAC_PI_2 * (1.0 - 1e-15) { f64::INFINITY.copysign(phi) } else { self.taup(tau) };
        let (xip, etap) = if taup.is_infinite() {
            (std::f64::consts::FRAC_PI_2.copysign(phi), 0.0)
        } else {
            (taup.atan2(lam.cos()), (lam.sin() / taup.hypot(lam.cos())).asinh())
        };
        let (mut xi, mut eta) = (xip, etap);
        for (j, a) in self.alpha.iter().enumerate() {
            let k = 2.0 * (j + 1) as f64;
            xi += a * (k * xip).sin() * (k * etap).cosh();
            eta += a * (k * xip).cos() * (k * etap).sinh();
        }
        (self.k0 * self.n_a * eta, self.k0 * self.n_a * xi)
    }

    /// Conformal τ' from τ = tan φ (Karney eq. 7–9).
    fn taup(&self, tau: f64) -> f64 {
        let e = self.e;
        let tau1 = 1.0f64.hypot(tau);
        let sig = (e * (e * tau / tau1).atanh()).sinh();
        tau * 1.0f64.hypot(sig) - sig * tau1
    }

    /// τ from τ' by Newton's method (Karney eq. 19–21).
    fn tau_from_taup(&self, taup: f64) -> f64 {
        let e2m = 1.0 - self.e * self.e;
        let mut tau = taup / e2m;
        for _ in 0..8 {
            let tp = self.taup(tau);
            let dtau = (taup - tp) * (1.0 + e2m * tau * tau) / (e2m * 1.0f64.hypot(tau) * 1.0f64.hypot(tp));
            tau += dtau;
            if dtau.abs() < 1e-14 * 1.0f64.max(tau.abs()) {
                break;
            }
        }
        tau
    }
}

fn wrap180(x: f64) -> f64 {
    let y = (x + 180.0).rem_euclid(360.0) - 180.0;
    if y == -180.0 && x > 0.0 { 180.0 } else { y }
}

#[cfg(test)]
mod tests {
    use super::super::ellipsoid::WGS84;
    use super::*;

    #[test]
    fn ordnance_survey_worked_example() {
        // "A guide to coordinate systems in Great Britain" (Ordnance Survey), worked example of the
        // National Grid projection on Airy 1830: 52°39'27.2531"N, 1°43'4.5177"E →
        // E 651 409.903 m, N 313 177.270 m.
        let airy = Ellipsoid::from_axes(6_377_563.396, 6_356_256.909);
        let tm = TransverseMercator::new(airy, 49.0, -2.0, 0.999_601_271_7, 400_000.0, -100_000.0);
        let lat = 52.0 + 39.0 / 60.0 + 27.2531 / 3600.0;
        let lon = 1.0 + 43.0 / 60.0 + 4.5177 / 3600.0;
        let (e, n) = tm.forward(lat, lon);
        assert!((e - 651_409.903).abs() < 1e-3, "{e}");
        assert!((n - 313_177.270).abs() < 1e-3, "{n}");
    }

    #[test]
    fn utm_reference_points() {
        // Central meridian on the equator: (500 000, 0) by definition; southern false northing.
        let z31 = TransverseMercator::utm(31, true);
        let (e, n) = z31.forward(0.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-9 && n.abs() < 1e-9);
        // On the central meridian the northing is k0 × the meridian arc; at 45° on WGS84 the arc is
        // 4 984 944.378 m (GeographicLib's value), so N = 0.9996 × that.
        let (e, n) = z31.forward(45.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-9);
        assert!((n - 0.9996 * 4_984_944.377_98).abs() < 2e-3, "{n}");
        // Points computed by PROJ (EPSG:4326 → EPSG:326zz/327zz), recorded in `tests_ref`.
        for &(zone, north, lat, lon, e0, n0) in super::super::tm::tests_ref::UTM_POINTS {
            let tm = TransverseMercator::utm(zone, north);
            let (e, n) = tm.forward(lat, lon);
            assert!((e - e0).abs() < 1e-3 && (n - n0).abs() < 1e-3, "zone {zone}: {e} {n} vs {e0} {n0}");
        }
    }

    #[test]
    fn round_trips_below_a_micrometre() {
        let tm = TransverseMercator::utm(18, true);
        for &(lat, lon) in &[(38.88, -76.56), (0.0, -75.0), (60.0, -78.0), (84.0, -72.1), (10.0, -80.9), (-5.0, -74.0)] {
            let (e, n) = tm.forward(lat, lon);
            let (la, lo) = tm.inverse(e, n);
            let (e2, n2) = tm.forward(la, lo);
            assert!((e - e2).abs() < 1e-6 && (n - n2).abs() < 1e-6, "{lat},{lon}");
            assert!((la - lat).abs() < 1e-11 && (lo - lon).abs() < 1e-11);
        }
        let _ = WGS84;
    }
}

#[cfg(test)]
pub(crate) mod tests_ref {
    /// (zone, north, lat, lon, easting, northing) computed by PROJ 9 (pyproj) with
    /// `scripts/reg_record_utm.py`; includes a point 6° off its central meridian and one at 80°S.
    pub const UTM_POINTS: &[(u8, bool, f64, f64, f64, f64)] = &[
        (18, true, 38.8895, -76.5617, 364555.9828, 4305673.4406),
        (18, true, 0.5, -77.9, 177176.0374, 55336.3776),
        (18, true, 72.0, -70.0, 672275.0511, 7996086.9253),
        (31, true, 51.4778, 0.0015, 291786.0494, 5707224.5426),
        (56, false, -33.8568, 151.2153, 334900.5697, 6252288.7529),
        (56, false, -80.0, 150.5, 451550.1297, 1117373.0551),
        (1, true, 10.0, -179.5, 225928.9466, 1106451.2783),
        (33, true, 48.0, 20.9, 940031.9048, 5333165.3123),
    ];
}
