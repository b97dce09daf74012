//! Frames and their ground truth: the site's geodetic origin, the UTM CRS of the georeferenced
//! files, the random SfM similarity, and the GPS-level georeferencing errors of the TLS stations.
//!
//! Every cloud's truth is one 4×4 `to_site` matrix: for the SfM cloud it maps raw file coordinates
//! into the true site frame; for a file in a CRS it maps the file's coordinates *after* conversion
//! to the site frame (`SiteFrame::from_crs`) into the true site frame.

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Unit, UnitQuaternion, Vector3};
use sitetwin_registration::geodesy::ecef::{ecef_to_geodetic, enu_to_ecef};
use sitetwin_registration::geodesy::{Geodetic, TransverseMercator};

use super::rng::{normal, stream, uniform};

/// The site's geodetic origin (WGS84, ellipsoidal height).
pub const ORIGIN: Geodetic = Geodetic { lat: 37.5665, lon: 126.9780, h: 60.0 };
/// UTM zone of the origin.
pub const UTM_ZONE: u8 = 52;
/// EPSG code of the UTM CRS.
pub const UTM_EPSG: u32 = 32652;

/// OGC WKT1 of WGS 84 / UTM zone 52N, as written into the LAS WKT VLR.
pub fn utm_wkt() -> String {
    concat!(
        r#"PROJCS["WGS 84 / UTM zone 52N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],"#,
        r#"PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4326"]],"#,
        r#"PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",129],PARAMETER["scale_factor",0.9996],"#,
        r#"PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","32652"]]"#
    )
    .to_string()
}

/// Site frame → WGS84 geodetic.
pub fn site_to_geodetic(p: &Point3<f64>) -> Geodetic {
    ecef_to_geodetic(&enu_to_ecef(&ORIGIN, p))
}

/// Site frame → UTM zone 52N easting, northing, ellipsoidal height.
pub fn site_to_utm(tm: &TransverseMercator, p: &Point3<f64>) -> Point3<f64> {
    let g = site_to_geodetic(p);
    let (e, n) = tm.forward(g.lat, g.lon);
    Point3::new(e, n, g.h)
}

/// A 4×4 from a similarity `s R x + t`.
pub fn similarity(scale: f64, r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * scale));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

/// Applies a 4×4 to a point.
pub fn apply(m: &Matrix4<f64>, p: &Point3<f64>) -> Point3<f64> {
    m.transform_point(p)
}

/// The SfM frame: a random similarity (site → SfM) with scale in [0.2, 5] (log-uniform), a uniformly
/// random rotation and a translation of up to a few hundred units.
pub fn sfm_from_site(seed: u64) -> Matrix4<f64> {
    let mut rng = stream(seed, 1, 0);
    let scale = (uniform(&mut rng, 0.2f64.ln(), 5.0f64.ln())).exp();
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(normal(&mut rng), normal(&mut rng), normal(&mut rng), normal(&mut rng)));
    let t = Vector3::new(uniform(&mut rng, -300.0, 300.0), uniform(&mut rng, -300.0, 300.0), uniform(&mut rng, -300.0, 300.0));
    similarity(scale, q.to_rotation_matrix().matrix(), &t)
}

/// A scanner's georeferencing error as a transform applied to true site points: the station's
/// GPS position off by (σh, σh, σv) and its heading off by up to ±`heading_deg` (uniform) about the
/// station's vertical.
pub fn tls_georef_error(seed: u64, index: u64, station: &[f64; 3], sigma_h: f64, sigma_v: f64, heading_deg: f64) -> (Matrix4<f64>, [f64; 4]) {
    let mut rng = stream(seed, 2, index);
    let dpsi = uniform(&mut rng, -heading_deg, heading_deg).to_radians();
    let dx = [sigma_h * normal(&mut rng), sigma_h * normal(&mut rng), sigma_v * normal(&mut rng)];
    let r = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::z()), dpsi);
    let c = Vector3::from(*station);
    // p' = R (p − c) + c + dx
    let t = c - r * c + Vector3::from(dx);
    (similarity(1.0, r.matrix(), &t), [dx[0], dx[1], dx[2], dpsi.to_degrees()])
}

/// Rows of a 4×4 as nested arrays (JSON, row-major).
pub fn rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    let mut r = [[0.0; 4]; 4];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    r
}

/// A 4×4 as the text matrix the registration tools read (`T.txt`).
pub fn matrix_text(m: &Matrix4<f64>) -> String {
    let mut s = String::new();
    for i in 0..4 {
        let row: Vec<String> = (0..4).map(|j| format!("{:.12e}", m[(i, j)])).collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    s
}
