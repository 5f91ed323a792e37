//! The durable job queue: `jobs` rows move queued -> running -> succeeded | failed |
//! cancelled; per-item outcomes go to `job_results`.

use rusqlite::{params, OptionalExtension, Row};
use serde::{Deserialize, Serialize};

use super::time::{get_u64, get_u64_opt, u};
use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobState {
    pub const ALL: [JobState; 5] =
        [Self::Queued, Self::Running, Self::Succeeded, Self::Failed, Self::Cancelled];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }

    /// True once the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }
}

impl std::str::FromStr for JobState {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|st| st.as_str() == s)
            .ok_or_else(|| format!("unknown job state {s:?} (queued, running, succeeded, failed, cancelled)"))
    }
}

/// A job row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    pub id: i64,
    pub kind: String,
    pub state: JobState,
    /// What was submitted: `session_ids` (resolved), `query`, `params`.
    pub params: serde_json::Value,
    /// 0 to 1.
    pub progress: f64,
    pub items_done: i64,
    pub items_total: i64,
    pub error: Option<String>,
    pub created_ns: u64,
    pub started_ns: Option<u64>,
    pub finished_ns: Option<u64>,
}

/// One outcome of a job, usually per session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobResult {
    pub id: i64,
    pub job_id: i64,
    pub session_id: Option<String>,
    pub result: serde_json::Value,
    pub created_ns: u64,
}

const JOB_COLUMNS: &str = "id, kind, state, params, progress, items_done, items_total, error, created_ns,
    started_ns, finished_ns";

type RawJob = (Job, String, String);

fn job_row(r: &Row<'_>) -> rusqlite::Result<RawJob> {
    Ok((
        Job {
            id: r.get(0)?,
            kind: r.get(1)?,
            state: JobState::Queued,
            params: serde_json::Value::Null,
            progress: r.get(4)?,
            items_done: r.get(5)?,
            items_total: r.get(6)?,
            error: r.get(7)?,
            created_ns: get_u64(r, 8)?,
            started_ns: get_u64_opt(r, 9)?,
            finished_ns: get_u64_opt(r, 10)?,
        },
        r.get(2)?,
        r.get(3)?,
    ))
}

fn finish_job_row((mut job, state, params): RawJob) -> Result<Job> {
    job.state = state.parse().map_err(|detail| CatalogError::Corrupt { column: "jobs.state", detail })?;
    job.params = json_column("jobs.params", &params)?;
    Ok(job)
}

impl Catalog {
    /// Queues a job.
    pub fn create_job(&self, kind: &str, params: &serde_json::Value) -> Result<Job> {
        let id: i64 = self.conn.query_row(
            "INSERT INTO jobs (kind, state, params, created_ns) VALUES (?1, 'queued', ?2, ?3) RETURNING id",
            params![kind, params.to_string(), u(now_ns())],
            |r| r.get(0),
        )?;
        self.job(id)
    }

