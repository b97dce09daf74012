//! Writing LAS/LAZ (LAS 1.4, point format 6, or 7 with colour) through the `las` crate.
//!
//! Records are encoded by us in bulk ([`las_records::encode_6_7`](super::las_records)) and handed
//! to `las` as raw slabs, which it writes (or LASzip-compresses) without per-point conversion.
//!
//! Quantisation: 0.001 m unless the caller passes a finer source quantisation to keep; the offset
//! is the bounds' minimum rounded down to a whole unit; when the extent would overflow the 32-bit
//! integers at that scale, the scale is coarsened by 10 until it fits (only for extents beyond
//! ~2,000 km). Normals are not written (LAS has no standard field for them). CRS: WKT goes into
//! the LAS 1.4 WKT VLR; an EPSG code into a GeoTIFF GeoKeyDirectory VLR.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use las::point::Format as LasFormat;
use las::{Builder, PointDataBuilder, Transform, Vector, Vlr, Writer};

use super::las_records::encode_6_7;
use super::{CrsInfo, IoError};
use crate::cloud::{Bounds, PointCloud};

/// Default quantisation step (metres for metric CRSs).
pub const DEFAULT_SCALE: f64 = 0.001;

pub(crate) fn las_err(e: las::Error) -> IoError {
    match e {
        las::Error::Io(io) => IoError::Io(io),
        other => IoError::Io(std::io::Error::other(format!("LAS writer: {other}"))),
    }
}

/// Scale and offset for `bounds`; `keep` is a source quantisation to reuse when it is finer than
/// the default on every axis.
pub(crate) fn choose_transform(bounds: &Bounds, keep: Option<([f64; 3], [f64; 3])>) -> ([f64; 3], [f64; 3]) {
    if let Some((s, o)) = keep
        && s.iter().all(|v| v.abs() <= DEFAULT_SCALE && *v > 0.0)
    {
        return (s, o);
    }
    let mut scale = [DEFAULT_SCALE; 3];
    let mut offset = [0.0; 3];
    if !bounds.is_empty() {
        for i in 0..3 {
            offset[i] = bounds.min[i].floor();
            while (bounds.max[i] - offset[i]) / scale[i] > 2.0e9 {
                scale[i] *= 10.0;
            }
        }
    }
    (scale, offset)
}

/// A streaming LAS/LAZ writer for clouds with a fixed attribute set.
pub(crate) struct LasSink {
    writer: Writer<BufWriter<File>>,
    format: LasFormat,
    transforms: Vector<Transform>,
    scale: [f64; 3],
    offset: [f64; 3],
    rgb: bool,
    bytes: Vec<u8>,
    written: u64,
}

impl LasSink {
    pub(crate) fn create(
        path: &Path,
        rgb: bool,
        scale: [f64; 3],
        offset: [f64; 3],
        crs: Option<&CrsInfo>,
        compressed: bool,
    ) -> Result<LasSink, IoError> {
        let mut builder = Builder::from((1, 4));
        let mut format = LasFormat::new(if rgb { 7 } else { 6 }).map_err(las_err)?;
        format.is_compressed = compressed;
        builder.point_format = format;
        builder.generating_software = "sitetwin".to_string();
        builder.system_identifier = "sitetwin".to_string();
        let t = |i: usize| Transform { scale: scale[i], offset: offset[i] };
        let transforms = Vector { x: t(0), y: t(1), z: t(2) };
        builder.transforms = transforms;
        if let Some(CrsInfo::Epsg(code)) = crs {
            builder.vlrs.push(geokey_vlr(*code));
        }
        let mut header = builder.into_header().map_err(las_err)?;
        if let Some(CrsInfo::Wkt(w)) = crs {
            header.set_wkt_crs(w.as_bytes().to_vec()).map_err(las_err)?;
        }
        let file = BufWriter::with_capacity(1 << 20, File::create(path)?);
        let writer = Writer::new(file, header).map_err(las_err)?;
        Ok(LasSink { writer, format, transforms, scale, offset, rgb, bytes: Vec::new(), written: 0 })
    }

    pub(crate) fn write(&mut self, cloud: &PointCloud) -> Result<(), IoError> {
        // Several LAZ chunks (50,000 points) per slab, so `laz-parallel` compresses them on all cores.
        const SLAB: usize = 1 << 18;
        for start in (0..cloud.len()).step_by(SLAB) {
            let end = (start + SLAB).min(cloud.len());
            self.bytes.clear();
            for i in start..end {
                let rgb = if self.rgb { Some(cloud.colors.as_ref().map_or([0; 3], |c| c[i])) } else { None };
                encode_6_7(
                    &mut self.bytes,
                    &cloud.points[i],
                    &self.scale,
                    &self.offset,
                    cloud.intensity.as_ref().map_or(0, |v| v[i]),
                    cloud.gps_time.as_ref().map_or(0.0, |v| v[i]),
                    rgb,
                );
            }
            let mut fmt = self.format;
            fmt.is_compressed = false;
            let pd = PointDataBuilder::new()
                .with_format(fmt)
                .with_transforms(self.transforms)
                .build_from_bytes(std::mem::take(&mut self.bytes))
                .map_err(las_err)?;
            self.writer.write_points(&pd).map_err(las_err)?;
            self.written += (end - start) as u64;
        }
        Ok(())
    }

    pub(crate) fn finish(mut self) -> Result<u64, IoError> {
        self.writer.close().map_err(las_err)?;
        Ok(self.written)
    }
}

/// A GeoKeyDirectoryTag VLR naming one EPSG code (projected unless it is a common geographic one).
fn geokey_vlr(code: u32) -> Vlr {
    let geographic = matches!(code, 4326 | 4979 | 4269 | 4258 | 4937);
    let value = u16::try_from(code).unwrap_or(32767);
    let (model, key) = if geographic { (2u16, 2048u16) } else { (1, 3072) };
    let words: [u16; 12] = [1, 1, 0, 2, 1024, 0, 1, model, key, 0, 1, value];
    Vlr {
        user_id: "LASF_Projection".to_string(),
        record_id: 34735,
        description: "GeoTIFF GeoKeyDirectoryTag".to_string(),
        data: words.iter().flat_map(|w| w.to_le_bytes()).collect(),
    }
}

/// Writes `cloud` as LAS 1.4 (LAZ when `compressed`), format 7 when it has colour else 6, with the
/// default quantisation and `crs` recorded as described in the module docs.
pub fn write_las(path: &Path, cloud: &PointCloud, crs: Option<&CrsInfo>, compressed: bool) -> Result<(), IoError> {
    cloud.validate().map_err(IoError::Unsupported)?;
    let (scale, offset) = choose_transform(&cloud.bounds(), None);
    let mut sink = LasSink::create(path, cloud.colors.is_some(), scale, offset, crs, compressed)?;
    sink.write(cloud)?;
    sink.finish()?;
    Ok(())
}
