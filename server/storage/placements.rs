//! Placements: where a cloud sits in its site's frame, and which job put it there.
//!
//! `p_site = transform · f(p_file)`, where `f` is the cloud's CRS → site-frame conversion when
//! `by_crs` is set and the identity otherwise. A georeferenced cloud with no row is placed by its CRS
//! alone (`transform` = identity); a succeeded registration or georef job writes a row that refines
//! or replaces that.

use nalgebra::Matrix4;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError};
use crate::timestamps::now_micros;

/// A stored placement.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacementRow {
    /// The placed cloud.
    pub cloud_id: String,
    /// Its site.
    pub site_id: String,
    /// `registration` or `georef`.
    pub via: String,
    /// The job that produced it.
    pub job_id: String,
    /// Apply the cloud's CRS conversion before `transform`.
    pub by_crs: bool,
    /// 4×4 (a rigid transform, or a similarity for `georef`).
    pub transform: Matrix4<f64>,
    /// When it was written, µs.
    pub updated_us: i64,
}

/// A 4×4 matrix's rows (the JSON form of transforms).
pub fn matrix_rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    [0, 1, 2, 3].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]])
}

/// A 4×4 matrix as row-major JSON.
pub fn matrix_to_json(m: &Matrix4<f64>) -> String {
    serde_json::to_string(&matrix_rows(m)).unwrap_or_default()
}

/// Parses a row-major JSON 4×4 with finite entries.
pub fn matrix_from_json(text: &str) -> Option<Matrix4<f64>> {
    let rows: [[f64; 4]; 4] = serde_json::from_str(text).ok()?;
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    m.iter().all(|v| v.is_finite()).then_some(m)
}

fn from_row(r: &AnyRow) -> Result<PlacementRow, sqlx::Error> {
    let text: String = r.try_get("transform")?;
    let transform = matrix_from_json(&text).ok_or_else(|| sqlx::Error::Decode("placement transform is not a 4x4 matrix".into()))?;
    Ok(PlacementRow {
        cloud_id: r.try_get("cloud_id")?,
        site_id: r.try_get("site_id")?,
        via: r.try_get("via")?,
        job_id: r.try_get("job_id")?,
        by_crs: r.try_get::<i64, _>("by_crs")? != 0,
        transform,
        updated_us: r.try_get("updated_us")?,
    })
}

/// Writes (or replaces) a cloud's placement.
pub async fn upsert(db: &Db, p: &PlacementRow) -> Result<(), StorageError> {
    sqlx::query(
        "INSERT INTO placements (cloud_id, site_id, via, job_id, by_crs, transform, updated_us) VALUES ($1, $2, $3, $4, $5, $6, $7) \
         ON CONFLICT (cloud_id) DO UPDATE SET via = excluded.via, job_id = excluded.job_id, by_crs = excluded.by_crs, \
         transform = excluded.transform, updated_us = excluded.updated_us",
    )
    .bind(&p.cloud_id)
    .bind(&p.site_id)
    .bind(&p.via)
    .bind(&p.job_id)
    .bind(p.by_crs as i64)
    .bind(matrix_to_json(&p.transform))
    .bind(now_micros())
    .execute(db.pool())
    .await?;
    Ok(())
}

/// A cloud's stored placement.
pub async fn get(db: &Db, cloud_id: &str) -> Result<Option<PlacementRow>, StorageError> {
    let row = sqlx::query("SELECT cloud_id, site_id, via, job_id, by_crs, transform, updated_us FROM placements WHERE cloud_id = $1")
        .bind(cloud_id)
        .fetch_optional(db.pool())
        .await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// Every stored placement of a site.
pub async fn list(db: &Db, site_id: &str) -> Result<Vec<PlacementRow>, StorageError> {
    let rows = sqlx::query("SELECT cloud_id, site_id, via, job_id, by_crs, transform, updated_us FROM placements WHERE site_id = $1 ORDER BY cloud_id")
        .bind(site_id)
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// A cloud's placement in force: its stored row, else — when it has a CRS — placement by the CRS
/// alone (`via` = `crs`, identity transform); `None` for a cloud not (yet) in the site frame.
pub async fn effective(db: &Db, cloud: &super::clouds::CloudRow) -> Result<Option<PlacementRow>, StorageError> {
    if let Some(p) = get(db, &cloud.id).await? {
        return Ok(Some(p));
    }
    Ok(cloud.crs.as_ref().map(|_| PlacementRow {
        cloud_id: cloud.id.clone(),
        site_id: cloud.site_id.clone(),
        via: "crs".into(),
        job_id: String::new(),
        by_crs: true,
        transform: Matrix4::identity(),
        updated_us: cloud.created_us,
    }))
}
