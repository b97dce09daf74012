//! Stored point clouds: the metadata of a file kept as uploaded, and the state of the background work
//! derived from it (the LAZ copy).

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError, conflict_on_unique};

/// State of a piece of background work on a cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkState {
    /// Queued, not started.
    Pending,
    /// Being done now.
    Running,
    /// Done; the product exists.
    Ready,
    /// Failed; the error column says why.
    Failed,
}

impl WorkState {
    /// The name used in the API and the database.
    pub fn as_str(self) -> &'static str {
        match self {
            WorkState::Pending => "pending",
            WorkState::Running => "running",
            WorkState::Ready => "ready",
            WorkState::Failed => "failed",
        }
    }

    fn parse(text: &str) -> Result<WorkState, sqlx::Error> {
        Ok(match text {
            "pending" => WorkState::Pending,
            "running" => WorkState::Running,
            "ready" => WorkState::Ready,
            "failed" => WorkState::Failed,
            other => return Err(sqlx::Error::Decode(format!("unknown work state `{other}`").into())),
        })
    }
}

/// A stored cloud's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudRow {
    /// Opaque id.
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// Name, unique within the site.
    pub name: String,
    /// `uav`, `tls` or `other`.
    pub kind: String,
    /// Format recognised from the bytes (`las`, `laz`, `ply`, `pcd`, `e57`, `xyz`).
    pub format: String,
    /// Format version or variant (`1.4`, `binary_little_endian`, …).
    pub format_version: Option<String>,
    /// LAS point data record format, for LAS/LAZ.
    pub point_format: Option<i64>,
    /// Number of points.
    pub points: i64,
    /// Bounds in the file's own coordinates: min x, y, z.
    pub min: [f64; 3],
    /// Bounds: max x, y, z.
    pub max: [f64; 3],
    /// Attributes present.
    pub has_intensity: bool,
    /// RGB present.
    pub has_rgb: bool,
    /// Normals present.
    pub has_normals: bool,
    /// GPS time present.
    pub has_gps_time: bool,
    /// Points per m² (see the I/O summary for the definition).
    pub density_per_m2: Option<f64>,
    /// The CRS in force: `EPSG:n`, a WKT, or none.
    pub crs: Option<String>,
    /// Where `crs` came from: `file` or `parameter`.
    pub crs_source: Option<String>,
    /// The CRS the file itself declared, when it differs from the one in force.
    pub file_crs: Option<String>,
    /// SHA-256 of the uploaded bytes (hex).
    pub sha256: String,
    /// Size of the uploaded file.
    pub bytes: i64,
    /// File name of the original inside the cloud's directory.
    pub file_name: String,
    /// State of the LAZ copy.
    pub laz_state: WorkState,
    /// Why the LAZ copy failed.
    pub laz_error: Option<String>,
    /// Size of the LAZ copy once ready.
    pub laz_bytes: Option<i64>,
    /// Upload time, µs.
    pub created_us: i64,
}

/// The column list, as a macro so queries stay `&'static str` (sqlx 0.9 refuses dynamic SQL).
macro_rules! cloud_columns {
    () => {
        "id, site_id, name, kind, format, format_version, point_format, points, \
    min_x, min_y, min_z, max_x, max_y, max_z, has_intensity, has_rgb, has_normals, has_gps_time, \
    density_per_m2, crs, crs_source, file_crs, sha256, bytes, file_name, laz_state, laz_error, laz_bytes, created_us"
    };
}

fn from_row(r: &AnyRow) -> Result<CloudRow, sqlx::Error> {
    let flag = |name: &str| -> Result<bool, sqlx::Error> { Ok(r.try_get::<i64, _>(name)? != 0) };
    let state: String = r.try_get("laz_state")?;
    Ok(CloudRow {
        id: r.try_get("id")?,
        site_id: r.try_get("site_id")?,
        name: r.try_get("name")?,
        kind: r.try_get("kind")?,
        format: r.try_get("format")?,
        format_version: r.try_get("format_version")?,
        point_format: r.try_get("point_format")?,
        points: r.try_get("points")?,
        min: [r.try_get("min_x")?, r.try_get("min_y")?, r.try_get("min_z")?],
        max: [r.try_get("max_x")?, r.try_get("max_y")?, r.try_get("max_z")?],
        has_intensity: flag("has_intensity")?,
        has_rgb: flag("has_rgb")?,
        has_normals: flag("has_normals")?,
        has_gps_time: flag("has_gps_time")?,
        density_per_m2: r.try_get("density_per_m2")?,
        crs: r.try_get("crs")?,
        crs_source: r.try_get("crs_source")?,
        file_crs: r.try_get("file_crs")?,
        sha256: r.try_get("sha256")?,
        bytes: r.try_get("bytes")?,
        file_name: r.try_get("file_name")?,
        laz_state: WorkState::parse(&state)?,
        laz_error: r.try_get("laz_error")?,
        laz_bytes: r.try_get("laz_bytes")?,
        created_us: r.try_get("created_us")?,
    })
}

