//! The session writer thread: samples -> CDR -> MCAP (zstd chunks), flushed and synced; and
//! the checkpointer thread that copies the writer's live counts into the catalog.
//!
//! The writer never touches the catalog. SQLite's write lock can be held by another
//! connection for seconds (a long job, a backup, a `sqlite3` shell left in a transaction), and
//! a writer waiting for it would let the device queue overflow and drop samples. The writer
//! publishes its counts under a mutex; the checkpointer writes them, and may wait.
//!
//! A write, flush or sync error (a full disk, a file-size limit) ends the writer at once:
//! it publishes the error in [`WriterFailure`], writes nothing more, cuts the file back to
//! the end of its last durable flush (so it stays a clean, readable MCAP prefix, and the
//! space of the half-written chunk is free again for the catalog) and returns. The recorder
//! sees the thread end, stops the devices and finalises the session.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use mcap::records::MessageHeader;

use super::streams::{Payload, Sample, StreamCounters, StreamSpec};
use super::tap::{Tap, TapMessage, TapOutput};
use crate::catalog::{Catalog, StreamStats};
use crate::clock::SessionClock;
use crate::encoding::{rosbag2, CdrWriter, Log, MESSAGE_ENCODING};

/// Errors of the writer boundary.
#[derive(Debug, thiserror::Error)]
pub enum WriterError {
    #[error("MCAP write to {path} failed: {}", crate::error_chain(.source))]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("I/O on {path} failed: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// What the writer hands back when the session ends.
#[derive(Debug)]
pub struct WriterReport {
    pub streams: Vec<StreamStats>,
    pub bytes: u64,
    /// The first write error; the file is intact up to the last flush before it (and was
    /// cut back to that length).
    pub error: Option<WriterError>,
}

/// The writer's first error, shared with the recorder and the live views as soon as it
/// happens (the thread ends right after).
#[derive(Debug, Clone, Default)]
pub struct WriterFailure(Arc<std::sync::OnceLock<String>>);

impl WriterFailure {
    /// Records the error text; the first one wins.
    pub fn set(&self, error: &WriterError) {
        let _ = self.0.set(error.to_string());
    }

