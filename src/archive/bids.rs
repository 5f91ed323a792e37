//! Conversion of a session's tracker (and glove) streams to BIDS-Motion files: per
//! tracking system a headerless `*_motion.tsv`, its `*_channels.tsv`, `*_channels.json`
//! (the reference frame) and `*_motion.json` sidecar, under
//! `sub-<subject>/ses-<label>/motion/` with `task-`, `tracksys-` and `run-` entities, plus
//! `*_events.tsv` of the annotations (one per run, for all its systems). Files are written to a spool directory while being
//! hashed; nothing is held in memory beyond one row.
//!
//! One time origin per run: the first sample of any of its systems. Every system's
//! `LATENCY` column and the events' onsets count from it, and every motion file's
//! `acq_time` in `*_scans.tsv` is that instant, so systems and events align as recorded
//! (BIDS: the acquisition times of all files of one recording must be identical).
//!
//! Around the sessions, [`Tables`] gathers a dataset's runs and writes its top-level files
//! (`dataset_description.json`, `participants.tsv`, `sub-*_sessions.tsv`, `*_scans.tsv`).
//! The API streams a dataset of many sessions as a tar (`GET /api/v1/datasets`);
//! [`export_folder`] writes one session as a dataset folder (`graspdb sessions export-bids`).

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;
use sha2::{Digest, Sha256};

use super::read::{for_each_message, is_device_tf, station_role, Message, JOINT_STATE_SCHEMA};
use super::ExportError;
use crate::catalog::SessionDevice;
use crate::config::DatasetConfig;
use crate::encoding::{CdrError, JointState, TfMessage};

/// A generated file, spooled on disk.
#[derive(Debug, Clone)]
pub struct SpooledFile {
    /// Path inside the archive.
    pub name: String,
    pub path: PathBuf,
    pub bytes: u64,
    pub sha256: String,
}

/// What the conversion needs to know about a session.
pub struct SessionInfo<'a> {
    pub id: &'a str,
    pub subject: &'a str,
    pub scenario: &'a str,
    pub task_description: &'a str,
    pub devices: &'a [SessionDevice],
    /// (time_ns, label)
    pub annotations: &'a [(u64, String)],
    /// The BIDS session label ([`session_label`]).
    pub ses: &'a str,
    /// The run's index among the sessions of one subject, BIDS session and task (from 1).
    pub run: u32,
    /// The export's `[dataset]` config (institution).
    pub dataset: &'a DatasetConfig,
}

/// One row of a `*_scans.tsv`: a motion file (relative to its session directory), when its
/// run's first sample was acquired, and the graspdb session it came from.
#[derive(Debug, Clone)]
pub struct ScanRow {
    pub filename: String,
    pub acq_time: String,
    pub graspdb_session: String,
}

/// What a session became.
#[derive(Debug, Default)]
pub struct Converted {
    pub files: Vec<SpooledFile>,
    /// What was skipped or damaged.
    pub notes: Vec<String>,
    pub scans: Vec<ScanRow>,
}

/// A BIDS label: letters and digits only.
pub fn label(s: &str) -> String {
    let l: String = s.chars().filter(char::is_ascii_alphanumeric).collect();
    if l.is_empty() {
        "x".into()
    } else {
        l
    }
}

/// The BIDS session of a graspdb session: its `bids_session` label when it has one (a lab
/// that numbers its visits), else the UTC day it was recorded (`20261221`). Several
/// sessions of one subject, day and task are then runs of one BIDS session.
pub fn session_label(labels: &BTreeMap<String, String>, started_ns: u64) -> String {
    if let Some(l) = labels.get("bids_session").map(|v| label(v)).filter(|l| l != "x") {
        return l;
    }
    let (y, m, d) = crate::paths::civil_from_unix_days((started_ns / 1_000_000_000 / 86_400) as i64);
    format!("{y:04}{m:02}{d:02}")
}

/// A BIDS datetime (UTC, microseconds): `2026-12-21T04:30:00.123456Z`.
pub fn datetime(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let (y, mo, d) = crate::paths::civil_from_unix_days((secs / 86_400) as i64);
    let rem = secs % 86_400;
    format!(
        "{y:04}-{mo:02}-{d:02}T{:02}:{:02}:{:02}.{:06}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        ns % 1_000_000_000 / 1_000
    )
}

