//! The fused object database: objects, the camera tracks bound to them, and their positions.
//!
//! Writes come only from the object store's single writer ([`crate::objects`]) as one
//! [`WriteBatch`] per transaction: multi-row inserts (a few hundred rows per statement, under both
//! backends' bind-parameter limits), objects and bindings upserted with their first/last seen
//! widened, positions inserted with `ON CONFLICT DO NOTHING` on the (object, t) key so a re-delivered
//! step adds nothing. Reads serve the history API; each is one indexed query.

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;
use sqlx::{AssertSqlSafe, Row};

use super::{Backend, Db, StorageError};
use crate::twin::FusedStep;

/// A stored object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectRow {
    /// Server id (`obj_…`).
    pub id: String,
    /// The site it belongs to.
    pub site_id: String,
    /// Class (the latest one fusion gave it).
    pub class: String,
    /// First time seen, µs.
    pub first_us: i64,
    /// Last time seen, µs.
    pub last_us: i64,
}

/// A camera track bound to an object.
#[derive(Debug, Clone, PartialEq)]
pub struct BindingRow {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The tracker's track id.
    pub track: i64,
    /// First time the track contributed, µs.
    pub first_us: i64,
    /// Last time the track contributed, µs.
    pub last_us: i64,
}

/// A camera track as stored in a position's `sources` (JSON).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceRow {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The tracker's track id.
    pub track: u64,
}

/// One stored position of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionRow {
    /// The object.
    pub object_id: String,
    /// Site clock, µs.
    pub t_us: i64,
    /// Site frame x, y, z (m).
    pub position: [f64; 3],
    /// WGS84 latitude, longitude (degrees), ellipsoidal height (m).
    pub wgs84: [f64; 3],
    /// Covariance upper triangle: xx, xy, xz, yy, yz, zz (m²).
    pub covariance: [f64; 6],
    /// Velocity, site frame (m/s).
    pub velocity: [f64; 3],
    /// How the position was obtained.
    pub method: String,
    /// Predicted from motion (no camera saw it).
    pub predicted: bool,
    /// Fell back to weaker cues.
    pub degraded: bool,
    /// Contributing camera tracks.
    pub sources: Vec<SourceRow>,
    /// Map version the position was computed on.
    pub map_version: Option<i64>,
}

/// Everything one writer transaction stores, aggregated from a run of steps so that each object and
/// binding appears once (PostgreSQL refuses an upsert touching a row twice in one statement).
#[derive(Debug, Default)]
pub struct WriteBatch {
    objects: BTreeMap<String, ObjectRow>,
    bindings: BTreeMap<(String, String, i64), (String, i64, i64)>,
    positions: BTreeMap<(String, i64), (String, PositionRow)>,
    progress: HashMap<String, i64>,
}

impl WriteBatch {
    /// Adds one step.
    pub fn add(&mut self, step: &FusedStep) {
        let t = step.t_micros();
        let last = self.progress.entry(step.site_id.clone()).or_insert(t);
        *last = (*last).max(t);
        for o in &step.objects {
            let obj = self.objects.entry(o.id.clone()).or_insert_with(|| ObjectRow {
                id: o.id.clone(),
                site_id: step.site_id.clone(),
                class: o.class.clone(),
                first_us: t,
                last_us: t,
            });
            if t >= obj.last_us {
                obj.class = o.class.clone();
            }
            obj.first_us = obj.first_us.min(t);
            obj.last_us = obj.last_us.max(t);
            let mut sources = Vec::with_capacity(o.sources.len());
            for s in &o.sources {
                let track = i64::try_from(s.track).unwrap_or(i64::MAX);
                let b = self.bindings.entry((o.id.clone(), s.camera_id.clone(), track)).or_insert((s.camera.clone(), t, t));
                b.1 = b.1.min(t);
                b.2 = b.2.max(t);
                sources.push(SourceRow { camera_id: s.camera_id.clone(), camera: s.camera.clone(), track: s.track });
            }
            let c = &o.covariance;
            let row = PositionRow {
                object_id: o.id.clone(),
                t_us: t,
                position: o.position,
                wgs84: o.wgs84,
                covariance: [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]],
                velocity: o.velocity,
                method: o.method.clone(),
                predicted: o.predicted,
                degraded: o.degraded,
                sources,
                map_version: step.map_version,
            };
            // The first delivery of a (object, t) wins, as it does against stored rows.
            self.positions.entry((o.id.clone(), t)).or_insert((step.site_id.clone(), row));
        }
    }

    /// Number of position rows.
    pub fn positions(&self) -> usize {
        self.positions.len()
    }

    /// True when nothing would be written.
    pub fn is_empty(&self) -> bool {
        self.progress.is_empty()
    }
}

