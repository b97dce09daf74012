//! Shared helpers of the registration integration tests and the `pairs` example: locating the
//! shared data, reading the test pairs (binary PLY and LAZ) without depending on `io` (written in
//! parallel), GPS-sized perturbations, and a small synthetic scene.
#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::{Matrix4, Point3, Rotation3, Translation3, Vector3};
use sitetwin_registration::pipeline::centroid;
use sitetwin_registration::pose::{parse_matrix4, transform_point};

/// `$SITETWIN_SHARED_DATA`, else `<workspace>/../shared/data`; `None` when absent.
pub fn shared_data() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("SITETWIN_SHARED_DATA") {
        return Some(PathBuf::from(p));
    }
    let ws = PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent()?.to_path_buf();
    let p = ws.join("../shared/data");
    p.is_dir().then_some(p)
}

/// A registration test pair.
pub struct Pair {
    pub name: String,
    pub source: Vec<Point3<f64>>,
    pub target: Vec<Point3<f64>>,
    pub gt: Matrix4<f64>,
}

/// Reads `registration/<name>`; `None` (with a notice) when the data is absent.
pub fn pair(name: &str) -> Option<Pair> {
    let Some(root) = shared_data() else {
        eprintln!("shared data not found: skipping {name}");
        return None;
    };
    let dir = root.join("registration").join(name);
    let read = |stem: &str| -> Vec<Point3<f64>> {
        let ply = dir.join(format!("{stem}.ply"));
        if ply.exists() { read_ply(&ply) } else { read_laz(&dir.join(format!("{stem}.laz"))) }
    };
    let gt = parse_matrix4(&std::fs::read_to_string(dir.join("gt_source_to_target.txt")).ok()?).ok()?;
    Some(Pair { name: name.to_string(), source: read("source"), target: read("target"), gt })
}

fn read_ply(path: &std::path::Path) -> Vec<Point3<f64>> {
    let bytes = std::fs::read(path).expect("read ply");
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("ply header") + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    assert!(header.contains("binary_little_endian"), "test helper reads binary little-endian PLY only");
    let nprops = header.lines().filter(|l| l.starts_with("property float")).count();
    bytes[end..]
        .chunks_exact(4 * nprops)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]]) as f64;
            Point3::new(f(0), f(1), f(2))
        })
        .collect()
}

fn read_laz(path: &std::path::Path) -> Vec<Point3<f64>> {
    let mut r = las::Reader::from_path(path).expect("open laz");
    let n = r.header().number_of_points();
    let data = r.read_points(n).expect("read laz");
    data.points().map(|p| p.expect("laz point")).map(|p| Point3::new(p.x, p.y, p.z)).collect()
}

/// A GPS-sized error applied on top of the ground truth: yaw, tilt (about x) and a horizontal
/// translation, all about the GT-placed source centroid. Returns the perturbed initial transform;
/// the correction it needs is exactly (yaw² + tilt²)^½-ish in rotation and `shift` in centroid
/// displacement.
pub fn perturbed_start(pair: &Pair, yaw_deg: f64, tilt_deg: f64, shift: Vector3<f64>) -> Matrix4<f64> {
    let c = transform_point(&pair.gt, &centroid(&pair.source));
    let r = Rotation3::from_euler_angles(tilt_deg.to_radians(), 0.0, yaw_deg.to_radians()).to_homogeneous();
    let about = Translation3::from(c.coords).to_homogeneous() * r * Translation3::from(-c.coords).to_homogeneous();
    Translation3::from(shift).to_homogeneous() * about * pair.gt
}

/// A small structured scene: a floor, two walls and a box (fully constrained), 4 × 4 × 2 m.
pub fn box_scene() -> Vec<Point3<f64>> {
    let mut v = Vec::new();
    for i in 0..40 {
        for j in 0..40 {
            let (a, b) = (i as f64 * 0.1, j as f64 * 0.1);
            v.push(Point3::new(a, b, 0.0));
            v.push(Point3::new(a, 0.0, b * 0.5));
            v.push(Point3::new(0.0, a, b * 0.5));
            if i < 10 && j < 10 {
                v.push(Point3::new(2.0 + a * 0.5, 2.0 + b * 0.5, 0.5));
            }
        }
    }
    v
}