/// The session directory and the entity prefix of every file of a session:
/// (`sub-X/ses-Y`, `sub-X_ses-Y_task-Z`).
pub fn prefix(info: &SessionInfo<'_>) -> (String, String) {
    let (sub, ses, task) = (label(info.subject), label(info.ses), label(info.scenario));
    (format!("sub-{sub}/ses-{ses}"), format!("sub-{sub}_ses-{ses}_task-{task}"))
}

fn decode_joints(data: &[u8]) -> Result<JointState, CdrError> {
    JointState::decode(data)
}

/// What the first pass learns about one tracking system (one topic).
#[derive(Default)]
struct System {
    device: String,
    joints: bool,
    /// Tracked points (tf child frames) or joint names, in first-seen order.
    points: Vec<String>,
    /// The tf parent frame the points are given in (tracker systems).
    frame: Option<String>,
    samples: u64,
    first_ns: Option<u64>,
    last_ns: Option<u64>,
}

/// Writes to a file while hashing and counting.
struct Hashing {
    out: BufWriter<File>,
    hasher: Sha256,
    bytes: u64,
}

impl Hashing {
    fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self { out: BufWriter::new(File::create(path)?), hasher: Sha256::new(), bytes: 0 })
    }

    fn finish(mut self) -> std::io::Result<(u64, String)> {
        self.out.flush()?;
        Ok((self.bytes, hex::encode(self.hasher.finalize())))
    }
}

