//! Streaming access to any readable file: the [`PointSource`] trait, opening a file by its bytes,
//! and the progress-counting reader every format reads through.
//!
//! Every reader is a `PointSource`, so [`scan_file`](super::scan_file), [`read_file`](super::read_file)
//! and [`convert_to_laz`](super::convert_to_laz) are each one loop over chunks, whatever the format:
//! memory stays bounded by the chunk size, and the checks (truncation, count lies, non-finite
//! coordinates) live once in each format's reader.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::{Attributes, CrsInfo, Format, IoError};
use crate::cloud::{Bounds, PointCloud};

/// What a source knows from its header, before any point is read.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    /// Format recognised from the bytes.
    pub format: Format,
    /// Version or variant (see [`CloudSummary::format_version`](super::CloudSummary::format_version)).
    pub format_version: Option<String>,
    /// Points the header declares, if it declares any.
    pub declared_points: Option<u64>,
    /// Attributes the points will carry.
    pub attributes: Attributes,
    /// CRS the file declares.
    pub crs: Option<CrsInfo>,
    /// LAS point data record format.
    pub point_format: Option<u8>,
    /// LAS quantisation (scale per axis), for writers that want to keep it.
    pub scale: Option<[f64; 3]>,
    /// LAS offsets per axis, paired with `scale`.
    pub offset: Option<[f64; 3]>,
    /// Size of the file in bytes.
    pub bytes_total: u64,
}

impl SourceInfo {
    /// What a format without LAS quantisation or point formats knows (PLY, PCD, XYZ, E57).
    pub(crate) fn unquantised(
        format: Format,
        format_version: Option<String>,
        declared_points: Option<u64>,
        attributes: Attributes,
        crs: Option<CrsInfo>,
        bytes_total: u64,
    ) -> Self {
        SourceInfo { format, format_version, declared_points, attributes, crs, point_format: None, scale: None, offset: None, bytes_total }
    }
}

/// How a source stored an intensity value, which decides how it is widened to LAS's 16 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IntensityStorage {
    /// One byte (0–255): scaled by 257 so 255 becomes 65535.
    Byte,
    /// Floating point: values within 0–1 are a fraction of full scale, others are taken as counts.
    Float,
    /// A wider integer: taken as a 16-bit count, clamped.
    Wide,
}

/// An intensity value widened to 16 bits (the rule every reader without LAS intensity follows).
pub(crate) fn intensity16(v: f64, storage: IntensityStorage) -> u16 {
    match storage {
        IntensityStorage::Byte => (v.clamp(0.0, 255.0) as u16) * 257,
        IntensityStorage::Float if (0.0..=1.0).contains(&v) => (v * 65535.0).round() as u16,
        _ => v.round().clamp(0.0, 65535.0) as u16,
    }
}

/// A streaming reader of one file.
pub trait PointSource: Send {
    /// What the header said.
    fn summary_hint(&self) -> &SourceInfo;

    /// Clears `out`, then fills it with up to `max` points (attribute vectors are `Some` exactly for
    /// the attributes in [`SourceInfo::attributes`]). Returns how many were read; 0 means the end,
    /// reached only after the file has been checked to be complete.
    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError>;

    /// Bytes of the file consumed so far (for progress).
    fn bytes_done(&self) -> u64;

    /// Like [`PointSource::read_chunk`] but only widens `bounds` (a source may do that faster than
    /// decoding: uncompressed LAS takes min/max of the raw integers). `scratch` is working space.
    fn scan_chunk(&mut self, scratch: &mut PointCloud, max: usize, bounds: &mut Bounds) -> Result<usize, IoError> {
        let n = self.read_chunk(scratch, max)?;
        if n > 0 {
            bounds.merge(&scratch.bounds());
        }
        Ok(n)
    }
}

/// Opens `path` as a streaming source, recognising its format from its first bytes.
pub fn open_source(path: &Path) -> Result<Box<dyn PointSource>, IoError> {
    open_with(path, false)
}

/// Like [`open_source`]; with `scan_only`, a source may skip decoding attributes that a scan does
/// not report. LAZ uses it to skip the GPS-time layer of point formats 6–10, whose decoder in `laz`
/// recurses without bound on corrupt data (see `las_read`).
pub(crate) fn open_with(path: &Path, scan_only: bool) -> Result<Box<dyn PointSource>, IoError> {
    let mut file = File::open(path)?;
    let len = file.metadata()?.len();
    if len == 0 {
        return Err(IoError::Empty);
    }
    let mut head = vec![0u8; len.min(64 * 1024) as usize];
    file.read_exact(&mut head)?;
    file.seek(SeekFrom::Start(0))?;
    let format = super::sniff(&head).ok_or(IoError::UnknownFormat)?;
    match format {
        Format::Las | Format::Laz => super::las_read::open(file, len, scan_only),
        Format::Ply => super::ply_read::open(file, len),
        Format::Pcd => super::pcd::open(file, len),
        Format::E57 => super::e57::open(path, file, len),
        Format::Xyz => super::xyz::open(file, len),
    }
}

/// A reader that publishes its position, so a source can report progress even after handing its
/// reader to a decoder (LAZ, E57) that owns it.
#[derive(Debug)]
pub(crate) struct Counted<R> {
    inner: R,
    pos: Arc<AtomicU64>,
}

impl<R> Counted<R> {
    pub(crate) fn new(inner: R) -> (Self, Arc<AtomicU64>) {
        let pos = Arc::new(AtomicU64::new(0));
        (Counted { inner, pos: pos.clone() }, pos)
    }
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

impl<R: Seek> Seek for Counted<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let p = self.inner.seek(to)?;
        self.pos.store(p, Ordering::Relaxed);
        Ok(p)
    }
}

/// Clears `out` and gives it exactly the attribute vectors `attrs` names.
pub(crate) fn prepare(out: &mut PointCloud, attrs: &Attributes) {
    out.points.clear();
    fn set<T>(v: &mut Option<Vec<T>>, on: bool) {
        match (v.as_mut(), on) {
            (Some(v), true) => v.clear(),
            (None, true) => *v = Some(Vec::new()),
            (_, false) => *v = None,
        }
    }
    set(&mut out.colors, attrs.rgb);
    set(&mut out.intensity, attrs.intensity);
    set(&mut out.normals, attrs.normals);
    set(&mut out.gps_time, attrs.gps_time);
}

/// Returns `NonFinite` for the first point of `out` (whose first point has global index `first`)
/// with a NaN or infinite coordinate.
pub(crate) fn check_finite(out: &PointCloud, first: u64) -> Result<(), IoError> {
    match out.points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        Some(i) => Err(IoError::NonFinite { index: first + i as u64 }),
        None => Ok(()),
    }
}

/// Appends `chunk` to `all` (both with the same attribute set).
pub(crate) fn append(all: &mut PointCloud, chunk: &PointCloud) {
    all.points.extend_from_slice(&chunk.points);
    fn ext<T: Clone>(a: &mut Option<Vec<T>>, b: &Option<Vec<T>>) {
        match (a.as_mut(), b) {
            (Some(a), Some(b)) => a.extend_from_slice(b),
            (None, Some(b)) => *a = Some(b.clone()),
            _ => {}
        }
    }
    ext(&mut all.colors, &chunk.colors);
    ext(&mut all.intensity, &chunk.intensity);
    ext(&mut all.normals, &chunk.normals);
    ext(&mut all.gps_time, &chunk.gps_time);
}
