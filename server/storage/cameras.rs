//! Stored cameras: the `cameras.json` entry as posted and what the server derived from it.
//!
//! A row is checked when it is read: the calibrated [`Camera`] and the ground homography are built
//! from the stored values then, so a row that loads is one the live pipeline can use (a row that
//! cannot be built is reported as a decode error, never a panic later).

use sqlx::Row;
use sqlx::any::AnyRow;
use sitetwin_tracking::camera::{Camera, CameraRecord, Correspondence, Extrinsics, Intrinsics};
use sitetwin_tracking::homography::GroundHomography;

use super::{Db, StorageError, conflict_on_unique};
use crate::twin::camera_setup::{CalibrationReport, Prepared};

/// A stored camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRow {
    /// Opaque id (`cam_…`).
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// Name: the entry's `id`, unique per site.
    pub name: String,
    /// The entry as posted.
    pub record: CameraRecord,
    /// The intrinsics in force.
    pub intrinsics: Intrinsics,
    /// The site → camera transform in force (given or calibrated).
    pub extrinsics: Extrinsics,
    /// How the pose was obtained and how good it is.
    pub report: CalibrationReport,
    /// The ground correspondences the homography is fitted to (empty: none).
    pub ground: Vec<Correspondence>,
    /// Creation time, µs since the epoch.
    pub created_us: i64,
    /// Last replacement, µs since the epoch.
    pub updated_us: i64,
    camera: Camera,
    homography: Option<GroundHomography>,
}

impl CameraRow {
    /// A row for `record` as [`prepare`](crate::twin::camera_setup::prepare)d; errors when the
    /// derived values do not make a camera (which `prepare` rules out).
    pub fn new(id: String, site_id: String, record: CameraRecord, prepared: Prepared, now_us: i64) -> Result<CameraRow, String> {
        let camera = Camera::new(record.width, record.height, prepared.intrinsics, prepared.extrinsics).map_err(|e| e.to_string())?;
        let homography = fit_homography(&prepared.intrinsics, &prepared.ground);
        Ok(CameraRow {
            id,
            site_id,
            name: record.id.clone(),
            record,
            intrinsics: prepared.intrinsics,
            extrinsics: prepared.extrinsics,
            report: prepared.report,
            ground: prepared.ground,
            created_us: now_us,
            updated_us: now_us,
            camera,
            homography,
        })
    }

    /// The calibrated camera model.
    pub fn camera(&self) -> Camera {
        self.camera.clone()
    }

    /// The ground homography, when the camera has at least 4 ground correspondences.
    pub fn homography(&self) -> Option<GroundHomography> {
        self.homography.clone()
    }
}

fn fit_homography(intrinsics: &Intrinsics, ground: &[Correspondence]) -> Option<GroundHomography> {
    (ground.len() >= 4).then(|| GroundHomography::fit(intrinsics, ground).ok()).flatten()
}

/// The column list, as a macro so queries stay `&'static str`.
macro_rules! camera_columns {
    () => {
        "id, site_id, name, record_json, intrinsics_json, extrinsics_json, report_json, ground_json, created_us, updated_us"
    };
}

fn decode<T: serde::de::DeserializeOwned>(row: &AnyRow, column: &str) -> Result<T, sqlx::Error> {
    let text: String = row.try_get(column)?;
    serde_json::from_str(&text).map_err(|e| sqlx::Error::Decode(format!("cameras.{column}: {e}").into()))
}

fn encode<T: serde::Serialize>(value: &T) -> Result<String, StorageError> {
    serde_json::to_string(value).map_err(|e| StorageError::Database(sqlx::Error::Encode(e.into())))
}

/// The JSON columns, in column order: record, intrinsics, extrinsics, report, ground.
fn json_columns(row: &CameraRow) -> Result<[String; 5], StorageError> {
    Ok([encode(&row.record)?, encode(&row.intrinsics)?, encode(&row.extrinsics)?, encode(&row.report)?, encode(&row.ground)?])
}

