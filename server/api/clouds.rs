//! `/api/v1/sites/{id}/clouds`: point-cloud upload, metadata, download, deletion.
//!
//! An upload is answered only after the file is on disk (fsynced), validated by one full streaming
//! pass, and recorded; slower derived products (the LAZ copy) are background work whose state the
//! metadata shows. Any failure before the record is written removes the temporary file, so a refused
//! upload leaves no trace.

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use sitetwin_registration::geodesy::Crs;
use sitetwin_registration::io::{self as cloud_io, CrsInfo, IoError, ScanLimits};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::sites::{require_site, validate_name};
use crate::storage::clouds::{self, CloudRow, WorkState};
use crate::timestamps::{now_micros, rfc3339};

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload_cloud, list_clouds))
        .layer(axum::extract::DefaultBodyLimit::disable())
        .routes(routes!(get_cloud, delete_cloud))
        .routes(routes!(get_cloud_data))
}

/// Bounds in the file's own coordinates.
#[derive(Debug, Serialize, ToSchema)]
pub struct BoundsJson {
    /// Smallest x, y, z.
    pub min: [f64; 3],
    /// Largest x, y, z.
    pub max: [f64; 3],
}

/// Which optional per-point attributes the file carries.
#[derive(Debug, Serialize, ToSchema)]
pub struct AttributesJson {
    /// Return intensity.
    pub intensity: bool,
    /// RGB colour.
    pub rgb: bool,
    /// Normals.
    pub normals: bool,
    /// GPS time.
    pub gps_time: bool,
}

/// State of one piece of background work.
#[derive(Debug, Serialize, ToSchema)]
pub struct WorkJson {
    /// `pending`, `running`, `ready` or `failed`.
    pub state: &'static str,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Size of the product once ready.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bytes: Option<i64>,
}

/// Background products derived from the upload.
#[derive(Debug, Serialize, ToSchema)]
pub struct ProcessingJson {
    /// The LAZ copy served by `GET …/data?format=laz`.
    pub laz: WorkJson,
}

/// A stored cloud's metadata.
#[derive(Debug, Serialize, ToSchema)]
pub struct Cloud {
    /// Opaque id.
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// Name, unique within the site.
    pub name: String,
    /// `uav`, `tls` or `other`.
    pub kind: String,
    /// Format recognised from the bytes: `las`, `laz`, `ply`, `pcd`, `e57` or `xyz`.
    pub format: String,
    /// Format version or encoding.
    pub format_version: Option<String>,
    /// LAS point data record format.
    pub point_format: Option<i64>,
    /// Number of points.
    pub points: i64,
    /// Bounds in the file's coordinates.
    pub bounds: BoundsJson,
    /// Attributes present.
    pub attributes: AttributesJson,
    /// Points per square metre of the horizontal footprint (see the I/O docs for the definition).
    pub density_per_m2: Option<f64>,
    /// The CRS in force: `EPSG:n`, a WKT string, or null when unknown.
    pub crs: Option<String>,
    /// Where `crs` came from: `file` or `parameter`.
    pub crs_source: Option<String>,
    /// The CRS the file declared, when a `crs` parameter overrode it.
    pub file_crs: Option<String>,
    /// SHA-256 of the uploaded bytes.
    pub sha256: String,
    /// Size of the uploaded file in bytes.
    pub bytes: i64,
    /// Upload time (RFC 3339).
    pub created_at: String,
    /// Background work.
    pub processing: ProcessingJson,
    /// Where the cloud sits in the site frame, once known (read endpoints fill it in).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placement: Option<PlacementJson>,
}

/// A cloud's placement in the site frame: `p_site = transform · f(p_file)`, where `f` converts the
/// cloud's CRS into the site frame when `by_crs` is true and is the identity otherwise.
#[derive(Debug, Serialize, ToSchema)]
pub struct PlacementJson {
    /// `crs` (by its CRS alone), `registration` or `georef`.
    pub via: String,
    /// The job that placed it (absent for `crs`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_id: Option<String>,
    /// Whether the CRS conversion applies before `transform`.
    pub by_crs: bool,
    /// 4×4 row-major (rigid; a similarity for `georef`).
    pub transform: [[f64; 4]; 4],
}

