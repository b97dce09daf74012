//! `/api/v1/sites/{id}/objects` and `/api/v1/objects/{oid}`: what was where, and when.
//!
//! A site listing is either a snapshot (`at=T`: each object's latest position at or before T, no
//! older than `max_age`) or a range (`from=&to=`: the objects seen in it, with first/last seen), both
//! filterable by class and by a site-frame bbox and paginated by object id behind an opaque cursor.
//! Times are accepted as seconds since the epoch or RFC 3339 and shown as both. The trajectory
//! endpoint and its formats live in [`super::trajectory`].

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::sites::require_site;
use crate::storage::objects::{self as store, ObjectRow, PositionRow, SiteFilter};
use crate::timestamps::{parse_api_time, rfc3339, seconds};

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list_site_objects)).routes(routes!(get_object))
}

/// Default and largest page size of listings and trajectories.
pub(super) const DEFAULT_LIMIT: i64 = 1000;
pub(super) const MAX_LIMIT: i64 = 10_000;

/// WGS84 coordinates.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct Wgs84Json {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// Ellipsoidal height, metres.
    pub h: f64,
}

/// A camera track that saw the object.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SourceJson {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The camera tracker's track id.
    pub track: u64,
}

/// One stored position.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PositionJson {
    /// Seconds since the Unix epoch (site clock).
    pub t: f64,
    /// The same time, RFC 3339.
    pub time: String,
    /// Ground contact point, site frame (x east, y north, z up), metres.
    pub position: [f64; 3],
    /// The same point in WGS84.
    pub wgs84: Wgs84Json,
    /// Position covariance, site frame, m² (3×3, symmetric).
    pub covariance: [[f64; 3]; 3],
    /// Velocity, site frame, m/s.
    pub velocity: [f64; 3],
    /// `raymarch`, `triangulated`, `homography` or `predicted`.
    pub method: String,
    /// No camera saw it: predicted from motion.
    pub predicted: bool,
    /// Fell back to weaker cues.
    pub degraded: bool,
    /// Position, covariance and velocity were revised with the frames after it (the live
    /// pipeline's fixed-lag smoothing, `serve --smoothing-lag`); `false`: as filtered live.
    pub smoothed: bool,
    /// The camera tracks that saw it.
    pub sources: Vec<SourceJson>,
    /// The map version it was computed on (null: no map).
    pub map_version: Option<i64>,
}

impl From<PositionRow> for PositionJson {
    fn from(p: PositionRow) -> Self {
        let c = p.covariance;
        PositionJson {
            t: seconds(p.t_us),
            time: rfc3339(p.t_us),
            position: p.position,
            wgs84: Wgs84Json { lat: p.wgs84[0], lon: p.wgs84[1], h: p.wgs84[2] },
            covariance: [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]],
            velocity: p.velocity,
            method: p.method,
            predicted: p.predicted,
            degraded: p.degraded,
            smoothed: p.smoothed,
            sources: p.sources.into_iter().map(|s| SourceJson { camera_id: s.camera_id, camera: s.camera, track: s.track }).collect(),
            map_version: p.map_version,
        }
    }
}

/// An object in a site listing.
#[derive(Debug, Serialize, ToSchema)]
pub struct ObjectSummary {
    /// Object id.
    pub id: String,
    /// Class.
    pub class: String,
    /// First seen (RFC 3339); in a range listing with a bbox, first seen inside it within the range.
    pub first_seen: String,
    /// Last seen (RFC 3339), with the same caveat.
    pub last_seen: String,
    /// First seen, seconds since the epoch.
    pub first_t: f64,
    /// Last seen, seconds since the epoch.
    pub last_t: f64,
    /// In an `at=` listing: the position at that time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<PositionJson>,
}

fn summary(o: ObjectRow, position: Option<PositionRow>) -> ObjectSummary {
    ObjectSummary {
        id: o.id,
        class: o.class,
        first_seen: rfc3339(o.first_us),
        last_seen: rfc3339(o.last_us),
        first_t: seconds(o.first_us),
        last_t: seconds(o.last_us),
        position: position.map(PositionJson::from),
    }
}

/// A page of a site's objects.
#[derive(Debug, Serialize, ToSchema)]
pub struct SiteObjects {
    /// The objects, by id.
    pub objects: Vec<ObjectSummary>,
    /// Pass as `cursor` (with the same other parameters) for the next page; null on the last page.
    pub next_cursor: Option<String>,
}

