//! Streaming conversion of any readable file to LAZ.
//!
//! Two passes: a validating scan (bounds for the offsets, and a refused file never produces
//! output), then a read-and-write pass. The output is written to `<dst>.partial` and renamed over
//! `dst` only when complete, so a failed conversion leaves no half-written file under `dst`.
//! Progress runs over twice the file size (both passes).

use std::path::{Path, PathBuf};

use super::las_write::{LasSink, choose_transform};
use super::source::open_source;
use super::{Format, IoError};
use crate::cloud::{Bounds, PointCloud};

const CHUNK: usize = 1 << 16;
/// Points per write: several LAZ chunks, so `laz-parallel` can compress them concurrently.
const WRITE_CHUNK: usize = 1 << 18;

/// Converts `src` (any readable format) to LAZ at `dst`: LAS 1.4 point format 6, or 7 when the
/// source has colour; the source's CRS kept; quantisation 0.001 unless a LAS/LAZ source's own scale
/// is finer (then its scale and offsets are kept, losslessly). Returns the points written.
pub fn convert_to_laz(src: &Path, dst: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<u64, IoError> {
    // Pass 1: validate and find the bounds.
    let mut source = super::source::open_with(src, true)?;
    let info = source.summary_hint().clone();
    let total = info.bytes_total.saturating_mul(2);
    let mut bounds = Bounds::empty();
    let mut scratch = PointCloud::default();
    progress(0, total);
    while source.scan_chunk(&mut scratch, CHUNK, &mut bounds)? > 0 {
        progress(source.bytes_done().min(info.bytes_total), total);
    }
    drop(source);

    let keep = match (info.format, info.scale, info.offset) {
        (Format::Las | Format::Laz, Some(s), Some(o)) => Some((s, o)),
        _ => None,
    };
    let (scale, offset) = choose_transform(&bounds, keep);
    let partial = partial_path(dst);
    let result = (|| {
        let mut sink = LasSink::create(&partial, info.attributes.rgb, scale, offset, info.crs.as_ref(), true)?;
        let mut source = open_source(src)?;
        let mut chunk = PointCloud::default();
        while source.read_chunk(&mut chunk, WRITE_CHUNK)? > 0 {
            sink.write(&chunk)?;
            progress(info.bytes_total + source.bytes_done().min(info.bytes_total), total);
        }
        sink.finish()
    })();
    match result {
        Ok(n) => {
            std::fs::rename(&partial, dst)?;
            progress(total, total);
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

fn partial_path(dst: &Path) -> PathBuf {
    let mut name = dst.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    dst.with_file_name(name)
}
