//! Shared test harness: a server state on a fresh SQLite file or a fresh PostgreSQL database, requests
//! sent straight into the router (no network), and the location of the shared real data.
#![allow(dead_code)]

pub mod rtsp;
pub mod vision;
pub mod ws;

use std::path::{Path, PathBuf};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use sitetwin::api::{self, AppState};
use sitetwin::config::ServerConfig;
use tower::ServiceExt;

/// Which database a test runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

/// The machine's shared PostgreSQL (trust auth); override with SITETWIN_TEST_POSTGRES.
pub fn postgres_admin_url() -> String {
    std::env::var("SITETWIN_TEST_POSTGRES").unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".into())
}

/// Creates a private database on the shared PostgreSQL so tests can run in parallel; `None` (with a
/// printed notice) when no PostgreSQL is reachable.
pub async fn fresh_postgres_database() -> Option<String> {
    use sqlx::Connection;
    sqlx::any::install_default_drivers();
    let admin = postgres_admin_url();
    let mut conn = match sqlx::AnyConnection::connect(&admin).await {
        Ok(c) => c,
        Err(e) => {
            eprintln!("NOTICE: PostgreSQL not reachable at {admin} ({e}); skipping the PostgreSQL run of this test");
            return None;
        }
    };
    let name = format!("sitetwin_test_{}", sitetwin::ids::new_id("db").trim_start_matches("db_"));
    sqlx::raw_sql(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await.expect("create test database");
    let _ = conn.close().await;
    let base = admin.rsplit_once('/').map(|(b, _)| b.to_string()).unwrap_or(admin);
    Some(format!("{base}/{name}"))
}

/// A server state for one test, with its own data directory (removed on drop).
pub struct TestApp {
    pub state: AppState,
    pub dir: tempdir::TempDir,
    postgres_db: Option<String>,
}

pub mod tempdir {
    use std::path::{Path, PathBuf};

    /// A temporary directory removed on drop.
    pub struct TempDir(PathBuf);
    impl TempDir {
        pub fn new(tag: &str) -> TempDir {
            let p = std::env::temp_dir().join(format!("sitetwin-test-{tag}-{}", sitetwin::ids::new_id("d")));
            std::fs::create_dir_all(&p).expect("temp dir");
            TempDir(p)
        }
        pub fn path(&self) -> &Path {
            &self.0
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl TestApp {
    /// A state with authentication off; `None` when the backend is unavailable.
    pub async fn start(backend: Backend) -> Option<TestApp> {
        Self::start_with(backend, |c| c.no_auth = true).await
    }

    /// A state configured by `configure`.
    pub async fn start_with(backend: Backend, configure: impl FnOnce(&mut ServerConfig)) -> Option<TestApp> {
        let dir = tempdir::TempDir::new("app");
        let mut config = ServerConfig::new(dir.path().join("data"));
        // Background conversions run in a child `sitetwin convert`, as in the real server.
        config.worker_exe = Some(PathBuf::from(env!("CARGO_BIN_EXE_sitetwin")));
        let mut postgres_db = None;
        if backend == Backend::Postgres {
            let url = fresh_postgres_database().await?;
            postgres_db = url.rsplit_once('/').map(|(_, n)| n.to_string());
            config.database_url = Some(url);
        }
        configure(&mut config);
        let state = sitetwin::app::build_state(config).await.expect("state");
        Some(TestApp { state, dir, postgres_db })
    }

    /// Closes the pool and drops the test's private PostgreSQL database.
    pub async fn finish(self) {
        use sqlx::Connection;
        self.state.db.close().await;
        if let Some(name) = &self.postgres_db {
            if let Ok(mut conn) = sqlx::AnyConnection::connect(&postgres_admin_url()).await {
                let _ = sqlx::raw_sql(sqlx::AssertSqlSafe(format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))).execute(&mut conn).await;
                let _ = conn.close().await;
            }
        }
    }

    /// Creates a site named `name` (no origin); returns its id.
    pub async fn new_site(&self, name: &str) -> String {
        let (s, site) = self.json(json_request("POST", "/api/v1/sites", serde_json::json!({"name": name}))).await;
        assert_eq!(s, 201, "{site}");
        site["id"].as_str().unwrap().to_string()
    }

    /// Uploads the file at `path` to `site` with the query string `query` (`?kind=…`); returns the
    /// cloud id.
    pub async fn upload(&self, site: &str, query: &str, path: &Path) -> String {
        let (s, v) = self.json(upload_request(&format!("/api/v1/sites/{site}/clouds{query}"), std::fs::read(path).unwrap())).await;
        assert_eq!(s, 201, "{v}");
        v["id"].as_str().unwrap().to_string()
    }

    /// Sends a request into the router.
    pub async fn send(&self, req: Request<Body>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
        let response = api::app(self.state.clone()).oneshot(req).await.expect("infallible");
        let status = response.status();
        let headers = response.headers().clone();
        let body = response.into_body().collect().await.expect("body").to_bytes().to_vec();
        (status, headers, body)
    }

    /// Sends a request and parses the JSON answer.
    pub async fn json(&self, req: Request<Body>) -> (StatusCode, serde_json::Value) {
        let (status, headers, body) = self.send(req).await;
        let value = if body.is_empty() {
            serde_json::Value::Null
        } else {
            serde_json::from_slice(&body)
                .unwrap_or_else(|e| panic!("not JSON ({e}), content-type {:?}: {}", headers.get("content-type"), String::from_utf8_lossy(&body)))
        };
        if status.is_client_error() || status.is_server_error() {
            assert_eq!(
                headers.get("content-type").and_then(|v| v.to_str().ok()),
                Some("application/problem+json"),
                "errors must be problem documents"
            );
            assert!(value["detail"].as_str().is_some_and(|d| !d.is_empty()), "a problem needs a detail: {value}");
        }
        (status, value)
    }

    /// Files under the data directory's tmp/ (should be empty between requests).
    pub fn tmp_files(&self) -> Vec<PathBuf> {
        list(&self.state.files.tmp_dir())
    }

    /// Cloud directories present on disk.
    pub fn cloud_dirs(&self) -> Vec<PathBuf> {
        list(&self.state.files.root().join("clouds"))
    }
}

fn list(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect()).unwrap_or_default();
    v.sort();
    v
}

/// A JSON request.
pub fn json_request(method: &str, uri: &str, body: serde_json::Value) -> Request<Body> {
    Request::builder().method(method).uri(uri).header("content-type", "application/json").body(Body::from(body.to_string())).expect("request")
}

/// A body-less request.
pub fn request(method: &str, uri: &str) -> Request<Body> {
    Request::builder().method(method).uri(uri).body(Body::empty()).expect("request")
}

/// A raw upload, sent in 64 KiB pieces as a client streaming a file would.
pub fn upload_request(uri: &str, bytes: Vec<u8>) -> Request<Body> {
    let chunks: Vec<Result<bytes::Bytes, std::io::Error>> = bytes.chunks(64 << 10).map(|c| Ok(bytes::Bytes::copy_from_slice(c))).collect();
    Request::builder()
        .method("POST")
        .uri(uri)
        .header("content-type", "application/x-www-form-urlencoded") // what curl --data-binary sends
        .body(Body::from_stream(futures_stream(chunks)))
        .expect("request")
}

fn futures_stream(items: Vec<Result<bytes::Bytes, std::io::Error>>) -> impl futures_core::Stream<Item = Result<bytes::Bytes, std::io::Error>> + Send {
    struct Iter(std::vec::IntoIter<Result<bytes::Bytes, std::io::Error>>);
    impl futures_core::Stream for Iter {
        type Item = Result<bytes::Bytes, std::io::Error>;
        fn poll_next(mut self: std::pin::Pin<&mut Self>, _: &mut std::task::Context<'_>) -> std::task::Poll<Option<Self::Item>> {
            std::task::Poll::Ready(self.0.next())
        }
    }
    Iter(items.into_iter())
}

/// The shared real data (`../shared/data` beside the repository, or $SITETWIN_SHARED_DATA).
pub fn shared_data() -> Option<PathBuf> {
    let p =
        std::env::var_os("SITETWIN_SHARED_DATA").map(PathBuf::from).unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("NOTICE: shared data not found at {}; skipping", p.display());
        None
    }
}

/// The small synthetic site (seed 1, its default noise), generated once per test binary into
/// `CARGO_TARGET_TMPDIR/{name}`; each binary passes its own name, so binaries run in parallel.
pub fn small_synthetic_site(name: &str) -> &'static PathBuf {
    static SITE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SITE.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
        sitetwin::synth::generate(&sitetwin::synth::SynthConfig::for_scale(sitetwin::synth::Scale::Small), &dir, true).expect("generate");
        dir
    })
}