fn from_row(row: &AnyRow) -> Result<CameraRow, sqlx::Error> {
    let record: CameraRecord = decode(row, "record_json")?;
    let intrinsics: Intrinsics = decode(row, "intrinsics_json")?;
    let extrinsics: Extrinsics = decode(row, "extrinsics_json")?;
    let ground: Vec<Correspondence> = decode(row, "ground_json")?;
    let id: String = row.try_get("id")?;
    let camera = Camera::new(record.width, record.height, intrinsics, extrinsics)
        .map_err(|e| sqlx::Error::Decode(format!("camera {id}: stored model is invalid: {e}").into()))?;
    Ok(CameraRow {
        site_id: row.try_get("site_id")?,
        name: row.try_get("name")?,
        report: decode(row, "report_json")?,
        homography: fit_homography(&intrinsics, &ground),
        created_us: row.try_get("created_us")?,
        updated_us: row.try_get("updated_us")?,
        id,
        record,
        intrinsics,
        extrinsics,
        ground,
        camera,
    })
}

fn name_taken(name: &str) -> String {
    format!("the site already has a camera named `{name}`; give the entry another `id` or PUT to replace that camera")
}

/// Stores a new camera; [`StorageError::Conflict`] when the site already has one of that name.
pub async fn insert(db: &Db, row: &CameraRow) -> Result<(), StorageError> {
    let [record, intrinsics, extrinsics, report, ground] = json_columns(row)?;
    sqlx::query(concat!("INSERT INTO cameras (", camera_columns!(), ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)"))
        .bind(&row.id)
        .bind(&row.site_id)
        .bind(&row.name)
        .bind(record)
        .bind(intrinsics)
        .bind(extrinsics)
        .bind(report)
        .bind(ground)
        .bind(row.created_us)
        .bind(row.updated_us)
        .execute(db.pool())
        .await
        .map_err(|e| conflict_on_unique(e, || name_taken(&row.name)))?;
    Ok(())
}

/// Replaces everything but the id, site and creation time; `false` when the camera does not exist.
pub async fn replace(db: &Db, row: &CameraRow) -> Result<bool, StorageError> {
    let [record, intrinsics, extrinsics, report, ground] = json_columns(row)?;
    let done = sqlx::query(
        "UPDATE cameras SET name = $2, record_json = $3, intrinsics_json = $4, extrinsics_json = $5, report_json = $6, \
         ground_json = $7, updated_us = $8 WHERE id = $1",
    )
    .bind(&row.id)
    .bind(&row.name)
    .bind(record)
    .bind(intrinsics)
    .bind(extrinsics)
    .bind(report)
    .bind(ground)
    .bind(row.updated_us)
    .execute(db.pool())
    .await
    .map_err(|e| conflict_on_unique(e, || name_taken(&row.name)))?;
    Ok(done.rows_affected() == 1)
}

/// Replaces a camera's pose and report, only if it is still at revision `expected_updated_us` (a
/// refinement computed from an older pose must not overwrite an edit made meanwhile); `false` when
/// the camera changed or was deleted since. The entry, intrinsics and ground correspondences stay.
pub async fn replace_pose(
    db: &Db,
    id: &str,
    expected_updated_us: i64,
    extrinsics: &Extrinsics,
    report: &CalibrationReport,
    updated_us: i64,
) -> Result<bool, StorageError> {
    let done = sqlx::query("UPDATE cameras SET extrinsics_json = $2, report_json = $3, updated_us = $4 WHERE id = $1 AND updated_us = $5")
        .bind(id)
        .bind(encode(extrinsics)?)
        .bind(encode(report)?)
        .bind(updated_us)
        .bind(expected_updated_us)
        .execute(db.pool())
        .await?;
    Ok(done.rows_affected() == 1)
}

/// A site's cameras, oldest first.
pub async fn list_for_site(db: &Db, site_id: &str) -> Result<Vec<CameraRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", camera_columns!(), " FROM cameras WHERE site_id = $1 ORDER BY created_us, id"))
        .bind(site_id)
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// One camera by id.
pub async fn get(db: &Db, id: &str) -> Result<Option<CameraRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", camera_columns!(), " FROM cameras WHERE id = $1")).bind(id).fetch_optional(db.pool()).await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// Deletes a camera; `false` when it did not exist.
pub async fn delete(db: &Db, id: &str) -> Result<bool, StorageError> {
    let done = sqlx::query("DELETE FROM cameras WHERE id = $1").bind(id).execute(db.pool()).await?;
    Ok(done.rows_affected() == 1)
}
