//! The durable job queue's runner: one worker thread that takes queued jobs from the
//! catalog (`jobs`), runs their kind over each session, and writes progress and per-session
//! results (`job_results`) as it goes.
//!
//! Jobs survive a restart: queued ones run, and a job found `running` at start (the
//! process died under it) is queued again and re-run from its first session. A kind is a
//! [`JobKind`] in the [`Registry`]; recognition kinds (trajectory, posture) plug in the same
//! way as the built-in `verify`.
//!
//! ```no_run
//! use std::sync::Arc;
//! use graspdb::{jobs::{Registry, Runner}, paths::DataDir};
//! # fn main() -> anyhow::Result<()> {
//! let data = DataDir::create("./graspdb-data")?;
//! let runner = Runner::start(data, Arc::new(Registry::builtin()))?;
//! runner.wake(); // a job was queued
//! runner.stop();
//! # Ok(()) }
//! ```

pub mod posture;
pub mod sync;
pub mod trajectory;
pub mod verify;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use serde_json::Value;

use crate::catalog::{Catalog, CatalogError, Job, JobState, Session, SessionState};
use crate::paths::DataDir;

/// How often the worker looks for work when nobody wakes it.
const POLL: Duration = Duration::from_millis(1000);

/// Errors of the job boundary.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error("cannot start the job worker: {0}")]
    Thread(std::io::Error),
}

/// What a kind gets to run one item.
pub struct JobContext<'a> {
    pub data: &'a DataDir,
    pub catalog: &'a Catalog,
    pub job: &'a Job,
    /// The kind's own parameters (`params.params` of the job row).
    pub params: &'a Value,
    stop: &'a AtomicBool,
}

impl JobContext<'_> {
    /// True when the appliance is shutting down: a long item may give up early (the job
    /// is re-run at the next start).
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// One kind of job: runs once per session of the job.
pub trait JobKind: Send + Sync {
    /// The name clients submit (`kind`).
    fn name(&self) -> &'static str;
    /// One line for people (shown by `GET /api/v1/jobs/kinds`).
    fn description(&self) -> &'static str;
    /// Checks the kind's parameters at submit time; the message is shown to the client.
    fn check_params(&self, params: &Value) -> Result<(), String> {
        match params {
            Value::Null => Ok(()),
            Value::Object(m) if m.is_empty() => Ok(()),
            _ => Err(format!("kind {} takes no parameters", self.name())),
        }
    }
    /// Runs on one session. `Ok` is the result stored for it (it may report findings
    /// such as mismatches); `Err` means the item could not be processed.
    fn run(&self, ctx: &JobContext<'_>, session: &Session) -> Result<Value, String>;
}

/// A kind that takes parameters (a JSON object read into `Params`) and runs on finished
/// sessions only: it gets [`JobKind`] from these, with one way of parsing, checking and
/// refusing a recording session for every such kind.
pub trait ParamsKind: Send + Sync {
    type Params: serde::de::DeserializeOwned;
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    /// The parameters' shape, shown with a parse error.
    const EXPECTED: &'static str;
    /// Checks beyond the shape; the message is shown to the client.
    fn check(_params: &Self::Params) -> Result<(), String> {
        Ok(())
    }
    /// Runs on one finished session with the job's parameters.
    fn run_finished(
        &self,
        ctx: &JobContext<'_>,
        session: &Session,
        params: Self::Params,
    ) -> Result<Value, String>;
}

fn parse_params<K: ParamsKind>(params: &Value) -> Result<K::Params, String> {
    let p: K::Params = serde_json::from_value(params.clone()).map_err(|e| {
        format!(
            "{} parameters: {} (expected {})",
            K::NAME,
            crate::input::short_message(&e.to_string()),
            K::EXPECTED
        )
    })?;
    K::check(&p)?;
    Ok(p)
}

impl<K: ParamsKind> JobKind for K {
    fn name(&self) -> &'static str {
        K::NAME
    }

    fn description(&self) -> &'static str {
        K::DESCRIPTION
    }

    fn check_params(&self, params: &Value) -> Result<(), String> {
        parse_params::<K>(params).map(|_| ())
    }

    fn run(&self, ctx: &JobContext<'_>, session: &Session) -> Result<Value, String> {
        require_finished(session)?;
        self.run_finished(ctx, session, parse_params::<K>(ctx.params)?)
    }
}

/// Job kinds read finished sessions only.
pub fn require_finished(session: &Session) -> Result<(), String> {
    if session.state == SessionState::Recording {
        return Err("the session is still recording".into());
    }
    Ok(())
}

/// The error of an item whose session file is damaged.
pub fn damaged(damage: &impl std::fmt::Display) -> String {
    format!("the session file is damaged ({damage}); recover or verify it first")
}

/// The job kinds this build knows.
#[derive(Clone, Default)]
pub struct Registry {
    kinds: BTreeMap<&'static str, Arc<dyn JobKind>>,
}

impl Registry {
    /// The built-in kinds: `verify`, `posture`, `trajectory`.
    pub fn builtin() -> Self {
        let mut r = Self::default();
        r.register(Arc::new(verify::Verify));
        r.register(Arc::new(posture::Posture));
        r.register(Arc::new(trajectory::TrajectoryJob));
        r.register(Arc::new(sync::SyncCheck));
        r
    }

    pub fn register(&mut self, kind: Arc<dyn JobKind>) {
        self.kinds.insert(kind.name(), kind);
    }

    pub fn get(&self, name: &str) -> Option<&Arc<dyn JobKind>> {
        self.kinds.get(name)
    }

