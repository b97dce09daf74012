//! Refining a site's stored camera poses from the people its cameras saw together (issue #6): the
//! live counterpart of what `sitetwin fuse` does before it fuses.
//!
//! The input is a window of the site's ingest log (the newest `window_s` seconds of logged frames,
//! by the site clock, so a site whose cameras stopped an hour ago can still be refined from its last
//! minutes). A first pass with the live pipeline's settings (but a step at each input timestamp, see
//! [`first_pass`]) runs over it on a blocking thread —
//! never on the executor, and beside, not inside, the site's live runner, which keeps fusing — and
//! [`refine_extrinsics`] adjusts the poses. A camera the adjustment moved gets its new extrinsics
//! stored with a report that says so (`source: refinement`); its entry, clicks and intrinsics stay.
//! The live runner then picks the camera up by its new update time, as it does any recalibration.
//!
//! **Concurrency.** One refinement per site at a time (a second is refused as busy: it would read
//! the same frames and race the first's writes). A camera edited while the first pass ran must not
//! get a pose computed from its old one: each write is conditional on the camera's update time
//! being the one the refinement started from ([`cameras::replace_pose`]), and a camera that changed
//! is reported as not stored.
//!
//! **Automatically.** `sitetwin serve --refine-extrinsics-every DURATION` runs the same for every
//! site with new logged frames at that period ([`CameraRefiner::spawn_periodic`]); off by default.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;
use sitetwin_tracking::calibration::CalibrationOptions;
use sitetwin_tracking::camera::Camera;
use sitetwin_tracking::multiview::frame_rate::estimate_fps;
use sitetwin_tracking::multiview::refine::{CameraRefinement, RefineOptions, Refinement, refine_extrinsics};
use sitetwin_tracking::multiview::{Cadence, CameraFrame};
use utoipa::ToSchema;

use super::Changes;
use super::camera_setup::{CalibrationReport, PoseRefinement, reprojection_report};
use crate::ingest::RunnerConfig;
use crate::ingest::store_source::live_camera;
use crate::map::SiteMaps;
use crate::storage::cameras::{self, CameraRow};
use crate::storage::ingest::{self, LoggedFrame, ReplayCursor};
use crate::storage::{Db, StorageError};
use crate::timestamps::{now_micros, rfc3339};

/// Window used when the request names none, seconds.
pub const DEFAULT_WINDOW_S: f64 = 600.0;
/// Longest window, seconds (the first pass runs the pipeline over all of it).
pub const MAX_WINDOW_S: f64 = 3600.0;
/// Most frames a window may hold (they are read into memory for the first pass).
pub const MAX_FRAMES: usize = 200_000;
/// Frames read from the log per query.
const PAGE: usize = 5_000;
/// A refined pose that moved less than this (degrees, and metres for the centre) is not stored:
/// storing restarts the camera's tracker in the live pipeline, which such a move does not pay for.
pub const MIN_MOVE: f64 = 0.01;

/// Why a refinement was not done. Each message says what to do.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    /// Another refinement of the site is running.
    #[error("a refinement of site `{0}` is already running; try again when it has finished")]
    Busy(String),
    /// The site has no map (the feet meet on its ground).
    #[error("site `{0}` has no map yet: the refinement needs its ground; register its clouds or POST /api/v1/sites/{0}/map first")]
    NoMap(String),
    /// Fewer than two cameras: nothing is seen twice.
    #[error("the refinement needs 2 or more cameras that see the same people; site `{site}` has {found}")]
    TooFewCameras {
        /// The site.
        site: String,
        /// Its cameras.
        found: usize,
    },
    /// No logged frame of the site's cameras in the window.
    #[error("no logged frames of site `{site}`'s cameras in the last {window_s} s of its log; stream detections first")]
    EmptyWindow {
        /// The site.
        site: String,
        /// The window, seconds.
        window_s: f64,
    },
    /// The window holds more frames than a refinement reads.
    #[error("the last {window_s} s of the log hold more than {max} frames; give a shorter window_s")]
    TooManyFrames {
        /// The window, seconds.
        window_s: f64,
        /// The limit.
        max: usize,
    },
    /// Too few moments when two cameras saw one person.
    #[error(
        "{found} shared sightings (a person's feet seen by 2 or more cameras at once) in {frames} frames of the last {window_s} s; \
         a camera needs {needed} to be refined: give a longer window_s or wait for more people in view of several cameras"
    )]
    TooFewSightings {
        /// Sightings found.
        found: usize,
        /// Sightings a camera needs.
        needed: usize,
        /// Frames in the window.
        frames: usize,
        /// The window, seconds.
        window_s: f64,
    },
    /// Reading or writing storage failed.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// Our fault (the map could not be loaded, the first pass failed).
    #[error("{0}")]
    Failed(String),
}

