//! Starting a session: the devices are opened first (one that fails leaves no session behind),
//! then the stream table, the file's header, the catalog rows, and the threads — writer,
//! checkpointer, one per device, and whatever the session's taps run.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::device::{self, DeviceContext, OpenDevice};
use super::session::{ActiveSession, RunningDevice};
use super::streams::{Payload, Sample, SampleSender, StreamCounters, StreamId, StreamSpec};
use super::tap::{PlannedDevice, Tap, TapOutput, TapPlan, TapSession};
use super::writer::{self, MetadataRecords, SessionWriter, WriterTiming};
use super::{
    camera, force, glove, liberty, limits, lsl_inlet, scene, static_tf, tobii, CaptureError, SessionRequest,
    SessionSetup, EVENTS_TOPIC, ROSOUT_TOPIC,
};
use crate::catalog::{Catalog, CatalogError, NewSession};
use crate::clock::SessionClock;
use crate::config::{Config, DeviceConfig, DeviceKind};
use crate::encoding::{rosbag2, MessageType};
use crate::paths::DataDir;

/// Opens the devices and starts recording `request` (with the taps it carries).
pub fn start(
    data_dir: &DataDir,
    config: &Config,
    request: &SessionRequest,
) -> Result<ActiveSession, CaptureError> {
    crate::labels::check(&request.labels)?;
    if config.devices.is_empty() {
        return Err(CaptureError::NoDevices);
    }
    let mut catalog = Catalog::open(&data_dir.catalog())?;
    let setup = session_setup(&catalog, config, request)?;
    let opened = config.devices.iter().map(|d| open_device(d, &setup)).collect::<Result<Vec<_>, _>>()?;

    let clock = SessionClock::start();
    let started_ns = clock.anchor_utc_ns();
    let id = uuid::Uuid::now_v7().to_string();
    let rel_path = DataDir::session_rel_path(&id, started_ns);
    let mcap_path = data_dir.root().join(&rel_path);
    let tf_static = static_tf::static_transforms(
        &setup.calibrations,
        &config.devices,
        &setup.tracker_frame(),
        started_ns,
    );
    let plan = StreamPlan::new(&opened, request, tf_static.is_some())?;
    let metadata = file_metadata(&id, request, started_ns, &opened, &setup);

    let ((mcap, channel_ids), sync_handle) = create_file(&mcap_path, &plan.specs, &metadata, data_dir)?;
    if let Err(e) = session_rows(&mut catalog, &id, request, started_ns, &rel_path, &opened, &setup) {
        drop(mcap);
        remove_unstarted(&mcap_path);
        if let Err(de) = catalog.delete_session(&id) {
            if !matches!(de, CatalogError::NotFound { .. }) {
                tracing::error!(session = %id, "a refused start left its catalog row: {de}");
            }
        }
        return Err(e.into());
    }

    let specs = Arc::new(plan.specs.clone());
    let counters: Arc<Vec<StreamCounters>> =
        Arc::new(specs.iter().map(|_| StreamCounters::default()).collect());
    let (tx, rx) = crossbeam_channel::bounded(config.recorder.queue_capacity);
    let (tap_tx, tap_rx) = crossbeam_channel::bounded(config.recorder.queue_capacity);
    let session = TapSession { id: &id, started_ns, clock, streams: &plan.specs, devices: &plan.devices };
    let taps = open_taps(request, &session, &plan.tap_streams, tap_tx, &counters, &specs);
    let live = Arc::new(Mutex::new(Vec::new()));
    let final_metadata = Arc::new(Mutex::new(Vec::new()));
    let failure = writer::WriterFailure::default();
    let session_writer = SessionWriter {
        path: mcap_path.clone(),
        session_id: id.clone(),
        writer: Some(mcap),
        sync_handle,
        channel_ids,
        streams: specs.clone(),
        counters: counters.clone(),
        live: live.clone(),
        timing: WriterTiming {
            flush_interval: Duration::from_millis(config.recorder.flush_interval_ms),
            checkpoint_interval: Duration::from_millis(config.recorder.checkpoint_interval_ms),
        },
        final_metadata: final_metadata.clone(),
        failure: failure.clone(),
        taps,
        tap_outputs: tap_rx,
    };
    let checkpointer = writer::Checkpointer::spawn(
        Catalog::open(&data_dir.catalog())?,
        id.clone(),
        mcap_path.clone(),
        live.clone(),
        clock,
        Duration::from_millis(config.recorder.checkpoint_interval_ms),
    )
    .map_err(|source| CaptureError::Thread { name: "checkpoint".into(), source })?;
    let writer = spawn("writer", move || session_writer.run(rx))?;
    if let (Some(stream), Some(msg)) = (plan.tf_static, tf_static) {
        let payload = Payload::Tf(msg);
        let sample =
            Sample { stream, log_time_ns: started_ns, publish_time_ns: started_ns, sequence: None, payload };
        // The queue is empty at this point; a full queue here would be a programming error.
        if tx.try_send(sample).is_err() {
            tracing::error!(session = %id, "could not queue /tf_static");
        }
    }

    let stop = Arc::new(AtomicBool::new(false));
    let mut devices = Vec::new();
    for (dev, ids) in opened.into_iter().zip(plan.device_streams) {
        let tx = SampleSender::new(tx.clone(), counters.clone(), specs.clone());
        let ctx =
            DeviceContext { name: dev.name.clone(), streams: ids, events: 0, clock, tx, stop: stop.clone() };
        let OpenDevice { name, body, emulator, faults, .. } = dev;
        let thread = spawn(&format!("dev-{name}"), move || body.run(ctx))?;
        devices.push(RunningDevice { name, thread, emulator, faults });
    }
    tracing::info!(session = %id, file = %mcap_path.display(), "recording");
    Ok(ActiveSession {
        id,
        mcap_path,
        started_ns,
        data_dir: data_dir.clone(),
        clock,
        stop,
        devices,
        writer: Some(writer),
        writer_tx: Some(tx),
        checkpointer: Some(checkpointer),
        live,
        final_metadata,
        failure,
    })
}