impl Write for Hashing {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

fn spool_text(spool: &Path, name: String, text: &str) -> std::io::Result<SpooledFile> {
    let path = spool.join(format!("{:08}", next_id()));
    let mut w = Hashing::create(&path)?;
    w.write_all(text.as_bytes())?;
    let (bytes, sha256) = w.finish()?;
    Ok(SpooledFile { name, path, bytes, sha256 })
}

fn next_id() -> u64 {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

fn wanted(topic: &str, schema: &str) -> bool {
    is_device_tf(topic, schema) || (schema == JOINT_STATE_SCHEMA && topic.ends_with("/joints"))
}

fn device_of(topic: &str) -> String {
    topic.trim_start_matches('/').split('/').next().unwrap_or_default().to_string()
}

/// The system a message belongs to: its topic, or on tf2's `/tf` (which every tracker shares)
/// `/tf:<tracker frame>`; with that tracker frame for `/tf`.
fn system_of(topic: &str, data: &[u8]) -> (String, Option<String>) {
    if topic != crate::encoding::rosbag2::TF_TOPIC {
        return (topic.to_string(), None);
    }
    let parent = TfMessage::decode(data)
        .ok()
        .and_then(|t| t.transforms.into_iter().next())
        .map(|t| t.header.frame_id)
        .unwrap_or_default();
    (format!("{topic}:{parent}"), Some(parent))
}

/// The device of tracker frame `parent` on `/tf`: the device of that name (several trackers),
/// else the session's tracker (one tracker's frame is `tracker` whatever its name).
fn tracker_device(parent: &str, devices: &[SessionDevice]) -> String {
    if devices.iter().any(|d| d.name == parent) {
        return parent.to_string();
    }
    devices.iter().find(|d| d.kind == "liberty").map_or_else(|| parent.to_string(), |d| d.name.clone())
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "n/a".into()
    }
}

/// The first pass over a session: its systems (tracker, glove), their points, how many
/// samples over what time; and a note when the file was read up to damage.
fn survey(src: &Path, info: &SessionInfo<'_>) -> Result<(BTreeMap<String, System>, Vec<String>), String> {
    let mut systems: BTreeMap<String, System> = BTreeMap::new();
    let mut notes = Vec::new();
    let damage = for_each_message(src, wanted, |m| {
        let (key, parent) = system_of(m.topic, m.data);
        let sys = systems.entry(key).or_insert_with(|| System {
            device: parent.as_deref().map_or_else(|| device_of(m.topic), |p| tracker_device(p, info.devices)),
            joints: m.schema == JOINT_STATE_SCHEMA,
            ..Default::default()
        });
        let names: Vec<String> = if sys.joints {
            decode_joints(m.data).map(|j| j.name).unwrap_or_default()
        } else {
            let tf = TfMessage::decode(m.data).ok();
            if sys.frame.is_none() {
                sys.frame = tf.as_ref().and_then(|t| t.transforms.first()).map(|t| t.header.frame_id.clone());
            }
            tf.map(|t| {
                let role = |t: &crate::encoding::TransformStamped| {
                    station_role(&t.header.frame_id, &t.child_frame_id).to_string()
                };
                t.transforms.iter().map(role).collect()
            })
            .unwrap_or_default()
        };
        for n in names {
            if !sys.points.contains(&n) {
                sys.points.push(n);
            }
        }
        sys.samples += 1;
        sys.first_ns.get_or_insert(m.publish_time_ns);
        sys.last_ns = Some(m.publish_time_ns);
    })
    .map_err(|e| e.to_string())?;
    if let Some(d) = damage {
        notes.push(format!("file read up to damage: {d}"));
    }
    Ok((systems, notes))
}

/// One sample of a system as a `motion.tsv` line: its time from the run's origin, then each
/// point's values (`n/a` where the sample lacks it).
fn motion_row(sys: &System, m: &Message<'_>, origin: u64) -> String {
    let mut row = vec![format!("{:.6}", m.publish_time_ns.saturating_sub(origin) as f64 / 1e9)];
    if sys.joints {
        let j = decode_joints(m.data).ok();
        for p in &sys.points {
            let v =
                j.as_ref().and_then(|j| j.name.iter().position(|n| n == p).and_then(|i| j.position.get(i)));
            row.push(v.map_or_else(|| "n/a".into(), |v| num(*v)));
        }
    } else {
        let tf = TfMessage::decode(m.data).ok();
        for p in &sys.points {
            match tf.as_ref().and_then(|tf| {
                tf.transforms.iter().find(|t| station_role(&t.header.frame_id, &t.child_frame_id) == p)
            }) {
                Some(t) => {
                    row.extend(t.translation_m.iter().map(|v| num(*v)));
                    row.extend(t.rotation_xyzw.iter().map(|v| num(*v)));
                }
                None => row.extend(std::iter::repeat_n("n/a".to_string(), 7)),
            }
        }
    }
    row.join("\t") + "\n"
}

/// Converts one session file into spooled files, notes (what was skipped) and the rows of
/// its motion files in the session's `*_scans.tsv`.
pub fn convert_session(src: &Path, spool: &Path, info: &SessionInfo<'_>) -> Result<Converted, String> {
    let read_err = |e: super::read::ReadError| e.to_string();
    // Pass 1: which systems, which points, how many samples, over what time.
    let (mut systems, mut notes) = survey(src, info)?;
    systems.retain(|topic, s| {
        let keep = s.samples > 0 && !s.points.is_empty();
        if !keep {
            notes.push(format!("{topic}: no samples, skipped"));
        }
        keep
    });
    if systems.is_empty() {
        notes.push("no tracker or glove stream: nothing to convert".into());
        return Ok(Converted { notes, ..Converted::default() });
    }
    // The run's one time origin: its earliest first sample.
    let origin = systems.values().filter_map(|s| s.first_ns).min().unwrap_or(0);
    let (ses_dir, stem) = prefix(info);
    let dir = format!("{ses_dir}/motion");
    let run = info.run.max(1);
    let mut files = Vec::new();
    // Pass 2: one motion.tsv per system, written as the messages stream by.
    let mut writers: BTreeMap<String, (Hashing, PathBuf, u64)> = BTreeMap::new();
    for topic in systems.keys() {
        let path = spool.join(format!("{:08}", next_id()));
        let w = Hashing::create(&path).map_err(|e| format!("spool {}: {e}", path.display()))?;
        writers.insert(topic.clone(), (w, path, 0));
    }
    let mut write_error: Option<String> = None;
    let topics: std::collections::BTreeSet<&str> =
        systems.keys().map(|k| k.split_once(':').map_or(k.as_str(), |(topic, _)| topic)).collect();
    for_each_message(
        src,
        |t, s| wanted(t, s) && topics.contains(t),
        |m| {
            if write_error.is_some() {
                return;
            }
            let (key, _) = system_of(m.topic, m.data);
            let (Some(sys), Some((w, _, rows))) = (systems.get(&key), writers.get_mut(&key)) else {
                return;
            };
            let line = motion_row(sys, m, origin);
            if let Err(e) = w.write_all(line.as_bytes()) {
                write_error = Some(format!("spool: {e}"));
            }
            *rows += 1;
        },
    )
    .map_err(read_err)?;
    if let Some(e) = write_error {
        return Err(e);
    }
    let spool_err = |e: std::io::Error| format!("spool: {e}");
    let mut scans = Vec::new();
    for (topic, (w, path, rows)) in writers {
        let Some(sys) = systems.get(&topic) else { continue };
        let (bytes, sha256) = w.finish().map_err(|e| format!("spool: {e}"))?;
        let base = format!("{dir}/{stem}_tracksys-{}_run-{run}", label(&sys.device));
        let motion = format!("{base}_motion.tsv");
        scans.push(ScanRow {
            filename: motion.trim_start_matches(&format!("{ses_dir}/")).to_string(),
            acq_time: datetime(origin),
            graspdb_session: info.id.to_string(),
        });
        files.push(SpooledFile { name: motion, path, bytes, sha256 });
        files.push(spool_text(spool, format!("{base}_channels.tsv"), &channels_tsv(sys)).map_err(spool_err)?);
        if let Some(frames) = channels_json(sys) {
            files.push(spool_text(spool, format!("{base}_channels.json"), &frames).map_err(spool_err)?);
        }
        let sidecar = motion_json(sys, rows, info);
        files.push(spool_text(spool, format!("{base}_motion.json"), &sidecar).map_err(spool_err)?);
    }
    // Events count from the run's origin like every system's LATENCY, so one events file
    // without a `tracksys` entity applies to all systems of the run (written also when the
    // run has no annotations: it then says so, with its header only).
    let mut tsv = String::from("onset\tduration\ttrial_type\n");
    for (t, l) in info.annotations {
        let onset = (*t as f64 - origin as f64) / 1e9;
        let clean: String = l.chars().map(|c| if c == '\t' || c == '\n' { ' ' } else { c }).collect();
        tsv.push_str(&format!("{onset:.6}\t0\t{clean}\n"));
    }
    files.push(spool_text(spool, format!("{dir}/{stem}_run-{run}_events.tsv"), &tsv).map_err(spool_err)?);
    Ok(Converted { files, notes, scans })
}

/// The reference frame tracker channels are given in (a level of `reference_frame`).
const TRACKER_FRAME: &str = "tracker";

fn channels_tsv(sys: &System) -> String {
    let mut s = String::from("name\tcomponent\ttype\ttracked_point\tunits\treference_frame\tdescription\n");
    s.push_str(
        "latency\tn/a\tLATENCY\tn/a\ts\tn/a\tacquisition time from the run's first sample (of any system)\n",
    );
    for p in &sys.points {
        if sys.joints {
            // The glove's flexure is normalised to its range (0 open, 1 fully flexed), not
            // a joint angle: MISC, without unit.
            s.push_str(&format!(
                "{p}\tn/a\tMISC\t{p}\tn/a\tn/a\tflexure of the {p} finger normalised to the glove's range: 0 extended, 1 fully flexed\n"
            ));
        } else {
            for c in ["x", "y", "z"] {
                s.push_str(&format!("{p}_{c}\t{c}\tPOS\t{p}\tm\t{TRACKER_FRAME}\tposition of station {p}\n"));
            }
            for c in ["quat_x", "quat_y", "quat_z", "quat_w"] {
                s.push_str(&format!(
                    "{p}_{c}\t{c}\tORNT\t{p}\tn/a\t{TRACKER_FRAME}\torientation of station {p}, unit quaternion\n"
                ));
            }
        }
    }
    s
}

/// The `*_channels.json` describing the `reference_frame` of a tracker system (none for a
/// glove: its channels have no frame).
fn channels_json(sys: &System) -> Option<String> {
    if sys.joints {
        return None;
    }
    let frame = sys.frame.clone().unwrap_or_else(|| "n/a".into());
    let m = json!({
        "reference_frame": {
            "Description": "The frame positions and orientations are given in.",
            "Levels": {
                TRACKER_FRAME: {
                    "RotationRule": "right-hand",
                    "Description": format!(
                        "The tracker's source (transmitter) frame, tf frame `{frame}`: positions in metres, \
                         orientations as unit quaternions (x, y, z, w) rotating station axes into it. \
                         Quaternions, so no Euler rotation order applies."
                    ),
                },
            },
        },
        "description": { "Description": "What the channel holds." },
    });
    serde_json::to_string_pretty(&m).ok()
}

fn motion_json(sys: &System, rows: u64, info: &SessionInfo<'_>) -> String {
    let device = info.devices.iter().find(|d| d.name == sys.device);
    let nominal = device.and_then(|d| d.info.get("rate_hz")).and_then(serde_json::Value::as_f64);
    let span_secs = match (sys.first_ns, sys.last_ns) {
        (Some(a), Some(b)) if b > a => (b - a) as f64 / 1e9,
        _ => 0.0,
    };
    let effective = if span_secs > 0.0 && rows > 1 { (rows - 1) as f64 / span_secs } else { 0.0 };
    let model = device.map(|d| d.model.clone()).filter(|m| !m.is_empty());
    let manufacturer = match device.map(|d| d.kind.as_str()) {
        Some("liberty") => "Polhemus",
        Some("glove5dt") => "5DT",
        _ => "n/a",
    };
    let points = sys.points.len();
    let (pos, ornt, misc) = if sys.joints { (0, 0, points) } else { (3 * points, 4 * points, 0) };
    let mut m = json!({
        "TaskName": info.scenario,
        "TaskDescription": info.task_description,
        "SamplingFrequency": nominal.unwrap_or(effective),
        "SamplingFrequencyEffective": effective,
        "TrackingSystemName": model.clone().unwrap_or_else(|| sys.device.clone()),
        "Manufacturer": manufacturer,
        "ManufacturersModelName": model.unwrap_or_else(|| "n/a".into()),
        "DeviceSerialNumber": device.map(|d| d.serial.clone()).filter(|s| !s.is_empty()).unwrap_or_else(|| "n/a".into()),
        "SoftwareVersions": format!("graspdb {}", env!("CARGO_PKG_VERSION")),
        "MotionChannelCount": 1 + pos + ornt + misc,
        "LATENCYChannelCount": 1,
        "TrackedPointsCount": points,
        "MissingValues": "n/a",
        "SubjectArtefactDescription": "n/a",
        "POSChannelCount": pos,
        "ORNTChannelCount": ornt,
        "MiscChannelCount": misc,
        // The name validators of BIDS 1.10 and older still ask for.
        "MISCChannelCount": misc,
        "ACCELChannelCount": 0,
        "ANGACCELChannelCount": 0,
        "GYROChannelCount": 0,
        "JNTANGChannelCount": 0,
        "MAGNChannelCount": 0,
        "VELChannelCount": 0,
    });
    let institution = [
        ("InstitutionName", &info.dataset.institution_name),
        ("InstitutionAddress", &info.dataset.institution_address),
        ("InstitutionalDepartmentName", &info.dataset.institution_department),
    ];
    for (key, value) in institution {
        if let Some(v) = value {
            m[key] = json!(v);
        }
    }
    serde_json::to_string_pretty(&m).unwrap_or_default()
}

/// The sidecar of every `*_scans.tsv`: its column beyond BIDS's own.
pub const SCANS_JSON: &str = r#"{
  "graspdb_session": {
    "Description": "The graspdb session (UUID) the file was converted from; manifest.json describes it."
  }
}
"#;

