//! The whole 3D stage for one site, camera frames in, fused objects out: per camera a BoT-SORT
//! tracker, each confirmed track's foot point back-projected onto the ground model, and one
//! [`Fusion`] store for all cameras, fed in timestamp order through a bounded re-ordering window.
//!
//! The same pipeline runs offline (`sitetwin fuse` pushes a whole file, then [`SitePipeline::finish`])
//! and live (a server pushes frames as they arrive). Output is a [`Step`] per distinct input
//! timestamp, or per tick of a fixed clock ([`Cadence`]): every object considered present then.
//!
//! Offline, [`PipelineConfig::smoothing_lag`] holds each step and gives it smoothed. Live, the
//! server needs both: the filtered step at once (its websocket) and the smoothed one once final
//! (its stored history). [`PipelineConfig::external_smoother`] keeps `push`/`finish` giving the
//! live steps and hands the smoother's input out ([`SitePipeline::take_smoother_input`]) for a
//! [`smoothing::StepSmoother`] run elsewhere: fed the same records and steps, it gives exactly what
//! `sitetwin fuse` would. Elsewhere, because its backward pass is a burst of work every half lag
//! that would hold up the live steps behind it.

pub mod frame_rate;
pub mod refine;
pub mod sightings;
pub mod smoothing;

use std::sync::Arc;

use crate::backproject::{backproject, BackprojectConfig, FootObservation, Ground};
use crate::camera::Camera;
use crate::detection::Detection;
use crate::error::{Result, TrackingError};
use crate::fusion::smoother::FilterRecord;
use crate::fusion::sync::ReorderBuffer;
use crate::fusion::{Fusion, FusionConfig, ObjectEstimate, Observation, LOW_FRAME_RATE};
use crate::gmc::Affine2;
use crate::homography::GroundHomography;
use crate::surface::SurfaceMap;
use crate::{Lifecycle, Tracker, TrackerConfig};

/// How positions are found on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Ray marching into the site map (default).
    Raymarch,
    /// The paper's baseline: a ground-plane homography per camera.
    Homography,
}

/// When a [`Step`] is emitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cadence {
    /// At each distinct input timestamp, carrying it.
    PerTimestamp,
    /// At `t = k · step`.
    Fixed(f64),
}

/// One camera of the site.
#[derive(Debug, Clone)]
pub struct CameraSetup {
    /// Its name (`id` in `cameras.json`).
    pub name: String,
    /// Calibrated model.
    pub camera: Camera,
    /// Its ground homography, for [`Method::Homography`].
    pub homography: Option<GroundHomography>,
    /// Its own tracker settings, when its detections score on another scale than the pipeline's
    /// tracker is set for (the server's YOLO detector vs an outside detector); `None`: the
    /// pipeline's.
    pub tracker: Option<TrackerConfig>,
}

/// One frame of one camera.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// Index into the pipeline's cameras.
    pub camera: usize,
    /// The camera's own frame number (gaps are fed to its tracker as empty frames).
    pub frame: u64,
    /// Timestamp, site clock, seconds.
    pub t: f64,
    /// The detections.
    pub detections: Vec<Detection>,
    /// Camera motion since this camera's previous frame ([`crate::io::FrameDetections::motion`]:
    /// measured by the server's video ingest), applied to its tracks before association.
    pub motion: Option<Affine2>,
}

/// Objects present at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Time, seconds.
    pub t: f64,
    /// The objects.
    pub objects: Vec<ObjectEstimate>,
}

/// What a [`smoothing::StepSmoother`] outside the pipeline takes ([`PipelineConfig::external_smoother`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SmootherInput {
    /// The fusion's recorded filter states, in order.
    pub records: Vec<FilterRecord>,
    /// The live steps, in order.
    pub steps: Vec<Step>,
}

/// Counters for reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PipelineStats {
    /// Frames processed.
    pub frames: u64,
    /// Frames that arrived after a later frame had been fused.
    pub late_frames: u64,
    /// Observations given to fusion.
    pub observations: u64,
    /// Of which degraded.
    pub degraded: u64,
    /// Confirmed tracks whose foot point could not be placed (ray left the map, no fallback).
    pub unplaced: u64,
    /// Frames dropped as repeats of frames already taken (same camera, no newer number or time).
    pub duplicates: u64,
}

