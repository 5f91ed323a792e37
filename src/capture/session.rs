//! A session being recorded: annotations, live counters, and the stop that finishes the
//! file and the catalog row (or, after a writer failure, recovers or keeps what was written).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::Serialize;

use super::device::{self, DeviceReport};
use super::writer::{SharedMetadata, WriterReport};
use super::{cpu, limits, streams, writer, CaptureError};
use crate::archive;
use crate::catalog::{Catalog, SessionEvent, SessionState, StreamStats};
use crate::clock::SessionClock;
use crate::encoding::Header;
use crate::paths::DataDir;

/// The outcome of a session, as `record` prints it.
#[derive(Debug, Clone, Serialize)]
pub struct SessionReport {
    pub session: String,
    pub state: SessionState,
    pub file: PathBuf,
    pub started_ns: u64,
    pub stopped_ns: u64,
    pub duration_secs: f64,
    pub bytes: u64,
    pub sha256: String,
    pub streams: Vec<StreamStats>,
    pub error: Option<String>,
    /// The writer's error when it failed (a full disk, a file-size limit): the session then
    /// ended early, `interrupted` (recovered) or `failed` (kept as written).
    pub writer_error: Option<String>,
    /// CPU seconds of this process's threads up to the stop: the recorder's own (device
    /// threads, writer, main) and everything else (emulators on this machine).
    pub cpu: cpu::CpuSplit,
}

pub(super) struct RunningDevice {
    pub(super) name: String,
    pub(super) thread: JoinHandle<DeviceReport>,
    /// Dropped after the device thread has stopped the stream.
    pub(super) emulator: Option<Box<dyn Send>>,
    pub(super) faults: Option<firmware_host::emu::FaultHandle>,
}

/// A session being recorded.
pub struct ActiveSession {
    pub id: String,
    pub mcap_path: PathBuf,
    pub started_ns: u64,
    pub(super) data_dir: DataDir,
    pub(super) clock: SessionClock,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) devices: Vec<RunningDevice>,
    pub(super) writer: Option<JoinHandle<WriterReport>>,
    /// The supervisor's own handle on the writer queue: the writer finishes only after
    /// this is dropped, so final metadata written at stop cannot race the finish.
    pub(super) writer_tx: Option<crossbeam_channel::Sender<streams::Sample>>,
    /// Writes the live counts into the catalog; finished before the final row.
    pub(super) checkpointer: Option<writer::Checkpointer>,
    pub(super) live: Arc<Mutex<Vec<StreamStats>>>,
    pub(super) final_metadata: SharedMetadata,
    /// The writer's error, as soon as it failed.
    pub(super) failure: writer::WriterFailure,
}

/// An annotation as recorded.
#[derive(Debug, Clone, Serialize)]
pub struct Annotation {
    pub id: i64,
    pub session: String,
    pub label: String,
    pub time_ns: u64,
}

impl ActiveSession {
    /// Writes an annotation ("grasp onset") into the MCAP (`/events`, kind `annotation`)
    /// and the catalog, at `time_ns` (session clock; now when None).
    pub fn annotate(
        &self,
        label: &str,
        time_ns: Option<u64>,
        source: &str,
    ) -> Result<Annotation, CaptureError> {
        let now = self.clock.now_ns();
        let time_ns = time_ns.unwrap_or(now);
        let tx = self.writer_tx.as_ref().ok_or_else(|| CaptureError::Panicked("writer".into()))?;
        let event = crate::encoding::Event {
            header: Header::new(now, ""),
            kind: "annotation".into(),
            device: String::new(),
            start_ns: i64::try_from(time_ns).unwrap_or(i64::MAX),
            end_ns: i64::try_from(time_ns).unwrap_or(i64::MAX),
            detail: serde_json::json!({ "label": label, "source": source }).to_string(),
        };
        let sample = streams::Sample {
            stream: 0,
            log_time_ns: now,
            publish_time_ns: time_ns,
            sequence: None,
            payload: streams::Payload::Event(event),
        };
        // Annotations are rare and precious: wait for room rather than drop.
        tx.send_timeout(sample, Duration::from_secs(2)).map_err(|_| CaptureError::Device {
            device: "writer".into(),
            message: "queue full or writer gone; annotation not recorded".into(),
        })?;
        let catalog = Catalog::open(&self.data_dir.catalog())?;
        let id = catalog.add_annotation(&self.id, time_ns, label, source)?.id;
        Ok(Annotation { id, session: self.id.clone(), label: label.to_string(), time_ns })
    }