/// Rows per multi-row INSERT. PostgreSQL: 400 positions × 23 columns = 9200 parameters (its limit
/// is 65535). SQLite: 16 rows, because it resolves each `$n` by a linear search of the statement's
/// parameter names, so the cost of a statement grows with the square of its parameters — measured,
/// 400-row statements load ~2 k rows/s, 10–20-row ones tens of thousands.
fn rows_per_statement(backend: Backend) -> usize {
    match backend {
        Backend::Postgres => 400,
        Backend::Sqlite => 16,
    }
}

/// `INSERT INTO {head} VALUES ($1,…),(…) {tail}` for `rows` rows of `cols` columns.
fn multi_row_sql(head: &str, cols: usize, rows: usize, tail: &str) -> String {
    let mut sql = String::with_capacity(head.len() + tail.len() + rows * cols * 6);
    sql.push_str("INSERT INTO ");
    sql.push_str(head);
    sql.push_str(" VALUES ");
    let mut n = 1;
    for r in 0..rows {
        if r > 0 {
            sql.push(',');
        }
        sql.push('(');
        for c in 0..cols {
            if c > 0 {
                sql.push(',');
            }
            sql.push('$');
            sql.push_str(&n.to_string());
            n += 1;
        }
        sql.push(')');
    }
    sql.push(' ');
    sql.push_str(tail);
    sql
}

const OBJECTS_HEAD: &str = "objects (id, site_id, class, first_us, last_us)";
const OBJECTS_TAIL: &str = "ON CONFLICT (id) DO UPDATE SET \
    class = CASE WHEN excluded.last_us >= objects.last_us THEN excluded.class ELSE objects.class END, \
    first_us = CASE WHEN excluded.first_us < objects.first_us THEN excluded.first_us ELSE objects.first_us END, \
    last_us = CASE WHEN excluded.last_us > objects.last_us THEN excluded.last_us ELSE objects.last_us END";
const BINDINGS_HEAD: &str = "object_bindings (object_id, camera_id, camera, track, first_us, last_us)";
const BINDINGS_TAIL: &str = "ON CONFLICT (object_id, camera_id, track) DO UPDATE SET camera = excluded.camera, \
    first_us = CASE WHEN excluded.first_us < object_bindings.first_us THEN excluded.first_us ELSE object_bindings.first_us END, \
    last_us = CASE WHEN excluded.last_us > object_bindings.last_us THEN excluded.last_us ELSE object_bindings.last_us END";

const POSITIONS_HEAD: &str = "positions (object_id, site_id, t_us, x, y, z, lat, lon, h, \
    cxx, cxy, cxz, cyy, cyz, czz, vx, vy, vz, method, predicted, degraded, sources, map_version)";
const POSITIONS_COLS: usize = 23;
const POSITIONS_TAIL: &str = "ON CONFLICT (object_id, t_us) DO NOTHING";

