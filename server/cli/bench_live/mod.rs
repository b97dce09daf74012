//! `sitetwin bench-live`: the live path under load, end to end over loopback TCP.
//!
//! A fresh server (SQLite in a temporary data directory, or a fresh database on the given
//! PostgreSQL server, dropped at the end) serves on 127.0.0.1:0. The site is made through the API
//! ([`site`]): the small synthetic site's UAV cloud as the map and `--cameras` cameras copied from
//! its four. Each camera is a websocket client sending a frame of `--detections` synthetic people
//! ([`people`]) every 1/`--fps` s with `t` = the epoch time of sending, and `--clients` viewers read
//! the live websocket ([`clients`]). After a warm-up the benchmark counts for `--seconds`, then
//! prints throughput, ack latency, the pipeline's counters, the viewers' step rates and the
//! ingest → live latency against the target (p99 < 100 ms), and where the CPU went, per thread.

mod clients;
mod people;
mod site;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tokio::time::Instant;

use super::CliError;
use super::serve::runtime;
use crate::config::ServerConfig;
use clients::{IngestStats, Schedule, Sent, ViewerStats};

/// Flags of `sitetwin bench-live`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// PostgreSQL server to use (a fresh database is made on it and dropped at the end); SQLite in a
    /// temporary directory when absent.
    #[arg(long)]
    database_url: Option<String>,
    /// Cameras streaming at once.
    #[arg(long, default_value_t = 64)]
    cameras: usize,
    /// Frames per second of each camera.
    #[arg(long, default_value_t = 25.0)]
    fps: f64,
    /// People detected in each frame.
    #[arg(long, default_value_t = 20)]
    detections: usize,
    /// Live websocket clients.
    #[arg(long, default_value_t = 200)]
    clients: usize,
    /// Measured seconds (after the warm-up).
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Warm-up seconds before measuring.
    #[arg(long, default_value_t = 5.0)]
    warmup: f64,
    /// The pipeline's re-ordering window, seconds (server default when absent).
    #[arg(long)]
    reorder_window: Option<f64>,
    /// The pipeline's fixed fusion step, seconds (server default when absent).
    #[arg(long)]
    fusion_step: Option<f64>,
    /// The pipeline's smoothing lag for the stored history, seconds (0: off; server default when
    /// absent), to see what smoothing costs the live path.
    #[arg(long)]
    smoothing_lag: Option<f64>,
}

/// The target: p99 of ingest → live latency, milliseconds.
const TARGET_P99_MS: f64 = 100.0;

/// Runs the benchmark.
pub fn run(args: &Args) -> Result<(), CliError> {
    if args.cameras == 0 || args.cameras > 1024 || args.clients > 10_000 || args.detections > 500 {
        return Err(CliError::BadInput("need 1 ≤ --cameras ≤ 1024, --clients ≤ 10000 and --detections ≤ 500".into()));
    }
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 240.0) {
        return Err(CliError::BadInput("need 0 < --fps ≤ 240".into()));
    }
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0 && args.warmup.is_finite() && (0.0..=600.0).contains(&args.warmup)) {
        return Err(CliError::BadInput("need 0 < --seconds ≤ 3600 and 0 ≤ --warmup ≤ 600".into()));
    }
    let dir = std::env::temp_dir().join(format!("sitetwin-bench-live-{}", crate::ids::new_id("b")));
    std::fs::create_dir_all(&dir).map_err(|e| CliError::Failed(format!("temporary directory: {e}")))?;
    let mut config = ServerConfig::new(dir.join("data"));
    config.no_auth = true;
    config.position_retention = None;
    if let Some(w) = args.reorder_window {
        config.pipeline.reorder_window = w;
    }
    if let Some(s) = args.fusion_step {
        config.pipeline.fusion_step = Some(s);
    }
    if let Some(lag) = args.smoothing_lag {
        config.pipeline.smoothing_lag = (lag != 0.0).then_some(lag);
    }
    config.validate().map_err(CliError::BadInput)?;
    let result = runtime()?.block_on(async {
        let db = match &args.database_url {
            Some(admin) => Some(FreshDb::create(admin).await?),
            None => None,
        };
        config.database_url = db.as_ref().map(|d| d.url.clone());
        let outcome = bench(config, args, dir.join("scenario")).await;
        if let Some(db) = db {
            db.drop_it().await;
        }
        outcome
    });
    let _ = std::fs::remove_dir_all(&dir);
    result
}

