//! Sessions and their streams.

use std::collections::BTreeMap;

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::{json_column, Catalog, CatalogError, Result};

/// Where a session is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
    pub started_ns: i64,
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
    pub started_ns: i64,
    pub stopped_ns: Option<i64>,
    pub mcap_path: String,
    pub bytes: i64,
    pub sha256: Option<String>,
    pub checkpoint_ns: Option<i64>,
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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionEvent {
    pub kind: String,
    pub device: String,
    pub start_ns: i64,
    pub end_ns: i64,
    pub detail: serde_json::Value,
}

/// Filters for listing sessions; all optional.
#[derive(Debug, Clone, Default)]
pub struct SessionFilter {
    pub scenario: Option<String>,
    pub subject: Option<String>,
    pub state: Option<SessionState>,
    pub limit: Option<u32>,
}

const SESSION_SELECT: &str = "SELECT s.id, sc.name, su.code, s.state, s.labels, s.started_ns,
        s.stopped_ns, s.mcap_path, s.bytes, s.sha256, s.checkpoint_ns, s.error
    FROM sessions s JOIN scenarios sc ON sc.id = s.scenario_id JOIN subjects su ON su.id = s.subject_id";

fn session_row(r: &Row<'_>) -> rusqlite::Result<(Session, String, String)> {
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
        r.get(3)?,
        r.get(4)?,
    ))
}

fn finish_row((mut s, state, labels): (Session, String, String)) -> Result<Session> {
    s.state = SessionState::parse(&state)?;
    s.labels = json_column("sessions.labels", &labels)?;
    Ok(s)
}

fn to_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

fn to_u64(v: Option<i64>) -> Option<u64> {
    v.map(|x| u64::try_from(x).unwrap_or(0))
}

impl Catalog {
    pub fn create_session(&self, s: &NewSession<'_>) -> Result<()> {
        let labels = serde_json::to_string(s.labels)
            .map_err(|e| CatalogError::Corrupt { column: "sessions.labels", detail: e.to_string() })?;
        let inserted = self.conn.execute(
            "INSERT INTO sessions (id, scenario_id, subject_id, state, labels, started_ns, mcap_path)
             VALUES (?1, ?2, ?3, 'recording', ?4, ?5, ?6) ON CONFLICT(id) DO NOTHING",
            params![s.id, s.scenario_id, s.subject_id, labels, s.started_ns, s.mcap_path],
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
        checkpoint_ns: i64,
        bytes: u64,
        streams: &[StreamStats],
    ) -> Result<()> {
        let tx = self.conn.transaction()?;
        tx.execute(
            "UPDATE sessions SET checkpoint_ns = ?2, bytes = ?3 WHERE id = ?1",
            params![session_id, checkpoint_ns, to_i64(bytes)],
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
        stopped_ns: i64,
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
            params![session_id, state.as_str(), stopped_ns, to_i64(bytes), sha256, error],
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
    pub fn fail_session(&self, session_id: &str, stopped_ns: i64, error: &str) -> Result<()> {
        self.conn.execute(
            "UPDATE sessions SET state = 'failed', stopped_ns = ?2, error = ?3 WHERE id = ?1",
            params![session_id, stopped_ns, error],
        )?;
        Ok(())
    }

    pub fn session(&self, id: &str) -> Result<Session> {
        let row = self
            .conn
            .query_row(&format!("{SESSION_SELECT} WHERE s.id = ?1"), [id], session_row)
            .optional()?;
        finish_row(row.ok_or_else(|| CatalogError::NotFound { what: "session", key: id.into() })?)
    }

    /// Sessions, newest first.
    pub fn list_sessions(&self, filter: &SessionFilter) -> Result<Vec<Session>> {
        let sql = format!(
            "{SESSION_SELECT} WHERE (?1 IS NULL OR sc.name = ?1) AND (?2 IS NULL OR su.code = ?2)
                AND (?3 IS NULL OR s.state = ?3)
             ORDER BY s.started_ns DESC, s.id DESC LIMIT ?4"
        );
        let mut stmt = self.conn.prepare(&sql)?;
        let limit = filter.limit.map_or(-1, i64::from);
        let rows = stmt.query_map(
            params![filter.scenario, filter.subject, filter.state.map(SessionState::as_str), limit],
            session_row,
        )?;
        rows.map(|r| finish_row(r?)).collect()
    }

    pub fn session_streams(&self, session_id: &str) -> Result<Vec<StreamStats>> {
        let mut stmt = self.conn.prepare(
            "SELECT topic, device, message_type, messages, bytes, drops, decode_errors, gaps,
                    first_log_ns, last_log_ns, clock
             FROM session_streams WHERE session_id = ?1 ORDER BY topic",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            Ok((
                StreamStats {
                    topic: r.get(0)?,
                    device: r.get(1)?,
                    message_type: r.get(2)?,
                    messages: r.get::<_, i64>(3)?.max(0) as u64,
                    bytes: r.get::<_, i64>(4)?.max(0) as u64,
                    drops: r.get::<_, i64>(5)?.max(0) as u64,
                    decode_errors: r.get::<_, i64>(6)?.max(0) as u64,
                    gaps: r.get::<_, i64>(7)?.max(0) as u64,
                    first_log_ns: to_u64(r.get(8)?),
                    last_log_ns: to_u64(r.get(9)?),
                    clock: None,
                },
                r.get::<_, Option<String>>(10)?,
            ))
        })?;
        rows.map(|row| {
            let (mut stats, clock) = row?;
            stats.clock = clock.map(|c| json_column("session_streams.clock", &c)).transpose()?;
            Ok(stats)
        })
        .collect()
    }
}

