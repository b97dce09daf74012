//! Live ingest: cameras' detection frames in, fused steps out.
//!
//! A batch of frames is first written to the ingest log (group commit, [`log`]) and only then
//! acknowledged, so an acknowledged batch survives a crash; then it goes to its site's pipeline
//! ([`runner`]), one thread per site, which emits [`FusedStep`]s to whoever consumes them (the object
//! store and the live hub). At start-up every site with logged frames gets its pipeline back, which
//! replays what the store does not have yet.

pub mod lines;
pub mod log;
pub mod output;
pub mod runner;
pub mod smoothing;
pub mod source;
pub mod store_source;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use sitetwin_tracking::io::FrameDetections;
use tokio::sync::mpsc;

use crate::storage::ingest::LoggedFrame;
use crate::twin::{Changes, PipelineOutput};
pub use log::LogWriter;
pub use runner::{IncomingFrame, PipelineCamera, RunnerConfig, RunnerHandle, RunnerStatus};
pub use source::{LiveCamera, LiveMap, SiteSource, SiteState, StoredObject};

/// One parsed frame of a camera, with the line it came in (what the log keeps).
#[derive(Debug, Clone)]
pub struct ParsedFrame {
    /// The frame, `t` set.
    pub frame: FrameDetections,
    /// The JSON line as received.
    pub line: String,
}

/// What a submitted batch came to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct Submitted {
    /// Frames stored.
    pub accepted: usize,
    /// Frames already logged before (re-sent): not stored again, and dropped by the pipeline.
    pub duplicates: usize,
}

/// The ingest service (one per server, shared through `AppState`).
pub struct Ingest {
    log: LogWriter,
    source: Arc<dyn SiteSource>,
    changes: Arc<Changes>,
    config: RunnerConfig,
    out: mpsc::Sender<PipelineOutput>,
    runners: Mutex<HashMap<String, RunnerHandle>>,
}

impl std::fmt::Debug for Ingest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ingest").field("config", &self.config).finish_non_exhaustive()
    }
}

impl Ingest {
    /// The service; fused steps (and their smoothed revisions) of every site go to `out`. Call on the runtime.
    pub fn new(
        log: LogWriter,
        source: Arc<dyn SiteSource>,
        changes: Arc<Changes>,
        config: RunnerConfig,
        out: mpsc::Sender<PipelineOutput>,
    ) -> Ingest {
        Ingest { log, source, changes, config, out, runners: Mutex::new(HashMap::new()) }
    }

    /// Logs the frames of `camera_id` durably and passes them to the site's pipeline. An error means
    /// nothing of the batch was acknowledged (the caller may send it again).
    ///
    /// The pipeline gets the frames while the log commits them, not after: the commit (a group
    /// commit, tens of milliseconds) would otherwise sit on every frame's path to the live view. A
    /// frame is therefore fused before it is durable; if its commit fails, the client is told so
    /// and sends it again, and the pipeline drops the repeat as a duplicate (as it drops a frame the
    /// log already had). Only the answer waits for durability.
    pub async fn submit(&self, site_id: &str, camera_id: &str, frames: Vec<ParsedFrame>) -> Result<Submitted, String> {
        let mut logged = Vec::with_capacity(frames.len());
        let mut live = Vec::with_capacity(frames.len());
        for f in frames {
            let t_us = micros(f.frame.t.unwrap_or_default());
            logged.push(LoggedFrame { site_id: site_id.to_string(), camera_id: camera_id.to_string(), frame: f.frame.frame, t_us, line: f.line });
            // The pipeline sees the time as logged (µs), as a replay will.
            let mut frame = f.frame;
            frame.t = Some(t_us as f64 / 1e6);
            live.push(IncomingFrame { camera_id: camera_id.to_string(), frame });
        }
        // The pipeline takes a camera's frames as a time-ordered stream (it releases at the
        // cameras' watermark); a batch written in another order is put in order here.
        live.sort_by(|a, b| a.frame.t.unwrap_or_default().total_cmp(&b.frame.t.unwrap_or_default()));
        if !live.is_empty() {
            let runner = self.runner(site_id);
            if runner.send(live).await.is_err() {
                // The runner stopped (its site is being deleted); the frames are still logged.
                self.forget(site_id);
            }
        }
        let new = self.log.append(logged).await?;
        let accepted = new.iter().filter(|n| **n).count();
        Ok(Submitted { accepted, duplicates: new.len() - accepted })
    }

    /// The pipeline status of `site_id`, if it has one running.
    pub fn status(&self, site_id: &str) -> Option<RunnerStatus> {
        let runners = self.runners.lock().unwrap_or_else(|e| e.into_inner());
        runners.get(site_id).map(|r| r.status.lock().unwrap_or_else(|e| e.into_inner()).clone())
    }

    /// Starts the pipeline of `site_id` now (at start-up, for sites with logged frames).
    pub fn start(&self, site_id: &str) {
        self.runner(site_id);
    }

    /// Drops the runner of a deleted site.
    pub fn forget(&self, site_id: &str) {
        self.runners.lock().unwrap_or_else(|e| e.into_inner()).remove(site_id);
    }

    fn runner(&self, site_id: &str) -> RunnerHandle {
        let mut runners = self.runners.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(r) = runners.get(site_id)
            && r.is_alive()
        {
            return r.clone();
        }
        let r = runner::spawn(
            site_id.to_string(),
            self.source.clone(),
            self.changes.watch(site_id),
            self.config.clone(),
            self.out.clone(),
        );
        runners.insert(site_id.to_string(), r.clone());
        r
    }
}

fn micros(t: f64) -> i64 {
    (t * 1e6).round() as i64
}
