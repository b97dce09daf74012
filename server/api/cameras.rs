//! `/api/v1/sites/{id}/cameras` and `/api/v1/cameras/{cid}`: a site's CCTV cameras.
//!
//! The body is one DESIGN.md `cameras.json` entry. A camera without extrinsics is calibrated from
//! its correspondences (off the executor) before anything is stored; a calibration that cannot be
//! trusted is a 422 saying what to do, and stores nothing. Each stored change notifies the live
//! pipeline through `AppState.changes`.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use sitetwin_tracking::calibration::CalibrationOptions;
use sitetwin_tracking::camera::{CameraRecord, CamerasFile, Extrinsics, Intrinsics};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiJson, ApiPath, ApiQuery};
use super::sites::{require_site, validate_name};
use crate::storage::cameras::{self, CameraRow};
use crate::timestamps::{now_micros, rfc3339};
use crate::twin::camera_setup::{self, CalibrationReport};
use crate::video::redact_url;

/// Most correspondences one entry may carry (clicked points are tens, not thousands).
pub const MAX_CORRESPONDENCES: usize = 1000;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create_camera, list_cameras)).routes(routes!(get_camera, put_camera, delete_camera))
}

/// One DESIGN.md `cameras.json` entry:
/// `{"id","width","height","intrinsics":{fx,fy,cx,cy,distortion},"extrinsics":{rotation,translation},"correspondences":[{"pixel":[u,v],"site":[x,y,z]}]}`;
/// `extrinsics` or `correspondences` (≥ 4) may be omitted, not both.
#[derive(ToSchema)]
#[schema(value_type = Object)]
#[allow(dead_code)]
struct CameraEntry(serde_json::Value);

/// A stored camera.
#[derive(Debug, Serialize, ToSchema)]
pub struct Camera {
    /// Opaque id (`cam_…`).
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// Name: the entry's `id`, unique per site.
    pub name: String,
    /// The entry as posted.
    #[schema(value_type = Object)]
    pub entry: CameraRecord,
    /// The intrinsics in force (the entry's, or with the refined focal length).
    #[schema(value_type = Object)]
    pub intrinsics: Intrinsics,
    /// The site → camera transform in force, `x_cam = R · X_site + t`.
    #[schema(value_type = Object)]
    pub extrinsics: Extrinsics,
    /// How the pose was obtained and how well it explains the correspondences.
    pub calibration: CalibrationReport,
    /// Creation time (RFC 3339).
    pub created_at: String,
    /// Last replacement (RFC 3339).
    pub updated_at: String,
}

impl From<CameraRow> for Camera {
    fn from(r: CameraRow) -> Self {
        Camera {
            created_at: rfc3339(r.created_us),
            updated_at: rfc3339(r.updated_us),
            id: r.id,
            site_id: r.site_id,
            name: r.name,
            entry: without_credentials(r.record),
            intrinsics: r.intrinsics,
            extrinsics: r.extrinsics,
            calibration: r.report,
        }
    }
}

/// The entry as shown: a stream url's user and password are replaced by `***` (a viewer token may
/// read cameras; it must not learn the cameras' passwords).
fn without_credentials(mut record: CameraRecord) -> CameraRecord {
    if let Some(url) = record.video.as_mut().and_then(|v| v.url.as_mut()) {
        *url = redact_url(url);
    }
    record
}

/// An entry sent back as it was shown keeps the stored credentials: a url equal to the stored one
/// once redacted is the stored one. Any other url still holding the `***` placeholder is refused,
/// since the server cannot know the password it stands for.
fn with_stored_credentials(mut record: CameraRecord, old: Option<&CameraRow>) -> Result<CameraRecord, ApiError> {
    let Some(url) = record.video.as_mut().and_then(|v| v.url.as_mut()) else { return Ok(record) };
    let stored = old.and_then(|o| o.record.video.as_ref()).and_then(|v| v.url.as_ref());
    if let Some(stored) = stored
        && redact_url(stored) == *url
    {
        *url = stored.clone();
        return Ok(record);
    }
    if url.contains("***@") {
        return Err(ApiError::unprocessable(
            "the video url's credentials are the `***` placeholder the API shows: give the url with its user and password",
        ));
    }
    Ok(record)
}

/// Calibration settings of a create or replace.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct CalibrateParams {
    /// Refuse a calibration whose inlier reprojection RMSE exceeds this many pixels (default: no
    /// limit beyond the inlier gate).
    max_rmse_px: Option<f64>,
    /// Also refine the focal length (for approximately known intrinsics). Default false.
    refine_focal: Option<bool>,
}

impl CalibrateParams {
    fn options(&self) -> Result<CalibrationOptions, ApiError> {
        let defaults = CalibrationOptions::default();
        let options = defaults
            .with_max_rmse_px(self.max_rmse_px.or(defaults.max_rmse_px))
            .with_refine_focal(self.refine_focal.unwrap_or(defaults.refine_focal));
        options.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
        Ok(options)
    }
}

/// Checks an entry as `cameras.json` would and caps its size.
fn validate_entry(record: CameraRecord) -> Result<CameraRecord, ApiError> {
    let name = validate_name(&record.id, "camera")?;
    if name != record.id {
        return Err(ApiError::unprocessable("the camera id must not start or end with white space"));
    }
    if record.correspondences.len() > MAX_CORRESPONDENCES {
        return Err(ApiError::unprocessable(format!(
            "{} correspondences given; at most {MAX_CORRESPONDENCES} are accepted",
            record.correspondences.len()
        )));
    }
    let mut file = CamerasFile { cameras: vec![record] };
    file.validate().map_err(|e| ApiError::unprocessable(e.to_string()))?;
    file.cameras.pop().ok_or_else(|| ApiError::internal("validated entry vanished"))
}

