//! `/api/v1/sites/{id}/map…`: the site map — build a version, list versions with their reports,
//! download a version's LAZ, and the viewer's levels of detail.

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::sites::{OriginJson, require_site};
use crate::map::build::laz_path;
use crate::map::lod::Level;
use crate::storage::maps::{self, MapBuildRow, MapVersionRow};
use crate::timestamps::rfc3339;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(build_map, get_map))
        .routes(routes!(get_build))
        .routes(routes!(list_versions))
        .routes(routes!(get_lod))
        .routes(routes!(get_lod_level))
}

/// A map build job.
#[derive(Debug, Serialize, ToSchema)]
pub struct MapBuild {
    /// Opaque id (`map_…`).
    pub id: String,
    /// The site.
    pub site_id: String,
    /// `queued`, `running`, `succeeded` or `failed`.
    pub state: String,
    /// Why it was asked for.
    pub reason: String,
    /// Why it failed.
    pub error: Option<String>,
    /// The version it made.
    pub version: Option<i64>,
    /// Submission (RFC 3339).
    pub created_at: String,
    /// End (RFC 3339).
    pub finished_at: Option<String>,
}

impl From<MapBuildRow> for MapBuild {
    fn from(b: MapBuildRow) -> Self {
        MapBuild {
            id: b.id,
            site_id: b.site_id,
            state: b.state,
            reason: b.reason,
            error: b.error,
            version: b.version,
            created_at: rfc3339(b.created_us),
            finished_at: b.finished_us.map(rfc3339),
        }
    }
}

/// A map version.
#[derive(Debug, Serialize, ToSchema)]
pub struct MapVersion {
    /// 1, 2, … per site; the highest is current.
    pub version: i64,
    /// The build that made it.
    pub build_id: String,
    /// Points.
    pub points: i64,
    /// LAZ size.
    pub bytes: i64,
    /// Bounds in the site frame: min.
    pub min: [f64; 3],
    /// Bounds: max.
    pub max: [f64; 3],
    /// Per source cloud: `index` (the LOD `source` byte), `cloud_id`, `kind`, `points_in`, `points_kept`.
    #[schema(value_type = Vec<Object>)]
    pub sources: serde_json::Value,
    /// Vertical-surface density before (UAV) and after fusion, coverage added (see `map::report`).
    #[schema(value_type = Object)]
    pub report: serde_json::Value,
    /// Creation (RFC 3339).
    pub created_at: String,
}

impl From<MapVersionRow> for MapVersion {
    fn from(v: MapVersionRow) -> Self {
        MapVersion {
            version: v.version,
            build_id: v.build_id,
            points: v.points,
            bytes: v.bytes,
            min: v.min,
            max: v.max,
            sources: serde_json::from_str(&v.sources).unwrap_or_default(),
            report: serde_json::from_str(&v.report).unwrap_or_default(),
            created_at: rfc3339(v.created_us),
        }
    }
}

/// Which version to read.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct VersionParams {
    /// A version number (default: the current one).
    version: Option<i64>,
}

async fn require_version(state: &AppState, site_id: &str, version: Option<i64>) -> Result<MapVersionRow, ApiError> {
    require_site(state, site_id).await?;
    if version.is_some_and(|v| v < 1) {
        return Err(ApiError::bad_request("version must be a positive integer"));
    }
    maps::get_version(&state.db, site_id, version).await?.ok_or_else(|| match version {
        Some(v) => ApiError::not_found(format!("site `{site_id}` has no map version {v}")),
        None => ApiError::not_found(format!("site `{site_id}` has no map yet; place clouds (registration jobs) or POST …/map")),
    })
}

/// Build a new map version now (202; follow `Location`).
#[utoipa::path(post, path = "/api/v1/sites/{id}/map", tag = "map", params(("id" = String, Path, description = "site id")),
    responses((status = 202, body = MapBuild), (status = 404, body = Problem)))]
async fn build_map(_auth: Authorized<Ingest>, State(state): State<AppState>, ApiPath(site_id): ApiPath<String>) -> Result<Response, ApiError> {
    require_site(&state, &site_id).await?;
    let row = state.maps.request_build(&site_id, "requested").await?;
    let location = format!("/api/v1/sites/{site_id}/map/builds/{}", row.id);
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], axum::Json(MapBuild::from(row))).into_response())
}

/// Read a map build job.
#[utoipa::path(get, path = "/api/v1/sites/{id}/map/builds/{bid}", tag = "map",
    params(("id" = String, Path, description = "site id"), ("bid" = String, Path, description = "build id")),
    responses((status = 200, body = MapBuild), (status = 404, body = Problem)))]
async fn get_build(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath((site_id, bid)): ApiPath<(String, String)>,
) -> Result<axum::Json<MapBuild>, ApiError> {
    require_site(&state, &site_id).await?;
    match maps::get_build(&state.db, &bid).await? {
        Some(b) if b.site_id == site_id => Ok(axum::Json(b.into())),
        _ => Err(ApiError::not_found(format!("site `{site_id}` has no map build `{bid}`"))),
    }
}

