//! Sessions and what belongs to each: streams, devices, events, annotations; the one
//! session query; per-state and per-device totals.

use std::collections::BTreeMap;

use rusqlite::{params, OptionalExtension, Row};
use serde::{Deserialize, Serialize};

use super::time::{get_u64, get_u64_opt, u, u_opt};
use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// Where a session is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SessionState {
    Recording,
    Complete,
    Interrupted,
    Failed,
}

impl SessionState {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Recording => "recording",
            Self::Complete => "complete",
            Self::Interrupted => "interrupted",
            Self::Failed => "failed",
        }
    }

    fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "recording" => Self::Recording,
            "complete" => Self::Complete,
            "interrupted" => Self::Interrupted,
            "failed" => Self::Failed,
            other => return Err(CatalogError::Corrupt { column: "sessions.state", detail: other.into() }),
        })
    }
}

impl std::str::FromStr for SessionState {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Self::parse(s)
            .map_err(|_| format!("unknown session state {s:?} (recording, complete, interrupted, failed)"))
    }
}

/// What is needed to open a session row.
#[derive(Debug, Clone)]
pub struct NewSession<'a> {
    pub id: &'a str,
    pub scenario_id: i64,
    pub subject_id: i64,
    pub labels: &'a BTreeMap<String, String>,
    pub started_ns: u64,
    pub mcap_path: &'a str,
}

/// A session row with its scenario and subject names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Session {
    pub id: String,
    pub scenario: String,
    pub subject: String,
    pub state: SessionState,
    pub labels: BTreeMap<String, String>,
    pub started_ns: u64,
    pub stopped_ns: Option<u64>,
    pub mcap_path: String,
    pub bytes: u64,
    pub sha256: Option<String>,
    pub checkpoint_ns: Option<u64>,
    pub error: Option<String>,
}

/// Per-stream counters of a session.
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct StreamStats {
    pub topic: String,
    pub device: String,
    pub message_type: String,
    pub messages: u64,
    pub bytes: u64,
    pub drops: u64,
    pub decode_errors: u64,
    pub gaps: u64,
    pub first_log_ns: Option<u64>,
    pub last_log_ns: Option<u64>,
    pub clock: Option<serde_json::Value>,
}

impl StreamStats {
    /// Messages per second between the first and last message.
    pub fn rate_hz(&self) -> f64 {
        match (self.first_log_ns, self.last_log_ns) {
            (Some(a), Some(b)) if b > a && self.messages > 1 => {
                (self.messages - 1) as f64 / ((b - a) as f64 / 1e9)
            }
            _ => 0.0,
        }
    }
}

/// A gap or fault recorded during a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionEvent {
    pub kind: String,
    pub device: String,
    pub start_ns: u64,
    pub end_ns: u64,
    pub detail: serde_json::Value,
}