/// What to refine from, and whether to store.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineRequest {
    /// Seconds of the newest logged frames to use, in (0, [`MAX_WINDOW_S`]].
    pub window_s: f64,
    /// Report only; store nothing.
    pub dry_run: bool,
}

impl RefineRequest {
    /// A request; `Err` says which value is out of range.
    pub fn new(window_s: Option<f64>, dry_run: bool) -> Result<RefineRequest, String> {
        let window_s = window_s.unwrap_or(DEFAULT_WINDOW_S);
        if !(window_s > 0.0 && window_s <= MAX_WINDOW_S) {
            return Err(format!("window_s {window_s} must be more than 0 and at most {MAX_WINDOW_S} seconds"));
        }
        Ok(RefineRequest { window_s, dry_run })
    }
}

/// The result of a site's refinement.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SiteRefinement {
    /// The site.
    pub site_id: String,
    /// Whether this was a dry run (nothing stored).
    pub dry_run: bool,
    /// First and last logged frame time of the window, seconds (site clock).
    pub window: [f64; 2],
    /// Frames the first pass fused.
    pub frames: usize,
    /// Frame rate the first pass assumed (estimated from the frames).
    pub fps: f64,
    /// Shared sightings found (at most 400 are used, spread over the window).
    pub sightings: usize,
    /// Sightings a camera needs to be refined.
    pub needed_sightings: usize,
    /// Solver iterations.
    pub iterations: usize,
    /// Per camera, oldest first.
    pub cameras: Vec<CameraRefinementResult>,
}

/// What the refinement did to one camera.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CameraRefinementResult {
    /// Camera id.
    pub id: String,
    /// Camera name.
    pub name: String,
    /// Whether the adjustment moved it (its refined pose explains its clicks and the feet better).
    pub refined: bool,
    /// Whether the new pose was stored (refined, not a dry run, and not edited meanwhile).
    pub stored: bool,
    /// Why it kept its pose, when it did.
    pub kept_because: Option<String>,
    /// Why a refined pose was not stored, when it was not.
    pub not_stored_because: Option<String>,
    /// Shared sightings with a view from this camera.
    pub sightings: usize,
    /// Rotation from the pose in force, degrees.
    pub moved_deg: f64,
    /// Distance of the camera centre from the one in force, metres.
    pub moved_m: f64,
    /// Clicks' reprojection RMSE before and after, pixels (`null`: a click does not project).
    pub click_rmse_px: [Option<f64>; 2],
    /// Feet's reprojection RMSE before and after, pixels (`null`: no foot views).
    pub foot_rmse_px: [Option<f64>; 2],
    /// The camera's new `updated_at` (RFC 3339), when stored.
    pub updated_at: Option<String>,
}

/// The refinement service (one per server, shared through `AppState`).
pub struct CameraRefiner {
    db: Db,
    maps: Arc<SiteMaps>,
    changes: Arc<Changes>,
    pipeline: RunnerConfig,
    options: RefineOptions,
    running: SiteClaims,
}

impl std::fmt::Debug for CameraRefiner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraRefiner").field("options", &self.options).finish_non_exhaustive()
    }
}

/// The sites with a refinement running.
#[derive(Debug, Default)]
struct SiteClaims(Mutex<HashSet<String>>);

/// Holds a site's refinement slot; frees it when dropped (also when the request is abandoned).
struct Claim<'a> {
    claims: &'a SiteClaims,
    site_id: String,
}