    /// Live per-stream counters (refreshed by the writer about once a second).
    pub fn live(&self) -> Vec<StreamStats> {
        self.live.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// True when the writer thread has ended on its own (a write error).
    pub fn writer_ended(&self) -> bool {
        self.writer.as_ref().is_none_or(|w| w.is_finished())
    }

    /// The writer's error, from the moment it failed (the session is then stopping).
    pub fn writer_error(&self) -> Option<String> {
        self.failure.get()
    }

    /// The fault-injection handle of an emulated device (unplug, stall, garbage, ...).
    pub fn emulator_faults(&self, device: &str) -> Option<firmware_host::emu::FaultHandle> {
        self.devices.iter().find(|d| d.name == device).and_then(|d| d.faults.clone())
    }

    /// True when every device thread has ended on its own (all devices failed).
    pub fn devices_ended(&self) -> bool {
        self.devices.iter().all(|d| d.thread.is_finished())
    }

    /// Stops the devices, finishes the file and closes the catalog row.
    pub fn stop(mut self) -> Result<SessionReport, CaptureError> {
        let cpu = cpu::split();
        self.stop.store(true, Ordering::Relaxed);
        let mut device_errors = Vec::new();
        let mut events = Vec::new();
        for dev in std::mem::take(&mut self.devices) {
            let report =
                dev.thread.join().map_err(|_| CaptureError::Panicked(format!("dev-{}", dev.name)))?;
            drop(dev.emulator);
            if let Some(e) = &report.error {
                device_errors.push(format!("{}: {e}", dev.name));
            }
            if let Some((source, map)) = &report.final_clock {
                if let Ok(mut m) = self.final_metadata.lock() {
                    m.push((format!("clock.{}", dev.name), device::clock_metadata(&dev.name, source, map)));
                }
            }
            events.extend(report.gaps.iter().map(|g| SessionEvent {
                kind: "gap".into(),
                device: dev.name.clone(),
                start_ns: g.start_ns,
                end_ns: g.end_ns,
                detail: serde_json::json!({"cause": g.cause.as_str(), "detail": g.detail}),
            }));
        }
        drop(self.writer_tx.take());
        let writer = self.writer.take().ok_or_else(|| CaptureError::Panicked("writer".into()))?;
        let report = writer.join().map_err(|_| CaptureError::Panicked("writer".into()))?;
        if let Some(c) = self.checkpointer.take() {
            c.finish();
        }
        let stopped_ns = self.clock.now_ns();
        // A writer that failed (a full disk): the reserve kept at the start gives the final
        // rows their room.
        if report.error.is_some() && limits::release_catalog_reserve(self.data_dir.root()) {
            tracing::info!(session = %self.id, "released the catalog's reserve for the final rows");
        }
        let mut catalog = Catalog::open(&self.data_dir.catalog())?;
        if let Some(e) = report.error {
            // Gap events are worth keeping, but not at the price of the session's final state.
            if let Err(ce) = catalog.add_session_events(&self.id, &events) {
                tracing::error!(session = %self.id, "{} gap events not stored: {ce}", events.len());
            }
            return self.finish_after_writer_failure(&mut catalog, &e, report.streams, stopped_ns, cpu);
        }
        catalog.add_session_events(&self.id, &events)?;
        let sha256 = archive::sha256_file(&self.mcap_path)
            .map_err(|source| CaptureError::Create { path: self.mcap_path.clone(), source })?;
        let error = (!device_errors.is_empty()).then(|| device_errors.join("; "));
        catalog.finish_session(
            &self.id,
            SessionState::Complete,
            stopped_ns,
            report.bytes,
            &sha256,
            &report.streams,
            error.as_deref(),
        )?;
        tracing::info!(session = %self.id, "complete");
        Ok(SessionReport {
            session: self.id.clone(),
            state: SessionState::Complete,
            file: self.mcap_path.clone(),
            started_ns: self.started_ns,
            stopped_ns,
            duration_secs: (stopped_ns.saturating_sub(self.started_ns)) as f64 / 1e9,
            bytes: report.bytes,
            sha256,
            streams: report.streams,
            error,
            writer_error: None,
            cpu,
        })
    }
}

impl ActiveSession {
    /// Ends a session whose writer failed: recovers (indexes) the file up to its last flush
    /// when there is room for the copy (`interrupted`); otherwise keeps the file as written
    /// and counts what it holds (`failed`). Either way the row leaves `recording` and says why.
    fn finish_after_writer_failure(
        &self,
        catalog: &mut Catalog,
        error: &writer::WriterError,
        writer_streams: Vec<StreamStats>,
        stopped_ns: u64,
        cpu: cpu::CpuSplit,
    ) -> Result<SessionReport, CaptureError> {
        let cause = format!("the writer failed, so the recording was stopped: {error}");
        let len = std::fs::metadata(&self.mcap_path).map(|m| m.len()).unwrap_or(0);
        let dir = self.mcap_path.parent().unwrap_or(self.data_dir.root());
        let recovered = archive::recover::room_for_copy(dir, len).and_then(|()| {
            let note = format!("{cause}; recovered up to the last flush");
            archive::recover_session(&self.data_dir, catalog, &self.id, Some(&note))
                .map_err(|e| e.to_string())
        });
        let writer_error = error.to_string();
        let report = |state, bytes, sha256, streams, text| SessionReport {
            session: self.id.clone(),
            state,
            file: self.mcap_path.clone(),
            started_ns: self.started_ns,
            stopped_ns,
            duration_secs: (stopped_ns.saturating_sub(self.started_ns)) as f64 / 1e9,
            bytes,
            sha256,
            streams,
            error: Some(text),
            writer_error: Some(writer_error.clone()),
            cpu,
        };
        let why = match recovered {
            Ok(_) => {
                let session = catalog.session(&self.id)?;
                let streams = catalog.session_streams(&self.id)?;
                let text = session.error.clone().unwrap_or_else(|| cause.clone());
                return Ok(report(
                    session.state,
                    session.bytes,
                    session.sha256.unwrap_or_default(),
                    streams,
                    text,
                ));
            }
            Err(why) => why,
        };
        // The writer cut the file back to its last flush: a clean MCAP prefix without an
        // index, which streaming readers read whole. Count what it holds.
        let scanned = archive::scan(&self.mcap_path).unwrap_or_default();
        let streams = archive::recover::readable_streams(&scanned, writer_streams);
        let messages: u64 = streams.iter().map(|s| s.messages).sum();
        let last_ns = streams.iter().filter_map(|s| s.last_log_ns).max().unwrap_or(self.started_ns);
        let not_indexed = archive::recover::NOT_INDEXED;
        let text = format!(
            "{cause}{not_indexed}{why}): the file is kept as written, {messages} messages \
             (the first {:.1} s) readable by a streaming MCAP reader; the next start of graspdb \
             (or `graspdb sessions recover`) indexes it once there is room",
            last_ns.saturating_sub(self.started_ns) as f64 / 1e9
        );
        let sha256 = archive::sha256_file(&self.mcap_path)
            .map_err(|source| CaptureError::Create { path: self.mcap_path.clone(), source })?;
        catalog.finish_session(
            &self.id,
            SessionState::Failed,
            stopped_ns,
            len,
            &sha256,
            &streams,
            Some(&text),
        )?;
        catalog.mark_kept_as_written(&self.id)?;
        tracing::error!(session = %self.id, "{text}");
        Ok(report(SessionState::Failed, len, sha256, streams, text))
    }
}

impl Drop for ActiveSession {
    /// Best effort: a session dropped without `stop()` still stops its threads; the file is
    /// then finished by the writer but the catalog row is left to recovery.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for dev in std::mem::take(&mut self.devices) {
            let _ = dev.thread.join();
        }
        drop(self.writer_tx.take());
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
        if let Some(c) = self.checkpointer.take() {
            c.finish();
        }
    }
}
