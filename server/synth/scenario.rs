//! The generator's stages in order, the files they write, and the report (statistics, truth
//! summary, timings) that goes into `manifest.json` and onto stderr.

use std::collections::HashSet;
use std::path::Path;

use nalgebra::{Matrix4, Point3, Vector3};
use rand::Rng;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;
use sitetwin_registration::PointCloud;
use sitetwin_registration::estimation::umeyama;
use sitetwin_registration::geodesy::georef::{georeference, GeorefParams};
use sitetwin_registration::geodesy::TransverseMercator;
use sitetwin_tracking::camera::CamerasFile;

use super::config::SynthConfig;
use super::detect::{self, CameraStats};
use super::error::SynthError;
use super::frames::{self, ORIGIN, UTM_EPSG, UTM_ZONE};
use super::output;
use super::progress::Progress;
use super::rng::{normal, stream, uniform};
use super::scene::Scene;
use super::stats::{self, Density};
use super::{cctv, movers, tls, truth, uav};

/// What a run produced (also written into the manifest).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// UAV points.
    pub uav_points: usize,
    /// TLS points per station.
    pub tls_points: Vec<usize>,
    /// Points in `map.laz`.
    pub map_points: usize,
    /// UAV density on the reference patches.
    pub uav_density: Density,
    /// TLS density (all stations).
    pub tls_density: Density,
    /// UAV + TLS density.
    pub combined_density: Density,
    /// Per-camera detection statistics.
    pub cameras: Vec<CameraStats>,
    /// Person detection recall over worker-frames in view (some body point in the image).
    pub recall_in_view: f64,
    /// Person detection recall over detectable worker-frames (expected ≈ 1 − miss rate).
    pub recall_detectable: f64,
    /// True detections / all detections.
    pub precision: f64,
    /// Stage timings, seconds (printed on stderr; left out of the manifest, which is byte-stable).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub timings: Vec<(String, f64)>,
    /// Total seconds (likewise).
    #[serde(skip_serializing_if = "is_zero")]
    pub total_seconds: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Incremental voxel-thinned union for `map.laz`.
struct MapBuilder {
    seen: HashSet<u64>,
    cloud: PointCloud,
    voxel: f64,
}

impl MapBuilder {
    fn add(&mut self, c: &PointCloud) {
        let part = output::thin_union(&[c], self.voxel);
        let k = |v: f64| ((v / self.voxel).floor() as i64 + (1 << 20)) as u64 & 0x1F_FFFF;
        for (i, p) in part.points.iter().enumerate() {
            if self.seen.insert(k(p.x) | (k(p.y) << 21) | (k(p.z) << 42)) {
                self.cloud.points.push(*p);
                if let (Some(d), Some(s)) = (self.cloud.colors.as_mut(), part.colors.as_ref()) {
                    d.push(s[i]);
                }
                if let (Some(d), Some(s)) = (self.cloud.intensity.as_mut(), part.intensity.as_ref()) {
                    d.push(s[i]);
                }
            }
        }
    }
}

fn add_density(a: &mut Density, b: Density) {
    a.horizontal += b.horizontal;
    a.vertical += b.vertical;
}

fn map_points(cloud: &PointCloud, f: impl Fn(&Point3<f64>) -> Point3<f64> + Sync + Send) -> PointCloud {
    PointCloud { points: cloud.points.par_iter().map(f).collect(), colors: cloud.colors.clone(), intensity: cloud.intensity.clone(), ..Default::default() }
}