/// The one query over sessions, newest first (ordered by id: UUIDv7 sorts by start time),
/// for the CLI, recovery and the API alike; every filter is optional.
#[derive(Debug, Clone, Default)]
pub struct SessionQuery {
    pub scenario: Option<String>,
    pub subject: Option<String>,
    pub state: Option<SessionState>,
    /// A label that must be present with this value.
    pub label: Option<(String, String)>,
    pub started_after_ns: Option<u64>,
    pub started_before_ns: Option<u64>,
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

/// A device as it took part in one session (what it reported at start).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionDevice {
    pub name: String,
    pub kind: String,
    pub model: String,
    pub serial: String,
    pub info: serde_json::Value,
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

/// The columns of a [`SessionSummary`], read by [`summary_row`], over [`SESSION_FROM`].
const SESSION_COLUMNS: &str = "s.id, sc.name, su.code, s.state, s.labels, s.started_ns, s.stopped_ns,
    s.mcap_path, s.bytes, s.sha256, s.checkpoint_ns, s.error,
    (SELECT COALESCE(SUM(messages), 0) FROM session_streams ss WHERE ss.session_id = s.id)";
const SESSION_FROM: &str =
    "FROM sessions s JOIN scenarios sc ON sc.id = s.scenario_id JOIN subjects su ON su.id = s.subject_id";

const STREAM_COLUMNS: &str = "topic, device, message_type, messages, bytes, drops, decode_errors, gaps,
    first_log_ns, last_log_ns, clock";
const EVENT_COLUMNS: &str = "kind, device, start_ns, end_ns, detail";
const ANNOTATION_COLUMNS: &str = "id, time_ns, label, source, created_ns";

type RawSummary = (SessionSummary, String, String);

/// A row in [`SESSION_COLUMNS`] order; state and labels are checked by [`finish_summary`].
fn summary_row(r: &Row<'_>) -> rusqlite::Result<RawSummary> {
    let session = Session {
        id: r.get(0)?,
        scenario: r.get(1)?,
        subject: r.get(2)?,
        state: SessionState::Recording,
        labels: BTreeMap::new(),
        started_ns: get_u64(r, 5)?,
        stopped_ns: get_u64_opt(r, 6)?,
        mcap_path: r.get(7)?,
        bytes: get_u64(r, 8)?,
        sha256: r.get(9)?,
        checkpoint_ns: get_u64_opt(r, 10)?,
        error: r.get(11)?,
    };
    Ok((SessionSummary { session, messages: get_u64(r, 12)? }, r.get(3)?, r.get(4)?))
}

fn finish_summary((mut s, state, labels): RawSummary) -> Result<SessionSummary> {
    s.session.state = SessionState::parse(&state)?;
    s.session.labels = json_column("sessions.labels", &labels)?;
    Ok(s)
}

/// A row in [`STREAM_COLUMNS`] order.
fn stream_row(r: &Row<'_>) -> rusqlite::Result<(StreamStats, Option<String>)> {
    let stats = StreamStats {
        topic: r.get(0)?,
        device: r.get(1)?,
        message_type: r.get(2)?,
        messages: get_u64(r, 3)?,
        bytes: get_u64(r, 4)?,
        drops: get_u64(r, 5)?,
        decode_errors: get_u64(r, 6)?,
        gaps: get_u64(r, 7)?,
        first_log_ns: get_u64_opt(r, 8)?,
        last_log_ns: get_u64_opt(r, 9)?,
        clock: None,
    };
    Ok((stats, r.get(10)?))
}

/// A row in [`EVENT_COLUMNS`] order.
fn event_row(r: &Row<'_>) -> rusqlite::Result<(SessionEvent, String)> {
    let event = SessionEvent {
        kind: r.get(0)?,
        device: r.get(1)?,
        start_ns: get_u64(r, 2)?,
        end_ns: get_u64(r, 3)?,
        detail: serde_json::Value::Null,
    };
    Ok((event, r.get(4)?))
}

/// A row in [`ANNOTATION_COLUMNS`] order.
fn annotation_row(r: &Row<'_>) -> rusqlite::Result<AnnotationRow> {
    Ok(AnnotationRow {
        id: r.get(0)?,
        time_ns: get_u64(r, 1)?,
        label: r.get(2)?,
        source: r.get(3)?,
        created_ns: get_u64(r, 4)?,
    })
}

impl Catalog {
    pub fn create_session(&self, s: &NewSession<'_>) -> Result<()> {
        let labels = serde_json::to_string(s.labels)
            .map_err(|e| CatalogError::Corrupt { column: "sessions.labels", detail: e.to_string() })?;
        let inserted = self.conn.execute(
            "INSERT INTO sessions (id, scenario_id, subject_id, state, labels, started_ns, mcap_path)
             VALUES (?1, ?2, ?3, 'recording', ?4, ?5, ?6) ON CONFLICT(id) DO NOTHING",
            params![s.id, s.scenario_id, s.subject_id, labels, u(s.started_ns), s.mcap_path],
        )?;
        if inserted == 0 {
            return Err(CatalogError::Conflict { what: "session", key: s.id.into() });
        }
        Ok(())
    }

    pub fn add_session_device(
        &self,
        session_id: &str,
        device_id: i64,
        info: &serde_json::Value,
    ) -> Result<()> {
        self.conn.execute(
            "INSERT OR REPLACE INTO session_devices (session_id, device_id, info) VALUES (?1, ?2, ?3)",
            params![session_id, device_id, info.to_string()],
        )?;
        Ok(())
    }