/// A tap from each of the request's sources that wants this session, each with its way into
/// the file (the streams its source declared); the taps' queue closes when the last ends.
fn open_taps(
    request: &SessionRequest,
    session: &TapSession<'_>,
    tap_streams: &[Vec<StreamId>],
    tap_tx: crossbeam_channel::Sender<Sample>,
    counters: &Arc<Vec<StreamCounters>>,
    specs: &Arc<Vec<StreamSpec>>,
) -> Vec<Box<dyn Tap>> {
    let output = |k: usize| {
        let sender = SampleSender::new(tap_tx.clone(), counters.clone(), specs.clone());
        TapOutput::new(tap_streams.get(k).cloned().unwrap_or_default(), sender, counters.clone())
    };
    request.taps.iter().enumerate().filter_map(|(k, s)| s.open(session, output(k))).collect()
}

/// What the devices are opened with: the scene, the calibrations in force, the trackers.
fn session_setup(
    catalog: &Catalog,
    config: &Config,
    request: &SessionRequest,
) -> Result<SessionSetup, CaptureError> {
    let known_subject = match catalog.subject_by_code(&request.subject) {
        Ok(s) => Some(s.id),
        Err(CatalogError::NotFound { .. }) => None,
        Err(e) => return Err(e.into()),
    };
    Ok(SessionSetup {
        motion: scene::scene_motion(config, request)?,
        scene_start: std::time::Instant::now(),
        calibrations: catalog.calibrations_in_force(known_subject)?,
        rigs: camera::RigLinks::default(),
        trackers: liberty::tracker_names(config),
    })
}

