//! Camera ingest: `POST /api/v1/cameras/{cid}/detections` (an NDJSON batch) and the websocket
//! `/api/v1/cameras/{cid}/ingest` (lines as they come), plus `GET /api/v1/sites/{id}/pipeline`.
//!
//! A batch is all or nothing: one bad line refuses it (422, naming the line) and stores nothing. On
//! the websocket each line stands alone: a bad one gets an error message, the others are ingested,
//! and the stream carries on. Either way a frame is acknowledged only once it is in the ingest log,
//! so an acknowledged frame survives a crash.

use axum::body::Bytes;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::cameras::require_camera;
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery, websocket};
use super::sites::require_site;
use crate::ingest::lines::{self, LineError};
use crate::ingest::{RunnerStatus, Submitted};

/// Largest NDJSON batch accepted by `POST …/detections`.
const MAX_BATCH_BYTES: usize = 32 << 20;
/// Batches up to this size are parsed on the request's task; larger ones on the blocking pool.
const PARSE_INLINE_BYTES: usize = 64 << 10;
/// Why a camera with a `video` block is not sent detections: the server makes them from its images,
/// and two sources for one camera's frames would interleave two clocks and two trackers' worth of boxes.
const MADE_FROM_VIDEO: &str = "this camera's detections are made by the server from its video (its entry has a \"video\" block): \
     send it images, or remove the video block to send detections";

/// Largest websocket message.
const MAX_MESSAGE_BYTES: usize = 4 << 20;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(post_detections))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BATCH_BYTES))
        .routes(routes!(ingest_socket))
        .routes(routes!(pipeline_status))
}

/// What an ingest batch came to, and the site pipeline's state after it.
#[derive(Debug, Serialize, ToSchema)]
pub struct IngestAck {
    /// Frames stored and passed to the pipeline.
    pub accepted: usize,
    /// Frames that had been received before (same camera, time and frame number): ignored.
    pub duplicates: usize,
    /// The site pipeline's state (`running`, `waiting for a map`, …).
    pub pipeline: Option<RunnerStatus>,
}

/// Query of the ingest websocket.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct IngestParams {
    /// The bearer token, for clients that cannot set headers on a websocket.
    #[allow(dead_code)]
    access_token: Option<String>,
}

/// Accepts a batch of detection frames of one camera: NDJSON, one DESIGN.md detection line per
/// frame, each with its `t` (seconds since the Unix epoch). Answered once every frame is durable.
#[utoipa::path(post, path = "/api/v1/cameras/{cid}/detections", tag = "ingest",
    params(("cid" = String, Path, description = "camera id")),
    request_body(content = String, content_type = "application/x-ndjson", description = "detection lines"),
    responses((status = 200, body = IngestAck), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 413, body = Problem), (status = 422, body = Problem), (status = 503, body = Problem)))]
async fn post_detections(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(cid): ApiPath<String>,
    body: Result<Bytes, axum::extract::rejection::BytesRejection>,
) -> Result<axum::Json<IngestAck>, ApiError> {
    let body = body.map_err(|e| {
        if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(format!("a batch is at most {} MiB; send several", MAX_BATCH_BYTES >> 20))
        } else {
            ApiError::bad_request(e.body_text())
        }
    })?;
    let camera = require_camera(&state, &cid).await?;
    if camera.record.video.is_some() {
        return Err(ApiError::conflict(MADE_FROM_VIDEO));
    }
    // A large batch is megabytes of JSON: parsed off the executor.
    let frames = if body.len() > PARSE_INLINE_BYTES {
        let name = camera.name.clone();
        tokio::task::spawn_blocking(move || parse_body(&body, &name)).await.map_err(ApiError::internal)??
    } else {
        parse_body(&body, &camera.name)?
    };
    let submitted = state.ingest.submit(&camera.site_id, &camera.id, frames).await.map_err(ApiError::unavailable)?;
    Ok(axum::Json(ack(&state, &camera.site_id, submitted)))
}

fn parse_body(body: &[u8], camera: &str) -> Result<Vec<crate::ingest::ParsedFrame>, ApiError> {
    let text = std::str::from_utf8(body).map_err(|e| ApiError::bad_request(format!("the body is not UTF-8 text: {e}")))?;
    lines::parse_batch(text, camera).map_err(|e| ApiError::unprocessable(format!("{e}; nothing of this batch was stored")))
}

fn ack(state: &AppState, site_id: &str, s: Submitted) -> IngestAck {
    // Without the camera list: it is for `GET …/pipeline`, not for every batch's answer.
    let pipeline = state.ingest.status(site_id).map(|p| RunnerStatus { cameras: Vec::new(), ..p });
    IngestAck { accepted: s.accepted, duplicates: s.duplicates, pipeline }
}

