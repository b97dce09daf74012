//! `cameras.json` (DESIGN.md):
//! `{"cameras":[{"id","width","height","intrinsics":{fx,fy,cx,cy,distortion},"extrinsics":{rotation,translation},"correspondences":[{"pixel":[u,v],"site":[x,y,z]}]}]}`.
//! `extrinsics` or `correspondences` (≥ 4) may be omitted, not both; [`CamerasFile::parse`] checks
//! that and every value, so a calibrated [`Camera`] can be built from any record that has extrinsics.

use serde::{Deserialize, Serialize};

use super::model::{Camera, Extrinsics, Intrinsics};
use crate::error::{Result, TrackingError};

/// One pixel ↔ site-point pair, as clicked by a user (pixel) on the map (site).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Correspondence {
    /// Pixel `[u, v]`.
    pub pixel: [f64; 2],
    /// Site-frame point `[x, y, z]`, metres.
    pub site: [f64; 3],
}

/// One camera record of `cameras.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraRecord {
    /// Camera name, unique in the file.
    pub id: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Site → camera transform, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extrinsics: Option<Extrinsics>,
    /// Calibration correspondences.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correspondences: Vec<Correspondence>,
}

impl CameraRecord {
    /// The calibrated camera, when the record has extrinsics.
    pub fn camera(&self) -> Result<Option<Camera>> {
        match &self.extrinsics {
            None => Ok(None),
            Some(e) => Camera::new(self.width, self.height, self.intrinsics, *e)
                .map(Some)
                .map_err(|err| TrackingError::Input(format!("camera {:?}: {err}", self.id))),
        }
    }
}

/// The whole `cameras.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CamerasFile {
    /// The cameras.
    pub cameras: Vec<CameraRecord>,
}

impl CamerasFile {
    /// Parses and validates `cameras.json` text; `name` is used in messages.
    pub fn parse(text: &str, name: &str) -> Result<Self> {
        let file: CamerasFile = serde_json::from_str(text)
            .map_err(|e| TrackingError::parse(name, e.line(), e.to_string()))?;
        file.validate().map_err(|e| TrackingError::Input(format!("{name}: {e}")))?;
        Ok(file)
    }

    /// Checks ids are unique and non-empty, each camera has extrinsics or ≥ 4 correspondences, and
    /// every number is valid.
    pub fn validate(&self) -> Result<()> {
        let mut seen = std::collections::HashSet::new();
        for c in &self.cameras {
            if c.id.is_empty() || !seen.insert(c.id.as_str()) {
                return Err(TrackingError::Input(format!("camera id {:?} is empty or repeated", c.id)));
            }
            if c.extrinsics.is_none() && c.correspondences.len() < 4 {
                return Err(TrackingError::Input(format!(
                    "camera {:?} has no extrinsics and {} correspondences (at least 4 are needed)",
                    c.id,
                    c.correspondences.len()
                )));
            }
            if c.correspondences.iter().any(|k| !k.pixel.iter().chain(k.site.iter()).all(|v| v.is_finite())) {
                return Err(TrackingError::Input(format!("camera {:?} has a non-finite correspondence", c.id)));
            }
            // Builds the camera to check intrinsics/extrinsics (with a dummy pose when absent).
            let e = c.extrinsics.unwrap_or(Extrinsics { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation: [0.0; 3] });
            Camera::new(c.width, c.height, c.intrinsics, e).map_err(|err| TrackingError::Input(format!("camera {:?}: {err}", c.id)))?;
        }
        Ok(())
    }

    /// Pretty JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| String::from("{\"cameras\":[]}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"cameras":[{"id":"cam0","width":640,"height":360,
        "intrinsics":{"fx":500,"fy":500,"cx":319.5,"cy":179.5,"distortion":[-0.2,0.05,0,0,0]},
        "extrinsics":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation":[0,0,5]},
        "correspondences":[{"pixel":[10,20],"site":[1,2,3]}]}]}"#;

    #[test]
    fn parses_and_round_trips() {
        let f = CamerasFile::parse(GOOD, "c.json").unwrap();
        assert_eq!(f.cameras[0].intrinsics.distortion.0[0], -0.2);
        let again = CamerasFile::parse(&f.to_json(), "again").unwrap();
        assert_eq!(f, again);
        assert!(f.cameras[0].camera().unwrap().is_some());
    }

    #[test]
    fn refuses_missing_pose_and_too_few_points() {
        let no_pose = GOOD.replace(r#""extrinsics":{"rotation":[[1,0,0],[0,1,0],[0,0,1]],"translation":[0,0,5]},"#, "");
        let e = CamerasFile::parse(&no_pose, "c.json").unwrap_err().to_string();
        assert!(e.contains("at least 4"), "{e}");
        assert!(CamerasFile::parse(&GOOD.replace("\"fx\":500", "\"fx\":-1"), "c.json").is_err());
        assert!(CamerasFile::parse("{\"cameras\":[{}]}", "c.json").is_err());
    }
}
