//! `sitetwin bench-history`: fill a fresh database with fused positions, then time the history API.
//!
//! The load is a site with `--objects` objects present at once, each at `--rate` Hz, until
//! `--positions` rows are stored (10 M by default: 100 objects × 10 Hz × 10 000 s). Rows are bulk
//! loaded with the object store's own multi-row statements, 20 000 rows per transaction. The
//! queries then go through the real router (extractors, SQL, JSON encoding) with random objects and
//! times from a fixed seed, and p50/p95/max are printed per query against the 50 ms p95 target,
//! with the CPU time the process spent per request (all threads: the executor's and SQLite's
//! workers), which a shared machine's noise disturbs far less than the wall-clock percentiles.

use std::time::{Duration, Instant};

use axum::body::Body;
use http_body_util::BodyExt;
use rand::{Rng, SeedableRng, rngs::StdRng};
use tower::ServiceExt;

use super::CliError;
use super::serve::{StorageArgs, runtime};
use crate::config::ServerConfig;
use crate::storage::objects::{PositionRow, SourceRow, insert_positions};

/// Flags of `sitetwin bench-history`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    storage: StorageArgs,
    /// Positions to store.
    #[arg(long, default_value_t = 10_000_000)]
    positions: u64,
    /// Objects present at once.
    #[arg(long, default_value_t = 100)]
    objects: u64,
    /// Fusion steps per second.
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Timed requests per query.
    #[arg(long, default_value_t = 200)]
    samples: usize,
    /// Time the queries on this database's earlier fill instead of refusing a non-empty database.
    #[arg(long)]
    existing: bool,
    /// Time only the queries whose name contains this text (e.g. `mfjson`), to profile one of them.
    #[arg(long)]
    only: Option<String>,
}

/// Site clock start of the load: 2026-01-01T00:00:00Z.
const T0_US: i64 = 1_767_225_600_000_000;

/// Runs the benchmark.
pub fn run(args: &Args) -> Result<(), CliError> {
    if args.objects == 0 || args.positions < args.objects || !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0) {
        return Err(CliError::BadInput("need --objects ≥ 1, --positions ≥ --objects and 0 < --rate ≤ 1000".into()));
    }
    if args.samples == 0 {
        return Err(CliError::BadInput("--samples must be at least 1".into()));
    }
    let mut config = ServerConfig::new(&args.storage.data_dir);
    config.database_url = args.storage.database_url.clone();
    config.no_auth = true;
    config.position_retention = None;
    runtime()?.block_on(bench(config, args))
}

