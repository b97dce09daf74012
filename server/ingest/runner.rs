//! One site's live pipeline, on a thread of its own: frames in (already durable in the ingest log),
//! fused steps out. It owns a [`SitePipeline`] and keeps it in step with the site: cameras added,
//! recalibrated or removed, a new map version; a camera whose frame numbers go back (it restarted)
//! gets a fresh tracker.
//!
//! **Replay.** The ingest log is the truth. When the runner starts (at server start-up, or when a site
//! that had no map gets one) it replays the logged frames from a warm-up period before the newest
//! stored step, emitting only steps after it: a crash loses no acknowledged frame, and the trackers
//! come back warm. Frames that arrive live meanwhile wait in the channel; those the replay already
//! covered are ignored by their camera's frame counter.
//!
//! **Smoothed history.** With a smoothing lag the steps are also smoothed over the frames after
//! them, as `sitetwin fuse` does, on a thread of their own ([`super::smoothing`]), and the runner
//! emits each smoothed step once final as a revision of the step it already emitted live
//! ([`PipelineOutput::Smoothed`]): the live view keeps its latency, the stored history gets the
//! better positions. Once the input has been quiet for the
//! lag (wall clock), the held steps are emitted smoothed with what there is, so the end of a stream
//! is smoothed too; frames that follow revise them again. (Not at every idle flush: a camera at
//! 2 fps leaves a gap at every frame, and would have every held step stored again each time.) A
//! replay re-smooths the steps that may have been held when the server stopped (two lags before
//! the newest stored step), with the states of the whole warm-up before them, and revises only
//! the objects that took their stored ids back; the older ones were final before the stop.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;
use sitetwin_registration::geodesy::SiteFrame;
use sitetwin_tracking::io::FrameDetections;
use sitetwin_tracking::multiview::{Cadence, CameraFrame, Method, PipelineConfig, SitePipeline, Step};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TrySendError};

use tokio::sync::{mpsc, watch};

use super::output::{ObjectIds, fused_step, smoothed_step};
use super::smoothing::Smoothing;
use super::source::{LiveCamera, LiveMap, SiteSource, SiteState};
use crate::storage::ingest::ReplayCursor;
use crate::twin::{Generation, PipelineOutput};

/// Settings of every site's pipeline.
#[derive(Debug, Clone)]
pub struct RunnerConfig {
    /// Re-ordering window across cameras, seconds of timestamps (clock skew and network jitter
    /// beyond it make a frame late: still fused, counted).
    pub reorder_window: f64,
    /// Fixed fusion step, seconds; `None` steps at each distinct input timestamp.
    pub fusion_step: Option<f64>,
    /// Frame rate assumed when a stream does not show one in its first frames.
    pub default_fps: f64,
    /// Seconds of logged frames replayed before the newest stored step to warm the trackers.
    pub warmup: f64,
    /// Stored positions are revised with the states smoothed over this many seconds of later
    /// frames (`None`: stored as filtered live). Default 2 s, as `sitetwin fuse`.
    pub smoothing_lag: Option<f64>,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        RunnerConfig { reorder_window: 0.1, fusion_step: Some(0.1), default_fps: 25.0, warmup: 10.0, smoothing_lag: Some(2.0) }
    }
}

impl RunnerConfig {
    /// The pipeline settings of a site whose cameras run at `fps` (also used by the extrinsics
    /// refinement's first pass over the log, so it fuses as the live pipeline does).
    pub fn pipeline_config(&self, fps: f64) -> PipelineConfig {
        let mut config = PipelineConfig::new(Method::Raymarch, fps);
        config.latency = self.reorder_window;
        // One connection per camera keeps its frames in time order, and the log replays in time
        // order: release at the slowest camera's watermark, the window only bounding the wait.
        config.in_order_cameras = true;
        config.cadence = self.fusion_step.map_or(Cadence::PerTimestamp, Cadence::Fixed);
        config
    }
}

