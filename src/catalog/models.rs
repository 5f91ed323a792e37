//! Trained models (trajectory, posture, skin): JSON in the catalog, with what they were
//! trained on.

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::time::{get_u64, u};
use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// A stored model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelRow {
    pub id: i64,
    pub kind: String,
    pub name: String,
    pub params: serde_json::Value,
    /// The trained model itself.
    pub data: serde_json::Value,
    /// Sessions / files it was trained on, and training figures.
    pub training: serde_json::Value,
    pub created_ns: u64,
}

/// A model without its (possibly large) data, for listings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelSummary {
    pub id: i64,
    pub kind: String,
    pub name: String,
    pub created_ns: u64,
    pub bytes: i64,
}

fn summary(r: &Row<'_>) -> rusqlite::Result<ModelSummary> {
    Ok(ModelSummary {
        id: r.get(0)?,
        kind: r.get(1)?,
        name: r.get(2)?,
        created_ns: get_u64(r, 3)?,
        bytes: r.get(4)?,
    })
}

impl Catalog {
    /// Stores a model; returns its id.
    pub fn add_model(
        &self,
        kind: &str,
        name: &str,
        params: &serde_json::Value,
        data: &serde_json::Value,
        training: &serde_json::Value,
    ) -> Result<i64> {
        Ok(self.conn.query_row(
            "INSERT INTO models (kind, name, params, data, training, created_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6) RETURNING id",
            params![kind, name, params.to_string(), data.to_string(), training.to_string(), u(now_ns())],
            |r| r.get(0),
        )?)
    }

    pub fn model(&self, id: i64) -> Result<ModelRow> {
        let raw = self
            .conn
            .query_row(
                "SELECT id, kind, name, params, data, training, created_ns FROM models WHERE id = ?1",
                [id],
                |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                        r.get::<_, String>(4)?,
                        r.get::<_, String>(5)?,
                        get_u64(r, 6)?,
                    ))
                },
            )
            .optional()?;
        let (id, kind, name, params, data, training, created_ns) =
            raw.ok_or_else(|| CatalogError::NotFound { what: "model", key: id.to_string() })?;
        Ok(ModelRow {
            id,
            kind,
            name,
            params: json_column("models.params", &params)?,
            data: json_column("models.data", &data)?,
            training: json_column("models.training", &training)?,
            created_ns,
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
            "SELECT id, kind, name, created_ns, length(data) FROM models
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
        assert!(cat.model_of_kind(id, "posture").is_err());
        assert_eq!(cat.list_models(Some("trajectory")).unwrap().len(), 1);
        assert!(cat.list_models(Some("skin")).unwrap().is_empty());
    }
}