    pub fn kinds(&self) -> impl Iterator<Item = &Arc<dyn JobKind>> {
        self.kinds.values()
    }
}

/// The session ids a job row runs over (`params.session_ids`).
pub fn job_sessions(job: &Job) -> Vec<String> {
    job.params
        .get("session_ids")
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(|v| v.as_str().map(str::to_string)).collect())
        .unwrap_or_default()
}

/// Wakes the worker when a job is queued (a full wake-up slot means it is already woken).
#[derive(Clone)]
pub struct JobWaker(Sender<()>);

impl JobWaker {
    pub fn wake(&self) {
        let _ = self.0.try_send(());
    }
}

/// The worker thread.
pub struct Runner {
    stop: Arc<AtomicBool>,
    wake: Sender<()>,
    thread: Option<JoinHandle<()>>,
}

impl Runner {
    /// Re-queues jobs a previous process left running, then starts the worker.
    pub fn start(data: DataDir, registry: Arc<Registry>) -> Result<Self, JobError> {
        let mut catalog = Catalog::open(&data.catalog())?;
        let requeued = catalog.requeue_running_jobs()?;
        if requeued > 0 {
            tracing::warn!(requeued, "jobs interrupted by the last shutdown are queued again");
        }
        let stop = Arc::new(AtomicBool::new(false));
        let (wake, woken) = crossbeam_channel::bounded(1);
        let worker = Worker { data, catalog, registry, stop: stop.clone() };
        let thread = std::thread::Builder::new()
            .name("jobs".into())
            .spawn(move || worker.run(&woken))
            .map_err(JobError::Thread)?;
        Ok(Self { stop, wake, thread: Some(thread) })
    }

    /// Tells the worker a job was queued (it also polls).
    pub fn wake(&self) {
        let _ = self.wake.try_send(());
    }

    /// A handle that wakes the worker, for the API.
    pub fn waker(&self) -> JobWaker {
        JobWaker(self.wake.clone())
    }

    /// Stops the worker after its current item; a job it was running stays `running` and is
    /// re-run at the next start.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.wake.try_send(());
        if let Some(t) = self.thread.take() {
            if t.join().is_err() {
                tracing::error!("the job worker panicked");
            }
        }
    }
}

impl Drop for Runner {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct Worker {
    data: DataDir,
    catalog: Catalog,
    registry: Arc<Registry>,
    stop: Arc<AtomicBool>,
}

impl Worker {
    fn run(self, woken: &Receiver<()>) {
        while !self.stop.load(Ordering::Relaxed) {
            match self.catalog.claim_next_job() {
                Ok(Some(job)) => {
                    if let Err(e) = self.run_job(&job) {
                        // the catalog failed under the job: record that on the job if it can be
                        match self.catalog.finish_job(job.id, JobState::Failed, Some(&e.to_string())) {
                            Ok(_) => tracing::error!(job = job.id, "job failed: {e}"),
                            Err(mark) => tracing::error!(
                                job = job.id,
                                "job failed: {e}; it cannot be marked failed either ({mark}), so the catalog shows it running until the next start, which runs it again"
                            ),
                        }
                    }
                    continue;
                }
                Ok(None) => {}
                Err(e) => tracing::error!("cannot read the job queue: {e}"),
            }
            match woken.recv_timeout(POLL) {
                Ok(()) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
    }

    fn run_job(&self, job: &Job) -> Result<(), CatalogError> {
        let Some(kind) = self.registry.get(&job.kind) else {
            self.catalog.finish_job(
                job.id,
                JobState::Failed,
                Some(&format!("unknown job kind {:?}", job.kind)),
            )?;
            return Ok(());
        };
        let sessions = job_sessions(job);
        let total = i64::try_from(sessions.len()).unwrap_or(i64::MAX);
        let params = job.params.get("params").cloned().unwrap_or(Value::Null);
        let ctx =
            JobContext { data: &self.data, catalog: &self.catalog, job, params: &params, stop: &self.stop };
        self.catalog.set_job_progress(job.id, 0, total)?;
        let mut failed = Vec::new();
        for (done, id) in sessions.iter().enumerate() {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(()); // left running: re-run at the next start
            }
            if self.catalog.job(job.id)?.state == JobState::Cancelled {
                tracing::info!(job = job.id, "cancelled");
                return Ok(());
            }
            let outcome = match self.catalog.session(id) {
                Ok(session) => kind.run(&ctx, &session).map(|r| (Some(id.as_str()), r)),
                Err(CatalogError::NotFound { .. }) => Err(format!("session {id} not found")),
                Err(e) => return Err(e),
            };
            match outcome {
                Ok((sid, result)) => {
                    self.catalog.add_job_result(job.id, sid, &result)?;
                }
                Err(message) => {
                    let result = serde_json::json!({ "session": id, "ok": false, "error": message });
                    let known = self.catalog.session(id).is_ok();
                    self.catalog.add_job_result(job.id, known.then_some(id.as_str()), &result)?;
                    failed.push(format!("{id}: {message}"));
                }
            }
            self.catalog.set_job_progress(job.id, i64::try_from(done + 1).unwrap_or(i64::MAX), total)?;
        }
        let error = (!failed.is_empty())
            .then(|| format!("{} of {} items failed: {}", failed.len(), total, failed.join("; ")));
        let done = self.catalog.finish_job(job.id, JobState::Succeeded, error.as_deref())?;
        tracing::info!(job = job.id, kind = %job.kind, state = done.state.as_str(), "job finished");
        Ok(())
    }
}
