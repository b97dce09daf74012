//! `/api/v1/sites/{id}/registrations` and `/api/v1/registrations/{rid}`: registration jobs.
//!
//! A `cloud` job aligns a source cloud onto a target cloud of the same site (FPFH + RANSAC + ICP,
//! as `sitetwin register`); a `georef` job places an SfM-frame cloud in the site frame from its
//! cameras' GPS positions (as `sitetwin georef`). Everything that can be refused is refused before
//! the job is stored, so a queued job only fails on what cannot be known in advance (the geometry).
//! Georeferenced clouds are aligned in the site frame, clouds without a CRS in their own
//! coordinates; the job's transform maps the one into the other (a scan in scanner coordinates
//! onto the georeferenced UAV map is placed in the site frame by it).

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiJson, ApiPath, websocket};
use super::sites::require_site;
use crate::jobs::registration_work::crs_from_text;
use crate::jobs::registrations::{CancelOutcome, Event};
use crate::storage::clouds::{self, CloudRow};
use crate::storage::registrations::{self as store, JobState, RegistrationRow};
use crate::timestamps::{now_micros, rfc3339};

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_registration, list_registrations))
        .routes(routes!(get_registration, cancel_registration))
        .routes(routes!(registration_events))
}

/// Largest voxel accepted, metres (a site is not kilometres per voxel).
const MAX_VOXEL_M: f64 = 100.0;
/// Most unfinished jobs per site (each one is minutes of CPU; more is a mistake or an attack).
const MAX_UNFINISHED_PER_SITE: i64 = 32;
/// Most reported thresholds.
const MAX_THRESHOLDS: usize = 16;

/// Bounds on how far the answer may stray from the initial transform.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PriorJson {
    /// Largest rotation, degrees (0–180); absent = unbounded.
    #[serde(default)]
    pub rot_deg: Option<f64>,
    /// Largest displacement of the source centroid, metres; absent = unbounded.
    #[serde(default)]
    pub trans_m: Option<f64>,
}

/// Body of `POST /api/v1/sites/{id}/registrations`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateRegistration {
    /// `cloud` (default: align `source` onto `target`) or `georef` (place an SfM cloud by `cameras_csv`).
    #[serde(default)]
    pub kind: Option<String>,
    /// Id of the cloud that moves.
    pub source: String,
    /// Id of the cloud to align onto (`cloud` jobs).
    #[serde(default)]
    pub target: Option<String>,
    /// Voxel size in metres, or `"auto"` (default).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub voxel: Option<serde_json::Value>,
    /// Prior bounds (default unbounded).
    #[serde(default)]
    pub prior: Option<PriorJson>,
    /// Initial transform source → target, 4×4 row-major (default identity), between the frames the
    /// job aligns in: a georeferenced cloud's site-frame coordinates, a cloud without a CRS in its
    /// own (so for a scan in scanner coordinates onto a georeferenced map: an approximate placement
    /// of the scan in the site frame).
    #[serde(default)]
    pub init: Option<[[f64; 4]; 4]>,
    /// Thresholds (metres) for fitness and inlier RMSE (default 1, 2, 3 × voxel).
    #[serde(default)]
    pub thresholds: Option<Vec<f64>>,
    /// `georef` jobs: the camera CSV (`name,x,y,z,lat,lon,h`, SfM-frame centres and WGS84 GPS).
    #[serde(default)]
    pub cameras_csv: Option<String>,
}

/// A registration job.
#[derive(Debug, Serialize, ToSchema)]
pub struct Registration {
    /// Opaque id (`reg_…`).
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// `cloud` or `georef`.
    pub kind: String,
    /// The moving cloud.
    pub source: String,
    /// The fixed cloud (`cloud` jobs).
    pub target: Option<String>,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub state: &'static str,
    /// Current or last stage.
    pub stage: Option<String>,
    /// Fraction done, 0..1.
    pub progress: f64,
    /// How many times it was started (a restart mid-run starts it again).
    pub attempts: i64,
    /// Why it failed or was cancelled.
    pub error: Option<String>,
    /// When it was submitted (RFC 3339).
    pub created_at: String,
    /// When its latest attempt started.
    pub started_at: Option<String>,
    /// When it finished.
    pub finished_at: Option<String>,
    /// Seconds from the latest start to the end.
    pub seconds: Option<f64>,
    /// The parameters as validated.
    #[schema(value_type = Object)]
    pub params: serde_json::Value,
    /// When computed: the `sitetwin register --json` object (transform source → target, `status`,
    /// `converged`, `fitness` and `inlier_rmse` per threshold, `stages`), `frame` (`site`, `file`,
    /// `file-to-site` or `site-to-file`: which coordinates the transform maps between) and
    /// `placement` (the source's placement in the site frame, or null); for `georef`, the similarity
    /// fit.
    #[schema(value_type = Option<Object>)]
    pub result: Option<serde_json::Value>,
}

