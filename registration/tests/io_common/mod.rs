//! Helpers of the I/O integration tests: locating the real data, temporary files, a synthetic
//! cloud with every attribute, and fixture writers for formats we do not write ourselves.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use nalgebra::Point3;
use sitetwin_registration::PointCloud;

/// `$SITETWIN_SHARED_DATA`, else `<workspace>/../shared/data`; `None` (with a notice) when absent.
pub fn shared_data() -> Option<PathBuf> {
    let p = match std::env::var("SITETWIN_SHARED_DATA") {
        Ok(p) => PathBuf::from(p),
        Err(_) => PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent()?.join("../shared/data"),
    };
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("shared data not found at {}: skipping", p.display());
        None
    }
}

/// Every real LAS/LAZ file and every registration source/target file.
pub fn real_files() -> Vec<PathBuf> {
    let Some(root) = shared_data() else { return Vec::new() };
    let mut v: Vec<PathBuf> = std::fs::read_dir(root.join("las")).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    if let Ok(dirs) = std::fs::read_dir(root.join("registration")) {
        for d in dirs.flatten() {
            for f in std::fs::read_dir(d.path()).into_iter().flatten().flatten() {
                let name = f.file_name().to_string_lossy().to_string();
                if name.starts_with("source.") || name.starts_with("target.") {
                    v.push(f.path());
                }
            }
        }
    }
    v.sort();
    v
}

/// A fresh directory under the system temp dir, unique per test.
pub fn tmp_dir(tag: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("sitetwin-io-{}-{tag}-{k}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write fixture");
    p
}

/// A deterministic cloud of `n` points in UTM-sized coordinates with every attribute.
pub fn synthetic(n: usize) -> PointCloud {
    let mut c = PointCloud::default();
    let (mut colors, mut intensity, mut normals, mut gps) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        let t = i as f64;
        c.points.push(Point3::new(364_500.0 + (t * 0.37) % 80.0, 4_305_700.0 + (t * 0.11) % 5.0, 10.0 + (t * 0.013).sin() * 3.0));
        colors.push([(i * 7 % 256) as u16 * 257, (i * 13 % 256) as u16 * 257, (i * 29 % 256) as u16 * 257]);
        intensity.push((i * 31 % 65536) as u16);
        let a = t * 0.01;
        normals.push([a.cos() as f32, a.sin() as f32, 0.0]);
        gps.push(1.0e5 + t * 1e-3);
    }
    c.colors = Some(colors);
    c.intensity = Some(intensity);
    c.normals = Some(normals);
    c.gps_time = Some(gps);
    c
}

/// Largest per-axis difference between two clouds' points (same order).
pub fn max_diff(a: &PointCloud, b: &PointCloud) -> f64 {
    assert_eq!(a.len(), b.len(), "point counts differ");
    a.points.iter().zip(&b.points).map(|(p, q)| (p - q).abs().max()).fold(0.0, f64::max)
}

pub mod mutate;
pub mod seeds;