/// One frame of one camera, as the ingest handlers pass it on.
#[derive(Debug, Clone)]
pub struct IncomingFrame {
    /// The camera's server id.
    pub camera_id: String,
    /// The frame; `t` is always set (the handlers refuse lines without it).
    pub frame: FrameDetections,
}

/// What the runner is doing, for `GET …/pipeline`.
#[derive(Debug, Clone, Default, Serialize, utoipa::ToSchema)]
pub struct RunnerStatus {
    /// `starting`, `replaying`, `running`, `waiting for a map`, `waiting for cameras`, `stopped`.
    pub state: String,
    /// Why it waits or stopped, when it does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// Map version in use.
    pub map_version: Option<i64>,
    /// Frame rate the trackers assume.
    pub fps: Option<f64>,
    /// Frames fused since the runner started.
    pub frames: u64,
    /// Of which arrived after a later frame had been fused.
    pub late_frames: u64,
    /// Frames replayed from the log since the runner started.
    pub replayed_frames: u64,
    /// Steps emitted.
    pub steps: u64,
    /// Time of the newest emitted step, seconds.
    pub last_t: Option<f64>,
    /// Smoothed revisions of emitted steps sent to the store (`--smoothing-lag`; the last steps
    /// before a pause in the input are revised twice, at the pause and once final).
    pub smoothed_steps: u64,
    /// Time of the newest step whose smoothed revision was sent to the store, seconds: the stored
    /// history is smoothed up to here (a couple of seconds behind `last_t` while frames come).
    pub smoothed_t: Option<f64>,
    /// The cameras the running pipeline fuses, each at the revision it uses (empty until it runs,
    /// and in ingest acknowledgements).
    pub cameras: Vec<PipelineCamera>,
}

/// A camera in a running pipeline.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct PipelineCamera {
    /// Its id.
    pub id: String,
    /// Its name.
    pub name: String,
    /// The camera's `updated_at` (RFC 3339) whose model the pipeline uses: once it equals the
    /// camera's own, an edit or a refinement of its pose is in force.
    pub updated_at: String,
}

/// Handle to a running site pipeline.
#[derive(Debug, Clone)]
pub struct RunnerHandle {
    tx: std::sync::mpsc::SyncSender<Vec<IncomingFrame>>,
    alive: Arc<AtomicBool>,
    /// Its status.
    pub status: Arc<Mutex<RunnerStatus>>,
}

impl RunnerHandle {
    /// Passes frames on; waits (off the executor) while the runner's queue is full. An error means
    /// the runner has stopped.
    pub async fn send(&self, batch: Vec<IncomingFrame>) -> Result<(), ()> {
        match self.tx.try_send(batch) {
            Ok(()) => Ok(()),
            Err(TrySendError::Disconnected(_)) => Err(()),
            Err(TrySendError::Full(batch)) => {
                let tx = self.tx.clone();
                tokio::task::spawn_blocking(move || tx.send(batch).map_err(|_| ())).await.map_err(|_| ())?
            }
        }
    }

    /// Whether the runner thread still runs.
    pub fn is_alive(&self) -> bool {
        self.alive.load(Ordering::Acquire)
    }
}

/// Starts the runner of `site_id` on a thread of its own.
pub fn spawn(
    site_id: String,
    source: Arc<dyn SiteSource>,
    changes: watch::Receiver<Generation>,
    config: RunnerConfig,
    out: mpsc::Sender<PipelineOutput>,
) -> RunnerHandle {
    let (tx, rx) = std::sync::mpsc::sync_channel(256);
    let alive = Arc::new(AtomicBool::new(true));
    let status = Arc::new(Mutex::new(RunnerStatus { state: "starting".into(), ..RunnerStatus::default() }));
    let runner = Runner {
        site_id: site_id.clone(),
        source,
        config,
        out,
        frame: None,
        pipeline: None,
        slots: Vec::new(),
        map: None,
        ids: ObjectIds::default(),
        emitted_until_us: None,
        fps: None,
        pending: Vec::new(),
        fallback: false,
        status: status.clone(),
        last_input: Instant::now(),
        smoothing: None,
        smooth_after_us: None,
    };
    let flag = alive.clone();
    let spawned = std::thread::Builder::new().name(format!("pipeline-{site_id}")).spawn(move || {
        runner.run(rx, changes);
        flag.store(false, Ordering::Release);
    });
    if let Err(e) = spawned {
        alive.store(false, Ordering::Release);
        set_state(&status, "stopped", Some(format!("cannot start the pipeline thread: {e}")));
    }
    RunnerHandle { tx, alive, status }
}