async fn bench(config: ServerConfig, args: &Args, scenario: PathBuf) -> Result<(), CliError> {
    let pipeline = config.pipeline.clone();
    std::fs::create_dir_all(&config.data_dir).map_err(|e| CliError::Failed(format!("data directory: {e}")))?;
    let state = crate::app::build_state(config).await.map_err(CliError::Failed)?;
    eprintln!("bench-live: {:?}; generating the small synthetic site …", state.db.backend());
    let out = scenario.clone();
    tokio::task::spawn_blocking(move || crate::synth::generate(&crate::synth::SynthConfig::for_scale(crate::synth::Scale::Small), &out, true))
        .await
        .map_err(|e| CliError::Failed(e.to_string()))?
        .map_err(|e| CliError::Failed(format!("generating the synthetic site: {e}")))?;
    let (site_id, cameras) = site::make(&state, &scenario, args.cameras).await?;

    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.map_err(|e| CliError::Failed(format!("bind: {e}")))?;
    let addr = listener.local_addr().map_err(|e| CliError::Failed(e.to_string()))?;
    let server = tokio::spawn(axum::serve(listener, crate::api::app(state.clone())).into_future());

    let groups = cameras.iter().map(|c| c.group).max().unwrap_or(0) + 1;
    let crowds: Vec<Arc<people::Crowd>> = (0..groups)
        .map(|g| Arc::new(people::Crowd::new(args.detections, cameras.iter().find(|c| c.group == g).map_or(0, |c| c.ground.len()), 1 + g as u64)))
        .collect();
    let start = Instant::now() + Duration::from_millis(500);
    let at = Schedule { start, measure_from: start + Duration::from_secs_f64(args.warmup), stop_at: start + Duration::from_secs_f64(args.warmup + args.seconds) };
    let sent = Arc::new(Sent::default());
    println!(
        "bench-live: {:?}, {} cameras × {} fps × {} people, {} live clients, {} s measured after {} s warm-up (reorder window {} s, fusion step {:?} s, smoothing lag {:?} s)",
        state.db.backend(),
        args.cameras,
        args.fps,
        args.detections,
        args.clients,
        args.seconds,
        args.warmup,
        pipeline.reorder_window,
        pipeline.fusion_step,
        pipeline.smoothing_lag
    );
    let viewers: Vec<_> = (0..args.clients).map(|_| tokio::spawn(clients::viewer(addr, site_id.clone(), sent.clone(), at))).collect();
    let period = 1.0 / args.fps;
    let feeders: Vec<_> = cameras
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            // Spread over one frame period: cameras are not synchronised.
            let phase = Duration::from_secs_f64(period * ((i as f64 * 0.618_034) % 1.0));
            let crowd = crowds[c.group].clone();
            tokio::spawn(clients::camera(addr, Arc::new(c), crowd, args.fps, phase, sent.clone(), at))
        })
        .collect();

    tokio::time::sleep_until(at.measure_from).await;
    let status_before = pipeline_status(&state, &site_id).await?;
    let cpu_before = cpu::sample();
    tokio::time::sleep_until(at.stop_at).await;
    let cpu_after = cpu::sample();
    let status_after = pipeline_status(&state, &site_id).await?;
    let mut ingest = Vec::new();
    for f in feeders {
        ingest.push(f.await.map_err(|e| CliError::Failed(e.to_string()))?);
    }
    let mut views = Vec::new();
    for v in viewers {
        views.push(v.await.map_err(|e| CliError::Failed(e.to_string()))?);
    }
    report(args, &ingest, &views, &status_before, &status_after, &cpu_before, &cpu_after);
    server.abort();
    state.live.shutdown();
    state.db.close().await;
    Ok(())
}