/// Query of a site listing: `at`, or `from` and `to`.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct SiteObjectsParams {
    /// Snapshot time (seconds since the epoch or RFC 3339).
    at: Option<String>,
    /// With `at`: ignore positions older than this many seconds before it (default 2, at most 86400).
    max_age: Option<f64>,
    /// Range start (inclusive).
    from: Option<String>,
    /// Range end (inclusive).
    to: Option<String>,
    /// `minx,miny,maxx,maxy` in the site frame, metres.
    bbox: Option<String>,
    /// Comma-separated classes, e.g. `person,truck`.
    class: Option<String>,
    /// Page size (default 1000, at most 10000).
    limit: Option<i64>,
    /// Opaque cursor from a previous page's `next_cursor`.
    cursor: Option<String>,
}

/// Parses a time parameter, naming it in the error.
pub(super) fn time_param(name: &str, value: &str) -> Result<i64, ApiError> {
    parse_api_time(value).map_err(|e| ApiError::bad_request(format!("{name}: {e}")))
}

/// Checks `limit`.
pub(super) fn limit_param(limit: Option<i64>) -> Result<i64, ApiError> {
    match limit {
        None => Ok(DEFAULT_LIMIT),
        Some(n) if (1..=MAX_LIMIT).contains(&n) => Ok(n),
        Some(n) => Err(ApiError::unprocessable(format!("limit must be between 1 and {MAX_LIMIT}, got {n}"))),
    }
}

/// Checks `from <= to`.
pub(super) fn check_range(from: i64, to: i64) -> Result<(), ApiError> {
    if from > to {
        return Err(ApiError::unprocessable("from is after to: give a range with from ≤ to"));
    }
    Ok(())
}

fn bbox_param(text: &str) -> Result<[f64; 4], ApiError> {
    let parts: Vec<&str> = text.split(',').collect();
    let nums: Option<Vec<f64>> = parts.iter().map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    match nums.as_deref() {
        Some(&[a, b, c, d]) if parts.len() == 4 => {
            if a > c || b > d {
                Err(ApiError::unprocessable(format!("bbox `{text}`: minx must not exceed maxx, nor miny maxy")))
            } else {
                Ok([a, b, c, d])
            }
        }
        _ => Err(ApiError::bad_request(format!("bbox `{text}` must be four finite numbers minx,miny,maxx,maxy (site frame, metres)"))),
    }
}

fn class_param(text: &str) -> Result<Vec<String>, ApiError> {
    let classes: Vec<String> = text.split(',').map(|c| c.trim().to_string()).collect();
    if classes.len() > 32 {
        return Err(ApiError::unprocessable("class lists at most 32 classes"));
    }
    if classes.iter().any(|c| c.is_empty() || c.len() > 64) {
        return Err(ApiError::bad_request(format!("class `{text}` must be comma-separated class names such as person,truck")));
    }
    Ok(classes)
}

/// An opaque cursor: a tag and a payload, hex-encoded so it is URL-safe and clearly not to be edited.
pub(super) fn encode_cursor(tag: char, payload: &str) -> String {
    crate::ids::to_hex(format!("{tag}{payload}").as_bytes())
}

/// Decodes a cursor made by [`encode_cursor`] with the same tag.
pub(super) fn decode_cursor(tag: char, cursor: &str) -> Result<String, ApiError> {
    let bad = || ApiError::bad_request("cursor is not one this endpoint gave out; pass next_cursor from the previous page unchanged");
    if !cursor.len().is_multiple_of(2) || cursor.len() > 1024 {
        return Err(bad());
    }
    let bytes: Option<Vec<u8>> = (0..cursor.len()).step_by(2).map(|i| u8::from_str_radix(cursor.get(i..i + 2)?, 16).ok()).collect();
    let text = bytes.and_then(|b| String::from_utf8(b).ok()).ok_or_else(bad)?;
    text.strip_prefix(tag).map(str::to_string).ok_or_else(bad)
}

/// A site's objects at a time or over a range.
#[utoipa::path(get, path = "/api/v1/sites/{id}/objects", tag = "objects",
    params(("id" = String, Path, description = "site id"), SiteObjectsParams),
    responses((status = 200, body = SiteObjects), (status = 400, body = Problem), (status = 404, body = Problem), (status = 422, body = Problem)))]