/// `dataset_description.json` from the config's `[dataset]`.
pub fn dataset_description(dataset: &DatasetConfig) -> String {
    let mut d = json!({
        "Name": dataset.name.clone().unwrap_or_else(|| "graspdb export".into()),
        "BIDSVersion": "1.10.0",
        "DatasetType": "raw",
        "GeneratedBy": [{ "Name": "graspdb", "Version": env!("CARGO_PKG_VERSION") }],
    });
    if !dataset.authors.is_empty() {
        d["Authors"] = json!(dataset.authors);
    }
    if let Some(l) = &dataset.license {
        d["License"] = json!(l);
    }
    if let Some(h) = &dataset.how_to_acknowledge {
        d["HowToAcknowledge"] = json!(h);
    }
    serde_json::to_string_pretty(&d).unwrap_or_default()
}

/// What a dataset gathers as its sessions are converted, oldest first: the runs of each
/// subject, BIDS session and task, and the rows of its top-level tables.
#[derive(Debug, Default)]
pub struct Tables {
    next_run: BTreeMap<(String, String, String), u32>,
    /// (subject label, BIDS session label) -> its scans rows.
    scans: BTreeMap<(String, String), Vec<ScanRow>>,
    /// (subject label, BIDS session label) -> the first start of its runs.
    visits: BTreeMap<(String, String), u64>,
    participants: BTreeSet<String>,
}