/// List the map versions with their reports, oldest first.
#[utoipa::path(get, path = "/api/v1/sites/{id}/map/versions", tag = "map", params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = Vec<MapVersion>), (status = 404, body = Problem)))]
async fn list_versions(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
) -> Result<axum::Json<Vec<MapVersion>>, ApiError> {
    require_site(&state, &site_id).await?;
    Ok(axum::Json(maps::list_versions(&state.db, &site_id).await?.into_iter().map(MapVersion::from).collect()))
}

async fn stream_file(path: std::path::PathBuf, content_type: &'static str, name: String) -> Result<Response, ApiError> {
    let file = tokio::fs::File::open(&path).await.map_err(ApiError::internal)?;
    let len = file.metadata().await.map_err(ApiError::internal)?.len();
    let mut response = Body::from_stream(tokio_util::io::ReaderStream::with_capacity(file, 1 << 20)).into_response();
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(response)
}

/// The map's LAZ (site frame: x east, y north, z up from the site origin, metres), streamed.
#[utoipa::path(get, path = "/api/v1/sites/{id}/map", tag = "map", params(("id" = String, Path, description = "site id"), VersionParams),
    responses((status = 200, content_type = "application/vnd.laszip", body = Vec<u8>), (status = 400, body = Problem), (status = 404, body = Problem)))]
async fn get_map(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(q): ApiQuery<VersionParams>,
) -> Result<Response, ApiError> {
    let v = require_version(&state, &site_id, q.version).await?;
    let mut r = stream_file(laz_path(&state.files.map_dir(&site_id), v.version), "application/vnd.laszip", format!("map-v{}.laz", v.version)).await?;
    r.headers_mut().insert("x-map-version", HeaderValue::from(v.version));
    Ok(r)
}

/// The levels of detail of a version.
#[derive(Debug, Serialize, ToSchema)]
pub struct LodIndex {
    /// The map version.
    pub version: i64,
    /// The site origin (WGS84) of the frame the points are in.
    pub origin: Option<OriginJson>,
    /// Bounds in the site frame: min.
    pub min: [f64; 3],
    /// Bounds: max.
    pub max: [f64; 3],
    /// Bytes per point record.
    pub record_bytes: usize,
    /// Levels, coarse first: `level`, `voxel_m`, `points`.
    #[schema(value_type = Vec<Object>)]
    pub levels: Vec<Level>,
    /// Source clouds, indexed by the records' `source` byte.
    #[schema(value_type = Vec<Object>)]
    pub sources: serde_json::Value,
}

/// Level-of-detail index: levels (coarse first), point counts, bounds and the site origin.
#[utoipa::path(get, path = "/api/v1/sites/{id}/map/lod", tag = "map", params(("id" = String, Path, description = "site id"), VersionParams),
    responses((status = 200, body = LodIndex), (status = 404, body = Problem)))]
async fn get_lod(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(q): ApiQuery<VersionParams>,
) -> Result<axum::Json<LodIndex>, ApiError> {
    let v = require_version(&state, &site_id, q.version).await?;
    let site = require_site(&state, &site_id).await?;
    Ok(axum::Json(LodIndex {
        version: v.version,
        origin: site.origin.map(|o| OriginJson { lat: o.lat, lon: o.lon, h: o.h }),
        min: v.min,
        max: v.max,
        record_bytes: crate::map::lod::RECORD_BYTES,
        levels: serde_json::from_str(&v.lod).map_err(ApiError::internal)?,
        sources: serde_json::from_str(&v.sources).unwrap_or_default(),
    }))
}

/// One level of detail as `application/octet-stream`: 16-byte little-endian records, each f32 x,
/// f32 y, f32 z (site frame, metres), u8 r, u8 g, u8 b, u8 source (index into the index's
/// `sources`). `X-Map-Version` names the version.
#[utoipa::path(get, path = "/api/v1/sites/{id}/map/lod/{level}", tag = "map",
    params(("id" = String, Path, description = "site id"), ("level" = usize, Path, description = "0 = coarsest"), VersionParams),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>), (status = 400, body = Problem), (status = 404, body = Problem)))]
async fn get_lod_level(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath((site_id, level)): ApiPath<(String, usize)>,
    ApiQuery(q): ApiQuery<VersionParams>,
) -> Result<Response, ApiError> {
    let v = require_version(&state, &site_id, q.version).await?;
    let levels: Vec<Level> = serde_json::from_str(&v.lod).map_err(ApiError::internal)?;
    if level >= levels.len() {
        return Err(ApiError::not_found(format!("map version {} has levels 0–{}, not {level}", v.version, levels.len().saturating_sub(1))));
    }
    let path = state.files.map_dir(&site_id).join(format!("v{}.lod{level}.bin", v.version));
    let mut r = stream_file(path, "application/octet-stream", format!("map-v{}-lod{level}.bin", v.version)).await?;
    r.headers_mut().insert("x-map-version", HeaderValue::from(v.version));
    Ok(r)
}
