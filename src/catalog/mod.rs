//! The SQLite catalog: every table behind typed functions, one module per table group
//! (`entities`: scenarios, subjects, devices; `sessions`: sessions and their streams,
//! devices, events, annotations; `calibrations`; `models`; `scenario_models`; `jobs`;
//! `derived`; `sync`: sync-check results), each with one column list and one row mapper per table. Times and counts
//! are `u64` on both sides of the boundary (`time`).
//!
//! Bundled SQLite in WAL mode with `synchronous=NORMAL`, foreign keys on and a busy
//! timeout, so the recorder's checkpoints, the CLI and the API can share the file.
//! Migrations in `migrations/` are embedded at compile time and applied in order.

mod calibrations;
mod derived;
mod entities;
mod jobs;
pub mod kinds;
mod models;
mod scenario_models;
mod sessions;
mod sync;
mod time;

use std::path::Path;
use std::time::Duration;

use rusqlite::{Connection, OptionalExtension};

pub use calibrations::{Calibration, NewCalibration};
pub use derived::{DerivedFile, NewDerivedFile};
pub use entities::{Device, DeviceHistory, Scenario, ScenarioPatch, Subject};
pub use jobs::{Job, JobResult, JobState};
pub use models::{ModelFile, ModelRow, ModelSummary};
pub use sessions::{
    AnnotationRow, DeviceTotals, NewSession, Session, SessionDevice, SessionEvent, SessionQuery,
    SessionState, SessionSummary, StreamStats,
};
pub use sync::{NewSyncCheck, SyncCheckRow};
pub use time::now_ns;

/// Embedded migrations, in order. Append only.
const MIGRATIONS: &[(&str, &str)] = &[
    ("0001_initial", include_str!("../../migrations/0001_initial.sql")),
    ("0002_session_events", include_str!("../../migrations/0002_session_events.sql")),
    ("0003_scenario_models", include_str!("../../migrations/0003_scenario_models.sql")),
    ("0004_derived_files", include_str!("../../migrations/0004_derived_files.sql")),
    ("0005_sessions_kept_as_written", include_str!("../../migrations/0005_sessions_kept_as_written.sql")),
    ("0006_sync_checks", include_str!("../../migrations/0006_sync_checks.sql")),
    ("0007_model_files", include_str!("../../migrations/0007_model_files.sql")),
];

/// Errors of the catalog boundary.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    #[error("{what} {key:?} not found")]
    NotFound { what: &'static str, key: String },
    #[error("{what} {key:?} already exists")]
    Conflict { what: &'static str, key: String },
    #[error("catalog has schema version {found}, newer than this program knows ({known}); upgrade graspdb")]
    TooNew { found: i64, known: i64 },
    #[error("corrupt catalog value in {column}: {detail}")]
    Corrupt { column: &'static str, detail: String },
    #[error("SQLite error: {0}")]
    Sqlite(#[from] rusqlite::Error),
    #[error("cannot open the catalog {path}: {source}")]
    Open { path: String, source: rusqlite::Error },
}

pub type Result<T, E = CatalogError> = std::result::Result<T, E>;

impl CatalogError {
    /// True when SQLite gave up waiting for a lock another connection held past the busy
    /// timeout: nothing is wrong with the request or the catalog, and a retry can succeed.
    pub fn is_busy(&self) -> bool {
        let (Self::Sqlite(e) | Self::Open { source: e, .. }) = self else {
            return false;
        };
        matches!(
            e.sqlite_error_code(),
            Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked)
        )
    }
}

/// A connection to the catalog. Cheap to open; one per thread.
pub struct Catalog {
    conn: Connection,
}

impl std::fmt::Debug for Catalog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Catalog").field("path", &self.conn.path()).finish()
    }
}