/// Binds one position row's 23 values onto a query.
fn bind_position<'q>(
    mut q: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
    site_id: &str,
    p: &PositionRow,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments> {
    q = q.bind(p.object_id.clone()).bind(site_id.to_string()).bind(p.t_us);
    for v in p.position.iter().chain(&p.wgs84).chain(&p.covariance).chain(&p.velocity) {
        q = q.bind(*v);
    }
    let sources = serde_json::to_string(&p.sources).unwrap_or_else(|_| "[]".into());
    q.bind(p.method.clone()).bind(p.predicted as i64).bind(p.degraded as i64).bind(sources).bind(p.map_version)
}

/// Inserts `rows` positions (site id, row) with multi-row statements inside `conn`'s transaction.
pub(crate) async fn insert_positions(
    backend: Backend,
    conn: &mut sqlx::AnyConnection,
    rows: &[(&str, &PositionRow)],
) -> Result<(), sqlx::Error> {
    let per = rows_per_statement(backend);
    let full = multi_row_sql(POSITIONS_HEAD, POSITIONS_COLS, per, POSITIONS_TAIL);
    for chunk in rows.chunks(per) {
        let sql = if chunk.len() == per {
            full.clone()
        } else {
            multi_row_sql(POSITIONS_HEAD, POSITIONS_COLS, chunk.len(), POSITIONS_TAIL)
        };
        let mut q = sqlx::query(AssertSqlSafe(sql));
        for (site, p) in chunk {
            q = bind_position(q, site, p);
        }
        q.execute(&mut *conn).await?;
    }
    Ok(())
}