/// One camera track's foot pixel at one frame, as the pipeline back-projected it; kept when
/// [`SitePipeline::record_feet`] is on, for refining the cameras' extrinsics from the people
/// several cameras saw ([`crate::calibration::from_people`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootRecord {
    /// Camera index.
    pub camera: usize,
    /// The camera tracker's track id.
    pub track: u64,
    /// Frame time, seconds.
    pub t: f64,
    /// Foot pixel (distorted image coordinates).
    pub pixel: [f64; 2],
    /// Its standard deviation, pixels (the larger axis of the foot's pixel covariance).
    pub std_px: f64,
    /// The foot came from the ankles or an uncut box bottom, and its ray met standable ground.
    pub clean: bool,
}

struct CameraStage {
    setup: CameraSetup,
    tracker: Tracker,
    last_frame: Option<u64>,
    last_t: f64,
    /// Newest frame number and time taken into the re-ordering window.
    pushed: Option<(u64, f64)>,
}

/// A camera whose frame number goes back while its time moves on past its newest frame by more than
/// this restarted (an older frame sent again keeps its old time).
const RESTART_AFTER_S: f64 = 1e-3;

/// With a fixed cadence, ticks are emitted at most this long after the newest input; a longer pause
/// skips the ticks in between (nothing would be present at them but fading predictions).
const MAX_TICK_FILL_S: f64 = 5.0;

/// Largest frame-number gap filled with empty frames (a camera that was off for longer simply
/// restarts its tracks' clock).
const MAX_GAP_FRAMES: u64 = 300;

/// See the module docs.
pub struct SitePipeline {
    cameras: Vec<CameraStage>,
    map: Option<Arc<SurfaceMap>>,
    method: Method,
    backproject: BackprojectConfig,
    fusion: Fusion,
    buffer: ReorderBuffer<CameraFrame>,
    in_order_cameras: bool,
    fuse_unconfirmed: bool,
    cadence: Cadence,
    pending_t: Option<f64>,
    next_tick: Option<i64>,
    last_input_t: Option<f64>,
    stats: PipelineStats,
    tracker: TrackerConfig,
    fps: f64,
    feet: Option<Vec<FootRecord>>,
    smoother: Option<smoothing::StepSmoother>,
    /// With [`PipelineConfig::external_smoother`]: what the smoother has not taken yet.
    smoother_input: Option<SmootherInput>,
    /// The observations of the frames stamped with one instant, not fused yet: synchronised
    /// cameras' frames are fused together ([`Fusion::update_instant`]).
    instant: Option<(f64, Vec<(usize, Vec<Observation>)>)>,
}

/// Everything a pipeline needs besides its cameras.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    /// Ground model.
    pub method: Method,
    /// Per-camera tracker.
    pub tracker: TrackerConfig,
    /// Cameras' frame rate (for the tracker's frame-based windows).
    pub fps: f64,
    /// Back-projection.
    pub backproject: BackprojectConfig,
    /// Fusion.
    pub fusion: FusionConfig,
    /// Re-ordering window, seconds of timestamps. Default in [`PipelineConfig::new`]: 0.2.
    pub latency: f64,
    /// Each camera's frames arrive in time order (one stream per camera, as a live server gets
    /// them): frames are released at the slowest active camera's watermark instead of a whole
    /// window behind the newest (see [`crate::fusion::sync`]). Off by default: a file read in any
    /// order needs the window.
    pub in_order_cameras: bool,
    /// Output cadence.
    pub cadence: Cadence,
    /// Offline: hold each step this many seconds and give its objects the states smoothed with the
    /// frames after it too ([`smoothing`]). `None` (the default, and what a live site needs): each
    /// step as soon as it is complete, from the frames up to it.
    pub smoothing_lag: Option<f64>,
    /// With `smoothing_lag`: [`SitePipeline::push`] and [`SitePipeline::finish`] return the live
    /// steps, as without it, and the smoother's input waits for [`SitePipeline::take_smoother_input`]
    /// (a live server smooths its stored history on another thread). Off by default.
    pub external_smoother: bool,
    /// Also fuse the boxes of camera tracks the tracker has not confirmed yet (a track's first box,
    /// and every box of a track it could not link to the next frame). Default in
    /// [`PipelineConfig::new`]: on below [`LOW_FRAME_RATE`] fps. There people move about a box width
    /// between frames, the tracker links few boxes and its confirmation throws away the rest
    /// (WILDTRACK at 2 Hz: 22 % of the boxes never reached fusion, which missed or lost people for
    /// it), while fusion's own confirmation (`confirm_hits` sightings, usually from several
    /// cameras at once) still keeps a lone false box from becoming an object. At video rates the
    /// tracker's confirmation is worth keeping: it is what filters one-frame false detections.
    pub fuse_unconfirmed: bool,
}

