//! Storage: one sqlx `Any` pool over SQLite (the embedded default) or PostgreSQL (production).
//!
//! Queries are runtime-checked and written in the dialect both backends share (`$n` placeholders,
//! TEXT/BIGINT/DOUBLE PRECISION), so CI builds without a live database and one test suite runs
//! against both. Each resource has its own module with its row type and queries.

pub mod cameras;
pub mod clouds;
pub mod ingest;
mod migrate;
pub mod objects;
pub mod maps;
pub mod placements;
pub mod registrations;
pub mod sites;
pub mod tokens;

use std::time::Duration;

use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::{AnyPool, Executor};

/// Which database is behind the pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Embedded SQLite file (WAL, synchronous=FULL so an acknowledged write survives a crash).
    Sqlite,
    /// PostgreSQL server.
    Postgres,
}

/// Errors from the storage layer.
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// The URL names no backend we support.
    #[error("unsupported database URL `{0}`: use sqlite://PATH or postgres://USER@HOST:PORT/DB")]
    UnsupportedUrl(String),
    /// A uniqueness constraint was violated (a name already taken).
    #[error("{0}")]
    Conflict(String),
    /// The database failed or could not be reached.
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    /// A migration failed.
    #[error("migration {version} failed: {source}")]
    Migration {
        /// The migration's version number.
        version: i64,
        /// What went wrong.
        source: sqlx::Error,
    },
}

/// The database handle shared by the whole server (cheap to clone).
#[derive(Debug, Clone)]
pub struct Db {
    pool: AnyPool,
    backend: Backend,
}

impl Db {
    /// Connects, configures the connections and runs the migrations.
    pub async fn connect(url: &str) -> Result<Db, StorageError> {
        sqlx::any::install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            Backend::Postgres
        } else {
            return Err(StorageError::UnsupportedUrl(url.to_string()));
        };
        let options: AnyConnectOptions = url.parse()?;
        let pool = AnyPoolOptions::new()
            .max_connections(if backend == Backend::Sqlite { 4 } else { 8 })
            .acquire_timeout(Duration::from_secs(10))
            .after_connect(move |conn, _meta| {
                Box::pin(async move {
                    if backend == Backend::Sqlite {
                        // mmap_size: reads map the file instead of copying each page out of the OS
                        // cache with pread, which a history page of 1000 positions does ~1000 times
                        // (one object's rows are spread over the table). 2147418112 is SQLite's
                        // default compile-time cap (SQLITE_MAX_MMAP_SIZE); beyond it pages are read
                        // as before. Writes still go through write(); WAL frames are not mapped.
                        conn.execute(
                            "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; \
                             PRAGMA foreign_keys = ON; PRAGMA busy_timeout = 10000; PRAGMA mmap_size = 2147418112;",
                        )
                        .await?;
                    }
                    Ok(())
                })
            })
            .connect_with(options)
            .await?;
        let db = Db { pool, backend };
        migrate::run(&db).await?;
        Ok(db)
    }

    /// The backend in use.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The underlying pool.
    pub fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// True when the database answers a trivial query.
    pub async fn ping(&self) -> bool {
        sqlx::query("SELECT 1").execute(&self.pool).await.is_ok()
    }

    /// Closes every connection (at shutdown).
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// Maps a unique-constraint violation to [`StorageError::Conflict`] with the given message.
pub(crate) fn conflict_on_unique(e: sqlx::Error, message: impl FnOnce() -> String) -> StorageError {
    if let sqlx::Error::Database(db) = &e {
        if db.is_unique_violation() {
            return StorageError::Conflict(message());
        }
    }
    StorageError::Database(e)
}
