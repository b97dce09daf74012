//! `GET /api/v1/objects/{oid}/trajectory`: an object's positions over time, as JSON, GeoJSON or OGC
//! Moving Features JSON.
//!
//! - `json`: every stored field of each position (site frame, WGS84, covariance, velocity, flags,
//!   sources, map version, `smoothed`).
//! - `geojson`: one `Feature` whose geometry is a `LineString` of WGS84 `[lon, lat, h]` (a `Point`
//!   for a single position, `null` for none), the times in `properties.times` (RFC 3339) and
//!   `properties.t` (seconds) and whether each was smoothed in `properties.smoothed`, index for index.
//! - `mfjson`: an MF-JSON (OGC 19-045r3) `Feature` whose `temporalGeometry` is a `MovingPoint`
//!   with `coordinates` `[lon, lat, h]`, `datetimes` (RFC 3339) and `interpolation: Linear`, CRS
//!   OGC CRS84h (lon, lat, ellipsoidal height) and the Gregorian ISO 8601 TRS; whether each point
//!   was smoothed is a temporal property `smoothed` (`Text`, `"true"`/`"false"`, `Discrete`) on the
//!   same datetimes.
//!
//! A position is `smoothed` once the live pipeline revised it with the frames after it (`serve
//! --smoothing-lag`); the newest seconds of a running stream are still the filtered live ones.
//!
//! Pages (at most `limit` positions) are walked with `next_cursor`, a top-level member in every
//! format. `max_points` down-samples: the range is cut into `max_points` equal time buckets and the
//! first position of each non-empty bucket is returned, so a whole range never exceeds `max_points`
//! positions and keeps its time coverage. `lastN` gives the newest N positions instead.

use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::objects::{MAX_LIMIT, PositionJson, check_range, decode_cursor, encode_cursor, limit_param, require_object, time_param};
use crate::storage::objects::{self as store, ObjectRow, PositionRead, PositionRow, TrackPoint};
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

    let read = if let Some(n) = p.last_n {
        if from.is_some() || after.is_some() || p.max_points.is_some() {
            return Err(ApiError::bad_request("lastN gives the newest positions; it does not combine with from, cursor or max_points"));
        }
        if !(1..=MAX_LIMIT).contains(&n) {
            return Err(ApiError::unprocessable(format!("lastN must be between 1 and {MAX_LIMIT}, got {n}")));
        }
        Read::Last { to: to.unwrap_or(i64::MAX), n }
    } else {
        let from = from.unwrap_or(object.first_us);
        let to = to.unwrap_or(object.last_us);
        check_range(from, to)?;
        match p.max_points {
            None => Read::Page { lower: after.map_or(from, |a| a.saturating_add(1).max(from)), to, limit },
            Some(m) => {
                let width = bucket_width(from, to, m);
                // Resume at the bucket after the cursor's, so no bucket yields twice.
                let lower = after.map_or(from, |a| from.saturating_add(((a - from).max(0) / width + 1).saturating_mul(width)));
                Read::Buckets { origin: from, width, lower, to, limit }
            }
        }
    };
    Ok(match format {
        Format::Json => {
            let (points, next_cursor) = read.run::<PositionRow>(&state, &oid).await?;
            let points = points.into_iter().map(PositionJson::from).collect();
            axum::Json(JsonDoc { object_id: &object.id, site_id: &object.site_id, class: &object.class, points, next_cursor }).into_response()
        }
        Format::GeoJson => {
            let (points, next) = read.run::<TrackPoint>(&state, &oid).await?;
            let mut r = axum::Json(as_geojson(&object, &points, next)).into_response();
            r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/geo+json"));
            r
        }
        Format::MfJson => {
            let (points, next) = read.run::<TrackPoint>(&state, &oid).await?;
            axum::Json(as_mfjson(&object, &points, next)).into_response()
        }
    })
}

/// Which positions a trajectory request reads, decided before knowing which columns its format needs.
#[derive(Debug, Clone, Copy)]
enum Read {
    /// The newest `n` at or before `to`; never a next page.
    Last { to: i64, n: i64 },
    /// Up to `limit` from `lower` to `to`, then a cursor if more remain.
    Page { lower: i64, to: i64, limit: i64 },
    /// The first of each `width` bucket from `origin`, for buckets from `lower` to `to`, paged like [`Read::Page`].
    Buckets { origin: i64, width: i64, lower: i64, to: i64, limit: i64 },
}

impl Read {
    /// The positions, oldest first, and the next page's cursor.
    async fn run<T: PositionRead>(self, state: &AppState, oid: &str) -> Result<(Vec<T>, Option<String>), ApiError> {
        let (mut rows, limit): (Vec<T>, i64) = match self {
            Read::Last { to, n } => return Ok((store::trajectory_last(&state.db, oid, to, n).await?, None)),
            // One row past the page says whether another page follows.
            Read::Page { lower, to, limit } => (store::trajectory(&state.db, oid, lower, to, limit + 1).await?, limit),
            Read::Buckets { origin, width, lower, to, limit } => {
                (store::trajectory_buckets(&state.db, oid, origin, width, lower, to, limit + 1).await?, limit)
            }
        };
        let next = if rows.len() as i64 > limit {
            rows.truncate(limit as usize);
            rows.last().map(|r| encode_cursor('t', &r.t_us().to_string()))
        } else {
            None
        };
        Ok((rows, next))
    }
}

