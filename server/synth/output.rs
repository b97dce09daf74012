//! Writing the scenario files. Every writer produces the same bytes for the same input: JSON goes
//! through serde_json (deterministic float formatting), clouds through the registration crate's
//! LAS/PLY writers, and nothing carries a timestamp.

use std::io::Write;
use std::path::Path;

use nalgebra::Point3;
use serde::Serialize;
use sitetwin_registration::PointCloud;
use sitetwin_registration::io::{write_las, write_ply, CrsInfo};

use super::error::SynthError;

/// Writes a cloud as LAZ (optionally with a CRS WKT).
pub fn laz(path: &Path, cloud: &PointCloud, wkt: Option<&str>) -> Result<(), SynthError> {
    let crs = wkt.map(|w| CrsInfo::Wkt(w.to_string()));
    write_las(path, cloud, crs.as_ref(), true).map_err(|e| SynthError::output(path, e))
}

/// Writes a cloud as binary PLY.
pub fn ply(path: &Path, cloud: &PointCloud) -> Result<(), SynthError> {
    write_ply(path, cloud, true).map_err(|e| SynthError::output(path, e))
}

/// Writes text.
pub fn text(path: &Path, s: &str) -> Result<(), SynthError> {
    std::fs::write(path, s).map_err(|e| SynthError::output(path, e))
}

/// Writes pretty JSON.
pub fn json<T: Serialize>(path: &Path, v: &T) -> Result<(), SynthError> {
    let s = serde_json::to_string_pretty(v).map_err(|e| SynthError::output(path, e))?;
    text(path, &(s + "\n"))
}

/// Writes one compact JSON object per line.
pub fn jsonl<T: Serialize>(path: &Path, rows: impl Iterator<Item = T>) -> Result<(), SynthError> {
    let f = std::fs::File::create(path).map_err(|e| SynthError::output(path, e))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
    for r in rows {
        serde_json::to_writer(&mut w, &r).map_err(|e| SynthError::output(path, e))?;
        w.write_all(b"\n").map_err(|e| SynthError::output(path, e))?;
    }
    w.flush().map_err(|e| SynthError::output(path, e))
}

/// Thins `clouds` to one point per voxel of `size` metres (the first in order), keeping colour
/// (grey from intensity where a cloud has none) and intensity (luminance where a cloud has none).
pub fn thin_union(clouds: &[&PointCloud], size: f64) -> PointCloud {
    let mut seen = std::collections::HashSet::new();
    let mut out = PointCloud { colors: Some(Vec::new()), intensity: Some(Vec::new()), ..Default::default() };
    for c in clouds {
        for (i, p) in c.points.iter().enumerate() {
            let k = |v: f64| ((v / size).floor() as i64 + (1 << 20)) as u64 & 0x1F_FFFF;
            let key = k(p.x) | (k(p.y) << 21) | (k(p.z) << 42);
            if !seen.insert(key) {
                continue;
            }
            let (rgb, inten) = match (&c.colors, &c.intensity) {
                (Some(col), Some(int)) => (col[i], int[i]),
                (Some(col), None) => (col[i], ((col[i][0] as u32 + col[i][1] as u32 + col[i][2] as u32) / 3) as u16),
                (None, Some(int)) => ([int[i] / 257 * 257; 3], int[i]),
                (None, None) => ([32896; 3], 0),
            };
            out.points.push(Point3::new(p.x, p.y, p.z));
            if let Some(v) = out.colors.as_mut() {
                v.push(rgb);
            }
            if let Some(v) = out.intensity.as_mut() {
                v.push(inten);
            }
        }
    }
    out
}
