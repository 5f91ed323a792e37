//! Scenarios, subjects and devices: one column list and one row mapper per table.

use rusqlite::{params, OptionalExtension, Row};
use serde::{Deserialize, Serialize};

use super::time::{get_u64, get_u64_opt, u};
use super::{json_column, now_ns, Catalog, CatalogError, Result, SessionState};

/// A grasping task with its object and the devices it records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub id: i64,
    pub name: String,
    pub task: String,
    pub object: String,
    /// Devices its sessions record; empty: every configured device.
    pub device_set: Vec<String>,
    pub created_ns: u64,
}

/// Changes to a scenario; None leaves a field as it is.
#[derive(Debug, Clone, Default)]
pub struct ScenarioPatch {
    pub name: Option<String>,
    pub task: Option<String>,
    pub object: Option<String>,
    pub device_set: Option<Vec<String>>,
}

/// A registered participant, known by a code (never a name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    pub id: i64,
    pub code: String,
    pub notes: String,
    pub created_ns: u64,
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
    pub last_seen_ns: Option<u64>,
}

/// The last session a device was part of, with its streams' counters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceHistory {
    pub model: String,
    pub serial: String,
    pub last_seen_ns: Option<u64>,
    pub last_session: Option<String>,
    pub last_session_state: Option<SessionState>,
}

const SCENARIO_COLUMNS: &str = "id, name, task, object, device_set, created_ns";
const SUBJECT_COLUMNS: &str = "id, code, notes, created_ns";
const DEVICE_COLUMNS: &str = "id, name, kind, model, serial, spec, last_seen_ns";

/// A `scenarios` row in [`SCENARIO_COLUMNS`] order.
fn scenario_row(r: &Row<'_>) -> rusqlite::Result<(Scenario, String)> {
    let scenario = Scenario {
        id: r.get(0)?,
        name: r.get(1)?,
        task: r.get(2)?,
        object: r.get(3)?,
        device_set: Vec::new(),
        created_ns: get_u64(r, 5)?,
    };
    Ok((scenario, r.get(4)?))
}

fn finish_scenario((mut s, devices): (Scenario, String)) -> Result<Scenario> {
    s.device_set = json_column("scenarios.device_set", &devices)?;
    Ok(s)
}

/// A `subjects` row in [`SUBJECT_COLUMNS`] order.
fn subject_row(r: &Row<'_>) -> rusqlite::Result<Subject> {
    Ok(Subject { id: r.get(0)?, code: r.get(1)?, notes: r.get(2)?, created_ns: get_u64(r, 3)? })
}

/// A `devices` row in [`DEVICE_COLUMNS`] order.
fn device_row(r: &Row<'_>) -> rusqlite::Result<(Device, String)> {
    let device = Device {
        id: r.get(0)?,
        name: r.get(1)?,
        kind: r.get(2)?,
        model: r.get(3)?,
        serial: r.get(4)?,
        spec: serde_json::Value::Null,
        last_seen_ns: get_u64_opt(r, 6)?,
    };
    Ok((device, r.get(5)?))
}

fn unique_violation(e: &rusqlite::Error) -> bool {
    matches!(e, rusqlite::Error::SqliteFailure(f, _) if f.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_UNIQUE)
}

fn device_set_json(set: &[String]) -> Result<String> {
    serde_json::to_string(set)
        .map_err(|e| CatalogError::Corrupt { column: "scenarios.device_set", detail: e.to_string() })
}

/// The id an INSERT or UPDATE ... RETURNING id gave: `Conflict` (on `unique_key`) when the
/// unique name or code is taken, `NotFound` (on `id_key`) when an UPDATE matched nothing.
fn written(
    outcome: rusqlite::Result<i64>,
    what: &'static str,
    id_key: &str,
    unique_key: &str,
) -> Result<i64> {
    match outcome {
        Ok(id) => Ok(id),
        Err(rusqlite::Error::QueryReturnedNoRows) => Err(CatalogError::NotFound { what, key: id_key.into() }),
        Err(e) if unique_violation(&e) => Err(CatalogError::Conflict { what, key: unique_key.into() }),
        Err(e) => Err(e.into()),
    }
}

