//! Sites: a name and an optional geodetic origin that defines the site frame (local ENU).

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError, conflict_on_unique};
use crate::timestamps::now_micros;

/// WGS84 geodetic origin of a site frame: latitude and longitude in degrees, ellipsoidal height in
/// metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
    /// Ellipsoidal height, metres.
    pub h: f64,
}

/// A stored site.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteRow {
    /// Opaque id.
    pub id: String,
    /// Unique name.
    pub name: String,
    /// Geodetic origin, once known.
    pub origin: Option<Origin>,
    /// Creation time, µs since the epoch.
    pub created_us: i64,
    /// Last change, µs since the epoch.
    pub updated_us: i64,
}

/// A change to a site; `None` leaves a field alone, `Some(None)` clears the origin.
#[derive(Debug, Clone, Default)]
pub struct SitePatch {
    /// New name.
    pub name: Option<String>,
    /// New origin, or `Some(None)` to clear it.
    pub origin: Option<Option<Origin>>,
}

/// The column list, as a macro so queries stay `&'static str` (sqlx 0.9 refuses dynamic SQL).
macro_rules! site_columns {
    () => {
        "id, name, origin_lat, origin_lon, origin_h, created_us, updated_us"
    };
}

fn from_row(row: &AnyRow) -> Result<SiteRow, sqlx::Error> {
    let lat: Option<f64> = row.try_get("origin_lat")?;
    let lon: Option<f64> = row.try_get("origin_lon")?;
    let h: Option<f64> = row.try_get("origin_h")?;
    Ok(SiteRow {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        origin: match (lat, lon, h) {
            (Some(lat), Some(lon), Some(h)) => Some(Origin { lat, lon, h }),
            _ => None,
        },
        created_us: row.try_get("created_us")?,
        updated_us: row.try_get("updated_us")?,
    })
}

fn name_taken(name: &str) -> String {
    format!("a site named `{name}` already exists; choose another name")
}

/// Creates a site.
pub async fn insert(db: &Db, name: &str, origin: Option<Origin>) -> Result<SiteRow, StorageError> {
    let now = now_micros();
    let row = SiteRow { id: crate::ids::new_id("site"), name: name.to_string(), origin, created_us: now, updated_us: now };
    sqlx::query(concat!("INSERT INTO sites (", site_columns!(), ") VALUES ($1, $2, $3, $4, $5, $6, $7)"))
        .bind(&row.id)
        .bind(&row.name)
        .bind(origin.map(|o| o.lat))
        .bind(origin.map(|o| o.lon))
        .bind(origin.map(|o| o.h))
        .bind(now)
        .bind(now)
        .execute(db.pool())
        .await
        .map_err(|e| conflict_on_unique(e, || name_taken(name)))?;
    Ok(row)
}

/// Every site, oldest first.
pub async fn list(db: &Db) -> Result<Vec<SiteRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", site_columns!(), " FROM sites ORDER BY created_us, id")).fetch_all(db.pool()).await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// One site by id.
pub async fn get(db: &Db, id: &str) -> Result<Option<SiteRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", site_columns!(), " FROM sites WHERE id = $1")).bind(id).fetch_optional(db.pool()).await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// Applies a patch; `None` when the site does not exist.
pub async fn update(db: &Db, id: &str, patch: &SitePatch) -> Result<Option<SiteRow>, StorageError> {
    let mut tx = db.pool().begin().await?;
    let Some(row) = sqlx::query(concat!("SELECT ", site_columns!(), " FROM sites WHERE id = $1")).bind(id).fetch_optional(&mut *tx).await?
    else {
        return Ok(None);
    };
    let mut site = from_row(&row)?;
    if let Some(name) = &patch.name {
        site.name = name.clone();
    }
    if let Some(origin) = patch.origin {
        site.origin = origin;
    }
    site.updated_us = now_micros().max(site.updated_us);
    sqlx::query("UPDATE sites SET name = $2, origin_lat = $3, origin_lon = $4, origin_h = $5, updated_us = $6 WHERE id = $1")
        .bind(&site.id)
        .bind(&site.name)
        .bind(site.origin.map(|o| o.lat))
        .bind(site.origin.map(|o| o.lon))
        .bind(site.origin.map(|o| o.h))
        .bind(site.updated_us)
        .execute(&mut *tx)
        .await
        .map_err(|e| conflict_on_unique(e, || name_taken(&site.name)))?;
    tx.commit().await?;
    Ok(Some(site))
}

/// Sets the origin only if the site has none yet (the first georeferenced cloud may supply it).
/// Returns whether it was set.
pub async fn set_origin_if_unset(db: &Db, id: &str, origin: Origin) -> Result<bool, StorageError> {
    let done = sqlx::query(
        "UPDATE sites SET origin_lat = $2, origin_lon = $3, origin_h = $4, updated_us = $5 WHERE id = $1 AND origin_lat IS NULL",
    )
    .bind(id)
    .bind(origin.lat)
    .bind(origin.lon)
    .bind(origin.h)
    .bind(now_micros())
    .execute(db.pool())
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Deletes a site and its clouds' and cameras' rows; returns the ids of the clouds that were removed
/// so their files can be deleted, or `None` when the site did not exist.
pub async fn delete(db: &Db, id: &str) -> Result<Option<Vec<String>>, StorageError> {
    let mut tx = db.pool().begin().await?;
    let clouds: Vec<String> = sqlx::query("SELECT id FROM clouds WHERE site_id = $1")
        .bind(id)
        .fetch_all(&mut *tx)
        .await?
        .iter()
        .map(|r| r.try_get::<String, _>("id"))
        .collect::<Result<_, _>>()?;
    // Explicit rather than relying on ON DELETE CASCADE alone, so the behaviour does not hinge on
    // SQLite's per-connection foreign_keys pragma.
    sqlx::query("DELETE FROM clouds WHERE site_id = $1").bind(id).execute(&mut *tx).await?;
    sqlx::query("DELETE FROM cameras WHERE site_id = $1").bind(id).execute(&mut *tx).await?;
    sqlx::query("DELETE FROM positions WHERE site_id = $1").bind(id).execute(&mut *tx).await?;
    sqlx::query("DELETE FROM object_bindings WHERE object_id IN (SELECT id FROM objects WHERE site_id = $1)").bind(id).execute(&mut *tx).await?;
    sqlx::query("DELETE FROM objects WHERE site_id = $1").bind(id).execute(&mut *tx).await?;
    sqlx::query("DELETE FROM object_progress WHERE site_id = $1").bind(id).execute(&mut *tx).await?;
    let gone = sqlx::query("DELETE FROM sites WHERE id = $1").bind(id).execute(&mut *tx).await?;
    if gone.rows_affected() == 0 {
        return Ok(None);
    }
    tx.commit().await?;
    Ok(Some(clouds))
}