impl Tables {
    /// The next run of `subject` in BIDS session `ses` and the task of `scenario` (from 1):
    /// runs count up in the order they are asked for.
    pub fn next_run(&mut self, subject: &str, ses: &str, scenario: &str) -> u32 {
        let counter = self.next_run.entry((label(subject), ses.to_string(), label(scenario))).or_insert(0);
        *counter += 1;
        *counter
    }

    /// A participant of the dataset (whether or not anything of theirs converted).
    pub fn add_participant(&mut self, subject: &str) {
        self.participants.insert(label(subject));
    }

    /// The motion files of a converted run, which started at `started_ns`.
    pub fn add_scans(&mut self, subject: &str, ses: &str, started_ns: u64, scans: Vec<ScanRow>) {
        let key = (label(subject), ses.to_string());
        let first = self.visits.entry(key.clone()).or_insert(u64::MAX);
        *first = (*first).min(started_ns);
        self.scans.entry(key).or_default().extend(scans);
    }

    /// The top-level files but `dataset_description.json`, as (path, text): per BIDS session
    /// its `*_scans.tsv` and sidecar, per subject its `*_sessions.tsv`, then `participants.tsv`.
    pub fn files(&self) -> Vec<(String, String)> {
        let mut files = Vec::new();
        for ((sub, ses), rows) in &self.scans {
            let mut tsv = String::from("filename\tacq_time\tgraspdb_session\n");
            for r in rows {
                tsv.push_str(&format!("{}\t{}\t{}\n", r.filename, r.acq_time, r.graspdb_session));
            }
            let stem = format!("sub-{sub}/ses-{ses}/sub-{sub}_ses-{ses}_scans");
            files.push((format!("{stem}.tsv"), tsv));
            files.push((format!("{stem}.json"), SCANS_JSON.to_string()));
        }
        let mut by_subject: BTreeMap<&str, Vec<(&str, u64)>> = BTreeMap::new();
        for ((sub, ses), first) in &self.visits {
            by_subject.entry(sub).or_default().push((ses, *first));
        }
        for (sub, sessions) in by_subject {
            let mut tsv = String::from("session_id\tacq_time\n");
            for (ses, first) in sessions {
                tsv.push_str(&format!("ses-{ses}\t{}\n", datetime(first)));
            }
            files.push((format!("sub-{sub}/sub-{sub}_sessions.tsv"), tsv));
        }
        let mut participants = String::from("participant_id\n");
        for c in &self.participants {
            participants.push_str(&format!("sub-{c}\n"));
        }
        files.push(("participants.tsv".to_string(), participants));
        files
    }
}