impl PipelineConfig {
    /// Defaults for cameras at `fps`.
    pub fn new(method: Method, fps: f64) -> Self {
        PipelineConfig {
            method,
            tracker: TrackerConfig::default(),
            fps,
            backproject: BackprojectConfig::default(),
            fusion: FusionConfig::default().for_frame_period(1.0 / fps),
            latency: 0.2,
            in_order_cameras: false,
            cadence: Cadence::PerTimestamp,
            smoothing_lag: None,
            external_smoother: false,
            fuse_unconfirmed: fps < LOW_FRAME_RATE,
        }
    }
}

impl SitePipeline {
    /// A pipeline over `cameras`. [`Method::Raymarch`] needs `map`; [`Method::Homography`] needs
    /// every camera's homography.
    pub fn new(cameras: Vec<CameraSetup>, map: Option<Arc<SurfaceMap>>, config: PipelineConfig) -> Result<SitePipeline> {
        if cameras.is_empty() {
            return Err(TrackingError::Input("no cameras".into()));
        }
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(TrackingError::Input(format!("frame rate {} must be a positive number", config.fps)));
        }
        if let Cadence::Fixed(s) = config.cadence
            && !(s.is_finite() && s > 0.0)
        {
            return Err(TrackingError::Input(format!("fixed step {s} must be a positive number of seconds")));
        }
        if let Some(lag) = config.smoothing_lag
            && !(lag.is_finite() && lag > 0.0)
        {
            return Err(TrackingError::Input(format!("smoothing lag {lag} must be a positive number of seconds")));
        }
        if config.external_smoother && config.smoothing_lag.is_none() {
            return Err(TrackingError::Input("an external smoother needs a smoothing lag: it smooths over that lag".into()));
        }
        match config.method {
            Method::Raymarch if map.is_none() => {
                // Until the site has a map, cameras fall back on their ground homographies.
                if let Some(c) = cameras.iter().find(|c| c.homography.is_none()) {
                    return Err(TrackingError::Input(format!(
                        "ray marching needs a site map, or a ground homography for every camera to fall back on until there is one (camera {:?} has none)",
                        c.name
                    )));
                }
            }
            Method::Homography => {
                if let Some(c) = cameras.iter().find(|c| c.homography.is_none()) {
                    return Err(TrackingError::Input(format!("camera {:?} has no ground homography", c.name)));
                }
            }
            _ => {}
        }
        let stages = cameras
            .into_iter()
            .map(|setup| {
                let tracker = Tracker::new(setup.tracker.clone().unwrap_or_else(|| config.tracker.clone()), config.fps)?;
                Ok(CameraStage { tracker, setup, last_frame: None, last_t: f64::NEG_INFINITY, pushed: None })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut fusion = Fusion::new(config.fusion)?;
        fusion.record_states(config.smoothing_lag.is_some());
        Ok(SitePipeline {
            cameras: stages,
            map,
            method: config.method,
            backproject: config.backproject,
            fusion,
            buffer: ReorderBuffer::new(config.latency),
            in_order_cameras: config.in_order_cameras,
            fuse_unconfirmed: config.fuse_unconfirmed,
            cadence: config.cadence,
            pending_t: None,
            next_tick: None,
            last_input_t: None,
            stats: PipelineStats::default(),
            tracker: config.tracker,
            fps: config.fps,
            feet: None,
            smoother: config.smoothing_lag.filter(|_| !config.external_smoother).map(smoothing::StepSmoother::new),
            smoother_input: config.external_smoother.then(SmootherInput::default),
            instant: None,
        })
    }

    /// A fresh tracker for a camera: its own settings or the pipeline's.
    fn tracker_for(&self, setup: &CameraSetup) -> Result<Tracker> {
        Tracker::new(setup.tracker.clone().unwrap_or_else(|| self.tracker.clone()), self.fps)
    }

    /// Adds a camera (a live site gains one); returns its index.
    pub fn add_camera(&mut self, setup: CameraSetup) -> Result<usize> {
        self.check_ground(&setup)?;
        let tracker = self.tracker_for(&setup)?;
        self.cameras.push(CameraStage { setup, tracker, last_frame: None, last_t: f64::NEG_INFINITY, pushed: None });
        Ok(self.cameras.len() - 1)
    }

    /// Replaces camera `index` (recalibrated): its tracker starts afresh and its tracks are unbound
    /// from the fused objects, which live on if other cameras see them.
    pub fn replace_camera(&mut self, index: usize, setup: CameraSetup) -> Result<()> {
        if index >= self.cameras.len() {
            return Err(TrackingError::Input(format!("camera index {index} of {}", self.cameras.len())));
        }
        self.check_ground(&setup)?;
        let tracker = self.tracker_for(&setup)?;
        // The held instant's observations were made under the old camera: fused as it was.
        self.fuse_instant();
        let old = std::mem::replace(&mut self.cameras[index], CameraStage { setup, tracker, last_frame: None, last_t: f64::NEG_INFINITY, pushed: None });
        let ended: Vec<u64> = old.tracker.tracks().map(|k| k.id()).collect();
        self.fusion.tracks_ended(index, &ended);
        Ok(())
    }

    /// Restarts camera `index`'s tracker with its current setup (the camera restarted, or it left
    /// the site and its tracks must be unbound).
    pub fn reset_camera(&mut self, index: usize) -> Result<()> {
        let setup = self.cameras.get(index).map(|c| c.setup.clone()).ok_or_else(|| TrackingError::Input(format!("camera index {index} of {}", self.cameras.len())))?;
        self.replace_camera(index, setup)
    }

    /// Swaps the site map (a new map version) for the frames that follow; a ray-marching pipeline
    /// started without one stops falling back on the homographies.
    pub fn set_map(&mut self, map: Arc<SurfaceMap>) {
        self.map = Some(map);
    }

    fn check_ground(&self, setup: &CameraSetup) -> Result<()> {
        if self.method == Method::Homography && setup.homography.is_none() {
            return Err(TrackingError::Input(format!("camera {:?} has no ground homography", setup.name)));
        }
        Ok(())
    }

    /// The last frame number processed for camera `index`.
    pub fn last_frame(&self, index: usize) -> Option<u64> {
        self.cameras.get(index).and_then(|c| c.last_frame)
    }

    /// Camera names, by index.
    pub fn camera_names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.setup.name.as_str()).collect()
    }

    /// Starts (or stops) keeping every back-projected foot pixel, for [`SitePipeline::take_feet`].
    pub fn record_feet(&mut self, on: bool) {
        self.feet = on.then(Vec::new);
    }

    /// The foot pixels kept since the last call.
    pub fn take_feet(&mut self) -> Vec<FootRecord> {
        self.feet.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Counters so far.
    pub fn stats(&self) -> PipelineStats {
        self.stats
    }

    /// The fusion store (for its counters).
    pub fn fusion(&self) -> &Fusion {
        &self.fusion
    }

    /// Adds a frame; returns the steps that are complete now. A frame for an unknown camera or with
    /// a bad timestamp is an error and changes nothing.
    pub fn push(&mut self, frame: CameraFrame) -> Result<Vec<Step>> {
        if frame.camera >= self.cameras.len() {
            return Err(TrackingError::Input(format!("frame for camera index {} of {}", frame.camera, self.cameras.len())));
        }
        let stage = &mut self.cameras[frame.camera];
        if let Some((newest, t)) = stage.pushed
            && frame.frame <= newest
            && frame.t <= t + RESTART_AFTER_S
        {
            // Sent twice (a client re-sending, or a frame both replayed and queued live): kept out
            // of the window, where it would only count as late.
            self.stats.duplicates += 1;
            return Ok(Vec::new());
        }
        let (camera, number, t) = (frame.camera, frame.frame, frame.t);
        let pushed = if self.in_order_cameras { self.buffer.push_from(camera, t, frame) } else { self.buffer.push(t, frame) };
        let Some(released) = pushed else {
            return Err(TrackingError::Input("frame timestamp is not a finite number".into()));
        };
        let stage = &mut self.cameras[camera];
        stage.pushed = Some((number, stage.pushed.map_or(t, |(_, newest)| newest.max(t))));
        let mut steps = Vec::new();
        for r in released {
            if r.late {
                self.stats.late_frames += 1;
            }
            self.process(r.item, r.late, &mut steps)?;
        }
        self.fuse_instant();
        if let (true, Cadence::Fixed(s)) = (self.in_order_cameras, self.cadence) {
            // Every camera has passed the watermark (or will next deliver after it): the ticks
            // before it are final now, without waiting for a frame after them.
            self.ticks_before(s, self.buffer.released_through(), &mut steps);
        }
        Ok(self.smooth(steps, false))
    }

    /// With [`PipelineConfig::external_smoother`], the records and live steps since the last call,
    /// for [`smoothing::StepSmoother::push`]; otherwise empty.
    pub fn take_smoother_input(&mut self) -> SmootherInput {
        self.smoother_input.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Passes new steps through the smoother: the smoothed steps that are final (all of them at
    /// `end`); or, for an external smoother, the steps themselves while they and the new records
    /// wait for it.
    fn smooth(&mut self, steps: Vec<Step>, end: bool) -> Vec<Step> {
        if let Some(input) = &mut self.smoother_input {
            input.records.extend(self.fusion.take_records());
            input.steps.extend(steps.iter().cloned());
            return steps;
        }
        let Some(smoother) = &mut self.smoother else { return steps };
        let records = self.fusion.take_records();
        if end { smoother.finish(records, steps) } else { smoother.push(records, steps) }
    }

    /// End of input, or a pause in it (a live site whose cameras went quiet): releases and processes
    /// what is held and emits the last step. Pushing more frames afterwards carries on; a frame older
    /// than what was released then counts as late.
    pub fn finish(&mut self) -> Result<Vec<Step>> {
        let mut steps = Vec::new();
        for r in self.buffer.flush() {
            self.process(r.item, false, &mut steps)?;
        }
        self.fuse_instant();
        if let (Cadence::PerTimestamp, Some(t)) = (self.cadence, self.pending_t.take()) {
            steps.push(self.step(t));
        }
        Ok(self.smooth(steps, true))
    }

    /// The objects present at `t`; a predicted object (no camera saw it lately) is kept on the
    /// terrain, since its coasting filter knows nothing of the pit edge it drifts over.
    fn step(&self, t: f64) -> Step {
        let mut objects = self.fusion.present(t);
        if let Some(map) = &self.map {
            for o in objects.iter_mut().filter(|o| o.predicted) {
                if let Some(g) = map.ground_height(o.position.x, o.position.y) {
                    o.position.z = g;
                }
            }
        }
        Step { t, objects }
    }

    fn process(&mut self, frame: CameraFrame, late: bool, steps: &mut Vec<Step>) -> Result<()> {
        let t = frame.t;
        if late || self.instant.as_ref().is_some_and(|(held, _)| *held != t) {
            self.fuse_instant();
        }
        if !late {
            match self.cadence {
                Cadence::PerTimestamp => {
                    if let Some(p) = self.pending_t
                        && p != t
                    {
                        steps.push(self.step(p));
                    }
                    self.pending_t = Some(t);
                }
                Cadence::Fixed(s) => {
                    if self.next_tick.is_none() {
                        self.next_tick = Some((t / s).ceil() as i64);
                    }
                    self.ticks_before(s, t, steps);
                }
            }
        }
        if !late {
            self.last_input_t = Some(self.last_input_t.map_or(t, |l| l.max(t)));
        }
        let observations = self.observe(&frame)?;
        self.stats.frames += 1;
        self.stats.observations += observations.len() as u64;
        self.stats.degraded += observations.iter().filter(|o| o.point.degraded.is_some()).count() as u64;
        match &mut self.instant {
            Some((_, frames)) => frames.push((frame.camera, observations)),
            None => self.instant = Some((t, vec![(frame.camera, observations)])),
        }
        if late {
            self.fuse_instant();
        }
        let ended: Vec<u64> = self.cameras[frame.camera].tracker.tracks().filter(|k| k.state() == Lifecycle::Removed).map(|k| k.id()).collect();
        self.fusion.tracks_ended(frame.camera, &ended);
        Ok(())
    }

    /// Fuses the held frames of one instant.
    fn fuse_instant(&mut self) {
        if let Some((t, frames)) = self.instant.take() {
            let frames: Vec<(usize, &[Observation])> = frames.iter().map(|(camera, observations)| (*camera, observations.as_slice())).collect();
            self.fusion.update_instant(t, &frames);
        }
    }

    /// Emits the fixed ticks before `t` not emitted yet. Ticks are k·s for integer k, not a running
    /// sum: on an epoch clock (t ≈ 1.7e9 s) adding s a thousand times drifts by tens of microseconds.
    fn ticks_before(&mut self, s: f64, t: f64, steps: &mut Vec<Step>) {
        let Some(mut k) = self.next_tick else { return };
        // After a pause in the input (cameras off for the night) the clock jumps: ticks are emitted
        // while objects could still be coasting, not for every tick of the gap.
        let fill_until = self.last_input_t.map_or(f64::INFINITY, |last| last + MAX_TICK_FILL_S);
        while (k as f64) * s < t {
            if (k as f64) * s > fill_until {
                k = (t / s).ceil() as i64;
                break;
            }
            steps.push(self.step(k as f64 * s));
            k += 1;
        }
        self.next_tick = Some(k);
    }

    /// Runs the camera's tracker on the frame and back-projects its confirmed, updated tracks.
    fn observe(&mut self, frame: &CameraFrame) -> Result<Vec<Observation>> {
        let stage = &self.cameras[frame.camera];
        if stage.last_frame.is_some_and(|last| frame.frame <= last) {
            if frame.t <= stage.last_t + RESTART_AFTER_S {
                // A repeated or older frame of this camera: its tracker cannot go back in time.
                return Ok(Vec::new());
            }
            // The frame count went back while time went on: the camera restarted. Decided here,
            // in time order, so frames it sent before the restart are still fused by the old tracker.
            self.reset_camera(frame.camera)?;
        }
        let stage = &mut self.cameras[frame.camera];
        if let Some(last) = stage.last_frame {
            for _ in 0..(frame.frame - last - 1).min(MAX_GAP_FRAMES) {
                stage.tracker.update(&[], None)?;
            }
        }
        stage.last_frame = Some(frame.frame);
        stage.last_t = stage.last_t.max(frame.t);
        stage.tracker.update(&frame.detections, frame.motion.as_ref())?;
        let now = stage.tracker.frame();
        let mut out = Vec::new();
        let fuse_unconfirmed = self.fuse_unconfirmed;
        let updated = stage.tracker.tracks().filter(|k| {
            k.last_frame() == now && (k.state() == Lifecycle::Confirmed || (fuse_unconfirmed && k.state() == Lifecycle::Tentative))
        });
        for track in updated {
            let class = track.class().unwrap_or("person");
            // This frame's own foot measurement, not the tracker's pixel-smoothed foot: the 3D
            // filter smooths with metric motion and real time steps, and smoothing twice lags
            // badly at low frame rates (WILDTRACK's 2 Hz).
            let det = Detection { bbox: track.detection_bbox(), keypoints: track.keypoints().map(|k| Box::new(*k)), ..Detection::default() };
            let (pixel, pixel_cov, source) = stage.tracker.config().foot.measure(&det);
            let obs = FootObservation { pixel, pixel_cov, source, bbox: det.bbox, keypoints: track.keypoints(), class };
            let ground = match (self.method, &self.map, &stage.setup.homography) {
                (Method::Homography, _, Some(h)) => Ground::Homography(h),
                (_, Some(m), _) => Ground::Map(m),
                // Ray marching before the site has a map: the ground plane the clicks give.
                (Method::Raymarch, None, Some(h)) => Ground::Homography(h),
                _ => continue,
            };
            let placed = backproject(&stage.setup.camera, ground, &obs, &self.backproject);
            if let Some(feet) = &mut self.feet {
                let std_px = pixel_cov.symmetric_eigenvalues().max().max(0.0).sqrt();
                let clean = placed.as_ref().is_some_and(|p| p.degraded.is_none());
                feet.push(FootRecord { camera: frame.camera, track: track.id(), t: frame.t, pixel, std_px, clean });
            }
            match placed {
                Some(point) => out.push(Observation { camera: frame.camera, track: track.id(), class: class.to_string(), point, embedding: track.feature().map(<[f32]>::to_vec) }),
                None => self.stats.unplaced += 1,
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Extrinsics, Intrinsics};
    use crate::detection::BBox;
    use nalgebra::Point3;

    /// One camera 20 m south of the origin, 8 m up, over a flat 60 m map; after an empty first frame
    /// (a track born in the first frame is confirmed at once), a box that jumps 1.5 box widths every
    /// frame and never comes back, so the camera's tracker can link none of them.
    fn observations_of_unlinkable_boxes(fps: f64) -> (bool, u64) {
        let intrinsics = Intrinsics { fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5, distortion: Distortion::default() };
        let extrinsics = Extrinsics::look_at(&Point3::new(0.0, -20.0, 8.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
        let setup = CameraSetup { name: "a".into(), camera: Camera::new(640, 360, intrinsics, extrinsics).unwrap(), homography: None, tracker: None };
        let points: Vec<Point3<f64>> = (-60..=60).flat_map(|i| (-60..=60).map(move |j| Point3::new(i as f64 * 0.5, j as f64 * 0.5, 0.0))).collect();
        let map = Arc::new(SurfaceMap::build(&points, Default::default()).unwrap());
        let config = PipelineConfig::new(Method::Raymarch, fps);
        let fuse_unconfirmed = config.fuse_unconfirmed;
        let mut pipeline = SitePipeline::new(vec![setup], Some(map), config).unwrap();
        for k in 0..=10u64 {
            let mut det = Detection::new(BBox::from_tlwh(-20.0 + 60.0 * k as f64, 120.0, 40.0, 60.0), 1.0);
            det.class = Some("person".into());
            let detections = if k == 0 { Vec::new() } else { vec![det] };
            pipeline.push(CameraFrame { camera: 0, frame: k, t: k as f64 / fps, detections, motion: None }).unwrap();
        }
        pipeline.finish().unwrap();
        (fuse_unconfirmed, pipeline.stats().observations)
    }

    /// One person walking across the camera of [`observations_of_unlinkable_boxes`] at 10 fps, its
    /// box jittered by a few pixels, through a pipeline set by `tune`; `pause_at`: frames after
    /// which the input pauses (a live server's idle flush, then the held steps smoothed with what
    /// there is). Returns the steps `push`/`finish` gave and, with an external smoother, what a
    /// [`smoothing::StepSmoother`] fed after each call gave.
    fn walk(tune: impl Fn(&mut PipelineConfig), pause_at: &[u64]) -> (Vec<Step>, Vec<Step>) {
        let intrinsics = Intrinsics { fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5, distortion: Distortion::default() };
        let extrinsics = Extrinsics::look_at(&Point3::new(0.0, -20.0, 8.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
        let setup = CameraSetup { name: "a".into(), camera: Camera::new(640, 360, intrinsics, extrinsics).unwrap(), homography: None, tracker: None };
        let points: Vec<Point3<f64>> = (-60..=60).flat_map(|i| (-60..=60).map(move |j| Point3::new(i as f64 * 0.5, j as f64 * 0.5, 0.0))).collect();
        let map = Arc::new(SurfaceMap::build(&points, Default::default()).unwrap());
        let mut config = PipelineConfig::new(Method::Raymarch, 10.0);
        tune(&mut config);
        let config_lag = config.smoothing_lag.filter(|_| config.external_smoother);
        let mut pipeline = SitePipeline::new(vec![setup], Some(map), config).unwrap();
        let (mut steps, mut revisions) = (Vec::new(), Vec::new());
        let mut smoother = config_lag.map(smoothing::StepSmoother::new);
        let mut feed = |pipeline: &mut SitePipeline, revisions: &mut Vec<Step>, pause: bool| {
            let Some(smoother) = smoother.as_mut() else { return };
            let input = pipeline.take_smoother_input();
            revisions.extend(smoother.push(input.records, input.steps));
            if pause {
                revisions.extend(smoother.provisional());
            }
        };
        for k in 0..80u64 {
            let jitter = [3.0, -2.0, -4.0, 1.0, 4.0, -1.0][k as usize % 6];
            let mut det = Detection::new(BBox::from_tlwh(200.0 + 3.0 * k as f64 + jitter, 148.0 - jitter, 16.0, 42.0), 1.0);
            det.class = Some("person".into());
            steps.extend(pipeline.push(CameraFrame { camera: 0, frame: k, t: k as f64 / 10.0, detections: vec![det], motion: None }).unwrap());
            let pause = pause_at.contains(&k);
            if pause {
                steps.extend(pipeline.finish().unwrap());
            }
            feed(&mut pipeline, &mut revisions, pause);
        }
        steps.extend(pipeline.finish().unwrap());
        feed(&mut pipeline, &mut revisions, true);
        (steps, revisions)
    }

    #[test]
    fn an_external_smoother_leaves_the_live_steps_alone_and_gives_the_offline_smoothed_steps() {
        let (live, none) = walk(|_| {}, &[]);
        assert!(none.is_empty(), "no smoother input unless asked for");
        assert!(live.iter().filter(|s| !s.objects.is_empty()).count() > 50, "the walker is fused: {} steps, {} with objects", live.len(), live.iter().filter(|s| !s.objects.is_empty()).count());
        let (offline, _) = walk(|c| c.smoothing_lag = Some(1.0), &[]);
        let revised = |c: &mut PipelineConfig| {
            c.smoothing_lag = Some(1.0);
            c.external_smoother = true;
        };
        let (same_live, revisions) = walk(revised, &[]);
        assert_eq!(same_live, live, "the live steps are those of a pipeline without revisions");
        assert_eq!(revisions, offline, "the revisions are the offline smoothed steps");
        assert!(offline.iter().zip(&live).any(|(s, l)| s.objects.iter().zip(&l.objects).any(|(a, b)| a.position != b.position)), "smoothing moved positions");

        // Pauses give the held steps early, smoothed with what there is; the later frames revise them
        // again, so the last revision of each step is (nearly) the offline one.
        let (paused_live, paused) = walk(revised, &[30, 31, 55]);
        assert_eq!(paused_live, live, "pauses change no live step (frames arrive in order)");
        assert!(paused.len() > offline.len(), "the pauses gave steps before they were final");
        let mut last: Vec<Step> = Vec::new();
        for r in paused {
            match last.iter_mut().find(|s| s.t == r.t) {
                Some(s) => *s = r,
                None => last.push(r),
            }
        }
        // Not bit for bit: a pause hands the smoother its records in other chunks, so a step may be
        // final with a few more or fewer frames after it than the lag.
        assert_eq!(last.iter().map(|s| s.t).collect::<Vec<_>>(), offline.iter().map(|s| s.t).collect::<Vec<_>>());
        let worst = last
            .iter()
            .zip(&offline)
            .flat_map(|(a, b)| a.objects.iter().zip(&b.objects).map(|(p, q)| (p.position - q.position).norm()))
            .fold(0.0, f64::max);
        eprintln!("paused run: final revisions within {worst:.2e} m of the offline smoothed steps");
        assert!(worst < 0.02, "a paused run's final revisions are within {worst} m of the offline ones");
    }

    #[test]
    fn below_the_low_frame_rate_every_box_reaches_fusion() {
        assert_eq!(observations_of_unlinkable_boxes(2.0), (true, 10), "at 2 fps each box is fused though no track was confirmed");
        assert_eq!(observations_of_unlinkable_boxes(10.0), (false, 0), "at 10 fps the tracker's confirmation filters lone boxes");
    }
}
