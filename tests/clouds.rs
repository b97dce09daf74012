//! Point-cloud upload, metadata, download and the refusals, on SQLite and PostgreSQL, with the real
//! files of ../shared/data. Expected counts and bounds come from the files' own headers, parsed here
//! independently of the readers under test.

mod common;

use std::path::{Path, PathBuf};

use common::{TestApp, json_request, request, upload_request};
use serde_json::{Value, json};
use sitetwin_registration::io::read_file;

async fn new_site(app: &TestApp, name: &str) -> String {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": name}))).await;
    assert_eq!(s, 201);
    site["id"].as_str().unwrap().to_string()
}

async fn upload(app: &TestApp, site: &str, query: &str, bytes: Vec<u8>) -> (u16, Value) {
    let (s, v) = app.json(upload_request(&format!("/api/v1/sites/{site}/clouds{query}"), bytes)).await;
    (s.as_u16(), v)
}

/// What a LAS/LAZ header says: point count and bounds.
fn las_header(bytes: &[u8]) -> (u64, [f64; 3], [f64; 3]) {
    let f64_at = |o: usize| f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    let minor = bytes[25];
    let legacy = u32::from_le_bytes(bytes[107..111].try_into().unwrap()) as u64;
    let count = if minor >= 4 && legacy == 0 { u64::from_le_bytes(bytes[247..255].try_into().unwrap()) } else { legacy };
    let max = [f64_at(179), f64_at(195), f64_at(211)];
    let min = [f64_at(187), f64_at(203), f64_at(219)];
    (count, min, max)
}