/// The synthetic sites' origin, as `POST /api/v1/sites` takes it.
pub fn synthetic_origin() -> serde_json::Value {
    let o = sitetwin::synth::frames::ORIGIN;
    serde_json::json!({"lat": o.lat, "lon": o.lon, "h": o.h})
}

/// A site named `name` at `origin` (`{"lat","lon","h"}`) whose map is the UAV cloud `uav` (placed
/// by its CRS), once its first map version is built; returns its id.
pub async fn site_with_uav_map(app: &TestApp, name: &str, origin: serde_json::Value, uav: &Path) -> String {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", serde_json::json!({"name": name, "origin": origin}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let (s, c) = app.json(upload_request(&format!("/api/v1/sites/{site}/clouds?kind=uav&name=uav"), std::fs::read(uav).unwrap())).await;
    assert_eq!(s, 201, "{c}");
    let (s, b) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/map"), serde_json::json!({}))).await;
    assert_eq!(s, 202, "{b}");
    wait_for("map version", std::time::Duration::from_secs(300), async || {
        let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
        v.as_array().is_some_and(|a| !a.is_empty()).then_some(())
    })
    .await;
    site
}

/// Posts a detections file (DESIGN.md lines) in time order, each instant's frames (within 20 ms) one
/// batch per camera, `t` shifted by `epoch`; `cameras` maps a camera's name to its server id.
/// Returns how many frames went and the newest time sent.
pub async fn post_detections(app: &TestApp, detections: &Path, cameras: &std::collections::BTreeMap<String, String>, epoch: f64) -> (usize, f64) {
    let text = std::fs::read_to_string(detections).unwrap();
    let mut frames: Vec<serde_json::Value> = text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap()).collect();
    frames.sort_by(|a, b| a["t"].as_f64().unwrap().total_cmp(&b["t"].as_f64().unwrap()));
    let mut k = 0;
    while k < frames.len() {
        let t = frames[k]["t"].as_f64().unwrap();
        let mut batches: std::collections::BTreeMap<String, Vec<String>> = std::collections::BTreeMap::new();
        while k < frames.len() && frames[k]["t"].as_f64().unwrap() - t < 0.02 {
            let mut f = frames[k].clone();
            f["t"] = serde_json::json!(f["t"].as_f64().unwrap() + epoch);
            batches.entry(f["camera"].as_str().unwrap().to_string()).or_default().push(f.to_string());
            k += 1;
        }
        for (name, lines) in batches {
            let req = Request::post(format!("/api/v1/cameras/{}/detections", cameras[&name])).body(Body::from(lines.join("\n"))).unwrap();
            let (s, ack) = app.json(req).await;
            assert_eq!(s, 200, "{ack}");
        }
    }
    (frames.len(), frames.last().map_or(epoch, |f| f["t"].as_f64().unwrap() + epoch))
}

/// Polls `probe` every 200 ms until it gives a value; fails the test naming `what` after `patience`.
pub async fn wait_for<T>(what: &str, patience: std::time::Duration, mut probe: impl AsyncFnMut() -> Option<T>) -> T {
    let started = std::time::Instant::now();
    loop {
        if let Some(v) = probe().await {
            return v;
        }
        assert!(started.elapsed() < patience, "{what}: not done after {patience:?}");
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
}

/// Runs an async test body once on SQLite and once on PostgreSQL.
#[macro_export]
macro_rules! on_both_backends {
    ($name:ident, $body:ident) => {
        mod $name {
            use super::*;
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                if let Some(app) = common::TestApp::start(common::Backend::Sqlite).await {
                    $body(&app).await;
                    app.finish().await;
                }
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                if let Some(app) = common::TestApp::start(common::Backend::Postgres).await {
                    $body(&app).await;
                    app.finish().await;
                }
            }
        }
    };
}
