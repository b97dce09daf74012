//! The browser viewer (`web/`) in headless Debian chromium, driven by `tests/web/viewer.spec.mjs`
//! (plain node + playwright-core) against a live server seeded here with a real site: the
//! synthetic construction site's georeferenced UAV cloud uploaded and built into a map, its cameras
//! posted with their true extrinsics, and their detections replayed in real time by the demo's own
//! replay (so history is stored before the browser starts and live steps keep flowing while it
//! runs). A second server over the same state has tokens on, for the page's token dialog.
//!
//! What is checked is listed in the script's header; this side asserts on its exit status and its
//! JSON report, and cross-checks the upload against the API. Skipped with a `NOTICE:` when node,
//! chromium or `tests/web/node_modules` is missing (`.ci/run` installs them).

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::{Backend, TestApp, json_request, request, upload_request, wait_for};
use serde_json::{Value, json};
use sitetwin::synth::{Scale, SynthConfig, generate};

/// Longest the browser script may take (it normally takes well under a minute).
const SCRIPT_PATIENCE: Duration = Duration::from_secs(180);
/// Stored history the page can replay before the browser starts.
const HISTORY_BEFORE_BROWSER: Duration = Duration::from_secs(6);
/// Points of the cloud uploaded through the page.
const UPLOAD_POINTS: usize = 500;

/// A smaller synthetic site than `Scale::Small`: the map and the history checks need a real site,
/// not a large one, and the whole test should stay well under two minutes.
fn scenario() -> &'static PathBuf {
    static S: OnceLock<PathBuf> = OnceLock::new();
    S.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("web-viewer-site");
        let mut cfg = SynthConfig::for_scale(Scale::Small);
        cfg.uav_points = 120_000;
        cfg.tls_stations = 1;
        cfg.tls_points = 20_000;
        cfg.cameras = 3;
        cfg.workers = 6;
        cfg.seconds = 20.0;
        generate(&cfg, &dir, true).expect("generate the synthetic site");
        dir
    })
}

/// A program on PATH.
fn on_path(name: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?).map(|d| d.join(name)).find(|p| p.is_file())
}

/// node, chromium and playwright-core, or why the test cannot run.
fn browser_tools() -> Result<(PathBuf, PathBuf), String> {
    let node = on_path("node").ok_or("node is not on PATH")?;
    let chromium = std::env::var_os("SITETWIN_CHROMIUM").map(PathBuf::from).or_else(|| on_path("chromium")).ok_or("chromium is not installed")?;
    let modules = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/web/node_modules/playwright-core");
    if !modules.is_dir() {
        return Err(format!("{} is missing (npm ci --prefix tests/web)", modules.display()));
    }
    Ok((node, chromium))
}

/// Serves `state` on a loopback port; returns its URL.
async fn serve(state: sitetwin::api::AppState) -> String {
    format!("http://{}", common::ws::serve_state(state).await)
}