/// A camera's detection stream over websocket. Send text messages of one or more detection lines;
/// each message is answered with `{"type":"ack","accepted":n,"duplicates":k}` once its good lines
/// are durable, and each bad line with `{"type":"error","line":k,"detail":…}` (the stream goes on).
/// A binary message is one JPEG frame for the server's detector, timed on arrival, answered with
/// `{"type":"frame","t":…,"dropped":n}` (frames replaced before detection so far) or an error.
#[utoipa::path(get, path = "/api/v1/cameras/{cid}/ingest", tag = "ingest",
    params(("cid" = String, Path, description = "camera id"), IngestParams),
    responses((status = 101, description = "switching to the websocket protocol"), (status = 400, body = Problem),
        (status = 401, body = Problem), (status = 404, body = Problem)))]
async fn ingest_socket(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(cid): ApiPath<String>,
    ApiQuery(_params): ApiQuery<IngestParams>,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let camera = require_camera(&state, &cid).await?;
    let upgrade = websocket(upgrade)?;
    Ok(upgrade.max_message_size(MAX_MESSAGE_BYTES).on_upgrade(move |socket| ingest_session(socket, state, camera)))
}

async fn ingest_session(mut socket: WebSocket, state: AppState, camera: crate::storage::cameras::CameraRow) {
    let (site_id, camera_id, camera_name) = (camera.site_id.clone(), camera.id.clone(), camera.name.clone());
    while let Some(Ok(message)) = socket.recv().await {
        let text = match message {
            Message::Text(t) => t,
            Message::Close(_) => break,
            Message::Binary(jpeg) => {
                let reply = pushed_frame(&state, &camera, jpeg).await;
                if socket.send(Message::text(reply)).await.is_err() {
                    break;
                }
                continue;
            }
            _ => continue,
        };
        if camera.record.video.is_some() {
            let reply = serde_json::json!({"type": "error", "detail": MADE_FROM_VIDEO}).to_string();
            if socket.send(Message::text(reply)).await.is_err() {
                break;
            }
            continue;
        }
        let mut good = Vec::new();
        let mut replies = Vec::new();
        for (k, raw) in text.as_str().lines().enumerate() {
            if raw.trim().is_empty() {
                continue;
            }
            match lines::parse_batch(raw, &camera_name) {
                Ok(mut f) => good.append(&mut f),
                Err(e) => replies.push(error_message(&LineError { line: k + 1, detail: e.detail })),
            }
        }
        if !good.is_empty() || replies.is_empty() {
            let reply = match state.ingest.submit(&site_id, &camera_id, good).await {
                Ok(s) => serde_json::json!({"type": "ack", "accepted": s.accepted, "duplicates": s.duplicates}).to_string(),
                Err(e) => serde_json::json!({"type": "error", "detail": e}).to_string(),
            };
            replies.push(reply);
        }
        for r in replies {
            if socket.send(Message::text(r)).await.is_err() {
                return;
            }
        }
    }
}

/// A JPEG frame that came as a binary message: decoded, timed now, put in the camera's slot.
async fn pushed_frame(state: &AppState, camera: &crate::storage::cameras::CameraRow, jpeg: Bytes) -> String {
    let t = crate::timestamps::seconds(crate::timestamps::now_micros());
    let pushed = match state.vision.check_push(camera) {
        Err(e) => Err(e.to_string()),
        Ok(_) => match super::video::decode_frame(jpeg, camera).await {
            Ok(image) => state.vision.push(camera, t, image).map_err(|e| e.to_string()),
            Err(e) => Err(e),
        },
    };
    match pushed {
        Ok(dropped) => serde_json::json!({"type": "frame", "t": t, "dropped": dropped}).to_string(),
        Err(detail) => serde_json::json!({"type": "error", "detail": detail}).to_string(),
    }
}

fn error_message(e: &LineError) -> String {
    serde_json::json!({"type": "error", "line": e.line, "detail": e.detail}).to_string()
}

/// The site's live pipeline: whether it runs, waits (for a map, cameras, an origin) or replays,
/// and its counters. `idle` when no frame has arrived since the server started.
#[utoipa::path(get, path = "/api/v1/sites/{id}/pipeline", tag = "ingest",
    params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = RunnerStatus), (status = 404, body = Problem)))]
async fn pipeline_status(_auth: Authorized<Viewer>, State(state): State<AppState>, ApiPath(id): ApiPath<String>) -> Result<axum::Json<RunnerStatus>, ApiError> {
    require_site(&state, &id).await?;
    Ok(axum::Json(state.ingest.status(&id).unwrap_or_else(|| RunnerStatus { state: "idle".into(), ..RunnerStatus::default() })))
}
