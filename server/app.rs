//! Starting and stopping the server: open the data directory and database, clean up after a crash,
//! resume background work, serve until SIGINT/SIGTERM, then drain.

use std::collections::HashSet;
use std::sync::Arc;

use crate::api::{self, AppState};
use crate::config::ServerConfig;
use crate::files::DataDir;
use crate::ingest::store_source::StoreSource;
use crate::ingest::{Ingest, LogWriter};
use crate::jobs::Jobs;
use crate::metrics::Metrics;
use crate::objects::{ObjectStore, StoreConfig};
use crate::storage::{Db, tokens};
use crate::vision::{DetectorService, Vision};

/// Opens storage and builds the application state (also used by tests, which serve it themselves).
pub async fn build_state(config: ServerConfig) -> Result<AppState, String> {
    config.validate()?;
    let files = DataDir::open(&config.data_dir)
        .map_err(|e| format!("cannot use data directory {}: {e}", config.data_dir.display()))?;
    let url = config.effective_database_url();
    let db = Db::connect(&url).await.map_err(|e| format!("cannot open the database: {e}"))?;
    let known: HashSet<String> = crate::storage::clouds::all_ids(&db).await.map_err(|e| e.to_string())?.into_iter().collect();
    let swept = files.sweep(&known).map_err(|e| format!("cleaning the data directory: {e}"))?;
    if swept > 0 {
        tracing::info!(swept, "removed leftovers of interrupted uploads");
    }
    let metrics = Arc::new(Metrics::default());
    let jobs = Jobs::start(db.clone(), files.clone(), metrics.clone(), config.background_workers, config.worker_exe.clone());
    let resumed = jobs.resume(&db).await.map_err(|e| e.to_string())?;
    if resumed > 0 {
        tracing::info!(resumed, "resumed unfinished background work");
    }
    let changes = Arc::new(crate::twin::Changes::default());
    let live = Arc::new(crate::live::LiveHub::default());
    let objects = ObjectStore::start(db.clone(), StoreConfig::default().with_retention(config.position_retention));
    let maps = crate::map::SiteMaps::new(db.clone(), files.clone(), changes.clone());
    let rebuilt = maps.resume().await.map_err(|e| e.to_string())?;
    if rebuilt > 0 {
        tracing::info!(rebuilt, "resumed unfinished map builds");
    }
    let registrations = crate::jobs::registrations::Registrations::new(
        db.clone(),
        files.clone(),
        config.worker_exe.clone(),
        config.registration_workers,
        Some(maps.clone()),
    );
    let (again, failed) = registrations.resume().await.map_err(|e| e.to_string())?;
    if again + failed > 0 {
        tracing::info!(again, failed, "recovered unfinished registration jobs");
    }
    let ingest = start_ingest(&db, &config, changes.clone(), live.clone(), objects.clone(), maps.clone()).await?;
    let vision = start_vision(&db, &config, ingest.clone()).await?;
    let refiner = crate::twin::refine::CameraRefiner::new(db.clone(), maps.clone(), changes.clone(), config.pipeline.clone());
    if let Some(every) = config.refine_extrinsics_every {
        refiner.spawn_periodic(every);
        tracing::info!(every_s = every.as_secs(), "refining the cameras' extrinsics periodically");
    }
    Ok(AppState { db, files, config: Arc::new(config), metrics, jobs, changes, live, objects, ingest, maps, registrations, vision, refiner, views: Default::default() })
}

