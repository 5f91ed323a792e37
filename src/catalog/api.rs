//! Queries the HTTP API needs: scenario and subject create/update/list, session pages with
//! cursor, label and time filters, session deletion, device history and metric totals.

use std::collections::BTreeMap;

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::{json_column, now_ns, Catalog, CatalogError, Result, Scenario, Session, SessionState, Subject};

/// Changes to a scenario; None leaves a field as it is.
#[derive(Debug, Clone, Default)]
pub struct ScenarioPatch {
    pub name: Option<String>,
    pub task: Option<String>,
    pub object: Option<String>,
    pub device_set: Option<Vec<String>>,
}

/// A page query over sessions, newest first (ordered by id: UUIDv7 sorts by start time).
#[derive(Debug, Clone, Default)]
pub struct SessionQuery {
    pub scenario: Option<String>,
    pub subject: Option<String>,
    pub state: Option<SessionState>,
    /// A label that must be present with this value.
    pub label: Option<(String, String)>,
    pub started_after_ns: Option<i64>,
    pub started_before_ns: Option<i64>,
    /// Cursor: only sessions with an id below this one.
    pub before_id: Option<String>,
    /// None: every matching session.
    pub limit: Option<u32>,
}

/// A session with its total message count (over all streams).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionSummary {
    #[serde(flatten)]
    pub session: Session,
    pub messages: u64,
}

/// Totals over every session of one device (what the catalog has seen).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct DeviceTotals {
    pub device: String,
    pub messages: u64,
    pub bytes: u64,
    pub drops: u64,
    pub decode_errors: u64,
    pub gaps: u64,
}

/// The last session a device was part of, with its streams' counters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceHistory {
    pub model: String,
    pub serial: String,
    pub last_seen_ns: Option<i64>,
    pub last_session: Option<String>,
    pub last_session_state: Option<SessionState>,
}

/// A device as it took part in one session (what it reported at start).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionDevice {
    pub name: String,
    pub kind: String,
    pub model: String,
    pub serial: String,
    pub info: serde_json::Value,
}

const SCENARIO_SELECT: &str = "SELECT id, name, task, object, device_set, created_ns FROM scenarios";
const SUBJECT_SELECT: &str = "SELECT id, code, notes, created_ns FROM subjects";

