//! The capture supervisor: owns the configuration and the sessions being recorded.
//!
//! One device belongs to at most one recording session: a start that asks for a busy
//! device is refused ([`SupervisorError::Busy`]) before anything is opened. Devices are
//! reserved under the lock, then opened outside it (opening a Liberty takes a while), so
//! two concurrent starts cannot both win. A watchdog thread ends sessions whose
//! `duration` has passed or whose writer or devices all stopped, and keeps one live
//! snapshot a second per session for rates over the last seconds.
//!
//! Work other than a session can hold a device too: [`Supervisor::reserve`] gives a
//! [`Reservation`] (the API's glove calibration takes the glove with it), which a start
//! needing that device is refused for, and which is not given while a session records the
//! device. It covers this process only: a `graspdb calibrate glove` run in another process
//! while `serve` runs is not seen here.
//!
//! Every method blocks (device I/O, joins, SQLite); async callers use `spawn_blocking`.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{ActiveSession, Annotation, CaptureError, SessionReport, SessionRequest};
use crate::catalog::StreamStats;
use crate::config::Config;
use crate::paths::DataDir;

/// How long live snapshots are kept for rates.
const RATE_WINDOW: Duration = Duration::from_secs(5);
const WATCHDOG_PERIOD: Duration = Duration::from_millis(200);

/// Errors of the supervisor boundary.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// `sessions`: the sessions recording (or `starting`) on `devices`; `reserved`: what
    /// holds the others through a [`Reservation`].
    #[error("{}", busy_message(devices, sessions, reserved))]
    Busy { devices: Vec<String>, sessions: Vec<String>, reserved: Vec<String> },
    #[error("device {0:?} is not configured")]
    UnknownDevice(String),
    #[error("session {0} is not recording")]
    NotRecording(String),
    #[error("session {0} is already stopping")]
    Stopping(String),
    #[error("the appliance is shutting down; no new sessions")]
    ShuttingDown,
    #[error(transparent)]
    Capture(#[from] CaptureError),
}

fn busy_message(devices: &[String], sessions: &[String], reserved: &[String]) -> String {
    let devices = devices.join(", ");
    match (sessions.is_empty(), reserved.is_empty()) {
        (_, true) => format!("device(s) {devices} already recording (session {})", sessions.join(", ")),
        (true, false) => {
            format!("device(s) {devices} reserved ({}); try again when it ends", reserved.join(", "))
        }
        (false, false) => format!(
            "device(s) {devices} already recording (session {}) or reserved ({})",
            sessions.join(", "),
            reserved.join(", ")
        ),
    }
}

/// A busy device: reserved by a start in progress, recording a session, or held by a
/// [`Reservation`] (`purpose` says for what).
#[derive(Debug, Clone)]
enum Slot {
    Starting(u64),
    Recording(String),
    Reserved { token: u64, purpose: String },
}

/// One session being recorded.
struct Running {
    id: String,
    devices: Vec<String>,
    started: Instant,
    started_ns: u64,
    deadline: Option<Instant>,
    session: Mutex<Option<ActiveSession>>,
    history: Mutex<VecDeque<(Instant, Vec<StreamStats>)>>,
}

#[derive(Default)]
struct Inner {
    busy: BTreeMap<String, Slot>,
    sessions: BTreeMap<String, Arc<Running>>,
    next_reservation: u64,
}

/// One stream of a recording session: its counters so far, and its rate over the last
/// seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveStream {
    pub counters: StreamStats,
    /// Messages per second over the last seconds (up to 5 s).
    pub rate_hz: f64,
}

/// Live figures of a session being recorded.
#[derive(Debug, Clone)]
pub struct LiveStatus {
    pub session: String,
    pub devices: Vec<String>,
    pub started_ns: u64,
    pub elapsed_secs: f64,
    /// Seconds left of the requested duration, if one was given.
    pub remaining_secs: Option<f64>,
    pub streams: Vec<LiveStream>,
    /// The writer's error (a full disk, a file-size limit): the session is being stopped.
    pub error: Option<String>,
}

/// A session that has started.
#[derive(Debug, Clone)]
pub struct Started {
    pub id: String,
    pub devices: Vec<String>,
    pub started_ns: u64,
}