fn set_state(status: &Mutex<RunnerStatus>, state: &str, detail: Option<String>) {
    let mut s = status.lock().unwrap_or_else(|e| e.into_inner());
    s.state = state.to_string();
    s.detail = detail;
}

/// A camera as the pipeline numbers it.
struct Slot {
    id: String,
    name: String,
    revision: i64,
    retired: bool,
}

impl Slot {
    fn new(c: &LiveCamera) -> Slot {
        Slot { id: c.id.clone(), name: c.setup.name.clone(), revision: c.revision, retired: false }
    }
}

/// Frames kept while the frame rate is unknown, at most.
const FPS_PROBE_FRAMES: usize = 2_000;
/// Frames read from the log per page during a replay.
const REPLAY_PAGE: usize = 2_000;
/// A replayed object within this distance of a stored one of its class is that object.
const ADOPT_GATE_M: f64 = 1.0;

struct Runner {
    site_id: String,
    source: Arc<dyn SiteSource>,
    config: RunnerConfig,
    out: mpsc::Sender<PipelineOutput>,
    frame: Option<SiteFrame>,
    pipeline: Option<SitePipeline>,
    slots: Vec<Slot>,
    map: Option<LiveMap>,
    ids: ObjectIds,
    emitted_until_us: Option<i64>,
    fps: Option<f64>,
    pending: Vec<IncomingFrame>,
    /// No map yet, but every camera has a ground homography: the pipeline may start on those. Once
    /// it runs it keeps fusing (a camera added without ground clicks only places nothing).
    fallback: bool,
    status: Arc<Mutex<RunnerStatus>>,
    /// When the last frame came in (live or replayed).
    last_input: Instant,
    /// The history's smoother, with a smoothing lag and once the pipeline runs.
    smoothing: Option<Smoothing>,
    /// Steps up to here (µs) are not smoothed again: a replay's steps that were final before the stop.
    smooth_after_us: Option<i64>,
}

enum Stop {
    SiteGone,
    ServerStopping,
}

