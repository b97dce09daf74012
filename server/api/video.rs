//! Cameras that send images (issue #9): `POST /api/v1/cameras/{cid}/frames` (one JPEG),
//! `GET /api/v1/cameras/{cid}/video` (the camera's feed: stream, drops, detector answers) and
//! `GET /api/v1/detector` (what the server detects with). JPEG frames may also come as binary
//! messages on the camera's ingest websocket ([`super::ingest`]).
//!
//! A pushed frame is answered once it is decoded and in the camera's slot, not once detected: the
//! detector takes the newest frame when it is free, and a frame replaced before that is counted as
//! dropped (the answer says how many so far), which is how a camera that sends faster than the
//! detector runs learns it.

use axum::body::Bytes;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use sitetwin_tracking::image::RgbImage;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::cameras::require_camera;
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use crate::storage::cameras::CameraRow;
use crate::timestamps::{now_micros, parse_api_time, seconds};
use crate::vision::{DetectorSummary, FeedStatus, PushError};

/// Largest JPEG frame accepted.
pub const MAX_FRAME_BYTES: usize = 16 << 20;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(post_frame))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_FRAME_BYTES))
        .routes(routes!(video_status))
        .routes(routes!(detector_status))
}

/// Query of a pushed frame.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct FrameParams {
    /// When the frame was taken: seconds since the Unix epoch or RFC 3339 (default: when it arrived).
    t: Option<String>,
}

/// What became of a pushed frame.
#[derive(Debug, Serialize, ToSchema)]
pub struct FrameAck {
    /// The frame's time, seconds since the Unix epoch.
    pub t: f64,
    /// Frames of this camera replaced before the detector took them, so far.
    pub dropped: u64,
}

/// Push one JPEG frame of a camera (`Content-Type: image/jpeg`). The server detects on it when its
/// detector is free; a frame replaced by a newer one before that is dropped and counted.
#[utoipa::path(post, path = "/api/v1/cameras/{cid}/frames", tag = "ingest",
    params(("cid" = String, Path, description = "camera id"), FrameParams),
    request_body(content = Vec<u8>, content_type = "image/jpeg", description = "one JPEG frame of the camera's size"),
    responses((status = 202, body = FrameAck), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 413, body = Problem), (status = 415, body = Problem),
        (status = 422, body = Problem), (status = 503, body = Problem)))]
async fn post_frame(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(cid): ApiPath<String>,
    ApiQuery(params): ApiQuery<FrameParams>,
    headers: axum::http::HeaderMap,
    body: Result<Bytes, axum::extract::rejection::BytesRejection>,
) -> Result<(StatusCode, axum::Json<FrameAck>), ApiError> {
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(format!("a frame is at most {} MiB", MAX_FRAME_BYTES >> 20))
        } else {
            ApiError::bad_request(e.body_text())
        }
    })?;
    let kind = headers.get(axum::http::header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    if !kind.split(';').next().is_some_and(|k| k.trim().eq_ignore_ascii_case("image/jpeg")) {
        return Err(ApiError::unsupported_media("send the frame as JPEG with `Content-Type: image/jpeg`"));
    }
    let t_us = match &params.t {
        Some(t) => parse_api_time(t).map_err(ApiError::bad_request)?,
        None => now_micros(),
    };
    let camera = require_camera(&state, &cid).await?;
    state.vision.check_push(&camera).map_err(refused)?;
    let image = decode_frame(body, &camera).await.map_err(ApiError::unprocessable)?;
    let t = seconds(t_us);
    let dropped = state.vision.push(&camera, t, image).map_err(refused)?;
    Ok((StatusCode::ACCEPTED, axum::Json(FrameAck { t, dropped })))
}

fn refused(e: PushError) -> ApiError {
    match e {
        PushError::NoDetector => ApiError::not_configured(e.to_string()),
        PushError::Pulls | PushError::NotVideo => ApiError::conflict(e.to_string()),
        PushError::NotAfter { .. } => ApiError::unprocessable(e.to_string()),
    }
}

/// Decodes a pushed JPEG off the executor and checks it has the camera's size (the calibration is
/// in those pixels; detections in others would land in the wrong place).
pub(super) async fn decode_frame(body: Bytes, camera: &CameraRow) -> Result<RgbImage, String> {
    let image = tokio::task::spawn_blocking(move || crate::video::decode_jpeg(&body))
        .await
        .map_err(|e| format!("decoding failed: {e}"))?
        .map_err(|e| e.to_string())?;
    let (w, h) = (camera.record.width, camera.record.height);
    if (image.width(), image.height()) != (w, h) {
        return Err(format!(
            "the frame is {}×{} pixels but camera `{}` is calibrated at {w}×{h}: send frames of that size or fix the camera's width and height",
            image.width(),
            image.height(),
            camera.name
        ));
    }
    Ok(image)
}

/// A camera's video feed: its pulled stream (state, reconnects, frame rate), frames received,
/// dropped and detected, the last camera-motion estimate and the last error.
#[utoipa::path(get, path = "/api/v1/cameras/{cid}/video", tag = "ingest",
    params(("cid" = String, Path, description = "camera id")),
    responses((status = 200, body = FeedStatus), (status = 404, body = Problem)))]
async fn video_status(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(cid): ApiPath<String>,
) -> Result<axum::Json<FeedStatus>, ApiError> {
    let camera = require_camera(&state, &cid).await?;
    state.vision.status(&camera).map(axum::Json).ok_or_else(|| {
        ApiError::not_found(format!(
            "camera `{}` has no video feed: give its entry a \"video\" block (with a url to pull, or without one to push JPEG frames)",
            camera.name
        ))
    })
}

/// What the server's detector is.
#[derive(Debug, Serialize, ToSchema)]
pub struct DetectorState {
    /// Whether the server runs a detector at all.
    pub configured: bool,
    /// The detector, when configured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorSummary>,
    /// How to configure one, when none is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// The server's detector: model, task, input size, classes, batching and speed so far.
#[utoipa::path(get, path = "/api/v1/detector", tag = "ingest", responses((status = 200, body = DetectorState)))]
async fn detector_status(_auth: Authorized<Viewer>, State(state): State<AppState>) -> axum::Json<DetectorState> {
    let detector = state.vision.detector();
    axum::Json(DetectorState {
        configured: detector.is_some(),
        detail: detector.is_none().then(|| "start the server with --detector-model MODEL.onnx to detect on camera images".to_string()),
        detector,
    })
}