/// Stores a batch in one transaction: all of it or none of it.
pub async fn write_batch(db: &Db, batch: &WriteBatch) -> Result<(), sqlx::Error> {
    let per = rows_per_statement(db.backend());
    let mut tx = db.pool().begin().await?;
    let objects: Vec<&ObjectRow> = batch.objects.values().collect();
    for chunk in objects.chunks(per) {
        let mut q = sqlx::query(AssertSqlSafe(multi_row_sql(OBJECTS_HEAD, 5, chunk.len(), OBJECTS_TAIL)));
        for o in chunk {
            q = q.bind(o.id.clone()).bind(o.site_id.clone()).bind(o.class.clone()).bind(o.first_us).bind(o.last_us);
        }
        q.execute(&mut *tx).await?;
    }
    let bindings: Vec<_> = batch.bindings.iter().collect();
    for chunk in bindings.chunks(per) {
        let mut q = sqlx::query(AssertSqlSafe(multi_row_sql(BINDINGS_HEAD, 6, chunk.len(), BINDINGS_TAIL)));
        for ((object, camera_id, track), (camera, first, last)) in chunk {
            q = q.bind(object.clone()).bind(camera_id.clone()).bind(camera.clone()).bind(*track).bind(*first).bind(*last);
        }
        q.execute(&mut *tx).await?;
    }
    let positions: Vec<(&str, &PositionRow)> = batch.positions.values().map(|(s, p)| (s.as_str(), p)).collect();
    insert_positions(db.backend(), &mut tx, &positions).await?;
    for (site, last) in &batch.progress {
        sqlx::query(
            "INSERT INTO object_progress (site_id, last_us) VALUES ($1, $2) ON CONFLICT (site_id) DO UPDATE SET \
             last_us = CASE WHEN excluded.last_us > object_progress.last_us THEN excluded.last_us ELSE object_progress.last_us END",
        )
        .bind(site.clone())
        .bind(*last)
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await
}

/// µs of the newest stored step of a site.
pub async fn last_t(db: &Db, site_id: &str) -> Result<Option<i64>, StorageError> {
    let row = sqlx::query("SELECT last_us FROM object_progress WHERE site_id = $1").bind(site_id).fetch_optional(db.pool()).await?;
    Ok(row.map(|r| r.try_get::<i64, _>("last_us")).transpose()?)
}

/// Deletes up to `chunk` positions of `site_id` older than `before_us`; returns how many went.
pub async fn delete_positions_before(db: &Db, site_id: &str, before_us: i64, chunk: i64) -> Result<u64, StorageError> {
    let done = sqlx::query(
        "DELETE FROM positions WHERE (object_id, t_us) IN \
         (SELECT object_id, t_us FROM positions WHERE site_id = $1 AND t_us < $2 ORDER BY t_us LIMIT $3)",
    )
    .bind(site_id)
    .bind(before_us)
    .bind(chunk)
    .execute(db.pool())
    .await?;
    Ok(done.rows_affected())
}

/// Deletes a site's objects last seen before `before_us` that have no position left.
pub async fn delete_empty_objects(db: &Db, site_id: &str, before_us: i64) -> Result<u64, StorageError> {
    let mut tx = db.pool().begin().await?;
    let doomed = "SELECT id FROM objects WHERE site_id = $1 AND last_us < $2 \
                  AND NOT EXISTS (SELECT 1 FROM positions p WHERE p.object_id = objects.id)";
    sqlx::query(AssertSqlSafe(format!("DELETE FROM object_bindings WHERE object_id IN ({doomed})")))
        .bind(site_id)
        .bind(before_us)
        .execute(&mut *tx)
        .await?;
    let done = sqlx::query(AssertSqlSafe(format!("DELETE FROM objects WHERE id IN ({doomed})")))
        .bind(site_id)
        .bind(before_us)
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(done.rows_affected())
}

/// Every site with stored steps and its newest step, µs.
pub async fn progress(db: &Db) -> Result<Vec<(String, i64)>, StorageError> {
    let rows = sqlx::query("SELECT site_id, last_us FROM object_progress ORDER BY site_id").fetch_all(db.pool()).await?;
    Ok(rows.iter().map(|r| Ok((r.try_get("site_id")?, r.try_get("last_us")?))).collect::<Result<_, sqlx::Error>>()?)
}

macro_rules! position_columns {
    () => {
        "p.object_id, p.t_us, p.x, p.y, p.z, p.lat, p.lon, p.h, p.cxx, p.cxy, p.cxz, p.cyy, p.cyz, p.czz, \
         p.vx, p.vy, p.vz, p.method, p.predicted, p.degraded, p.sources, p.map_version"
    };
}

fn position_from_row(row: &AnyRow) -> Result<PositionRow, sqlx::Error> {
    let f = |name: &str| row.try_get::<f64, _>(name);
    let sources: String = row.try_get("sources")?;
    Ok(PositionRow {
        object_id: row.try_get("object_id")?,
        t_us: row.try_get("t_us")?,
        position: [f("x")?, f("y")?, f("z")?],
        wgs84: [f("lat")?, f("lon")?, f("h")?],
        covariance: [f("cxx")?, f("cxy")?, f("cxz")?, f("cyy")?, f("cyz")?, f("czz")?],
        velocity: [f("vx")?, f("vy")?, f("vz")?],
        method: row.try_get("method")?,
        predicted: row.try_get::<i64, _>("predicted")? != 0,
        degraded: row.try_get::<i64, _>("degraded")? != 0,
        sources: serde_json::from_str(&sources).map_err(|e| sqlx::Error::Decode(Box::new(e)))?,
        map_version: row.try_get("map_version")?,
    })
}

fn object_from_row(row: &AnyRow) -> Result<ObjectRow, sqlx::Error> {
    Ok(ObjectRow {
        id: row.try_get("id")?,
        site_id: row.try_get("site_id")?,
        class: row.try_get("class")?,
        first_us: row.try_get("first_us")?,
        last_us: row.try_get("last_us")?,
    })
}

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
        concat!(
            "SELECT o.id, o.site_id, o.class, o.first_us, o.last_us, ",
            position_columns!(),
            " FROM (SELECT object_id, MAX(t_us) AS t_us FROM positions WHERE site_id = $1 AND t_us >= $2 AND t_us <= $3 GROUP BY object_id) m \
             JOIN positions p ON p.object_id = m.object_id AND p.t_us = m.t_us \
             JOIN objects o ON o.id = p.object_id WHERE 1 = 1{} ORDER BY o.id LIMIT ${}"
        ),
        extra, next
    );
    let q = sqlx::query(AssertSqlSafe(sql)).bind(site_id).bind(from_us).bind(at_us);
    let rows = bind_filter(q, f).bind(f.limit).fetch_all(db.pool()).await?;
    Ok(rows.iter().map(|r| Ok((object_from_row(r)?, position_from_row(r)?))).collect::<Result<_, sqlx::Error>>()?)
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
pub async fn trajectory(db: &Db, object_id: &str, from_us: i64, to_us: i64, limit: i64) -> Result<Vec<PositionRow>, StorageError> {
    let rows = sqlx::query(concat!(
        "SELECT ",
        position_columns!(),
        " FROM positions p WHERE p.object_id = $1 AND p.t_us >= $2 AND p.t_us <= $3 ORDER BY p.t_us LIMIT $4"
    ))
    .bind(object_id)
    .bind(from_us)
    .bind(to_us)
    .bind(limit)
    .fetch_all(db.pool())
    .await?;
    Ok(rows.iter().map(position_from_row).collect::<Result<_, _>>()?)
}