impl Runner {
    /// The thread's loop. It waits on a std channel with a timeout (the idle flush) and polls the
    /// change notices between batches, so nothing here needs the async runtime's timers: a runtime
    /// shutting down cannot pull the clock from under it.
    fn run(mut self, rx: std::sync::mpsc::Receiver<Vec<IncomingFrame>>, mut changes: watch::Receiver<Generation>) {
        let idle = Duration::from_secs_f64((self.config.reorder_window * 3.0).clamp(0.2, 2.0));
        let outcome = (|| -> Result<(), Stop> {
            self.reload()?;
            loop {
                if changes.has_changed().unwrap_or(false) {
                    changes.borrow_and_update();
                    self.reload()?;
                }
                match rx.recv_timeout(idle) {
                    Ok(batch) => {
                        for f in batch {
                            self.accept(f)?;
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => self.idle()?,
                    Err(RecvTimeoutError::Disconnected) => return Err(Stop::ServerStopping),
                }
            }
        })();
        let detail = match outcome {
            Err(Stop::SiteGone) => "the site was deleted",
            _ => "the server is stopping",
        };
        set_state(&self.status, "stopped", Some(detail.into()));
    }

    /// Brings cameras and map up to date; starts the pipeline (with a replay) once it can.
    fn reload(&mut self) -> Result<(), Stop> {
        match self.source.site(&self.site_id) {
            Ok(SiteState::Gone) => return Err(Stop::SiteGone),
            Ok(SiteState::NoOrigin) => {
                self.publish_status("waiting for a site origin", Some("give the site its WGS84 origin (PATCH /api/v1/sites/{id})".into()));
                return Ok(());
            }
            Ok(SiteState::Origin(origin)) => self.frame = SiteFrame::new(origin).ok(),
            Err(e) => {
                self.transient(e);
                if self.frame.is_none() {
                    return Ok(());
                }
            }
        }
        let cameras = match self.source.cameras(&self.site_id) {
            Ok(c) => c,
            Err(e) => {
                self.transient(e);
                return Ok(());
            }
        };
        let map = match self.source.map(&self.site_id) {
            Ok(m) => m,
            Err(e) => {
                self.transient(e);
                return Ok(());
            }
        };
        if map.is_some() {
            self.fallback = false;
        } else if self.map.is_none() {
            self.fallback = homography_fallback(&cameras);
        }
        match &mut self.pipeline {
            Some(p) => {
                if let Some(m) = &map
                    && self.map.as_ref().is_none_or(|old| old.version != m.version)
                {
                    p.set_map(m.surface.clone());
                    tracing::info!(site = %self.site_id, version = m.version, "pipeline uses the new map version");
                }
                if map.is_some() {
                    self.map = map;
                }
                sync_cameras(p, &mut self.slots, &cameras, &self.site_id);
                self.publish_status("running", None);
            }
            None => {
                self.map = map;
                self.slots = cameras
                    .iter()
                    .map(Slot::new)
                    .collect();
                self.start_when_ready(&cameras)?;
            }
        }
        Ok(())
    }

    fn transient(&self, e: String) {
        tracing::warn!(site = %self.site_id, error = %e, "pipeline cannot read the site; will retry on the next change or frame");
    }

    fn start_when_ready(&mut self, cameras: &[LiveCamera]) -> Result<(), Stop> {
        if self.map.is_none() && !homography_fallback(cameras) {
            self.publish_status(
                "waiting for a map",
                Some(
                    "register the site's clouds so it has a map, or give every camera 4 or more ground correspondences (its ground homography is used until there is a map); frames are kept and fused once it can"
                        .into(),
                ),
            );
            return Ok(());
        }
        if cameras.is_empty() {
            self.publish_status("waiting for cameras", Some("add a calibrated camera to the site".into()));
            return Ok(());
        }
        if self.fps.is_none() {
            // The rate comes from the stream: the log's first frames, or the live ones.
            self.pending.clear();
            self.publish_status("starting", Some("estimating the cameras' frame rate".into()));
        }
        self.replay()
    }

    fn build_pipeline(&mut self, fps: f64) -> Option<SitePipeline> {
        let mut config = self.config.pipeline_config(fps);
        // Live steps as before; the smoothed ones come as revisions (see the module docs).
        config.smoothing_lag = self.config.smoothing_lag;
        config.external_smoother = self.config.smoothing_lag.is_some();
        self.smoothing = self.config.smoothing_lag.and_then(|lag| Smoothing::start(&self.site_id, lag));
        let setups = self.source.cameras(&self.site_id).ok()?;
        self.slots = setups
            .iter()
            .map(Slot::new)
            .collect();
        if self.map.is_none() && !homography_fallback(&setups) {
            return None;
        }
        let surface = self.map.as_ref().map(|m| m.surface.clone());
        match SitePipeline::new(setups.into_iter().map(|c| c.setup).collect(), surface, config) {
            Ok(p) => Some(p),
            Err(e) => {
                self.publish_status("waiting for cameras", Some(format!("cannot start the pipeline: {e}")));
                None
            }
        }
    }

    /// Feeds the logged frames from the warm-up point on through the pipeline.
    fn replay(&mut self) -> Result<(), Stop> {
        let last = match self.source.last_stored_us(&self.site_id) {
            Ok(l) => l,
            Err(e) => {
                self.transient(e);
                return Ok(());
            }
        };
        self.emitted_until_us = last;
        self.smooth_after_us = last.zip(self.config.smoothing_lag).map(|(l, lag)| l - (2.0 * lag * 1e6) as i64);
        let from = last.map_or(i64::MIN, |l| l - (self.config.warmup * 1e6) as i64);
        self.publish_status("replaying", None);
        let mut cursor: Option<ReplayCursor> = None;
        let mut replayed = 0u64;
        loop {
            let page = match self.source.replay(&self.site_id, from, cursor.as_ref(), REPLAY_PAGE) {
                Ok(p) => p,
                Err(e) => {
                    self.transient(e);
                    break;
                }
            };
            let Some(tail) = page.last() else { break };
            cursor = Some(ReplayCursor { t_us: tail.t_us, camera_id: tail.camera_id.clone(), frame: tail.frame });
            let full = page.len() == REPLAY_PAGE;
            for logged in page {
                match sitetwin_tracking::io::jsonl::parse_all(&logged.line, "ingest log") {
                    Ok(mut frames) if frames.len() == 1 => {
                        let (_, mut frame) = frames.pop().expect("one frame");
                        frame.t = Some(logged.t_us as f64 / 1e6);
                        replayed += 1;
                        self.accept(IncomingFrame { camera_id: logged.camera_id, frame })?;
                    }
                    _ => {
                        tracing::warn!(site = %self.site_id, camera = %logged.camera_id, frame = logged.frame, "skipping an unreadable logged frame")
                    }
                }
            }
            if !full {
                break;
            }
        }
        self.flush()?;
        self.status.lock().unwrap_or_else(|e| e.into_inner()).replayed_frames += replayed;
        if replayed > 0 {
            tracing::info!(site = %self.site_id, frames = replayed, "replayed the ingest log");
        }
        let state = if self.pipeline.is_some() { "running" } else { "starting" };
        self.publish_status(state, None);
        Ok(())
    }

    /// One frame in: probes the frame rate until it is known, then fuses.
    fn accept(&mut self, f: IncomingFrame) -> Result<(), Stop> {
        self.last_input = Instant::now();
        if self.pipeline.is_none() && self.map.is_none() && !self.fallback {
            return Ok(()); // logged; fused by the replay once the map exists
        }
        if self.pipeline.is_none() {
            self.pending.push(f);
            let fps = estimate_fps(&self.pending).or((self.pending.len() >= FPS_PROBE_FRAMES).then_some(self.config.default_fps));
            let Some(fps) = fps else { return Ok(()) };
            self.fps = Some(fps);
            self.status.lock().unwrap_or_else(|e| e.into_inner()).fps = Some(fps);
            let Some(p) = self.build_pipeline(fps) else {
                self.pending.clear();
                return Ok(());
            };
            self.pipeline = Some(p);
            self.publish_status("running", None);
            tracing::info!(site = %self.site_id, fps, cameras = self.slots.len(), "pipeline started");
            let mut pending = std::mem::take(&mut self.pending);
            pending.sort_by(|a, b| a.frame.t.partial_cmp(&b.frame.t).unwrap_or(std::cmp::Ordering::Equal));
            for f in pending {
                self.fuse(f)?;
            }
            return Ok(());
        }
        self.fuse(f)
    }

    fn fuse(&mut self, f: IncomingFrame) -> Result<(), Stop> {
        let mut index = self.slots.iter().position(|s| s.id == f.camera_id);
        if index.is_none() {
            // A camera added after the last reload.
            self.reload()?;
            index = self.slots.iter().position(|s| s.id == f.camera_id);
        }
        let Some(index) = index else { return Ok(()) };
        let t = f.frame.t.unwrap_or_default();
        let Some(pipeline) = self.pipeline.as_mut() else {
            return Ok(());
        };
        if self.slots[index].retired {
            return Ok(());
        }
        let steps = match pipeline.push(CameraFrame { camera: index, frame: f.frame.frame, t, detections: f.frame.detections, motion: f.frame.motion }) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!(site = %self.site_id, error = %e, "frame refused by the pipeline");
                return Ok(());
            }
        };
        self.emit(steps)
    }

