//! What a scan says about a file: counts, bounds, attributes, CRS and density.

use super::Format;
use crate::cloud::Bounds;

/// The coordinate reference system a file declares about itself. Nothing is inferred: PLY, PCD and
/// XYZ never say, so they give `None`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum CrsInfo {
    /// An EPSG code: from a LAS GeoTIFF GeoKeyDirectory (ProjectedCSTypeGeoKey 3072, else
    /// GeographicTypeGeoKey 2048).
    Epsg(u32),
    /// OGC WKT text: from a LAS WKT VLR/EVLR, or an E57 `coordinateMetadata` that holds WKT.
    Wkt(String),
}

/// Which per-point attributes the file carries (by its declared layout, not by inspecting values:
/// a LAS file always "has" intensity even if every value is 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Attributes {
    /// Return intensity.
    pub intensity: bool,
    /// RGB colour.
    pub rgb: bool,
    /// Normals.
    pub normals: bool,
    /// GPS time.
    pub gps_time: bool,
}

/// The result of one validating pass over a file.
///
/// A file of zero points is **not** an error here: `points == 0`, `bounds` is [`Bounds::empty`]
/// (infinite min/max, so check `points` first), `density_per_m2` is `None`. Whether an empty cloud is
/// acceptable (an upload is not) is the caller's decision.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CloudSummary {
    /// Format recognised from the bytes.
    pub format: Format,
    /// Format version or variant: LAS `"1.4"`, PLY `"binary_little_endian"`, PCD `"0.7 binary"`,
    /// E57 `"1.0"`; `None` for XYZ.
    pub format_version: Option<String>,
    /// Points actually read (for E57, valid points: invalid/direction-only ones are dropped).
    pub points: u64,
    /// Bounds of the points actually read (not the header's claim).
    pub bounds: Bounds,
    /// Attributes the file carries.
    pub attributes: Attributes,
    /// CRS as the file declares it.
    pub crs: Option<CrsInfo>,
    /// Mean density: `points / (x extent × y extent)` of the bounds, in points per square unit of the
    /// file's coordinates (per m² for metric CRSs). `None` when that area is zero, or when the CRS is
    /// known to be geographic (degrees) or geocentric (EPSG 4326, 4979, 4269, 4258, 4978, or WKT
    /// starting with GEOGCS/GEOGCRS/GEODCRS/GEOCCS), where an x-y area means nothing. It is a
    /// bounding-box density: a long diagonal strip reads lower than its true surface density.
    pub density_per_m2: Option<f64>,
    /// LAS point data record format (0–10); `None` for other formats.
    pub point_format: Option<u8>,
    /// Points the header declares (LAS, PLY, PCD, E57); `None` for XYZ.
    pub declared_points: Option<u64>,
}

/// Limits a scan enforces, to refuse absurd uploads early.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanLimits {
    /// Most points accepted; more gives [`IoError::TooManyPoints`](super::IoError::TooManyPoints).
    /// Default: `u64::MAX` (no limit).
    pub max_points: u64,
}

impl Default for ScanLimits {
    fn default() -> Self {
        ScanLimits { max_points: u64::MAX }
    }
}

impl ScanLimits {
    /// Sets [`ScanLimits::max_points`].
    pub fn with_max_points(mut self, max_points: u64) -> Self {
        self.max_points = max_points;
        self
    }
}

/// The density definition documented on [`CloudSummary::density_per_m2`].
pub(crate) fn density(points: u64, bounds: &Bounds, crs: Option<&CrsInfo>) -> Option<f64> {
    if points == 0 || bounds.is_empty() || crs.is_some_and(is_angular_or_geocentric) {
        return None;
    }
    let e = bounds.extent();
    let area = e[0] * e[1];
    (area > 0.0 && area.is_finite()).then(|| points as f64 / area)
}

fn is_angular_or_geocentric(crs: &CrsInfo) -> bool {
    match crs {
        CrsInfo::Epsg(code) => matches!(code, 4326 | 4979 | 4269 | 4258 | 4978 | 4937 | 4936),
        CrsInfo::Wkt(w) => {
            let w = w.trim_start().to_ascii_uppercase();
            ["GEOGCS", "GEOGCRS", "GEODCRS", "GEOCCS", "GEOGRAPHICCRS", "GEODETICCRS"].iter().any(|p| w.starts_with(p))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn density_is_points_over_xy_box_area() {
        let b = Bounds { min: [0.0, 0.0, 0.0], max: [10.0, 5.0, 1.0] };
        assert_eq!(density(100, &b, None), Some(2.0));
        assert_eq!(density(100, &b, Some(&CrsInfo::Epsg(4326))), None);
        assert_eq!(density(100, &b, Some(&CrsInfo::Epsg(32618))), Some(2.0));
        let flat = Bounds { min: [0.0; 3], max: [10.0, 0.0, 1.0] };
        assert_eq!(density(100, &flat, None), None);
        assert_eq!(density(0, &Bounds::empty(), None), None);
    }
}
