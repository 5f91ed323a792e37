//! The sync check end to end through the binary: an emulated wand session calibrates the
//! cameras, a second one is checked (`graspdb sync check`), the lags are stored with the session
//! (`sessions show`); a reach session checks the glove and has too little marker motion for the
//! cameras.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::sync::{Mutex, MutexGuard, OnceLock};

use serde_json::Value;

/// One data directory for the file, calibrated once from a wand session; and one recording at
/// a time (the tests of one file run in parallel, and timing is what they measure: several
/// recordings at once on two cores would measure the load).
struct Rig {
    dir: tempfile::TempDir,
    turn: Mutex<()>,
}

fn rig() -> (&'static Path, MutexGuard<'static, ()>) {
    static RIG: OnceLock<Rig> = OnceLock::new();
    let rig = RIG.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let cal = common::record_wand(dir.path(), None, 10, 12)["session"].as_str().unwrap().to_string();
        common::json_of(&common::graspdb(
            dir.path(),
            &["--json", "calibrate", "tracker-camera", "--session", &cal],
        ));
        Rig { dir, turn: Mutex::new(()) }
    });
    (rig.dir.path(), rig.turn.lock().unwrap_or_else(|e| e.into_inner()))
}

/// A wand session recorded with the calibration in force: its id.
fn wand_session(dir: &Path, config: Option<&Path>) -> String {
    common::record_wand(dir, config, 6, 8)["session"].as_str().unwrap().to_string()
}

fn check(dir: &Path, session: &str) -> Value {
    common::json_of(&common::graspdb(dir, &["--json", "sync", "check", session]))
}

fn stream<'a>(report: &'a Value, topic: &str) -> &'a Value {
    report["streams"].as_array().unwrap().iter().find(|s| s["stream"] == topic).expect(topic)
}

const CAMERAS: [&str; 2] = ["/camera_left/image", "/camera_right/image"];

/// The checked camera's lag and its standard error, ms, asserting the check is `ok`.
fn camera_lag(report: &Value, cam: &str) -> (f64, f64) {
    let s = stream(report, cam);
    eprintln!("{cam}: {s}");
    assert_eq!(s["status"], "ok", "{s}");
    (s["lag_ms"].as_f64().unwrap(), s["uncertainty_ms"].as_f64().unwrap())
}

/// Each camera's lag is measured to ±0.5 ms on a wand session, is within ±1 ms of the tracker
/// with no delay injected, and is stored with the session.
#[test]
fn each_camera_is_measured_and_the_check_is_stored() {
    let (dir, _turn) = rig();
    let session = wand_session(dir, None);
    let report = check(dir, &session);
    for cam in CAMERAS {
        let (lag, se) = camera_lag(&report, cam);
        assert!(se < 0.5, "{cam}: ± {se} ms");
        assert!(lag.abs() < 1.0, "{cam}: lag {lag} ms with no delay injected");
    }
    // stored: `sessions show` carries one row per stream
    let shown = common::json_of(&common::graspdb(dir, &["--json", "sessions", "show", &session]));
    let rows = shown["sync"].as_array().unwrap();
    assert_eq!(rows.len(), report["streams"].as_array().unwrap().len(), "{shown}");
    let left = rows.iter().find(|r| r["stream"] == CAMERAS[0]).unwrap();
    let lag_ms = left["lag_ns"].as_i64().unwrap() as f64 * 1e-6;
    assert!((lag_ms - stream(&report, CAMERAS[0])["lag_ms"].as_f64().unwrap()).abs() < 1e-3);
    let text = common::graspdb(dir, &["sessions", "show", &session]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("sync") && text.contains(CAMERAS[0]), "{text}");
}

/// A config whose cameras deliver their frames `extra_delay_ms` late, unknown to the host.
fn delayed_cameras_config(dir: &Path, delay_ms: f64) -> std::path::PathBuf {
    let mut text = String::new();
    for block in include_str!("../src/default_config.toml").split("[[devices]]") {
        if text.is_empty() {
            text.push_str(block);
            continue;
        }
        text.push_str("[[devices]]");
        text.push_str(block);
        if block.contains("kind = \"camera\"") {
            text.push_str(&format!("\n[devices.emulator]\nextra_delay_ms = {delay_ms}\n\n"));
        }
    }
    let path = dir.join("delayed.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The check: a 12 ms camera delay the host does not model is found to ±0.5 ms.
#[test]
fn an_injected_camera_delay_is_recovered() {
    let (dir, _turn) = rig();
    let config = delayed_cameras_config(dir, 12.0);
    let session = wand_session(dir, Some(&config));
    let report = check(dir, &session);
    for cam in CAMERAS {
        let (lag, _) = camera_lag(&report, cam);
        assert!((lag - 12.0).abs() < 0.5, "{cam}: lag {lag} ms, 12 injected");
    }
}

/// A reach: the glove against the fingertips within ±2 ms with no delay injected (15 s of
/// reaches give about ±1 ms); the marker stands still, too little motion for the cameras.
#[test]
fn the_glove_is_within_two_milliseconds() {
    let (dir, _turn) = rig();
    let reach = common::json_of(&common::graspdb(
        dir,
        &["--json", "record", "--scenario", "reach", "--subject", "s01", "--duration", "15s"],
    ));
    let report = check(dir, reach["session"].as_str().unwrap());
    // The object stands still: too little motion for the cameras, said so, with no number.
    for cam in CAMERAS {
        let s = stream(&report, cam);
        assert_eq!(s["status"], "too_little_motion", "{s}");
        assert!(s["lag_ms"].is_null(), "{s}");
    }
    let glove = stream(&report, "/glove/joints");
    eprintln!("/glove/joints: {glove}");
    assert_eq!(glove["status"], "ok", "{glove}");
    let lag = glove["lag_ms"].as_f64().unwrap();
    assert!(lag.abs() < 2.0, "glove lag {lag} ms");
}