    /// The error text, once the writer has failed.
    pub fn get(&self) -> Option<String> {
        self.0.get().cloned()
    }
}

/// Timing of the writer.
#[derive(Debug, Clone, Copy)]
pub struct WriterTiming {
    pub flush_interval: Duration,
    /// How often the writer publishes its counts, and the checkpointer writes them.
    pub checkpoint_interval: Duration,
}

pub type McapFile = mcap::Writer<BufWriter<File>>;

/// Named metadata records (MCAP `Metadata`): name and string map.
pub type MetadataRecords = Vec<(String, BTreeMap<String, String>)>;

/// Metadata the supervisor hands the writer for the end of the file.
pub type SharedMetadata = Arc<Mutex<MetadataRecords>>;

/// Opens the MCAP file and registers every stream; returns the writer and channel ids.
pub fn open_mcap(
    path: &std::path::Path,
    file: File,
    streams: &[StreamSpec],
    metadata: &[(String, BTreeMap<String, String>)],
) -> Result<(McapFile, Vec<u16>), WriterError> {
    let mcap_err = |source| WriterError::Mcap { path: path.to_path_buf(), source };
    let mut writer = crate::encoding::mcap_write_options()
        .create(BufWriter::with_capacity(1 << 16, file))
        .map_err(mcap_err)?;
    let mut schema_ids = BTreeMap::new();
    let mut channel_ids = Vec::with_capacity(streams.len());
    for s in streams {
        let schema_id =
            crate::encoding::schema_id(&mut writer, &mut schema_ids, s.message_type).map_err(mcap_err)?;
        let meta = BTreeMap::from([
            ("device".to_string(), s.device.clone()),
            (rosbag2::QOS_KEY.to_string(), rosbag2::Qos::for_topic(&s.topic).profiles_yaml()),
        ]);
        channel_ids.push(writer.add_channel(schema_id, &s.topic, MESSAGE_ENCODING, &meta).map_err(mcap_err)?);
    }
    for (name, entries) in metadata {
        writer
            .write_metadata(&mcap::records::Metadata { name: name.clone(), metadata: entries.clone() })
            .map_err(mcap_err)?;
    }
    // Make the header, schemas, channels and metadata durable before any data.
    writer.flush().map_err(mcap_err)?;
    Ok((writer, channel_ids))
}

/// Everything the writer thread owns.
pub struct SessionWriter {
    pub path: PathBuf,
    pub session_id: String,
    /// None once the writer failed (dropped without finishing: nothing more is written).
    pub writer: Option<McapFile>,
    /// A second handle on the file for `sync_data` (shares the lock and the description).
    pub sync_handle: File,
    pub channel_ids: Vec<u16>,
    pub streams: Arc<Vec<StreamSpec>>,
    pub counters: Arc<Vec<StreamCounters>>,
    pub live: Arc<Mutex<Vec<StreamStats>>>,
    pub timing: WriterTiming,
    /// Metadata written at finish (e.g. final clock models), by the supervisor.
    pub final_metadata: SharedMetadata,
    /// Set at the first write error.
    pub failure: WriterFailure,
    /// Live readers handed each message after it is written (they never block).
    pub taps: Vec<Box<dyn Tap>>,
    /// What the taps write into the session (live decisions), on a queue of their own.
    pub tap_outputs: Receiver<Sample>,
}

/// What the writer's loop found on its queues.
// Returned and matched at once, never stored: boxing the sample would cost an allocation each.
#[allow(clippy::large_enum_variant)]
enum Next {
    Sample(Sample),
    /// Nothing for 50 ms.
    Idle,
    /// The devices' queue closed: the session is ending.
    DevicesDone,
}

/// The next sample of the devices' queue or the taps' outputs, whichever comes first.
fn next_sample(devices: &Receiver<Sample>, outputs: &mut Option<Receiver<Sample>>) -> Next {
    let idle = Duration::from_millis(50);
    let Some(taps) = outputs.as_ref() else {
        return match devices.recv_timeout(idle) {
            Ok(s) => Next::Sample(s),
            Err(RecvTimeoutError::Timeout) => Next::Idle,
            Err(RecvTimeoutError::Disconnected) => Next::DevicesDone,
        };
    };
    crossbeam_channel::select! {
        recv(devices) -> s => s.map_or(Next::DevicesDone, Next::Sample),
        recv(taps) -> s => match s {
            Ok(s) => Next::Sample(s),
            Err(_) => {
                *outputs = None;
                Next::Idle
            }
        },
        default(idle) => Next::Idle,
    }
}

struct Tally {
    stats: Vec<StreamStats>,
    sequences: Vec<u32>,
}

impl SessionWriter {
    /// The writer thread's body: runs until every sender is gone and the queue is drained.
    pub fn run(mut self, rx: Receiver<Sample>) -> WriterReport {
        let mut tally = Tally {
            stats: self
                .streams
                .iter()
                .map(|s| StreamStats {
                    topic: s.topic.clone(),
                    device: s.device.clone(),
                    message_type: s.message_type.name().to_string(),
                    ..Default::default()
                })
                .collect(),
            sequences: vec![0; self.streams.len()],
        };
        let mut cdr = CdrWriter::with_capacity(4096);
        let mut error: Option<WriterError> = None;
        // The file length after the last flush that reached the disk: a clean MCAP prefix.
        let mut durable_len = self.sync_handle.metadata().map(|m| m.len()).unwrap_or(0);
        let mut last_flush = Instant::now();
        let mut last_publish = Instant::now();
        // The taps' queue closes when no tap writes (or all have ended): then only `rx` is read.
        let mut outputs = Some(self.tap_outputs.clone());
        loop {
            let sample = match next_sample(&rx, &mut outputs) {
                Next::Sample(s) => Some(s),
                Next::Idle => None,
                Next::DevicesDone => break,
            };
            if let Some(sample) = sample {
                if let Err(e) = self.write(&mut tally, &mut cdr, &sample) {
                    error = Some(e);
                    break;
                }
            }
            if last_flush.elapsed() >= self.timing.flush_interval {
                match self.flush() {
                    Ok(()) => durable_len = self.sync_handle.metadata().map_or(durable_len, |m| m.len()),
                    Err(e) => {
                        error = Some(e);
                        break;
                    }
                }
                last_flush = Instant::now();
            }
            if last_publish.elapsed() >= self.timing.checkpoint_interval {
                self.publish_live(&tally);
                last_publish = Instant::now();
            }
        }
        for tap in &mut self.taps {
            tap.input_done();
        }
        if error.is_none() {
            error = self.write_last_outputs(&mut tally, &mut cdr).err();
        }
        if error.is_none() {
            error = self.finish(&tally).err();
        }
        // A failed finish (no room for the summary) also leaves a clean prefix behind.
        if let Some(e) = &error {
            self.fail(e, durable_len);
            // What is still queued is lost, and counted; later sends find the writer gone
            // and end their device threads.
            for s in rx.try_iter().chain(self.tap_outputs.try_iter()) {
                self.count_drop(&s);
            }
        }
        drop(rx);
        for tap in &mut self.taps {
            tap.end();
        }
        self.publish_live(&tally);
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        WriterReport { streams: self.merged(&tally), bytes, error }
    }

