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
    /// Stored history is revised with each step's positions smoothed over this many seconds of
    /// later frames, as `sitetwin fuse --smoothing-lag` does (the live websocket stays filtered and
    /// immediate; 0: store the filtered positions).
    #[arg(long, env = "SITETWIN_SMOOTHING_LAG", default_value_t = 2.0)]
    pub smoothing_lag: f64,
    /// Refine every site's camera poses from the people its cameras saw together this often
    /// (`30m`, `1h`, …; each run uses the newest 10 minutes of logged frames), as
    /// `POST /api/v1/sites/{id}/cameras/refine` does on request. Default `off`.
    #[arg(long, env = "SITETWIN_REFINE_EXTRINSICS_EVERY", value_parser = retention_arg, default_value = "off")]
    pub refine_extrinsics_every: RetentionArg,
    #[command(flatten)]
    pub detector: DetectorArgs,
}

/// The detector for cameras that send images (`video` entries, pushed JPEG frames).
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// YOLOv8/YOLO11 ONNX model (detect or pose layout) to run on camera images; without it the
    /// server takes detections only.
    #[arg(long, env = "SITETWIN_DETECTOR_MODEL")]
    pub detector_model: Option<PathBuf>,
    /// ONNX Runtime library (`libonnxruntime.so.*`; `bash scripts/onnx_venv.sh` fetches one);
    /// default: `ORT_DYLIB_PATH`.
    #[arg(long, env = "SITETWIN_ONNX_RUNTIME")]
    pub onnx_runtime: Option<PathBuf>,
    /// Smallest detection score kept.
    #[arg(long, env = "SITETWIN_DETECTOR_CONF", default_value_t = 0.25)]
    pub detector_conf: f32,
    /// IoU above which non-maximum suppression drops the weaker of two boxes of one class.
    #[arg(long, env = "SITETWIN_DETECTOR_IOU", default_value_t = 0.7)]
    pub detector_iou: f32,
    /// Keep only these classes (comma-separated names, e.g. `person`); default: every class.
    #[arg(long, env = "SITETWIN_DETECTOR_CLASSES", value_delimiter = ',')]
    pub detector_classes: Option<Vec<String>>,
    /// Detector worker threads, each with its own session.
    #[arg(long, env = "SITETWIN_DETECTOR_WORKERS", default_value_t = 1)]
    pub detector_workers: usize,
    /// Most frames (of several cameras) put through one run when the model takes a dynamic batch;
    /// 1 (no batching) is fastest on a CPU, where batches were measured slower.
    #[arg(long, env = "SITETWIN_DETECTOR_BATCH", default_value_t = 1)]
    pub detector_batch: usize,
    /// Threads inside each session (ONNX Runtime intra-op threads).
    #[arg(long, env = "SITETWIN_DETECTOR_THREADS", default_value_t = 2)]
    pub detector_threads: usize,
    /// Appearance (ReID) ONNX model run on every detection's crop, for the tracker's appearance cue.
    #[arg(long, env = "SITETWIN_REID_MODEL")]
    pub reid_model: Option<PathBuf>,
}

impl DetectorArgs {
    /// The detector settings, `None` without a model; errors on a ReID model without a detector.
    pub fn settings(&self) -> Result<Option<crate::vision::DetectorSettings>, String> {
        let Some(model) = &self.detector_model else {
            if self.reid_model.is_some() {
                return Err("--reid-model needs --detector-model: appearance is computed on the detector's boxes".into());
            }
            return Ok(None);
        };
        if !(0.0..=1.0).contains(&self.detector_conf) || !(0.0..=1.0).contains(&self.detector_iou) {
            return Err("--detector-conf and --detector-iou must lie in [0, 1]".into());
        }
        if self.detector_workers == 0 || self.detector_threads == 0 || self.detector_batch == 0 {
            return Err("--detector-workers, --detector-threads and --detector-batch must be at least 1".into());
        }
        // Checked here so a typo is a bad-input exit before anything is opened; the model's
        // contents are checked when the detector loads.
        for (flag, path) in [("--detector-model", Some(model)), ("--reid-model", self.reid_model.as_ref())] {
            if let Some(p) = path
                && !p.is_file()
            {
                return Err(format!("{flag} {}: no such file", p.display()));
            }
        }
        if self.onnx_runtime.is_none() && std::env::var_os("ORT_DYLIB_PATH").is_none() {
            return Err("--detector-model needs the ONNX Runtime library: give --onnx-runtime PATH/libonnxruntime.so.* \
                        (`bash scripts/onnx_venv.sh` installs one and writes its path to scripts/.venv-onnx/ORT_LIB) or set ORT_DYLIB_PATH"
                .into());
        }
        let detector = sitetwin_tracking::detector::DetectorConfig {
            model: model.clone(),
            runtime: self.onnx_runtime.clone(),
            conf_threshold: self.detector_conf,
            iou_threshold: self.detector_iou,
            classes: self.detector_classes.clone(),
            intra_threads: self.detector_threads,
            ..Default::default()
        };
        let reid = self.reid_model.as_ref().map(|m| sitetwin_tracking::detector::ReidConfig {
            model: m.clone(),
            runtime: self.onnx_runtime.clone(),
            intra_threads: self.detector_threads,
            ..Default::default()
        });
        Ok(Some(crate::vision::DetectorSettings { detector, reid, workers: self.detector_workers, max_batch: self.detector_batch }))
    }
}

/// A parsed `--position-retention` (`None`: keep forever) or `--refine-extrinsics-every` (`None`: off).
#[derive(Debug, Clone, Copy)]
pub struct RetentionArg(pub Option<Duration>);

fn retention_arg(text: &str) -> Result<RetentionArg, String> {
    parse_retention(text).map(RetentionArg)
}

impl ServeArgs {
    /// The server configuration these flags describe.
    pub fn config(&self) -> Result<ServerConfig, String> {
        let mut c = ServerConfig::new(&self.storage.data_dir);
        c.bind = self.bind;
        c.database_url = self.storage.database_url.clone();
        c.max_upload_bytes = self.max_upload_bytes;
        c.no_auth = self.no_auth;
        c.position_retention = self.position_retention.0;
        c.registration_workers = self.registration_workers;
        c.pipeline.reorder_window = self.reorder_window;
        c.pipeline.fusion_step = (self.fusion_step != 0.0).then_some(self.fusion_step);
        c.pipeline.smoothing_lag = (self.smoothing_lag != 0.0).then_some(self.smoothing_lag);
        c.worker_exe = std::env::current_exe().ok();
        c.detector = self.detector.settings()?;
        c.refine_extrinsics_every = self.refine_extrinsics_every.0;
        Ok(c)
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
    let config = args.config().map_err(CliError::BadInput)?;
    config.validate().map_err(CliError::BadInput)?;
    runtime()?.block_on(crate::app::serve(config)).map_err(CliError::Failed)
}