    /// Writes the live counters of a recording session (one transaction).
    pub fn checkpoint_session(
        &mut self,
        session_id: &str,
        checkpoint_ns: u64,
        bytes: u64,
        streams: &[StreamStats],
    ) -> Result<()> {
        let tx = self.conn.transaction()?;
        tx.execute(
            "UPDATE sessions SET checkpoint_ns = ?2, bytes = ?3 WHERE id = ?1",
            params![session_id, u(checkpoint_ns), u(bytes)],
        )?;
        upsert_streams(&tx, session_id, streams)?;
        tx.commit()?;
        Ok(())
    }

    /// Closes a session: final state, counts, size and checksum.
    #[allow(clippy::too_many_arguments)]
    pub fn finish_session(
        &mut self,
        session_id: &str,
        state: SessionState,
        stopped_ns: u64,
        bytes: u64,
        sha256: &str,
        streams: &[StreamStats],
        error: Option<&str>,
    ) -> Result<()> {
        let tx = self.conn.transaction()?;
        let n = tx.execute(
            "UPDATE sessions SET state = ?2, stopped_ns = ?3, bytes = ?4, sha256 = ?5, error = ?6,
                    kept_as_written = 0
             WHERE id = ?1",
            params![session_id, state.as_str(), u(stopped_ns), u(bytes), sha256, error],
        )?;
        if n == 0 {
            return Err(CatalogError::NotFound { what: "session", key: session_id.into() });
        }
        tx.execute("DELETE FROM session_streams WHERE session_id = ?1", [session_id])?;
        upsert_streams(&tx, session_id, streams)?;
        tx.commit()?;
        Ok(())
    }

    /// Flags a finished session's file as kept as written (a clean prefix without an index,
    /// after its writer failed with no room to index it); recovery indexes it later.
    pub fn mark_kept_as_written(&self, session_id: &str) -> Result<()> {
        self.conn.execute("UPDATE sessions SET kept_as_written = 1 WHERE id = ?1", [session_id])?;
        Ok(())
    }

    /// Sessions whose file is kept as written, waiting to be indexed: (id, error text).
    pub fn sessions_kept_as_written(&self) -> Result<Vec<(String, Option<String>)>> {
        let mut stmt =
            self.conn.prepare("SELECT id, error FROM sessions WHERE kept_as_written = 1 ORDER BY id")?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.collect::<Result<Vec<_>, _>>()?)
    }

    /// Marks a session failed without touching its file (nothing could be recovered).
    pub fn fail_session(&self, session_id: &str, stopped_ns: u64, error: &str) -> Result<()> {
        self.conn.execute(
            "UPDATE sessions SET state = 'failed', stopped_ns = ?2, error = ?3 WHERE id = ?1",
            params![session_id, u(stopped_ns), error],
        )?;
        Ok(())
    }

    pub fn session(&self, id: &str) -> Result<Session> {
        Ok(self.session_summary(id)?.session)
    }

    /// One session with its total message count.
    pub fn session_summary(&self, id: &str) -> Result<SessionSummary> {
        let sql = format!("SELECT {SESSION_COLUMNS} {SESSION_FROM} WHERE s.id = ?1");
        let row = self.conn.prepare_cached(&sql)?.query_row([id], summary_row).optional()?;
        finish_summary(row.ok_or_else(|| CatalogError::NotFound { what: "session", key: id.into() })?)
    }

