//! Reference ellipsoids. Only WGS84 is used for the site frame; others exist so the Transverse
//! Mercator code can be checked against published examples on their own ellipsoids.

/// An ellipsoid of revolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    /// Semi-major axis, metres.
    pub a: f64,
    /// Flattening.
    pub f: f64,
}

/// WGS84 (EPSG:7030): a = 6 378 137 m, 1/f = 298.257 223 563.
pub const WGS84: Ellipsoid = Ellipsoid { a: 6_378_137.0, f: 1.0 / 298.257_223_563 };

impl Ellipsoid {
    /// An ellipsoid from its semi-axes.
    pub fn from_axes(a: f64, b: f64) -> Self {
        Ellipsoid { a, f: (a - b) / a }
    }

    /// First eccentricity squared, e² = f (2 − f).
    pub fn e2(&self) -> f64 {
        self.f * (2.0 - self.f)
    }

    /// Semi-minor axis b = a (1 − f).
    pub fn b(&self) -> f64 {
        self.a * (1.0 - self.f)
    }
}
