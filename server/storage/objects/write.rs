//! Writes: one [`WriteBatch`] per transaction of multi-row upserts, inserts and smoothed revisions,
//! plus the deletes of retention and the per-site progress row.

use std::collections::{BTreeMap, HashMap};

use sqlx::AssertSqlSafe;
use sqlx::Row;

use super::{ObjectRow, PositionRow, SourceRow};
use crate::storage::{Backend, Db, StorageError};
use crate::twin::FusedStep;

/// Everything one writer transaction stores, aggregated from a run of steps so that each object and
/// binding appears once (PostgreSQL refuses an upsert touching a row twice in one statement).
#[derive(Debug, Default)]
pub struct WriteBatch {
    objects: BTreeMap<String, ObjectRow>,
    bindings: BTreeMap<(String, String, i64), (String, i64, i64)>,
    positions: BTreeMap<(String, i64), (String, PositionRow)>,
    progress: HashMap<String, i64>,
    revisions: BTreeMap<(String, i64), Revision>,
}

/// The smoothed values of one stored position: what a revision changes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Revision {
    position: [f64; 3],
    wgs84: [f64; 3],
    covariance: [f64; 6],
    velocity: [f64; 3],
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
            let row = PositionRow {
                object_id: o.id.clone(),
                t_us: t,
                position: o.position,
                wgs84: o.wgs84,
                covariance: upper_triangle(&o.covariance),
                velocity: o.velocity,
                method: o.method.clone(),
                predicted: o.predicted,
                degraded: o.degraded,
                smoothed: false,
                sources,
                map_version: step.map_version,
            };
            // The first delivery of a (object, t) wins, as it does against stored rows.
            self.positions.entry((o.id.clone(), t)).or_insert((step.site_id.clone(), row));
        }
    }

    /// Adds a smoothed revision of a step added before (in this batch or an earlier one). It
    /// touches no object, binding or progress row: a revision names nothing new.
    pub fn revise(&mut self, step: &FusedStep) {
        let t = step.t_micros();
        for o in &step.objects {
            let r = Revision { position: o.position, wgs84: o.wgs84, covariance: upper_triangle(&o.covariance), velocity: o.velocity };
            // The newest revision wins: a step revised at a pause and again once final.
            self.revisions.insert((o.id.clone(), t), r);
        }
    }

    /// Number of position rows, inserted or revised.
    pub fn positions(&self) -> usize {
        self.positions.len() + self.revisions.len()
    }

    /// True when nothing would be written.
    pub fn is_empty(&self) -> bool {
        self.progress.is_empty() && self.revisions.is_empty()
    }
}

/// xx, xy, xz, yy, yz, zz of a symmetric 3×3 matrix, the stored order.
fn upper_triangle(c: &[[f64; 3]; 3]) -> [f64; 6] {
    [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]]
}

/// Rows per multi-row INSERT. PostgreSQL: 400 positions × 24 columns = 9600 parameters (its limit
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
    push_values(&mut sql, cols, rows);
    sql.push(' ');
    sql.push_str(tail);
    sql
}

/// `($1,…),(…)`: `rows` rows of `cols` placeholders, numbered from 1.
fn push_values(sql: &mut String, cols: usize, rows: usize) {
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
    cxx, cxy, cxz, cyy, cyz, czz, vx, vy, vz, method, predicted, degraded, smoothed, sources, map_version)";
const POSITIONS_COLS: usize = 24;
const POSITIONS_TAIL: &str = "ON CONFLICT (object_id, t_us) DO NOTHING";

/// Binds one position row's 24 values onto a query.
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
    q.bind(p.method.clone()).bind(p.predicted as i64).bind(p.degraded as i64).bind(p.smoothed as i64).bind(sources).bind(p.map_version)
}

/// The revised columns, in the order [`bind_revision`] binds them after (object_id, t_us).
const REVISION_COLS: [&str; 15] = ["x", "y", "z", "lat", "lon", "h", "cxx", "cxy", "cxz", "cyy", "cyz", "czz", "vx", "vy", "vz"];

/// `UPDATE positions … FROM` a `VALUES` list of `rows` revisions: only rows that exist change (one
/// statement for SQLite and PostgreSQL; the CTE names the columns, which SQLite's `VALUES` cannot).
fn revision_sql(rows: usize) -> String {
    let mut values = String::new();
    push_values(&mut values, 2 + REVISION_COLS.len(), rows);
    let set: Vec<String> = REVISION_COLS.iter().map(|c| format!("{c} = v.{c}")).collect();
    format!(
        "WITH v (object_id, t_us, {}) AS (VALUES {values}) UPDATE positions SET {}, smoothed = 1 \
         FROM v WHERE positions.object_id = v.object_id AND positions.t_us = v.t_us",
        REVISION_COLS.join(", "),
        set.join(", ")
    )
}

/// Applies revisions with multi-row statements inside `conn`'s transaction.
async fn update_revisions(backend: Backend, conn: &mut sqlx::AnyConnection, rows: &[(&(String, i64), &Revision)]) -> Result<(), sqlx::Error> {
    let per = rows_per_statement(backend);
    for chunk in rows.chunks(per) {
        let mut q = sqlx::query(AssertSqlSafe(revision_sql(chunk.len())));
        for ((object_id, t_us), r) in chunk {
            q = q.bind(object_id.clone()).bind(*t_us);
            for v in r.position.iter().chain(&r.wgs84).chain(&r.covariance).chain(&r.velocity) {
                q = q.bind(*v);
            }
        }
        q.execute(&mut *conn).await?;
    }
    Ok(())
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
    // After the inserts: a revision may revise a step of this very batch.
    let revisions: Vec<_> = batch.revisions.iter().collect();
    update_revisions(db.backend(), &mut tx, &revisions).await?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multi_row_sql_numbers_every_placeholder_once() {
        let sql = multi_row_sql("t (a, b)", 2, 3, "ON CONFLICT DO NOTHING");
        assert_eq!(sql, "INSERT INTO t (a, b) VALUES ($1,$2),($3,$4),($5,$6) ON CONFLICT DO NOTHING");
    }

    #[test]
    fn revision_sql_numbers_its_values_and_sets_every_revised_column() {
        let sql = revision_sql(2);
        assert!(sql.starts_with("WITH v (object_id, t_us, x, y, z, lat, lon, h, cxx, cxy, cxz, cyy, cyz, czz, vx, vy, vz) AS (VALUES ($1,$2,"), "{sql}");
        assert!(sql.contains("$17),($18,") && sql.contains("$34)) UPDATE positions SET x = v.x,"), "{sql}");
        assert!(sql.ends_with("vz = v.vz, smoothed = 1 FROM v WHERE positions.object_id = v.object_id AND positions.t_us = v.t_us"), "{sql}");
    }
}