impl Catalog {
    /// The scenario of that name, created with empty task/object when it does not exist.
    pub fn ensure_scenario(&self, name: &str) -> Result<Scenario> {
        self.conn.execute(
            "INSERT INTO scenarios (name, created_ns, updated_ns) VALUES (?1, ?2, ?2)
             ON CONFLICT(name) DO NOTHING",
            params![name, u(now_ns())],
        )?;
        self.scenario_by_name(name)
    }

    /// A new scenario; `Conflict` when the name is taken.
    pub fn create_scenario(
        &self,
        name: &str,
        task: &str,
        object: &str,
        device_set: &[String],
    ) -> Result<Scenario> {
        let id = self.conn.query_row(
            "INSERT INTO scenarios (name, task, object, device_set, created_ns, updated_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?5) RETURNING id",
            params![name, task, object, device_set_json(device_set)?, u(now_ns())],
            |r| r.get(0),
        );
        self.scenario(written(id, "scenario", name, name)?)
    }

    pub fn scenario(&self, id: i64) -> Result<Scenario> {
        self.one_scenario("id", &id, || id.to_string())
    }

    pub fn scenario_by_name(&self, name: &str) -> Result<Scenario> {
        self.one_scenario("name", &name, || name.into())
    }

    fn one_scenario(
        &self,
        column: &str,
        key: &dyn rusqlite::ToSql,
        shown: impl FnOnce() -> String,
    ) -> Result<Scenario> {
        let sql = format!("SELECT {SCENARIO_COLUMNS} FROM scenarios WHERE {column} = ?1");
        let raw = self.conn.query_row(&sql, [key], scenario_row).optional()?;
        finish_scenario(raw.ok_or_else(|| CatalogError::NotFound { what: "scenario", key: shown() })?)
    }

    /// Every scenario, by name.
    pub fn list_scenarios(&self) -> Result<Vec<Scenario>> {
        let mut stmt =
            self.conn.prepare(&format!("SELECT {SCENARIO_COLUMNS} FROM scenarios ORDER BY name"))?;
        let rows = stmt.query_map([], scenario_row)?;
        rows.map(|r| finish_scenario(r?)).collect()
    }

    pub fn update_scenario(&self, id: i64, patch: &ScenarioPatch) -> Result<Scenario> {
        let devices = patch.device_set.as_deref().map(device_set_json).transpose()?;
        let updated = self.conn.query_row(
            "UPDATE scenarios SET name = COALESCE(?2, name), task = COALESCE(?3, task),
                 object = COALESCE(?4, object), device_set = COALESCE(?5, device_set), updated_ns = ?6
             WHERE id = ?1 RETURNING id",
            params![id, patch.name, patch.task, patch.object, devices, u(now_ns())],
            |r| r.get(0),
        );
        let name = patch.name.as_deref().unwrap_or_default();
        self.scenario(written(updated, "scenario", &id.to_string(), name)?)
    }

    /// The subject of that code, created when it does not exist.
    pub fn ensure_subject(&self, code: &str) -> Result<Subject> {
        self.conn.execute(
            "INSERT INTO subjects (code, created_ns, updated_ns) VALUES (?1, ?2, ?2)
             ON CONFLICT(code) DO NOTHING",
            params![code, u(now_ns())],
        )?;
        self.subject_by_code(code)
    }

    /// A new subject; `Conflict` when the code is taken.
    pub fn create_subject(&self, code: &str, notes: &str) -> Result<Subject> {
        let id = self.conn.query_row(
            "INSERT INTO subjects (code, notes, created_ns, updated_ns) VALUES (?1, ?2, ?3, ?3) RETURNING id",
            params![code, notes, u(now_ns())],
            |r| r.get(0),
        );
        self.subject(written(id, "subject", code, code)?)
    }

    pub fn subject(&self, id: i64) -> Result<Subject> {
        self.one_subject("id", &id, || id.to_string())
    }

    pub fn subject_by_code(&self, code: &str) -> Result<Subject> {
        self.one_subject("code", &code, || code.into())
    }

    fn one_subject(
        &self,
        column: &str,
        key: &dyn rusqlite::ToSql,
        shown: impl FnOnce() -> String,
    ) -> Result<Subject> {
        let sql = format!("SELECT {SUBJECT_COLUMNS} FROM subjects WHERE {column} = ?1");
        self.conn
            .query_row(&sql, [key], subject_row)
            .optional()?
            .ok_or_else(|| CatalogError::NotFound { what: "subject", key: shown() })
    }