/// A label at a time in a session ("grasp onset").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnnotationRow {
    pub id: i64,
    pub time_ns: i64,
    pub label: String,
    pub source: String,
    pub created_ns: i64,
}

impl Catalog {
    pub fn add_annotation(&self, session_id: &str, time_ns: i64, label: &str, source: &str) -> Result<i64> {
        Ok(self.conn.query_row(
            "INSERT INTO annotations (session_id, time_ns, label, source, created_ns)
             VALUES (?1, ?2, ?3, ?4, ?5) RETURNING id",
            params![session_id, time_ns, label, source, super::now_ns()],
            |r| r.get(0),
        )?)
    }

    pub fn annotations(&self, session_id: &str) -> Result<Vec<AnnotationRow>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, time_ns, label, source, created_ns FROM annotations
             WHERE session_id = ?1 ORDER BY time_ns, id",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            Ok(AnnotationRow {
                id: r.get(0)?,
                time_ns: r.get(1)?,
                label: r.get(2)?,
                source: r.get(3)?,
                created_ns: r.get(4)?,
            })
        })?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    pub fn add_session_events(&mut self, session_id: &str, events: &[SessionEvent]) -> Result<()> {
        let tx = self.conn.transaction()?;
        {
            let mut stmt = tx.prepare(
                "INSERT INTO session_events (session_id, kind, device, start_ns, end_ns, detail)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            )?;
            for e in events {
                stmt.execute(params![
                    session_id,
                    e.kind,
                    e.device,
                    e.start_ns,
                    e.end_ns,
                    e.detail.to_string()
                ])?;
            }
        }
        tx.commit()?;
        Ok(())
    }

    pub fn session_events(&self, session_id: &str) -> Result<Vec<SessionEvent>> {
        let mut stmt = self.conn.prepare(
            "SELECT kind, device, start_ns, end_ns, detail FROM session_events
             WHERE session_id = ?1 ORDER BY start_ns, id",
        )?;
        let rows = stmt.query_map([session_id], |r| {
            Ok((
                SessionEvent {
                    kind: r.get(0)?,
                    device: r.get(1)?,
                    start_ns: r.get(2)?,
                    end_ns: r.get(3)?,
                    detail: serde_json::Value::Null,
                },
                r.get::<_, String>(4)?,
            ))
        })?;
        rows.map(|row| {
            let (mut e, detail) = row?;
            e.detail = json_column("session_events.detail", &detail)?;
            Ok(e)
        })
        .collect()
    }
}

fn upsert_streams(tx: &rusqlite::Transaction<'_>, session_id: &str, streams: &[StreamStats]) -> Result<()> {
    let mut stmt = tx.prepare(
        "INSERT INTO session_streams (session_id, topic, device, message_type, messages, bytes,
             drops, decode_errors, gaps, first_log_ns, last_log_ns, clock)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)
         ON CONFLICT(session_id, topic) DO UPDATE SET messages = excluded.messages,
             bytes = excluded.bytes, drops = excluded.drops, decode_errors = excluded.decode_errors,
             gaps = excluded.gaps, first_log_ns = excluded.first_log_ns,
             last_log_ns = excluded.last_log_ns, clock = excluded.clock",
    )?;
    for s in streams {
        stmt.execute(params![
            session_id,
            s.topic,
            s.device,
            s.message_type,
            to_i64(s.messages),
            to_i64(s.bytes),
            to_i64(s.drops),
            to_i64(s.decode_errors),
            to_i64(s.gaps),
            s.first_log_ns.map(to_i64),
            s.last_log_ns.map(to_i64),
            s.clock.as_ref().map(|c| c.to_string()),
        ])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn new_session(cat: &Catalog, id: &str) {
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
        let filter = SessionFilter { state: Some(SessionState::Recording), ..Default::default() };
        assert!(cat.list_sessions(&filter).unwrap().is_empty());
        assert_eq!(cat.list_sessions(&SessionFilter::default()).unwrap().len(), 1);
        assert!(matches!(cat.session("zzz"), Err(CatalogError::NotFound { .. })));
    }
}