/// Width of `buckets` equal buckets covering `[from, to]` (both inclusive), at least 1 µs.
fn bucket_width(from: i64, to: i64, buckets: i64) -> i64 {
    let span = (to as i128 - from as i128 + 1).max(1);
    let w = (span + buckets as i128 - 1) / buckets as i128;
    w.clamp(1, i64::MAX as i128) as i64
}

// The documents are serialised straight from these types: building a `serde_json::Value` tree first
// cost an allocation per key of every point, more than the query itself on SQLite.

/// `format=json`.
#[derive(Serialize)]
struct JsonDoc<'a> {
    object_id: &'a str,
    site_id: &'a str,
    class: &'a str,
    points: Vec<PositionJson>,
    next_cursor: Option<String>,
}

/// A JSON array of `f(point)` for every point, made while it is written (no vector in between).
struct Each<'a, R>(&'a [TrackPoint], fn(&TrackPoint) -> R);

impl<R: Serialize> Serialize for Each<'_, R> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.iter().map(self.1))
    }
}

/// `[lon, lat, h]`, GeoJSON's axis order.
fn lon_lat_h(p: &TrackPoint) -> [f64; 3] {
    [p.wgs84[1], p.wgs84[0], p.wgs84[2]]
}

fn time_text(p: &TrackPoint) -> String {
    rfc3339(p.t_us)
}

fn time_seconds(p: &TrackPoint) -> f64 {
    seconds(p.t_us)
}

fn smoothed(p: &TrackPoint) -> bool {
    p.smoothed
}

fn smoothed_text(p: &TrackPoint) -> &'static str {
    if p.smoothed { "true" } else { "false" }
}

/// The object's own members, MF-JSON's `properties`.
#[derive(Serialize)]
struct ObjectProperties<'a> {
    object_id: &'a str,
    site_id: &'a str,
    class: &'a str,
}

/// `format=geojson`: a `Feature` with the track as its geometry.
#[derive(Serialize)]
struct GeoJsonDoc<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: &'a str,
    geometry: Option<Geometry<'a>>,
    properties: GeoJsonProperties<'a>,
    next_cursor: Option<String>,
}

#[derive(Serialize)]
#[serde(tag = "type", content = "coordinates")]
enum Geometry<'a> {
    Point([f64; 3]),
    LineString(Each<'a, [f64; 3]>),
}

#[derive(Serialize)]
struct GeoJsonProperties<'a> {
    object_id: &'a str,
    site_id: &'a str,
    class: &'a str,
    times: Each<'a, String>,
    t: Each<'a, f64>,
    smoothed: Each<'a, bool>,
}

fn as_geojson<'a>(o: &'a ObjectRow, points: &'a [TrackPoint], next_cursor: Option<String>) -> GeoJsonDoc<'a> {
    let geometry = match points {
        [] => None,
        [one] => Some(Geometry::Point(lon_lat_h(one))),
        _ => Some(Geometry::LineString(Each(points, lon_lat_h))),
    };
    GeoJsonDoc {
        kind: "Feature",
        id: &o.id,
        geometry,
        properties: GeoJsonProperties {
            object_id: &o.id,
            site_id: &o.site_id,
            class: &o.class,
            times: Each(points, time_text),
            t: Each(points, time_seconds),
            smoothed: Each(points, smoothed),
        },
        next_cursor,
    }
}

/// `format=mfjson`: an MF-JSON `Feature` with a `MovingPoint`.
#[derive(Serialize)]
struct MfJsonDoc<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: &'a str,
    properties: ObjectProperties<'a>,
    #[serde(rename = "temporalGeometry")]
    temporal_geometry: MovingPoint<'a>,
    /// Absent for no positions.
    #[serde(rename = "temporalProperties", skip_serializing_if = "Option::is_none")]
    temporal_properties: Option<[SmoothedProperty<'a>; 1]>,
    crs: Value,
    trs: Value,
    /// First and last time; absent for no positions.
    #[serde(skip_serializing_if = "Option::is_none")]
    time: Option<[String; 2]>,
    next_cursor: Option<String>,
}

#[derive(Serialize)]
struct MovingPoint<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    coordinates: Each<'a, [f64; 3]>,
    datetimes: Each<'a, String>,
    interpolation: &'static str,
}

/// MF-JSON temporal properties on the track's datetimes: whether each point was smoothed.
#[derive(Serialize)]
struct SmoothedProperty<'a> {
    datetimes: Each<'a, String>,
    smoothed: ParametricValues<'a>,
}