fn scenario_raw(r: &Row<'_>) -> rusqlite::Result<(Scenario, String)> {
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

fn scenario_finish((mut s, devices): (Scenario, String)) -> Result<Scenario> {
    s.device_set = json_column("scenarios.device_set", &devices)?;
    Ok(s)
}

fn subject_row(r: &Row<'_>) -> rusqlite::Result<Subject> {
    Ok(Subject { id: r.get(0)?, code: r.get(1)?, notes: r.get(2)?, created_ns: r.get(3)? })
}

fn unique_violation(e: &rusqlite::Error) -> bool {
    matches!(e, rusqlite::Error::SqliteFailure(f, _) if f.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_UNIQUE)
}

fn device_set_json(set: &[String]) -> Result<String> {
    serde_json::to_string(set)
        .map_err(|e| CatalogError::Corrupt { column: "scenarios.device_set", detail: e.to_string() })
}

impl Catalog {
    /// A new scenario; `Conflict` when the name is taken.
    pub fn create_scenario(
        &self,
        name: &str,
        task: &str,
        object: &str,
        device_set: &[String],
    ) -> Result<Scenario> {
        let now = now_ns();
        let id = self.conn.query_row(
            "INSERT INTO scenarios (name, task, object, device_set, created_ns, updated_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?5) RETURNING id",
            params![name, task, object, device_set_json(device_set)?, now],
            |r| r.get::<_, i64>(0),
        );
        match id {
            Ok(id) => self.scenario(id),
            Err(e) if unique_violation(&e) => {
                Err(CatalogError::Conflict { what: "scenario", key: name.into() })
            }
            Err(e) => Err(e.into()),
        }
    }

    pub fn scenario(&self, id: i64) -> Result<Scenario> {
        let raw = self
            .conn
            .query_row(&format!("{SCENARIO_SELECT} WHERE id = ?1"), [id], scenario_raw)
            .optional()?;
        scenario_finish(raw.ok_or_else(|| CatalogError::NotFound { what: "scenario", key: id.to_string() })?)
    }

    /// Every scenario, by name.
    pub fn list_scenarios(&self) -> Result<Vec<Scenario>> {
        let mut stmt = self.conn.prepare(&format!("{SCENARIO_SELECT} ORDER BY name"))?;
        let rows = stmt.query_map([], scenario_raw)?;
        rows.map(|r| scenario_finish(r?)).collect()
    }

    pub fn update_scenario(&self, id: i64, patch: &ScenarioPatch) -> Result<Scenario> {
        let devices = patch.device_set.as_deref().map(device_set_json).transpose()?;
        let n = self.conn.execute(
            "UPDATE scenarios SET name = COALESCE(?2, name), task = COALESCE(?3, task),
                 object = COALESCE(?4, object), device_set = COALESCE(?5, device_set), updated_ns = ?6
             WHERE id = ?1",
            params![id, patch.name, patch.task, patch.object, devices, now_ns()],
        );
        match n {
            Ok(0) => Err(CatalogError::NotFound { what: "scenario", key: id.to_string() }),
            Ok(_) => self.scenario(id),
            Err(e) if unique_violation(&e) => {
                Err(CatalogError::Conflict { what: "scenario", key: patch.name.clone().unwrap_or_default() })
            }
            Err(e) => Err(e.into()),
        }
    }

    /// A new subject; `Conflict` when the code is taken.
    pub fn create_subject(&self, code: &str, notes: &str) -> Result<Subject> {
        let id = self.conn.query_row(
            "INSERT INTO subjects (code, notes, created_ns, updated_ns) VALUES (?1, ?2, ?3, ?3) RETURNING id",
            params![code, notes, now_ns()],
            |r| r.get::<_, i64>(0),
        );
        match id {
            Ok(id) => self.subject(id),
            Err(e) if unique_violation(&e) => {
                Err(CatalogError::Conflict { what: "subject", key: code.into() })
            }
            Err(e) => Err(e.into()),
        }
    }

    pub fn subject(&self, id: i64) -> Result<Subject> {
        self.conn
            .query_row(&format!("{SUBJECT_SELECT} WHERE id = ?1"), [id], subject_row)
            .optional()?
            .ok_or_else(|| CatalogError::NotFound { what: "subject", key: id.to_string() })
    }

    /// Every subject, by code.
    pub fn list_subjects(&self) -> Result<Vec<Subject>> {
        let mut stmt = self.conn.prepare(&format!("{SUBJECT_SELECT} ORDER BY code"))?;
        let rows = stmt.query_map([], subject_row)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    pub fn update_subject(&self, id: i64, code: Option<&str>, notes: Option<&str>) -> Result<Subject> {
        let n = self.conn.execute(
            "UPDATE subjects SET code = COALESCE(?2, code), notes = COALESCE(?3, notes), updated_ns = ?4
             WHERE id = ?1",
            params![id, code, notes, now_ns()],
        );
        match n {
            Ok(0) => Err(CatalogError::NotFound { what: "subject", key: id.to_string() }),
            Ok(_) => self.subject(id),
            Err(e) if unique_violation(&e) => {
                Err(CatalogError::Conflict { what: "subject", key: code.unwrap_or_default().into() })
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Sessions matching `q`, newest first, with their total message counts.
    ///
    /// The WHERE clause holds only the filters given, so SQLite can use the primary key
    /// for the cursor (`id < ?`) instead of scanning from the newest session down.
    pub fn query_sessions(&self, q: &SessionQuery) -> Result<Vec<SessionSummary>> {
        let mut clauses: Vec<&str> = Vec::new();
        let mut values: Vec<rusqlite::types::Value> = Vec::new();
        let text = |v: &str| rusqlite::types::Value::Text(v.to_string());
        // `+` keeps SQLite off the (subject|scenario, started_ns) indexes: walking the
        // primary key newest-first and stopping at the page size beats sorting every
        // session of the subject (measured in benches/api_load.rs).
        if let Some(v) = &q.scenario {
            clauses.push("+s.scenario_id = (SELECT id FROM scenarios WHERE name = ?)");
            values.push(text(v));
        }
        if let Some(v) = &q.subject {
            clauses.push("+s.subject_id = (SELECT id FROM subjects WHERE code = ?)");
            values.push(text(v));
        }
        if let Some(v) = q.state {
            clauses.push("s.state = ?");
            values.push(text(v.as_str()));
        }
        if let Some((k, v)) = &q.label {
            clauses.push("json_extract(s.labels, ?) = ?");
            values.push(text(&format!("$.\"{}\"", k.replace('"', ""))));
            values.push(text(v));
        }
        if let Some(v) = q.started_after_ns {
            clauses.push("s.started_ns >= ?");
            values.push(rusqlite::types::Value::Integer(v));
        }
        if let Some(v) = q.started_before_ns {
            clauses.push("s.started_ns < ?");
            values.push(rusqlite::types::Value::Integer(v));
        }
        if let Some(v) = &q.before_id {
            clauses.push("s.id < ?");
            values.push(text(v));
        }
        values.push(rusqlite::types::Value::Integer(q.limit.map_or(-1, i64::from)));
        let filter =
            if clauses.is_empty() { String::new() } else { format!("WHERE {}", clauses.join(" AND ")) };
        let sql = format!(
            "SELECT s.id, sc.name, su.code, s.state, s.labels, s.started_ns, s.stopped_ns, s.mcap_path,
                s.bytes, s.sha256, s.checkpoint_ns, s.error,
                (SELECT COALESCE(SUM(messages), 0) FROM session_streams ss WHERE ss.session_id = s.id)
            FROM sessions s JOIN scenarios sc ON sc.id = s.scenario_id JOIN subjects su ON su.id = s.subject_id
            {filter} ORDER BY s.id DESC LIMIT ?"
        );
        let mut stmt = self.conn.prepare_cached(&sql)?;
        let rows = stmt.query_map(rusqlite::params_from_iter(values), |r| {
            Ok((
                Session {
                    id: r.get(0)?,
                    scenario: r.get(1)?,
                    subject: r.get(2)?,
                    state: SessionState::Recording,
                    labels: BTreeMap::new(),
                    started_ns: r.get(5)?,
                    stopped_ns: r.get(6)?,
                    mcap_path: r.get(7)?,
                    bytes: r.get(8)?,
                    sha256: r.get(9)?,
                    checkpoint_ns: r.get(10)?,
                    error: r.get(11)?,
                },
                r.get::<_, String>(3)?,
                r.get::<_, String>(4)?,
                r.get::<_, i64>(12)?,
            ))
        })?;
        rows.map(|row| {
            let (mut session, state, labels, messages) = row?;
            session.state =
                state.parse().map_err(|detail| CatalogError::Corrupt { column: "sessions.state", detail })?;
            session.labels = json_column("sessions.labels", &labels)?;
            Ok(SessionSummary { session, messages: u64::try_from(messages).unwrap_or(0) })
        })
        .collect()
    }

    /// Removes a session's rows (streams, devices, calibration links, annotations, events
    /// and job results go with it by cascade). The caller removes the file.
    pub fn delete_session(&mut self, id: &str) -> Result<()> {
        let tx = self.conn.transaction()?;
        let state: Option<String> =
            tx.query_row("SELECT state FROM sessions WHERE id = ?1", [id], |r| r.get(0)).optional()?;
        match state.as_deref() {
            None => return Err(CatalogError::NotFound { what: "session", key: id.into() }),
            Some("recording") => {
                return Err(CatalogError::Conflict { what: "session (recording)", key: id.into() })
            }
            Some(_) => {}
        }
        tx.execute("DELETE FROM sessions WHERE id = ?1", [id])?;
        tx.commit()?;
        Ok(())
    }

    /// The devices of a session, by name.
    pub fn session_devices(&self, session_id: &str) -> Result<Vec<SessionDevice>> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT d.name, d.kind, d.model, d.serial, sd.info FROM session_devices sd
             JOIN devices d ON d.id = sd.device_id WHERE sd.session_id = ?1 ORDER BY d.name",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            Ok((
                SessionDevice {
                    name: r.get(0)?,
                    kind: r.get(1)?,
                    model: r.get(2)?,
                    serial: r.get(3)?,
                    info: serde_json::Value::Null,
                },
                r.get::<_, String>(4)?,
            ))
        })?;
        rows.map(|row| {
            let (mut d, info) = row?;
            d.info = json_column("session_devices.info", &info)?;
            Ok(d)
        })
        .collect()
    }

    /// What the catalog last saw of a device, None when never recorded.
    pub fn device_history(&self, name: &str) -> Result<Option<DeviceHistory>> {
        let device = self
            .conn
            .query_row("SELECT id, model, serial, last_seen_ns FROM devices WHERE name = ?1", [name], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get(3)?))
            })
            .optional()?;
        let Some((id, model, serial, last_seen_ns)) = device else {
            return Ok(None);
        };
        let last: Option<(String, String)> = self
            .conn
            .query_row(
                "SELECT s.id, s.state FROM session_devices sd JOIN sessions s ON s.id = sd.session_id
                 WHERE sd.device_id = ?1 ORDER BY s.id DESC LIMIT 1",
                [id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()?;
        let (last_session, last_state) = match last {
            Some((id, state)) => (Some(id), state.parse().ok()),
            None => (None, None),
        };
        Ok(Some(DeviceHistory { model, serial, last_seen_ns, last_session, last_session_state: last_state }))
    }

    /// Counter totals per device over every session.
    pub fn device_totals(&self) -> Result<Vec<DeviceTotals>> {
        let mut stmt = self.conn.prepare(
            "SELECT device, SUM(messages), SUM(bytes), SUM(drops), SUM(decode_errors), SUM(gaps)
             FROM session_streams GROUP BY device ORDER BY device",
        )?;
        let u = |v: i64| u64::try_from(v).unwrap_or(0);
        let rows = stmt.query_map([], |r| {
            Ok(DeviceTotals {
                device: r.get(0)?,
                messages: u(r.get(1)?),
                bytes: u(r.get(2)?),
                drops: u(r.get(3)?),
                decode_errors: u(r.get(4)?),
                gaps: u(r.get(5)?),
            })
        })?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    /// Number of sessions per state, and the bytes they hold.
    pub fn session_counts(&self) -> Result<Vec<(SessionState, u64, u64)>> {
        let mut stmt =
            self.conn.prepare("SELECT state, COUNT(*), SUM(bytes) FROM sessions GROUP BY state")?;
        let rows =
            stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?, r.get::<_, i64>(2)?)))?;
        let mut out = Vec::new();
        for row in rows {
            let (state, n, bytes) = row?;
            let state =
                state.parse().map_err(|detail| CatalogError::Corrupt { column: "sessions.state", detail })?;
            out.push((state, u64::try_from(n).unwrap_or(0), u64::try_from(bytes).unwrap_or(0)));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::NewSession;

    #[test]
    fn scenarios_subjects_and_session_pages() {
        let mut cat = Catalog::open_in_memory().unwrap();
        let sc = cat.create_scenario("mug", "take the mug", "mug", &["tracker".into()]).unwrap();
        assert!(matches!(cat.create_scenario("mug", "", "", &[]), Err(CatalogError::Conflict { .. })));
        let patch = ScenarioPatch { task: Some("from the top".into()), ..Default::default() };
        let sc = cat.update_scenario(sc.id, &patch).unwrap();
        assert_eq!((sc.task.as_str(), sc.device_set.len()), ("from the top", 1));
        let su = cat.create_subject("s01", "").unwrap();
        assert_eq!(cat.update_subject(su.id, None, Some("left-handed")).unwrap().notes, "left-handed");
        for i in 0..5 {
            let labels =
                BTreeMap::from([("grasp".to_string(), if i % 2 == 0 { "top" } else { "side" }.to_string())]);
            cat.create_session(&NewSession {
                id: &format!("id{i}"),
                scenario_id: sc.id,
                subject_id: su.id,
                labels: &labels,
                started_ns: i,
                mcap_path: "x",
            })
            .unwrap();
        }
        let page = cat.query_sessions(&SessionQuery { limit: Some(2), ..Default::default() }).unwrap();
        assert_eq!(page.iter().map(|s| s.session.id.as_str()).collect::<Vec<_>>(), ["id4", "id3"]);
        let next = SessionQuery { limit: Some(2), before_id: Some("id3".into()), ..Default::default() };
        assert_eq!(cat.query_sessions(&next).unwrap()[0].session.id, "id2");
        let side = SessionQuery { label: Some(("grasp".into(), "side".into())), ..Default::default() };
        assert_eq!(cat.query_sessions(&side).unwrap().len(), 2);
        let range =
            SessionQuery { started_after_ns: Some(1), started_before_ns: Some(3), ..Default::default() };
        assert_eq!(cat.query_sessions(&range).unwrap().len(), 2);
        assert!(matches!(cat.delete_session("id0"), Err(CatalogError::Conflict { .. })));
        cat.fail_session("id0", 1, "x").unwrap();
        cat.delete_session("id0").unwrap();
        assert!(matches!(cat.delete_session("id0"), Err(CatalogError::NotFound { .. })));
    }
}