/// The last `n` positions of an object at or before `to_us`, oldest first.
pub async fn trajectory_last(db: &Db, object_id: &str, to_us: i64, n: i64) -> Result<Vec<PositionRow>, StorageError> {
    let rows = sqlx::query(concat!(
        "SELECT ",
        position_columns!(),
        " FROM positions p WHERE p.object_id = $1 AND p.t_us <= $2 ORDER BY p.t_us DESC LIMIT $3"
    ))
    .bind(object_id)
    .bind(to_us)
    .bind(n)
    .fetch_all(db.pool())
    .await?;
    let mut out: Vec<PositionRow> = rows.iter().map(position_from_row).collect::<Result<_, _>>()?;
    out.reverse();
    Ok(out)
}

/// Down-sampled positions: the first position in each time bucket `[origin + k·width, origin + (k+1)·width)`
/// with `from_us <= t <= to_us`, oldest first, at most `limit` buckets.
///
/// One index probe per bucket (a recursive CTE enumerates the buckets, a correlated `MIN` finds each
/// one's first position), so the cost follows the number of buckets, not of positions in the range:
/// grouping every position of an hour by bucket instead took ~300 ms on PostgreSQL at 10 M rows.
pub async fn trajectory_buckets(
    db: &Db,
    object_id: &str,
    origin_us: i64,
    width_us: i64,
    from_us: i64,
    to_us: i64,
    limit: i64,
) -> Result<Vec<PositionRow>, StorageError> {
    let width_us = width_us.max(1);
    let first = (from_us - origin_us).max(0) / width_us;
    let last = (to_us - origin_us).max(0) / width_us;
    if from_us > to_us {
        return Ok(Vec::new());
    }
    let rows = sqlx::query(concat!(
        "WITH RECURSIVE b(k) AS (SELECT $2 UNION ALL SELECT k + 1 FROM b WHERE k < $3) SELECT ",
        position_columns!(),
        " FROM b JOIN positions p ON p.object_id = $1 AND p.t_us = \
           (SELECT MIN(q.t_us) FROM positions q WHERE q.object_id = $1 \
              AND q.t_us >= $4 + b.k * $5 AND q.t_us < $4 + (b.k + 1) * $5 AND q.t_us >= $6 AND q.t_us <= $7) \
         ORDER BY b.k LIMIT $8"
    ))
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
    Ok(rows.iter().map(position_from_row).collect::<Result<_, _>>()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multi_row_sql_numbers_every_placeholder_once() {
        let sql = multi_row_sql("t (a, b)", 2, 3, "ON CONFLICT DO NOTHING");
        assert_eq!(sql, "INSERT INTO t (a, b) VALUES ($1,$2),($3,$4),($5,$6) ON CONFLICT DO NOTHING");
    }
}