/// What a PLY header says: the vertex count.
fn ply_vertex_count(bytes: &[u8]) -> u64 {
    let end = bytes.windows(10).position(|w| w == b"end_header").unwrap();
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let line = header.lines().find(|l| l.starts_with("element vertex")).unwrap();
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

fn real_files() -> Vec<PathBuf> {
    let Some(data) = common::shared_data() else { return vec![] };
    let mut files: Vec<PathBuf> = std::fs::read_dir(data.join("las")).unwrap().map(|e| e.unwrap().path()).collect();
    for pair in std::fs::read_dir(data.join("registration")).unwrap() {
        for f in std::fs::read_dir(pair.unwrap().path()).unwrap() {
            let p = f.unwrap().path();
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            if stem == "source" || stem == "target" {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

async fn wait_for_laz(app: &TestApp, site: &str, cloud: &str) -> Value {
    for _ in 0..600 {
        let (_, c) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{cloud}"))).await;
        match c["processing"]["laz"]["state"].as_str() {
            Some("ready") | Some("failed") => return c,
            _ => tokio::time::sleep(std::time::Duration::from_millis(50)).await,
        }
    }
    panic!("LAZ copy of {cloud} did not finish");
}

fn same_points(a: &Path, b: &Path, tolerance: f64) {
    let (ca, _) = read_file(a).unwrap();
    let (cb, _) = read_file(b).unwrap();
    assert_eq!(ca.len(), cb.len(), "{} vs {}", a.display(), b.display());
    for (i, (p, q)) in ca.points.iter().zip(&cb.points).enumerate() {
        assert!((p - q).norm() <= tolerance, "point {i}: {p} vs {q} ({})", a.display());
    }
}

async fn every_real_file(app: &TestApp) {
    let files = real_files();
    if files.is_empty() {
        return;
    }
    let site = new_site(app, "real data").await;
    for (i, path) in files.iter().enumerate() {
        let bytes = std::fs::read(path).unwrap();
        let ext = path.extension().unwrap().to_string_lossy().to_string();
        let (s, cloud) = upload(app, &site, &format!("?kind=tls&name=file{i}"), bytes.clone()).await;
        assert_eq!(s, 201, "{}: {cloud}", path.display());
        let id = cloud["id"].as_str().unwrap().to_string();
        assert_eq!(cloud["format"], ext.as_str(), "{}", path.display());
        assert_eq!(cloud["sha256"], sitetwin::ids::sha256_hex(&bytes));
        assert_eq!(cloud["bytes"], bytes.len());
        assert_eq!(cloud["kind"], "tls");
        let points = cloud["points"].as_u64().unwrap();
        let min: Vec<f64> = cloud["bounds"]["min"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let max: Vec<f64> = cloud["bounds"]["max"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        if ext == "las" || ext == "laz" {
            let (count, hmin, hmax) = las_header(&bytes);
            assert_eq!(points, count, "{}", path.display());
            for k in 0..3 {
                // Header bounds are written by other tools, rounded to their scale at best.
                assert!((min[k] - hmin[k]).abs() < 0.01 && (max[k] - hmax[k]).abs() < 0.01, "{}: {min:?} {max:?} vs header {hmin:?} {hmax:?}", path.display());
            }
        } else {
            assert_eq!(points, ply_vertex_count(&bytes), "{}", path.display());
        }
        // Bounds agree with an independent pass over the points.
        let (cloud_read, _) = read_file(path).unwrap();
        let b = cloud_read.bounds();
        for k in 0..3 {
            assert!((b.min[k] - min[k]).abs() < 1e-9 && (b.max[k] - max[k]).abs() < 1e-9);
        }

        // The stored file comes back byte for byte, and re-reads to the same points.
        let (s, headers, served) = app.send(request("GET", &format!("/api/v1/sites/{site}/clouds/{id}/data"))).await;
        assert_eq!(s, 200);
        assert_eq!(headers.get("content-length").unwrap().to_str().unwrap(), bytes.len().to_string());
        assert!(served == bytes, "{} served back differently", path.display());

        // The LAZ copy is made in the background and holds the same points.
        let done = wait_for_laz(app, &site, &id).await;
        assert_eq!(done["processing"]["laz"]["state"], "ready", "{done}");
        let (s, _, laz) = app.send(request("GET", &format!("/api/v1/sites/{site}/clouds/{id}/data?format=laz"))).await;
        assert_eq!(s, 200);
        let copy = app.dir.path().join(format!("copy{i}.laz"));
        std::fs::write(&copy, &laz).unwrap();
        // Within half the quantum the copy was written with.
        let scale = (0..3).map(|k| f64::from_le_bytes(laz[131 + 8 * k..139 + 8 * k].try_into().unwrap())).fold(0.0, f64::max);
        let source_scale = if ext == "las" || ext == "laz" {
            (0..3).map(|k| f64::from_le_bytes(bytes[131 + 8 * k..139 + 8 * k].try_into().unwrap())).fold(0.0, f64::max)
        } else {
            0.001
        };
        assert!(scale > 0.0 && scale <= source_scale.max(0.001) + 1e-12, "LAZ copy scale {scale} for {}", path.display());
        same_points(path, &copy, scale * 0.87 + 1e-9);
    }
    let (_, list) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds"))).await;
    assert_eq!(list.as_array().unwrap().len(), files.len());
    assert!(app.tmp_files().is_empty());
}
on_both_backends!(upload_every_real_file, every_real_file);

/// A valid small LAS file to break in various ways.
fn sample_las() -> Vec<u8> {
    let data = common::shared_data().expect("shared data");
    std::fs::read(data.join("las/simple.las")).unwrap()
}

async fn refusals(app: &TestApp) {
    let site = new_site(app, "refusals").await;
    let las = sample_las();
    let (s, ok) = upload(app, &site, "?name=keep", las.clone()).await;
    assert_eq!(s, 201, "{ok}");
    let dirs_before = app.cloud_dirs();

    let (count, _, _) = las_header(&las);
    let mut lying = las.clone();
    lying[107..111].copy_from_slice(&((count * 2) as u32).to_le_bytes());
    let mut zero_scale = las.clone();
    zero_scale[131..139].copy_from_slice(&0f64.to_le_bytes());
    let nan_ply = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\nnan 1 2\n".to_vec();
    let empty_ply = b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    let inf_xyz = b"1 2 3\n4 5 inf\n".to_vec();
    let cases: Vec<(&str, &str, Vec<u8>, u16)> = vec![
        ("truncated LAS", "", las[..las.len() / 2].to_vec(), 422),
        ("header count lies", "", lying, 422),
        ("zero scale", "", zero_scale, 422),
        ("NaN in PLY", "", nan_ply, 422),
        ("inf in XYZ", "", inf_xyz, 422),
        ("no points", "", empty_ply, 422),
        ("unknown bytes", "", (0..200_000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect(), 415),
        ("empty body", "", vec![], 422),
        ("bad kind", "?kind=satellite", las.clone(), 400),
        ("bad crs", "?crs=UTM52", las.clone(), 400),
        ("unknown parameter", "?colour=red", las.clone(), 400),
        ("duplicate name", "?name=keep", las.clone(), 409),
        ("empty name", "?name=%20", las.clone(), 422),
    ];
    for (what, query, body, want) in cases {
        let (s, p) = upload(app, &site, query, body).await;
        assert_eq!(s, want, "{what}: {p}");
        assert!(app.tmp_files().is_empty(), "{what} left a temporary file");
        assert_eq!(app.cloud_dirs(), dirs_before, "{what} left a cloud directory");
    }
    let (s, p) = upload(app, "site_doesnotexist", "", las.clone()).await;
    assert_eq!(s, 404, "{p}");
    let (_, list) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds"))).await;
    assert_eq!(list.as_array().unwrap().len(), 1, "only the good upload is recorded");

    // Download and metadata refusals.
    let id = ok["id"].as_str().unwrap();
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{id}/data?format=e57"))).await;
    assert_eq!(s, 400);
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/cld_nope"))).await;
    assert_eq!(s, 404);
    let other = new_site(app, "other").await;
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{other}/clouds/{id}"))).await;
    assert_eq!(s, 404, "a cloud is only found under its own site");

    // Deleting removes the record and the files.
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{site}/clouds/{id}"))).await;
    assert_eq!(s, 204);
    wait_until(|| app.cloud_dirs().is_empty()).await;
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{id}/data"))).await;
    assert_eq!(s, 404);
}
on_both_backends!(upload_refusals, refusals);

async fn wait_until(mut done: impl FnMut() -> bool) {
    for _ in 0..200 {
        if done() {
            return;
        }
        tokio::time::sleep(std::time::Duration::from_millis(25)).await;
    }
    panic!("condition not reached");
}

async fn size_limit(backend: common::Backend) {
    let Some(app) = TestApp::start_with(backend, |c| {
        c.no_auth = true;
        c.max_upload_bytes = 10_000;
    })
    .await
    else {
        return;
    };
    let site = new_site(&app, "limited").await;
    let big = sample_las();
    assert!(big.len() > 10_000);
    // Streamed without a Content-Length: refused once the limit is passed.
    let (s, p) = upload(&app, &site, "", big.clone()).await;
    assert_eq!(s, 413, "{p}");
    // With a Content-Length: refused before reading.
    let req = axum::http::Request::post(format!("/api/v1/sites/{site}/clouds"))
        .header("content-length", big.len().to_string())
        .body(axum::body::Body::from(big))
        .unwrap();
    let (s, _) = app.json(req).await;
    assert_eq!(s, 413);
    assert!(app.tmp_files().is_empty() && app.cloud_dirs().is_empty());
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn size_limit_sqlite() {
    size_limit(common::Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn size_limit_postgres() {
    size_limit(common::Backend::Postgres).await;
}

async fn crs_parameter(app: &TestApp) {
    let site = new_site(app, "crs").await;
    let Some(data) = common::shared_data() else { return };
    // autzen carries its CRS in the file; a parameter overrides it and the file's is kept beside.
    let bytes = std::fs::read(data.join("las/autzen_trim.las")).unwrap();
    let (s, from_file) = upload(app, &site, "?name=a", bytes.clone()).await;
    assert_eq!(s, 201);
    assert_eq!(from_file["crs_source"], "file", "{from_file}");
    assert!(from_file["crs"].is_string());
    // autzen's CRS (NAD83 / Oregon Lambert, feet) is one we cannot convert: the site keeps no origin
    // rather than a guessed one.
    let (_, got) = app.json(request("GET", &format!("/api/v1/sites/{site}"))).await;
    assert!(got["origin"].is_null(), "{got}");
    let (s, overridden) = upload(app, &site, "?name=b&crs=EPSG:32610", bytes).await;
    assert_eq!(s, 201);
    assert_eq!(overridden["crs"], "EPSG:32610");
    assert_eq!(overridden["crs_source"], "parameter");
    assert_eq!(overridden["file_crs"], from_file["crs"]);
    // A PLY has no CRS of its own.
    let ply = std::fs::read(data.join("registration/bunny/source.ply")).unwrap();
    let (s, plain) = upload(app, &site, "?name=c", ply).await;
    assert_eq!(s, 201);
    assert!(plain["crs"].is_null());

    // The SERC drone lidar is in UTM 18N on WGS84: a site without an origin takes it from the cloud.
    let serc = new_site(app, "serc").await;
    let laz = std::fs::read(data.join("registration/serc_als_to_uls/target.laz")).unwrap();
    let (s, cloud) = upload(app, &serc, "?kind=uav", laz).await;
    assert_eq!(s, 201, "{cloud}");
    let (_, site_now) = app.json(request("GET", &format!("/api/v1/sites/{serc}"))).await;
    let o = &site_now["origin"];
    let (lat, lon) = (o["lat"].as_f64().expect("origin set"), o["lon"].as_f64().unwrap());
    // The Smithsonian Environmental Research Center, Maryland.
    assert!((38.8..39.0).contains(&lat) && (-76.6..-76.5).contains(&lon), "{o}");
    // A site that already has an origin keeps it.
    let fixed = app.json(json_request("POST", "/api/v1/sites", json!({"name": "fixed", "origin": {"lat": 1.0, "lon": 2.0, "h": 3.0}}))).await.1;
    let fixed_id = fixed["id"].as_str().unwrap();
    let laz = std::fs::read(data.join("registration/serc_als_to_uls/target.laz")).unwrap();
    assert_eq!(upload(app, fixed_id, "", laz).await.0, 201);
    let (_, f) = app.json(request("GET", &format!("/api/v1/sites/{fixed_id}"))).await;
    assert_eq!(f["origin"], json!({"lat": 1.0, "lon": 2.0, "h": 3.0}));
}
on_both_backends!(upload_crs, crs_parameter);
