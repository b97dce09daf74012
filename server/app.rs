//! Starting and stopping the server: open the data directory and database, clean up after a crash,
//! resume background work, serve until SIGINT/SIGTERM, then drain.

use std::collections::HashSet;
use std::sync::Arc;

use crate::api::{self, AppState};
use crate::config::ServerConfig;
use crate::files::DataDir;
use crate::jobs::Jobs;
use crate::metrics::Metrics;
use crate::storage::{Db, tokens};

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
    Ok(AppState { db, files, config: Arc::new(config), metrics, jobs, changes, maps, registrations })
}

/// Runs the server until a shutdown signal.
pub async fn serve(config: ServerConfig) -> Result<(), String> {
    let bind = config.bind;
    let state = build_state(config).await?;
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
    axum::serve(listener, api::app(state)).with_graceful_shutdown(shutdown_signal()).await.map_err(|e| e.to_string())?;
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