impl SiteClaims {
    /// The slot of `site_id`, unless it is taken.
    fn claim(&self, site_id: &str) -> Option<Claim<'_>> {
        let mut running = self.0.lock().unwrap_or_else(|e| e.into_inner());
        running.insert(site_id.to_string()).then(|| Claim { claims: self, site_id: site_id.to_string() })
    }
}

impl Drop for Claim<'_> {
    fn drop(&mut self) {
        self.claims.0.lock().unwrap_or_else(|e| e.into_inner()).remove(&self.site_id);
    }
}

impl CameraRefiner {
    /// The service; its first pass fuses with the live pipelines' settings `pipeline`, and stored
    /// poses are announced on `changes`.
    pub fn new(db: Db, maps: Arc<SiteMaps>, changes: Arc<Changes>, pipeline: RunnerConfig) -> Arc<CameraRefiner> {
        Arc::new(CameraRefiner { db, maps, changes, pipeline, options: RefineOptions::default(), running: SiteClaims::default() })
    }

    /// Refines the cameras of `site_id` (which must exist) from its log; see the module docs.
    pub async fn refine(&self, site_id: &str, request: RefineRequest) -> Result<SiteRefinement, RefineError> {
        let _claim = self.running.claim(site_id).ok_or_else(|| RefineError::Busy(site_id.to_string()))?;
        let rows = cameras::list_for_site(&self.db, site_id).await?;
        if rows.len() < 2 {
            return Err(RefineError::TooFewCameras { site: site_id.to_string(), found: rows.len() });
        }
        let map = self.maps.surface(&self.db, site_id).await.map_err(RefineError::Failed)?.ok_or_else(|| RefineError::NoMap(site_id.to_string()))?;
        let empty = || RefineError::EmptyWindow { site: site_id.to_string(), window_s: request.window_s };
        let newest = ingest::newest_frame_us(&self.db, site_id).await?.ok_or_else(empty)?;
        let logged = self.window(site_id, newest - (request.window_s * 1e6).round() as i64, request.window_s).await?;
        let window = [logged.first().map_or(0.0, |f| f.t_us as f64 / 1e6), newest as f64 / 1e6];

        let (pipeline, options) = (self.pipeline.clone(), self.options);
        let first_pass = {
            let rows = rows.clone();
            tokio::task::spawn_blocking(move || first_pass(&rows, logged, &map.surface, &pipeline, &options))
        };
        let (refinement, fps) = first_pass.await.map_err(|e| RefineError::Failed(format!("the refinement crashed: {e}")))??;
        if refinement.frames == 0 {
            return Err(empty());
        }
        let needed = self.options.joint.min_sightings;
        if refinement.sightings < needed {
            return Err(RefineError::TooFewSightings { found: refinement.sightings, needed, frames: refinement.frames, window_s: request.window_s });
        }

        let mut results = Vec::with_capacity(rows.len());
        let mut failure = None;
        for (row, c) in rows.iter().zip(&refinement.cameras) {
            let mut result = camera_result(row, c);
            if c.outcome.refined {
                if request.dry_run {
                    result.not_stored_because = Some("dry run".into());
                } else if c.moved_deg < MIN_MOVE && c.moved_m < MIN_MOVE {
                    result.not_stored_because =
                        Some(format!("moved less than {MIN_MOVE}° and {MIN_MOVE} m: not worth restarting its tracker in the live pipeline"));
                } else if let Err(e) = self.store(row, c, window, &mut result).await {
                    failure = Some(e);
                    break;
                }
            }
            results.push(result);
        }
        // Poses stored before a failure are in force: the live pipeline must hear of them either way.
        if results.iter().any(|r| r.stored) {
            self.changes.cameras_changed(site_id);
        }
        if let Some(e) = failure {
            return Err(e);
        }
        tracing::info!(site = %site_id, frames = refinement.frames, sightings = refinement.sightings, refined = refinement.refined(),
            stored = results.iter().filter(|r| r.stored).count(), dry_run = request.dry_run, "refined the cameras' extrinsics from shared sightings");
        Ok(SiteRefinement {
            site_id: site_id.to_string(),
            dry_run: request.dry_run,
            window,
            frames: refinement.frames,
            fps,
            sightings: refinement.sightings,
            needed_sightings: needed,
            iterations: refinement.iterations,
            cameras: results,
        })
    }

