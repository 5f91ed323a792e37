//! Trained models (trajectory, posture, skin) with what they were trained on. Small models
//! are JSON in the row's `data`; a large one (posture) is a file under `<data>/models/` and
//! its row keeps a JSON summary, the file's path, size and SHA-256 ([`ModelFile`]).

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::time::{get_u64, get_u64_opt, u, u_opt};
use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// Where a model's payload is, when it is not in the row: checked on every load.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ModelFile {
    /// Relative to the data directory (`models/posture-<sha16>.gdbm`).
    pub path: String,
    /// The file's exact size in bytes.
    pub bytes: u64,
    /// Hex SHA-256 of the whole file.
    pub sha256: String,
}

/// A stored model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelRow {
    pub id: i64,
    pub kind: String,
    pub name: String,
    pub params: serde_json::Value,
    /// The trained model itself, or, when `file` is set, a summary of it.
    pub data: serde_json::Value,
    /// Sessions / files it was trained on, and training figures.
    pub training: serde_json::Value,
    pub created_ns: u64,
    /// The payload's file, for models stored as files.
    pub file: Option<ModelFile>,
}

/// A model without its (possibly large) data, for listings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelSummary {
    pub id: i64,
    pub kind: String,
    pub name: String,
    pub created_ns: u64,
    /// The payload's size: the file's, or the row's JSON.
    pub bytes: u64,
    /// Where the payload is: a path under the data directory, or `None` for the catalog row.
    pub file: Option<String>,
}

fn summary(r: &Row<'_>) -> rusqlite::Result<ModelSummary> {
    Ok(ModelSummary {
        id: r.get(0)?,
        kind: r.get(1)?,
        name: r.get(2)?,
        created_ns: get_u64(r, 3)?,
        bytes: get_u64(r, 4)?,
        file: r.get(5)?,
    })
}

impl Catalog {
    /// Stores a model whose payload is the JSON `data`; returns its id.
    pub fn add_model(
        &self,
        kind: &str,
        name: &str,
        params: &serde_json::Value,
        data: &serde_json::Value,
        training: &serde_json::Value,
    ) -> Result<i64> {
        self.insert_model(kind, name, params, data, training, None)
    }

    /// Stores a model whose payload is `file` (already written and synced); `summary` goes
    /// into `data`. Returns its id.
    pub fn add_model_file(
        &self,
        kind: &str,
        name: &str,
        params: &serde_json::Value,
        summary: &serde_json::Value,
        training: &serde_json::Value,
        file: &ModelFile,
    ) -> Result<i64> {
        self.insert_model(kind, name, params, summary, training, Some(file))
    }

    fn insert_model(
        &self,
        kind: &str,
        name: &str,
        params: &serde_json::Value,
        data: &serde_json::Value,
        training: &serde_json::Value,
        file: Option<&ModelFile>,
    ) -> Result<i64> {
        Ok(self.conn.query_row(
            "INSERT INTO models (kind, name, params, data, training, created_ns, file, file_bytes, file_sha256)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) RETURNING id",
            params![
                kind,
                name,
                params.to_string(),
                data.to_string(),
                training.to_string(),
                u(now_ns()),
                file.map(|f| f.path.as_str()),
                u_opt(file.map(|f| f.bytes)),
                file.map(|f| f.sha256.as_str()),
            ],
            |r| r.get(0),
        )?)
    }

    pub fn model(&self, id: i64) -> Result<ModelRow> {
        type Raw =
            (i64, String, String, String, String, String, u64, Option<String>, Option<u64>, Option<String>);
        let raw: Option<Raw> = self
            .conn
            .query_row(
                "SELECT id, kind, name, params, data, training, created_ns, file, file_bytes, file_sha256
                 FROM models WHERE id = ?1",
                [id],
                |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                        get_u64(r, 6)?,
                        r.get(7)?,
                        get_u64_opt(r, 8)?,
                        r.get(9)?,
                    ))
                },
            )
            .optional()?;
        let (id, kind, name, params, data, training, created_ns, path, bytes, sha256) =
            raw.ok_or_else(|| CatalogError::NotFound { what: "model", key: id.to_string() })?;
        let file = match (path, bytes, sha256) {
            (None, None, None) => None,
            (Some(path), Some(bytes), Some(sha256)) => Some(ModelFile { path, bytes, sha256 }),
            _ => {
                return Err(CatalogError::Corrupt {
                    column: "models.file",
                    detail: format!("model {id}: file, file_bytes and file_sha256 must be set together"),
                })
            }
        };
        Ok(ModelRow {
            id,
            kind,
            name,
            params: json_column("models.params", &params)?,
            data: json_column("models.data", &data)?,
            training: json_column("models.training", &training)?,
            created_ns,
            file,
        })
    }

    /// A model that must be of `kind` (a clear error otherwise).
    pub fn model_of_kind(&self, id: i64, kind: &str) -> Result<ModelRow> {
        let m = self.model(id)?;
        if m.kind != kind {
            return Err(CatalogError::NotFound {
                what: "model of this kind",
                key: format!("{id} is a {} model, not {kind}", m.kind),
            });
        }
        Ok(m)
    }

    /// Models, newest first, optionally of one kind.
    pub fn list_models(&self, kind: Option<&str>) -> Result<Vec<ModelSummary>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, kind, name, created_ns, COALESCE(file_bytes, length(data)), file FROM models
             WHERE (?1 IS NULL OR kind = ?1) ORDER BY created_ns DESC, id DESC",
        )?;
        let rows = stmt.query_map([kind], summary)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_round_trip_and_kinds_are_checked() {
        let cat = Catalog::open_in_memory().unwrap();
        let data = serde_json::json!({"tables": [1, 2]});
        let id = cat
            .add_model("trajectory", "m", &serde_json::json!({}), &data, &serde_json::json!({"sessions": []}))
            .unwrap();
        assert_eq!(cat.model(id).unwrap().data, data);
        assert_eq!(cat.model(id).unwrap().file, None);
        assert!(cat.model_of_kind(id, "posture").is_err());
        assert_eq!(cat.list_models(Some("trajectory")).unwrap().len(), 1);
        assert!(cat.list_models(Some("skin")).unwrap().is_empty());
    }

    #[test]
    fn a_file_model_keeps_its_path_size_and_checksum() {
        let cat = Catalog::open_in_memory().unwrap();
        let file = ModelFile {
            path: "models/posture-0123456789abcdef.gdbm".into(),
            bytes: 12_345,
            sha256: "ab".repeat(32),
        };
        let summary = serde_json::json!({"format_version": 2, "classes": ["open", "fist"]});
        let id = cat
            .add_model_file("posture", "p", &serde_json::json!({}), &summary, &serde_json::json!({}), &file)
            .unwrap();
        let row = cat.model(id).unwrap();
        assert_eq!(row.file.as_ref(), Some(&file));
        assert_eq!(row.data, summary);
        let list = cat.list_models(Some("posture")).unwrap();
        assert_eq!(list[0].bytes, 12_345);
        assert_eq!(list[0].file.as_deref(), Some(file.path.as_str()));
    }
}