/// The site through the API: origin, the UAV cloud, a map built from it, the cameras as posed.
async fn seed_site(app: &TestApp, dir: &Path) -> sitetwin::cli::demo::DemoSite {
    let o = sitetwin::synth::frames::ORIGIN;
    let (s, site) =
        app.json(json_request("POST", "/api/v1/sites", json!({"name": "Browser site", "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let (s, c) = app
        .json(upload_request(&format!("/api/v1/sites/{site}/clouds?kind=uav&name=uav_utm"), std::fs::read(dir.join("uav_utm.laz")).unwrap()))
        .await;
    assert_eq!(s, 201, "{c}");
    let (s, build) = app.json(request("POST", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 202, "{build}");
    let build_id = build["id"].as_str().unwrap().to_string();
    let built = wait_for("map build", Duration::from_secs(120), async || {
        let (_, b) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/builds/{build_id}"))).await;
        (b["state"] == "succeeded" || b["state"] == "failed").then_some(b)
    })
    .await;
    assert_eq!(built["state"], "succeeded", "{built}");
    let mut cameras = Vec::new();
    for entry in serde_json::from_str::<Value>(&std::fs::read_to_string(dir.join("cameras.json")).unwrap()).unwrap()["cameras"].as_array().unwrap() {
        let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry.clone())).await;
        assert_eq!(s, 201, "{cam}");
        cameras.push((entry["id"].as_str().unwrap().to_string(), cam["id"].as_str().unwrap().to_string()));
    }
    sitetwin::cli::demo::DemoSite { site_id: site, cameras, scenario: dir.to_path_buf() }
}

/// A small ASCII PLY: a 2 m square of points on the ground, for the page to upload.
fn write_upload_ply(path: &Path) {
    let side = (UPLOAD_POINTS as f64).sqrt().ceil() as usize;
    let mut text =
        format!("ply\nformat ascii 1.0\nelement vertex {UPLOAD_POINTS}\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    for k in 0..UPLOAD_POINTS {
        let (i, j) = (k % side, k / side);
        text.push_str(&format!("{:.3} {:.3} 0.000\n", 2.0 * i as f64 / side as f64, 2.0 * j as f64 / side as f64));
    }
    std::fs::write(path, text).unwrap();
}

/// Runs `node script args` with its output in files (a pipe left unread could stall it); kills it
/// after [`SCRIPT_PATIENCE`]. Returns (stdout, stderr, exit status).
async fn run_script(node: &Path, script: &Path, args: &Value, work: &Path) -> (String, String, std::process::ExitStatus) {
    let (out_path, err_path) = (work.join("viewer-spec.out"), work.join("viewer-spec.err"));
    let mut child = std::process::Command::new(node)
        .arg(script)
        .arg(args.to_string())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("start {}: {e}", node.display()));
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > SCRIPT_PATIENCE {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{} did not finish in {SCRIPT_PATIENCE:?}; its log:\n{}",
                script.display(),
                std::fs::read_to_string(&err_path).unwrap_or_default()
            );
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    (std::fs::read_to_string(&out_path).unwrap(), std::fs::read_to_string(&err_path).unwrap(), status)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn viewer_page_in_headless_chromium() {
    let (node, chromium) = match browser_tools() {
        Ok(tools) => tools,
        Err(why) => {
            eprintln!("NOTICE: {why}; skipping the browser tests of the viewer");
            return;
        }
    };
    let started = Instant::now();
    let dir = scenario();
    let app = TestApp::start(Backend::Sqlite).await.expect("SQLite state");
    let site = seed_site(&app, dir).await;
    let site_id = site.site_id.clone();
    eprintln!("seeded site {site_id} in {:.1} s", started.elapsed().as_secs_f64());

    let history_from = sitetwin::timestamps::now_micros() as f64 / 1e6 - 10.0;
    let replay = tokio::spawn(sitetwin::cli::demo::replay::replay_forever(app.state.clone(), site));
    let url = serve(app.state.clone()).await;
    // The same data behind a server that wants tokens.
    let mut authed = app.state.clone();
    let mut config = (*authed.config).clone();
    config.no_auth = false;
    authed.config = std::sync::Arc::new(config);
    let auth_url = serve(authed).await;
    let (_, viewer_token) =
        sitetwin::storage::tokens::create(&app.state.db, sitetwin::storage::tokens::Role::Viewer, Some("browser test")).await.unwrap();

    tokio::time::sleep(HISTORY_BEFORE_BROWSER).await;
    wait_for("live objects stored", Duration::from_secs(30), async || {
        let now = sitetwin::timestamps::now_micros() as f64 / 1e6;
        let (_, list) = app.json(request("GET", &format!("/api/v1/sites/{site_id}/objects?from={history_from}&to={now}"))).await;
        (list["objects"].as_array()?.len() >= 2).then_some(())
    })
    .await;

    let upload = app.dir.path().join("page-upload.ply");
    write_upload_ply(&upload);
    let screenshots = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("web-screenshots");
    let args = json!({
        "url": url, "site": site_id, "historyFrom": history_from,
        "uploadFile": upload, "uploadPoints": UPLOAD_POINTS,
        "authUrl": auth_url, "token": viewer_token,
        "screenshots": screenshots, "chromium": chromium,
    });
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/web/viewer.spec.mjs");
    let browser_started = Instant::now();
    let (stdout, stderr, status) = run_script(&node, &script, &args, app.dir.path()).await;
    replay.abort();
    eprintln!("{stderr}");
    let report: Value = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("the browser script printed no JSON report (exit {:?}); stdout: {stdout}", status.code()));
    for shot in report["screenshots"].as_array().into_iter().flatten() {
        eprintln!("screenshot: {}", shot.as_str().unwrap_or_default());
    }
    eprintln!("figures: {}", report["figures"]);
    eprintln!("browser checks took {:.1} s; the whole test {:.1} s", browser_started.elapsed().as_secs_f64(), started.elapsed().as_secs_f64());

    let checks = report["checks"].as_array().expect("checks");
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| c["ok"] != true)
        .map(|c| format!("{}: {}", c["name"].as_str().unwrap_or("?"), c["detail"].as_str().unwrap_or("")))
        .collect();
    assert!(failed.is_empty(), "{} of {} browser checks failed:\n  {}", failed.len(), checks.len(), failed.join("\n  "));
    // Every check ran: a script that skipped one would otherwise pass silently.
    for name in [
        "page loads and window.sitetwin.ready resolves",
        "the canvas is not blank",
        "live markers match the live API within a step",
        "the history slider moves a marker to its stored position",
        "the exports hold the loaded history as the API serves it",
        "the measure tool gives the distance between two picked map points",
        "clicking a camera shows its field of view on the map",
        "an upload through the page creates a cloud",
        "a registration started from the page is followed to its end",
        "the calibration helper runs on the server and shows its reprojection errors",
        "no console errors on the page",
        "auth: the page asks for a token and loads the site with it",
        "auth: the live websocket passes access_token",
        "auth: a reload in the same session does not ask again",
    ] {
        assert!(checks.iter().any(|c| c["name"] == name), "the browser script did not run `{name}`");
    }
    assert!(status.success(), "the browser script exited with {:?} although every check passed", status.code());

    // The page's upload, as the API has it.
    let cloud = report["figures"]["upload"]["cloud"].as_str().expect("the uploaded cloud's id");
    let (s, c) = app.json(request("GET", &format!("/api/v1/sites/{site_id}/clouds/{cloud}"))).await;
    assert_eq!(s, 200, "{c}");
    assert_eq!(c["points"], UPLOAD_POINTS, "{c}");
    app.finish().await;
}

/// The page's pure modules (viewer maths, picking, the history playback rule) against closed-form
/// cases, with node's own test runner (`node --test`, no packages): they need no browser.
#[test]
fn viewer_modules_pass_their_node_tests() {
    let Some(node) = on_path("node") else {
        eprintln!("NOTICE: node is not on PATH; skipping the viewer's node tests");
        return;
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/web");
    let files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/web")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.to_string_lossy().ends_with(".test.mjs"))
        .collect();
    assert!(files.len() >= 3, "the viewer's node tests are missing from {}", dir.display());
    let out = std::process::Command::new(node).arg("--test").args(&files).output().expect("run node --test");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "node --test failed:\n{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("# fail 0"), "{text}");
}
