//! Scenarios, subjects and devices.

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// A grasping task with its object and the devices it records.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    pub id: i64,
    pub name: String,
    pub task: String,
    pub object: String,
    pub device_set: Vec<String>,
    pub created_ns: i64,
}

/// A registered participant, known by a code (never a name).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Subject {
    pub id: i64,
    pub code: String,
    pub notes: String,
    pub created_ns: i64,
}

/// A configured device as last seen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Device {
    pub id: i64,
    pub name: String,
    pub kind: String,
    pub model: String,
    pub serial: String,
    pub spec: serde_json::Value,
}

fn scenario_row(r: &Row<'_>) -> rusqlite::Result<(Scenario, String)> {
    Ok((
        Scenario {
            id: r.get(0)?,
            name: r.get(1)?,
            task: r.get(2)?,
            object: r.get(3)?,
            device_set: Vec::new(),
            created_ns: r.get(5)?,
        },
        r.get(4)?,
    ))
}

const SCENARIO_COLUMNS: &str = "id, name, task, object, device_set, created_ns";

impl Catalog {
    /// The scenario of that name, created with empty task/object when it does not exist.
    pub fn ensure_scenario(&self, name: &str) -> Result<Scenario> {
        let now = now_ns();
        self.conn.execute(
            "INSERT INTO scenarios (name, created_ns, updated_ns) VALUES (?1, ?2, ?2)
             ON CONFLICT(name) DO NOTHING",
            params![name, now],
        )?;
        self.scenario_by_name(name)
    }

    pub fn scenario_by_name(&self, name: &str) -> Result<Scenario> {
        let row = self
            .conn
            .query_row(
                &format!("SELECT {SCENARIO_COLUMNS} FROM scenarios WHERE name = ?1"),
                [name],
                scenario_row,
            )
            .optional()?;
        let (mut scenario, devices) =
            row.ok_or_else(|| CatalogError::NotFound { what: "scenario", key: name.into() })?;
        scenario.device_set = json_column("scenarios.device_set", &devices)?;
        Ok(scenario)
    }

    /// The subject of that code, created when it does not exist.
    pub fn ensure_subject(&self, code: &str) -> Result<Subject> {
        let now = now_ns();
        self.conn.execute(
            "INSERT INTO subjects (code, created_ns, updated_ns) VALUES (?1, ?2, ?2)
             ON CONFLICT(code) DO NOTHING",
            params![code, now],
        )?;
        self.subject_by_code(code)
    }

    pub fn subject_by_code(&self, code: &str) -> Result<Subject> {
        self.conn
            .query_row("SELECT id, code, notes, created_ns FROM subjects WHERE code = ?1", [code], |r| {
                Ok(Subject { id: r.get(0)?, code: r.get(1)?, notes: r.get(2)?, created_ns: r.get(3)? })
            })
            .optional()?
            .ok_or_else(|| CatalogError::NotFound { what: "subject", key: code.into() })
    }

    /// Records what a device reported; returns its id.
    pub fn upsert_device(
        &self,
        name: &str,
        kind: &str,
        model: &str,
        serial: &str,
        spec: &serde_json::Value,
    ) -> Result<i64> {
        let now = now_ns();
        Ok(self.conn.query_row(
            "INSERT INTO devices (name, kind, model, serial, spec, last_seen_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)
             ON CONFLICT(name) DO UPDATE SET kind = excluded.kind, model = excluded.model,
                 serial = excluded.serial, spec = excluded.spec, last_seen_ns = excluded.last_seen_ns
             RETURNING id",
            params![name, kind, model, serial, spec.to_string(), now],
            |r| r.get(0),
        )?)
    }

    pub fn device_by_name(&self, name: &str) -> Result<Device> {
        let row = self
            .conn
            .query_row(
                "SELECT id, name, kind, model, serial, spec FROM devices WHERE name = ?1",
                [name],
                |r| {
                    Ok((
                        Device {
                            id: r.get(0)?,
                            name: r.get(1)?,
                            kind: r.get(2)?,
                            model: r.get(3)?,
                            serial: r.get(4)?,
                            spec: serde_json::Value::Null,
                        },
                        r.get::<_, String>(5)?,
                    ))
                },
            )
            .optional()?;
        let (mut device, spec) =
            row.ok_or_else(|| CatalogError::NotFound { what: "device", key: name.into() })?;
        device.spec = json_column("devices.spec", &spec)?;
        Ok(device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ensure_is_idempotent() {
        let cat = Catalog::open_in_memory().unwrap();
        let a = cat.ensure_scenario("demo").unwrap();
        let b = cat.ensure_scenario("demo").unwrap();
        assert_eq!(a, b);
        assert!(a.device_set.is_empty());
        let s = cat.ensure_subject("s01").unwrap();
        assert_eq!(cat.ensure_subject("s01").unwrap().id, s.id);
        assert!(matches!(cat.subject_by_code("nobody"), Err(CatalogError::NotFound { .. })));
    }

    #[test]
    fn devices_are_updated_in_place() {
        let cat = Catalog::open_in_memory().unwrap();
        let spec = serde_json::json!({"stations": 6});
        let id = cat.upsert_device("tracker", "liberty", "Liberty", "A1", &spec).unwrap();
        let again = cat.upsert_device("tracker", "liberty", "Liberty", "B2", &spec).unwrap();
        assert_eq!(id, again);
        let d = cat.device_by_name("tracker").unwrap();
        assert_eq!(d.serial, "B2");
        assert_eq!(d.spec["stations"], 6);
    }
}