    /// Sessions matching `q`, newest first, with their total message counts.
    ///
    /// The WHERE clause holds only the filters given, so SQLite can use the primary key
    /// for the cursor (`id < ?`) instead of scanning from the newest session down.
    pub fn query_sessions(&self, q: &SessionQuery) -> Result<Vec<SessionSummary>> {
        let mut clauses: Vec<&str> = Vec::new();
        let mut values: Vec<Box<dyn rusqlite::ToSql>> = Vec::new();
        // `+` keeps SQLite off the (subject|scenario, started_ns) indexes: walking the
        // primary key newest-first and stopping at the page size beats sorting every
        // session of the subject (measured in benches/api_load.rs).
        if let Some(v) = &q.scenario {
            clauses.push("+s.scenario_id = (SELECT id FROM scenarios WHERE name = ?)");
            values.push(Box::new(v.clone()));
        }
        if let Some(v) = &q.subject {
            clauses.push("+s.subject_id = (SELECT id FROM subjects WHERE code = ?)");
            values.push(Box::new(v.clone()));
        }
        if let Some(v) = q.state {
            clauses.push("s.state = ?");
            values.push(Box::new(v.as_str()));
        }
        if let Some((k, v)) = &q.label {
            clauses.push("json_extract(s.labels, ?) = ?");
            values.push(Box::new(format!("$.\"{}\"", k.replace('"', ""))));
            values.push(Box::new(v.clone()));
        }
        if let Some(v) = q.started_after_ns {
            clauses.push("s.started_ns >= ?");
            values.push(Box::new(u(v)));
        }
        if let Some(v) = q.started_before_ns {
            clauses.push("s.started_ns < ?");
            values.push(Box::new(u(v)));
        }
        if let Some(v) = &q.before_id {
            clauses.push("s.id < ?");
            values.push(Box::new(v.clone()));
        }
        values.push(Box::new(q.limit.map_or(-1, i64::from)));
        let filter =
            if clauses.is_empty() { String::new() } else { format!("WHERE {}", clauses.join(" AND ")) };
        let sql = format!("SELECT {SESSION_COLUMNS} {SESSION_FROM} {filter} ORDER BY s.id DESC LIMIT ?");
        let mut stmt = self.conn.prepare_cached(&sql)?;
        let rows = stmt.query_map(rusqlite::params_from_iter(values), summary_row)?;
        rows.map(|r| finish_summary(r?)).collect()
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

    /// Number of sessions per state, and the bytes they hold.
    pub fn session_counts(&self) -> Result<Vec<(SessionState, u64, u64)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT state, COUNT(*), COALESCE(SUM(bytes), 0) FROM sessions GROUP BY state")?;
        let rows = stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, get_u64(r, 1)?, get_u64(r, 2)?)))?;
        rows.map(|row| {
            let (state, n, bytes) = row?;
            Ok((SessionState::parse(&state)?, n, bytes))
        })
        .collect()
    }

    /// The devices of a session, by name.
    pub fn session_devices(&self, session_id: &str) -> Result<Vec<SessionDevice>> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT d.name, d.kind, d.model, d.serial, sd.info FROM session_devices sd
             JOIN devices d ON d.id = sd.device_id WHERE sd.session_id = ?1 ORDER BY d.name",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            let device = SessionDevice {
                name: r.get(0)?,
                kind: r.get(1)?,
                model: r.get(2)?,
                serial: r.get(3)?,
                info: serde_json::Value::Null,
            };
            Ok((device, r.get::<_, String>(4)?))
        })?;
        rows.map(|row| {
            let (mut d, info) = row?;
            d.info = json_column("session_devices.info", &info)?;
            Ok(d)
        })
        .collect()
    }

    pub fn session_streams(&self, session_id: &str) -> Result<Vec<StreamStats>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {STREAM_COLUMNS} FROM session_streams WHERE session_id = ?1 ORDER BY topic"
        ))?;
        let rows = stmt.query_map([session_id], stream_row)?;
        rows.map(|row| {
            let (mut stats, clock) = row?;
            stats.clock = clock.map(|c| json_column("session_streams.clock", &c)).transpose()?;
            Ok(stats)
        })
        .collect()
    }

    /// Counter totals per device over every session.
    pub fn device_totals(&self) -> Result<Vec<DeviceTotals>> {
        let mut stmt = self.conn.prepare(
            "SELECT device, SUM(messages), SUM(bytes), SUM(drops), SUM(decode_errors), SUM(gaps)
             FROM session_streams GROUP BY device ORDER BY device",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok(DeviceTotals {
                device: r.get(0)?,
                messages: get_u64(r, 1)?,
                bytes: get_u64(r, 2)?,
                drops: get_u64(r, 3)?,
                decode_errors: get_u64(r, 4)?,
                gaps: get_u64(r, 5)?,
            })
        })?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }
}

