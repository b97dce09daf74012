//! `sitetwin fuse`'s first pass: refine the cameras' extrinsics from the people they saw together
//! ([`sitetwin_tracking::calibration::from_people`]), then fuse again with the refined cameras.
//!
//! Offline fusion sees the whole recording before it writes a line, so it can afford to run the
//! pipeline twice: once to learn which camera tracks were one person at which time, once for the
//! output. The first pass's positions are only used to start the solver; what moves a camera is
//! its feet's pixels against the other cameras' and its own clicks.

use std::collections::HashMap;
use std::sync::Arc;

use sitetwin_tracking::calibration::from_people::{JointCamera, JointOptions, refine_from_people};
use sitetwin_tracking::calibration::pose_difference;
use sitetwin_tracking::camera::{Camera, CameraRecord};
use sitetwin_tracking::io::FrameDetections;
use sitetwin_tracking::multiview::sightings::shared_sightings;
use sitetwin_tracking::multiview::{CameraFrame, CameraSetup, PipelineConfig, SitePipeline};
use sitetwin_tracking::surface::SurfaceMap;

use super::CliError;

/// Most sightings handed to the solver (its normal equations grow with their square).
const MAX_SIGHTINGS: usize = 400;

/// Runs the first pass over `lines` and replaces the extrinsics of every camera in `setups` that
/// the refinement moved; prints one line per camera on stderr.
pub fn refine(
    setups: &mut [CameraSetup],
    records: &[CameraRecord],
    map: &Arc<SurfaceMap>,
    config: &PipelineConfig,
    lines: &[(String, FrameDetections)],
    index: &HashMap<&str, usize>,
) -> Result<(), CliError> {
    let bad = |e: sitetwin_tracking::TrackingError| CliError::Failed(format!("extrinsics refinement: {e}"));
    let mut pipeline = SitePipeline::new(setups.to_vec(), Some(map.clone()), config.clone()).map_err(bad)?;
    pipeline.record_feet(true);
    let mut steps = Vec::new();
    for (name, f) in lines {
        let frame = CameraFrame {
            camera: index[name.as_str()],
            frame: f.frame,
            t: f.t.unwrap_or_default(),
            detections: f.detections.clone(),
            motion: f.motion,
        };
        steps.extend(pipeline.push(frame).map_err(bad)?);
    }
    steps.extend(pipeline.finish().map_err(bad)?);
    let feet = pipeline.take_feet();
    let sightings = shared_sightings(&steps, &feet, 1.5 / config.fps, MAX_SIGHTINGS);
    let joint: Vec<JointCamera> = setups
        .iter()
        .zip(records)
        .map(|(s, r)| JointCamera { intrinsics: s.camera.intrinsics, extrinsics: s.camera.extrinsics, clicks: &r.correspondences })
        .collect();
    let ground = |x: f64, y: f64| map.ground_height(x, y);
    let result = refine_from_people(&joint, &sightings, &ground, &JointOptions::default()).map_err(bad)?;
    for (setup, out) in setups.iter_mut().zip(&result.cameras) {
        let (rot, centre) = pose_difference(&out.extrinsics, &setup.camera.extrinsics);
        match &out.kept_because {
            None => {
                eprintln!(
                    "fuse: camera {:?} refined from {} shared sightings: moved {rot:.3}° / {centre:.3} m; clicks {:.2} → {:.2} px, feet {:.2} → {:.2} px",
                    setup.name, out.sightings, out.click_rmse_px.0, out.click_rmse_px.1, out.foot_rmse_px.0, out.foot_rmse_px.1
                );
                setup.camera = Camera::new(setup.camera.width, setup.camera.height, setup.camera.intrinsics, out.extrinsics).map_err(bad)?;
            }
            Some(why) => eprintln!("fuse: camera {:?} kept as calibrated: {why}", setup.name),
        }
    }
    Ok(())
}
