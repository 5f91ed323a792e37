//! The session recorder: device threads -> bounded channel -> one writer thread.
//!
//! [`start`] opens every configured device (starting emulators where configured), creates
//! the catalog rows and the MCAP file, then runs one named thread per device and one
//! writer thread. [`ActiveSession::stop`] stops the devices, lets the writer drain and
//! finish the file, and closes the catalog row with counts, size and SHA-256.

pub mod camera;
pub mod cpu;
pub mod device;
pub mod force;
pub mod gaps;
pub mod glove;
pub mod liberty;
pub mod limits;
pub mod lsl;
pub mod serial;
pub mod streams;
pub mod supervisor;
pub mod tap;
pub mod tobii;
pub mod writer;

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use firmware_host::motion::{Approach, MotionConfig, SubjectParams, WandConfig};
use serde::Serialize;

use crate::archive;
use crate::calibration;
use crate::catalog::{
    Calibration, Catalog, CatalogError, NewSession, SessionEvent, SessionState, StreamStats,
};
use crate::clock::SessionClock;
use crate::config;
use crate::config::{Config, DeviceConfig, DeviceKind};
use crate::encoding::{rosbag2, Header, MessageType, TfMessage, TransformStamped};
use crate::paths::DataDir;
use device::{DeviceContext, DeviceReport, OpenDevice};
use streams::{SampleSender, StreamCounters, StreamSpec};
use writer::{SessionWriter, SharedMetadata, WriterReport, WriterTiming};

/// The session-wide event channel (gaps, annotations, faults).
pub const EVENTS_TOPIC: &str = "/events";

/// Every `/events` event again as an `rcl_interfaces/msg/Log` line, for log viewers
/// (Foxglove's Log panel, `ros2 topic echo /rosout`); the writer derives them.
pub const ROSOUT_TOPIC: &str = "/rosout";