/// The detector (its models loaded off the executor: they may be large) and a feed for every stored
/// camera with a `video` entry.
async fn start_vision(db: &Db, config: &ServerConfig, ingest: Arc<Ingest>) -> Result<Arc<Vision>, String> {
    let detector = match config.detector.clone() {
        None => None,
        Some(settings) => {
            let service = tokio::task::spawn_blocking(move || DetectorService::start(settings)).await.map_err(|e| e.to_string())??;
            tracing::info!(detector = ?service.summary(), "detector ready");
            Some(service)
        }
    };
    let vision = Vision::new(detector, ingest, crate::video::SourceOptions::default());
    let mut feeds = 0;
    for site in crate::storage::sites::list(db).await.map_err(|e| e.to_string())? {
        for camera in crate::storage::cameras::list_for_site(db, &site.id).await.map_err(|e| e.to_string())? {
            if camera.record.video.is_some() {
                vision.sync(&camera);
                feeds += 1;
            }
        }
    }
    if feeds > 0 {
        tracing::info!(feeds, "started the video feeds of stored cameras");
    }
    Ok(vision)
}

/// The ingest service, its consumer of fused steps (live clients first, then the object store), and
/// the pipelines of sites with logged frames (which replay what was not stored before the last stop).
async fn start_ingest(
    db: &Db,
    config: &ServerConfig,
    changes: Arc<crate::twin::Changes>,
    live: Arc<crate::live::LiveHub>,
    objects: ObjectStore,
    maps: Arc<crate::map::SiteMaps>,
) -> Result<Arc<Ingest>, String> {
    let (steps_tx, mut steps_rx) = tokio::sync::mpsc::channel::<crate::twin::PipelineOutput>(1024);
    tokio::spawn(async move {
        while let Some(output) = steps_rx.recv().await {
            let stored = match output {
                crate::twin::PipelineOutput::Live(step) => {
                    live.publish(step.clone());
                    objects.write(step).await
                }
                // Live clients already had the step; only the history is revised.
                crate::twin::PipelineOutput::Smoothed(step) => objects.revise(step).await,
            };
            if let Err(e) = stored {
                tracing::error!(error = %e, "fused step not stored; it is fused again from the ingest log at the next start");
            }
        }
    });
    let source = StoreSource::new(db.clone(), maps, tokio::runtime::Handle::current());
    let ingest = Arc::new(Ingest::new(LogWriter::start(db.clone()), source, changes, config.pipeline.clone(), steps_tx));
    let logged = crate::storage::ingest::sites_with_frames(db).await.map_err(|e| e.to_string())?;
    for (site_id, _) in &logged {
        ingest.start(site_id);
    }
    if !logged.is_empty() {
        tracing::info!(sites = logged.len(), "restarted the live pipelines of sites with logged frames");
    }
    Ok(ingest)
}

/// Runs the server until a shutdown signal.
pub async fn serve(config: ServerConfig) -> Result<(), String> {
    serve_state(build_state(config).await?).await
}

/// Serves an already built state (the demo seeds it first) until a shutdown signal.
pub async fn serve_state(state: AppState) -> Result<(), String> {
    let bind = state.config.bind;
    if state.config.no_auth {
        tracing::warn!("authentication is OFF (--no-auth): anyone who can reach {bind} can read and write");
    } else if tokens::count_live(&state.db).await.map_err(|e| e.to_string())? == 0 {
        tracing::warn!("no API tokens exist yet: create one with `sitetwin token create --role admin` (same --data-dir/--database-url)");
    }
    let listener = tokio::net::TcpListener::bind(bind).await.map_err(|e| format!("cannot listen on {bind}: {e}"))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(address = %local, backend = ?state.db.backend(), data_dir = %state.files.root().display(), "sitetwin is serving");
    eprintln!("sitetwin listening on http://{local}");
    let db = state.db.clone();
    let live = state.live.clone();
    let stop = {
        let live = live.clone();
        async move {
            shutdown_signal().await;
            // Upgraded websockets are not connections axum waits for: ask them to close.
            live.shutdown();
        }
    };
    axum::serve(listener, api::app(state)).with_graceful_shutdown(stop).await.map_err(|e| e.to_string())?;
    if !live.drained(std::time::Duration::from_secs(2)).await {
        tracing::warn!(clients = live.client_count(), "live clients did not close in time");
    }
    db.close().await;
    tracing::info!("stopped");
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down");
}
