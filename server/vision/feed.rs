//! One camera's images on their way to the tracker: newest-wins slot → detector → camera-motion
//! estimate → a detection line → the ingest, exactly as if the camera had sent that line itself.
//!
//! Going through the ingest (rather than straight into the site's pipeline) is deliberate: the line
//! is logged before it is acknowledged, so a restart replays what the detector saw, and the
//! pipeline, the watermark across cameras and the duplicate check treat a video camera and a
//! detection camera alike. The images themselves are not kept.

use std::sync::{Arc, Mutex};

use serde::Serialize;
use sitetwin_tracking::detection::Detection;
use sitetwin_tracking::gmc::{Affine2, SparseFlow, SparseFlowConfig};
use sitetwin_tracking::image::RgbImage;
use sitetwin_tracking::io::{FrameDetections, jsonl};

use super::DetectorService;
use crate::ingest::{Ingest, lines};
use crate::video::{FrameSlot, SourceHandle, SourceStatus, VideoFrame};

/// Where a camera's feed stands.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema, Default)]
pub struct FeedStatus {
    /// `running`, `waiting for frames`, `needs a detector` or `stopped`.
    pub state: String,
    /// What to do about it, when something is wrong.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The pulled stream, when the camera has a `video.url`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<SourceStatus>,
    /// Whether camera motion is estimated from the images.
    pub motion_compensation: bool,
    /// Frames that reached the slot (pulled or pushed).
    pub frames_received: u64,
    /// Frames replaced in the slot by a newer one before the detector took them.
    pub frames_dropped: u64,
    /// Frames detected and handed to the ingest.
    pub frames_detected: u64,
    /// Detections in the last detected frame.
    pub last_detections: usize,
    /// Time of the last detected frame, seconds since the Unix epoch.
    pub last_frame_t: Option<f64>,
    /// The last camera-motion estimate, `[[a, b, tx], [c, d, ty]]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_motion: Option<[[f64; 3]; 2]>,
    /// The last failure (detector, ingest), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
}

/// Who the feed's frames belong to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeedTarget {
    /// Site id.
    pub site_id: String,
    /// Camera id.
    pub camera_id: String,
    /// Camera name (what detection lines carry).
    pub camera_name: String,
    /// The size the camera is calibrated at, `(width, height)`: frames of another size are refused.
    pub size: (u32, u32),
}

/// A running feed; dropping it stops the pulled stream and the task.
pub struct Feed {
    slot: Arc<FrameSlot>,
    source: Option<SourceHandle>,
    status: Arc<Mutex<FeedStatus>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Feed {
    fn drop(&mut self) {
        if let Some(s) = &self.source {
            s.stop();
        }
        self.slot.close();
        self.task.abort();
    }
}

impl Feed {
    /// Starts the feed's task on the current runtime (and `source`, already pulling into `slot`).
    pub fn start(
        target: FeedTarget,
        slot: Arc<FrameSlot>,
        source: Option<SourceHandle>,
        motion_compensation: bool,
        detector: Arc<DetectorService>,
        ingest: Arc<Ingest>,
    ) -> Feed {
        let status = Arc::new(Mutex::new(FeedStatus { state: "waiting for frames".into(), motion_compensation, ..FeedStatus::default() }));
        let flow = motion_compensation.then(|| SparseFlow::new(SparseFlowConfig::default()));
        let task = tokio::spawn(run(target, slot.clone(), flow, detector, ingest, status.clone()));
        Feed { slot, source, status, task }
    }

    /// The slot pushed frames go to.
    pub fn slot(&self) -> &Arc<FrameSlot> {
        &self.slot
    }

    /// Records a failure outside the feed's task (its stream could not start).
    pub fn note_error(&self, error: String) {
        self.status.lock().unwrap_or_else(|e| e.into_inner()).last_error = Some(error);
    }