/// Errors of the capture boundary.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("device {device}: {message}")]
    Device { device: String, message: String },
    #[error("no devices configured")]
    NoDevices,
    #[error(transparent)]
    Labels(#[from] crate::labels::LabelError),
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Writer(#[from] writer::WriterError),
    #[error("cannot create {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot start thread {name}: {source}")]
    Thread { name: String, source: std::io::Error },
    #[error("the {0} thread panicked")]
    Panicked(String),
}

/// What a user asks to record.
#[derive(Debug, Clone, Default)]
pub struct SessionRequest {
    pub scenario: String,
    pub subject: String,
    pub labels: BTreeMap<String, String>,
}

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

struct RunningDevice {
    name: String,
    thread: JoinHandle<DeviceReport>,
    /// Dropped after the device thread has stopped the stream.
    emulator: Option<Box<dyn Send>>,
    faults: Option<firmware_host::emu::FaultHandle>,
}

/// A session being recorded.
pub struct ActiveSession {
    pub id: String,
    pub mcap_path: PathBuf,
    pub started_ns: u64,
    data_dir: DataDir,
    clock: SessionClock,
    stop: Arc<AtomicBool>,
    devices: Vec<RunningDevice>,
    writer: Option<JoinHandle<WriterReport>>,
    /// The supervisor's own handle on the writer queue: the writer finishes only after
    /// this is dropped, so final metadata written at stop cannot race the finish.
    writer_tx: Option<crossbeam_channel::Sender<streams::Sample>>,
    /// Writes the live counts into the catalog; finished before the final row.
    checkpointer: Option<writer::Checkpointer>,
    live: Arc<Mutex<Vec<StreamStats>>>,
    final_metadata: SharedMetadata,
    /// The writer's error, as soon as it failed.
    failure: writer::WriterFailure,
}

/// Opens the devices and starts recording.
pub fn start(
    data_dir: &DataDir,
    config: &Config,
    request: &SessionRequest,
) -> Result<ActiveSession, CaptureError> {
    start_with_taps(data_dir, config, request, &[])
}

/// [`start`], with a live tap opened from each source (see [`tap`]).
pub fn start_with_taps(
    data_dir: &DataDir,
    config: &Config,
    request: &SessionRequest,
    tap_sources: &[Arc<dyn tap::TapSource>],
) -> Result<ActiveSession, CaptureError> {
    crate::labels::check(&request.labels)?;
    if config.devices.is_empty() {
        return Err(CaptureError::NoDevices);
    }
    // Devices first: a device that fails to open leaves no session behind.
    let mut catalog = Catalog::open(&data_dir.catalog())?;
    let known_subject = match catalog.subject_by_code(&request.subject) {
        Ok(s) => Some(s.id),
        Err(CatalogError::NotFound { .. }) => None,
        Err(e) => return Err(e.into()),
    };
    let setup = SessionSetup {
        motion: scene_motion(config, request)?,
        scene_start: std::time::Instant::now(),
        calibrations: catalog.calibrations_in_force(known_subject)?,
        trajectory_model: liberty::attached_trajectory_model(&catalog, &request.scenario),
        rigs: camera::RigLinks::default(),
        trackers: liberty::tracker_names(config),
    };
    let mut opened = Vec::new();
    for d in &config.devices {
        opened.push(open_device(d, &setup)?);
    }

    let scenario = catalog.ensure_scenario(&request.scenario)?;
    let subject = catalog.ensure_subject(&request.subject)?;
    let clock = SessionClock::start();
    let started_ns = clock.anchor_utc_ns();
    let id = uuid::Uuid::now_v7().to_string();
    let rel_path = DataDir::session_rel_path(&id, started_ns);
    let mcap_path = data_dir.root().join(&rel_path);

    let mut specs = vec![StreamSpec {
        topic: EVENTS_TOPIC.to_string(),
        device: String::new(),
        message_type: MessageType::Event,
    }];
    specs.push(StreamSpec {
        topic: ROSOUT_TOPIC.to_string(),
        device: String::new(),
        message_type: MessageType::Log,
    });
    let mut stream_ids = Vec::new();
    let mut metadata = vec![("session".to_string(), session_metadata(&id, request, started_ns))];
    for dev in &opened {
        let mut ids = Vec::new();
        for decl in &dev.streams {
            let topic = decl.topic(&dev.name);
            // A topic devices share (every tracker's `/tf`) is one channel.
            if let Some(i) = specs.iter().position(|s| s.topic == topic) {
                if specs[i].message_type != decl.message_type {
                    return Err(CaptureError::Device {
                        device: dev.name.clone(),
                        message: format!("{topic} is already a {} channel", specs[i].message_type.name()),
                    });
                }
                ids.push(i);
                continue;
            }
            specs.push(StreamSpec { topic, device: dev.name.clone(), message_type: decl.message_type });
            ids.push(specs.len() - 1);
        }
        stream_ids.push(ids);
        metadata.push((format!("device.{}", dev.name), device::device_metadata(dev)));
    }
    for c in &setup.calibrations {
        metadata.push((format!("calibration.{}.{}", c.kind, c.device), calibration_metadata(c)));
    }
    let tf_static =
        static_transforms(&setup.calibrations, &config.devices, &setup.tracker_frame(), started_ns);
    let tf_static_stream = tf_static.as_ref().map(|_| {
        specs.push(StreamSpec {
            topic: rosbag2::TF_STATIC_TOPIC.to_string(),
            device: String::new(),
            message_type: MessageType::TfMessage,
        });
        specs.len() - 1
    });

    if let Some(parent) = mcap_path.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|source| CaptureError::Create { path: parent.to_path_buf(), source })?;
    }
    limits::ignore_file_size_signal();
    limits::keep_catalog_reserve(data_dir.root());
    let file = create_locked(&mcap_path)?;
    let sync_handle =
        file.try_clone().map_err(|source| CaptureError::Create { path: mcap_path.clone(), source })?;
    // The file's header first, then the rows: a start refused for want of space (or any
    // other reason) leaves neither an empty file nor a row behind.
    let (writer, channel_ids) = match writer::open_mcap(&mcap_path, file, &specs, &metadata) {
        Ok(w) => w,
        Err(e) => {
            remove_unstarted(&mcap_path);
            return Err(e.into());
        }
    };
    let rows = (|| -> Result<(), CatalogError> {
        catalog.create_session(&NewSession {
            id: &id,
            scenario_id: scenario.id,
            subject_id: subject.id,
            labels: &request.labels,
            started_ns,
            mcap_path: &rel_path.to_string_lossy(),
        })?;
        for dev in &opened {
            let device_id = catalog.upsert_device(&dev.name, dev.kind, &dev.model, &dev.serial, &dev.info)?;
            catalog.add_session_device(&id, device_id, &dev.info)?;
        }
        catalog.link_session_calibrations(&id, &setup.calibrations.iter().map(|c| c.id).collect::<Vec<_>>())
    })();
    if let Err(e) = rows {
        drop(writer);
        remove_unstarted(&mcap_path);
        if let Err(de) = catalog.delete_session(&id) {
            if !matches!(de, CatalogError::NotFound { .. }) {
                tracing::error!(session = %id, "a refused start left its catalog row: {de}");
            }
        }
        return Err(e.into());
    }
    let taps: Vec<Box<dyn tap::Tap>> = {
        let session = tap::TapSession { id: &id, started_ns, clock, streams: &specs };
        tap_sources.iter().filter_map(|s| s.open(&session)).collect()
    };
    let specs = Arc::new(specs);
    let counters: Arc<Vec<StreamCounters>> =
        Arc::new(specs.iter().map(|_| StreamCounters::default()).collect());
    let live = Arc::new(Mutex::new(Vec::new()));
    let final_metadata = Arc::new(Mutex::new(Vec::new()));
    let (tx, rx) = crossbeam_channel::bounded(config.recorder.queue_capacity);
    let failure = writer::WriterFailure::default();
    let session_writer = SessionWriter {
        path: mcap_path.clone(),
        session_id: id.clone(),
        writer: Some(writer),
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
    if let (Some(stream), Some(msg)) = (tf_static_stream, tf_static) {
        let sample = streams::Sample {
            stream,
            log_time_ns: started_ns,
            publish_time_ns: started_ns,
            sequence: None,
            payload: streams::Payload::Tf(msg),
        };
        // The queue is empty at this point; a full queue here would be a programming error.
        if tx.try_send(sample).is_err() {
            tracing::error!(session = %id, "could not queue /tf_static");
        }
    }

    let stop = Arc::new(AtomicBool::new(false));
    let mut devices = Vec::new();
    for (dev, ids) in opened.into_iter().zip(stream_ids) {
        let ctx = DeviceContext {
            name: dev.name.clone(),
            streams: ids,
            events: 0,
            clock,
            tx: SampleSender::new(tx.clone(), counters.clone(), specs.clone()),
            stop: stop.clone(),
        };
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

/// What every device of a session may need when it is opened.
pub struct SessionSetup {
    /// The motion every emulated device observes.
    pub motion: MotionConfig,
    /// When the emulated scene's motion starts (emulators sample it from here).
    pub scene_start: std::time::Instant,
    /// Calibrations in force for this session (rig-wide and the subject's own).
    pub calibrations: Vec<Calibration>,
    /// The scenario's attached reach-to-grasp model: the tracker then publishes the live posterior.
    pub trajectory_model: Option<crate::recognition::trajectory::Model>,
    /// The two cameras of a synchronised rig meet here when they are opened.
    pub rigs: camera::RigLinks,
    /// The session's Liberty devices in config order: they name their tf2 frames apart
    /// when there are several (see [`liberty::TrackerFrames`]).
    pub trackers: Vec<String>,
}

impl SessionSetup {
    /// No calibrations, the default scene, now.
    pub fn empty() -> Self {
        Self {
            motion: MotionConfig::default(),
            scene_start: std::time::Instant::now(),
            calibrations: Vec::new(),
            trajectory_model: None,
            rigs: camera::RigLinks::default(),
            trackers: Vec::new(),
        }
    }

    /// The tf2 frame the tracker->camera calibrations are in: the first tracker's.
    pub fn tracker_frame(&self) -> String {
        let first = self.trackers.first().map_or(liberty::TRACKER_FRAME, String::as_str);
        liberty::TrackerFrames::of(first, &self.trackers).parent
    }

    /// The calibration in force of a kind for a device, if any.
    pub fn calibration(&self, kind: &str, device: &str) -> Option<&Calibration> {
        self.calibrations.iter().find(|c| c.kind == kind && c.device == device)
    }
}

/// What `devices probe` found for one configured device.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeResult {
    pub device: String,
    pub kind: String,
    pub ok: bool,
    pub model: String,
    pub serial: String,
    pub info: serde_json::Value,
    pub error: Option<String>,
}

/// Opens every configured device as a session would (emulators included), reports what
/// each said about itself, and closes them again. Nothing is recorded.
pub fn probe(config: &Config) -> Vec<ProbeResult> {
    let request = SessionRequest { scenario: "probe".into(), subject: "probe".into(), ..Default::default() };
    let setup = match scene_motion(config, &request) {
        Ok(motion) => SessionSetup {
            motion,
            scene_start: std::time::Instant::now(),
            calibrations: Vec::new(),
            trackers: liberty::tracker_names(config),
            ..SessionSetup::empty()
        },
        Err(_) => SessionSetup::empty(),
    };
    config
        .devices
        .iter()
        .map(|d| match open_device(d, &setup) {
            Ok(dev) => ProbeResult {
                device: d.name.clone(),
                kind: dev.kind.to_string(),
                ok: true,
                model: dev.model.clone(),
                serial: dev.serial.clone(),
                info: dev.info.clone(),
                error: None,
            },
            Err(e) => ProbeResult {
                device: d.name.clone(),
                kind: d.kind.name().to_string(),
                ok: false,
                model: String::new(),
                serial: String::new(),
                info: serde_json::Value::Null,
                error: Some(e.to_string()),
            },
        })
        .collect()
}

/// The catalog kind of a tracker -> stereo camera extrinsic calibration.
pub const TRACKER_CAMERA: &str = "tracker_camera";

/// `/tf_static` for the session, a tf2 tree rooted at the tracker frame: for each
/// tracker->camera calibration in force (the newest of each rig), `tracker -> <left camera>`
/// (the inverse of its `camera_from_tracker`: the camera's pose in the tracker frame) and
/// `<left camera> -> <right camera>` from the rig's stereo extrinsics. Camera frames are the
/// camera devices' names (the `frame_id` of their images); a calibrated rig with no camera
/// of that rig in the config keeps the rig's name as its (left camera's) frame.
fn static_transforms(
    calibrations: &[Calibration],
    devices: &[DeviceConfig],
    tracker_frame: &str,
    stamp_ns: u64,
) -> Option<TfMessage> {
    let mut newest: BTreeMap<&str, &Calibration> = BTreeMap::new();
    for c in calibrations.iter().filter(|c| c.kind == TRACKER_CAMERA) {
        let entry = newest.entry(c.device.as_str()).or_insert(c);
        if c.id > entry.id {
            *entry = c;
        }
    }
    let camera_of = |rig: &str, side: config::CameraSide| {
        devices.iter().find_map(|d| match &d.kind {
            DeviceKind::Camera(cfg) if cfg.rig.as_deref() == Some(rig) && cfg.side == side => {
                Some(d.name.clone())
            }
            _ => None,
        })
    };
    let transform = |parent: &str, child: String, x: &calibration::rigid::RigidTransform| {
        let [w, i, j, k] = x.quaternion_wxyz();
        TransformStamped {
            header: Header::new(stamp_ns, parent),
            child_frame_id: child,
            translation_m: [x.translation.x, x.translation.y, x.translation.z],
            rotation_xyzw: [i, j, k, w],
        }
    };
    let mut transforms = Vec::new();
    for (rig, c) in newest {
        let Some(camera_from_tracker) = calibration_camera_from_tracker(c) else {
            tracing::error!(
                calibration = c.id,
                "tracker_camera calibration without a usable camera_from_tracker; not in /tf_static"
            );
            continue;
        };
        let left = camera_of(rig, config::CameraSide::Left).unwrap_or_else(|| rig.to_string());
        transforms.push(transform(tracker_frame, left.clone(), &camera_from_tracker.inverse()));
        let Some(right) = camera_of(rig, config::CameraSide::Right) else { continue };
        let stereo = c.params.get("stereo").cloned().map(serde_json::from_value::<calibration::StereoRig>);
        match stereo {
            Some(Ok(s)) => transforms.push(transform(&left, right, &s.right_from_left.inverse())),
            _ => tracing::error!(
                calibration = c.id,
                "no usable stereo extrinsics: {right} is not in /tf_static"
            ),
        }
    }
    (!transforms.is_empty()).then_some(TfMessage { transforms })
}

/// A tracker->camera calibration's `camera_from_tracker` (from its quaternion and translation).
fn calibration_camera_from_tracker(c: &Calibration) -> Option<calibration::rigid::RigidTransform> {
    let x = c.params.get("camera_from_tracker")?;
    let t: [f64; 3] = serde_json::from_value(x.get("translation")?.clone()).ok()?;
    let q: [f64; 4] = serde_json::from_value(x.get("quaternion_wxyz")?.clone()).ok()?;
    if !t.iter().chain(&q).all(|v| v.is_finite()) {
        return None;
    }
    let q = nalgebra::UnitQuaternion::try_new(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]), 1e-9)?;
    Some(calibration::rigid::RigidTransform::new(
        *q.to_rotation_matrix().matrix(),
        nalgebra::Vector3::new(t[0], t[1], t[2]),
    ))
}