impl From<RegistrationRow> for Registration {
    fn from(r: RegistrationRow) -> Self {
        Registration {
            seconds: match (r.started_us, r.finished_us) {
                (Some(s), Some(f)) if f >= s => Some((f - s) as f64 / 1e6),
                _ => None,
            },
            id: r.id,
            site_id: r.site_id,
            kind: r.kind,
            source: r.source_id,
            target: r.target_id,
            state: r.state.as_str(),
            stage: r.stage,
            progress: r.progress,
            attempts: r.attempts,
            error: r.error,
            created_at: rfc3339(r.created_us),
            started_at: r.started_us.map(rfc3339),
            finished_at: r.finished_us.map(rfc3339),
            params: serde_json::from_str(&r.params).unwrap_or_default(),
            result: r.result.as_deref().and_then(|t| serde_json::from_str(t).ok()),
        }
    }
}

async fn site_cloud(state: &AppState, site_id: &str, cloud_id: &str, role: &str) -> Result<CloudRow, ApiError> {
    let c = clouds::get_by_id(&state.db, cloud_id).await?.ok_or_else(|| ApiError::not_found(format!("no cloud with id `{cloud_id}` ({role})")))?;
    if c.site_id != site_id {
        return Err(ApiError::unprocessable(format!("the {role} cloud `{cloud_id}` belongs to another site; register clouds of one site")));
    }
    Ok(c)
}

fn bad(detail: String) -> ApiError {
    ApiError::unprocessable(detail)
}

/// Checks the numeric parameters and returns them as stored.
fn validated_params(body: &CreateRegistration) -> Result<serde_json::Value, ApiError> {
    let voxel = match &body.voxel {
        None => serde_json::Value::from("auto"),
        Some(serde_json::Value::String(s)) if s == "auto" => serde_json::Value::from("auto"),
        Some(v) => match v.as_f64() {
            Some(x) if x.is_finite() && x > 0.0 && x <= MAX_VOXEL_M => serde_json::Value::from(x),
            _ => return Err(bad(format!("voxel must be \"auto\" or a number of metres in (0, {MAX_VOXEL_M}], not {v}"))),
        },
    };
    if let Some(p) = body.prior {
        if p.rot_deg.is_some_and(|r| !(r.is_finite() && (0.0..=180.0).contains(&r))) {
            return Err(bad("prior.rot_deg must be a number of degrees in [0, 180]".into()));
        }
        if p.trans_m.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
            return Err(bad("prior.trans_m must be a non-negative number of metres".into()));
        }
    }
    if let Some(m) = &body.init {
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad("init must hold finite numbers".into()));
        }
        let last = m[3];
        if last[0].abs() > 1e-9 || last[1].abs() > 1e-9 || last[2].abs() > 1e-9 || (last[3] - 1.0).abs() > 1e-9 {
            return Err(bad("init must be a rigid 4×4 transform whose last row is [0, 0, 0, 1]".into()));
        }
        let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        if (r.transpose() * r - nalgebra::Matrix3::identity()).norm() > 1e-3 || r.determinant() <= 0.0 {
            return Err(bad("init's upper-left 3×3 must be a rotation (orthonormal, determinant +1)".into()));
        }
    }
    if let Some(t) = &body.thresholds
        && (t.is_empty() || t.len() > MAX_THRESHOLDS || t.iter().any(|d| !(d.is_finite() && *d > 0.0)))
    {
        return Err(bad(format!("thresholds must be 1–{MAX_THRESHOLDS} positive numbers of metres")));
    }
    Ok(serde_json::json!({
        "voxel": voxel,
        "prior": body.prior,
        "init": body.init,
        "thresholds": body.thresholds,
        "cameras_csv": body.cameras_csv,
    }))
}