    /// Writes what the taps still send after their input ended, until every output closes or
    /// [`TapOutput::END_WAIT`] has passed (what comes later is lost, and counted).
    fn write_last_outputs(&mut self, tally: &mut Tally, cdr: &mut CdrWriter) -> Result<(), WriterError> {
        let deadline = Instant::now() + TapOutput::END_WAIT;
        loop {
            match self.tap_outputs.recv_deadline(deadline) {
                Ok(sample) => self.write(tally, cdr, &sample)?,
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
                Err(RecvTimeoutError::Timeout) => {
                    tracing::error!(
                        session = %self.session_id,
                        "a live stage was still writing {} s after the devices stopped; the rest is dropped",
                        TapOutput::END_WAIT.as_secs()
                    );
                    return Ok(());
                }
            }
        }
    }

    /// Ends the writer after `error`: publishes it, drops the MCAP writer without writing
    /// anything more, and cuts the file back to `durable_len` (the end of the last flush).
    fn fail(&mut self, error: &WriterError, durable_len: u64) {
        self.failure.set(error);
        tracing::error!(
            session = %self.session_id,
            "{error}; the recording stops here, the file is kept up to its last flush ({durable_len} bytes)"
        );
        if let Some(writer) = self.writer.take() {
            // `into_inner` skips the summary; `into_parts` drops the buffered bytes unwritten.
            let (file, _unwritten) = writer.into_inner().into_parts();
            drop(file);
        }
        if let Err(e) = self.sync_handle.set_len(durable_len).and_then(|()| self.sync_handle.sync_all()) {
            tracing::error!(session = %self.session_id, "cannot cut {} back to {durable_len} bytes: {e}", self.path.display());
        }
    }