/// A label at a time in a session ("grasp onset").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnnotationRow {
    pub id: i64,
    pub time_ns: u64,
    pub label: String,
    pub source: String,
    pub created_ns: u64,
}

impl Catalog {
    /// Stores an annotation; returns the row.
    pub fn add_annotation(
        &self,
        session_id: &str,
        time_ns: u64,
        label: &str,
        source: &str,
    ) -> Result<AnnotationRow> {
        Ok(self.conn.query_row(
            &format!(
                "INSERT INTO annotations (session_id, time_ns, label, source, created_ns)
                 VALUES (?1, ?2, ?3, ?4, ?5) RETURNING {ANNOTATION_COLUMNS}"
            ),
            params![session_id, u(time_ns), label, source, u(now_ns())],
            annotation_row,
        )?)
    }

    pub fn annotations(&self, session_id: &str) -> Result<Vec<AnnotationRow>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {ANNOTATION_COLUMNS} FROM annotations WHERE session_id = ?1 ORDER BY time_ns, id"
        ))?;
        let rows = stmt.query_map([session_id], annotation_row)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    pub fn add_session_events(&mut self, session_id: &str, events: &[SessionEvent]) -> Result<()> {
        let tx = self.conn.transaction()?;
        {
            let mut stmt = tx.prepare(&format!(
                "INSERT INTO session_events (session_id, {EVENT_COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6)"
            ))?;
            for e in events {
                stmt.execute(params![
                    session_id,
                    e.kind,
                    e.device,
                    u(e.start_ns),
                    u(e.end_ns),
                    e.detail.to_string()
                ])?;
            }
        }
        tx.commit()?;
        Ok(())
    }

    pub fn session_events(&self, session_id: &str) -> Result<Vec<SessionEvent>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {EVENT_COLUMNS} FROM session_events WHERE session_id = ?1 ORDER BY start_ns, id"
        ))?;
        let rows = stmt.query_map([session_id], event_row)?;
        rows.map(|row| {
            let (mut e, detail) = row?;
            e.detail = json_column("session_events.detail", &detail)?;
            Ok(e)
        })
        .collect()
    }
}