/// Generates the scenario of `cfg` into `out` (created if missing). `quiet` silences progress.
pub fn generate(cfg: &SynthConfig, out: &Path, quiet: bool) -> Result<Report, SynthError> {
    cfg.validate()?;
    std::fs::create_dir_all(out).map_err(|e| SynthError::output(out, e))?;
    let mut pr = Progress::new(quiet);
    let seed = cfg.seed;
    let noise = &cfg.noise;
    let tm = TransverseMercator::utm(UTM_ZONE, true);
    let wkt = frames::utm_wkt();
    let mut files = Vec::new();
    let mut truths = serde_json::Map::new();

    pr.stage("scene");
    let scene = Scene::new();

    // --- UAV ---
    pr.stage("uav sampling");
    let images = uav::flight_plan(&scene);
    let uav_site = {
        let mut cb = |d: usize, t: usize| pr.fraction(d, t);
        uav::sample(&scene, &images, cfg.uav_points, noise, seed, &mut cb)
    };
    let uav_density = stats::density(&scene, &[&uav_site]);
    pr.stage("uav sfm + gps + georeferenced copy");
    let sfm_from_site = frames::sfm_from_site(seed);
    let site_from_sfm = sfm_from_site.try_inverse().ok_or_else(|| SynthError::Setting("degenerate SfM transform".into()))?;
    let scale = sfm_from_site.fixed_view::<3, 1>(0, 0).norm();
    let sfm = map_points(&uav_site, |p| frames::apply(&sfm_from_site, p));
    output::ply(&out.join("uav_sfm.ply"), &sfm)?;
    let mut rng = stream(seed, 7, 0);
    let mut csv = String::from("image,x,y,z,lat,lon,alt\n");
    let (mut sfm_c, mut gps_c) = (Vec::new(), Vec::new());
    let mut wild = 0;
    for img in &images {
        let c = Point3::from(img.centre);
        let sc = frames::apply(&sfm_from_site, &c) + Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * (0.02 * scale);
        let mut g = Vector3::new(noise.gps_h * normal(&mut rng), noise.gps_h * normal(&mut rng), noise.gps_v * normal(&mut rng));
        if rng.random::<f64>() < noise.gps_wild_fraction {
            let a = uniform(&mut rng, 0.0, std::f64::consts::TAU);
            let r = uniform(&mut rng, 15.0, 40.0);
            g += Vector3::new(r * a.cos(), r * a.sin(), 0.0);
            wild += 1;
        }
        let gp = c + g;
        let geo = frames::site_to_geodetic(&gp);
        csv.push_str(&format!("{},{:.6},{:.6},{:.6},{:.9},{:.9},{:.4}\n", img.name, sc.x, sc.y, sc.z, geo.lat, geo.lon, geo.h));
        sfm_c.push(sc);
        gps_c.push(gp);
    }
    output::text(&out.join("uav_cameras.csv"), &csv)?;
    let fit = georeference(&sfm_c, &gps_c, &GeorefParams { seed, ..Default::default() }).map_err(|e| SynthError::Setting(format!("UAV georeference failed: {e}")))?;
    let est = fit.similarity.to_matrix(); // SfM → estimated site
    let utm = map_points(&sfm, |p| frames::site_to_utm(&tm, &frames::apply(&est, p)));
    drop(sfm);
    output::laz(&out.join("uav_utm.laz"), &utm, Some(&wkt))?;
    drop(utm);
    let est_site_from_site = est * sfm_from_site; // true site → the UTM copy's site-frame coordinates
    let uav_utm_to_site = est_site_from_site.try_inverse().unwrap_or_else(Matrix4::identity);
    truths.insert("uav_sfm.ply".into(), json!({"to_site": frames::rows(&site_from_sfm), "scale": 1.0 / scale, "note": "maps raw SfM coordinates into the site frame (a similarity)"}));
    truths.insert("uav_utm.laz".into(), json!({"to_site": frames::rows(&uav_utm_to_site), "note": "maps the file's coordinates, converted to the site frame from UTM, into the true site frame: the georeferencing error of a GPS-only SfM fit", "georef_rmse_m": fit.stats.rmse, "gps_wild_fixes": wild}));
    output::text(&out.join("gt_uav_sfm_to_site.txt"), &frames::matrix_text(&site_from_sfm))?;
    files.push(json!({"name": "uav_sfm.ply", "what": "UAV photogrammetry cloud (SfM+MVS) in an arbitrary SfM frame (rotation, translation, scale); colour", "frame": "sfm", "crs": null, "points": uav_site.len()}));
    files.push(json!({"name": "uav_cameras.csv", "what": "image camera centres in the SfM frame (x,y,z) and their GPS fixes (lat, lon degrees; alt = WGS84 ellipsoidal metres)", "frame": "sfm + WGS84", "rows": images.len()}));
    files.push(json!({"name": "uav_utm.laz", "what": "the same cloud georeferenced from the GPS fixes alone (what a photogrammetry tool exports)", "frame": "UTM", "crs": format!("EPSG:{UTM_EPSG} (WKT in the LAS header)"), "points": uav_site.len()}));

    let mut map = MapBuilder { seen: HashSet::new(), cloud: PointCloud { colors: Some(Vec::new()), intensity: Some(Vec::new()), ..Default::default() }, voxel: cfg.map_voxel };
    map.add(&uav_site);
    let uav_points = uav_site.len();
    drop(uav_site);

    // --- TLS ---
    let stations = tls::stations(&scene, cfg.tls_stations);
    let per = cfg.tls_points / cfg.tls_stations;
    let mut tls_density = Density::default();
    let mut tls_counts = Vec::new();
    let mut station_json = Vec::new();
    for (k, s) in stations.iter().enumerate() {
        pr.stage(&format!("tls {} scan", s.id));
        let cloud = {
            let mut cb = |d: usize, t: usize| pr.fraction(d, t);
            tls::scan(&scene, s, k as u64, per, noise, seed, &mut cb)
        };
        pr.stage(&format!("tls {} georeference + write", s.id));
        add_density(&mut tls_density, stats::density(&scene, &[&cloud]));
        let (err, e) = frames::tls_georef_error(seed, k as u64, &s.position, noise.gps_h, noise.gps_v, noise.tls_heading_deg);
        let file = map_points(&cloud, |p| frames::site_to_utm(&tm, &frames::apply(&err, p)));
        let name = format!("{}.laz", s.id);
        output::laz(&out.join(&name), &file, Some(&wkt))?;
        drop(file);
        // TLS file → UAV UTM file, in the files' own UTM coordinates: a similarity fitted on
        // 2 000 of the station's points (UTM is conformal: the fit residual is sub-millimetre).
        let step = (cloud.len() / 2000).max(1);
        let (a, b): (Vec<_>, Vec<_>) = cloud.points.iter().step_by(step).map(|p| (frames::site_to_utm(&tm, &frames::apply(&err, p)), frames::site_to_utm(&tm, &frames::apply(&est_site_from_site, p)))).unzip();
        let fit_ab = umeyama(&a, &b, true);
        let (gt_txt, resid) = match &fit_ab {
            Some(sim) => {
                let m = sim.to_matrix();
                let r = a.iter().zip(&b).map(|(p, q)| (frames::apply(&m, p) - q).norm()).fold(0.0, f64::max);
                (frames::matrix_text(&m), r)
            }
            None => (String::new(), f64::NAN),
        };
        if !gt_txt.is_empty() {
            output::text(&out.join(format!("gt_{}_to_uav_utm.txt", s.id)), &gt_txt)?;
        }
        let to_site = err.try_inverse().unwrap_or_else(Matrix4::identity);
        truths.insert(name.clone(), json!({"to_site": frames::rows(&to_site), "note": "maps the file's coordinates, converted to the site frame from UTM, into the true site frame", "gps_error_m": [e[0], e[1], e[2]], "heading_error_deg": e[3], "gt_to_uav_utm_max_residual_m": resid}));
        station_json.push(json!({"id": s.id, "position_site": s.position, "heading_deg": s.heading.to_degrees(), "points": cloud.len()}));
        files.push(json!({"name": name, "what": format!("terrestrial laser scan from station {} (intensity), georeferenced from the scanner's GPS and compass", s.id), "frame": "UTM", "crs": format!("EPSG:{UTM_EPSG} (WKT in the LAS header)"), "points": cloud.len()}));
        files.push(json!({"name": format!("gt_{}_to_uav_utm.txt", s.id), "what": "4×4 text matrix mapping this scan's file coordinates onto uav_utm.laz's (p_target = T · p_source)"}));
        tls_counts.push(cloud.len());
        map.add(&cloud);
    }
    let mut combined = uav_density;
    add_density(&mut combined, tls_density);

    pr.stage("map");
    output::laz(&out.join("map.laz"), &map.cloud, None)?;
    let map_points = map.cloud.len();
    drop(map);
    files.push(json!({"name": "map.laz", "what": format!("the true fused site map: UAV and TLS points in the true site frame, thinned to one point per {} m voxel", cfg.map_voxel), "frame": "site", "crs": null, "points": map_points}));

    // --- cameras, movers, detections ---
    pr.stage("cameras");
    let cams = cctv::cameras(&scene, cfg.cameras, cfg.width, cfg.height, noise.click_px, seed).map_err(SynthError::Setting)?;
    let file = CamerasFile { cameras: cams.iter().map(|c| c.record.clone()).collect() };
    output::text(&out.join("cameras.json"), &(file.to_json() + "\n"))?;
    files.push(json!({"name": "cameras.json", "what": "CCTV cameras: intrinsics with distortion, TRUE extrinsics (x_cam = R·X_site + t), and calibration clicks (pixel noise σ = click_px; site points exact on the map's surfaces)", "frame": "site"}));

    pr.stage("movers + truth");
    let workers = movers::workers(&scene, cfg.workers, cfg.seconds, seed);
    let frames_n = (cfg.seconds * cfg.fps).floor() as u64;
    let lines: Vec<_> = (0..frames_n).into_par_iter().map(|k| truth::line(&scene, &workers, k as f64 / cfg.fps)).collect();
    output::jsonl(&out.join("truth.jsonl"), lines.iter())?;
    files.push(json!({"name": "truth.jsonl", "what": "true objects per tick of the site clock (t = k / fps), fused-objects format; method \"truth\"", "frame": "site", "lines": frames_n}));

    pr.stage("detections");
    let (records, cam_stats) = detect::simulate(&scene, &cams, &workers, frames_n, cfg.fps, noise, seed);
    output::jsonl(&out.join("detections.jsonl"), records.iter())?;
    output::jsonl(
        &out.join("detections_truth.jsonl"),
        records.iter().map(|r| json!({"camera": r.camera, "frame": r.frame, "t": r.t, "t_true": (r.t_true * 1e6).round() / 1e6, "ids": r.truth})),
    )?;
    files.push(json!({"name": "detections.jsonl", "what": "simulated detector output per camera frame (DESIGN.md format), sorted by stamped time; t is the camera's clock (true capture time + clock offset)", "lines": records.len()}));
    files.push(json!({"name": "detections_truth.jsonl", "what": "for each line of detections.jsonl: the true capture time t_true and the true object id of each detection (null = false positive)", "lines": records.len()}));

    let sum = |f: fn(&CameraStats) -> u64| cam_stats.iter().map(f).sum::<u64>() as f64;
    let tp = sum(|s| s.person_detections) + sum(|s| s.machine_detections);
    let report = Report {
        uav_points,
        tls_points: tls_counts,
        map_points,
        uav_density,
        tls_density,
        combined_density: combined,
        recall_in_view: sum(|s| s.person_detections) / sum(|s| s.person_in_view).max(1.0),
        recall_detectable: sum(|s| s.person_detections) / sum(|s| s.person_detectable).max(1.0),
        precision: tp / (tp + sum(|s| s.false_positives)).max(1.0),
        cameras: cam_stats,
        timings: Vec::new(),
        total_seconds: 0.0,
    };
    pr.stage("manifest");
    let mut report = report;
    pr.finish_stage();
    report.timings = pr.timings.clone();
    report.total_seconds = pr.total();
    let cams_json: Vec<_> = cams.iter().map(|c| json!({"id": c.record.id, "centre_site": c.camera.centre().coords.as_slice(), "ground_correspondences": c.ground_correspondences})).collect();
    let workers_json: Vec<_> = workers.iter().map(|w| json!({"id": w.id, "behaviour": w.behaviour.name(), "height_m": w.height})).collect();
    let machines_json: Vec<_> = scene.machines.iter().map(|m| json!({"id": m.id, "class": m.class})).collect();
    files.push(json!({"name": "ground_truth.json", "what": "every cloud's to_site transform, the SfM similarity, the site origin"}));
    files.push(json!({"name": "gt_uav_sfm_to_site.txt", "what": "4×4 text matrix mapping uav_sfm.ply into the site frame"}));
    let site = json!({"origin": {"lat": ORIGIN.lat, "lon": ORIGIN.lon, "h": ORIGIN.h}, "frame": "local ENU at the origin (x east, y north, z up along the ellipsoid normal), metres; heights ellipsoidal (WGS84)", "utm": {"epsg": UTM_EPSG, "zone": UTM_ZONE, "wkt": wkt}});
    output::json(&out.join("ground_truth.json"), &json!({"site": site, "clouds": truths, "sfm_from_site": frames::rows(&sfm_from_site)}))?;
    // Timings vary run to run: the manifest leaves them out so the directory is byte-identical.
    let mut stable = report.clone();
    stable.timings.clear();
    stable.total_seconds = 0.0;
    let manifest = json!({
        "generator": {"name": "sitetwin synth", "version": env!("CARGO_PKG_VERSION")},
        "settings": cfg,
        "noise": cfg.noise,
        "site": site,
        "clock": {"fps": cfg.fps, "frames": frames_n, "seconds": cfg.seconds, "truth_times": "t = k / fps, k = 0 … frames − 1",
                  "camera_times": "camera c's frame k is captured at k / fps + phase_c (site clock) and stamped with clock_offset_c added; both per camera in statistics.cameras"},
        "files": files,
        "uav": {"images": images.len(), "flight_height_m": uav::FLIGHT_HEIGHT},
        "tls": {"stations": station_json},
        "cameras": cams_json,
        "workers": workers_json,
        "machines": machines_json,
        "statistics": stable,
    });
    output::json(&out.join("manifest.json"), &manifest)?;
    Ok(report)
}
