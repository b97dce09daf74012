//! Building one map version (blocking, CPU-heavy): read each placed cloud, bring it into the site
//! frame in f64 (its CRS conversion, then its placement transform), fuse ([`super::fuse`]), report
//! ([`super::report`]), and write the LAZ (quantised only at the end, to the millimetre) and the
//! level-of-detail files. Files are written under temporary names and renamed, so a version's files
//! are complete before its row exists.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix4, Point3};
use serde::Serialize;
use sitetwin_registration::PointCloud;
use sitetwin_registration::geodesy::{Geodetic, SiteFrame};

use super::fuse::{REGION_M, Source, fuse};
use super::lod::{Level, write_levels};
use super::report::{MapReport, report};
use crate::jobs::registration_work::crs_from_text;

/// One placed cloud to include.
#[derive(Debug, Clone)]
pub struct MapInput {
    /// The cloud's id.
    pub cloud_id: String,
    /// `uav`, `tls` or `other`.
    pub kind: String,
    /// Its file.
    pub path: PathBuf,
    /// Its CRS text, applied when `by_crs`.
    pub crs: Option<String>,
    /// Apply the CRS conversion first.
    pub by_crs: bool,
    /// Then this transform.
    pub transform: Matrix4<f64>,
}

/// Per source: points read and kept.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct SourceStats {
    /// Index used in the LOD records' `source` byte.
    pub index: usize,
    /// The cloud.
    pub cloud_id: String,
    /// Its kind.
    pub kind: String,
    /// Points read.
    pub points_in: usize,
    /// Points kept in the map.
    pub points_kept: usize,
}

/// What a build produced.
#[derive(Debug, Clone)]
pub struct BuiltMap {
    /// Points in the LAZ.
    pub points: usize,
    /// Size of the LAZ.
    pub bytes: u64,
    /// Bounds, site frame.
    pub min: [f64; 3],
    /// Bounds, site frame.
    pub max: [f64; 3],
    /// Per source.
    pub sources: Vec<SourceStats>,
    /// The report.
    pub report: MapReport,
    /// The levels of detail.
    pub lod: Vec<Level>,
}

/// The LAZ of version `version` in `dir`.
pub fn laz_path(dir: &Path, version: i64) -> PathBuf {
    dir.join(format!("v{version}.laz"))
}

fn load(input: &MapInput, origin: Option<Geodetic>) -> Result<Source, String> {
    let (cloud, _) = sitetwin_registration::io::read_file(&input.path).map_err(|e| format!("cloud `{}`: {e}", input.cloud_id))?;
    let mut points = cloud.points;
    if input.by_crs {
        let text = input.crs.as_deref().ok_or_else(|| format!("cloud `{}` is placed by a CRS it does not have", input.cloud_id))?;
        let crs = crs_from_text(text).map_err(|e| format!("cloud `{}`: {e}", input.cloud_id))?;
        let origin = origin.ok_or_else(|| "the site has no origin".to_string())?;
        let frame = SiteFrame::new(origin).map_err(|e| e.to_string())?;
        points = frame.from_crs(&crs, &points).map_err(|e| format!("cloud `{}`: {e}", input.cloud_id))?;
    }
    let t = input.transform;
    let points = points.iter().map(|p| Point3::from_homogeneous(t * p.to_homogeneous()).unwrap_or(*p)).collect();
    Ok(Source { cloud_id: input.cloud_id.clone(), kind: input.kind.clone(), points, colors: cloud.colors })
}

/// Builds version `version` into `dir` (see the module docs).
pub fn build_map(inputs: &[MapInput], origin: Option<Geodetic>, dir: &Path, version: i64) -> Result<BuiltMap, String> {
    if inputs.is_empty() {
        return Err("no cloud of the site is placed in the site frame yet: upload a georeferenced cloud or run a registration".into());
    }
    let sources: Vec<Source> = inputs.iter().map(|i| load(i, origin)).collect::<Result<_, _>>()?;
    let fused = fuse(&sources, REGION_M)?;
    if fused.points.is_empty() {
        return Err("the placed clouds hold no points".into());
    }
    let rep = report(&sources, &fused, REGION_M);
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    for p in &fused.points {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let dst = laz_path(dir, version);
    let tmp = dst.with_extension("laz.part");
    let cloud = PointCloud { points: fused.points.clone(), colors: fused.colors.clone(), ..PointCloud::default() };
    // The site frame is a local ENU frame: no EPSG code describes it, so no CRS is written.
    sitetwin_registration::io::write_las(&tmp, &cloud, None, true).map_err(|e| e.to_string())?;
    std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| e.to_string())?;
    let lod = write_levels(&fused, min, max, dir, &format!("v{version}")).map_err(|e| format!("writing the levels of detail: {e}"))?;
    std::fs::rename(&tmp, &dst).map_err(|e| e.to_string())?;
    let _ = crate::files::sync_dir(dir);
    let bytes = std::fs::metadata(&dst).map(|m| m.len()).map_err(|e| e.to_string())?;
    let stats = sources
        .iter()
        .enumerate()
        .map(|(i, s)| SourceStats { index: i, cloud_id: s.cloud_id.clone(), kind: s.kind.clone(), points_in: s.points.len(), points_kept: fused.kept[i] })
        .collect();
    Ok(BuiltMap { points: fused.points.len(), bytes, min, max, sources: stats, report: rep, lod })
}