    /// Refines every site with logged frames every `every`, as `sitetwin serve
    /// --refine-extrinsics-every` asks, until the runtime stops. A site is refined again only once
    /// it has logged newer frames than at its last turn (the same frames would give the same
    /// answer); a site not ready for it (no map, too few sightings, …) is skipped quietly.
    pub fn spawn_periodic(self: &Arc<Self>, every: Duration) {
        let refiner = self.clone();
        tokio::spawn(async move {
            let mut last_seen: HashMap<String, i64> = HashMap::new();
            loop {
                tokio::time::sleep(every).await;
                let sites = match ingest::sites_with_frames(&refiner.db).await {
                    Ok(s) => s,
                    Err(e) => {
                        tracing::warn!(error = %e, "periodic extrinsics refinement cannot list the sites; will try again");
                        continue;
                    }
                };
                for (site_id, newest_us) in sites {
                    if last_seen.get(&site_id).is_some_and(|&seen| seen >= newest_us) {
                        continue;
                    }
                    last_seen.insert(site_id.clone(), newest_us);
                    let request = RefineRequest { window_s: DEFAULT_WINDOW_S, dry_run: false };
                    match refiner.refine(&site_id, request).await {
                        Ok(_) => {}
                        Err(e @ (RefineError::Storage(_) | RefineError::Failed(_))) => {
                            tracing::warn!(site = %site_id, error = %e, "periodic extrinsics refinement failed")
                        }
                        Err(e) => tracing::debug!(site = %site_id, reason = %e, "periodic extrinsics refinement skipped the site"),
                    }
                }
            }
        });
    }

    /// The logged frames of `site_id` from `from_us` on, in time order.
    async fn window(&self, site_id: &str, from_us: i64, window_s: f64) -> Result<Vec<LoggedFrame>, RefineError> {
        let mut frames: Vec<LoggedFrame> = Vec::new();
        loop {
            let after = frames.last().map(|f| ReplayCursor { t_us: f.t_us, camera_id: f.camera_id.clone(), frame: f.frame });
            let page = ingest::replay_page(&self.db, site_id, from_us, after.as_ref(), PAGE).await?;
            let full = page.len() == PAGE;
            frames.extend(page);
            if frames.len() > MAX_FRAMES {
                return Err(RefineError::TooManyFrames { window_s, max: MAX_FRAMES });
            }
            if !full {
                return Ok(frames);
            }
        }
    }

    /// Stores a refined pose unless the camera changed since it was read.
    async fn store(&self, row: &CameraRow, c: &CameraRefinement, window: [f64; 2], result: &mut CameraRefinementResult) -> Result<(), RefineError> {
        let camera = Camera::new(row.record.width, row.record.height, row.intrinsics, c.outcome.extrinsics)
            .map_err(|e| RefineError::Failed(format!("camera {}: refined model is invalid: {e}", row.id)))?;
        let options = CalibrationOptions::default().with_ransac_threshold_px(row.report.inlier_threshold_px);
        let updated_us = now_micros().max(row.updated_us + 1);
        let report = CalibrationReport {
            source: "refinement".into(),
            ground: row.report.ground.clone(),
            refinement: Some(PoseRefinement {
                refined_at: rfc3339(updated_us),
                previous_source: row.report.source.clone(),
                window,
                sightings: c.outcome.sightings,
                moved_deg: c.moved_deg,
                moved_m: c.moved_m,
                click_rmse_px: [c.outcome.click_rmse_px.0, c.outcome.click_rmse_px.1],
                foot_rmse_px: [c.outcome.foot_rmse_px.0, c.outcome.foot_rmse_px.1],
            }),
            ..reprojection_report(&camera, &row.record.correspondences, &options)
        };
        if cameras::replace_pose(&self.db, &row.id, row.updated_us, &c.outcome.extrinsics, &report, updated_us).await? {
            result.stored = true;
            result.updated_at = Some(rfc3339(updated_us));
        } else {
            result.not_stored_because = Some("the camera was edited or deleted while the refinement ran; run it again".into());
        }
        Ok(())
    }
}

