//! A private PostgreSQL killed (`pg_ctl stop -m immediate`, its processes gone as after a crash) and
//! restarted under load: under the object store, whose writes must wait and retry, never fail or
//! drop, every flushed step there afterwards exactly once; and under camera ingest, where every
//! acknowledged frame must be in the ingest log afterwards and ingest must go on.
//!
//! The instance is started by the test on a free port in a temporary directory (never the shared
//! server); the test is skipped with a notice when `initdb`/`pg_ctl` are not installed.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use axum::body::Body;
use axum::http::Request;
use common::{Backend, TestApp, json_request};
use serde_json::json;

use sitetwin::objects::{ObjectStore, StoreConfig};
use sitetwin::storage::Db;
use sitetwin::twin::{FusedPosition, FusedStep, SourceRef};

/// A PostgreSQL of our own, stopped and removed on drop.
struct PrivatePostgres {
    dir: PathBuf,
    port: u16,
    as_user: Option<&'static str>,
}

fn find(tool: &str) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("PATH").map(|p| std::env::split_paths(&p).collect()).unwrap_or_default();
    if let Ok(entries) = std::fs::read_dir("/usr/lib/postgresql") {
        dirs.extend(entries.filter_map(|e| e.ok()).map(|e| e.path().join("bin")));
    }
    dirs.into_iter().map(|d| d.join(tool)).find(|p| p.is_file())
}

impl PrivatePostgres {
    fn run(&self, tool: &str, args: &[&str]) -> bool {
        let Some(exe) = find(tool) else { return false };
        let mut cmd = match self.as_user {
            // PostgreSQL refuses to run as root; drop to its own user as a packaged server does.
            Some(user) => {
                let mut c = Command::new("runuser");
                c.args(["-u", user, "--"]).arg(exe);
                c
            }
            None => Command::new(exe),
        };
        cmd.args(args).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status().is_ok_and(|s| s.success())
    }

    fn start() -> Option<PrivatePostgres> {
        if find("initdb").is_none() || find("pg_ctl").is_none() {
            eprintln!("NOTICE: initdb/pg_ctl not found; skipping the PostgreSQL restart test");
            return None;
        }
        // SAFETY: geteuid has no preconditions.
        let root = unsafe { libc::geteuid() } == 0;
        let dir = std::env::temp_dir().join(format!("sitetwin-pg-{}", sitetwin::ids::new_id("d")));
        std::fs::create_dir_all(&dir).ok()?;
        let port = std::net::TcpListener::bind("127.0.0.1:0").ok()?.local_addr().ok()?.port();
        let pg = PrivatePostgres { dir, port, as_user: root.then_some("postgres") };
        if root && !Command::new("chown").arg("postgres").arg(&pg.dir).status().is_ok_and(|s| s.success()) {
            eprintln!("NOTICE: cannot hand a directory to the postgres user; skipping");
            return None;
        }
        let data = pg.data();
        if !pg.run("initdb", &["-D", &data, "-A", "trust", "-U", "postgres", "--no-sync"]) {
            eprintln!("NOTICE: initdb failed; skipping the PostgreSQL restart test");
            return None;
        }
        if !pg.up() {
            eprintln!("NOTICE: the private PostgreSQL did not start; skipping");
            return None;
        }
        Some(pg)
    }

    fn data(&self) -> String {
        self.dir.join("data").display().to_string()
    }

    fn up(&self) -> bool {
        let opts = format!("-p {} -k {} -c listen_addresses=127.0.0.1", self.port, self.dir.display());
        self.run("pg_ctl", &["-D", &self.data(), "-o", &opts, "-l", &self.dir.join("log").display().to_string(), "-w", "start"])
    }

    /// Stops without a clean shutdown: what a crash or `kill -9` of the server leaves behind.
    fn crash(&self) -> bool {
        self.run("pg_ctl", &["-D", &self.data(), "-m", "immediate", "-w", "stop"])
    }

