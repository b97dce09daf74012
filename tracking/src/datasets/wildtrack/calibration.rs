//! WILDTRACK's shipped calibration as our camera types: the `intrinsic_zero` camera matrices (for
//! the undistorted images the annotations refer to, so zero distortion) and the extrinsic
//! Rodrigues vector and translation, converted from centimetres to metres.

use std::path::Path;

use nalgebra::{Rotation3, Vector3};

use super::{CAMERAS, HEIGHT, WIDTH, read_text};
use crate::camera::{CameraRecord, Distortion, Extrinsics, Intrinsics};
use crate::error::{Result, TrackingError};
use super::xml::numbers;

/// WILDTRACK's world unit is the centimetre; ours the metre.
const METRES_PER_UNIT: f64 = 0.01;

/// The seven cameras' records (no correspondences yet), in view order.
pub(crate) fn read_cameras(dir: &Path) -> Result<Vec<CameraRecord>> {
    CAMERAS.iter().map(|name| read_camera(dir, name)).collect()
}

fn read_camera(dir: &Path, name: &str) -> Result<CameraRecord> {
    let intr_path = dir.join("calibrations/intrinsic_zero").join(format!("intr_{name}.xml"));
    let extr_path = dir.join("calibrations/extrinsic").join(format!("extr_{name}.xml"));
    let (intr, intr_name) = read_text(&intr_path)?;
    let (extr, extr_name) = read_text(&extr_path)?;
    let k = numbers(&intr, &["camera_matrix", "data"], 9, &intr_name)?;
    let rvec = numbers(&extr, &["rvec"], 3, &extr_name)?;
    let tvec = numbers(&extr, &["tvec"], 3, &extr_name)?;
    // Rodrigues: the rotation about the vector's axis by its length.
    let r = Rotation3::new(Vector3::new(rvec[0], rvec[1], rvec[2])).into_inner();
    let t = Vector3::new(tvec[0], tvec[1], tvec[2]) * METRES_PER_UNIT;
    let record = CameraRecord {
        id: name.to_string(),
        width: WIDTH,
        height: HEIGHT,
        intrinsics: Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5], distortion: Distortion::none() },
        extrinsics: Some(Extrinsics::new(&r, &t)),
        correspondences: Vec::new(),
        video: None,
    };
    if k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(TrackingError::Input(format!("{intr_name}: camera_matrix {k:?} is not [fx 0 cx; 0 fy cy; 0 0 1]")));
    }
    record.camera().map_err(|e| TrackingError::Input(format!("{intr_name}: {e}")))?;
    Ok(record)
}
