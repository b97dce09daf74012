//! `GET /api/v1/objects/{oid}/trajectory`: an object's positions over time, as JSON, GeoJSON or OGC
//! Moving Features JSON.
//!
//! - `json`: every stored field of each position (site frame, WGS84, covariance, velocity, flags,
//!   sources, map version).
//! - `geojson`: one `Feature` whose geometry is a `LineString` of WGS84 `[lon, lat, h]` (a `Point`
//!   for a single position, `null` for none), the times in `properties.times` (RFC 3339) and
//!   `properties.t` (seconds), index for index.
//! - `mfjson`: an MF-JSON (OGC 19-045r3) `Feature` whose `temporalGeometry` is a `MovingPoint`
//!   with `coordinates` `[lon, lat, h]`, `datetimes` (RFC 3339) and `interpolation: Linear`, CRS
//!   OGC CRS84h (lon, lat, ellipsoidal height) and the Gregorian ISO 8601 TRS.
//!
//! Pages (at most `limit` positions) are walked with `next_cursor`, a top-level member in every
//! format. `max_points` down-samples: the range is cut into `max_points` equal time buckets and the
//! first position of each non-empty bucket is returned, so a whole range never exceeds `max_points`
//! positions and keeps its time coverage. `lastN` gives the newest N positions instead.

use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::objects::{MAX_LIMIT, PositionJson, check_range, decode_cursor, encode_cursor, limit_param, require_object, time_param};
use crate::storage::objects::{self as store, ObjectRow, PositionRow};
use crate::timestamps::{rfc3339, seconds};

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(get_trajectory))
}

/// Query of a trajectory.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryParams {
    /// Range start, inclusive (seconds since the epoch or RFC 3339; default: first seen).
    from: Option<String>,
    /// Range end, inclusive (default: last seen).
    to: Option<String>,
    /// Only the newest N positions (1…10000) at or before `to`; not with `from`, `cursor` or `max_points`.
    #[serde(rename = "lastN")]
    last_n: Option<i64>,
    /// `json` (default), `geojson` or `mfjson`.
    format: Option<String>,
    /// Page size (default 1000, at most 10000).
    limit: Option<i64>,
    /// Opaque cursor from a previous page's `next_cursor` (same other parameters).
    cursor: Option<String>,
    /// Down-sample the range to at most this many positions (2…10000), one per equal time bucket.
    max_points: Option<i64>,
}

/// A trajectory document: JSON (`object_id`, `points`, `next_cursor`), a GeoJSON `Feature` or an MF-JSON
/// `Feature` with a `MovingPoint`, per `format`.
#[derive(utoipa::ToSchema)]
#[schema(value_type = Object)]
#[allow(dead_code)]
struct TrajectoryDoc(Value);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Json,
    GeoJson,
    MfJson,
}

/// Positions of one object, as JSON, GeoJSON or MF-JSON (see the module docs for each shape).
#[utoipa::path(get, path = "/api/v1/objects/{oid}/trajectory", tag = "objects",
    params(("oid" = String, Path, description = "object id"), TrajectoryParams),
    responses((status = 200, description = "the positions in the asked format", content_type = "application/json", body = TrajectoryDoc),
        (status = 400, body = Problem), (status = 404, body = Problem), (status = 422, body = Problem)))]
async fn get_trajectory(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(oid): ApiPath<String>,
    ApiQuery(p): ApiQuery<TrajectoryParams>,
) -> Result<Response, ApiError> {
    let format = match p.format.as_deref() {
        None | Some("json") => Format::Json,
        Some("geojson") => Format::GeoJson,
        Some("mfjson") => Format::MfJson,
        Some(other) => return Err(ApiError::bad_request(format!("format must be json, geojson or mfjson, not `{other}`"))),
    };
    let limit = limit_param(p.limit)?;
    let from = p.from.as_deref().map(|t| time_param("from", t)).transpose()?;
    let to = p.to.as_deref().map(|t| time_param("to", t)).transpose()?;
    let after = p.cursor.as_deref().map(|c| decode_cursor('t', c)).transpose()?;
    let after: Option<i64> = after.map(|a| a.parse().map_err(|_| ApiError::bad_request("cursor is damaged; restart from the first page"))).transpose()?;
    if let Some(m) = p.max_points
        && !(2..=MAX_LIMIT).contains(&m)
    {
        return Err(ApiError::unprocessable(format!("max_points must be between 2 and {MAX_LIMIT}, got {m}")));
    }
    let object = require_object(&state, &oid).await?;

    let (points, next) = if let Some(n) = p.last_n {
        if from.is_some() || after.is_some() || p.max_points.is_some() {
            return Err(ApiError::bad_request("lastN gives the newest positions; it does not combine with from, cursor or max_points"));
        }
        if !(1..=MAX_LIMIT).contains(&n) {
            return Err(ApiError::unprocessable(format!("lastN must be between 1 and {MAX_LIMIT}, got {n}")));
        }
        (store::trajectory_last(&state.db, &oid, to.unwrap_or(i64::MAX), n).await?, None)
    } else {
        let from = from.unwrap_or(object.first_us);
        let to = to.unwrap_or(object.last_us);
        check_range(from, to)?;
        let mut rows = match p.max_points {
            None => {
                let lower = after.map_or(from, |a| a.saturating_add(1).max(from));
                store::trajectory(&state.db, &oid, lower, to, limit + 1).await?
            }
            Some(m) => {
                let width = bucket_width(from, to, m);
                // Resume at the bucket after the cursor's, so no bucket yields twice.
                let lower = after.map_or(from, |a| from.saturating_add(((a - from).max(0) / width + 1).saturating_mul(width)));
                store::trajectory_buckets(&state.db, &oid, from, width, lower, to, limit + 1).await?
            }
        };
        let next = if rows.len() as i64 > limit {
            rows.truncate(limit as usize);
            rows.last().map(|r| encode_cursor('t', &r.t_us.to_string()))
        } else {
            None
        };
        (rows, next)
    };
    Ok(match format {
        Format::Json => axum::Json(as_json(&object, points, next)).into_response(),
        Format::GeoJson => {
            let mut r = axum::Json(as_geojson(&object, &points, next)).into_response();
            r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/geo+json"));
            r
        }
        Format::MfJson => axum::Json(as_mfjson(&object, &points, next)).into_response(),
    })
}

