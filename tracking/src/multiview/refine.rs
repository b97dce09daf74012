//! Refining a site's camera poses from a recording: a first pass of the [`SitePipeline`] over the
//! frames, the moments two or more cameras saw one person's feet ([`super::sightings`]), and the
//! joint adjustment of the poses against those feet and each camera's clicks
//! ([`crate::calibration::from_people`]).
//!
//! This is the one entry point both `sitetwin fuse` (over a whole detections file) and the server
//! (over a window of its ingest log) call, so the two cannot drift apart. It only computes: what
//! to do with the refined poses — fuse again, or store them — is the caller's business, and so is
//! deciding whether too few sightings is an error ([`Refinement::sightings`] says how many there
//! were). The first pass's positions only start the solver; what moves a camera is its feet's
//! pixels against the other cameras' and its own clicks.

use std::sync::Arc;

use super::sightings::shared_sightings;
use super::{CameraFrame, CameraSetup, Method, PipelineConfig, SitePipeline};
use crate::calibration::from_people::{CameraOutcome, JointCamera, JointOptions, refine_from_people};
use crate::calibration::pose_difference;
use crate::camera::{Camera, Correspondence};
use crate::error::{Result, TrackingError};
use crate::surface::SurfaceMap;

/// Settings. `Default` gives the values below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOptions {
    /// The joint adjustment's settings (its `min_sightings`, default 30, is also the fewest shared
    /// sightings a camera needs to move).
    pub joint: JointOptions,
    /// Most sightings handed to the solver, evenly spread over the recording when there are more
    /// (its normal equations grow with their square). Default 400.
    pub max_sightings: usize,
    /// Largest time between the two frames a view's foot pixel is interpolated from, in frame
    /// periods. Default 1.5.
    pub max_gap_frames: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions { joint: JointOptions::default(), max_sightings: 400, max_gap_frames: 1.5 }
    }
}

/// What happened to one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRefinement {
    /// The adjustment's outcome: the extrinsics to use, whether they were refined, RMSEs before and
    /// after, and why the camera kept its pose when it did.
    pub outcome: CameraOutcome,
    /// Rotation between the starting and the resulting pose, degrees (0 when kept).
    pub moved_deg: f64,
    /// Distance between the starting and the resulting camera centre, metres (0 when kept).
    pub moved_m: f64,
}

/// The result of [`refine_extrinsics`].
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// Per camera, in the order of the setups given.
    pub cameras: Vec<CameraRefinement>,
    /// Frames the first pass took.
    pub frames: usize,
    /// Shared sightings handed to the adjustment.
    pub sightings: usize,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
}

impl Refinement {
    /// How many cameras were refined.
    pub fn refined(&self) -> usize {
        self.cameras.iter().filter(|c| c.outcome.refined).count()
    }

    /// Replaces the extrinsics of every refined camera in `setups` (the setups the refinement was
    /// computed for, in the same order).
    pub fn apply(&self, setups: &mut [CameraSetup]) -> Result<()> {
        if setups.len() != self.cameras.len() {
            return Err(TrackingError::Input(format!("refinement of {} cameras applied to {}", self.cameras.len(), setups.len())));
        }
        for (setup, c) in setups.iter_mut().zip(&self.cameras).filter(|(_, c)| c.outcome.refined) {
            setup.camera = Camera::new(setup.camera.width, setup.camera.height, setup.camera.intrinsics, c.outcome.extrinsics)?;
        }
        Ok(())
    }
}

