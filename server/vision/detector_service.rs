//! The detector as a shared service: ONNX sessions on threads of their own, fed by every camera.
//!
//! Inference is seconds of blocking CPU per second of video, so it never runs on the async
//! executor. Each worker thread owns one session (ONNX Runtime sessions are not shared across
//! threads here, so a worker's intra-op threads are its own) and takes what is waiting, up to
//! `max_batch` frames of several cameras in one run when the model's batch axis allows.
//!
//! Batching is off by default (`max_batch` 1) because on a CPU it does not pay: measured on this
//! project's 2-core machine with one intra-op thread, four frames per run gave 0.69–0.71× the
//! frames/s of single runs for the test model and 0.68–1.00× for a YOLOv8n-sized graph
//! (`tracking/examples/bench_detector.rs`); the weights fit in cache either way, and a batch only
//! makes the first camera wait for the last. `--detector-batch` turns it on for accelerators or
//! fixed-batch exports.
//!
//! Nothing queues without bound: a camera has at most one frame in here at a time (its feed awaits
//! the answer before it takes the next one from its newest-wins slot), so the queue holds at most
//! one job per camera and the frames a busy detector cannot keep up with are dropped at the slot.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde::Serialize;
use sitetwin_tracking::detection::Detection;
use sitetwin_tracking::detector::{BatchSize, DetectorConfig, DetectorInfo, OnnxDetector, OnnxReid, ReidConfig};
use sitetwin_tracking::image::RgbImage;
use tokio::sync::{mpsc, oneshot};

/// Jobs waiting for a worker; a camera has at most one, so this only bounds a runaway caller.
const QUEUE: usize = 256;

/// What the server was told about its detector (`sitetwin serve --detector-model …`).
#[derive(Debug, Clone)]
pub struct DetectorSettings {
    /// The detector model and its thresholds.
    pub detector: DetectorConfig,
    /// An appearance (ReID) model run on every detection's crop, feeding the tracker's appearance cue.
    pub reid: Option<ReidConfig>,
    /// Worker threads, each with its own session.
    pub workers: usize,
    /// Most frames put through one run (1: no batching, the default; see the module docs).
    pub max_batch: usize,
}

/// What the detector is, for status pages.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct DetectorSummary {
    /// The model file.
    pub model: String,
    /// `detect` or `pose`.
    pub task: String,
    /// Network input, pixels `[width, height]`.
    pub input: [u32; 2],
    /// Class names the model reports (those kept, when a class filter is set).
    pub classes: Vec<String>,
    /// Whether several frames go through one run.
    pub batched: bool,
    /// The ReID model, when one runs.
    pub reid_model: Option<String>,
    /// Worker threads.
    pub workers: usize,
    /// Frames detected since the start.
    pub frames: u64,
    /// Runs (a run holds one frame or a batch).
    pub runs: u64,
    /// Mean milliseconds per frame over the last runs (including ReID), when any ran.
    pub ms_per_frame: Option<f64>,
}

struct Job {
    image: Arc<RgbImage>,
    reply: oneshot::Sender<Result<Vec<Detection>, String>>,
}

#[derive(Default)]
struct Counters {
    frames: u64,
    runs: u64,
    /// Exponentially weighted mean of milliseconds per frame.
    ms_per_frame: Option<f64>,
}

/// The running service; cheap to share.
pub struct DetectorService {
    jobs: mpsc::Sender<Job>,
    info: DetectorInfo,
    settings: DetectorSettings,
    counters: Arc<Mutex<Counters>>,
}

impl std::fmt::Debug for DetectorService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DetectorService").field("model", &self.settings.detector.model).finish_non_exhaustive()
    }
}