impl From<crate::storage::placements::PlacementRow> for PlacementJson {
    fn from(p: crate::storage::placements::PlacementRow) -> Self {
        PlacementJson {
            job_id: (!p.job_id.is_empty()).then_some(p.job_id),
            via: p.via,
            by_crs: p.by_crs,
            transform: crate::storage::placements::matrix_rows(&p.transform),
        }
    }
}

/// The cloud's JSON with its placement.
async fn with_placement(state: &AppState, row: CloudRow) -> Result<Cloud, ApiError> {
    let placement = crate::storage::placements::effective(&state.db, &row).await?;
    let mut cloud = Cloud::from(row);
    cloud.placement = placement.map(PlacementJson::from);
    Ok(cloud)
}

impl From<CloudRow> for Cloud {
    fn from(c: CloudRow) -> Self {
        Cloud {
            id: c.id,
            site_id: c.site_id,
            name: c.name,
            kind: c.kind,
            format: c.format,
            format_version: c.format_version,
            point_format: c.point_format,
            points: c.points,
            bounds: BoundsJson { min: c.min, max: c.max },
            attributes: AttributesJson { intensity: c.has_intensity, rgb: c.has_rgb, normals: c.has_normals, gps_time: c.has_gps_time },
            density_per_m2: c.density_per_m2,
            crs: c.crs,
            crs_source: c.crs_source,
            file_crs: c.file_crs,
            sha256: c.sha256,
            bytes: c.bytes,
            created_at: rfc3339(c.created_us),
            processing: ProcessingJson { laz: WorkJson { state: c.laz_state.as_str(), error: c.laz_error, bytes: c.laz_bytes } },
            placement: None,
        }
    }
}

/// Query of the upload.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct UploadParams {
    /// `uav`, `tls` or `other` (default).
    kind: Option<String>,
    /// Name, unique within the site (default: generated from the kind and id).
    name: Option<String>,
    /// CRS of the file's coordinates as `EPSG:n`, overriding what the file says.
    crs: Option<String>,
}

/// The raw bytes of a cloud file.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(dead_code)]
struct CloudFile(Vec<u8>);

fn parse_kind(kind: Option<&str>) -> Result<&'static str, ApiError> {
    match kind.unwrap_or("other") {
        "uav" => Ok("uav"),
        "tls" => Ok("tls"),
        "other" => Ok("other"),
        other => Err(ApiError::bad_request(format!("kind must be uav, tls or other, not `{other}`"))),
    }
}

fn parse_epsg(text: &str) -> Result<u32, ApiError> {
    let code = text
        .strip_prefix("EPSG:")
        .or_else(|| text.strip_prefix("epsg:"))
        .and_then(|n| n.parse::<u32>().ok())
        .filter(|&n| n > 0);
    code.ok_or_else(|| ApiError::bad_request(format!("crs must look like EPSG:32652, not `{text}`")))
}

fn crs_text(crs: &CrsInfo) -> String {
    match crs {
        CrsInfo::Epsg(n) => format!("EPSG:{n}"),
        CrsInfo::Wkt(w) => w.clone(),
    }
}

/// What a reader's complaint means for the client.
fn io_error_to_api(e: IoError) -> ApiError {
    if !e.is_bad_input() {
        return ApiError::internal(e);
    }
    match e {
        IoError::UnknownFormat => ApiError::unsupported_media(e.to_string()),
        IoError::TooManyPoints { .. } => ApiError::too_large(e.to_string()),
        other => ApiError::unprocessable(format!("the file cannot be used: {other}")),
    }
}

/// Upload a point cloud (raw file as the body; the format is recognised from the bytes).
#[utoipa::path(post, path = "/api/v1/sites/{id}/clouds", tag = "clouds",
    params(("id" = String, Path, description = "site id"), UploadParams),
    request_body(content = CloudFile, content_type = "application/octet-stream", description = "LAS/LAZ, PLY, PCD, E57 or XYZ file"),
    responses((status = 201, body = Cloud), (status = 404, body = Problem), (status = 409, body = Problem),
        (status = 413, body = Problem), (status = 415, body = Problem), (status = 422, body = Problem)))]