fn require_usable_crs(c: &CloudRow) -> Result<(), ApiError> {
    match &c.crs {
        Some(text) => crs_from_text(text)
            .map(|_| ())
            .map_err(|e| bad(format!("cloud `{}` has a CRS this server cannot convert to the site frame: {e}", c.id))),
        None => Ok(()),
    }
}

/// Start a registration job (202; follow `Location` or the events websocket).
#[utoipa::path(post, path = "/api/v1/sites/{id}/registrations", tag = "registrations",
    params(("id" = String, Path, description = "site id")),
    request_body = CreateRegistration,
    responses((status = 202, body = Registration), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 413, body = Problem), (status = 422, body = Problem)))]
async fn create_registration(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiJson(body): ApiJson<CreateRegistration>,
) -> Result<Response, ApiError> {
    let site = require_site(&state, &site_id).await?;
    let kind = match body.kind.as_deref().unwrap_or("cloud") {
        k @ ("cloud" | "georef") => k,
        other => return Err(bad(format!("kind must be `cloud` or `georef`, not `{other}`"))),
    };
    let params = validated_params(&body)?;
    let source = site_cloud(&state, &site_id, &body.source, "source").await?;
    let target = match (kind, &body.target) {
        ("cloud", None) => return Err(bad("a registration needs a `target` cloud id".into())),
        ("cloud", Some(t)) if *t == body.source => return Err(bad("a cloud cannot be registered to itself; pick another target".into())),
        ("cloud", Some(t)) => Some(site_cloud(&state, &site_id, t, "target").await?),
        (_, Some(_)) => return Err(bad("a georef job takes no `target`: it places the source by its cameras' GPS".into())),
        (_, None) => None,
    };
    if kind == "cloud" && body.cameras_csv.is_some() {
        return Err(bad("`cameras_csv` belongs to georef jobs (\"kind\": \"georef\")".into()));
    }
    let needs_origin = match (&target, kind) {
        (Some(t), _) => {
            // One georeferenced and one not (a laser scan in its scanner's coordinates against the
            // georeferenced UAV map, the usual case): the job aligns the plain cloud's own
            // coordinates with the other's site-frame ones. `init` (an approximate placement) and
            // the prior bound the search; without them the global stage searches unconstrained.
            require_usable_crs(&source)?;
            require_usable_crs(t)?;
            source.crs.is_some() || t.crs.is_some()
        }
        (None, _) => {
            if source.crs.is_some() {
                return Err(bad(format!("cloud `{}` is already georeferenced (it has a CRS); georef places SfM-frame clouds", source.id)));
            }
            let csv = body.cameras_csv.as_deref().ok_or_else(|| bad("a georef job needs `cameras_csv`".into()))?;
            let cams = crate::cli::georef::parse_cameras(csv, "cameras_csv").map_err(|e| bad(e.to_string()))?;
            if cams.len() < 3 {
                return Err(bad(format!("cameras_csv: at least 3 cameras are needed, found {}", cams.len())));
            }
            true
        }
    };
    if needs_origin && site.origin.is_none() {
        return Err(ApiError::conflict(format!(
            "site `{site_id}` has no origin, so there is no site frame to align in; PATCH the site's origin or upload a georeferenced cloud first"
        )));
    }
    if store::count_unfinished(&state.db, &site_id).await? >= MAX_UNFINISHED_PER_SITE {
        return Err(ApiError::conflict(format!(
            "site `{site_id}` already has {MAX_UNFINISHED_PER_SITE} registration jobs queued or running; wait for them or cancel some"
        )));
    }
    let row = RegistrationRow {
        id: crate::ids::new_id("reg"),
        site_id: site_id.clone(),
        kind: kind.to_string(),
        source_id: source.id,
        target_id: target.map(|t| t.id),
        params: params.to_string(),
        state: JobState::Queued,
        stage: None,
        progress: 0.0,
        attempts: 0,
        error: None,
        result: None,
        created_us: now_micros(),
        started_us: None,
        finished_us: None,
    };
    store::insert(&state.db, &row).await?;
    state.registrations.submit(row.id.clone());
    let location = format!("/api/v1/registrations/{}", row.id);
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], axum::Json(Registration::from(row))).into_response())
}

/// List a site's registration jobs, oldest first.
#[utoipa::path(get, path = "/api/v1/sites/{id}/registrations", tag = "registrations",
    params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = Vec<Registration>), (status = 404, body = Problem)))]