async fn bench(config: ServerConfig, args: &Args) -> Result<(), CliError> {
    std::fs::create_dir_all(&config.data_dir).map_err(|e| CliError::BadInput(format!("data directory: {e}")))?;
    let state = crate::app::build_state(config).await.map_err(CliError::BadInput)?;
    let db = state.db.clone();
    let existing: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM (SELECT 1 FROM positions LIMIT 1) x")
        .fetch_one(db.pool())
        .await
        .map_err(fail)?;
    let (site_id, ids, last_us) = match (existing > 0, args.existing) {
        (false, _) => fill(&db, args).await?,
        (true, true) => previous_fill(&db).await?,
        (true, false) => {
            return Err(CliError::BadInput(
                "the database already holds positions: bench-history fills a fresh one (or pass --existing to time the queries on its own earlier fill)".into(),
            ));
        }
    };

    let app = crate::api::app(state.clone());
    let mut rng = StdRng::seed_from_u64(7);
    let hour_us = 3_600_000_000i64.min(last_us - T0_US);
    let sec = |us: i64| us as f64 / 1e6;
    type Make = Box<dyn Fn(&mut StdRng) -> String>;
    let pick = {
        let ids = ids.clone();
        move |rng: &mut StdRng| ids[rng.random_range(0..ids.len())].clone()
    };
    let at_time = move |rng: &mut StdRng| T0_US + rng.random_range(0..=(last_us - T0_US));
    let queries: Vec<(&str, Make)> = vec![
        ("trajectory, 1 h, first page (1000)", {
            let pick = pick.clone();
            Box::new(move |rng| {
                let from = T0_US + rng.random_range(0..=(last_us - T0_US - hour_us).max(0));
                format!("/api/v1/objects/{}/trajectory?from={}&to={}&limit=1000", pick(rng), sec(from), sec(from + hour_us))
            })
        }),
        ("trajectory, 1 h, max_points=500", {
            let pick = pick.clone();
            Box::new(move |rng| {
                let from = T0_US + rng.random_range(0..=(last_us - T0_US - hour_us).max(0));
                format!("/api/v1/objects/{}/trajectory?from={}&to={}&max_points=500", pick(rng), sec(from), sec(from + hour_us))
            })
        }),
        ("trajectory, 1 h, mfjson page (1000)", {
            let pick = pick.clone();
            Box::new(move |rng| {
                let from = T0_US + rng.random_range(0..=(last_us - T0_US - hour_us).max(0));
                format!("/api/v1/objects/{}/trajectory?from={}&to={}&format=mfjson", pick(rng), sec(from), sec(from + hour_us))
            })
        }),
        ("trajectory, lastN=100", {
            let pick = pick.clone();
            Box::new(move |rng| format!("/api/v1/objects/{}/trajectory?lastN=100", pick(rng)))
        }),
        ("object", {
            let pick = pick.clone();
            Box::new(move |rng| format!("/api/v1/objects/{}", pick(rng)))
        }),
        ("site at=T (all objects)", {
            let site_id = site_id.clone();
            Box::new(move |rng| format!("/api/v1/sites/{site_id}/objects?at={}", sec(at_time(rng))))
        }),
        ("site at=T, bbox (a quarter)", {
            let site_id = site_id.clone();
            Box::new(move |rng| format!("/api/v1/sites/{site_id}/objects?at={}&bbox=0,0,100,100", sec(at_time(rng))))
        }),
        ("site at=T, class=truck", {
            let site_id = site_id.clone();
            Box::new(move |rng| format!("/api/v1/sites/{site_id}/objects?at={}&class=truck", sec(at_time(rng))))
        }),
        ("site from/to 1 h", {
            let site_id = site_id.clone();
            Box::new(move |rng| {
                let from = at_time(rng);
                format!("/api/v1/sites/{site_id}/objects?from={}&to={}", sec(from), sec(from + hour_us))
            })
        }),
        ("site from/to 10 s, bbox", {
            let site_id = site_id.clone();
            Box::new(move |rng| {
                let from = at_time(rng);
                format!("/api/v1/sites/{site_id}/objects?from={}&to={}&bbox=0,0,100,100", sec(from), sec(from + 10_000_000))
            })
        }),
    ];
    let chosen: Vec<_> = queries.iter().filter(|(name, _)| args.only.as_deref().is_none_or(|only| name.contains(only))).collect();
    if chosen.is_empty() {
        let names: Vec<&str> = queries.iter().map(|(name, _)| *name).collect();
        return Err(CliError::BadInput(format!("--only matches none of the queries: {}", names.join("; "))));
    }
    println!("{:<40} {:>9} {:>9} {:>9} {:>8} {:>8}  (target p95 < 50 ms)", "query", "p50 ms", "p95 ms", "max ms", "cpu ms", "items");
    for (name, make) in chosen {
        // A few untimed requests warm the caches as a running server's would be.
        for _ in 0..5 {
            let _ = request(&app, &make(&mut rng)).await?;
        }
        let mut times = Vec::with_capacity(args.samples);
        let mut items = 0usize;
        let mut cpu = Duration::ZERO;
        for _ in 0..args.samples {
            let uri = make(&mut rng);
            let (t, cpu_before) = (Instant::now(), process_cpu_time());
            let body = request(&app, &uri).await?;
            times.push(t.elapsed());
            cpu += process_cpu_time().saturating_sub(cpu_before);
            items += count_items(&body);
        }
        times.sort();
        let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let p95 = q(0.95);
        println!(
            "{name:<40} {:>9.2} {:>9.2} {:>9.2} {:>8.2} {:>8.0}  {}",
            ms(q(0.5)),
            ms(p95),
            ms(*times.last().unwrap_or(&Duration::ZERO)),
            ms(cpu) / args.samples as f64,
            items as f64 / args.samples as f64,
            if p95 < Duration::from_millis(50) { "ok" } else { "OVER" }
        );
    }
    db.close().await;
    Ok(())
}