    fn count_drop(&self, sample: &Sample) {
        if let Some(c) = self.counters.get(sample.stream) {
            c.drops.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn write(&mut self, tally: &mut Tally, cdr: &mut CdrWriter, sample: &Sample) -> Result<(), WriterError> {
        cdr.reset();
        sample.payload.encode(cdr);
        let Some(&channel_id) = self.channel_ids.get(sample.stream) else {
            return Ok(());
        };
        let seq = &mut tally.sequences[sample.stream];
        *seq = sample.sequence.unwrap_or(seq.wrapping_add(1));
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: sample.log_time_ns,
            publish_time: sample.publish_time_ns,
        };
        self.mcap()?
            .write_to_known_channel(&header, cdr.as_bytes())
            .map_err(|source| WriterError::Mcap { path: self.path.clone(), source })?;
        if !self.taps.is_empty() {
            if let Some(spec) = self.streams.get(sample.stream) {
                let message = TapMessage {
                    stream: sample.stream,
                    spec,
                    log_time_ns: sample.log_time_ns,
                    publish_time_ns: sample.publish_time_ns,
                    sequence: *seq,
                    payload: &sample.payload,
                    cdr: cdr.as_bytes(),
                };
                for tap in &mut self.taps {
                    tap.message(&message);
                }
            }
        }
        let st = &mut tally.stats[sample.stream];
        st.messages += 1;
        st.bytes += cdr.as_bytes().len() as u64;
        st.first_log_ns.get_or_insert(sample.log_time_ns);
        st.last_log_ns = Some(sample.log_time_ns);
        if let Payload::Clock(m) = &sample.payload {
            st.clock = Some(clock_json(m));
        }
        if let Payload::Event(event) = &sample.payload {
            // The same event as a log line on `/rosout`, with the event's times.
            if let Some(rosout) = self.streams.iter().position(|s| s.topic == super::ROSOUT_TOPIC) {
                let line = Sample {
                    stream: rosout,
                    log_time_ns: sample.log_time_ns,
                    publish_time_ns: sample.publish_time_ns,
                    sequence: None,
                    payload: Payload::Log(Log::from_event(event)),
                };
                self.write(tally, cdr, &line)?;
            }
        }
        Ok(())
    }

    /// Ends the current chunk, writes it out and makes it durable.
    fn flush(&mut self) -> Result<(), WriterError> {
        self.mcap()?.flush().map_err(|source| WriterError::Mcap { path: self.path.clone(), source })?;
        self.sync_handle.sync_data().map_err(|source| WriterError::Io { path: self.path.clone(), source })
    }

    fn finish(&mut self, tally: &Tally) -> Result<(), WriterError> {
        let mut metadata = self.final_metadata.lock().map(|m| m.clone()).unwrap_or_default();
        metadata.push((rosbag2::METADATA_RECORD.to_string(), self.bag_metadata(tally)));
        for (name, entries) in metadata {
            self.mcap()?
                .write_metadata(&mcap::records::Metadata { name, metadata: entries })
                .map_err(|source| WriterError::Mcap { path: self.path.clone(), source })?;
        }
        self.mcap()?.finish().map_err(|source| WriterError::Mcap { path: self.path.clone(), source })?;
        self.sync_handle.sync_all().map_err(|source| WriterError::Io { path: self.path.clone(), source })
    }

    /// The `rosbag2` record: what `ros2 bag info` shows, the bag's `metadata.yaml` inside
    /// the file (written last, with the counts, as rosbag2 does at close).
    fn bag_metadata(&self, tally: &Tally) -> BTreeMap<String, String> {
        let first = tally.stats.iter().filter_map(|s| s.first_log_ns).min().unwrap_or(0);
        let last = tally.stats.iter().filter_map(|s| s.last_log_ns).max().unwrap_or(first);
        let file_name = self.path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
        let bag = rosbag2::BagMetadata {
            file_name: &file_name,
            starting_time_ns: first,
            duration_ns: last.saturating_sub(first),
            topics: bag_topics(&self.streams, &tally.stats),
            custom_data: BTreeMap::from([("graspdb.session".to_string(), self.session_id.clone())]),
        };
        bag.record()
    }

    fn mcap(&mut self) -> Result<&mut McapFile, WriterError> {
        self.writer.as_mut().ok_or_else(|| WriterError::Mcap {
            path: self.path.clone(),
            source: mcap::McapError::AttemptedWriteAfterFailure,
        })
    }

    fn merged(&self, tally: &Tally) -> Vec<StreamStats> {
        let mut out = tally.stats.clone();
        for (s, c) in out.iter_mut().zip(self.counters.iter()) {
            s.drops = c.drops.load(Ordering::Relaxed);
            s.decode_errors = c.decode_errors.load(Ordering::Relaxed);
            s.gaps = c.gaps.load(Ordering::Relaxed);
        }
        out
    }

    fn publish_live(&self, tally: &Tally) {
        if let Ok(mut live) = self.live.lock() {
            *live = self.merged(tally);
        }
    }
}

/// One rosbag2 topic per channel: a topic shared by several streams (every tracker's `/tf`)
/// is one channel, listed once with their sum.
pub fn bag_topics<'a>(streams: &'a [StreamSpec], stats: &[StreamStats]) -> Vec<rosbag2::BagTopic<'a>> {
    let mut topics: Vec<rosbag2::BagTopic<'a>> = Vec::with_capacity(streams.len());
    for (spec, st) in streams.iter().zip(stats) {
        match topics.iter_mut().find(|t| t.name == spec.topic) {
            Some(t) => t.message_count += st.messages,
            None => topics.push(rosbag2::BagTopic {
                name: &spec.topic,
                type_name: spec.message_type.name(),
                message_count: st.messages,
            }),
        }
    }
    topics
}