async fn pipeline_status(state: &crate::api::AppState, site_id: &str) -> Result<serde_json::Value, CliError> {
    let (status, body) = super::demo::api::get(state, &format!("/api/v1/sites/{site_id}/pipeline")).await?;
    super::demo::api::expect(status, 200, "reading the pipeline status", &body)?;
    Ok(body)
}

fn report(
    args: &Args,
    ingest: &[IngestStats],
    views: &[ViewerStats],
    before: &serde_json::Value,
    after: &serde_json::Value,
    cpu_before: &cpu::Sample,
    cpu_after: &cpu::Sample,
) {
    let secs = args.seconds;
    let sent: u64 = ingest.iter().map(|s| s.sent).sum();
    let acked: u64 = ingest.iter().map(|s| s.acked).sum();
    let errors: u64 = ingest.iter().map(|s| s.errors).sum::<u64>() + views.iter().map(|v| v.errors).sum::<u64>();
    let mut ack: Vec<f64> = ingest.iter().flat_map(|s| s.ack_ms.iter().copied()).collect();
    let asked = args.cameras as f64 * args.fps;
    let boxes: u64 = ingest.iter().map(|s| s.detections).sum();
    println!(
        "frames/s: asked {asked:.0}, sent {:.0}, acknowledged {:.0} ({:.1} detections per frame in view)",
        sent as f64 / secs,
        acked as f64 / secs,
        boxes as f64 / sent.max(1) as f64
    );
    println!("ack latency ms: p50 {:.1}  p99 {:.1}  max {:.1}", q(&mut ack, 0.5), q(&mut ack, 0.99), q(&mut ack, 1.0));
    let d = |k: &str| after[k].as_u64().unwrap_or(0).saturating_sub(before[k].as_u64().unwrap_or(0));
    println!(
        "pipeline: {} — {:.0} frames/s fused, {} late frames, {:.1} steps/s",
        after["state"].as_str().unwrap_or("?"),
        d("frames") as f64 / secs,
        d("late_frames"),
        d("steps") as f64 / secs
    );
    let mut rates: Vec<f64> = views.iter().map(|v| v.steps as f64 / secs).collect();
    let skipped: u64 = views.iter().map(|v| v.skipped).sum();
    if !views.is_empty() {
        println!("live clients: {} — steps/s each: min {:.1}, median {:.1}; skipped steps {skipped} in all", views.len(), q(&mut rates, 0.0), q(&mut rates, 0.5));
    }
    let mut lat: Vec<f64> = views.iter().flat_map(|v| v.latency_ms.iter().copied()).collect();
    let p99 = q(&mut lat, 0.99);
    println!(
        "ingest → live latency ms ({} samples): p50 {:.1}  p95 {:.1}  p99 {:.1}  max {:.1}",
        lat.len(),
        q(&mut lat, 0.5),
        q(&mut lat, 0.95),
        p99,
        q(&mut lat, 1.0)
    );
    println!("{}", cpu::describe(cpu_before, cpu_after));
    if errors > 0 {
        println!("client errors: {errors}");
    }
    let load_met = sent as f64 >= 0.98 * asked * secs && acked as f64 >= 0.98 * sent as f64 && views.iter().all(|v| v.errors == 0);
    let met = load_met && !lat.is_empty() && p99 < TARGET_P99_MS;
    println!(
        "target (p99 < {TARGET_P99_MS:.0} ms at {} cameras × {} fps × {} detections, {} clients): {}",
        args.cameras,
        args.fps,
        args.detections,
        args.clients,
        if met { "met" } else if !load_met { "MISSED (the load was not sustained)" } else { "MISSED" }
    );
}

