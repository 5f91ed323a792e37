//! The Lab Streaming Layer both ways, against liblsl itself (pylsl's wheel) where python3
//! can import pylsl, and against our own inlet everywhere:
//! - the box's outlets: a pylsl inlet finds them by name, receives the tracker's, glove's,
//!   force board's, glasses' and events' samples with the recorded values and stamps;
//! - an inlet device: a pylsl outlet's samples (numbers and markers) are recorded with their
//!   values, their own LSL timestamps, and stamps on the session clock by the measured offset;
//! - a pylsl outlet that vanishes and returns is a gap, and recording resumes.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::{ClockModel, Event, LslSample, TfMessage};
use graspdb::lsl::inlet::{self, Feed};
use graspdb::lsl::outlet::{OutletSpec, Outlets};
use graspdb::lsl::protocol::{ChannelFormat, Values};
use graspdb::lsl::{local_clock, loopback};
use graspdb::paths::DataDir;

/// The tests share the machine's LSL namespace (stream names, port range): one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn peer_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/lsl_peer.py")
}

/// A pylsl config that resolves by unicast on this machine (no multicast needed).
fn lsl_config(dir: &Path) -> Option<PathBuf> {
    let ok = Command::new("python3")
        .args(["-c", "import pylsl; pylsl.library_version()"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        common::skip_without_peer(
            "GRASPDB_REQUIRE_PYLSL",
            "python3 cannot import pylsl (pip install pylsl): the liblsl peer tests did not run",
        );
        return None;
    }
    let path = dir.join("lsl_api.cfg");
    let status =
        Command::new("python3").arg(peer_script()).args(["config", "--out"]).arg(&path).status().unwrap();
    assert!(status.success());
    Some(path)
}

fn python(cfg: &Path, args: &[&str]) -> Child {
    Command::new("python3")
        .arg(peer_script())
        .args(args)
        .env("LSLAPICFG", cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap()
}

fn wait_ok(child: Child, what: &str) {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{what}: {:?} {}", out.status, String::from_utf8_lossy(&out.stdout));
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// UTC ns minus LSL (monotonic) ns now: what maps LSL times onto a session's clock, up to
/// the NTP slew since the session's anchor (microseconds in a test).
fn utc_minus_lsl_s() -> f64 {
    let utc = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64();
    utc - local_clock()
}

#[test]
fn our_inlet_reads_our_outlet_with_a_zero_offset() {
    let _g = serial();
    let mut outlets = Outlets::start().unwrap();
    let name = format!("selftest-{}", std::process::id());
    let i = outlets
        .add(OutletSpec {
            name: name.clone(),
            stream_type: "Test".into(),
            channel_count: 3,
            channel_format: ChannelFormat::Double64,
            source_id: "self".into(),
            nominal_srate: 100.0,
            desc_xml: "<channels><channel><label>a</label></channel></channels>".into(),
        })
        .unwrap();
    let found = inlet::resolve(&format!("name='{name}'"), Duration::from_secs(3), 1, &[loopback()]).unwrap();
    assert_eq!(found.len(), 1, "found by unicast on the port range");
    let full = inlet::full_info(&found[0], Duration::from_secs(2)).unwrap();
    assert!(full.desc_xml.contains("<label>a</label>"));
    let mut feed = Feed::connect(&found[0], Duration::from_secs(2)).unwrap();
    // The feed registers its queue after the handshake; give the thread a moment.
    std::thread::sleep(Duration::from_millis(100));
    let t = local_clock();
    for k in 0..50 {
        outlets.push(i, t + f64::from(k) * 0.01, &Values::Numbers(vec![f64::from(k), -1.5, 2.0]));
    }
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(3);
    while got.len() < 50 && Instant::now() < deadline {
        got.extend(feed.read(Duration::from_millis(50)).unwrap().0);
    }
    assert_eq!(got.len(), 50);
    for (k, s) in got.iter().enumerate() {
        assert_eq!(s.timestamp, Some(t + k as f64 * 0.01));
        assert_eq!(s.values, Values::Numbers(vec![k as f64, -1.5, 2.0]));
    }
    let c = inlet::time_correction(
        found[0].service_addr(),
        8,
        Duration::from_millis(20),
        Duration::from_millis(128),
    )
    .unwrap();
    assert!(c.offset.abs() < 0.001, "one machine, one clock: {c:?}");
    assert_eq!(outlets.stats()[0].dropped, 0);
}

/// Every kind of emulated sensor, and the box's LSL outlets on.
fn outlet_config() -> String {
    use common::emulated::{emulated_tracker, glove_force_and_gaze};
    let tracker =
        emulated_tracker("tracker", &[(1, "thumb"), (2, "index"), (3, "object")], "rate_hz = 240.0");
    format!("{tracker}{}\n[lsl]\noutlets = true\n", glove_force_and_gaze(&["thumb", "index"], ""))
}

#[test]
fn a_pylsl_inlet_receives_the_boxs_outlets() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let Some(cfg) = lsl_config(dir.path()) else { return };
    let data = DataDir::create(dir.path().join("data")).unwrap();
    let config = Config::parse(&outlet_config(), "test").unwrap();
    let request = SessionRequest {
        scenario: "lsl".into(),
        subject: "s1".into(),
        taps: vec![std::sync::Arc::new(graspdb::live::lsl_outlets::LslOutletSource::new(&config))],
        ..Default::default()
    };
    let session = capture::start(&data, &config, &request).unwrap();
    let outs: Vec<(String, PathBuf, Child)> = ["tracker", "glove", "force", "gaze"]
        .iter()
        .map(|name| {
            let out = dir.path().join(format!("{name}.json"));
            let child = python(
                &cfg,
                &["inlet", "--name", name, "--seconds", "3", "--min", "20", "--out", out.to_str().unwrap()],
            );
            (name.to_string(), out, child)
        })
        .collect();
    let events_out = dir.path().join("events.json");
    let events = python(
        &cfg,
        &[
            "inlet",
            "--name",
            "graspdb_events",
            "--seconds",
            "4",
            "--min",
            "0",
            "--out",
            events_out.to_str().unwrap(),
        ],
    );
    let mut waiting = Vec::new();
    for (name, out, child) in outs {
        wait_ok(child, &name);
        waiting.push((name, out));
    }
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    wait_ok(events, "events");
    let (messages, _) = archive::read_messages(&report.file, None).unwrap();
    let offset_s = utc_minus_lsl_s();

    // The tracker: 3 stations x 7 values, stamps = publish times on LSL's clock.
    let tf: Vec<(u64, TfMessage)> = messages
        .iter()
        .filter(|m| m.topic == "/tf")
        .map(|m| (m.publish_time_ns, TfMessage::decode(&m.data).unwrap()))
        .collect();
    let got = read_json(&dir.path().join("tracker.json"));
    assert_eq!(got["channel_count"], 21);
    assert_eq!(got["type"], "MoCap");
    assert!(got["desc"].as_str().unwrap().contains("thumb_x"), "channel labels in the full info");
    let tc = got["time_correction"].as_f64().unwrap();
    assert!(tc.abs() < 0.001, "one machine: time correction {tc}");
    let samples = got["samples"].as_array().unwrap();
    assert!(samples.len() > 240, "{} tracker samples in 3 s", samples.len());
    let mut matched = 0;
    for s in samples {
        let v: Vec<f64> = s["values"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let ts = s["timestamp"].as_f64().unwrap();
        let (publish_ns, m) = tf
            .iter()
            .find(|(_, m)| {
                (m.transforms[0].translation_m[0] - v[0]).abs() < 1e-12
                    && (m.transforms[0].translation_m[1] - v[1]).abs() < 1e-12
            })
            .expect("a recorded frame with these values");
        let want: Vec<f64> = m
            .transforms
            .iter()
            .flat_map(|t| t.translation_m.iter().chain(t.rotation_xyzw.iter()).copied())
            .collect();
        // serde_json's float parsing may differ from Python's repr in the last bit.
        assert!(
            v.len() == want.len() && v.iter().zip(&want).all(|(a, b)| (a - b).abs() <= 1e-12),
            "{v:?} vs {want:?}"
        );
        let mapped = *publish_ns as f64 / 1e9 - offset_s;
        assert!((mapped - ts).abs() < 0.002, "stamp {ts} vs recorded {mapped}");
        matched += 1;
    }
    assert_eq!(matched, samples.len());
    for (name, n) in [("glove", 5), ("force", 2), ("gaze", 3)] {
        let got = read_json(&dir.path().join(format!("{name}.json")));
        assert_eq!(got["channel_count"], n, "{name}");
        assert!(got["samples"].as_array().unwrap().len() >= 20, "{name}");
    }
    // Events: whatever the session wrote on /events while the inlet listened is a marker.
    let ev = read_json(&events_out);
    assert_eq!(ev["channel_count"], 1);
}

fn inlet_config(stream: &str, markers: &str, extra: &str) -> String {
    format!(
        r#"
[[devices]]
name = "eeg"
kind = "lsl"
stream_name = "{stream}"
channel_count = 4
channel_format = "float32"
time_correction_interval_ms = 1000
{extra}

[[devices]]
name = "stim"
kind = "lsl"
stream_name = "{markers}"
"#
    )
}

/// Runs a pylsl EEG outlet (`eeg_args` after the common ones) and a marker outlet while a
/// session records both through `lsl` devices; the session's messages once the EEG outlet ended.
fn record_pylsl(
    dir: &Path,
    cfg: &Path,
    tag: &str,
    eeg_args: &[&str],
) -> (Vec<archive::RawMessage>, PathBuf, PathBuf) {
    let stream = format!("py{tag}-{}", std::process::id());
    let markers = format!("py{tag}stim-{}", std::process::id());
    let sent_path = dir.join("sent.json");
    let marks_path = dir.join("marks.json");
    let mut args = vec![
        "outlet",
        "--name",
        &stream,
        "--channels",
        "4",
        "--rate",
        "100",
        "--out",
        sent_path.to_str().unwrap(),
    ];
    args.extend_from_slice(eeg_args);
    let eeg = python(cfg, &args);
    let stim_args =
        ["outlet", "--name", &markers, "--type", "Markers", "--source-id", "stim-1", "--format", "string"];
    let mut stim_all = stim_args.to_vec();
    stim_all.extend_from_slice(&[
        "--channels",
        "1",
        "--rate",
        "5",
        "--seconds",
        "8",
        "--out",
        marks_path.to_str().unwrap(),
    ]);
    let stim = python(cfg, &stim_all);
    let data = DataDir::create(dir.join("data")).unwrap();
    let config = Config::parse(&inlet_config(&stream, &markers, ""), "test").unwrap();
    let request = SessionRequest { scenario: "lsl".into(), subject: "s1".into(), ..Default::default() };
    let session = capture::start(&data, &config, &request).unwrap();
    wait_ok(eeg, "outlet");
    let report = session.stop().unwrap();
    wait_ok(stim, "markers");
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    let (messages, _) = archive::read_messages(&report.file, None).unwrap();
    (messages, sent_path, marks_path)
}

#[test]
fn a_pylsl_outlets_samples_are_recorded_with_their_values_and_times() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let Some(cfg) = lsl_config(dir.path()) else { return };
    let (messages, sent_path, _) =
        record_pylsl(dir.path(), &cfg, "eeg", &["--seconds", "6", "--age", "0.010"]);
    let offset_s = utc_minus_lsl_s();

    let sent = read_json(&sent_path);
    let sent = sent["samples"].as_array().unwrap();
    let rec: Vec<LslSample> = messages
        .iter()
        .filter(|m| m.topic == "/eeg/samples")
        .map(|m| LslSample::decode(&m.data).unwrap())
        .collect();
    // The session starts while the outlet runs: every sample sent since the first recorded one.
    let first = rec.first().expect("samples recorded").lsl_timestamp;
    let expected = sent.iter().filter(|s| s["timestamp"].as_f64().unwrap() >= first).count();
    assert!(
        rec.len() >= expected * 99 / 100 && expected > 300,
        "{} of {} samples recorded",
        rec.len(),
        expected
    );
    let mut worst = 0.0f64;
    for r in &rec {
        let s = sent
            .iter()
            // A timestamp the outlet sent as "deduced" (liblsl's tag 1: the last one plus
            // 1/srate) is rebuilt by the inlet and may differ in the last bits.
            .find(|s| (s["timestamp"].as_f64().unwrap() - r.lsl_timestamp).abs() < 1e-6)
            .expect("a sent sample with this timestamp");
        let want: Vec<f64> = s["values"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert_eq!(r.values, want);
        assert!(r.time_correction.abs() < 0.001, "one machine: offset {}", r.time_correction);
        let stamp_s = f64::from(r.header.stamp.sec) + f64::from(r.header.stamp.nanosec) * 1e-9;
        worst = worst.max((stamp_s - offset_s - r.lsl_timestamp).abs());
    }
    assert!(worst < 0.001, "stamps on the session clock within 1 ms of the LSL times: {worst}");
    let clocks: Vec<ClockModel> = messages
        .iter()
        .filter(|m| m.topic == "/eeg/clock")
        .map(|m| ClockModel::decode(&m.data).unwrap())
        .collect();
    assert!(clocks.len() >= 3, "a time-correction round every second: {}", clocks.len());
    let marks: Vec<Event> = messages
        .iter()
        .filter(|m| m.topic == "/stim/markers")
        .map(|m| Event::decode(&m.data).unwrap())
        .collect();
    assert!(marks.len() >= 10, "{} markers", marks.len());
    assert!(marks.iter().all(|e| e.kind == "lsl_marker" && e.detail.starts_with("marker-")));
    eprintln!(
        "recorded {} of {} samples, worst stamp error {:.1} µs, {} clock rounds",
        rec.len(),
        sent.len(),
        worst * 1e6,
        clocks.len()
    );
}

#[test]
fn a_pylsl_outlet_that_vanishes_and_returns_is_a_gap() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let Some(cfg) = lsl_config(dir.path()) else { return };
    let (messages, _, _) = record_pylsl(
        dir.path(),
        &cfg,
        "gap",
        &["--seconds", "6", "--pause-at", "250", "--pause-secs", "1.5"],
    );
    let gaps: Vec<Event> = messages
        .iter()
        .filter(|m| m.topic == "/events")
        .map(|m| Event::decode(&m.data).unwrap())
        .filter(|e| e.kind == "gap" && e.device == "eeg")
        .collect();
    assert!(!gaps.is_empty(), "the vanished stream is a gap");
    let longest = gaps.iter().map(|g| g.end_ns - g.start_ns).max().unwrap();
    assert!(longest > 1_000_000_000 && longest < 3_000_000_000, "gap of {longest} ns for a 1.5 s absence");
    let rec: Vec<LslSample> = messages
        .iter()
        .filter(|m| m.topic == "/eeg/samples")
        .map(|m| LslSample::decode(&m.data).unwrap())
        .collect();
    let after = rec.iter().filter(|r| r.values[0] >= 300.0).count();
    assert!(after > 100, "recording resumed on the returned stream: {after} samples after it");
}