/// Records a cloud whose file is already in place.
pub async fn insert(db: &Db, c: &CloudRow) -> Result<(), StorageError> {
    sqlx::query(concat!("INSERT INTO clouds (", cloud_columns!(), ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, \
         $16, $17, $18, $19, $20, $21, $22, $23, $24, $25, $26, $27, $28, $29)"))
    .bind(&c.id)
    .bind(&c.site_id)
    .bind(&c.name)
    .bind(&c.kind)
    .bind(&c.format)
    .bind(&c.format_version)
    .bind(c.point_format)
    .bind(c.points)
    .bind(c.min[0])
    .bind(c.min[1])
    .bind(c.min[2])
    .bind(c.max[0])
    .bind(c.max[1])
    .bind(c.max[2])
    .bind(c.has_intensity as i64)
    .bind(c.has_rgb as i64)
    .bind(c.has_normals as i64)
    .bind(c.has_gps_time as i64)
    .bind(c.density_per_m2)
    .bind(&c.crs)
    .bind(&c.crs_source)
    .bind(&c.file_crs)
    .bind(&c.sha256)
    .bind(c.bytes)
    .bind(&c.file_name)
    .bind(c.laz_state.as_str())
    .bind(&c.laz_error)
    .bind(c.laz_bytes)
    .bind(c.created_us)
    .execute(db.pool())
    .await
    .map_err(|e| conflict_on_unique(e, || format!("the site already has a cloud named `{}`; pass another ?name=", c.name)))?;
    Ok(())
}

/// The clouds of a site, oldest first.
pub async fn list(db: &Db, site_id: &str) -> Result<Vec<CloudRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", cloud_columns!(), " FROM clouds WHERE site_id = $1 ORDER BY created_us, id"))
        .bind(site_id)
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// One cloud of a site.
pub async fn get(db: &Db, site_id: &str, id: &str) -> Result<Option<CloudRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", cloud_columns!(), " FROM clouds WHERE site_id = $1 AND id = $2"))
        .bind(site_id)
        .bind(id)
        .fetch_optional(db.pool())
        .await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// One cloud by id, whatever its site.
pub async fn get_by_id(db: &Db, id: &str) -> Result<Option<CloudRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", cloud_columns!(), " FROM clouds WHERE id = $1")).bind(id).fetch_optional(db.pool()).await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// Every cloud whose LAZ copy is not finished (to resume after a restart).
pub async fn unfinished_laz(db: &Db) -> Result<Vec<CloudRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", cloud_columns!(), " FROM clouds WHERE laz_state IN ('pending', 'running') ORDER BY created_us"))
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// Every cloud id (to find orphaned files at start-up).
pub async fn all_ids(db: &Db) -> Result<Vec<String>, StorageError> {
    let rows = sqlx::query("SELECT id FROM clouds").fetch_all(db.pool()).await?;
    Ok(rows.iter().map(|r| r.try_get::<String, _>("id")).collect::<Result<_, _>>()?)
}

/// Records the LAZ copy's progress.
pub async fn set_laz_state(
    db: &Db,
    id: &str,
    state: WorkState,
    error: Option<&str>,
    bytes: Option<i64>,
) -> Result<(), StorageError> {
    sqlx::query("UPDATE clouds SET laz_state = $2, laz_error = $3, laz_bytes = $4 WHERE id = $1")
        .bind(id)
        .bind(state.as_str())
        .bind(error)
        .bind(bytes)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Deletes a cloud's row; `false` when it did not exist.
pub async fn delete(db: &Db, site_id: &str, id: &str) -> Result<bool, StorageError> {
    let done = sqlx::query("DELETE FROM clouds WHERE site_id = $1 AND id = $2").bind(site_id).bind(id).execute(db.pool()).await?;
    Ok(done.rows_affected() == 1)
}
