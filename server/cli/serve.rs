//! `sitetwin serve`: run the HTTP server.

use std::net::SocketAddr;
use std::path::PathBuf;

use super::CliError;
use std::time::Duration;

use crate::config::{DEFAULT_MAX_UPLOAD_BYTES, ServerConfig, parse_byte_size, parse_retention};

/// Where the server keeps its data (shared by `serve`, `token` and `demo`).
#[derive(Debug, Clone, clap::Args)]
pub struct StorageArgs {
    /// Data directory: the SQLite database (when embedded) and every stored cloud file.
    #[arg(long, global = true, env = "SITETWIN_DATA_DIR", default_value = "./sitetwin-data")]
    pub data_dir: PathBuf,
    /// Database URL: `sqlite://PATH` or `postgres://USER@HOST:PORT/DB` (default: SQLite in the data dir).
    #[arg(long, global = true, env = "SITETWIN_DATABASE_URL")]
    pub database_url: Option<String>,
}

/// Flags of `sitetwin serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Address and port to listen on.
    #[arg(long, env = "SITETWIN_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    #[command(flatten)]
    pub storage: StorageArgs,
    /// Largest accepted upload (e.g. 20GiB, 512M, or bytes).
    #[arg(long, env = "SITETWIN_MAX_UPLOAD_BYTES", value_parser = parse_byte_size, default_value_t = DEFAULT_MAX_UPLOAD_BYTES)]
    pub max_upload_bytes: u64,
    /// Log filter, e.g. `info`, `debug`, `sitetwin=debug,sqlx=warn`.
    #[arg(long, env = "SITETWIN_LOG", default_value = "info")]
    pub log: String,
    /// Serve without authentication (only allowed on a loopback bind).
    #[arg(long, env = "SITETWIN_NO_AUTH")]
    pub no_auth: bool,
    /// How long fused positions are kept before each site's newest step (`7d`, `12h`, … or `off`).
    #[arg(long, env = "SITETWIN_POSITION_RETENTION", value_parser = retention_arg, default_value = "7d")]
    pub position_retention: RetentionArg,
    /// How many registration jobs run at once.
    #[arg(long, env = "SITETWIN_REGISTRATION_WORKERS", default_value_t = 1)]
    pub registration_workers: usize,
    /// Re-ordering window across cameras, seconds: the longest the pipeline waits for a camera that
    /// lags the others (clock skew, network jitter) before fusing without it; its frames later than
    /// that are late. A time is fused sooner once every camera still sending has passed it.
    #[arg(long, env = "SITETWIN_REORDER_WINDOW", default_value_t = 0.1)]
    pub reorder_window: f64,
    /// Fusion step of the live pipeline, seconds (0: a step at each distinct input timestamp).
    #[arg(long, env = "SITETWIN_FUSION_STEP", default_value_t = 0.1)]
    pub fusion_step: f64,
}

/// A parsed `--position-retention` (`None`: keep forever).
#[derive(Debug, Clone, Copy)]
pub struct RetentionArg(pub Option<Duration>);

fn retention_arg(text: &str) -> Result<RetentionArg, String> {
    parse_retention(text).map(RetentionArg)
}

impl ServeArgs {
    /// The server configuration these flags describe.
    pub fn config(&self) -> ServerConfig {
        let mut c = ServerConfig::new(&self.storage.data_dir);
        c.bind = self.bind;
        c.database_url = self.storage.database_url.clone();
        c.max_upload_bytes = self.max_upload_bytes;
        c.no_auth = self.no_auth;
        c.position_retention = self.position_retention.0;
        c.registration_workers = self.registration_workers;
        c.pipeline.reorder_window = self.reorder_window;
        c.pipeline.fusion_step = (self.fusion_step != 0.0).then_some(self.fusion_step);
        c.worker_exe = std::env::current_exe().ok();
        c
    }
}

/// Sends logs to stderr, filtered by `filter`.
pub fn init_logging(filter: &str) -> Result<(), CliError> {
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .map_err(|e| CliError::BadInput(format!("--log `{filter}` is not a log filter: {e}")))?;
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
    Ok(())
}

/// A multi-threaded runtime for the server.
pub fn runtime() -> Result<tokio::runtime::Runtime, CliError> {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().map_err(|e| CliError::Failed(format!("cannot start the runtime: {e}")))
}

/// Runs `sitetwin serve`.
pub fn run(args: &ServeArgs) -> Result<(), CliError> {
    init_logging(&args.log)?;
    let config = args.config();
    config.validate().map_err(CliError::BadInput)?;
    runtime()?.block_on(crate::app::serve(config)).map_err(CliError::Failed)
}