    async fn create_database(&self, name: &str) {
        use sqlx::Connection;
        sqlx::any::install_default_drivers();
        let mut admin = sqlx::AnyConnection::connect(&self.url("postgres")).await.expect("connect to the private PostgreSQL");
        sqlx::raw_sql(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut admin).await.unwrap();
        let _ = admin.close().await;
    }

    fn url(&self, db: &str) -> String {
        format!("postgres://postgres@127.0.0.1:{}/{db}", self.port)
    }
}

impl Drop for PrivatePostgres {
    fn drop(&mut self) {
        let _ = self.run("pg_ctl", &["-D", &self.data(), "-m", "immediate", "stop"]);
        let _ = std::fs::remove_dir_all(Path::new(&self.dir));
    }
}

/// Once `after` items are acknowledged, kills the database, checks that at most `slack` more are
/// acknowledged while it is down, and brings it back; returns the count while it was down.
async fn outage(pg: &Arc<PrivatePostgres>, acknowledged: &AtomicUsize, after: usize, slack: usize) -> usize {
    while acknowledged.load(Ordering::SeqCst) < after {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let crashed = tokio::task::spawn_blocking({
        let pg = pg.clone();
        move || pg.crash()
    });
    assert!(crashed.await.unwrap(), "kill the private PostgreSQL");
    let during = acknowledged.load(Ordering::SeqCst);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let stalled = acknowledged.load(Ordering::SeqCst);
    assert!(stalled <= during + slack, "nothing is acknowledged while the database is down ({during} → {stalled})");
    let restarted = tokio::task::spawn_blocking({
        let pg = pg.clone();
        move || pg.up()
    });
    assert!(restarted.await.unwrap(), "restart the private PostgreSQL");
    stalled
}

fn step(site: &str, i: usize) -> Arc<FusedStep> {
    let objects = (0..5)
        .map(|k| FusedPosition {
            id: format!("obj_fault{k}"),
            class: "person".into(),
            position: [i as f64 * 0.1, k as f64, 0.0],
            wgs84: [47.0, 8.0, 400.0],
            covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]],
            velocity: [1.0, 0.0, 0.0],
            method: "raymarch".into(),
            predicted: false,
            degraded: false,
            sources: vec![SourceRef { camera_id: "cam_x".into(), camera: "cam0".into(), track: k }],
        })
        .collect();
    Arc::new(FusedStep { site_id: site.into(), t: 1_700_000_000.0 + i as f64 * 0.1, map_version: None, objects })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_postgres_loses_no_acknowledged_step() {
    let Some(pg) = PrivatePostgres::start().map(Arc::new) else { return };
    pg.create_database("faults").await;
    let db = Db::connect(&pg.url("faults")).await.unwrap();
    let site = sitetwin::storage::sites::insert(&db, "faults", None).await.unwrap();
    let mut config = StoreConfig::default().with_queue_steps(16).with_batching(50, Duration::from_millis(20));
    config.retry_max = Duration::from_millis(300);
    let store = ObjectStore::start(db.clone(), config);

    // A producer writing 600 steps, flushing (acknowledging) every 20.
    let acknowledged = Arc::new(AtomicUsize::new(0));
    let producer = {
        let (store, site, acknowledged) = (store.clone(), site.id.clone(), acknowledged.clone());
        tokio::spawn(async move {
            for i in 0..600 {
                store.write(step(&site, i)).await.expect("write never fails, it waits");
                if (i + 1) % 20 == 0 {
                    store.flush().await.expect("flush never fails, it waits");
                    acknowledged.store(i + 1, Ordering::SeqCst);
                }
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        })
    };
    // Kill the database once some steps are acknowledged, keep it down a while, bring it back.
    outage(&pg, &acknowledged, 100, 20).await;
    tokio::time::timeout(Duration::from_secs(60), producer).await.expect("ingest resumes after the restart").unwrap();
    store.flush().await.unwrap();

    // Every step is there exactly once.
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM positions").fetch_one(db.pool()).await.unwrap();
    assert_eq!(n, 600 * 5);
    let distinct: i64 = sqlx::query_scalar("SELECT COUNT(DISTINCT t_us) FROM positions").fetch_one(db.pool()).await.unwrap();
    assert_eq!(distinct, 600);
    assert_eq!(store.last_t(&site.id).await.unwrap(), Some(step(&site.id, 599).t_micros()));
    db.close().await;
}

fn line(frame: u64) -> String {
    json!({"camera": "gate", "frame": frame, "t": 1_765_000_000.0 + frame as f64 * 0.04,
        "detections": [{"bbox": [300.0, 150.0, 320.0, 200.0], "score": 0.9, "class": "person"}]})
    .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_postgres_loses_no_acknowledged_ingest_frame() {
    let Some(pg) = PrivatePostgres::start().map(Arc::new) else { return };
    pg.create_database("ingest").await;
    let url = pg.url("ingest");
    let app = Arc::new(TestApp::start_with(Backend::Sqlite, |c| {
        c.no_auth = true;
        c.database_url = Some(url);
    })
    .await
    .unwrap());
    let (_, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "ingest", "origin": {"lat": 47.0, "lon": 8.0, "h": 400.0}}))).await;
    let entry = json!({"id": "gate", "width": 640, "height": 360,
        "intrinsics": {"fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 179.5, "distortion": [0.0, 0.0, 0.0, 0.0, 0.0]},
        "extrinsics": {"rotation": [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], "translation": [0.0, 8.0, 20.0]}});
    let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{}/cameras", site["id"].as_str().unwrap()), entry)).await;
    assert_eq!(s, 201, "{cam}");
    let cid = cam["id"].as_str().unwrap().to_string();

    // A camera posting batches of 5 frames while the database dies and comes back.
    let acknowledged = Arc::new(AtomicUsize::new(0));
    let producer = {
        let (app, cid, acknowledged) = (app.clone(), cid.clone(), acknowledged.clone());
        tokio::spawn(async move {
            let mut refused = Vec::new();
            for b in 0..200u64 {
                let body: Vec<String> = (0..5).map(|k| line(b * 5 + k)).collect();
                let req = Request::post(format!("/api/v1/cameras/{cid}/detections")).body(Body::from(body.join("\n"))).unwrap();
                let (s, ack) = app.json(req).await;
                match s.as_u16() {
                    200 => {
                        assert_eq!(ack["accepted"], 5, "{ack}");
                        acknowledged.fetch_add(5, Ordering::SeqCst);
                    }
                    503 => refused.push(body),
                    other => panic!("ingest answered {other} while the database restarted: {ack}"),
                }
                tokio::time::sleep(Duration::from_millis(3)).await;
            }
            refused
        })
    };
    let stalled = outage(&pg, &acknowledged, 200, 5).await;
    let refused = tokio::time::timeout(Duration::from_secs(90), producer).await.expect("ingest resumes after the restart").unwrap();
    assert!(acknowledged.load(Ordering::SeqCst) > stalled, "frames are acknowledged again after the restart");
    // A batch refused with 503 (its camera could not be looked up while the database was down)
    // stored nothing; the camera sends it again.
    for body in &refused {
        let req = Request::post(format!("/api/v1/cameras/{cid}/detections")).body(Body::from(body.join("\n"))).unwrap();
        let (s, ack) = app.json(req).await;
        assert_eq!((s.as_u16(), ack["accepted"].as_u64()), (200, Some(5)), "a refused batch was not half stored: {ack}");
        acknowledged.fetch_add(5, Ordering::SeqCst);
    }
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM ingest_frames").fetch_one(app.state.db.pool()).await.unwrap();
    assert_eq!(n as usize, acknowledged.load(Ordering::SeqCst), "every acknowledged frame is in the log, once");
    assert_eq!(n, 1000);
    app.state.db.close().await;
}