/// Owns the devices and the active sessions.
pub struct Supervisor {
    data: DataDir,
    config: Config,
    inner: Mutex<Inner>,
    shutting_down: AtomicBool,
    watchdog: Mutex<Option<JoinHandle<()>>>,
    /// Reports of sessions the watchdog ended, for the API to show what happened.
    ended: Mutex<VecDeque<(String, Result<SessionReport, String>)>>,
    /// Sessions whose writer failed (a full disk, a file-size limit) since this start.
    writer_failures: AtomicU64,
    /// Live readers every session started from now on is tapped by.
    tap_sources: Mutex<super::tap::TapSources>,
}

impl Supervisor {
    /// A supervisor with its watchdog thread running.
    pub fn new(data: DataDir, config: Config) -> Result<Arc<Self>, CaptureError> {
        let sup = Arc::new(Self {
            data,
            config,
            inner: Mutex::new(Inner::default()),
            shutting_down: AtomicBool::new(false),
            watchdog: Mutex::new(None),
            ended: Mutex::new(VecDeque::new()),
            writer_failures: AtomicU64::new(0),
            tap_sources: Mutex::new(Vec::new()),
        });
        let weak = Arc::downgrade(&sup);
        let handle = std::thread::Builder::new()
            .name("supervisor".into())
            .spawn(move || watchdog(weak))
            .map_err(|source| CaptureError::Thread { name: "supervisor".into(), source })?;
        *lock(&sup.watchdog) = Some(handle);
        Ok(sup)
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Taps every session started from now on with `source` (the Foxglove server, LSL
    /// outlets).
    pub fn add_tap_source(&self, source: std::sync::Arc<dyn super::tap::TapSource>) {
        lock(&self.tap_sources).push(source);
    }

    pub fn data_dir(&self) -> &DataDir {
        &self.data
    }

    /// The devices a scenario records: its device set, or every configured device.
    pub fn devices_for(&self, device_set: &[String]) -> Result<Vec<String>, SupervisorError> {
        if device_set.is_empty() {
            return Ok(self.config.devices.iter().map(|d| d.name.clone()).collect());
        }
        for name in device_set {
            if !self.config.devices.iter().any(|d| &d.name == name) {
                return Err(SupervisorError::UnknownDevice(name.clone()));
            }
        }
        Ok(device_set.to_vec())
    }

    /// Starts recording `request` on the devices of `device_set` (all when empty); the
    /// session stops by itself after `duration` when given.
    pub fn start(
        &self,
        request: &SessionRequest,
        device_set: &[String],
        duration: Option<Duration>,
    ) -> Result<Started, SupervisorError> {
        if self.shutting_down.load(Ordering::SeqCst) {
            return Err(SupervisorError::ShuttingDown);
        }
        let devices = self.devices_for(device_set)?;
        if devices.is_empty() {
            return Err(CaptureError::NoDevices.into());
        }
        let reservation = {
            let mut inner = lock(&self.inner);
            let taken: Vec<(String, Slot)> = devices
                .iter()
                .filter_map(|d| inner.busy.get(d).map(|slot| (d.clone(), slot.clone())))
                .collect();
            if !taken.is_empty() {
                return Err(busy(taken));
            }
            let r = next_token(&mut inner);
            for d in &devices {
                inner.busy.insert(d.clone(), Slot::Starting(r));
            }
            r
        };
        let mut config = self.config.clone();
        config.devices.retain(|d| devices.contains(&d.name));
        let mut request = request.clone();
        request.taps.extend(lock(&self.tap_sources).iter().cloned());
        let result = super::start(&self.data, &config, &request);
        let mut inner = lock(&self.inner);
        let session = match result {
            Ok(s) => s,
            Err(e) => {
                release(&mut inner, &devices, |slot| matches!(slot, Slot::Starting(r) if *r == reservation));
                return Err(e.into());
            }
        };
        let started =
            Started { id: session.id.clone(), devices: devices.clone(), started_ns: session.started_ns };
        for d in &devices {
            inner.busy.insert(d.clone(), Slot::Recording(session.id.clone()));
        }
        let now = Instant::now();
        inner.sessions.insert(
            session.id.clone(),
            Arc::new(Running {
                id: session.id.clone(),
                devices,
                started: now,
                started_ns: session.started_ns,
                deadline: duration.map(|d| now + d),
                session: Mutex::new(Some(session)),
                history: Mutex::new(VecDeque::new()),
            }),
        );
        Ok(started)
    }

    /// Takes `device` for work other than a session (`purpose`, e.g. `glove calibration`)
    /// until the [`Reservation`] drops: a start that needs it is refused with
    /// [`SupervisorError::Busy`] meanwhile. Refused ([`SupervisorError::Busy`]) while a
    /// session records or starts on the device, or another reservation holds it.
    pub fn reserve(self: &Arc<Self>, device: &str, purpose: &str) -> Result<Reservation, SupervisorError> {
        if !self.config.devices.iter().any(|d| d.name == device) {
            return Err(SupervisorError::UnknownDevice(device.to_string()));
        }
        let mut inner = lock(&self.inner);
        if let Some(slot) = inner.busy.get(device) {
            return Err(busy(vec![(device.to_string(), slot.clone())]));
        }
        let token = next_token(&mut inner);
        inner.busy.insert(device.to_string(), Slot::Reserved { token, purpose: purpose.to_string() });
        Ok(Reservation { supervisor: Arc::downgrade(self), device: device.to_string(), token })
    }

    /// Stops a recording session and finishes it (`complete`).
    pub fn stop(&self, id: &str) -> Result<SessionReport, SupervisorError> {
        let running = lock(&self.inner)
            .sessions
            .get(id)
            .cloned()
            .ok_or_else(|| SupervisorError::NotRecording(id.to_string()))?;
        let session =
            lock(&running.session).take().ok_or_else(|| SupervisorError::Stopping(id.to_string()))?;
        if session.writer_error().is_some() {
            self.writer_failures.fetch_add(1, Ordering::Relaxed);
        }
        let report = session.stop();
        let mut inner = lock(&self.inner);
        inner.sessions.remove(id);
        release(&mut inner, &running.devices, |slot| matches!(slot, Slot::Recording(s) if s == id));
        Ok(report?)
    }

    /// Writes an annotation into a recording session (MCAP `/events` and the catalog).
    pub fn annotate(
        &self,
        id: &str,
        label: &str,
        time_ns: Option<u64>,
    ) -> Result<Annotation, SupervisorError> {
        let running = self.running(id)?;
        let guard = lock(&running.session);
        let session = guard.as_ref().ok_or_else(|| SupervisorError::Stopping(id.to_string()))?;
        Ok(session.annotate(label, time_ns, "api")?)
    }

    /// True while the session is being recorded (and not yet stopped).
    pub fn is_recording(&self, id: &str) -> bool {
        lock(&self.inner).sessions.contains_key(id)
    }

    /// Ids of the sessions being recorded.
    pub fn recording(&self) -> Vec<String> {
        lock(&self.inner).sessions.keys().cloned().collect()
    }

    /// Live counters and rates of a recording session.
    pub fn live(&self, id: &str) -> Option<LiveStatus> {
        let running = self.running(id).ok()?;
        Some(live_status(&running))
    }

    /// The session a device is recording, if any, with live figures.
    pub fn device_live(&self, device: &str) -> Option<LiveStatus> {
        let id = match lock(&self.inner).busy.get(device) {
            Some(Slot::Recording(id)) => id.clone(),
            _ => return None,
        };
        let mut status = self.live(&id)?;
        status.streams.retain(|s| s.counters.device == device);
        Some(status)
    }

    /// Whether a configured device is reachable now: its device file exists (emulated
    /// devices always are); None for network devices, which are not probed.
    pub fn device_present(&self, device: &str) -> Option<bool> {
        let d = self.config.devices.iter().find(|d| d.name == device)?;
        if d.kind.emulated() {
            return Some(true);
        }
        match d.kind.address() {
            Some(a) if a.starts_with('/') => Some(std::path::Path::new(a).exists()),
            _ => None,
        }
    }

    /// How many sessions' writers failed since this supervisor started.
    pub fn writer_failures(&self) -> u64 {
        self.writer_failures.load(Ordering::Relaxed)
    }

    /// Sessions the watchdog ended since the last call (duration reached, writer or devices gone).
    pub fn take_ended(&self) -> Vec<(String, Result<SessionReport, String>)> {
        lock(&self.ended).drain(..).collect()
    }

    /// Refuses new sessions and stops every recording one (each ends `complete`).
    pub fn shutdown(&self) -> Vec<(String, Result<SessionReport, SupervisorError>)> {
        self.shutting_down.store(true, Ordering::SeqCst);
        let ids = self.recording();
        let mut out = Vec::new();
        for id in ids {
            let r = self.stop(&id);
            out.push((id, r));
        }
        if let Some(h) = lock(&self.watchdog).take() {
            let _ = h.join();
        }
        out
    }

    fn running(&self, id: &str) -> Result<Arc<Running>, SupervisorError> {
        lock(&self.inner)
            .sessions
            .get(id)
            .cloned()
            .ok_or_else(|| SupervisorError::NotRecording(id.to_string()))
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.shutting_down.store(true, Ordering::SeqCst);
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn next_token(inner: &mut Inner) -> u64 {
    inner.next_reservation += 1;
    inner.next_reservation
}

/// The refusal for devices found taken.
fn busy(taken: Vec<(String, Slot)>) -> SupervisorError {
    let (mut sessions, mut reserved) = (Vec::new(), Vec::new());
    for (_, slot) in &taken {
        match slot {
            Slot::Starting(_) => sessions.push("starting".to_string()),
            Slot::Recording(id) => sessions.push(id.clone()),
            Slot::Reserved { purpose, .. } => reserved.push(purpose.clone()),
        }
    }
    sessions.dedup();
    reserved.dedup();
    SupervisorError::Busy { devices: taken.into_iter().map(|(d, _)| d).collect(), sessions, reserved }
}

/// A device held through [`Supervisor::reserve`]; given back on drop.
#[derive(Debug)]
pub struct Reservation {
    supervisor: Weak<Supervisor>,
    device: String,
    token: u64,
}

impl Reservation {
    pub fn device(&self) -> &str {
        &self.device
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        if let Some(sup) = self.supervisor.upgrade() {
            let mut inner = lock(&sup.inner);
            let token = self.token;
            release(
                &mut inner,
                std::slice::from_ref(&self.device),
                |slot| matches!(slot, Slot::Reserved { token: t, .. } if *t == token),
            );
        }
    }
}

fn release(inner: &mut Inner, devices: &[String], owned: impl Fn(&Slot) -> bool) {
    for d in devices {
        if inner.busy.get(d).is_some_and(&owned) {
            inner.busy.remove(d);
        }
    }
}

fn live_status(running: &Running) -> LiveStatus {
    let (current, error) =
        lock(&running.session).as_ref().map(|s| (s.live(), s.writer_error())).unwrap_or_default();
    let history = lock(&running.history);
    let streams = current
        .into_iter()
        .map(|s| {
            let rate_hz = history
                .front()
                .and_then(|(t0, old)| {
                    let before = old.iter().find(|o| o.topic == s.topic)?.messages;
                    let (t1, newest) = history.back()?;
                    let after = newest.iter().find(|o| o.topic == s.topic)?.messages;
                    let dt = t1.duration_since(*t0).as_secs_f64();
                    (dt > 0.0).then(|| after.saturating_sub(before) as f64 / dt)
                })
                .unwrap_or_else(|| s.rate_hz());
            LiveStream { counters: s, rate_hz }
        })
        .collect();
    LiveStatus {
        session: running.id.clone(),
        devices: running.devices.clone(),
        started_ns: running.started_ns,
        elapsed_secs: running.started.elapsed().as_secs_f64(),
        remaining_secs: running.deadline.map(|d| d.saturating_duration_since(Instant::now()).as_secs_f64()),
        streams,
        error,
    }
}

/// Ends sessions that are due, and keeps the per-second snapshots for rates.
fn watchdog(sup: Weak<Supervisor>) {
    let mut last_snapshot = Instant::now() - Duration::from_secs(1);
    loop {
        std::thread::sleep(WATCHDOG_PERIOD);
        let Some(sup) = sup.upgrade() else { return };
        if sup.shutting_down.load(Ordering::SeqCst) {
            return;
        }
        let sessions: Vec<Arc<Running>> = lock(&sup.inner).sessions.values().cloned().collect();
        let snapshot_due = last_snapshot.elapsed() >= Duration::from_secs(1);
        if snapshot_due {
            last_snapshot = Instant::now();
        }
        for running in sessions {
            let (due, why) = {
                let guard = lock(&running.session);
                match guard.as_ref() {
                    None => (false, ""),
                    // The writer logged its error; end the session now, whatever its duration.
                    Some(s) if s.writer_ended() => (true, "the writer stopped early"),
                    Some(_) if running.deadline.is_some_and(|d| Instant::now() >= d) => {
                        (true, "duration reached")
                    }
                    Some(s) if s.devices_ended() => (true, "every device stopped"),
                    Some(s) => {
                        if snapshot_due {
                            let mut h = lock(&running.history);
                            h.push_back((Instant::now(), s.live()));
                            while h.front().is_some_and(|(t, _)| t.elapsed() > RATE_WINDOW) {
                                h.pop_front();
                            }
                        }
                        (false, "")
                    }
                }
            };
            if due {
                if why != "duration reached" {
                    tracing::error!(session = %running.id, "{why}; finishing the session");
                }
                let result = match sup.stop(&running.id) {
                    // Someone else (the API, shutdown) is stopping it: theirs to report.
                    Err(SupervisorError::Stopping(_) | SupervisorError::NotRecording(_)) => continue,
                    Err(e) => {
                        tracing::error!(session = %running.id, "stopping the session failed: {e}");
                        Err(e.to_string())
                    }
                    Ok(r) => Ok(r),
                };
                let mut ended = lock(&sup.ended);
                ended.push_back((running.id.clone(), result));
                while ended.len() > 64 {
                    ended.pop_front();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reserved_device_refuses_starts_until_the_reservation_drops() {
        let dir = tempfile::tempdir().unwrap();
        let data = DataDir::create(dir.path()).unwrap();
        let sup = Supervisor::new(data, Config::embedded().unwrap()).unwrap();
        let device = sup.config().devices[0].name.clone();
        assert!(matches!(sup.reserve("nope", "test"), Err(SupervisorError::UnknownDevice(_))));
        let held = sup.reserve(&device, "glove calibration").unwrap();
        assert_eq!(held.device(), device);
        let again = sup.reserve(&device, "glove calibration").unwrap_err();
        assert!(
            matches!(&again, SupervisorError::Busy { reserved, .. } if reserved == &["glove calibration"])
        );
        let req = SessionRequest { scenario: "demo".into(), subject: "s01".into(), ..Default::default() };
        let refused = sup.start(&req, std::slice::from_ref(&device), None).unwrap_err();
        assert!(refused.to_string().contains("reserved (glove calibration)"), "{refused}");
        drop(held);
        drop(sup.reserve(&device, "glove calibration").unwrap());
    }

    #[test]
    fn a_busy_device_is_refused_and_released_after_stop() {
        let dir = tempfile::tempdir().unwrap();
        let data = DataDir::create(dir.path()).unwrap();
        let sup = Supervisor::new(data, Config::embedded().unwrap()).unwrap();
        let req = SessionRequest { scenario: "demo".into(), subject: "s01".into(), ..Default::default() };
        assert!(matches!(sup.start(&req, &["nope".into()], None), Err(SupervisorError::UnknownDevice(_))));
        let a = sup.start(&req, &[], None).unwrap();
        assert!(matches!(sup.start(&req, &[], None), Err(SupervisorError::Busy { .. })));
        std::thread::sleep(Duration::from_millis(1500));
        let live = sup.live(&a.id).unwrap();
        assert!(live.streams.iter().any(|s| s.counters.messages > 0), "{live:?}");
        let report = sup.stop(&a.id).unwrap();
        assert_eq!(report.state, crate::catalog::SessionState::Complete);
        assert!(matches!(sup.stop(&a.id), Err(SupervisorError::NotRecording(_))));
        let b = sup.start(&req, &[], Some(Duration::from_millis(300))).unwrap();
        let t = Instant::now();
        while sup.is_recording(&b.id) && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(50));
        }
        assert!(!sup.is_recording(&b.id), "the duration timer stopped it");
        assert_eq!(sup.take_ended().len(), 1);
        assert!(sup.shutdown().is_empty());
    }
}