async fn upload_cloud(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(params): ApiQuery<UploadParams>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, ApiError> {
    // Everything that can be refused without the body is refused first.
    require_site(&state, &site_id).await?;
    let kind = parse_kind(params.kind.as_deref())?;
    let crs_param = params.crs.as_deref().map(parse_epsg).transpose()?;
    let cloud_id = crate::ids::new_id("cld");
    let name = match params.name.as_deref() {
        Some(n) => validate_name(n, "cloud")?,
        None => format!("{kind}-{}", &cloud_id[4..12]),
    };
    if clouds::list(&state.db, &site_id).await?.iter().any(|c| c.name == name) {
        return Err(ApiError::conflict(format!("the site already has a cloud named `{name}`; pass another ?name=")));
    }
    let limit = state.config.max_upload_bytes;
    if let Some(len) = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok()) {
        if len > limit {
            state.metrics.uploads_rejected.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            return Err(ApiError::too_large(format!("the upload ({len} bytes) is larger than this server's limit of {limit} bytes")));
        }
    }

    let result = store_upload(&state, body, &site_id, &cloud_id, kind, &name, crs_param).await;
    let counter = match result {
        Ok(_) => &state.metrics.uploads_accepted,
        Err(_) => &state.metrics.uploads_rejected,
    };
    counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let row = result?;
    if row.laz_state == WorkState::Pending {
        state.jobs.enqueue_laz_copy(row.id.clone());
    }
    let location = format!("/api/v1/sites/{site_id}/clouds/{}", row.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], axum::Json(Cloud::from(row))).into_response())
}

async fn store_upload(
    state: &AppState,
    body: Body,
    site_id: &str,
    cloud_id: &str,
    kind: &str,
    name: &str,
    crs_param: Option<u32>,
) -> Result<CloudRow, ApiError> {
    let (received, temp) = super::upload::receive(body, &state.files.tmp_dir(), state.config.max_upload_bytes, &state.metrics.upload_bytes).await?;
    let scan_path = received.path.clone();
    let summary = tokio::task::spawn_blocking(move || cloud_io::scan_file(&scan_path, &ScanLimits::default(), &mut |_, _| {}))
        .await
        .map_err(ApiError::internal)?
        .map_err(io_error_to_api)?;
    if summary.points == 0 {
        return Err(ApiError::unprocessable("the file is valid but holds no points; a site cloud needs at least one"));
    }
    if summary.format != received.format {
        tracing::warn!(sniffed = %received.format, scanned = %summary.format, "format recognised differently by sniff and scan");
    }
    let file_crs = summary.crs.as_ref().map(crs_text);
    let (crs, crs_source, shadowed) = match (crs_param, file_crs) {
        (Some(code), file) => (Some(format!("EPSG:{code}")), Some("parameter"), file.filter(|f| *f != format!("EPSG:{code}"))),
        (None, Some(file)) => (Some(file), Some("file"), None),
        (None, None) => (None, None, None),
    };
    let format = summary.format.as_str().to_string();
    let file_name = format!("original.{format}");
    let row = CloudRow {
        id: cloud_id.to_string(),
        site_id: site_id.to_string(),
        name: name.to_string(),
        kind: kind.to_string(),
        format: format.clone(),
        format_version: summary.format_version.clone(),
        point_format: summary.point_format.map(i64::from),
        points: summary.points as i64,
        min: summary.bounds.min,
        max: summary.bounds.max,
        has_intensity: summary.attributes.intensity,
        has_rgb: summary.attributes.rgb,
        has_normals: summary.attributes.normals,
        has_gps_time: summary.attributes.gps_time,
        density_per_m2: summary.density_per_m2,
        crs,
        crs_source: crs_source.map(str::to_string),
        file_crs: shadowed,
        sha256: received.sha256.clone(),
        bytes: received.bytes as i64,
        file_name: file_name.clone(),
        // A LAZ upload is its own LAZ copy.
        laz_state: if format == "laz" { WorkState::Ready } else { WorkState::Pending },
        laz_error: None,
        laz_bytes: if format == "laz" { Some(received.bytes as i64) } else { None },
        created_us: now_micros(),
    };

    // Put the file in place first, then record it: a crash in between leaves an orphan directory that
    // start-up removes, never a record without its file.
    let dir = state.files.cloud_dir(cloud_id);
    let final_path = dir.join(&file_name);
    let clouds_root = dir.parent().map(|p| p.to_path_buf());
    let src = temp.keep();
    let placed = tokio::task::spawn_blocking({
        let (dir, final_path) = (dir.clone(), final_path.clone());
        move || -> std::io::Result<()> {
            std::fs::create_dir_all(&dir)?;
            std::fs::rename(&src, &final_path)?;
            crate::files::sync_dir(&dir)?;
            if let Some(root) = clouds_root {
                crate::files::sync_dir(&root)?;
            }
            Ok(())
        }
    })
    .await
    .map_err(ApiError::internal)?;
    if let Err(e) = placed {
        let _ = std::fs::remove_file(&received.path);
        let _ = std::fs::remove_dir_all(&dir);
        return Err(ApiError::internal(format!("moving the upload into place: {e}")));
    }
    if let Err(e) = clouds::insert(&state.db, &row).await {
        let _ = tokio::fs::remove_dir_all(&dir).await;
        return Err(e.into());
    }
    tracing::info!(cloud = %row.id, site = %site_id, points = row.points, bytes = row.bytes, format = %row.format, "stored cloud");
    adopt_origin(state, site_id, &row).await;
    Ok(row)
}