/// Width of `buckets` equal buckets covering `[from, to]` (both inclusive), at least 1 µs.
fn bucket_width(from: i64, to: i64, buckets: i64) -> i64 {
    let span = (to as i128 - from as i128 + 1).max(1);
    let w = (span + buckets as i128 - 1) / buckets as i128;
    w.clamp(1, i64::MAX as i128) as i64
}

fn as_json(o: &ObjectRow, points: Vec<PositionRow>, next: Option<String>) -> Value {
    let points: Vec<PositionJson> = points.into_iter().map(PositionJson::from).collect();
    json!({ "object_id": o.id, "site_id": o.site_id, "class": o.class, "points": points, "next_cursor": next })
}

/// `[lon, lat, h]`, GeoJSON's axis order.
fn lon_lat_h(p: &PositionRow) -> [f64; 3] {
    [p.wgs84[1], p.wgs84[0], p.wgs84[2]]
}

fn as_geojson(o: &ObjectRow, points: &[PositionRow], next: Option<String>) -> Value {
    let coords: Vec<[f64; 3]> = points.iter().map(lon_lat_h).collect();
    let geometry = match coords.len() {
        0 => Value::Null,
        1 => json!({ "type": "Point", "coordinates": coords[0] }),
        _ => json!({ "type": "LineString", "coordinates": coords }),
    };
    json!({
        "type": "Feature",
        "id": o.id,
        "geometry": geometry,
        "properties": {
            "object_id": o.id,
            "site_id": o.site_id,
            "class": o.class,
            "times": points.iter().map(|p| rfc3339(p.t_us)).collect::<Vec<_>>(),
            "t": points.iter().map(|p| seconds(p.t_us)).collect::<Vec<_>>(),
        },
        "next_cursor": next,
    })
}

fn as_mfjson(o: &ObjectRow, points: &[PositionRow], next: Option<String>) -> Value {
    let datetimes: Vec<String> = points.iter().map(|p| rfc3339(p.t_us)).collect();
    let mut feature = json!({
        "type": "Feature",
        "id": o.id,
        "properties": { "object_id": o.id, "site_id": o.site_id, "class": o.class },
        "temporalGeometry": {
            "type": "MovingPoint",
            "coordinates": points.iter().map(lon_lat_h).collect::<Vec<_>>(),
            "datetimes": datetimes,
            "interpolation": "Linear",
        },
        "crs": { "type": "Name", "properties": { "name": "urn:ogc:def:crs:OGC::CRS84h" } },
        "trs": { "type": "Link", "properties": { "type": "OGCDEF", "href": "http://www.opengis.net/def/uom/ISO-8601/0/Gregorian" } },
        "next_cursor": next,
    });
    if let (Some(first), Some(last)) = (datetimes.first(), datetimes.last()) {
        feature["time"] = json!([first, last]);
    }
    feature
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_cover_the_range_in_at_most_the_asked_count() {
        for (from, to, m) in [(0, 999, 10), (0, 1000, 10), (5, 5, 3), (-7, 93, 7), (0, i64::MAX - 1, 2)] {
            let w = bucket_width(from, to, m);
            assert!(w >= 1);
            let buckets = ((to as i128 - from as i128) / w as i128) + 1;
            assert!(buckets <= m as i128, "{from}..{to} in {m}: width {w} gives {buckets}");
        }
        assert_eq!(bucket_width(0, 999, 10), 100);
    }
}