/// Runs the first pass over `frames` (time order, `camera` indexing `setups`) and refines the poses
/// of `setups`; `clicks[i]` are camera `i`'s clicked correspondences (they hold the site frame:
/// a camera without 4 of them keeps its pose). The pipeline runs as `config` says, with ray
/// marching into `map` (the refinement needs the terrain).
pub fn refine_extrinsics(
    setups: &[CameraSetup],
    clicks: &[&[Correspondence]],
    map: &Arc<SurfaceMap>,
    config: &PipelineConfig,
    frames: impl IntoIterator<Item = CameraFrame>,
    options: &RefineOptions,
) -> Result<Refinement> {
    if clicks.len() != setups.len() {
        return Err(TrackingError::Input(format!("extrinsics refinement: {} cameras but clicks for {}", setups.len(), clicks.len())));
    }
    if config.method != Method::Raymarch {
        return Err(TrackingError::Input("extrinsics refinement needs ray marching into the map (the feet meet on its ground)".into()));
    }
    if !(options.max_sightings > 0 && options.max_gap_frames > 0.0) {
        return Err(TrackingError::Input("extrinsics refinement: max_sightings and max_gap_frames must be positive".into()));
    }
    let mut pipeline = SitePipeline::new(setups.to_vec(), Some(map.clone()), config.clone())?;
    pipeline.record_feet(true);
    let mut steps = Vec::new();
    let mut taken = 0usize;
    for frame in frames {
        taken += 1;
        steps.extend(pipeline.push(frame)?);
    }
    steps.extend(pipeline.finish()?);
    let feet = pipeline.take_feet();
    let sightings = shared_sightings(&steps, &feet, options.max_gap_frames / config.fps, options.max_sightings);
    let joint: Vec<JointCamera> = setups
        .iter()
        .zip(clicks)
        .map(|(s, clicks)| JointCamera { intrinsics: s.camera.intrinsics, extrinsics: s.camera.extrinsics, clicks })
        .collect();
    let ground = |x: f64, y: f64| map.ground_height(x, y);
    let result = refine_from_people(&joint, &sightings, &ground, &options.joint)?;
    let cameras = setups
        .iter()
        .zip(result.cameras)
        .map(|(setup, outcome)| {
            let (moved_deg, moved_m) = pose_difference(&outcome.extrinsics, &setup.camera.extrinsics);
            CameraRefinement { outcome, moved_deg, moved_m }
        })
        .collect();
    Ok(Refinement { cameras, frames: taken, sightings: sightings.len(), iterations: result.iterations })
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use super::*;
    use crate::camera::{Distortion, Extrinsics, Intrinsics};
    use crate::detection::Detection;

    fn setup(name: &str, eye: Point3<f64>) -> CameraSetup {
        let intrinsics = Intrinsics { fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5, distortion: Distortion::default() };
        let extrinsics = Extrinsics::look_at(&eye, &Point3::new(0.0, 0.0, 0.0)).unwrap();
        CameraSetup { name: name.into(), camera: Camera::new(640, 360, intrinsics, extrinsics).unwrap(), homography: None, tracker: None }
    }

    fn flat_map() -> Arc<SurfaceMap> {
        let mut points = Vec::new();
        for i in -60..=60 {
            for j in -60..=60 {
                points.push(Point3::new(i as f64 * 0.5, j as f64 * 0.5, 0.0));
            }
        }
        Arc::new(SurfaceMap::build(&points, Default::default()).unwrap())
    }

    #[test]
    fn frames_without_people_give_no_sightings_and_keep_every_pose() {
        let setups = vec![setup("a", Point3::new(0.0, -20.0, 8.0)), setup("b", Point3::new(20.0, 0.0, 8.0))];
        let clicks: Vec<&[Correspondence]> = vec![&[], &[]];
        let frames = (0..20u64).flat_map(|k| {
            (0..2).map(move |camera| CameraFrame { camera, frame: k, t: k as f64 * 0.1, detections: Vec::<Detection>::new(), motion: None })
        });
        let config = PipelineConfig::new(Method::Raymarch, 10.0);
        let r = refine_extrinsics(&setups, &clicks, &flat_map(), &config, frames, &RefineOptions::default()).unwrap();
        assert_eq!((r.frames, r.sightings, r.refined()), (40, 0, 0));
        for (c, s) in r.cameras.iter().zip(&setups) {
            assert!(!c.outcome.refined && c.outcome.kept_because.is_some());
            let (rot, centre) = pose_difference(&c.outcome.extrinsics, &s.camera.extrinsics);
            assert!(rot < 1e-9 && centre < 1e-9, "{rot}° {centre} m");
            assert!(c.moved_deg < 1e-9 && c.moved_m < 1e-9, "{c:?}");
        }
        let mut applied = setups.clone();
        r.apply(&mut applied).unwrap();
        assert!(pose_difference(&applied[1].camera.extrinsics, &setups[1].camera.extrinsics).0 < 1e-9);
        assert!(r.apply(&mut applied[..1]).is_err(), "a refinement of two cameras does not fit one");
    }

    #[test]
    fn refusals_name_the_problem() {
        let setups = vec![setup("a", Point3::new(0.0, -20.0, 8.0))];
        let map = flat_map();
        let config = PipelineConfig::new(Method::Raymarch, 10.0);
        let none = std::iter::empty::<CameraFrame>;
        let e = refine_extrinsics(&setups, &[], &map, &config, none(), &RefineOptions::default()).unwrap_err();
        assert!(e.to_string().contains("clicks for 0"), "{e}");
        let homography = PipelineConfig::new(Method::Homography, 10.0);
        let e = refine_extrinsics(&setups, &[&[]], &map, &homography, none(), &RefineOptions::default()).unwrap_err();
        assert!(e.to_string().contains("ray marching"), "{e}");
        let zero = RefineOptions { max_sightings: 0, ..RefineOptions::default() };
        assert!(refine_extrinsics(&setups, &[&[]], &map, &config, none(), &zero).is_err());
    }
}