fn upsert_streams(tx: &rusqlite::Transaction<'_>, session_id: &str, streams: &[StreamStats]) -> Result<()> {
    let mut stmt = tx.prepare(&format!(
        "INSERT INTO session_streams (session_id, {STREAM_COLUMNS})
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)
         ON CONFLICT(session_id, topic) DO UPDATE SET messages = excluded.messages,
             bytes = excluded.bytes, drops = excluded.drops, decode_errors = excluded.decode_errors,
             gaps = excluded.gaps, first_log_ns = excluded.first_log_ns,
             last_log_ns = excluded.last_log_ns, clock = excluded.clock"
    ))?;
    for s in streams {
        stmt.execute(params![
            session_id,
            s.topic,
            s.device,
            s.message_type,
            u(s.messages),
            u(s.bytes),
            u(s.drops),
            u(s.decode_errors),
            u(s.gaps),
            u_opt(s.first_log_ns),
            u_opt(s.last_log_ns),
            s.clock.as_ref().map(|c| c.to_string()),
        ])?;
    }
    Ok(())
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    pub(in crate::catalog) fn new_session(cat: &Catalog, id: &str) {
        let sc = cat.ensure_scenario("demo").unwrap();
        let su = cat.ensure_subject("s01").unwrap();
        let labels = BTreeMap::from([("grasp".to_string(), "top".to_string())]);
        cat.create_session(&NewSession {
            id,
            scenario_id: sc.id,
            subject_id: su.id,
            labels: &labels,
            started_ns: 10,
            mcap_path: "sessions/x.mcap",
        })
        .unwrap();
    }

    #[test]
    fn session_life_cycle() {
        let mut cat = Catalog::open_in_memory().unwrap();
        new_session(&cat, "a");
        assert!(matches!(
            cat.create_session(&NewSession {
                id: "a",
                scenario_id: 1,
                subject_id: 1,
                labels: &BTreeMap::new(),
                started_ns: 1,
                mcap_path: "p"
            }),
            Err(CatalogError::Conflict { .. })
        ));
        let stream = StreamStats {
            topic: "/tracker/tf".into(),
            device: "tracker".into(),
            message_type: "tf2_msgs/msg/TFMessage".into(),
            messages: 5,
            first_log_ns: Some(1),
            last_log_ns: Some(9),
            ..Default::default()
        };
        cat.checkpoint_session("a", 11, 100, std::slice::from_ref(&stream)).unwrap();
        let s = cat.session("a").unwrap();
        assert_eq!(s.state, SessionState::Recording);
        assert_eq!(s.bytes, 100);
        assert_eq!(s.labels["grasp"], "top");
        let done = StreamStats { messages: 7, ..stream };
        cat.finish_session("a", SessionState::Complete, 20, 200, "ab", &[done], None).unwrap();
        let s = cat.session("a").unwrap();
        assert_eq!(s.state, SessionState::Complete);
        assert_eq!(s.sha256.as_deref(), Some("ab"));
        assert_eq!(cat.session_streams("a").unwrap()[0].messages, 7);
        let recording = SessionQuery { state: Some(SessionState::Recording), ..Default::default() };
        assert!(cat.query_sessions(&recording).unwrap().is_empty());
        let all = cat.query_sessions(&SessionQuery::default()).unwrap();
        assert_eq!((all.len(), all[0].messages), (1, 7));
        assert!(matches!(cat.session("zzz"), Err(CatalogError::NotFound { .. })));
        assert_eq!(cat.session_counts().unwrap(), vec![(SessionState::Complete, 1, 200)]);
        assert_eq!(cat.device_totals().unwrap()[0].messages, 7);
    }

    #[test]
    fn one_query_pages_and_filters() {
        let mut cat = Catalog::open_in_memory().unwrap();
        let sc = cat.ensure_scenario("mug").unwrap();
        let su = cat.ensure_subject("s01").unwrap();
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
        let ids = |q: &SessionQuery| -> Vec<String> {
            cat.query_sessions(q).unwrap().into_iter().map(|s| s.session.id).collect()
        };
        assert_eq!(ids(&SessionQuery { limit: Some(2), ..Default::default() }), ["id4", "id3"]);
        let next = SessionQuery { limit: Some(2), before_id: Some("id3".into()), ..Default::default() };
        assert_eq!(ids(&next), ["id2", "id1"]);
        let side = SessionQuery { label: Some(("grasp".into(), "side".into())), ..Default::default() };
        assert_eq!(ids(&side), ["id3", "id1"]);
        let range =
            SessionQuery { started_after_ns: Some(1), started_before_ns: Some(3), ..Default::default() };
        assert_eq!(ids(&range), ["id2", "id1"]);
        let named =
            SessionQuery { scenario: Some("mug".into()), subject: Some("s01".into()), ..Default::default() };
        assert_eq!(ids(&named).len(), 5);
        let other = SessionQuery { subject: Some("s02".into()), ..Default::default() };
        assert!(ids(&other).is_empty());
        assert!(matches!(cat.delete_session("id0"), Err(CatalogError::Conflict { .. })));
        cat.fail_session("id0", 1, "x").unwrap();
        cat.delete_session("id0").unwrap();
        assert!(matches!(cat.delete_session("id0"), Err(CatalogError::NotFound { .. })));
    }

    #[test]
    fn annotations_and_events_round_trip() {
        let mut cat = Catalog::open_in_memory().unwrap();
        new_session(&cat, "a");
        let a = cat.add_annotation("a", 15, "grasp onset", "api").unwrap();
        assert_eq!((a.time_ns, a.label.as_str()), (15, "grasp onset"));
        assert_eq!(cat.annotations("a").unwrap(), vec![a]);
        let gap = SessionEvent {
            kind: "gap".into(),
            device: "tracker".into(),
            start_ns: 11,
            end_ns: 12,
            detail: serde_json::json!({"cause": "stall"}),
        };
        cat.add_session_events("a", std::slice::from_ref(&gap)).unwrap();
        assert_eq!(cat.session_events("a").unwrap(), vec![gap]);
        let too_late = cat.add_annotation("a", u64::MAX, "x", "api").unwrap_err();
        assert!(too_late.to_string().contains("does not fit"), "{too_late}");
    }
}