/// The session's stream table: `/events`, `/rosout`, every device's streams (a topic devices
/// share is one channel), `/tf_static` when calibrations give one, and what the taps write.
struct StreamPlan {
    specs: Vec<StreamSpec>,
    devices: Vec<PlannedDevice>,
    /// Per device, its declared streams' ids.
    device_streams: Vec<Vec<StreamId>>,
    /// Per tap source of the request, the ids of the streams it declared.
    tap_streams: Vec<Vec<StreamId>>,
    tf_static: Option<StreamId>,
}

impl StreamPlan {
    fn new(
        opened: &[OpenDevice],
        request: &SessionRequest,
        with_tf_static: bool,
    ) -> Result<Self, CaptureError> {
        let mut specs = vec![
            StreamSpec {
                topic: EVENTS_TOPIC.to_string(),
                device: String::new(),
                message_type: MessageType::Event,
            },
            StreamSpec {
                topic: ROSOUT_TOPIC.to_string(),
                device: String::new(),
                message_type: MessageType::Log,
            },
        ];
        let mut device_streams = Vec::new();
        for dev in opened {
            let mut ids = Vec::new();
            for decl in &dev.streams {
                ids.push(add_stream(&mut specs, decl.topic(&dev.name), &dev.name, decl.message_type)?);
            }
            device_streams.push(ids);
        }
        let tf_static = with_tf_static.then(|| {
            specs.push(StreamSpec {
                topic: rosbag2::TF_STATIC_TOPIC.to_string(),
                device: String::new(),
                message_type: MessageType::TfMessage,
            });
            specs.len() - 1
        });
        let devices: Vec<PlannedDevice> =
            opened.iter().map(|d| PlannedDevice { name: d.name.clone(), kind: d.kind }).collect();
        let mut tap_streams = Vec::new();
        for source in &request.taps {
            let declared = source.outputs(&TapPlan { devices: &devices, streams: &specs });
            let mut ids = Vec::new();
            for s in declared {
                // A tap's stream is its own: sharing a device's topic would mix two writers.
                if specs.iter().any(|t| t.topic == s.topic) {
                    return Err(CaptureError::Device {
                        device: s.device,
                        message: format!("a live stage declared {}, which the session already has", s.topic),
                    });
                }
                specs.push(s);
                ids.push(specs.len() - 1);
            }
            tap_streams.push(ids);
        }
        Ok(Self { specs, devices, device_streams, tap_streams, tf_static })
    }
}

/// Adds a device's stream, or finds the shared channel of its topic (of the same type).
fn add_stream(
    specs: &mut Vec<StreamSpec>,
    topic: String,
    device: &str,
    message_type: MessageType,
) -> Result<StreamId, CaptureError> {
    if let Some(i) = specs.iter().position(|s| s.topic == topic) {
        if specs[i].message_type != message_type {
            return Err(CaptureError::Device {
                device: device.to_string(),
                message: format!("{topic} is already a {} channel", specs[i].message_type.name()),
            });
        }
        return Ok(i);
    }
    specs.push(StreamSpec { topic, device: device.to_string(), message_type });
    Ok(specs.len() - 1)
}

/// The file's metadata records: the session, each device, each calibration in force.
fn file_metadata(
    id: &str,
    request: &SessionRequest,
    started_ns: u64,
    opened: &[OpenDevice],
    setup: &SessionSetup,
) -> MetadataRecords {
    let mut metadata = vec![("session".to_string(), session_metadata(id, request, started_ns))];
    for dev in opened {
        metadata.push((format!("device.{}", dev.name), device::device_metadata(dev)));
    }
    for c in &setup.calibrations {
        metadata.push((format!("calibration.{}.{}", c.kind, c.device), static_tf::calibration_metadata(c)));
    }
    metadata
}

