//! Reads for the history API, each one indexed query.

use sqlx::any::AnyRow;
use sqlx::{AssertSqlSafe, Row};

use super::{BindingRow, ObjectRow, PositionRow};
use crate::storage::{Db, StorageError};

/// A position as a read decodes it: which `positions` columns it needs, and how it is built from them.
///
/// Each history query selects only the columns its answer shows (a GeoJSON or MF-JSON track needs
/// five of the 22, a JSON page all of them): on SQLite every selected value is copied by the worker
/// thread and converted again into an `AnyRow`, so a column not read is work not done. Columns are
/// read by index, in the order [`PositionRead::COLUMNS`] lists them, starting at `first`.
pub trait PositionRead: Sized {
    /// The columns of `positions p`, comma-separated, in the order [`PositionRead::decode`] reads them.
    const COLUMNS: &'static str;
    /// Builds one from `row` (a position of `object_id`) whose position columns start at index `first`.
    fn decode(object_id: &str, row: &AnyRow, first: usize) -> Result<Self, sqlx::Error>;
    /// Site clock, µs (pages resume after the last one's time).
    fn t_us(&self) -> i64;
}

impl PositionRead for PositionRow {
    const COLUMNS: &'static str = "p.t_us, p.x, p.y, p.z, p.lat, p.lon, p.h, p.cxx, p.cxy, p.cxz, p.cyy, p.cyz, p.czz, \
         p.vx, p.vy, p.vz, p.method, p.predicted, p.degraded, p.sources, p.map_version, p.smoothed";

    fn decode(object_id: &str, row: &AnyRow, first: usize) -> Result<Self, sqlx::Error> {
        let f = |i: usize| row.try_get::<f64, _>(first + i);
        let sources: &str = row.try_get(first + 19)?;
        Ok(PositionRow {
            object_id: object_id.to_string(),
            t_us: row.try_get(first)?,
            position: [f(1)?, f(2)?, f(3)?],
            wgs84: [f(4)?, f(5)?, f(6)?],
            covariance: [f(7)?, f(8)?, f(9)?, f(10)?, f(11)?, f(12)?],
            velocity: [f(13)?, f(14)?, f(15)?],
            method: row.try_get(first + 16)?,
            predicted: row.try_get::<i64, _>(first + 17)? != 0,
            degraded: row.try_get::<i64, _>(first + 18)? != 0,
            sources: serde_json::from_str(sources).map_err(|e| sqlx::Error::Decode(Box::new(e)))?,
            map_version: row.try_get(first + 20)?,
            smoothed: row.try_get::<i64, _>(first + 21)? != 0,
        })
    }

    fn t_us(&self) -> i64 {
        self.t_us
    }
}

/// A point of a track: when and where in WGS84 and whether smoothed, all that GeoJSON and MF-JSON show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Site clock, µs.
    pub t_us: i64,
    /// WGS84 latitude, longitude (degrees), ellipsoidal height (m).
    pub wgs84: [f64; 3],
    /// Revised with the frames after it ([`PositionRow::smoothed`]).
    pub smoothed: bool,
}

impl PositionRead for TrackPoint {
    const COLUMNS: &'static str = "p.t_us, p.lat, p.lon, p.h, p.smoothed";

    fn decode(_object_id: &str, row: &AnyRow, first: usize) -> Result<Self, sqlx::Error> {
        Ok(TrackPoint {
            t_us: row.try_get(first)?,
            wgs84: [row.try_get(first + 1)?, row.try_get(first + 2)?, row.try_get(first + 3)?],
            smoothed: row.try_get::<i64, _>(first + 4)? != 0,
        })
    }

    fn t_us(&self) -> i64 {
        self.t_us
    }
}

/// Decodes every row of a query of `object_id`'s positions whose position columns start at `first`.
fn decode_all<T: PositionRead>(object_id: &str, rows: &[AnyRow], first: usize) -> Result<Vec<T>, StorageError> {
    Ok(rows.iter().map(|r| T::decode(object_id, r, first)).collect::<Result<_, _>>()?)
}

/// An object from the five columns `id, site_id, class, first_us, last_us` at the start of `row`.
fn object_from_row(row: &AnyRow) -> Result<ObjectRow, sqlx::Error> {
    Ok(ObjectRow { id: row.try_get(0)?, site_id: row.try_get(1)?, class: row.try_get(2)?, first_us: row.try_get(3)?, last_us: row.try_get(4)? })
}

/// Columns of [`object_from_row`], before the position columns of a joined query.
const OBJECT_COLUMNS: usize = 5;

/// One object by id.
pub async fn get_object(db: &Db, id: &str) -> Result<Option<ObjectRow>, StorageError> {
    let row = sqlx::query("SELECT id, site_id, class, first_us, last_us FROM objects WHERE id = $1").bind(id).fetch_optional(db.pool()).await?;
    Ok(row.as_ref().map(object_from_row).transpose()?)
}