/// A site without an origin takes it from its first georeferenced cloud: the centre of the cloud's
/// footprint at its lowest height, in WGS84. A CRS we cannot convert leaves the origin unset (the
/// user can PATCH it); it never guesses.
async fn adopt_origin(state: &AppState, site_id: &str, row: &CloudRow) {
    let Some(crs_text) = row.crs.as_deref() else { return };
    let crs = match parse_epsg(crs_text).ok() {
        Some(code) => Crs::from_epsg(code),
        None => Crs::from_wkt(crs_text),
    };
    let crs = match crs {
        Ok(c) => c,
        Err(e) => {
            tracing::info!(cloud = %row.id, reason = %e, "cloud CRS cannot give the site an origin");
            return;
        }
    };
    let centre = nalgebra::Point3::new((row.min[0] + row.max[0]) / 2.0, (row.min[1] + row.max[1]) / 2.0, row.min[2]);
    let g = crs.to_geodetic(&centre);
    if !(g.lat.is_finite() && g.lon.is_finite() && g.h.is_finite() && (-90.0..=90.0).contains(&g.lat)) {
        return;
    }
    let origin = crate::storage::sites::Origin { lat: g.lat, lon: g.lon, h: g.h };
    match crate::storage::sites::set_origin_if_unset(&state.db, site_id, origin).await {
        Ok(true) => tracing::info!(site = %site_id, cloud = %row.id, lat = g.lat, lon = g.lon, h = g.h, "site origin taken from the cloud"),
        Ok(false) => {}
        Err(e) => tracing::warn!(site = %site_id, error = %e, "could not record the site origin"),
    }
}

/// List a site's clouds.
#[utoipa::path(get, path = "/api/v1/sites/{id}/clouds", tag = "clouds", params(("id" = String, Path, description = "site id")),
    responses((status = 200, body = Vec<Cloud>), (status = 404, body = Problem)))]
async fn list_clouds(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
) -> Result<axum::Json<Vec<Cloud>>, ApiError> {
    require_site(&state, &site_id).await?;
    let mut out = Vec::new();
    for row in clouds::list(&state.db, &site_id).await? {
        out.push(with_placement(&state, row).await?);
    }
    Ok(axum::Json(out))
}

async fn require_cloud(state: &AppState, site_id: &str, cloud_id: &str) -> Result<CloudRow, ApiError> {
    require_site(state, site_id).await?;
    clouds::get(&state.db, site_id, cloud_id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("site `{site_id}` has no cloud with id `{cloud_id}`")))
}