/// The `p` quantile (nearest rank) of `v`, sorting it; NaN when empty.
fn q(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// A fresh database on a PostgreSQL server, dropped at the end.
struct FreshDb {
    admin: String,
    name: String,
    url: String,
}

impl FreshDb {
    async fn create(admin: &str) -> Result<FreshDb, CliError> {
        use sqlx::Connection;
        if !admin.starts_with("postgres://") && !admin.starts_with("postgresql://") {
            return Err(CliError::BadInput("--database-url must be a postgres:// URL (SQLite is the default)".into()));
        }
        sqlx::any::install_default_drivers();
        let mut conn = sqlx::AnyConnection::connect(admin).await.map_err(|e| CliError::BadInput(format!("cannot reach {admin}: {e}")))?;
        let name = format!("sitetwin_bench_live_{}", crate::ids::new_id("db").trim_start_matches("db_"));
        sqlx::raw_sql(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut conn).await.map_err(|e| CliError::Failed(format!("creating the database: {e}")))?;
        let _ = conn.close().await;
        let base = admin.split('?').next().unwrap_or(admin);
        let base = base.rsplit_once('/').map_or(base, |(b, _)| b);
        Ok(FreshDb { admin: admin.to_string(), url: format!("{base}/{name}"), name })
    }

    async fn drop_it(self) {
        use sqlx::Connection;
        match sqlx::AnyConnection::connect(&self.admin).await {
            Ok(mut conn) => {
                if let Err(e) = sqlx::raw_sql(sqlx::AssertSqlSafe(format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name))).execute(&mut conn).await {
                    eprintln!("bench-live: could not drop database {}: {e}", self.name);
                }
                let _ = conn.close().await;
            }
            Err(e) => eprintln!("bench-live: could not drop database {}: {e}", self.name),
        }
    }
}

/// CPU time of this process per thread name, from `/proc/self/task/*/stat` (Linux; empty elsewhere).
mod cpu {
    use std::collections::BTreeMap;
    use std::time::Instant;

    /// Clock ticks per thread name, at an instant.
    pub struct Sample {
        at: Instant,
        threads: BTreeMap<String, u64>,
    }

    /// Reads every thread's user + system time.
    pub fn sample() -> Sample {
        let mut threads = BTreeMap::new();
        if let Ok(dir) = std::fs::read_dir("/proc/self/task") {
            for entry in dir.flatten() {
                let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
                // `pid (comm) state ppid …`: comm may hold spaces, so split after the last ')'.
                let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
                let name = group(&stat[open + 1..close]);
                let fields: Vec<&str> = stat[close + 1..].split_whitespace().collect();
                let ticks = fields.get(11).and_then(|u| u.parse::<u64>().ok()).unwrap_or(0) + fields.get(12).and_then(|s| s.parse::<u64>().ok()).unwrap_or(0);
                *threads.entry(name).or_insert(0) += ticks;
            }
        }
        Sample { at: Instant::now(), threads }
    }

    /// Thread names without their numbers, so a pool's threads add up.
    fn group(comm: &str) -> String {
        if comm.starts_with("pipeline-") {
            return "pipeline".into();
        }
        comm.trim_end_matches(|c: char| c.is_ascii_digit() || c == '-' || c == '_').to_string()
    }

    /// `CPU: 1.85 cores (pipeline 0.97, tokio-runtime-worker 0.71, …)`.
    pub fn describe(before: &Sample, after: &Sample) -> String {
        // SAFETY: sysconf only reads a constant of the system.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        let secs = (after.at - before.at).as_secs_f64().max(1e-9);
        let mut used: Vec<(String, f64)> =
            after.threads.iter().map(|(name, t)| (name.clone(), t.saturating_sub(*before.threads.get(name).unwrap_or(&0)) as f64 / hz / secs)).filter(|(_, c)| *c >= 0.01).collect();
        if used.is_empty() {
            return "CPU: not measured (no /proc/self/task)".into();
        }
        used.sort_by(|a, b| b.1.total_cmp(&a.1));
        let total: f64 = used.iter().map(|(_, c)| c).sum();
        let parts: Vec<String> = used.iter().map(|(n, c)| format!("{n} {c:.2}")).collect();
        format!("CPU (cores, of {}): {total:.2} in all — {}", std::thread::available_parallelism().map_or(0, |n| n.get()), parts.join(", "))
    }
}