/// What [`export_folder`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct BidsFolder {
    pub folder: PathBuf,
    /// Paths inside the folder, in the order written.
    pub files: Vec<String>,
    pub bytes: u64,
    /// What was skipped or damaged.
    pub notes: Vec<String>,
}

/// Writes one session (the file `src`, described by `info`, whose run should be 1) as a
/// BIDS-Motion dataset in `folder`, created; it may exist only as an empty folder. The
/// session's files are spooled into `folder/.spool` and moved into place.
pub fn export_folder(
    src: &Path,
    folder: &Path,
    info: &SessionInfo<'_>,
    started_ns: u64,
) -> Result<BidsFolder, ExportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError::Io { path, source }
    };
    if !super::empty_folder(folder).map_err(io(folder))? {
        return Err(ExportError::NotEmpty { path: folder.to_path_buf() });
    }
    let spool = folder.join(".spool");
    std::fs::create_dir(&spool).map_err(io(&spool))?;
    let converted = convert_session(src, &spool, info)
        .map_err(|detail| ExportError::Unusable { path: src.to_path_buf(), detail })?;
    let mut tables = Tables::default();
    tables.add_participant(info.subject);
    if !converted.scans.is_empty() {
        tables.add_scans(info.subject, info.ses, started_ns, converted.scans);
    }
    let mut texts = vec![("dataset_description.json".to_string(), dataset_description(info.dataset))];
    texts.extend(tables.files());
    let mut out =
        BidsFolder { folder: folder.to_path_buf(), files: Vec::new(), bytes: 0, notes: converted.notes };
    let place = |name: &str| -> Result<PathBuf, ExportError> {
        let path = folder.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        Ok(path)
    };
    for (name, text) in &texts {
        let path = place(name)?;
        std::fs::write(&path, text).map_err(io(&path))?;
        out.files.push(name.clone());
        out.bytes += text.len() as u64;
    }
    for f in &converted.files {
        let path = place(&f.name)?;
        std::fs::rename(&f.path, &path).map_err(io(&path))?;
        out.files.push(f.name.clone());
        out.bytes += f.bytes;
    }
    std::fs::remove_dir(&spool).map_err(io(&spool))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_alphanumeric() {
        assert_eq!(label("s-01_a"), "s01a");
        assert_eq!(label("0190-ab"), "0190ab");
        assert_eq!(label("--"), "x");
    }

    #[test]
    fn channels_describe_every_column() {
        let sys = System { points: vec!["thumb".into(), "object".into()], ..Default::default() };
        let tsv = channels_tsv(&sys);
        assert_eq!(tsv.lines().count(), 1 + 1 + 14);
        assert!(tsv.contains("thumb_quat_w\tquat_w\tORNT\tthumb\tn/a\ttracker\t"));
        let frames: serde_json::Value = serde_json::from_str(&channels_json(&sys).unwrap()).unwrap();
        assert_eq!(frames["reference_frame"]["Levels"]["tracker"]["RotationRule"], "right-hand");
        assert!(frames["reference_frame"]["Levels"]["tracker"].get("RotationOrder").is_none());
    }

    #[test]
    fn glove_flexure_is_misc_without_unit_not_a_joint_angle() {
        let sys = System { joints: true, points: vec!["thumb".into()], ..Default::default() };
        let tsv = channels_tsv(&sys);
        assert!(tsv.contains("thumb\tn/a\tMISC\tthumb\tn/a\tn/a\t"), "{tsv}");
        assert!(!tsv.contains("JNTANG") && !tsv.contains("rad"));
        assert!(channels_json(&sys).is_none());
    }

    #[test]
    fn sessions_are_days_or_their_label_and_times_are_bids_datetimes() {
        let day = 1_797_823_400_000_000_000; // 2026-12-21T03:23:20Z
        let mut labels = BTreeMap::new();
        assert_eq!(session_label(&labels, day), "20261221");
        labels.insert("bids_session".into(), "visit-2".into());
        assert_eq!(session_label(&labels, day), "visit2");
        assert_eq!(datetime(day + 123_456_789), "2026-12-21T03:23:20.123456Z");
    }

    #[test]
    fn tables_count_runs_and_list_each_visit_once() {
        let mut t = Tables::default();
        assert_eq!(t.next_run("s-01", "20261221", "mug"), 1);
        assert_eq!(t.next_run("s01", "20261221", "mug"), 2);
        assert_eq!(t.next_run("s01", "20261221", "cup"), 1);
        t.add_participant("s-01");
        t.add_participant("s02");
        let row = |f: &str| ScanRow { filename: f.into(), acq_time: "t".into(), graspdb_session: "a".into() };
        t.add_scans("s01", "20261221", 2_000_000_000, vec![row("motion/x.tsv")]);
        t.add_scans("s01", "20261221", 1_000_000_000, vec![row("motion/y.tsv")]);
        let files = t.files();
        let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "sub-s01/ses-20261221/sub-s01_ses-20261221_scans.tsv",
                "sub-s01/ses-20261221/sub-s01_ses-20261221_scans.json",
                "sub-s01/sub-s01_sessions.tsv",
                "participants.tsv"
            ]
        );
        assert_eq!(files[0].1.lines().count(), 3);
        assert_eq!(files[2].1, "session_id\tacq_time\nses-20261221\t1970-01-01T00:00:01.000000Z\n");
        assert_eq!(files[3].1, "participant_id\nsub-s01\nsub-s02\n");
    }
}
