//! Sync-check results (table `sync_checks`): the last measured lag of each stream of a session.

use rusqlite::params;
use serde::{Deserialize, Serialize};

use super::time::{get_u64, get_u64_opt, u, u_opt};
use super::{json_column, now_ns, Catalog, Result};

/// A sync-check result to store.
#[derive(Debug, Clone)]
pub struct NewSyncCheck<'a> {
    pub session_id: &'a str,
    pub stream: &'a str,
    pub kind: &'a str,
    pub reference: &'a str,
    pub status: &'a str,
    pub lag_ns: Option<i64>,
    pub uncertainty_ns: Option<u64>,
    pub samples: u64,
    pub used: u64,
    pub detail: &'a serde_json::Value,
    pub job_id: Option<i64>,
}

/// A stored sync-check result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyncCheckRow {
    pub session_id: String,
    /// The topic checked, e.g. `/camera_left/image`.
    pub stream: String,
    /// `camera` or `glove`.
    pub kind: String,
    /// What it was checked against, e.g. `/tf:object`.
    pub reference: String,
    /// `ok`, `too_little_motion`, `no_calibration`, `no_reference`, `no_data`.
    pub status: String,
    /// How late the stream's stamps are, ns (subtract to align); null unless `ok`.
    pub lag_ns: Option<i64>,
    /// Standard error of the lag, ns.
    pub uncertainty_ns: Option<u64>,
    /// Samples the reference covers.
    pub samples: u64,
    /// Samples in the final fit.
    pub used: u64,
    /// The whole estimate, the calibration and the parameters used.
    pub detail: serde_json::Value,
    pub checked_ns: u64,
    /// The job that ran it; null when run by the CLI.
    pub job_id: Option<i64>,
}

const COLUMNS: &str = "session_id, stream, kind, reference, status, lag_ns, uncertainty_ns, samples, used, \
                       detail, checked_ns, job_id";

fn row(r: &rusqlite::Row<'_>) -> rusqlite::Result<(SyncCheckRow, String)> {
    Ok((
        SyncCheckRow {
            session_id: r.get(0)?,
            stream: r.get(1)?,
            kind: r.get(2)?,
            reference: r.get(3)?,
            status: r.get(4)?,
            lag_ns: r.get(5)?,
            uncertainty_ns: get_u64_opt(r, 6)?,
            samples: get_u64(r, 7)?,
            used: get_u64(r, 8)?,
            detail: serde_json::Value::Null,
            checked_ns: get_u64(r, 10)?,
            job_id: r.get(11)?,
        },
        r.get(9)?,
    ))
}

impl Catalog {
    /// Stores the results of one sync check of a session: its rows replace the session's
    /// earlier ones (a stream the new check did not see keeps no stale row).
    pub fn replace_sync_checks(&self, session_id: &str, checks: &[NewSyncCheck<'_>]) -> Result<()> {
        let tx = self.conn.unchecked_transaction()?;
        tx.execute("DELETE FROM sync_checks WHERE session_id = ?1", [session_id])?;
        let checked = now_ns();
        for c in checks {
            tx.execute(
                &format!("INSERT INTO sync_checks ({COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)"),
                params![
                    c.session_id,
                    c.stream,
                    c.kind,
                    c.reference,
                    c.status,
                    c.lag_ns,
                    u_opt(c.uncertainty_ns),
                    u(c.samples),
                    u(c.used),
                    c.detail.to_string(),
                    u(checked),
                    c.job_id
                ],
            )?;
        }
        tx.commit()?;
        Ok(())
    }

    /// The stored sync checks of a session, by stream.
    pub fn sync_checks(&self, session_id: &str) -> Result<Vec<SyncCheckRow>> {
        let mut stmt = self
            .conn
            .prepare(&format!("SELECT {COLUMNS} FROM sync_checks WHERE session_id = ?1 ORDER BY stream"))?;
        let rows = stmt.query_map([session_id], row)?;
        rows.map(|r| {
            let (mut c, detail) = r?;
            c.detail = json_column("sync_checks.detail", &detail)?;
            Ok(c)
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_replaces_the_last_one_of_its_session() {
        let cat = Catalog::open_in_memory().unwrap();
        let id = "a".to_string();
        crate::catalog::sessions::tests::new_session(&cat, &id);
        let detail = serde_json::json!({"fitted_lag_ms": 12.0});
        let check = |stream: &'static str, lag_ns: Option<i64>| NewSyncCheck {
            session_id: &id,
            stream,
            kind: "camera",
            reference: "/tracker/tf:object",
            status: if lag_ns.is_some() { "ok" } else { "too_little_motion" },
            lag_ns,
            uncertainty_ns: Some(40_000),
            samples: 300,
            used: 290,
            detail: &detail,
            job_id: None,
        };
        cat.replace_sync_checks(
            &id,
            &[check("/camera_left/image", Some(-12_000_000)), check("/camera_right/image", None)],
        )
        .unwrap();
        let rows = cat.sync_checks(&id).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].lag_ns, Some(-12_000_000));
        assert_eq!(rows[0].detail, detail);
        assert_eq!(rows[1].status, "too_little_motion");
        cat.replace_sync_checks(&id, &[check("/camera_left/image", Some(3))]).unwrap();
        let rows = cat.sync_checks(&id).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].lag_ns, Some(3));
    }
}