/// The camera tracks bound to an object, oldest first.
pub async fn bindings(db: &Db, object_id: &str) -> Result<Vec<BindingRow>, StorageError> {
    let rows = sqlx::query(
        "SELECT camera_id, camera, track, first_us, last_us FROM object_bindings WHERE object_id = $1 ORDER BY first_us, camera_id, track",
    )
    .bind(object_id)
    .fetch_all(db.pool())
    .await?;
    let map = |r: &AnyRow| -> Result<BindingRow, sqlx::Error> {
        Ok(BindingRow {
            camera_id: r.try_get("camera_id")?,
            camera: r.try_get("camera")?,
            track: r.try_get("track")?,
            first_us: r.try_get("first_us")?,
            last_us: r.try_get("last_us")?,
        })
    };
    Ok(rows.iter().map(map).collect::<Result<_, _>>()?)
}

/// Which objects of a site a listing asks for.
#[derive(Debug, Clone, Default)]
pub struct SiteFilter {
    /// Only these classes (empty: all).
    pub classes: Vec<String>,
    /// Only positions inside `[min_x, min_y, max_x, max_y]`, site frame.
    pub bbox: Option<[f64; 4]>,
    /// Only object ids after this one (pagination).
    pub after_id: Option<String>,
    /// At most this many rows.
    pub limit: i64,
}

/// `AND …` clauses for the filter's classes and bbox, numbering placeholders from `next`; returns the
/// SQL (placeholders only, never user text) and the next free placeholder number.
fn filter_sql(f: &SiteFilter, object_alias: &str, position_alias: &str, mut next: usize) -> (String, usize) {
    let mut sql = String::new();
    if !f.classes.is_empty() {
        let list: Vec<String> = (0..f.classes.len()).map(|i| format!("${}", next + i)).collect();
        next += f.classes.len();
        sql.push_str(&format!(" AND {object_alias}.class IN ({})", list.join(",")));
    }
    if f.bbox.is_some() {
        sql.push_str(&format!(
            " AND {position_alias}.x >= ${} AND {position_alias}.y >= ${} AND {position_alias}.x <= ${} AND {position_alias}.y <= ${}",
            next,
            next + 1,
            next + 2,
            next + 3
        ));
        next += 4;
    }
    if f.after_id.is_some() {
        sql.push_str(&format!(" AND {object_alias}.id > ${next}"));
        next += 1;
    }
    (sql, next)
}

fn bind_filter<'q>(
    mut q: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
    f: &SiteFilter,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments> {
    for c in &f.classes {
        q = q.bind(c.clone());
    }
    if let Some(b) = f.bbox {
        q = q.bind(b[0]).bind(b[1]).bind(b[2]).bind(b[3]);
    }
    if let Some(a) = &f.after_id {
        q = q.bind(a.clone());
    }
    q
}

/// Each object's latest position in `[from_us, at_us]`, with its object row, ordered by object id.
/// The bbox applies to that latest position.
pub async fn latest_positions(
    db: &Db,
    site_id: &str,
    from_us: i64,
    at_us: i64,
    f: &SiteFilter,
) -> Result<Vec<(ObjectRow, PositionRow)>, StorageError> {
    let (extra, next) = filter_sql(f, "o", "p", 4);
    let sql = format!(
        "SELECT o.id, o.site_id, o.class, o.first_us, o.last_us, {} \
         FROM (SELECT object_id, MAX(t_us) AS t_us FROM positions WHERE site_id = $1 AND t_us >= $2 AND t_us <= $3 GROUP BY object_id) m \
         JOIN positions p ON p.object_id = m.object_id AND p.t_us = m.t_us \
         JOIN objects o ON o.id = p.object_id WHERE 1 = 1{extra} ORDER BY o.id LIMIT ${next}",
        PositionRow::COLUMNS
    );
    let q = sqlx::query(AssertSqlSafe(sql)).bind(site_id).bind(from_us).bind(at_us);
    let rows = bind_filter(q, f).bind(f.limit).fetch_all(db.pool()).await?;
    Ok(rows
        .iter()
        .map(|r| {
            let object = object_from_row(r)?;
            let position = PositionRow::decode(&object.id, r, OBJECT_COLUMNS)?;
            Ok((object, position))
        })
        .collect::<Result<_, sqlx::Error>>()?)
}

/// A site's objects seen in `[from_us, to_us]`, ordered by id. Without a bbox an object counts when
/// its `[first, last]` seen overlaps the range (one index range on `objects`); with a bbox, when one
/// of its positions in the range lies inside it, and first/last are those of the matching positions.
pub async fn objects_in_range(db: &Db, site_id: &str, from_us: i64, to_us: i64, f: &SiteFilter) -> Result<Vec<ObjectRow>, StorageError> {
    let sql = if f.bbox.is_none() {
        let (extra, next) = filter_sql(f, "o", "p", 4);
        format!(
            "SELECT o.id, o.site_id, o.class, o.first_us, o.last_us FROM objects o \
             WHERE o.site_id = $1 AND o.last_us >= $2 AND o.first_us <= $3{extra} ORDER BY o.id LIMIT ${next}"
        )
    } else {
        let (extra, next) = filter_sql(f, "o", "p", 4);
        format!(
            "SELECT o.id, o.site_id, o.class, MIN(p.t_us) AS first_us, MAX(p.t_us) AS last_us \
             FROM positions p JOIN objects o ON o.id = p.object_id \
             WHERE p.site_id = $1 AND p.t_us >= $2 AND p.t_us <= $3{extra} \
             GROUP BY o.id, o.site_id, o.class ORDER BY o.id LIMIT ${next}"
        )
    };
    let q = sqlx::query(AssertSqlSafe(sql)).bind(site_id).bind(from_us).bind(to_us);
    let rows = bind_filter(q, f).bind(f.limit).fetch_all(db.pool()).await?;
    Ok(rows.iter().map(object_from_row).collect::<Result<_, _>>()?)
}