/// A calibration as an MCAP metadata record: full parameters and figures as JSON text.
fn calibration_metadata(c: &Calibration) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("id".to_string(), c.id.to_string()),
        ("kind".to_string(), c.kind.clone()),
        ("device".to_string(), c.device.clone()),
        ("subject".to_string(), c.subject.clone().unwrap_or_default()),
        ("version".to_string(), c.version.to_string()),
        ("params".to_string(), c.params.to_string()),
        ("quality".to_string(), c.quality.to_string()),
    ])
}

/// The motion every emulated device of this session observes.
fn scene_motion(config: &Config, request: &SessionRequest) -> Result<MotionConfig, CaptureError> {
    // Without a `grasp` label the reaches alternate, top first: one session shows both.
    let chosen = crate::labels::grasp(&request.labels)
        .map_err(|e| CaptureError::Device { device: "scene".into(), message: e.to_string() })?;
    let alternate_approach = chosen.is_none();
    let approach = chosen.unwrap_or(Approach::Top);
    let scene_err = |message: String| CaptureError::Device { device: "scene".into(), message };
    let wand = match request.labels.get(SCENE_LABEL).map(String::as_str) {
        None | Some("reach") => None,
        Some(WAND_SCENE) => {
            let mut wand = WandConfig::default();
            if let Some(text) = request.labels.get(WAND_POSITIONS_LABEL) {
                wand.positions =
                    text.parse::<usize>().ok().filter(|n| (3..=200).contains(n)).ok_or_else(|| {
                        scene_err(format!("label {WAND_POSITIONS_LABEL}={text}: expected 3 to 200"))
                    })?;
            }
            Some(wand)
        }
        // Labels are the lab's own data too: another `scene` value is theirs, not an error.
        Some(other) => {
            tracing::info!(
                "label {SCENE_LABEL}={other}: the emulated scene is a reach (only `{WAND_SCENE}` changes it)"
            );
            None
        }
    };
    let seed = motion_seed(config.scene.seed, &request.subject);
    Ok(MotionConfig {
        seed,
        approach,
        alternate_approach,
        subject: SubjectParams::sample(seed),
        wand,
        ..MotionConfig::default()
    })
}