/// Stores the synthetic load; returns the site, the object ids and the newest step (µs).
async fn fill(db: &crate::storage::Db, args: &Args) -> Result<(String, Vec<String>, i64), CliError> {
    let site = crate::storage::sites::insert(db, &format!("bench-history {}", crate::ids::new_id("b")), None).await.map_err(fail)?;
    let steps = args.positions.div_ceil(args.objects);
    let period_us = (1e6 / args.rate).round() as i64;
    let last_us = T0_US + (steps as i64 - 1) * period_us;
    println!(
        "bench-history: {:?}, {} positions = {} objects × {} steps at {} Hz ({:.0} s of site time)",
        db.backend(),
        steps * args.objects,
        args.objects,
        steps,
        args.rate,
        (last_us - T0_US) as f64 / 1e6
    );
    // Objects first (the positions reference them), then the positions in site-time order.
    let ids: Vec<String> = (0..args.objects).map(|k| format!("obj_bench{k:06}")).collect();
    let mut tx = db.pool().begin().await.map_err(fail)?;
    for (k, id) in ids.iter().enumerate() {
        sqlx::query("INSERT INTO objects (id, site_id, class, first_us, last_us) VALUES ($1, $2, $3, $4, $5)")
            .bind(id)
            .bind(&site.id)
            .bind(if k % 10 == 0 { "truck" } else { "person" })
            .bind(T0_US)
            .bind(last_us)
            .execute(&mut *tx)
            .await
            .map_err(fail)?;
    }
    tx.commit().await.map_err(fail)?;
    let started = Instant::now();
    let per_tx = (20_000 / args.objects).max(1);
    let mut step = 0;
    let mut rows: Vec<PositionRow> = Vec::with_capacity((per_tx * args.objects) as usize);
    while step < steps {
        rows.clear();
        let end = (step + per_tx).min(steps);
        for s in step..end {
            let t = T0_US + s as i64 * period_us;
            for (k, id) in ids.iter().enumerate() {
                rows.push(synthetic_position(id, k, t));
            }
        }
        let refs: Vec<(&str, &PositionRow)> = rows.iter().map(|r| (site.id.as_str(), r)).collect();
        let mut tx = db.pool().begin().await.map_err(fail)?;
        insert_positions(db.backend(), &mut tx, &refs).await.map_err(fail)?;
        tx.commit().await.map_err(fail)?;
        step = end;
        if step % (per_tx * 50) == 0 || step == steps {
            let done = step * args.objects;
            let secs = started.elapsed().as_secs_f64();
            eprintln!("  loaded {done} positions in {secs:.0} s ({:.0} rows/s)", done as f64 / secs);
        }
    }
    let load = started.elapsed();
    println!("bulk load: {:.1} s, {:.0} positions/s", load.as_secs_f64(), (steps * args.objects) as f64 / load.as_secs_f64());
    // PostgreSQL: fresh statistics, as autovacuum would have gathered by now. SQLite: none, as the
    // server never runs ANALYZE (with the bundled STAT4 statistics the bucket query's plan turned
    // value-dependent: p95 563 ms for 1 h / 500 points, against 32 ms without).
    if db.backend() == crate::storage::Backend::Postgres {
        sqlx::query("ANALYZE").execute(db.pool()).await.map_err(fail)?;
    }
    Ok((site.id, ids, last_us))
}