/// Positions of an object with `from_us <= t <= to_us`, oldest first, at most `limit`.
pub async fn trajectory<T: PositionRead>(db: &Db, object_id: &str, from_us: i64, to_us: i64, limit: i64) -> Result<Vec<T>, StorageError> {
    let sql = format!("SELECT {} FROM positions p WHERE p.object_id = $1 AND p.t_us >= $2 AND p.t_us <= $3 ORDER BY p.t_us LIMIT $4", T::COLUMNS);
    let rows = sqlx::query(AssertSqlSafe(sql)).bind(object_id).bind(from_us).bind(to_us).bind(limit).fetch_all(db.pool()).await?;
    decode_all(object_id, &rows, 0)
}

/// The last `n` positions of an object at or before `to_us`, oldest first.
pub async fn trajectory_last<T: PositionRead>(db: &Db, object_id: &str, to_us: i64, n: i64) -> Result<Vec<T>, StorageError> {
    let sql = format!("SELECT {} FROM positions p WHERE p.object_id = $1 AND p.t_us <= $2 ORDER BY p.t_us DESC LIMIT $3", T::COLUMNS);
    let rows = sqlx::query(AssertSqlSafe(sql)).bind(object_id).bind(to_us).bind(n).fetch_all(db.pool()).await?;
    let mut out: Vec<T> = decode_all(object_id, &rows, 0)?;
    out.reverse();
    Ok(out)
}

/// Down-sampled positions: the first position in each time bucket `[origin + k·width, origin + (k+1)·width)`
/// with `from_us <= t <= to_us`, oldest first, at most `limit` buckets.
///
/// One index probe per bucket (a recursive CTE enumerates the buckets, a correlated `MIN` finds each
/// one's first position), so the cost follows the number of buckets, not of positions in the range:
/// grouping every position of an hour by bucket instead took ~300 ms on PostgreSQL at 10 M rows.
pub async fn trajectory_buckets<T: PositionRead>(
    db: &Db,
    object_id: &str,
    origin_us: i64,
    width_us: i64,
    from_us: i64,
    to_us: i64,
    limit: i64,
) -> Result<Vec<T>, StorageError> {
    let width_us = width_us.max(1);
    let first = (from_us - origin_us).max(0) / width_us;
    let last = (to_us - origin_us).max(0) / width_us;
    if from_us > to_us {
        return Ok(Vec::new());
    }
    let sql = format!(
        "WITH RECURSIVE b(k) AS (SELECT $2 UNION ALL SELECT k + 1 FROM b WHERE k < $3) SELECT {} \
         FROM b JOIN positions p ON p.object_id = $1 AND p.t_us = \
           (SELECT MIN(q.t_us) FROM positions q WHERE q.object_id = $1 \
              AND q.t_us >= $4 + b.k * $5 AND q.t_us < $4 + (b.k + 1) * $5 AND q.t_us >= $6 AND q.t_us <= $7) \
         ORDER BY b.k LIMIT $8",
        T::COLUMNS
    );
    let rows = sqlx::query(AssertSqlSafe(sql))
        .bind(object_id)
        .bind(first)
        .bind(last)
        .bind(origin_us)
        .bind(width_us)
        .bind(from_us)
        .bind(to_us)
        .bind(limit)
        .fetch_all(db.pool())
        .await?;
    decode_all(object_id, &rows, 0)
}

/// The objects of the step stored at exactly `t_us`: id, class and site position (what a replayed
/// pipeline matches its objects against to take their ids back).
pub async fn step_objects(db: &Db, site_id: &str, t_us: i64) -> Result<Vec<(String, String, [f64; 3])>, StorageError> {
    let rows = sqlx::query("SELECT p.object_id, o.class, p.x, p.y, p.z FROM positions p JOIN objects o ON o.id = p.object_id WHERE p.site_id = $1 AND p.t_us = $2")
        .bind(site_id)
        .bind(t_us)
        .fetch_all(db.pool())
        .await?;
    Ok(rows
        .iter()
        .map(|r| Ok((r.try_get(0)?, r.try_get(1)?, [r.try_get(2)?, r.try_get(3)?, r.try_get(4)?])))
        .collect::<Result<_, sqlx::Error>>()?)
}