#[derive(Serialize)]
struct ParametricValues<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    values: Each<'a, &'static str>,
    interpolation: &'static str,
}

fn as_mfjson<'a>(o: &'a ObjectRow, points: &'a [TrackPoint], next_cursor: Option<String>) -> MfJsonDoc<'a> {
    MfJsonDoc {
        kind: "Feature",
        id: &o.id,
        properties: ObjectProperties { object_id: &o.id, site_id: &o.site_id, class: &o.class },
        temporal_geometry: MovingPoint {
            kind: "MovingPoint",
            coordinates: Each(points, lon_lat_h),
            datetimes: Each(points, time_text),
            interpolation: "Linear",
        },
        temporal_properties: (!points.is_empty()).then(|| {
            [SmoothedProperty {
                datetimes: Each(points, time_text),
                smoothed: ParametricValues { kind: "Text", values: Each(points, smoothed_text), interpolation: "Discrete" },
            }]
        }),
        crs: json!({ "type": "Name", "properties": { "name": "urn:ogc:def:crs:OGC::CRS84h" } }),
        trs: json!({ "type": "Link", "properties": { "type": "OGCDEF", "href": "http://www.opengis.net/def/uom/ISO-8601/0/Gregorian" } }),
        time: points.first().zip(points.last()).map(|(first, last)| [time_text(first), time_text(last)]),
        next_cursor,
    }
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

    fn object() -> ObjectRow {
        ObjectRow { id: "obj_a".into(), site_id: "site_b".into(), class: "person".into(), first_us: 0, last_us: 9 }
    }

    fn track(n: usize) -> Vec<TrackPoint> {
        (0..n)
            .map(|i| TrackPoint { t_us: 1_700_000_000_000_000 + i as i64 * 100_000, wgs84: [47.37 + i as f64 * 1e-6, 8.54, 408.25], smoothed: i + 1 < n })
            .collect()
    }

    /// The members each document had when it was built as a `serde_json::Value` (key order aside).
    fn as_value<T: Serialize>(doc: &T) -> Value {
        serde_json::from_slice(&serde_json::to_vec(doc).unwrap()).unwrap()
    }

    #[test]
    fn geojson_is_a_feature_with_a_point_a_line_or_no_geometry() {
        let o = object();
        for n in [0, 1, 3] {
            let points = track(n);
            let coords: Vec<Value> = points.iter().map(|p| json!([p.wgs84[1], p.wgs84[0], p.wgs84[2]])).collect();
            let geometry = match n {
                0 => Value::Null,
                1 => json!({ "type": "Point", "coordinates": coords[0] }),
                _ => json!({ "type": "LineString", "coordinates": coords }),
            };
            let want = json!({
                "type": "Feature",
                "id": "obj_a",
                "geometry": geometry,
                "properties": {
                    "object_id": "obj_a", "site_id": "site_b", "class": "person",
                    "times": points.iter().map(|p| rfc3339(p.t_us)).collect::<Vec<_>>(),
                    "t": points.iter().map(|p| seconds(p.t_us)).collect::<Vec<_>>(),
                    "smoothed": points.iter().map(|p| p.smoothed).collect::<Vec<_>>(),
                },
                "next_cursor": if n == 3 { json!("abc") } else { Value::Null },
            });
            assert_eq!(as_value(&as_geojson(&o, &points, (n == 3).then(|| "abc".to_string()))), want, "{n} points");
        }
    }

    #[test]
    fn mfjson_is_a_moving_point_with_its_time_span_when_not_empty() {
        let o = object();
        for n in [0, 2] {
            let points = track(n);
            let datetimes: Vec<String> = points.iter().map(|p| rfc3339(p.t_us)).collect();
            let mut want = json!({
                "type": "Feature",
                "id": "obj_a",
                "properties": { "object_id": "obj_a", "site_id": "site_b", "class": "person" },
                "temporalGeometry": {
                    "type": "MovingPoint",
                    "coordinates": points.iter().map(|p| [p.wgs84[1], p.wgs84[0], p.wgs84[2]]).collect::<Vec<_>>(),
                    "datetimes": datetimes,
                    "interpolation": "Linear",
                },
                "crs": { "type": "Name", "properties": { "name": "urn:ogc:def:crs:OGC::CRS84h" } },
                "trs": { "type": "Link", "properties": { "type": "OGCDEF", "href": "http://www.opengis.net/def/uom/ISO-8601/0/Gregorian" } },
                "next_cursor": null,
            });
            if n > 0 {
                want["time"] = json!([datetimes[0], datetimes[n - 1]]);
                let values: Vec<&str> = points.iter().map(|p| if p.smoothed { "true" } else { "false" }).collect();
                assert_eq!(values, ["true", "false"], "the newest point is still the live one");
                want["temporalProperties"] = json!([{ "datetimes": datetimes, "smoothed": { "type": "Text", "values": values, "interpolation": "Discrete" } }]);
            }
            assert_eq!(as_value(&as_mfjson(&o, &points, None)), want, "{n} points");
        }
    }
}
