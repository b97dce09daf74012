//! Prints, for each file given, one JSON line with what `read_file` made of it: format, counts,
//! bounds, and a SHA-256 of the quantised points, for comparison with an independent reader
//! (`scripts/readers_crosscheck.py` compares it with laspy).
//!
//! Quantisation for the hash: LAS/LAZ points go back to their raw integers with the file's own
//! scale and offset, `round((x - offset) / scale)`; other formats use `round(x / 0.001)`. The hash
//! is over the little-endian i64 triplets in file order.
//!
//! `cargo run --release -p sitetwin-registration --example dump_summary -- FILE...`

use sha2::{Digest, Sha256};
use sitetwin_registration::io::{open_source, read_file};
use std::path::Path;

fn main() {
    let mut failed = false;
    for arg in std::env::args().skip(1) {
        let path = Path::new(&arg);
        let info = match open_source(path) {
            Ok(s) => s.summary_hint().clone(),
            Err(e) => {
                println!("{}", serde_json::json!({"path": arg, "error": e.to_string()}));
                failed = true;
                continue;
            }
        };
        match read_file(path) {
            Ok((cloud, summary)) => {
                let (scale, offset) = (info.scale.unwrap_or([0.001; 3]), info.offset.unwrap_or([0.0; 3]));
                let mut h = Sha256::new();
                for p in &cloud.points {
                    for i in 0..3 {
                        let q = ((p[i] - offset[i]) / scale[i]).round() as i64;
                        h.update(q.to_le_bytes());
                    }
                }
                let hash: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
                println!(
                    "{}",
                    serde_json::json!({
                        "path": arg,
                        "format": summary.format.as_str(),
                        "version": summary.format_version,
                        "points": summary.points,
                        "declared": summary.declared_points,
                        "point_format": summary.point_format,
                        "min": summary.bounds.min,
                        "max": summary.bounds.max,
                        "attributes": summary.attributes,
                        "crs": summary.crs,
                        "density_per_m2": summary.density_per_m2,
                        "sha256_quantised": hash,
                    })
                );
            }
            Err(e) => {
                println!("{}", serde_json::json!({"path": arg, "error": e.to_string()}));
                failed = true;
            }
        }
    }
    if failed {
        std::process::exit(1);
    }
}