/// The checkpointer thread of one session: every interval it writes the writer's published
/// counts, the file's size and the time into the session's catalog row, so a crash leaves a
/// row that says how far the recording got. Its catalog waits never reach the writer.
pub struct Checkpointer {
    stop: Option<Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Checkpointer {
    /// Starts the thread. `live` is the writer's published counts of `session_id`.
    pub fn spawn(
        mut catalog: Catalog,
        session_id: String,
        path: PathBuf,
        live: Arc<Mutex<Vec<StreamStats>>>,
        clock: SessionClock,
        interval: Duration,
    ) -> std::io::Result<Self> {
        let (stop, stopped) = crossbeam_channel::bounded::<()>(0);
        let thread = std::thread::Builder::new().name("checkpoint".into()).spawn(move || {
            while let Err(RecvTimeoutError::Timeout) = stopped.recv_timeout(interval) {
                let streams = live.lock().map(|l| l.clone()).unwrap_or_default();
                if streams.is_empty() {
                    continue;
                }
                let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                let now = clock.now_ns();
                // A failed checkpoint loses no data (the MCAP has it); the final row is written at stop.
                if let Err(e) = catalog.checkpoint_session(&session_id, now, bytes, &streams) {
                    tracing::warn!(session = %session_id, "catalog checkpoint failed: {e}");
                }
            }
        })?;
        Ok(Self { stop: Some(stop), thread: Some(thread) })
    }

    /// Stops the thread and waits for a checkpoint in progress, so none lands after the
    /// session's final row.
    pub fn finish(mut self) {
        self.end();
    }

    fn end(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Checkpointer {
    fn drop(&mut self) {
        self.end();
    }
}

/// The stored form of a stream's clock model (catalog `session_streams.clock`).
pub fn clock_json(m: &crate::encoding::ClockModel) -> serde_json::Value {
    serde_json::json!({
        "source": m.source,
        "device_ref_ns": m.device_ref_ns,
        "host_ref_ns": m.host_ref_ns,
        "rate": m.rate,
        "drift_ppm": (m.rate - 1.0) * 1e6,
        "residual_rms_ns": m.residual_rms_ns,
        "latency_floor_ns": m.latency_floor_ns,
        "samples": m.samples,
        "outliers": m.outliers,
        "uncertainty_ns": m.uncertainty_ns,
        "min_latency_ns": m.min_latency_ns,
        "latency_model": m.latency_model,
        "stamps": m.stamps,
        "bounded": m.bounded,
        "bounded_share": if m.stamps == 0 { 0.0 } else { m.bounded as f64 / m.stamps as f64 },
    })
}