    /// No frame for a while: flush, and once the input has been quiet for the smoothing lag, store
    /// the held steps smoothed with what there is (see the module docs).
    fn idle(&mut self) -> Result<(), Stop> {
        self.flush()?;
        let Some(lag) = self.config.smoothing_lag else { return Ok(()) };
        if self.last_input.elapsed().as_secs_f64() < lag {
            return Ok(());
        }
        match &self.smoothing {
            Some(s) => {
                s.held();
                // Taken at the next look (the next idle tick at the latest).
                self.emit(Vec::new())
            }
            None => Ok(()),
        }
    }

    /// A pause in the input: fuse what the re-ordering window holds.
    fn flush(&mut self) -> Result<(), Stop> {
        let Some(p) = self.pipeline.as_mut() else {
            return Ok(());
        };
        match p.finish() {
            Ok(steps) => self.emit(steps),
            Err(e) => {
                tracing::warn!(site = %self.site_id, error = %e, "pipeline flush failed");
                Ok(())
            }
        }
    }

    fn emit(&mut self, steps: Vec<Step>) -> Result<(), Stop> {
        let Some(frame) = self.frame else {
            return Ok(());
        };
        let names: Vec<(String, String)> = self.slots.iter().map(|s| (s.id.clone(), s.name.clone())).collect();
        let version = self.map.as_ref().map(|m| m.version);
        for step in steps {
            let t_us = (step.t * 1e6).round() as i64;
            if let Some(until) = self.emitted_until_us
                && t_us <= until
            {
                if t_us == until {
                    self.adopt_stored_ids(&step, until);
                }
                continue;
            }
            let fused = fused_step(&self.site_id, &frame, version, &step, &names, &mut self.ids);
            self.emitted_until_us = Some(t_us);
            if self.out.blocking_send(PipelineOutput::Live(Arc::new(fused))).is_err() {
                return Err(Stop::ServerStopping);
            }
            let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
            s.steps += 1;
            s.last_t = Some(step.t);
        }
        // After the live steps, so a revision never reaches the store before the step it revises,
        // and after a replay's objects took their stored ids back.
        if let (Some(p), Some(s)) = (self.pipeline.as_mut(), &self.smoothing) {
            let mut input = p.take_smoother_input();
            if let Some(after) = self.smooth_after_us {
                input.steps.retain(|s| (s.t * 1e6).round() as i64 > after);
            }
            s.push(input);
        }
        let revisions = self.smoothing.as_ref().map(Smoothing::ready).unwrap_or_default();
        for step in revisions {
            let smoothed = smoothed_step(&self.site_id, &frame, version, &step, &names, &self.ids);
            let sent = smoothed.is_some();
            if let Some(smoothed) = smoothed
                && self.out.blocking_send(PipelineOutput::Smoothed(Arc::new(smoothed))).is_err()
            {
                return Err(Stop::ServerStopping);
            }
            let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
            s.smoothed_steps += u64::from(sent);
            s.smoothed_t = Some(s.smoothed_t.map_or(step.t, |t| t.max(step.t)));
        }
        if let Some(p) = &self.pipeline {
            let stats = p.stats();
            let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
            s.frames = stats.frames;
            s.late_frames = stats.late_frames;
        }
        Ok(())
    }

