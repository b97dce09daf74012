//! Point-cloud readers and writers.
//!
//! Files are recognised from their bytes ([`sniff`]), never their names. Each format is one small
//! module implementing the streaming [`PointSource`] trait; the three entry points are loops over
//! a source:
//! - [`scan_file`]: one validating pass in bounded memory (a few MiB whatever the file size; the
//!   exception is `binary_compressed` PCD, whose compressed block is decompressed in memory),
//!   giving a [`CloudSummary`] — what the upload endpoint calls;
//! - [`read_file`]: the whole cloud in memory;
//! - [`convert_to_laz`]: streaming conversion to LAZ.
//!
//! Writers: [`write_las`] (LAS/LAZ 1.4) and [`write_ply`].
//!
//! # Decisions
//! - Hostile input never panics, never allocates from a count it has not checked against the file
//!   size, never loops without consuming bytes. Third-party decoders (`laz`, `e57`) run under
//!   `catch_unwind`; a panic there is reported as [`IoError::Corrupt`] (and counted by
//!   [`decoder_panics_caught`]).
//! - A header that declares more points than the bytes hold is [`IoError::CountMismatch`],
//!   detected before any point is read wherever the record size is fixed (LAS, binary PLY/PCD).
//! - An empty (0-byte) file is [`IoError::Empty`]. A valid file of zero points is `Ok` with
//!   `points == 0`; whether that is acceptable (an upload is not) is the caller's decision.
//! - Uncompressed LAS is decoded from raw records in 8 MiB slabs by our own code; a scan only takes
//!   the min/max of the raw integers, which is what makes it run at memory speed.
//! - LAZ is decoded on a worker thread (overlapping decompression with our decoding) and written
//!   with `las`'s `laz-parallel` compressor.
//!
//! # Known limits
//! - `laz`'s GPS-time decoder for LAZ point formats 6–10 recurses without bound on corrupt data.
//!   [`scan_file`] therefore skips decoding that one layer (so a corrupt GPS layer passes a scan
//!   and fails later in [`read_file`]); full reads run on a 2 GiB decoder stack, enough for corrupt
//!   layers up to ~18 KB. A crafted file with a larger corrupt GPS layer can still overflow that
//!   stack and abort the process: run `read_file`/`convert_to_laz` on untrusted LAZ in a child
//!   process.
//! - `binary_compressed` PCD is decompressed in memory (up to [`MAX_COMPRESSED_BODY`]).
//! - NaN "holes" of organised PCD clouds are refused like any non-finite coordinate.
//! - LAS output has no normals (no standard field) and no NIR (the cloud type has none), so
//!   [`convert_to_laz`] writes point format 6 or 7, never 8.

mod convert;
mod e57;
mod error;
mod format;
mod las_header;
mod las_read;
mod las_records;
mod las_write;
mod laz_guard;
mod lzf;
mod pcd;
mod ply_header;
mod ply_read;
mod ply_write;
mod source;
mod summary;
mod text;
mod xyz;

use std::path::Path;

pub use convert::convert_to_laz;
pub use error::IoError;
pub use format::{Format, sniff};
pub use las_read::decoder_panics_caught;
pub use las_write::{DEFAULT_SCALE, write_las};
pub use pcd::MAX_COMPRESSED_BODY;
pub use ply_write::write_ply;
pub use source::{PointSource, SourceInfo, open_source};
pub use summary::{Attributes, CloudSummary, CrsInfo, ScanLimits};

use crate::cloud::{Bounds, PointCloud};

/// Points per chunk in the entry points' loops.
const CHUNK: usize = 1 << 17;

fn summarize(info: &SourceInfo, points: u64, bounds: Bounds) -> CloudSummary {
    CloudSummary {
        format: info.format,
        format_version: info.format_version.clone(),
        points,
        bounds,
        attributes: info.attributes,
        crs: info.crs.clone(),
        density_per_m2: summary::density(points, &bounds, info.crs.as_ref()),
        point_format: info.point_format,
        declared_points: info.declared_points,
    }
}

/// One streaming pass over a file: validates it completely and summarises it without holding the
/// points in memory. `progress(bytes_done, bytes_total)` is called after every chunk.
pub fn scan_file(path: &Path, limits: &ScanLimits, progress: &mut dyn FnMut(u64, u64)) -> Result<CloudSummary, IoError> {
    let mut src = source::open_with(path, true)?;
    let info = src.summary_hint().clone();
    if info.declared_points.is_some_and(|d| d > limits.max_points) {
        return Err(IoError::TooManyPoints { limit: limits.max_points });
    }
    let total = info.bytes_total;
    progress(0, total);
    let mut bounds = Bounds::empty();
    let mut scratch = PointCloud::default();
    let mut count = 0u64;
    loop {
        let want = CHUNK.min(usize::try_from(limits.max_points.saturating_sub(count).saturating_add(1)).unwrap_or(CHUNK));
        let n = src.scan_chunk(&mut scratch, want, &mut bounds)?;
        if n == 0 {
            break;
        }
        count += n as u64;
        if count > limits.max_points {
            return Err(IoError::TooManyPoints { limit: limits.max_points });
        }
        progress(src.bytes_done().min(total), total);
    }
    progress(total, total);
    Ok(summarize(&info, count, bounds))
}

/// Reads a whole file into memory (validating it as [`scan_file`] does).
pub fn read_file(path: &Path) -> Result<(PointCloud, CloudSummary), IoError> {
    let mut src = open_source(path)?;
    let info = src.summary_hint().clone();
    let mut all = PointCloud::default();
    source::prepare(&mut all, &info.attributes);
    // Pre-allocate from the declared count only up to a cap: the count is untrusted.
    let cap = info.declared_points.unwrap_or(0).min(1 << 20) as usize;
    all.points.reserve(cap);
    let mut chunk = PointCloud::default();
    while src.read_chunk(&mut chunk, CHUNK)? > 0 {
        source::append(&mut all, &chunk);
    }
    let bounds = all.bounds();
    let summary = summarize(&info, all.len() as u64, bounds);
    Ok((all, summary))
}