impl DetectorService {
    /// Loads the models once per worker and starts the workers. An error (runtime library or model
    /// missing, a model that is not a YOLO layout) is for the operator and stops the start-up.
    pub fn start(settings: DetectorSettings) -> Result<Arc<DetectorService>, String> {
        let workers = settings.workers.max(1);
        let max_batch = settings.max_batch.max(1);
        let mut sessions = Vec::with_capacity(workers);
        for _ in 0..workers {
            let detector = OnnxDetector::load(&settings.detector).map_err(|e| format!("the detector cannot start: {e}"))?;
            let reid = match &settings.reid {
                None => None,
                Some(r) => Some(OnnxReid::load(r).map_err(|e| format!("the ReID model cannot start: {e}"))?),
            };
            sessions.push((detector, reid));
        }
        let info = sessions[0].0.info().clone();
        let (tx, rx) = mpsc::channel::<Job>(QUEUE);
        let rx = Arc::new(Mutex::new(rx));
        let counters = Arc::new(Mutex::new(Counters::default()));
        for (k, (detector, reid)) in sessions.into_iter().enumerate() {
            let (rx, counters) = (rx.clone(), counters.clone());
            std::thread::Builder::new()
                .name(format!("detector-{k}"))
                .spawn(move || work(detector, reid, max_batch, &rx, &counters))
                .map_err(|e| format!("cannot start a detector thread: {e}"))?;
        }
        Ok(Arc::new(DetectorService { jobs: tx, info, settings: DetectorSettings { workers, ..settings }, counters }))
    }

    /// The detections of one frame, in its pixels.
    pub async fn detect(&self, image: Arc<RgbImage>) -> Result<Vec<Detection>, String> {
        let (reply, answer) = oneshot::channel();
        self.jobs.send(Job { image, reply }).await.map_err(|_| "the detector has stopped".to_string())?;
        answer.await.map_err(|_| "the detector stopped before answering".to_string())?
    }

    /// What the detector is and how fast it has been.
    pub fn summary(&self) -> DetectorSummary {
        let c = self.counters.lock().unwrap_or_else(|e| e.into_inner());
        DetectorSummary {
            model: self.settings.detector.model.display().to_string(),
            task: format!("{:?}", self.info.task).to_lowercase(),
            input: [self.info.input_width, self.info.input_height],
            classes: self.info.class_names.clone(),
            batched: self.info.batch != BatchSize::Fixed(1),
            reid_model: self.settings.reid.as_ref().map(|r| r.model.display().to_string()),
            workers: self.settings.workers,
            frames: c.frames,
            runs: c.runs,
            ms_per_frame: c.ms_per_frame,
        }
    }
}

/// One worker: take a job (waiting), then whatever else is already waiting up to a batch, run
/// them, answer each. Ends when every sender is gone.
fn work(mut detector: OnnxDetector, mut reid: Option<OnnxReid>, max_batch: usize, rx: &Mutex<mpsc::Receiver<Job>>, counters: &Mutex<Counters>) {
    let max_batch = match detector.info().batch {
        BatchSize::Dynamic => max_batch.max(1),
        // A fixed-batch export runs its whole batch anyway: fill it with what is waiting.
        BatchSize::Fixed(n) => n.max(1),
    };
    loop {
        let batch = {
            let mut rx = rx.lock().unwrap_or_else(|e| e.into_inner());
            let Some(first) = rx.blocking_recv() else { return };
            let mut batch = vec![first];
            while batch.len() < max_batch {
                match rx.try_recv() {
                    Ok(job) => batch.push(job),
                    Err(_) => break,
                }
            }
            batch
        };
        let started = Instant::now();
        let frames: Vec<&RgbImage> = batch.iter().map(|j| j.image.as_ref()).collect();
        let results = detector.detect_batch(&frames).map_err(|e| e.to_string());
        let per_frame: Vec<Result<Vec<Detection>, String>> = match results {
            Ok(all) => all
                .into_iter()
                .zip(&frames)
                .map(|(mut dets, frame)| {
                    if let Some(r) = reid.as_mut() {
                        r.embed(frame, &mut dets).map_err(|e| format!("ReID: {e}"))?;
                    }
                    Ok(dets)
                })
                .collect(),
            Err(e) => vec![Err(e); batch.len()],
        };
        let ms = started.elapsed().as_secs_f64() * 1e3 / batch.len() as f64;
        {
            let mut c = counters.lock().unwrap_or_else(|e| e.into_inner());
            c.frames += batch.len() as u64;
            c.runs += 1;
            c.ms_per_frame = Some(c.ms_per_frame.map_or(ms, |m| 0.9 * m + 0.1 * ms));
        }
        for (job, result) in batch.into_iter().zip(per_frame) {
            // A feed that went away meanwhile no longer wants its answer.
            let _ = job.reply.send(result);
        }
    }
}