    /// The replay reached the newest stored step: its objects take the stored ids back.
    fn adopt_stored_ids(&mut self, step: &Step, t_us: i64) {
        match self.source.stored_at(&self.site_id, t_us) {
            Ok(stored) => {
                let n = self.ids.adopt(step, &stored, ADOPT_GATE_M);
                tracing::info!(site = %self.site_id, adopted = n, stored = stored.len(), "replayed objects took their stored ids back");
            }
            Err(e) => self.transient(e),
        }
    }

    fn publish_status(&self, state: &str, detail: Option<String>) {
        let cameras = match self.pipeline {
            Some(_) => self
                .slots
                .iter()
                .filter(|c| !c.retired)
                .map(|c| PipelineCamera { id: c.id.clone(), name: c.name.clone(), updated_at: crate::timestamps::rfc3339(c.revision) })
                .collect(),
            None => Vec::new(),
        };
        let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
        s.state = state.to_string();
        s.detail = detail;
        s.map_version = self.map.as_ref().map(|m| m.version);
        s.cameras = cameras;
    }
}

/// Whether the site's cameras can be fused on their ground homographies (before there is a map).
fn homography_fallback(cameras: &[LiveCamera]) -> bool {
    !cameras.is_empty() && cameras.iter().all(|c| c.setup.homography.is_some())
}

