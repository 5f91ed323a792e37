//! Models attached to scenarios: the model a recording of the scenario runs live.

use rusqlite::{params, OptionalExtension};

use super::time::u;
use super::{now_ns, Catalog, CatalogError, ModelRow, Result};

impl Catalog {
    /// Attaches model `model_id` (which must be of `kind`) to the scenario, replacing any
    /// model of the same kind attached before.
    pub fn attach_scenario_model(&self, scenario: &str, kind: &str, model_id: i64) -> Result<()> {
        let sc = self.scenario_by_name(scenario)?;
        self.model_of_kind(model_id, kind)?;
        self.conn.execute(
            "INSERT INTO scenario_models (scenario_id, kind, model_id, attached_ns) VALUES (?1, ?2, ?3, ?4)
             ON CONFLICT(scenario_id, kind) DO UPDATE SET model_id = ?3, attached_ns = ?4",
            params![sc.id, kind, model_id, u(now_ns())],
        )?;
        Ok(())
    }

    /// Removes the scenario's attached model of `kind`; false when none was attached.
    pub fn detach_scenario_model(&self, scenario: &str, kind: &str) -> Result<bool> {
        let sc = self.scenario_by_name(scenario)?;
        let n = self.conn.execute(
            "DELETE FROM scenario_models WHERE scenario_id = ?1 AND kind = ?2",
            params![sc.id, kind],
        )?;
        Ok(n > 0)
    }

    /// The model of `kind` attached to the scenario, if the scenario exists and has one.
    pub fn scenario_model(&self, scenario: &str, kind: &str) -> Result<Option<ModelRow>> {
        let id: Option<i64> = self
            .conn
            .query_row(
                "SELECT m.model_id FROM scenario_models m JOIN scenarios s ON s.id = m.scenario_id
                 WHERE s.name = ?1 AND m.kind = ?2",
                params![scenario, kind],
                |r| r.get(0),
            )
            .optional()?;
        match id {
            None => Ok(None),
            Some(id) => match self.model(id) {
                Ok(m) => Ok(Some(m)),
                Err(CatalogError::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use serde_json::json;

    #[test]
    fn attach_replace_and_detach() {
        let cat = Catalog::open_in_memory().unwrap();
        cat.ensure_scenario("demo").unwrap();
        assert!(cat.scenario_model("demo", "trajectory").unwrap().is_none());
        let a = cat.add_model("trajectory", "a", &json!({}), &json!({"x": 1}), &json!({})).unwrap();
        let b = cat.add_model("trajectory", "b", &json!({}), &json!({"x": 2}), &json!({})).unwrap();
        let p = cat.add_model("posture", "p", &json!({}), &json!({}), &json!({})).unwrap();
        cat.attach_scenario_model("demo", "trajectory", a).unwrap();
        cat.attach_scenario_model("demo", "trajectory", b).unwrap();
        assert_eq!(cat.scenario_model("demo", "trajectory").unwrap().unwrap().id, b);
        assert!(cat.attach_scenario_model("demo", "trajectory", p).is_err());
        assert!(cat.attach_scenario_model("nope", "trajectory", a).is_err());
        assert!(cat.detach_scenario_model("demo", "trajectory").unwrap());
        assert!(cat.scenario_model("demo", "trajectory").unwrap().is_none());
    }
}
