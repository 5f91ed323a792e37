//! Conversion of a session's tracker (and glove) streams to BIDS-Motion files: per
//! tracking system a headerless `*_motion.tsv`, its `*_channels.tsv` and `*_motion.json`
//! sidecar, under `sub-<subject>/ses-<session>/motion/`, plus `*_events.tsv` of the
//! annotations. Files are written to a spool directory while being hashed; nothing is held
//! in memory beyond one row.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::json;
use sha2::{Digest, Sha256};

use crate::archive::read::{for_each_message, is_device_tf, JOINT_STATE_SCHEMA};
use crate::catalog::SessionDevice;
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

/// Entity prefix of every file of a session: `sub-X_ses-Y_task-Z`.
pub fn prefix(info: &SessionInfo<'_>) -> (String, String) {
    let (sub, ses, task) = (label(info.subject), label(info.id), label(info.scenario));
    (format!("sub-{sub}/ses-{ses}/motion"), format!("sub-{sub}_ses-{ses}_task-{task}"))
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

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "n/a".into()
    }
}

/// Converts one session file; returns the spooled files and notes (what was skipped).
pub fn convert_session(
    src: &Path,
    spool: &Path,
    info: &SessionInfo<'_>,
) -> Result<(Vec<SpooledFile>, Vec<String>), String> {
    let read_err = |e: crate::archive::read::ReadError| e.to_string();
    // Pass 1: which systems, which points, how many samples, over what time.
    let mut systems: BTreeMap<String, System> = BTreeMap::new();
    let mut notes = Vec::new();
    let damage = for_each_message(src, wanted, |m| {
        let sys = systems.entry(m.topic.to_string()).or_insert_with(|| System {
            device: device_of(m.topic),
            joints: m.schema == JOINT_STATE_SCHEMA,
            ..Default::default()
        });
        let names: Vec<String> = if sys.joints {
            decode_joints(m.data).map(|j| j.name).unwrap_or_default()
        } else {
            TfMessage::decode(m.data)
                .map(|t| t.transforms.into_iter().map(|t| t.child_frame_id).collect())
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
    .map_err(read_err)?;
    if let Some(d) = damage {
        notes.push(format!("file read up to damage: {d}"));
    }
    systems.retain(|topic, s| {
        let keep = s.samples > 0 && !s.points.is_empty();
        if !keep {
            notes.push(format!("{topic}: no samples, skipped"));
        }
        keep
    });
    if systems.is_empty() {
        notes.push("no tracker or glove stream: nothing to convert".into());
        return Ok((Vec::new(), notes));
    }
    let (dir, stem) = prefix(info);
    let mut files = Vec::new();
    // Pass 2: one motion.tsv per system, written as the messages stream by.
    let mut writers: BTreeMap<String, (Hashing, PathBuf, u64)> = BTreeMap::new();
    for topic in systems.keys() {
        let path = spool.join(format!("{:08}", next_id()));
        let w = Hashing::create(&path).map_err(|e| format!("spool {}: {e}", path.display()))?;
        writers.insert(topic.clone(), (w, path, 0));
    }
    let mut write_error: Option<String> = None;
    for_each_message(
        src,
        |t, s| wanted(t, s) && systems.contains_key(t),
        |m| {
            if write_error.is_some() {
                return;
            }
            let (Some(sys), Some((w, _, rows))) = (systems.get(m.topic), writers.get_mut(m.topic)) else {
                return;
            };
            let t0 = sys.first_ns.unwrap_or(m.publish_time_ns);
            let mut row = vec![format!("{:.6}", m.publish_time_ns.saturating_sub(t0) as f64 / 1e9)];
            if sys.joints {
                let j = decode_joints(m.data).ok();
                for p in &sys.points {
                    let v = j
                        .as_ref()
                        .and_then(|j| j.name.iter().position(|n| n == p).and_then(|i| j.position.get(i)));
                    row.push(v.map_or_else(|| "n/a".into(), |v| num(*v)));
                }
            } else {
                let tf = TfMessage::decode(m.data).ok();
                for p in &sys.points {
                    match tf.as_ref().and_then(|tf| tf.transforms.iter().find(|t| &t.child_frame_id == p)) {
                        Some(t) => {
                            row.extend(t.translation_m.iter().map(|v| num(*v)));
                            row.extend(t.rotation_xyzw.iter().map(|v| num(*v)));
                        }
                        None => row.extend(std::iter::repeat_n("n/a".to_string(), 7)),
                    }
                }
            }
            let line = row.join("\t") + "\n";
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
    for (topic, (w, path, rows)) in writers {
        let Some(sys) = systems.get(&topic) else { continue };
        let (bytes, sha256) = w.finish().map_err(|e| format!("spool: {e}"))?;
        let sys_label = label(&sys.device);
        let base = format!("{dir}/{stem}_tracksys-{sys_label}");
        files.push(SpooledFile { name: format!("{base}_motion.tsv"), path, bytes, sha256 });
        let channels = channels_tsv(sys);
        let spool_err = |e: std::io::Error| format!("spool: {e}");
        files.push(spool_text(spool, format!("{base}_channels.tsv"), &channels).map_err(spool_err)?);
        let sidecar = motion_json(sys, rows, info);
        files.push(spool_text(spool, format!("{base}_motion.json"), &sidecar).map_err(spool_err)?);
    }
    if !info.annotations.is_empty() {
        let t0 = systems.values().filter_map(|s| s.first_ns).min().unwrap_or(0);
        let mut tsv = String::from("onset\tduration\ttrial_type\n");
        for (t, l) in info.annotations {
            let onset = (*t as f64 - t0 as f64) / 1e9;
            let clean: String = l.chars().map(|c| if c == '\t' || c == '\n' { ' ' } else { c }).collect();
            tsv.push_str(&format!("{onset:.6}\t0\t{clean}\n"));
        }
        files.push(
            spool_text(spool, format!("{dir}/{stem}_events.tsv"), &tsv).map_err(|e| format!("spool: {e}"))?,
        );
    }
    Ok((files, notes))
}

fn channels_tsv(sys: &System) -> String {
    let mut s = String::from("name\tcomponent\ttype\ttracked_point\tunits\n");
    s.push_str("latency\tn/a\tLATENCY\tn/a\ts\n");
    for p in &sys.points {
        if sys.joints {
            s.push_str(&format!("{p}\tn/a\tJNTANG\t{p}\trad\n"));
        } else {
            for c in ["x", "y", "z"] {
                s.push_str(&format!("{p}_{c}\t{c}\tPOS\t{p}\tm\n"));
            }
            for c in ["quat_x", "quat_y", "quat_z", "quat_w"] {
                s.push_str(&format!("{p}_{c}\t{c}\tORNT\t{p}\tn/a\n"));
            }
        }
    }
    s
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
    let (pos, ornt, jntang) = if sys.joints { (0, 0, points) } else { (3 * points, 4 * points, 0) };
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
        "RecordingDuration": span_secs,
        "MotionChannelCount": 1 + pos + ornt + jntang,
        "LATENCYChannelCount": 1,
        "TrackedPointsCount": points,
        "MissingValues": "n/a",
        "RecordingType": "continuous",
    });
    if pos > 0 {
        m["POSChannelCount"] = json!(pos);
        m["ORNTChannelCount"] = json!(ornt);
        m["RotationRule"] = json!("right-hand");
        m["RotationOrder"] = json!("n/a");
    }
    if jntang > 0 {
        m["JNTANGChannelCount"] = json!(jntang);
    }
    serde_json::to_string_pretty(&m).unwrap_or_default()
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
        assert!(tsv.contains("thumb_quat_w\tquat_w\tORNT\tthumb\tn/a"));
    }
}