    /// Where the feed stands now.
    pub fn status(&self) -> FeedStatus {
        let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let slot = self.slot.stats();
        s.frames_received = slot.received;
        s.frames_dropped = slot.dropped;
        s.source = self.source.as_ref().map(SourceHandle::status);
        if self.task.is_finished() {
            s.state = "stopped".into();
        }
        s
    }
}

async fn run(
    target: FeedTarget,
    slot: Arc<FrameSlot>,
    mut flow: Option<SparseFlow>,
    detector: Arc<DetectorService>,
    ingest: Arc<Ingest>,
    status: Arc<Mutex<FeedStatus>>,
) {
    let set = |f: &dyn Fn(&mut FeedStatus)| f(&mut status.lock().unwrap_or_else(|e| e.into_inner()));
    let mut last_t = f64::NEG_INFINITY;
    let mut logged_error: Option<String> = None;
    while let Some(frame) = slot.next().await {
        let VideoFrame { t, seq, image } = frame;
        // The pipeline takes a camera's frames in time order; a source that steps back (a camera
        // whose clock was reset) would have its frames refused as late one by one.
        if t <= last_t {
            set(&|s| s.last_error = Some(format!("frame {seq} at t = {t} is not after the previous frame ({last_t}); dropped")));
            continue;
        }
        if (image.width(), image.height()) != target.size {
            let (w, h) = target.size;
            let msg = format!(
                "frame {seq} is {}×{} pixels, the camera is calibrated at {w}×{h}: dropped (fix the camera's width and height)",
                image.width(),
                image.height()
            );
            set(&|s| s.last_error = Some(msg.clone()));
            continue;
        }
        let image = Arc::new(image);
        let detections = match detector.detect(image.clone()).await {
            Ok(d) => d,
            Err(e) => {
                let error = format!("detector: {e}");
                // Logged when it changes, not at the camera's frame rate.
                if logged_error.as_ref() != Some(&error) {
                    tracing::warn!(camera = %target.camera_id, %error, "detection failed");
                    logged_error = Some(error.clone());
                }
                set(&|s| s.last_error = Some(error.clone()));
                continue;
            }
        };
        let motion = match flow.take() {
            None => None,
            Some(f) => {
                let (f, m) = estimate_motion(f, image, &detections).await;
                flow = Some(f);
                m
            }
        };
        last_t = t;
        let n = detections.len();
        // Parsed back from the line, so the pipeline sees exactly what a replay of the log will.
        let parsed = detection_line(&target.camera_name, seq, t, detections, motion)
            .and_then(|line| lines::parse_batch(&line, &target.camera_name).map_err(|e| format!("the detector's line does not parse back: {e}")));
        let submitted = match parsed {
            Ok(frames) => ingest.submit(&target.site_id, &target.camera_id, frames).await,
            Err(e) => Err(e),
        };
        set(&|s| {
            s.state = "running".into();
            s.frames_detected += 1;
            s.last_detections = n;
            s.last_frame_t = Some(t);
            s.last_motion = motion.map(|m| m.0);
            if let Err(e) = &submitted {
                s.last_error = Some(format!("ingest: {e}"));
            }
        });
    }
}

/// The camera's motion since its previous frame, estimated off the executor (tens of milliseconds
/// on a large frame). The estimator's state goes there and back.
async fn estimate_motion(mut flow: SparseFlow, image: Arc<RgbImage>, detections: &[Detection]) -> (SparseFlow, Option<Affine2>) {
    let boxes: Vec<_> = detections.iter().map(|d| d.bbox).collect();
    match tokio::task::spawn_blocking(move || {
        let m = flow.estimate_rgb(&image, &boxes);
        (flow, m)
    })
    .await
    {
        Ok((flow, m)) => (flow, Some(m)),
        // The estimator panicked (a bug): start it afresh rather than lose the camera.
        Err(_) => (SparseFlow::new(SparseFlowConfig::default()), None),
    }
}

/// The DESIGN.md detection line of one detected frame, what the ingest logs and replays.
pub fn detection_line(camera: &str, frame: u64, t: f64, detections: Vec<Detection>, motion: Option<Affine2>) -> Result<String, String> {
    let frame = FrameDetections { frame, t: Some(t), detections, motion };
    jsonl::to_line(camera, &frame).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sitetwin_tracking::detection::{BBox, COCO17_KEYPOINTS};

    #[test]
    fn a_detection_line_parses_back_to_the_same_frame() {
        let mut d = Detection::new(BBox { x1: 1.5, y1: 2.0, x2: 30.25, y2: 80.0 }, 0.875);
        d.class = Some("person".into());
        d.keypoints = Some(Box::new([[10.0, 70.0, 0.9]; COCO17_KEYPOINTS]));
        d.embedding = Some(vec![0.5, -0.25]);
        let motion = Affine2([[1.0, 0.01, 3.5], [-0.01, 1.0, -2.0]]);
        let line = detection_line("north", 7, 1_765_000_000.25, vec![d.clone()], Some(motion)).unwrap();
        let parsed = lines::parse_batch(&line, "north").unwrap();
        assert_eq!(parsed.len(), 1);
        let f = &parsed[0].frame;
        assert_eq!((f.frame, f.t), (7, Some(1_765_000_000.25)));
        assert_eq!(f.detections, vec![d]);
        assert_eq!(f.motion, Some(motion));
        assert!(lines::parse_batch(&detection_line("north", 8, 1.0, vec![], None).unwrap(), "south").is_err());
    }
}