/// Read a cloud's metadata.
#[utoipa::path(get, path = "/api/v1/sites/{id}/clouds/{cid}", tag = "clouds",
    params(("id" = String, Path, description = "site id"), ("cid" = String, Path, description = "cloud id")),
    responses((status = 200, body = Cloud), (status = 404, body = Problem)))]
async fn get_cloud(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath((site_id, cloud_id)): ApiPath<(String, String)>,
) -> Result<axum::Json<Cloud>, ApiError> {
    let row = require_cloud(&state, &site_id, &cloud_id).await?;
    Ok(axum::Json(with_placement(&state, row).await?))
}

/// Delete a cloud and its files.
#[utoipa::path(delete, path = "/api/v1/sites/{id}/clouds/{cid}", tag = "clouds",
    params(("id" = String, Path, description = "site id"), ("cid" = String, Path, description = "cloud id")),
    responses((status = 204), (status = 404, body = Problem)))]
async fn delete_cloud(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath((site_id, cloud_id)): ApiPath<(String, String)>,
) -> Result<StatusCode, ApiError> {
    require_site(&state, &site_id).await?;
    if !clouds::delete(&state.db, &site_id, &cloud_id).await? {
        return Err(ApiError::not_found(format!("site `{site_id}` has no cloud with id `{cloud_id}`")));
    }
    let _ = tokio::fs::remove_dir_all(state.files.cloud_dir(&cloud_id)).await;
    // Its placement went with it: a site that has a map gets a new version without the cloud.
    if crate::storage::maps::get_version(&state.db, &site_id, None).await?.is_some() {
        state.maps.request_build(&site_id, &format!("cloud {cloud_id} deleted")).await?;
    }
    Ok(StatusCode::NO_CONTENT)
}

/// Query of the download.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct DataParams {
    /// `laz` for the LAZ copy (once ready); absent for the file as uploaded.
    format: Option<String>,
}

/// Download the stored cloud (as uploaded, or the LAZ copy), streamed.
#[utoipa::path(get, path = "/api/v1/sites/{id}/clouds/{cid}/data", tag = "clouds",
    params(("id" = String, Path, description = "site id"), ("cid" = String, Path, description = "cloud id"), DataParams),
    responses((status = 200, content_type = "application/octet-stream", body = CloudFile), (status = 400, body = Problem),
        (status = 404, body = Problem), (status = 409, body = Problem)))]
async fn get_cloud_data(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath((site_id, cloud_id)): ApiPath<(String, String)>,
    ApiQuery(params): ApiQuery<DataParams>,
) -> Result<Response, ApiError> {
    let cloud = require_cloud(&state, &site_id, &cloud_id).await?;
    let dir = state.files.cloud_dir(&cloud.id);
    let (path, ext) = match params.format.as_deref() {
        None => (dir.join(&cloud.file_name), cloud.format.clone()),
        Some("laz") if cloud.format == "laz" => (dir.join(&cloud.file_name), "laz".to_string()),
        Some("laz") if cloud.laz_state == WorkState::Ready => (state.files.laz_path(&cloud.id), "laz".to_string()),
        Some("laz") => {
            return Err(ApiError::conflict(format!(
                "the LAZ copy is not available (state: {}{}); try again when processing.laz.state is ready",
                cloud.laz_state.as_str(),
                cloud.laz_error.as_deref().map(|e| format!(", {e}")).unwrap_or_default()
            )));
        }
        Some(other) => {
            return Err(ApiError::bad_request(format!("format must be `laz` or absent (the file as uploaded), not `{other}`")));
        }
    };
    let file = tokio::fs::File::open(&path).await.map_err(ApiError::internal)?;
    let len = file.metadata().await.map_err(ApiError::internal)?.len();
    let stream = tokio_util::io::ReaderStream::with_capacity(file, 1 << 20);
    let content_type = if ext == "laz" { "application/vnd.laszip" } else { "application/octet-stream" };
    let disposition = format!("attachment; filename=\"{}.{ext}\"", cloud.name.replace(['"', '\\', '/'], "_"));
    let mut response = Body::from_stream(stream).into_response();
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    if let Ok(v) = HeaderValue::from_str(&disposition) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(response)
}
