//! `sitetwin georef --cloud SFM.ply --cameras cams.csv [--origin lat,lon,h] --out OUT.laz`: place an
//! SfM reconstruction in the site frame from its cameras' GPS positions.
//!
//! `cams.csv` has a header row naming (in any order, case-insensitive) `name`, `x`, `y`, `z` (the
//! camera centre in the SfM frame) and `lat`, `lon` (degrees, WGS84) and `h` (ellipsoidal metres;
//! `alt`/`height` accepted). The site frame is ENU at `--origin`, or at the mean GPS position when it
//! is not given. A 7-DoF similarity is fitted in RANSAC (see
//! `sitetwin_registration::geodesy::georef`); the cloud is written in the site frame, and the fit
//! (transform, scale, inliers, residual statistics) printed as a table or, with `--json`, as one
//! JSON object.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Point3;
use sitetwin_registration::geodesy::georef::{georeference, GeorefParams};
use sitetwin_registration::geodesy::{Geodetic, SiteFrame};
use sitetwin_registration::PointCloud;

use super::CliError;

/// Arguments of `sitetwin georef`.
#[derive(Debug, clap::Args)]
pub struct GeorefArgs {
    /// The SfM cloud (any supported format), in the reconstruction's own frame.
    #[arg(long)]
    pub cloud: PathBuf,
    /// CSV of camera centres and GPS positions (see the command's docs for the columns).
    #[arg(long)]
    pub cameras: PathBuf,
    /// Site-frame origin `lat,lon,h` (degrees, degrees, ellipsoidal metres); default: mean GPS position.
    #[arg(long)]
    pub origin: Option<String>,
    /// Output cloud in the site frame (`.laz` compressed, else LAS).
    #[arg(long)]
    pub out: PathBuf,
    /// Cameras farther than this from their GPS position after the fit are outliers (metres; see
    /// `GeorefParams::inlier_threshold` for why 10).
    #[arg(long, default_value_t = 10.0)]
    pub inlier_threshold: f64,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One row of `cams.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRow {
    /// Image or camera name.
    pub name: String,
    /// Centre in the SfM frame.
    pub sfm: Point3<f64>,
    /// GPS position.
    pub gps: Geodetic,
}

/// Parses `cams.csv`; errors name the line.
pub fn parse_cameras(text: &str, file: &str) -> Result<Vec<CameraRow>, CliError> {
    let bad = |m: String| CliError::BadInput(format!("{file}: {m}"));
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or_else(|| bad("empty file".into()))?;
    let cols: Vec<String> = header.split(',').map(|c| c.trim().to_ascii_lowercase()).collect();
    let find = |names: &[&str]| cols.iter().position(|c| names.contains(&c.as_str()));
    let idx = |names: &[&str]| find(names).ok_or_else(|| bad(format!("header lacks a {:?} column (have {cols:?})", names[0])));
    let (iname, ix, iy, iz) = (find(&["name", "image", "camera"]), idx(&["x"])?, idx(&["y"])?, idx(&["z"])?);
    let (ilat, ilon, ih) = (idx(&["lat", "latitude"])?, idx(&["lon", "longitude", "lng"])?, idx(&["h", "alt", "height", "altitude"])?);
    let mut out = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |i: usize| -> Result<f64, CliError> {
            let s = f.get(i).ok_or_else(|| bad(format!("line {}: too few columns", n + 1)))?;
            s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| bad(format!("line {}: {s:?} is not a number", n + 1)))
        };
        let gps = Geodetic { lat: num(ilat)?, lon: num(ilon)?, h: num(ih)? };
        if gps.lat.abs() > 90.0 || gps.lon.abs() > 180.0 {
            return Err(bad(format!("line {}: latitude/longitude out of range", n + 1)));
        }
        let name = iname.and_then(|i| f.get(i)).map_or_else(|| format!("camera{}", out.len()), |s| s.to_string());
        out.push(CameraRow { name, sfm: Point3::new(num(ix)?, num(iy)?, num(iz)?), gps });
    }
    Ok(out)
}

fn parse_origin(s: &str) -> Result<Geodetic, CliError> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| CliError::BadInput(format!("--origin must be lat,lon,h, got {s:?}")))?;
    match v.as_slice() {
        [lat, lon, h] if lat.abs() <= 90.0 && lon.abs() <= 180.0 && h.is_finite() => Ok(Geodetic { lat: *lat, lon: *lon, h: *h }),
        _ => Err(CliError::BadInput(format!("--origin must be lat,lon,h with |lat| ≤ 90 and |lon| ≤ 180, got {s:?}"))),
    }
}

/// Runs `sitetwin georef`.
pub fn run(args: &GeorefArgs) -> Result<(), CliError> {
    let text = std::fs::read_to_string(&args.cameras).map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", args.cameras.display())))?;
    let cams = parse_cameras(&text, &args.cameras.display().to_string())?;
    if cams.len() < 3 {
        return Err(CliError::BadInput(format!("{}: at least 3 cameras are needed, found {}", args.cameras.display(), cams.len())));
    }
    let origin = match &args.origin {
        Some(o) => parse_origin(o)?,
        None => {
            let n = cams.len() as f64;
            Geodetic {
                lat: cams.iter().map(|c| c.gps.lat).sum::<f64>() / n,
                lon: cams.iter().map(|c| c.gps.lon).sum::<f64>() / n,
                h: cams.iter().map(|c| c.gps.h).sum::<f64>() / n,
            }
        }
    };
    let site = SiteFrame::new(origin).map_err(|e| CliError::BadInput(e.to_string()))?;
    let (cloud, _) = super::register::read_cloud(&args.cloud)?;
    let sfm: Vec<Point3<f64>> = cams.iter().map(|c| c.sfm).collect();
    let enu: Vec<Point3<f64>> = cams.iter().map(|c| site.from_geodetic(&c.gps)).collect();
    let params = GeorefParams { inlier_threshold: args.inlier_threshold, ..GeorefParams::default() };
    let fit = georeference(&sfm, &enu, &params).map_err(|e| CliError::BadInput(e.to_string()))?;
    let moved = PointCloud { points: cloud.points.iter().map(|p| fit.similarity.apply(p)).collect(), normals: None, ..cloud.clone() };
    write_out(&args.out, &moved)?;
    let m = fit.similarity.to_matrix();
    let outliers: Vec<&str> = cams.iter().zip(&fit.inliers).filter(|(_, k)| !**k).map(|(c, _)| c.name.as_str()).collect();
    let inliers = fit.inliers.iter().filter(|k| **k).count();
    let mut stdout = std::io::stdout().lock();
    let text = if args.json {
        serde_json::json!({
            "origin": origin,
            "transform": (0..4).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]]).collect::<Vec<_>>(),
            "scale": fit.similarity.scale,
            "cameras": cams.len(),
            "inliers": inliers,
            "outliers": outliers,
            "residuals": fit.stats,
            "points": moved.len(),
        })
        .to_string()
    } else {
        format!(
            "site origin {:.8}, {:.8}, {:.3} m (ellipsoidal)\nscale {:.6}\ncameras {} ({} inliers; outliers: {})\nresiduals over inliers: RMSE {:.3} m, median {:.3} m, max {:.3} m\nwrote {} points to {}",
            origin.lat, origin.lon, origin.h, fit.similarity.scale, cams.len(), inliers,
            if outliers.is_empty() { "none".to_string() } else { outliers.join(", ") },
            fit.stats.rmse, fit.stats.median, fit.stats.max, moved.len(), args.out.display()
        )
    };
    writeln!(stdout, "{text}").map_err(|e| CliError::Failed(e.to_string()))
}

fn write_out(path: &Path, cloud: &PointCloud) -> Result<(), CliError> {
    let compressed = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("laz"));
    // The site frame is a local ENU frame: no EPSG code describes it, so no CRS is written.
    sitetwin_registration::io::write_las(path, cloud, None, compressed).map_err(|e| {
        if e.is_bad_input() { CliError::BadInput(format!("{}: {e}", path.display())) } else { CliError::Failed(format!("{}: {e}", path.display())) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_camera_csv_and_refuses_bad_rows() {
        let ok = "name,x,y,z,lat,lon,h\nimg1,0,0,0,38.88,-76.56,10\nimg2, 1, 0, 0, 38.8801, -76.56, 10.5\n";
        let c = parse_cameras(ok, "c.csv").unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].name, "img2");
        assert!((c[1].gps.lat - 38.8801).abs() < 1e-12);
        assert!(parse_cameras("x,y,z,lat,lon\n1,2,3,4,5\n", "c.csv").is_err());
        assert!(parse_cameras("x,y,z,lat,lon,h\n1,2,3,4,five,6\n", "c.csv").is_err());
        assert!(parse_cameras("x,y,z,lat,lon,h\n1,2,3,95,5,6\n", "c.csv").is_err());
        assert!(parse_origin("38.9,-76.5,12").is_ok());
        assert!(parse_origin("38.9,-76.5").is_err());
    }
}
