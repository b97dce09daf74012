//! `/api/v1/sites`: create, list, read, change and delete sites.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiJson, ApiPath};
use crate::storage::sites::{self, Origin, SitePatch, SiteRow};
use crate::timestamps::rfc3339;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create_site, list_sites)).routes(routes!(get_site, patch_site, delete_site))
}

/// The WGS84 origin of the site frame (local ENU: x east, y north, z up).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OriginJson {
    /// Latitude in degrees, −90…90.
    pub lat: f64,
    /// Longitude in degrees, −180…180.
    pub lon: f64,
    /// Ellipsoidal (WGS84) height in metres.
    #[serde(default)]
    pub h: f64,
}

/// A site.
#[derive(Debug, Serialize, ToSchema)]
pub struct Site {
    /// Opaque id.
    pub id: String,
    /// Unique name.
    pub name: String,
    /// Origin of the site frame, once known.
    pub origin: Option<OriginJson>,
    /// Creation time (RFC 3339).
    pub created_at: String,
    /// Last change (RFC 3339).
    pub updated_at: String,
}

impl From<SiteRow> for Site {
    fn from(r: SiteRow) -> Self {
        Site {
            id: r.id,
            name: r.name,
            origin: r.origin.map(|o| OriginJson { lat: o.lat, lon: o.lon, h: o.h }),
            created_at: rfc3339(r.created_us),
            updated_at: rfc3339(r.updated_us),
        }
    }
}

/// Body of `POST /api/v1/sites`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSite {
    /// Name, 1–200 characters, unique.
    pub name: String,
    /// Optional origin; it can be set later with PATCH.
    #[serde(default)]
    pub origin: Option<OriginJson>,
}

/// Body of `PATCH /api/v1/sites/{id}`: only the fields present change; `"origin": null` clears it.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchSite {
    /// New name.
    #[serde(default)]
    pub name: Option<String>,
    /// New origin, or null to clear it.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<OriginJson>)]
    pub origin: Option<Option<OriginJson>>,
}

/// Tells an absent field (`None`) from an explicit null (`Some(None)`).
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Option<OriginJson>>, D::Error> {
    Option::<OriginJson>::deserialize(d).map(Some)
}

/// Checks a user-given name: non-empty after trimming, at most 200 characters, no control characters.
pub fn validate_name(name: &str, what: &str) -> Result<String, ApiError> {
    let name = name.trim();
    if name.is_empty() {
        return Err(ApiError::unprocessable(format!("the {what} name must not be empty")));
    }
    if name.chars().count() > 200 {
        return Err(ApiError::unprocessable(format!("the {what} name is longer than 200 characters")));
    }
    if name.chars().any(char::is_control) {
        return Err(ApiError::unprocessable(format!("the {what} name contains control characters")));
    }
    Ok(name.to_string())
}

fn validate_origin(o: OriginJson) -> Result<Origin, ApiError> {
    if !(o.lat.is_finite() && (-90.0..=90.0).contains(&o.lat)) {
        return Err(ApiError::unprocessable(format!("origin.lat must be within −90…90 degrees, got {}", o.lat)));
    }
    if !(o.lon.is_finite() && (-180.0..=180.0).contains(&o.lon)) {
        return Err(ApiError::unprocessable(format!("origin.lon must be within −180…180 degrees, got {}", o.lon)));
    }
    if !(o.h.is_finite() && (-12_000.0..=10_000.0).contains(&o.h)) {
        return Err(ApiError::unprocessable(format!(
            "origin.h must be an ellipsoidal height in metres within −12000…10000, got {}",
            o.h
        )));
    }
    Ok(Origin { lat: o.lat, lon: o.lon, h: o.h })
}

/// Loads a site or answers 404.
pub async fn require_site(state: &AppState, id: &str) -> Result<SiteRow, ApiError> {
    sites::get(&state.db, id).await?.ok_or_else(|| ApiError::not_found(format!("no site with id `{id}`")))
}

/// Create a site.
#[utoipa::path(post, path = "/api/v1/sites", tag = "sites", request_body = CreateSite,
    responses((status = 201, body = Site), (status = 409, body = Problem), (status = 422, body = Problem)))]
async fn create_site(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiJson(body): ApiJson<CreateSite>,
) -> Result<impl IntoResponse, ApiError> {
    let name = validate_name(&body.name, "site")?;
    let origin = body.origin.map(validate_origin).transpose()?;
    let site = Site::from(sites::insert(&state.db, &name, origin).await?);
    let location = format!("/api/v1/sites/{}", site.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], axum::Json(site)))
}

/// List sites.
#[utoipa::path(get, path = "/api/v1/sites", tag = "sites", responses((status = 200, body = Vec<Site>)))]
async fn list_sites(_auth: Authorized<Viewer>, State(state): State<AppState>) -> Result<axum::Json<Vec<Site>>, ApiError> {
    Ok(axum::Json(sites::list(&state.db).await?.into_iter().map(Site::from).collect()))
}

/// Read one site.
#[utoipa::path(get, path = "/api/v1/sites/{id}", tag = "sites", params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = Site), (status = 404, body = Problem)))]
async fn get_site(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<axum::Json<Site>, ApiError> {
    Ok(axum::Json(require_site(&state, &id).await?.into()))
}

/// Change a site's name or origin.
#[utoipa::path(patch, path = "/api/v1/sites/{id}", tag = "sites", params(("id" = String, Path, description = "site id")),
    request_body = PatchSite,
    responses((status = 200, body = Site), (status = 404, body = Problem), (status = 409, body = Problem), (status = 422, body = Problem)))]
async fn patch_site(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<PatchSite>,
) -> Result<axum::Json<Site>, ApiError> {
    let patch = SitePatch {
        name: body.name.as_deref().map(|n| validate_name(n, "site")).transpose()?,
        origin: body.origin.map(|o| o.map(validate_origin).transpose()).transpose()?,
    };
    let site = sites::update(&state.db, &id, &patch).await?.ok_or_else(|| ApiError::not_found(format!("no site with id `{id}`")))?;
    if patch.origin.is_some() {
        // A pipeline waiting for the origin starts; a moved origin changes every WGS84 position.
        state.changes.site_changed(&id);
    }
    Ok(axum::Json(site.into()))
}

/// Delete a site with all its clouds and cameras.
#[utoipa::path(delete, path = "/api/v1/sites/{id}", tag = "sites", params(("id" = String, Path, description = "site id")),
    responses((status = 204), (status = 404, body = Problem)))]
async fn delete_site(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let clouds = sites::delete(&state.db, &id).await?.ok_or_else(|| ApiError::not_found(format!("no site with id `{id}`")))?;
    // Live clients of the site close; the live pipeline drops the site's cameras.
    state.live.close_site(&id);
    state.ingest.forget(&id);
    state.vision.forget_site(&id);
    state.changes.cameras_changed(&id);
    let mut dirs: Vec<_> = clouds.iter().map(|c| state.files.cloud_dir(c)).collect();
    dirs.push(state.files.map_dir(&id));
    // The rows are gone (committed); the files follow. A crash here leaves orphans that start-up sweeps.
    tokio::task::spawn_blocking(move || {
        for d in dirs {
            let _ = std::fs::remove_dir_all(d);
        }
    });
    Ok(StatusCode::NO_CONTENT)
}