async fn list_registrations(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
) -> Result<axum::Json<Vec<Registration>>, ApiError> {
    require_site(&state, &site_id).await?;
    Ok(axum::Json(store::list(&state.db, &site_id).await?.into_iter().map(Registration::from).collect()))
}

async fn require_job(state: &AppState, rid: &str) -> Result<RegistrationRow, ApiError> {
    store::get(&state.db, rid).await?.ok_or_else(|| ApiError::not_found(format!("no registration job with id `{rid}`")))
}

/// Read a registration job: state, progress, timings and, once computed, the result.
#[utoipa::path(get, path = "/api/v1/registrations/{rid}", tag = "registrations",
    params(("rid" = String, Path, description = "job id")),
    responses((status = 200, body = Registration), (status = 404, body = Problem)))]
async fn get_registration(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(rid): ApiPath<String>,
) -> Result<axum::Json<Registration>, ApiError> {
    Ok(axum::Json(require_job(&state, &rid).await?.into()))
}

/// Cancel a queued or running job (a running worker process is killed); 409 once it has finished.
#[utoipa::path(delete, path = "/api/v1/registrations/{rid}", tag = "registrations",
    params(("rid" = String, Path, description = "job id")),
    responses((status = 200, body = Registration), (status = 404, body = Problem), (status = 409, body = Problem)))]
async fn cancel_registration(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(rid): ApiPath<String>,
) -> Result<axum::Json<Registration>, ApiError> {
    require_job(&state, &rid).await?;
    let detail = if state.registrations.in_child() {
        "cancelled on request; the worker process was stopped"
    } else {
        "cancelled on request; the in-process computation runs to its end and its result is discarded"
    };
    match state.registrations.cancel(&rid, detail).await? {
        CancelOutcome::Cancelled => Ok(axum::Json(require_job(&state, &rid).await?.into())),
        CancelOutcome::AlreadyFinished => {
            let job = require_job(&state, &rid).await?;
            Err(ApiError::conflict(format!("the job has already finished ({}); there is nothing to cancel", job.state.as_str())))
        }
    }
}

/// Websocket of a job's events: `{"type":"state","registration":{…}}` first, then
/// `{"type":"progress","stage":…,"progress":…}` as it advances, then the final state, then close.
#[utoipa::path(get, path = "/api/v1/registrations/{rid}/events", tag = "registrations",
    params(("rid" = String, Path, description = "job id")),
    responses((status = 101, description = "switching to the websocket"), (status = 400, body = Problem), (status = 404, body = Problem)))]
async fn registration_events(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(rid): ApiPath<String>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let ws = websocket(ws)?;
    require_job(&state, &rid).await?;
    Ok(ws.on_upgrade(move |socket| stream_events(state, rid, socket)))
}

fn state_message(job: RegistrationRow) -> Message {
    Message::Text(serde_json::json!({"type": "state", "registration": Registration::from(job)}).to_string().into())
}

async fn stream_events(state: AppState, rid: String, mut socket: WebSocket) {
    // Subscribe before reading the state, so no event between the two is missed.
    let mut events = state.registrations.subscribe(&rid);
    let Ok(Some(job)) = store::get(&state.db, &rid).await else { return };
    let done = job.state.is_terminal();
    if socket.send(state_message(job)).await.is_err() {
        return;
    }
    if !done {
        // A job no runner of this server holds (another server's) is followed by polling its row.
        let mut poll = tokio::time::interval(std::time::Duration::from_secs(1));
        loop {
            tokio::select! {
                ev = async { match events.as_mut() { Some(rx) => rx.recv().await, None => std::future::pending().await } } => match ev {
                    Ok(Event::Progress { stage, progress }) => {
                        let text = serde_json::json!({"type": "progress", "stage": stage, "progress": progress}).to_string();
                        if socket.send(Message::Text(text.into())).await.is_err() {
                            return;
                        }
                    }
                    Ok(Event::Finished) | Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                },
                _ = poll.tick() => {
                    if matches!(store::get(&state.db, &rid).await, Ok(Some(j)) if j.state.is_terminal()) {
                        break;
                    }
                }
                incoming = socket.recv() => match incoming {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return,
                    Some(Ok(_)) => {}
                },
            }
        }
        let Ok(Some(job)) = store::get(&state.db, &rid).await else { return };
        if socket.send(state_message(job)).await.is_err() {
            return;
        }
    }
    let _ = socket.send(Message::Close(None)).await;
}
