//! `sitetwin demo`: the newcomer's first command. Serves on loopback without authentication a live
//! twin of the synthetic construction site (`sitetwin synth`, scale small, seed 1, generated once
//! into the data directory), made through the same HTTP handlers a user's client reaches
//! ([`seed`]: upload, registration jobs, camera calibration) and fed by its cameras' detections
//! replayed in real time, in a loop ([`replay`]; public so the browser tests feed their own site
//! live the same way).

pub(super) mod api;
pub mod replay;
mod seed;

pub use seed::DemoSite;

use super::CliError;
use super::serve::{StorageArgs, init_logging, runtime};
use crate::config::ServerConfig;

/// Flags of `sitetwin demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Loopback address and port to listen on.
    #[arg(long, env = "SITETWIN_BIND", default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    #[command(flatten)]
    storage: StorageArgs,
    /// Log filter.
    #[arg(long, env = "SITETWIN_LOG", default_value = "info")]
    log: String,
}

/// Runs `sitetwin demo`.
pub fn run(args: &DemoArgs) -> Result<(), CliError> {
    init_logging(&args.log)?;
    let mut config = ServerConfig::new(&args.storage.data_dir);
    config.bind = args.bind;
    config.database_url = args.storage.database_url.clone();
    config.no_auth = true;
    config.worker_exe = std::env::current_exe().ok();
    config.validate().map_err(CliError::BadInput)?;
    runtime()?.block_on(async move {
        let state = crate::app::build_state(config).await.map_err(CliError::Failed)?;
        let site = seed::seed(&state).await?;
        eprintln!("demo: site `{}` ({}) is ready; open http://{}", seed::DEMO_SITE, site.site_id, args.bind);
        let replay = tokio::spawn(replay::replay_forever(state.clone(), site));
        let served = crate::app::serve_state(state).await.map_err(CliError::Failed);
        replay.abort();
        served
    })
}