async fn list_site_objects(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(p): ApiQuery<SiteObjectsParams>,
) -> Result<axum::Json<SiteObjects>, ApiError> {
    let limit = limit_param(p.limit)?;
    let filter = SiteFilter {
        classes: p.class.as_deref().map(class_param).transpose()?.unwrap_or_default(),
        bbox: p.bbox.as_deref().map(bbox_param).transpose()?,
        after_id: p.cursor.as_deref().map(|c| decode_cursor('o', c)).transpose()?,
        limit: limit + 1,
    };
    let mut objects = match (&p.at, &p.from, &p.to) {
        (Some(at), None, None) => {
            let at = time_param("at", at)?;
            let max_age = p.max_age.unwrap_or(2.0);
            if !(max_age.is_finite() && (0.0..=86_400.0).contains(&max_age)) {
                return Err(ApiError::unprocessable(format!("max_age must be 0…86400 seconds, got {max_age}")));
            }
            require_site(&state, &site_id).await?;
            let from = at - (max_age * 1e6).round() as i64;
            store::latest_positions(&state.db, &site_id, from, at, &filter).await?.into_iter().map(|(o, pos)| summary(o, Some(pos))).collect::<Vec<_>>()
        }
        (None, Some(from), Some(to)) => {
            if p.max_age.is_some() {
                return Err(ApiError::bad_request("max_age goes with at=, not with from=&to="));
            }
            let (from, to) = (time_param("from", from)?, time_param("to", to)?);
            check_range(from, to)?;
            require_site(&state, &site_id).await?;
            store::objects_in_range(&state.db, &site_id, from, to, &filter).await?.into_iter().map(|o| summary(o, None)).collect()
        }
        _ => return Err(ApiError::bad_request("give either at=T or both from=T1&to=T2 (seconds since the epoch or RFC 3339)")),
    };
    let next_cursor = if objects.len() as i64 > limit {
        objects.truncate(limit as usize);
        objects.last().map(|o| encode_cursor('o', &o.id))
    } else {
        None
    };
    Ok(axum::Json(SiteObjects { objects, next_cursor }))
}

/// A camera track bound to an object.
#[derive(Debug, Serialize, ToSchema)]
pub struct BindingJson {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The tracker's track id.
    pub track: i64,
    /// First time the track contributed (RFC 3339).
    pub first_seen: String,
    /// Last time the track contributed (RFC 3339).
    pub last_seen: String,
}

/// One object with its camera tracks and latest position.
#[derive(Debug, Serialize, ToSchema)]
pub struct ObjectJson {
    /// Object id.
    pub id: String,
    /// Its site.
    pub site_id: String,
    /// Class.
    pub class: String,
    /// First seen (RFC 3339).
    pub first_seen: String,
    /// Last seen (RFC 3339).
    pub last_seen: String,
    /// First seen, seconds since the epoch.
    pub first_t: f64,
    /// Last seen, seconds since the epoch.
    pub last_t: f64,
    /// The camera tracks bound to it.
    pub bindings: Vec<BindingJson>,
    /// Its newest stored position (null once retention removed them all).
    pub latest: Option<PositionJson>,
}

/// Loads an object or answers 404.
pub(super) async fn require_object(state: &AppState, id: &str) -> Result<ObjectRow, ApiError> {
    store::get_object(&state.db, id).await?.ok_or_else(|| ApiError::not_found(format!("no object with id `{id}`")))
}

/// One object.
#[utoipa::path(get, path = "/api/v1/objects/{oid}", tag = "objects", params(("oid" = String, Path, description = "object id")),
    responses((status = 200, body = ObjectJson), (status = 404, body = Problem)))]
async fn get_object(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(oid): ApiPath<String>,
) -> Result<axum::Json<ObjectJson>, ApiError> {
    let o = require_object(&state, &oid).await?;
    let bindings = store::bindings(&state.db, &oid).await?;
    let latest = store::trajectory_last::<PositionRow>(&state.db, &oid, i64::MAX, 1).await?.pop();
    Ok(axum::Json(ObjectJson {
        id: o.id,
        site_id: o.site_id,
        class: o.class,
        first_seen: rfc3339(o.first_us),
        last_seen: rfc3339(o.last_us),
        first_t: seconds(o.first_us),
        last_t: seconds(o.last_us),
        bindings: bindings
            .into_iter()
            .map(|b| BindingJson {
                camera_id: b.camera_id,
                camera: b.camera,
                track: b.track,
                first_seen: rfc3339(b.first_us),
                last_seen: rfc3339(b.last_us),
            })
            .collect(),
        latest: latest.map(PositionJson::from),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursors_round_trip_and_refuse_forgeries() {
        let c = encode_cursor('o', "obj_abc");
        assert_eq!(decode_cursor('o', &c).unwrap(), "obj_abc");
        assert!(decode_cursor('t', &c).is_err());
        assert!(decode_cursor('o', "zz").is_err());
        assert!(decode_cursor('o', "abc").is_err());
    }

    #[test]
    fn bbox_and_class_parse_or_say_why_not() {
        assert_eq!(bbox_param("-1,-2,3,4.5").unwrap(), [-1.0, -2.0, 3.0, 4.5]);
        assert_eq!(bbox_param("1,2,3").unwrap_err().status(), 400);
        assert_eq!(bbox_param("1,2,3,NaN").unwrap_err().status(), 400);
        assert_eq!(bbox_param("3,0,1,1").unwrap_err().status(), 422);
        assert_eq!(class_param("person, truck").unwrap(), vec!["person", "truck"]);
        assert_eq!(class_param("person,,truck").unwrap_err().status(), 400);
    }
}