/// Parses the window's frames and runs [`refine_extrinsics`] over them (blocking); also returns the
/// frame rate assumed. Frames of cameras not in `rows` (deleted since) and unreadable lines are
/// skipped, as the live runner skips them.
fn first_pass(
    rows: &[CameraRow],
    logged: Vec<LoggedFrame>,
    map: &Arc<sitetwin_tracking::surface::SurfaceMap>,
    pipeline: &RunnerConfig,
    options: &RefineOptions,
) -> Result<(Refinement, f64), RefineError> {
    let index: HashMap<&str, usize> = rows.iter().enumerate().map(|(i, r)| (r.id.as_str(), i)).collect();
    let frames: Vec<CameraFrame> = logged
        .iter()
        .filter_map(|l| {
            let camera = *index.get(l.camera_id.as_str())?;
            let mut parsed = sitetwin_tracking::io::jsonl::parse_all(&l.line, "ingest log").ok()?;
            let (_, f) = parsed.pop().filter(|_| parsed.is_empty())?;
            Some(CameraFrame { camera, frame: f.frame, t: l.t_us as f64 / 1e6, detections: f.detections, motion: f.motion })
        })
        .collect();
    drop(logged);
    let fps = estimate_fps(frames.iter().map(|f| (f.camera, f.frame, f.t))).unwrap_or(pipeline.default_fps);
    let setups: Vec<_> = rows.iter().map(|r| live_camera(r.clone()).setup).collect();
    let clicks: Vec<_> = rows.iter().map(|r| r.record.correspondences.as_slice()).collect();
    // Sightings are taken at the fusion steps, each view's foot pixel interpolated to the step's
    // time: steps at the input timestamps put one view of each on a real frame, where the live
    // pipeline's fixed ticks interpolate them all. On the synthetic site (one camera tilted 0.5°)
    // that took its error to 0.23° in 8 iterations, against 0.38° at the iteration limit with ticks.
    let mut config = pipeline.pipeline_config(fps);
    config.cadence = Cadence::PerTimestamp;
    let refinement =
        refine_extrinsics(&setups, &clicks, map, &config, frames, options).map_err(|e| RefineError::Failed(format!("extrinsics refinement: {e}")))?;
    Ok((refinement, fps))
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn camera_result(row: &CameraRow, c: &CameraRefinement) -> CameraRefinementResult {
    let o = &c.outcome;
    CameraRefinementResult {
        id: row.id.clone(),
        name: row.name.clone(),
        refined: o.refined,
        stored: false,
        kept_because: o.kept_because.clone(),
        not_stored_because: None,
        sightings: o.sightings,
        moved_deg: c.moved_deg,
        moved_m: c.moved_m,
        click_rmse_px: [finite(o.click_rmse_px.0), finite(o.click_rmse_px.1)],
        foot_rmse_px: [finite(o.foot_rmse_px.0), finite(o.foot_rmse_px.1)],
        updated_at: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_refinement_per_site_at_a_time() {
        let claims = SiteClaims::default();
        let a = claims.claim("site_a").expect("free");
        assert!(claims.claim("site_a").is_none(), "taken while the first runs");
        let b = claims.claim("site_b");
        assert!(b.is_some(), "other sites are independent");
        drop(a);
        assert!(claims.claim("site_a").is_some(), "free again once the first is done");
    }

    #[test]
    fn window_defaults_and_bounds() {
        assert_eq!(RefineRequest::new(None, false).unwrap().window_s, DEFAULT_WINDOW_S);
        assert_eq!(RefineRequest::new(Some(MAX_WINDOW_S), true).unwrap(), RefineRequest { window_s: MAX_WINDOW_S, dry_run: true });
        for bad in [0.0, -5.0, MAX_WINDOW_S + 1.0, f64::NAN] {
            let e = RefineRequest::new(Some(bad), false).unwrap_err();
            assert!(e.contains("window_s"), "{e}");
        }
    }
}
