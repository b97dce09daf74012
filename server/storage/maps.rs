//! Site maps: the build jobs and the versions they store. A version is written once and never
//! changed; the current version of a site is its highest.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError};
use crate::timestamps::now_micros;

/// A map build job.
#[derive(Debug, Clone, PartialEq)]
pub struct MapBuildRow {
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
    /// The version it produced.
    pub version: Option<i64>,
    /// Submission time, µs.
    pub created_us: i64,
    /// End time, µs.
    pub finished_us: Option<i64>,
}

/// A stored map version.
#[derive(Debug, Clone, PartialEq)]
pub struct MapVersionRow {
    /// The site.
    pub site_id: String,
    /// 1, 2, … per site.
    pub version: i64,
    /// The build that made it.
    pub build_id: String,
    /// Points in the LAZ.
    pub points: i64,
    /// Size of the LAZ.
    pub bytes: i64,
    /// Bounds (site frame): min.
    pub min: [f64; 3],
    /// Bounds: max.
    pub max: [f64; 3],
    /// JSON per source.
    pub sources: String,
    /// JSON report.
    pub report: String,
    /// JSON level-of-detail description.
    pub lod: String,
    /// Creation time, µs.
    pub created_us: i64,
}

fn build_from_row(r: &AnyRow) -> Result<MapBuildRow, sqlx::Error> {
    Ok(MapBuildRow {
        id: r.try_get("id")?,
        site_id: r.try_get("site_id")?,
        state: r.try_get("state")?,
        reason: r.try_get("reason")?,
        error: r.try_get("error")?,
        version: r.try_get("version")?,
        created_us: r.try_get("created_us")?,
        finished_us: r.try_get("finished_us")?,
    })
}

fn version_from_row(r: &AnyRow) -> Result<MapVersionRow, sqlx::Error> {
    Ok(MapVersionRow {
        site_id: r.try_get("site_id")?,
        version: r.try_get("version")?,
        build_id: r.try_get("build_id")?,
        points: r.try_get("points")?,
        bytes: r.try_get("bytes")?,
        min: [r.try_get("min_x")?, r.try_get("min_y")?, r.try_get("min_z")?],
        max: [r.try_get("max_x")?, r.try_get("max_y")?, r.try_get("max_z")?],
        sources: r.try_get("sources")?,
        report: r.try_get("report")?,
        lod: r.try_get("lod")?,
        created_us: r.try_get("created_us")?,
    })
}

macro_rules! build_columns {
    () => {
        "id, site_id, state, reason, error, version, created_us, finished_us"
    };
}
macro_rules! version_columns {
    () => {
        "site_id, version, build_id, points, bytes, min_x, min_y, min_z, max_x, max_y, max_z, sources, report, lod, created_us"
    };
}

/// Records a queued build.
pub async fn insert_build(db: &Db, site_id: &str, id: &str, reason: &str) -> Result<MapBuildRow, StorageError> {
    let row = MapBuildRow {
        id: id.to_string(),
        site_id: site_id.to_string(),
        state: "queued".into(),
        reason: reason.to_string(),
        error: None,
        version: None,
        created_us: now_micros(),
        finished_us: None,
    };
    sqlx::query(concat!("INSERT INTO map_builds (", build_columns!(), ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8)"))
        .bind(&row.id)
        .bind(&row.site_id)
        .bind(&row.state)
        .bind(&row.reason)
        .bind(&row.error)
        .bind(row.version)
        .bind(row.created_us)
        .bind(row.finished_us)
        .execute(db.pool())
        .await?;
    Ok(row)
}

/// One build.
pub async fn get_build(db: &Db, id: &str) -> Result<Option<MapBuildRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", build_columns!(), " FROM map_builds WHERE id = $1")).bind(id).fetch_optional(db.pool()).await?;
    Ok(row.as_ref().map(build_from_row).transpose()?)
}

/// Builds that never finished (to queue again at start-up).
pub async fn unfinished_builds(db: &Db) -> Result<Vec<MapBuildRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", build_columns!(), " FROM map_builds WHERE state IN ('queued', 'running') ORDER BY created_us"))
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(build_from_row).collect::<Result<_, _>>()?)
}

/// A site's build that is queued and not yet started, if any (a new request joins it).
pub async fn queued_build(db: &Db, site_id: &str) -> Result<Option<MapBuildRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", build_columns!(), " FROM map_builds WHERE site_id = $1 AND state = 'queued' ORDER BY created_us LIMIT 1"))
        .bind(site_id)
        .fetch_optional(db.pool())
        .await?;
    Ok(row.as_ref().map(build_from_row).transpose()?)
}

/// Sets a build's state.
pub async fn set_build_state(db: &Db, id: &str, state: &str, error: Option<&str>, version: Option<i64>) -> Result<(), StorageError> {
    let finished = (state == "succeeded" || state == "failed").then(now_micros);
    sqlx::query("UPDATE map_builds SET state = $2, error = $3, version = $4, finished_us = $5 WHERE id = $1")
        .bind(id)
        .bind(state)
        .bind(error)
        .bind(version)
        .bind(finished)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Stores a new version.
pub async fn insert_version(db: &Db, v: &MapVersionRow) -> Result<(), StorageError> {
    sqlx::query(concat!(
        "INSERT INTO map_versions (",
        version_columns!(),
        ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)"
    ))
    .bind(&v.site_id)
    .bind(v.version)
    .bind(&v.build_id)
    .bind(v.points)
    .bind(v.bytes)
    .bind(v.min[0])
    .bind(v.min[1])
    .bind(v.min[2])
    .bind(v.max[0])
    .bind(v.max[1])
    .bind(v.max[2])
    .bind(&v.sources)
    .bind(&v.report)
    .bind(&v.lod)
    .bind(v.created_us)
    .execute(db.pool())
    .await?;
    Ok(())
}

/// A site's versions, oldest first.
pub async fn list_versions(db: &Db, site_id: &str) -> Result<Vec<MapVersionRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", version_columns!(), " FROM map_versions WHERE site_id = $1 ORDER BY version"))
        .bind(site_id)
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(version_from_row).collect::<Result<_, _>>()?)
}

/// One version, or the current (highest) one when `version` is `None`.
pub async fn get_version(db: &Db, site_id: &str, version: Option<i64>) -> Result<Option<MapVersionRow>, StorageError> {
    let row = match version {
        Some(v) => {
            sqlx::query(concat!("SELECT ", version_columns!(), " FROM map_versions WHERE site_id = $1 AND version = $2"))
                .bind(site_id)
                .bind(v)
                .fetch_optional(db.pool())
                .await?
        }
        None => {
            sqlx::query(concat!("SELECT ", version_columns!(), " FROM map_versions WHERE site_id = $1 ORDER BY version DESC LIMIT 1"))
                .bind(site_id)
                .fetch_optional(db.pool())
                .await?
        }
    };
    Ok(row.as_ref().map(version_from_row).transpose()?)
}