/// Checks the entry and its name, calibrates (off the executor) and builds the row for camera `id`
/// of `site_id`; `except` is the camera being replaced, whose own name does not conflict.
async fn checked_row(state: &AppState, id: String, site_id: &str, params: &CalibrateParams, record: CameraRecord, except: Option<&str>) -> Result<CameraRow, ApiError> {
    let options = params.options()?;
    let record = validate_entry(record)?;
    refuse_taken_name(state, site_id, &record.id, except).await?;
    let (record, prepared) = tokio::task::spawn_blocking(move || {
        let prepared = camera_setup::prepare(&record, &options);
        (record, prepared)
    })
    .await
    .map_err(ApiError::internal)?;
    let prepared = prepared.map_err(ApiError::unprocessable)?;
    CameraRow::new(id, site_id.to_string(), record, prepared, now_micros()).map_err(ApiError::unprocessable)
}

/// After a stored change: tell the live pipeline, and log what the calibration gave.
fn stored(state: &AppState, row: &CameraRow, what: &'static str) {
    state.changes.cameras_changed(&row.site_id);
    state.vision.sync(row);
    tracing::info!(camera = %row.id, site = %row.site_id, name = %row.name, source = %row.report.source, rmse_px = ?row.report.rmse_px, "{what} camera");
}

pub(super) async fn require_camera(state: &AppState, id: &str) -> Result<CameraRow, ApiError> {
    cameras::get(&state.db, id).await?.ok_or_else(|| ApiError::not_found(format!("no camera with id `{id}`")))
}

async fn refuse_taken_name(state: &AppState, site_id: &str, name: &str, except: Option<&str>) -> Result<(), ApiError> {
    let rows = cameras::list_for_site(&state.db, site_id).await?;
    if rows.iter().any(|c| c.name == name && Some(c.id.as_str()) != except) {
        return Err(ApiError::conflict(format!("the site already has a camera named `{name}`; give the entry another `id` or PUT to replace that camera")));
    }
    Ok(())
}

/// Add a camera (calibrated from its correspondences when the entry has no extrinsics).
#[utoipa::path(post, path = "/api/v1/sites/{id}/cameras", tag = "cameras",
    params(("id" = String, Path, description = "site id"), CalibrateParams),
    request_body(content = CameraEntry, description = "one cameras.json entry"),
    responses((status = 201, body = Camera), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 422, body = Problem)))]
async fn create_camera(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(params): ApiQuery<CalibrateParams>,
    ApiJson(record): ApiJson<CameraRecord>,
) -> Result<impl IntoResponse, ApiError> {
    require_site(&state, &site_id).await?;
    let record = with_stored_credentials(record, None)?;
    let row = checked_row(&state, crate::ids::new_id("cam"), &site_id, &params, record, None).await?;
    cameras::insert(&state.db, &row).await?;
    stored(&state, &row, "stored");
    let location = format!("/api/v1/cameras/{}", row.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], axum::Json(Camera::from(row))))
}

/// List a site's cameras.
#[utoipa::path(get, path = "/api/v1/sites/{id}/cameras", tag = "cameras", params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = Vec<Camera>), (status = 404, body = Problem)))]
async fn list_cameras(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
) -> Result<axum::Json<Vec<Camera>>, ApiError> {
    require_site(&state, &site_id).await?;
    Ok(axum::Json(cameras::list_for_site(&state.db, &site_id).await?.into_iter().map(Camera::from).collect()))
}

/// Read one camera.
#[utoipa::path(get, path = "/api/v1/cameras/{cid}", tag = "cameras", params(("cid" = String, Path, description = "camera id")),
    responses((status = 200, body = Camera), (status = 404, body = Problem)))]
async fn get_camera(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<axum::Json<Camera>, ApiError> {
    Ok(axum::Json(require_camera(&state, &id).await?.into()))
}

/// Replace a camera's entry (recalibrating when it has no extrinsics); the id stays.
#[utoipa::path(put, path = "/api/v1/cameras/{cid}", tag = "cameras",
    params(("cid" = String, Path, description = "camera id"), CalibrateParams),
    request_body(content = CameraEntry, description = "one cameras.json entry"),
    responses((status = 200, body = Camera), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 422, body = Problem)))]
async fn put_camera(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(params): ApiQuery<CalibrateParams>,
    ApiJson(record): ApiJson<CameraRecord>,
) -> Result<axum::Json<Camera>, ApiError> {
    let old = require_camera(&state, &id).await?;
    let record = with_stored_credentials(record, Some(&old))?;
    let mut row = checked_row(&state, id.clone(), &old.site_id, &params, record, Some(&id)).await?;
    row.created_us = old.created_us;
    row.updated_us = row.updated_us.max(old.updated_us);
    if !cameras::replace(&state.db, &row).await? {
        return Err(ApiError::not_found(format!("no camera with id `{id}` (it was deleted meanwhile)")));
    }
    stored(&state, &row, "replaced");
    Ok(axum::Json(row.into()))
}

/// Delete a camera.
#[utoipa::path(delete, path = "/api/v1/cameras/{cid}", tag = "cameras", params(("cid" = String, Path, description = "camera id")),
    responses((status = 204), (status = 404, body = Problem)))]
async fn delete_camera(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let row = require_camera(&state, &id).await?;
    if !cameras::delete(&state.db, &id).await? {
        return Err(ApiError::not_found(format!("no camera with id `{id}`")));
    }
    state.changes.cameras_changed(&row.site_id);
    state.vision.remove(&row.id);
    Ok(StatusCode::NO_CONTENT)
}