/// The site, objects and newest step of an earlier [`fill`] of this database.
async fn previous_fill(db: &crate::storage::Db) -> Result<(String, Vec<String>, i64), CliError> {
    use sqlx::Row;
    let rows = sqlx::query(
        "SELECT o.id, o.site_id, o.last_us FROM objects o JOIN sites s ON s.id = o.site_id \
         WHERE s.name LIKE 'bench-history %' ORDER BY o.id",
    )
    .fetch_all(db.pool())
    .await
    .map_err(fail)?;
    let first = rows.first().ok_or_else(|| CliError::BadInput("--existing: this database holds no earlier bench-history fill".into()))?;
    let site: String = first.try_get("site_id").map_err(fail)?;
    let last_us: i64 = first.try_get("last_us").map_err(fail)?;
    let ids = rows.iter().map(|r| r.try_get::<String, _>("id")).collect::<Result<Vec<_>, _>>().map_err(fail)?;
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM positions").fetch_one(db.pool()).await.map_err(fail)?;
    println!("bench-history: {:?}, timing the queries on an earlier fill of {n} positions, {} objects", db.backend(), ids.len());
    Ok((site, ids, last_us))
}

fn fail(e: impl std::fmt::Display) -> CliError {
    CliError::Failed(e.to_string())
}

/// Object `k` at time `t`: circling its own centre on a 200 m × 200 m site, 1.2 m/s.
fn synthetic_position(id: &str, k: usize, t_us: i64) -> PositionRow {
    let cx = (k % 10) as f64 * 20.0 - 90.0;
    let cy = (k / 10 % 10) as f64 * 20.0 - 90.0;
    let w = 0.12 + 0.001 * k as f64;
    let a = (t_us - T0_US) as f64 / 1e6 * w;
    let (x, y) = (cx + 10.0 * a.cos(), cy + 10.0 * a.sin());
    let lat0: f64 = 47.3769;
    let lat = lat0 + y / 111_320.0;
    let lon = 8.5417 + x / (111_320.0 * lat0.to_radians().cos());
    PositionRow {
        object_id: id.to_string(),
        t_us,
        position: [x, y, 0.0],
        wgs84: [lat, lon, 408.0],
        covariance: [0.04, 0.0, 0.0, 0.04, 0.0, 0.09],
        velocity: [-1.2 * a.sin(), 1.2 * a.cos(), 0.0],
        method: "raymarch".into(),
        predicted: false,
        degraded: false,
        smoothed: true,
        sources: vec![SourceRow { camera_id: "cam_bench00".into(), camera: "cam0".into(), track: k as u64 }],
        map_version: Some(1),
    }
}

async fn request(app: &axum::Router, uri: &str) -> Result<Vec<u8>, CliError> {
    let req = axum::http::Request::builder().uri(uri).body(Body::empty()).map_err(fail)?;
    let response = app.clone().oneshot(req).await.map_err(fail)?;
    let status = response.status();
    let body = response.into_body().collect().await.map_err(fail)?.to_bytes().to_vec();
    if !status.is_success() {
        return Err(CliError::Failed(format!("{uri}: {status}: {}", String::from_utf8_lossy(&body))));
    }
    Ok(body)
}

/// User + system time of the whole process so far (every thread), from `getrusage`; zero where
/// there is none.
fn process_cpu_time() -> Duration {
    #[cfg(unix)]
    {
        // SAFETY: getrusage only writes the struct it is given, and all zeros is a valid `rusage`.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
            let micros = |t: libc::timeval| Duration::from_micros(t.tv_sec as u64 * 1_000_000 + t.tv_usec as u64);
            return micros(usage.ru_utime) + micros(usage.ru_stime);
        }
    }
    Duration::ZERO
}

/// Points or objects in an answer, to show each query returned real work.
fn count_items(body: &[u8]) -> usize {
    let v: serde_json::Value = serde_json::from_slice(body).unwrap_or_default();
    for key in ["points", "objects"] {
        if let Some(a) = v[key].as_array() {
            return a.len();
        }
    }
    if let Some(a) = v["temporalGeometry"]["coordinates"].as_array() {
        return a.len();
    }
    usize::from(v["id"].is_string())
}
