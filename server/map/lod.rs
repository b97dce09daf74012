//! Level of detail for the viewer: the fused map decimated by voxels, coarse first, as compact
//! little-endian binary the browser can read straight into typed arrays.
//!
//! Level k keeps the first point (in map order) of each voxel of side `coarse / 2^k`; the coarsest
//! voxel is the map's largest horizontal extent / 128, so level 0 is a quick overview of about
//! 128² points on a flat site. Levels stop at [`MAX_LEVELS`] or when a level would keep almost every
//! point. Record: f32 x, y, z (site frame, metres), u8 r, g, b, u8 source (index into the version's
//! source list) — 16 bytes.

use std::collections::HashSet;
use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::fuse::{Fused, region_of};

/// Most levels.
pub const MAX_LEVELS: usize = 6;
/// Bytes per point record.
pub const RECORD_BYTES: usize = 16;

/// One level.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Level {
    /// 0 = coarsest.
    pub level: usize,
    /// Voxel side, metres.
    pub voxel_m: f64,
    /// Points in the level.
    pub points: usize,
}

/// Indices of the points level `voxel` keeps.
fn decimate(f: &Fused, voxel: f64) -> Vec<usize> {
    let mut seen = HashSet::new();
    (0..f.points.len()).filter(|&i| seen.insert(region_of(&f.points[i], voxel))).collect()
}

/// Writes the levels as `<stem>.lod<k>.bin` in `dir` and describes them.
pub fn write_levels(f: &Fused, min: [f64; 3], max: [f64; 3], dir: &Path, stem: &str) -> std::io::Result<Vec<Level>> {
    let extent = (max[0] - min[0]).max(max[1] - min[1]).max(1e-3);
    let mut levels = Vec::new();
    let mut voxel = extent / 128.0;
    for k in 0..MAX_LEVELS {
        let keep = decimate(f, voxel);
        let mut bytes = Vec::with_capacity(keep.len() * RECORD_BYTES);
        for &i in &keep {
            let p = f.points[i];
            for v in [p.x as f32, p.y as f32, p.z as f32] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            let c = f.colors.as_ref().map_or([200u8; 3], |c| c[i].map(|v| (v / 257) as u8));
            bytes.extend_from_slice(&c);
            bytes.push(f.source[i]);
        }
        let path = dir.join(format!("{stem}.lod{k}.bin"));
        let mut file = std::fs::File::create(&path)?;
        file.write_all(&bytes)?;
        file.sync_all()?;
        levels.push(Level { level: k, voxel_m: voxel, points: keep.len() });
        if keep.len() * 10 >= f.points.len() * 9 {
            break;
        }
        voxel /= 2.0;
    }
    Ok(levels)
}
