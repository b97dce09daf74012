//! Writing a [`PointCloud`] as PLY (ascii or binary little-endian).
//!
//! Positions are `double` (site or UTM coordinates need them); normals `float`; colours `uchar`
//! when every value came from 8 bits (a multiple of 257), else `ushort` so 16-bit colour survives;
//! intensity `ushort`; GPS time `double`. The reader reads every one of these back exactly.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use super::IoError;
use crate::cloud::PointCloud;

/// Writes `cloud` to `path` as PLY, binary little-endian when `binary`, else ascii.
pub fn write_ply(path: &Path, cloud: &PointCloud, binary: bool) -> Result<(), IoError> {
    cloud.validate().map_err(IoError::Unsupported)?;
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
    let colors8 = cloud.colors.as_ref().is_some_and(|c| c.iter().all(|c| c.iter().all(|v| v % 257 == 0)));
    let ctype = if colors8 { "uchar" } else { "ushort" };
    writeln!(w, "ply")?;
    writeln!(w, "format {} 1.0", if binary { "binary_little_endian" } else { "ascii" })?;
    writeln!(w, "comment written by sitetwin")?;
    writeln!(w, "element vertex {}", cloud.len())?;
    for a in ["x", "y", "z"] {
        writeln!(w, "property double {a}")?;
    }
    if cloud.normals.is_some() {
        for a in ["nx", "ny", "nz"] {
            writeln!(w, "property float {a}")?;
        }
    }
    if cloud.colors.is_some() {
        for a in ["red", "green", "blue"] {
            writeln!(w, "property {ctype} {a}")?;
        }
    }
    if cloud.intensity.is_some() {
        writeln!(w, "property ushort intensity")?;
    }
    if cloud.gps_time.is_some() {
        writeln!(w, "property double gps_time")?;
    }
    writeln!(w, "end_header")?;
    for (i, p) in cloud.points.iter().enumerate() {
        if binary {
            for v in [p.x, p.y, p.z] {
                w.write_all(&v.to_le_bytes())?;
            }
            if let Some(n) = &cloud.normals {
                for v in n[i] {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
            if let Some(c) = &cloud.colors {
                for v in c[i] {
                    if colors8 {
                        w.write_all(&[(v / 257) as u8])?;
                    } else {
                        w.write_all(&v.to_le_bytes())?;
                    }
                }
            }
            if let Some(t) = &cloud.intensity {
                w.write_all(&t[i].to_le_bytes())?;
            }
            if let Some(t) = &cloud.gps_time {
                w.write_all(&t[i].to_le_bytes())?;
            }
        } else {
            // `{}` on f64 prints the shortest text that parses back to the same value.
            write!(w, "{} {} {}", p.x, p.y, p.z)?;
            if let Some(n) = &cloud.normals {
                write!(w, " {} {} {}", n[i][0], n[i][1], n[i][2])?;
            }
            if let Some(c) = &cloud.colors {
                let d = if colors8 { 257 } else { 1 };
                write!(w, " {} {} {}", c[i][0] / d, c[i][1] / d, c[i][2] / d)?;
            }
            if let Some(t) = &cloud.intensity {
                write!(w, " {}", t[i])?;
            }
            if let Some(t) = &cloud.gps_time {
                write!(w, " {}", t[i])?;
            }
            writeln!(w)?;
        }
    }
    w.flush()?;
    Ok(())
}