    pub fn job(&self, id: i64) -> Result<Job> {
        let raw = self
            .conn
            .query_row(&format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"), [id], job_row)
            .optional()?;
        finish_job_row(raw.ok_or_else(|| CatalogError::NotFound { what: "job", key: id.to_string() })?)
    }

    /// Jobs, newest first; `before` is a cursor (an id), `state` a filter.
    pub fn list_jobs(&self, state: Option<JobState>, before: Option<i64>, limit: u32) -> Result<Vec<Job>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE (?1 IS NULL OR state = ?1) AND (?2 IS NULL OR id < ?2)
             ORDER BY id DESC LIMIT ?3"
        ))?;
        let rows = stmt.query_map(params![state.map(JobState::as_str), before, i64::from(limit)], job_row)?;
        rows.map(|r| finish_job_row(r?)).collect()
    }

    /// Takes the oldest queued job and marks it running (atomically: one worker gets it).
    pub fn claim_next_job(&self) -> Result<Option<Job>> {
        let id: Option<i64> = self
            .conn
            .query_row(
                "UPDATE jobs SET state = 'running', started_ns = ?1, progress = 0, items_done = 0, error = NULL
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY id LIMIT 1)
                 RETURNING id",
                [u(now_ns())],
                |r| r.get(0),
            )
            .optional()?;
        id.map(|id| self.job(id)).transpose()
    }

    /// After a restart: jobs left `running` are queued again (their partial results go).
    pub fn requeue_running_jobs(&mut self) -> Result<usize> {
        let tx = self.conn.transaction()?;
        tx.execute(
            "DELETE FROM job_results WHERE job_id IN (SELECT id FROM jobs WHERE state = 'running')",
            [],
        )?;
        let n = tx.execute(
            "UPDATE jobs SET state = 'queued', started_ns = NULL, progress = 0, items_done = 0
             WHERE state = 'running'",
            [],
        )?;
        tx.commit()?;
        Ok(n)
    }

    /// Progress of a running job.
    pub fn set_job_progress(&self, id: i64, items_done: i64, items_total: i64) -> Result<()> {
        let progress = if items_total > 0 { items_done as f64 / items_total as f64 } else { 1.0 };
        self.conn.execute(
            "UPDATE jobs SET items_done = ?2, items_total = ?3, progress = ?4 WHERE id = ?1",
            params![id, items_done, items_total, progress.clamp(0.0, 1.0)],
        )?;
        Ok(())
    }

    /// Ends a running job; a job cancelled meanwhile stays cancelled. Returns the row.
    pub fn finish_job(&self, id: i64, state: JobState, error: Option<&str>) -> Result<Job> {
        self.conn.execute(
            "UPDATE jobs SET state = ?2, error = ?3, finished_ns = ?4 WHERE id = ?1 AND state = 'running'",
            params![id, state.as_str(), error, u(now_ns())],
        )?;
        self.job(id)
    }

    /// Cancels a queued or running job (a running one stops before its next item).
    pub fn cancel_job(&self, id: i64) -> Result<Job> {
        let n = self.conn.execute(
            "UPDATE jobs SET state = 'cancelled', finished_ns = ?2 WHERE id = ?1 AND state IN ('queued', 'running')",
            params![id, u(now_ns())],
        )?;
        let job = self.job(id)?;
        if n == 0 {
            return Err(CatalogError::Conflict { what: "job (already finished)", key: id.to_string() });
        }
        Ok(job)
    }

    pub fn add_job_result(
        &self,
        job_id: i64,
        session_id: Option<&str>,
        result: &serde_json::Value,
    ) -> Result<i64> {
        Ok(self.conn.query_row(
            "INSERT INTO job_results (job_id, session_id, result, created_ns) VALUES (?1, ?2, ?3, ?4)
             RETURNING id",
            params![job_id, session_id, result.to_string(), u(now_ns())],
            |r| r.get(0),
        )?)
    }

    pub fn job_results(&self, job_id: i64) -> Result<Vec<JobResult>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, job_id, session_id, result, created_ns FROM job_results WHERE job_id = ?1 ORDER BY id",
        )?;
        let rows = stmt.query_map([job_id], |r| {
            Ok((
                JobResult {
                    id: r.get(0)?,
                    job_id: r.get(1)?,
                    session_id: r.get(2)?,
                    result: serde_json::Value::Null,
                    created_ns: get_u64(r, 4)?,
                },
                r.get::<_, String>(3)?,
            ))
        })?;
        rows.map(|row| {
            let (mut res, text) = row?;
            res.result = json_column("job_results.result", &text)?;
            Ok(res)
        })
        .collect()
    }

    /// Jobs whose `params.session_ids` name this session, newest first.
    pub fn jobs_for_session(&self, session_id: &str) -> Result<Vec<Job>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs j WHERE EXISTS
                 (SELECT 1 FROM json_each(j.params, '$.session_ids') WHERE value = ?1)
             ORDER BY id DESC"
        ))?;
        let rows = stmt.query_map([session_id], job_row)?;
        rows.map(|r| finish_job_row(r?)).collect()
    }

    /// Number of jobs per state.
    pub fn job_counts(&self) -> Result<Vec<(JobState, u64)>> {
        let mut stmt = self.conn.prepare("SELECT state, COUNT(*) FROM jobs GROUP BY state")?;
        let rows = stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, get_u64(r, 1)?)))?;
        rows.map(|row| {
            let (state, n) = row?;
            let state =
                state.parse().map_err(|detail| CatalogError::Corrupt { column: "jobs.state", detail })?;
            Ok((state, n))
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_life_cycle_and_restart() {
        let mut cat = Catalog::open_in_memory().unwrap();
        let a = cat.create_job("verify", &serde_json::json!({"session_ids": ["x"]})).unwrap();
        let b = cat.create_job("verify", &serde_json::json!({"session_ids": []})).unwrap();
        assert_eq!(a.state, JobState::Queued);
        let claimed = cat.claim_next_job().unwrap().unwrap();
        assert_eq!((claimed.id, claimed.state), (a.id, JobState::Running));
        cat.add_job_result(a.id, None, &serde_json::json!({"ok": true})).unwrap();
        cat.set_job_progress(a.id, 1, 2).unwrap();
        assert_eq!(cat.job(a.id).unwrap().progress, 0.5);
        // A restart re-runs the running job from scratch.
        assert_eq!(cat.requeue_running_jobs().unwrap(), 1);
        assert!(cat.job_results(a.id).unwrap().is_empty());
        assert_eq!(cat.claim_next_job().unwrap().unwrap().id, a.id);
        let done = cat.finish_job(a.id, JobState::Succeeded, None).unwrap();
        assert_eq!(done.state, JobState::Succeeded);
        assert!(matches!(cat.cancel_job(a.id), Err(CatalogError::Conflict { .. })));
        assert_eq!(cat.cancel_job(b.id).unwrap().state, JobState::Cancelled);
        assert!(cat.claim_next_job().unwrap().is_none());
        assert_eq!(cat.jobs_for_session("x").unwrap().len(), 1);
        assert_eq!(cat.list_jobs(None, None, 10).unwrap()[0].id, b.id);
        assert_eq!(cat.list_jobs(None, Some(b.id), 10).unwrap()[0].id, a.id);
    }
}