/// Session label that picks what the emulated scene does: [`WAND_SCENE`], or a reach for
/// any other value or none.
pub const SCENE_LABEL: &str = "scene";
/// `scene=wand`: a tracker-to-camera calibration session — the object station, wrapped in
/// white tape, is held still at one position after another (see
/// [`firmware_host::motion::WandConfig`]).
pub const WAND_SCENE: &str = "wand";
/// `wand_positions=N`: how many still positions the emulated wand visits (default 15).
pub const WAND_POSITIONS_LABEL: &str = "wand_positions";

/// Stable per-session seed: the scene seed mixed with the subject code (FNV-1a style).
fn motion_seed(base: u64, subject: &str) -> u64 {
    subject
        .bytes()
        .fold(base ^ 0x9e37_79b9_7f4a_7c15, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Opens one configured device (starting its emulator where configured).
fn open_device(d: &DeviceConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    match &d.kind {
        DeviceKind::Liberty(cfg) => liberty::open(&d.name, cfg, setup),
        DeviceKind::Glove5dt(cfg) => glove::open(&d.name, cfg, setup),
        DeviceKind::Forceboard(cfg) => force::open(&d.name, cfg, setup),
        DeviceKind::Tobii(cfg) => tobii::open(&d.name, cfg, setup),
        DeviceKind::Camera(cfg) => camera::open(&d.name, cfg, setup),
        DeviceKind::Lsl(cfg) => lsl::open(&d.name, cfg, setup),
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
        let recovered = limits::room_for_copy(dir, len).and_then(|()| {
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
        let streams = readable_streams(&scanned, writer_streams);
        let messages: u64 = streams.iter().map(|s| s.messages).sum();
        let last_ns = streams.iter().filter_map(|s| s.last_log_ns).max().unwrap_or(self.started_ns);
        let text = format!(
            "{cause}{NOT_INDEXED}{why}): the file is kept as written, {messages} messages \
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

/// Where the cause ends in the error of a session kept as written.
const NOT_INDEXED: &str = "; not indexed (";

/// Indexes the files of sessions kept as written after a writer failure (see
/// [`ActiveSession::stop`]) now that there is room: each becomes `interrupted`, its error
/// keeping the cause. Sessions still without room are reported as skipped.
pub fn index_kept_files(data_dir: &DataDir, catalog: &mut Catalog) -> Vec<archive::RecoveryReport> {
    let kept = match catalog.sessions_kept_as_written() {
        Ok(k) => k,
        Err(e) => {
            tracing::error!("cannot list the sessions kept as written: {e}");
            return Vec::new();
        }
    };
    let mut reports = Vec::new();
    for (id, error) in kept {
        let path = match catalog.session(&id) {
            Ok(s) => data_dir.resolve(&s.mcap_path),
            Err(e) => {
                tracing::error!(session = %id, "{e}");
                continue;
            }
        };
        let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        let dir = path.parent().unwrap_or(data_dir.root());
        let cause = error.as_deref().and_then(|e| e.split(NOT_INDEXED).next()).unwrap_or("the writer failed");
        let note = format!("{cause}; indexed at a later start");
        let result = limits::room_for_copy(dir, len).and_then(|()| {
            archive::recover_session(data_dir, catalog, &id, Some(&note)).map_err(|e| e.to_string())
        });
        match result {
            Ok(r) => reports.push(r),
            Err(why) => reports.push(archive::RecoveryReport {
                session: id.clone(),
                file: path.clone(),
                messages: 0,
                original_bytes: len,
                recovered_bytes: 0,
                damage: None,
                ending: None,
                skipped: Some(format!("kept as written, not indexed yet: {why}")),
            }),
        }
    }
    reports
}

/// Per stream, what the file holds (scanned) with the recorder's drops, errors and gaps.
fn readable_streams(scanned: &archive::FileSummary, recorded: Vec<StreamStats>) -> Vec<StreamStats> {
    recorded
        .into_iter()
        .map(|s| match scanned.channels.iter().find(|c| c.topic == s.topic) {
            Some(c) => StreamStats {
                messages: c.messages,
                bytes: c.bytes,
                first_log_ns: c.first_log_ns,
                last_log_ns: c.last_log_ns,
                ..s
            },
            None => StreamStats { messages: 0, bytes: 0, first_log_ns: None, last_log_ns: None, ..s },
        })
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn request(labels: &[(&str, &str)]) -> SessionRequest {
        SessionRequest {
            scenario: "s".into(),
            subject: "p01".into(),
            labels: labels.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
        }
    }

    #[test]
    fn the_scene_label_picks_the_emulated_motion() {
        let config = Config::embedded().unwrap();
        let plain = scene_motion(&config, &request(&[])).unwrap();
        assert!(plain.wand.is_none());
        let wand = scene_motion(&config, &request(&[("scene", "wand"), ("wand_positions", "7")])).unwrap();
        assert_eq!(wand.wand.map(|w| w.positions), Some(7));
        // A lab's own `scene` value is data, not an error: the emulated scene stays a reach.
        assert!(scene_motion(&config, &request(&[("scene", "kitchen")])).unwrap().wand.is_none());
        let err = scene_motion(&config, &request(&[("scene", "wand"), ("wand_positions", "2")])).unwrap_err();
        assert!(err.to_string().contains("wand_positions=2"), "{err}");
        assert!(scene_motion(&config, &request(&[("grasp", "sideways")])).is_err());
        // No `grasp` label: the reaches alternate; a label fixes the approach.
        assert!(plain.alternate_approach && plain.approach == Approach::Top);
        let side = scene_motion(&config, &request(&[("grasp", "side")])).unwrap();
        assert!(!side.alternate_approach && side.approach == Approach::Side);
    }
}
