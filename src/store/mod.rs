//! The MoCap database: SQLite through sqlx, the only module with SQL.
//!
//! - [`open`] creates or opens a database file (WAL, foreign keys) and applies the embedded
//!   migrations (`migrations/`), so an older database is upgraded on open.
//! - [`ingest()`] turns BVH files (+ a manifest) into clips, frames, momentum samples and
//!   perturbation events, one transaction per batch; idempotent by content hash.
//! - [`load_index`] reads everything back into the engine's [`crate::engine::index::Index`].
//! - [`stats()`] summarises a database (`recoil db stats`); [`sample`] builds the sample database;
//!   [`snapshot`] copies one consistently (`recoil db snapshot`) with its content hash.
//!
//! The API is async (tokio); CPU work (parsing, kinematics, momenta, blob decoding) runs on
//! rayon inside `spawn_blocking`, never on the reactor.

pub mod codec;
pub mod detect;
pub mod ingest;
pub mod load;
pub mod prepare;
pub mod sample;
pub mod snapshot;
pub mod stats;
mod write;

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

pub use ingest::{IngestOptions, IngestReport, Progress, ingest};
pub use load::{LoadStats, load_index, load_index_with_stats, reload, replicate_events};
pub use sqlx::SqlitePool;
pub use stats::{DbStats, stats};

/// The embedded migrations (`migrations/*.sql`), applied by [`open`].
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations");

/// What can go wrong in the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database {path}: {source}")]
    Open { path: PathBuf, source: sqlx::Error },
    #[error("database {path}: migration failed: {source}")]
    Migrate {
        path: PathBuf,
        source: sqlx::migrate::MigrateError,
    },
    #[error("database: {0}")]
    Sql(#[from] sqlx::Error),
    /// A stored row that does not decode (corrupt blob, unknown label).
    #[error("database row {table}#{id}: {message}")]
    Corrupt {
        table: &'static str,
        id: i64,
        message: String,
    },
    /// The manifest names something that is not there (missing file, joint or label).
    #[error("{0}")]
    Manifest(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("background task failed: {0}")]
    Task(String),
}

/// Opens (creating if needed) a database file: WAL journal, `synchronous = NORMAL` (a killed
/// process loses nothing committed; a power cut may lose the last transactions, never
/// consistency), foreign keys on, and every pending migration applied.
pub async fn open(path: &Path) -> Result<SqlitePool, StoreError> {
    let pool = open_unmigrated(path).await?;
    MIGRATOR
        .run(&pool)
        .await
        .map_err(|source| StoreError::Migrate {
            path: path.into(),
            source,
        })?;
    Ok(pool)
}

/// Opens a database file without applying migrations (tests of the upgrade path).
pub async fn open_unmigrated(path: &Path) -> Result<SqlitePool, StoreError> {
    let err = |source| StoreError::Open {
        path: path.into(),
        source,
    };
    let opts = SqliteConnectOptions::from_str("sqlite:")
        .map_err(err)?
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    SqlitePoolOptions::new()
        .max_connections(4)
        .connect_with(opts)
        .await
        .map_err(err)
}

/// Runs CPU work off the reactor.
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, StoreError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| StoreError::Task(e.to_string()))
}
