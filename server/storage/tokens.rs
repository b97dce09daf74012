//! API tokens: a role and the SHA-256 of the secret (the secret itself is shown once, never stored).

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError};
use crate::timestamps::now_micros;

/// What a token may do. Ordered: a stronger role can do everything a weaker one can.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Read everything.
    Viewer,
    /// Read, and write data (uploads, detections, registrations).
    Ingest,
    /// Everything, including token management.
    Admin,
}

impl Role {
    /// The name used in the API, the CLI and the database.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Ingest => "ingest",
            Role::Admin => "admin",
        }
    }

    /// Parses a role name.
    pub fn parse(text: &str) -> Option<Role> {
        match text {
            "viewer" => Some(Role::Viewer),
            "ingest" => Some(Role::Ingest),
            "admin" => Some(Role::Admin),
            _ => None,
        }
    }
}

/// A stored token (without its secret).
#[derive(Debug, Clone, PartialEq)]
pub struct TokenRow {
    /// Opaque id, used to revoke it.
    pub id: String,
    /// Optional label.
    pub name: Option<String>,
    /// Its role.
    pub role: Role,
    /// Creation time, µs.
    pub created_us: i64,
    /// Revocation time, µs, once revoked.
    pub revoked_us: Option<i64>,
}

fn from_row(row: &AnyRow) -> Result<TokenRow, sqlx::Error> {
    let role: String = row.try_get("role")?;
    Ok(TokenRow {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        role: Role::parse(&role).ok_or_else(|| sqlx::Error::Decode(format!("unknown role `{role}` in tokens table").into()))?,
        created_us: row.try_get("created_us")?,
        revoked_us: row.try_get("revoked_us")?,
    })
}

/// Creates a token; returns its row and the secret (shown to the user once).
pub async fn create(db: &Db, role: Role, name: Option<&str>) -> Result<(TokenRow, String), StorageError> {
    let secret = crate::ids::new_token();
    let row = TokenRow { id: crate::ids::new_id("tok"), name: name.map(str::to_string), role, created_us: now_micros(), revoked_us: None };
    sqlx::query("INSERT INTO tokens (id, name, role, hash, created_us) VALUES ($1, $2, $3, $4, $5)")
        .bind(&row.id)
        .bind(&row.name)
        .bind(role.as_str())
        .bind(crate::ids::sha256_hex(secret.as_bytes()))
        .bind(row.created_us)
        .execute(db.pool())
        .await?;
    Ok((row, secret))
}

/// Every token, newest first.
pub async fn list(db: &Db) -> Result<Vec<TokenRow>, StorageError> {
    let rows = sqlx::query("SELECT id, name, role, created_us, revoked_us FROM tokens ORDER BY created_us DESC, id")
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// Revokes a token; `false` when no such token exists. Revoking twice keeps the first time.
pub async fn revoke(db: &Db, id: &str) -> Result<bool, StorageError> {
    let done = sqlx::query("UPDATE tokens SET revoked_us = COALESCE(revoked_us, $2) WHERE id = $1")
        .bind(id)
        .bind(now_micros())
        .execute(db.pool())
        .await?;
    Ok(done.rows_affected() == 1)
}

/// The live (unrevoked) token whose secret is `secret`, if any.
pub async fn authenticate(db: &Db, secret: &str) -> Result<Option<TokenRow>, StorageError> {
    let row = sqlx::query("SELECT id, name, role, created_us, revoked_us FROM tokens WHERE hash = $1 AND revoked_us IS NULL")
        .bind(crate::ids::sha256_hex(secret.as_bytes()))
        .fetch_optional(db.pool())
        .await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// How many live tokens exist (the server warns at start-up when there are none).
pub async fn count_live(db: &Db) -> Result<i64, StorageError> {
    let row = sqlx::query("SELECT COUNT(*) AS n FROM tokens WHERE revoked_us IS NULL").fetch_one(db.pool()).await?;
    Ok(row.try_get("n")?)
}