impl Catalog {
    /// Opens (creating if needed) the catalog file and applies pending migrations.
    pub fn open(path: &Path) -> Result<Self> {
        let open_err = |source| CatalogError::Open { path: path.display().to_string(), source };
        let conn = Connection::open(path).map_err(open_err)?;
        let mut catalog = Self { conn };
        catalog.configure().map_err(open_err)?;
        catalog.migrate()?;
        Ok(catalog)
    }

    /// The data directory this catalog file lives in (its parent folder), where files the
    /// catalog refers to (`models/…`) are resolved; `None` for an in-memory catalog.
    pub fn data_root(&self) -> Option<std::path::PathBuf> {
        let path = self.conn.path().filter(|p| !p.is_empty())?;
        Path::new(path).parent().map(Path::to_path_buf)
    }

    /// An in-memory catalog, for tests.
    pub fn open_in_memory() -> Result<Self> {
        let mut catalog = Self { conn: Connection::open_in_memory()? };
        catalog.configure()?;
        catalog.migrate()?;
        Ok(catalog)
    }

    fn configure(&self) -> rusqlite::Result<()> {
        self.conn.busy_timeout(Duration::from_secs(10))?;
        // journal_mode returns a row; pragma_update ignores it.
        let _mode: String = self.conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))?;
        self.conn.pragma_update(None, "synchronous", "NORMAL")?;
        self.conn.pragma_update(None, "foreign_keys", "ON")?;
        Ok(())
    }

    fn migrate(&mut self) -> Result<()> {
        self.conn.execute_batch(
            "CREATE TABLE IF NOT EXISTS schema_migrations (
                 version INTEGER PRIMARY KEY, name TEXT NOT NULL, applied_ns INTEGER NOT NULL
             ) STRICT",
        )?;
        let applied: i64 =
            self.conn
                .query_row("SELECT COALESCE(MAX(version), 0) FROM schema_migrations", [], |r| r.get(0))?;
        let known = MIGRATIONS.len() as i64;
        if applied > known {
            return Err(CatalogError::TooNew { found: applied, known });
        }
        for (index, (name, sql)) in MIGRATIONS.iter().enumerate().skip(applied as usize) {
            let tx = self.conn.transaction()?;
            tx.execute_batch(sql)?;
            tx.execute(
                "INSERT INTO schema_migrations (version, name, applied_ns) VALUES (?1, ?2, ?3)",
                rusqlite::params![index as i64 + 1, name, time::Unsigned(now_ns())],
            )?;
            tx.commit()?;
        }
        Ok(())
    }

    /// The applied schema version.
    pub fn schema_version(&self) -> Result<i64> {
        Ok(self
            .conn
            .query_row("SELECT MAX(version) FROM schema_migrations", [], |r| r.get(0))
            .optional()?
            .unwrap_or(0))
    }
}

fn json_column<T: serde::de::DeserializeOwned>(column: &'static str, text: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| CatalogError::Corrupt { column, detail: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn migrations_apply_once_and_pragmas_hold() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.sqlite");
        let cat = Catalog::open(&path).unwrap();
        assert_eq!(cat.schema_version().unwrap(), MIGRATIONS.len() as i64);
        let fk: i64 = cat.conn.query_row("PRAGMA foreign_keys", [], |r| r.get(0)).unwrap();
        assert_eq!(fk, 1);
        let mode: String = cat.conn.query_row("PRAGMA journal_mode", [], |r| r.get(0)).unwrap();
        assert_eq!(mode, "wal");
        drop(cat);
        let again = Catalog::open(&path).unwrap();
        assert_eq!(again.schema_version().unwrap(), MIGRATIONS.len() as i64);
    }

    #[test]
    fn newer_catalog_is_refused() {
        let cat = Catalog::open_in_memory().unwrap();
        cat.conn.execute("INSERT INTO schema_migrations VALUES (999, 'future', 0)", []).unwrap();
        let mut cat = cat;
        assert!(matches!(cat.migrate(), Err(CatalogError::TooNew { found: 999, .. })));
    }
}