    /// Every subject, by code.
    pub fn list_subjects(&self) -> Result<Vec<Subject>> {
        let mut stmt = self.conn.prepare(&format!("SELECT {SUBJECT_COLUMNS} FROM subjects ORDER BY code"))?;
        let rows = stmt.query_map([], subject_row)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    pub fn update_subject(&self, id: i64, code: Option<&str>, notes: Option<&str>) -> Result<Subject> {
        let updated = self.conn.query_row(
            "UPDATE subjects SET code = COALESCE(?2, code), notes = COALESCE(?3, notes), updated_ns = ?4
             WHERE id = ?1 RETURNING id",
            params![id, code, notes, u(now_ns())],
            |r| r.get(0),
        );
        self.subject(written(updated, "subject", &id.to_string(), code.unwrap_or_default())?)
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
        Ok(self.conn.query_row(
            "INSERT INTO devices (name, kind, model, serial, spec, last_seen_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)
             ON CONFLICT(name) DO UPDATE SET kind = excluded.kind, model = excluded.model,
                 serial = excluded.serial, spec = excluded.spec, last_seen_ns = excluded.last_seen_ns
             RETURNING id",
            params![name, kind, model, serial, spec.to_string(), u(now_ns())],
            |r| r.get(0),
        )?)
    }

    /// The device of that name; None when it was never recorded.
    fn device_by_name_opt(&self, name: &str) -> Result<Option<Device>> {
        let sql = format!("SELECT {DEVICE_COLUMNS} FROM devices WHERE name = ?1");
        let Some((mut device, spec)) = self.conn.query_row(&sql, [name], device_row).optional()? else {
            return Ok(None);
        };
        device.spec = json_column("devices.spec", &spec)?;
        Ok(Some(device))
    }

    pub fn device_by_name(&self, name: &str) -> Result<Device> {
        self.device_by_name_opt(name)?
            .ok_or_else(|| CatalogError::NotFound { what: "device", key: name.into() })
    }

    /// What the catalog last saw of a device, None when never recorded.
    pub fn device_history(&self, name: &str) -> Result<Option<DeviceHistory>> {
        let Some(device) = self.device_by_name_opt(name)? else {
            return Ok(None);
        };
        let last: Option<(String, String)> = self
            .conn
            .query_row(
                "SELECT s.id, s.state FROM session_devices sd JOIN sessions s ON s.id = sd.session_id
                 WHERE sd.device_id = ?1 ORDER BY s.id DESC LIMIT 1",
                [device.id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()?;
        let (last_session, last_session_state) = match last {
            Some((id, state)) => (Some(id), state.parse().ok()),
            None => (None, None),
        };
        Ok(Some(DeviceHistory {
            model: device.model,
            serial: device.serial,
            last_seen_ns: device.last_seen_ns,
            last_session,
            last_session_state,
        }))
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
    fn create_update_and_conflicts() {
        let cat = Catalog::open_in_memory().unwrap();
        let sc = cat.create_scenario("mug", "take the mug", "mug", &["tracker".into()]).unwrap();
        assert!(matches!(cat.create_scenario("mug", "", "", &[]), Err(CatalogError::Conflict { .. })));
        let patch = ScenarioPatch { task: Some("from the top".into()), ..Default::default() };
        let sc = cat.update_scenario(sc.id, &patch).unwrap();
        assert_eq!((sc.task.as_str(), sc.device_set.len()), ("from the top", 1));
        assert!(matches!(cat.update_scenario(99, &patch), Err(CatalogError::NotFound { .. })));
        cat.create_scenario("cup", "", "", &[]).unwrap();
        let rename = ScenarioPatch { name: Some("cup".into()), ..Default::default() };
        assert!(matches!(cat.update_scenario(sc.id, &rename), Err(CatalogError::Conflict { .. })));
        let su = cat.create_subject("s01", "").unwrap();
        assert_eq!(cat.update_subject(su.id, None, Some("left-handed")).unwrap().notes, "left-handed");
        assert!(matches!(cat.update_subject(99, None, None), Err(CatalogError::NotFound { .. })));
        assert_eq!(cat.list_scenarios().unwrap().len(), 2);
        assert_eq!(cat.list_subjects().unwrap()[0].code, "s01");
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
        assert!(cat.device_history("tracker").unwrap().unwrap().last_session.is_none());
        assert!(cat.device_history("nothing").unwrap().is_none());
    }
}
