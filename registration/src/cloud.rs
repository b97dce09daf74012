//! The point-cloud type shared by the readers, the registration stages and the server.
//!
//! A cloud is a structure of arrays: positions always, the other attributes only when the source had
//! them. Keeping attributes optional (rather than zero-filled) lets the server report truthfully which
//! attributes a file carries and lets writers round-trip exactly what was read.

use nalgebra::Point3;

/// Axis-aligned bounds of a set of points, in the points' own coordinates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Bounds {
    /// Smallest x, y, z.
    pub min: [f64; 3],
    /// Largest x, y, z.
    pub max: [f64; 3],
}

impl Bounds {
    /// Bounds that contain nothing yet; [`Bounds::grow`] widens them.
    pub fn empty() -> Self {
        Bounds { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] }
    }

    /// True until a point has been added.
    pub fn is_empty(&self) -> bool {
        self.min[0] > self.max[0]
    }

    /// Widens the bounds to contain `p`.
    #[inline]
    pub fn grow(&mut self, p: [f64; 3]) {
        for i in 0..3 {
            if p[i] < self.min[i] {
                self.min[i] = p[i];
            }
            if p[i] > self.max[i] {
                self.max[i] = p[i];
            }
        }
    }

    /// Widens the bounds to contain `other`.
    pub fn merge(&mut self, other: &Bounds) {
        if !other.is_empty() {
            self.grow(other.min);
            self.grow(other.max);
        }
    }

    /// Size along each axis (zero for an empty box).
    pub fn extent(&self) -> [f64; 3] {
        if self.is_empty() {
            return [0.0; 3];
        }
        [self.max[0] - self.min[0], self.max[1] - self.min[1], self.max[2] - self.min[2]]
    }
}

/// A point cloud: positions plus whichever per-point attributes the source carried.
///
/// Every `Some` attribute vector has exactly `points.len()` entries; [`PointCloud::validate`] checks it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Positions, in the cloud's own coordinates (file CRS or site frame), metres unless the CRS says
    /// otherwise.
    pub points: Vec<Point3<f64>>,
    /// RGB colour, 16 bits per channel as LAS stores it (8-bit sources are scaled by 257).
    pub colors: Option<Vec<[u16; 3]>>,
    /// Return intensity, 16 bits as LAS stores it.
    pub intensity: Option<Vec<u16>>,
    /// Unit normals.
    pub normals: Option<Vec<[f32; 3]>>,
    /// GPS time of each point, as the source stored it.
    pub gps_time: Option<Vec<f64>>,
}

impl PointCloud {
    /// A cloud of bare positions.
    pub fn from_points(points: Vec<Point3<f64>>) -> Self {
        PointCloud { points, ..Default::default() }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Bounds of the positions.
    pub fn bounds(&self) -> Bounds {
        let mut b = Bounds::empty();
        for p in &self.points {
            b.grow([p.x, p.y, p.z]);
        }
        b
    }

    /// Checks the invariants: attribute lengths match, every coordinate is finite.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.points.len();
        let check = |name: &str, len: Option<usize>| match len {
            Some(l) if l != n => Err(format!("{name} has {l} entries for {n} points")),
            _ => Ok(()),
        };
        check("colors", self.colors.as_ref().map(Vec::len))?;
        check("intensity", self.intensity.as_ref().map(Vec::len))?;
        check("normals", self.normals.as_ref().map(Vec::len))?;
        check("gps_time", self.gps_time.as_ref().map(Vec::len))?;
        if let Some(i) = self.points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
            return Err(format!("point {i} has a non-finite coordinate"));
        }
        Ok(())
    }
}