/// Creates and locks the session file and writes its header (streams and metadata), keeping
/// the catalog's reserve. A start refused here (no room) leaves no file behind.
fn create_file(
    mcap_path: &Path,
    specs: &[StreamSpec],
    metadata: &MetadataRecords,
    data_dir: &DataDir,
) -> Result<((writer::McapFile, Vec<u16>), File), CaptureError> {
    if let Some(parent) = mcap_path.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|source| CaptureError::Create { path: parent.to_path_buf(), source })?;
    }
    limits::ignore_file_size_signal();
    limits::keep_catalog_reserve(data_dir.root());
    let file = create_locked(mcap_path)?;
    let sync_handle =
        file.try_clone().map_err(|source| CaptureError::Create { path: mcap_path.to_path_buf(), source })?;
    // The file's header first, then the rows: a start refused for want of space (or any
    // other reason) leaves neither an empty file nor a row behind.
    match writer::open_mcap(mcap_path, file, specs, metadata) {
        Ok(w) => Ok((w, sync_handle)),
        Err(e) => {
            remove_unstarted(mcap_path);
            Err(e.into())
        }
    }
}

/// The session's catalog rows: the session, its devices, the calibrations it records with.
fn session_rows(
    catalog: &mut Catalog,
    id: &str,
    request: &SessionRequest,
    started_ns: u64,
    rel_path: &Path,
    opened: &[OpenDevice],
    setup: &SessionSetup,
) -> Result<(), CatalogError> {
    let scenario = catalog.ensure_scenario(&request.scenario)?;
    let subject = catalog.ensure_subject(&request.subject)?;
    catalog.create_session(&NewSession {
        id,
        scenario_id: scenario.id,
        subject_id: subject.id,
        labels: &request.labels,
        started_ns,
        mcap_path: &rel_path.to_string_lossy(),
    })?;
    for dev in opened {
        let device_id = catalog.upsert_device(&dev.name, dev.kind, &dev.model, &dev.serial, &dev.info)?;
        catalog.add_session_device(id, device_id, &dev.info)?;
    }
    catalog.link_session_calibrations(id, &setup.calibrations.iter().map(|c| c.id).collect::<Vec<_>>())
}

/// Opens one configured device (starting its emulator where configured).
pub(super) fn open_device(d: &DeviceConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    match &d.kind {
        DeviceKind::Liberty(cfg) => liberty::open(&d.name, cfg, setup),
        DeviceKind::Glove5dt(cfg) => glove::open(&d.name, cfg, setup),
        DeviceKind::Forceboard(cfg) => force::open(&d.name, cfg, setup),
        DeviceKind::Tobii(cfg) => tobii::open(&d.name, cfg, setup),
        DeviceKind::Camera(cfg) => camera::open(&d.name, cfg, setup),
        DeviceKind::Lsl(cfg) => lsl_inlet::open(&d.name, cfg, setup),
    }
}

fn spawn<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<JoinHandle<T>, CaptureError> {
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(f)
        .map_err(|source| CaptureError::Thread { name: name.to_string(), source })
}

/// Creates the session file and takes an exclusive lock on it for the recorder's lifetime,
/// so recovery can tell a live session from an abandoned one.
fn create_locked(path: &Path) -> Result<File, CaptureError> {
    let err = |source| CaptureError::Create { path: path.to_path_buf(), source };
    let file = OpenOptions::new().read(true).write(true).create_new(true).open(path).map_err(err)?;
    file.try_lock().map_err(|e| err(std::io::Error::other(e.to_string())))?;
    Ok(file)
}

/// Removes the file of a start that was refused before anything was recorded.
fn remove_unstarted(path: &Path) {
    if let Err(e) = std::fs::remove_file(path) {
        tracing::error!("a refused start left {}: {e}", path.display());
    }
}

fn session_metadata(id: &str, req: &SessionRequest, started_ns: u64) -> BTreeMap<String, String> {
    let mut m = BTreeMap::from([
        ("session_id".to_string(), id.to_string()),
        ("scenario".to_string(), req.scenario.clone()),
        ("subject".to_string(), req.subject.clone()),
        ("started_ns".to_string(), started_ns.to_string()),
        ("graspdb_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("labels".to_string(), serde_json::to_string(&req.labels).unwrap_or_default()),
    ]);
    for (k, v) in &req.labels {
        m.insert(format!("label.{k}"), v.clone());
    }
    m
}