/// Cameras added, recalibrated or removed since the last look.
fn sync_cameras(pipeline: &mut SitePipeline, slots: &mut Vec<Slot>, cameras: &[LiveCamera], site_id: &str) {
    let by_id: HashMap<&str, &LiveCamera> = cameras.iter().map(|c| (c.id.as_str(), c)).collect();
    for (index, slot) in slots.iter_mut().enumerate() {
        match by_id.get(slot.id.as_str()) {
            Some(c) if c.revision != slot.revision || slot.retired => {
                if pipeline.replace_camera(index, c.setup.clone()).is_ok() {
                    slot.revision = c.revision;
                    slot.name = c.setup.name.clone();
                    slot.retired = false;
                    tracing::info!(site = %site_id, camera = %slot.name, "camera changed; its tracker starts afresh");
                }
            }
            Some(_) => {}
            None if !slot.retired => {
                // Unbinds its tracks; the slot stays so the indices of the others do not move.
                slot.retired = true;
                let _ = pipeline.reset_camera(index);
                tracing::info!(site = %site_id, camera = %slot.name, "camera removed from the pipeline");
            }
            None => {}
        }
    }
    for c in cameras {
        if !slots.iter().any(|s| s.id == c.id)
            && let Ok(_) = pipeline.add_camera(c.setup.clone())
        {
            slots.push(Slot::new(c));
            tracing::info!(site = %site_id, camera = %c.setup.name, "camera joined the pipeline");
        }
    }
}

/// The cameras' frame rate from their first frames: the median over cameras of Δframe / Δt between
/// a camera's first and last held frames, once some camera has held 5 frames over a positive span.
fn estimate_fps(frames: &[IncomingFrame]) -> Option<f64> {
    let mut spans: HashMap<&str, (u64, f64, u64, f64, usize)> = HashMap::new();
    for f in frames {
        let t = f.frame.t.unwrap_or_default();
        let e = spans.entry(f.camera_id.as_str()).or_insert((f.frame.frame, t, f.frame.frame, t, 0));
        if f.frame.frame < e.0 {
            (e.0, e.1) = (f.frame.frame, t);
        }
        if f.frame.frame > e.2 {
            (e.2, e.3) = (f.frame.frame, t);
        }
        e.4 += 1;
    }
    let mut rates: Vec<f64> = spans
        .values()
        .filter(|&&(f0, t0, f1, t1, n)| n >= 5 && f1 > f0 && t1 > t0)
        .map(|&(f0, t0, f1, t1, _)| (f1 - f0) as f64 / (t1 - t0))
        .filter(|r| r.is_finite() && *r > 0.05 && *r <= 240.0)
        .collect();
    if rates.is_empty() {
        return None;
    }
    rates.sort_by(f64::total_cmp);
    Some(rates[rates.len() / 2])
}
