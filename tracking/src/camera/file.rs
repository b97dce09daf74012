//! `cameras.json` (DESIGN.md):
//! `{"cameras":[{"id","width","height","intrinsics":{fx,fy,cx,cy,distortion},"extrinsics":{rotation,translation},"correspondences":[{"pixel":[u,v],"site":[x,y,z]}]}]}`.
//! `extrinsics` or `correspondences` (≥ 4) may be omitted, not both; [`CamerasFile::parse`] checks
//! that and every value, so a calibrated [`Camera`] can be built from any record that has extrinsics.
//! An optional `"video":{"url","motion_compensation"}` says the server detects on the camera's
//! images itself (issue #9) instead of being sent detections.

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
    /// Video the server runs its own detector on, when the camera sends images rather than
    /// detections.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video: Option<VideoSettings>,
}

/// Longest accepted stream URL.
pub const MAX_VIDEO_URL_LEN: usize = 2048;

/// How the server gets a camera's images and what it does with them before tracking.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct VideoSettings {
    /// `rtsp://…` (H.264) or `http://…` (MJPEG) the server pulls from; absent: the camera pushes
    /// JPEG frames to the server.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// The camera moves (PTZ, on a mast that sways, on a vehicle): estimate its motion from the
    /// images and let the tracker compensate it. Off for fixed cameras, where it only costs time.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub motion_compensation: bool,
}

impl VideoSettings {
    /// Checks the URL is one the server can pull (scheme, length, no white space or control
    /// characters); the network is only asked when the stream starts.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let Some(url) = &self.url else { return Ok(()) };
        if url.len() > MAX_VIDEO_URL_LEN {
            return Err(format!("the video url is {} characters long; at most {MAX_VIDEO_URL_LEN} are accepted", url.len()));
        }
        if url.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err("the video url must not contain white space or control characters".into());
        }
        let scheme = url.split_once("://").map(|(s, _)| s.to_ascii_lowercase());
        match scheme.as_deref() {
            Some("rtsp" | "http") if url.split_once("://").is_some_and(|(_, rest)| !rest.is_empty()) => Ok(()),
            Some("https") => Err("MJPEG over https is not read (no TLS client in the server): give the camera's http:// url, or put a TLS proxy on the camera's network".into()),
            _ => Err("the video url must start with rtsp:// (H.264 over RTSP) or http:// (MJPEG); leave it out to push JPEG frames".into()),
        }
    }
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
            if let Some(v) = &c.video {
                v.validate().map_err(|e| TrackingError::Input(format!("camera {:?}: {e}", c.id)))?;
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

    #[test]
    fn video_settings_round_trip_and_bad_urls_are_refused() {
        let with = |video: &str| GOOD.replacen(r#""id":"cam0","#, &format!(r#""id":"cam0","video":{video},"#), 1);
        let f = CamerasFile::parse(&with(r#"{"url":"rtsp://cam.local/1","motion_compensation":true}"#), "c.json").unwrap();
        let v = f.cameras[0].video.clone().unwrap();
        assert_eq!((v.url.as_deref(), v.motion_compensation), (Some("rtsp://cam.local/1"), true));
        assert_eq!(CamerasFile::parse(&f.to_json(), "again").unwrap(), f);
        assert!(CamerasFile::parse(&with("{}"), "c.json").unwrap().cameras[0].video.as_ref().unwrap().url.is_none());
        for bad in [r#"{"url":"https://cam/mjpg"}"#, r#"{"url":"ftp://x/y"}"#, r#"{"url":"rtsp://"}"#, r#"{"url":"rtsp://a b"}"#, r#"{"url":"cam.local"}"#, r#"{"fps":5}"#] {
            assert!(CamerasFile::parse(&with(bad), "c.json").is_err(), "{bad}");
        }
    }
}
