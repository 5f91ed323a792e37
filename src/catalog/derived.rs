//! Files derived from sessions by recognition (table `derived_files`).

use rusqlite::params;
use serde::Serialize;

use super::time::{get_u64, u};
use super::{json_column, now_ns, Catalog, Result};

/// A derived file to register.
#[derive(Debug, Clone)]
pub struct NewDerivedFile<'a> {
    pub session_id: &'a str,
    pub kind: &'a str,
    pub job_id: Option<i64>,
    pub model_id: Option<i64>,
    /// Relative to the data directory.
    pub path: &'a str,
    pub topics: &'a [String],
    pub messages: u64,
    pub bytes: u64,
    pub sha256: &'a str,
}

/// A registered derived file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DerivedFile {
    pub id: i64,
    pub session_id: String,
    /// What produced it: `posture`, …
    pub kind: String,
    /// The job that wrote it; `null` when written by the CLI.
    pub job_id: Option<i64>,
    pub model_id: Option<i64>,
    /// Relative to the data directory.
    pub path: String,
    pub topics: Vec<String>,
    pub messages: u64,
    pub bytes: u64,
    pub sha256: String,
    pub created_ns: u64,
}

impl Catalog {
    /// Registers a derived file (a re-run that writes the same path replaces the row).
    pub fn add_derived_file(&self, f: &NewDerivedFile<'_>) -> Result<i64> {
        let topics = serde_json::to_string(f.topics).unwrap_or_else(|_| "[]".into());
        Ok(self.conn.query_row(
            "INSERT INTO derived_files
                 (session_id, kind, job_id, model_id, path, topics, messages, bytes, sha256, created_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)
             ON CONFLICT(path) DO UPDATE SET session_id = ?1, kind = ?2, job_id = ?3, model_id = ?4,
                 topics = ?6, messages = ?7, bytes = ?8, sha256 = ?9, created_ns = ?10
             RETURNING id",
            params![
                f.session_id,
                f.kind,
                f.job_id,
                f.model_id,
                f.path,
                topics,
                u(f.messages),
                u(f.bytes),
                f.sha256,
                u(now_ns())
            ],
            |r| r.get(0),
        )?)
    }

    /// The derived files of a session, oldest first.
    pub fn derived_files(&self, session_id: &str) -> Result<Vec<DerivedFile>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, session_id, kind, job_id, model_id, path, topics, messages, bytes, sha256, created_ns
             FROM derived_files WHERE session_id = ?1 ORDER BY id",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            Ok((
                DerivedFile {
                    id: r.get(0)?,
                    session_id: r.get(1)?,
                    kind: r.get(2)?,
                    job_id: r.get(3)?,
                    model_id: r.get(4)?,
                    path: r.get(5)?,
                    topics: Vec::new(),
                    messages: get_u64(r, 7)?,
                    bytes: get_u64(r, 8)?,
                    sha256: r.get(9)?,
                    created_ns: get_u64(r, 10)?,
                },
                r.get::<_, String>(6)?,
            ))
        })?;
        rows.map(|row| {
            let (mut f, topics) = row?;
            f.topics = json_column("derived_files.topics", &topics)?;
            Ok(f)
        })
        .collect()
    }
}
