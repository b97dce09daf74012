//! A small migration runner over the files in `migrations/`, embedded at compile time.
//!
//! sqlx's own migrator needs its proc-macro crate to embed files; ours is a table of versions and a
//! transaction per migration, which is all the two backends need. A migration that fails leaves the
//! database as it was (PostgreSQL and SQLite both have transactional DDL).

use super::{Backend, Db, StorageError};

/// The migrations, in order. Append only: never edit one that has shipped.
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (1, "foundation", include_str!("../../migrations/0001_foundation.sql")),
    (2, "registrations_map", include_str!("../../migrations/0002_registrations_map.sql")),
    (3, "cameras", include_str!("../../migrations/0003_cameras.sql")),
    (4, "objects", include_str!("../../migrations/0004_objects.sql")),
    (5, "ingest", include_str!("../../migrations/0005_ingest.sql")),
    (6, "smoothed_positions", include_str!("../../migrations/0006_smoothed_positions.sql")),
];

pub(super) async fn run(db: &Db) -> Result<(), StorageError> {
    let pool = db.pool();
    sqlx::raw_sql(
        "CREATE TABLE IF NOT EXISTS schema_migrations (version BIGINT PRIMARY KEY, name TEXT NOT NULL, applied_us BIGINT NOT NULL)",
    )
    .execute(pool)
    .await?;
    for &(version, name, sql) in MIGRATIONS {
        let mut tx = pool.begin().await?;
        if db.backend() == Backend::Postgres {
            // Serialise concurrent start-ups of several servers on one database.
            sqlx::query("SELECT pg_advisory_xact_lock(7215001)").execute(&mut *tx).await?;
        }
        let applied: Option<(i64,)> = sqlx::query_as("SELECT version FROM schema_migrations WHERE version = $1")
            .bind(version)
            .fetch_optional(&mut *tx)
            .await?;
        if applied.is_some() {
            continue;
        }
        sqlx::raw_sql(sql).execute(&mut *tx).await.map_err(|source| StorageError::Migration { version, source })?;
        sqlx::query("INSERT INTO schema_migrations (version, name, applied_us) VALUES ($1, $2, $3)")
            .bind(version)
            .bind(name)
            .bind(crate::timestamps::now_micros())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        tracing::info!(version, name, "applied migration");
    }
    Ok(())
}
