//! Camera time against the emulator's truth: stamps at mid-exposure within a millisecond,
//! never after their receipt, equal for the two views of one exposure of a synchronised rig
//! (shared trigger or side by side), and an injected delay the host does not know showing
//! up as stamps exactly that late. Each session records a few seconds of two cameras.

// The helpers below run inside the tests and may panic like them.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::{AcquisitionTruth, CompressedImage};
use graspdb::paths::DataDir;

const SECONDS: f64 = 3.0;

fn rig_config(sync: &str, emulator: &str) -> Config {
    let rig = common::emulated::emulated_stereo_rig(
        sync,
        &format!("[devices.emulator]\ntruth = true\n{emulator}\n"),
    );
    Config::parse(&format!("[scene]\nseed = 1\n{rig}"), "test").unwrap()
}

/// What one camera recorded.
#[derive(Default, Debug)]
struct CameraRecord {
    /// (log_time, stamp) of every image.
    images: Vec<(u64, u64)>,
    /// key (sequence) -> (stamp, acquired).
    truth: BTreeMap<u64, (u64, i64)>,
    /// key -> receipt minus truth.
    delay: BTreeMap<u64, i64>,
}

/// One session at a time: each renders two cameras in real time on a shared machine.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn record(config: &Config) -> (BTreeMap<String, CameraRecord>, BTreeMap<String, BTreeMap<String, String>>) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let request = SessionRequest { scenario: "timing".into(), subject: "s01".into(), ..Default::default() };
    let session = capture::start(&data, config, &request).unwrap();
    std::thread::sleep(Duration::from_secs_f64(SECONDS));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete);
    read(&report.file)
}

fn read(file: &Path) -> (BTreeMap<String, CameraRecord>, BTreeMap<String, BTreeMap<String, String>>) {
    let (messages, damage) = archive::read_messages(file, None).unwrap();
    assert!(damage.is_none());
    let mut cams: BTreeMap<String, CameraRecord> = BTreeMap::new();
    for m in &messages {
        let mut parts = m.topic.trim_start_matches('/').splitn(2, '/');
        let (Some(device), Some(suffix)) = (parts.next(), parts.next()) else { continue };
        match suffix {
            "image" => {
                let img = CompressedImage::decode(&m.data).unwrap();
                assert_eq!(img.header.stamp.as_nanos(), m.publish_time_ns);
                cams.entry(device.into()).or_default().images.push((m.log_time_ns, m.publish_time_ns));
            }
            "truth" => {
                let t = AcquisitionTruth::decode(&m.data).unwrap();
                cams.entry(device.into()).or_default().delay.insert(t.key, t.received_ns - t.acquired_ns);
                cams.entry(device.into())
                    .or_default()
                    .truth
                    .insert(t.key, (t.header.stamp.as_nanos(), t.acquired_ns));
            }
            _ => {}
        }
    }
    let metadata = archive::scan(file).unwrap().metadata.into_iter().collect();
    (cams, metadata)
}

/// Median, 99th percentile and largest |value|, nanoseconds.
fn spread(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let worst = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    (at(0.5), at(0.99), worst)
}

/// stamp - truth of one camera, after its first second (the fit's first refits).
fn errors(cam: &CameraRecord) -> Vec<f64> {
    let first = cam.truth.values().map(|(_, a)| *a).min().unwrap();
    cam.truth
        .values()
        .filter(|(_, a)| *a > first + 1_000_000_000)
        .map(|(stamp, acquired)| *stamp as f64 - *acquired as f64)
        .collect()
}

fn check_synchronised(cams: &BTreeMap<String, CameraRecord>, expected_error_ns: f64) {
    let (left, right) = (&cams["camera_left"], &cams["camera_right"]);
    for (name, cam) in cams {
        assert!(cam.images.len() as f64 > 0.8 * 30.0 * SECONDS, "{name}: {} images", cam.images.len());
        let after = cam.images.iter().filter(|(log, stamp)| stamp > log).count();
        assert_eq!(after, 0, "{name}: {after} stamps after their log_time");
        let (median, p99, worst) = spread(errors(cam).iter().map(|e| e - expected_error_ns).collect());
        eprintln!(
            "{name}: stamp - truth - {:.1} ms: median {:.3} ms, p99 {:.3} ms, max {:.3} ms over {} frames",
            expected_error_ns / 1e6,
            median / 1e6,
            p99 / 1e6,
            worst / 1e6,
            cam.truth.len()
        );
        let off: Vec<String> = cam
            .truth
            .iter()
            .filter(|(_, (stamp, acquired))| {
                (*stamp as f64 - *acquired as f64 - expected_error_ns).abs() > 1e6
            })
            .map(|(k, (stamp, acquired))| {
                let err = (*stamp as f64 - *acquired as f64) / 1e6;
                format!(
                    "#{k}: stamp - truth {err:.2} ms, receipt - truth {:.2} ms",
                    cam.delay[k] as f64 / 1e6
                )
            })
            .collect();
        assert!(p99.abs() < 1e6, "{name}: p99 of stamp - truth off by {} ms: {off:#?}", p99 / 1e6);
    }
    // Every exposure both sides recorded: the same sequence, the same integer stamp.
    let mut pairs = 0;
    for (key, (stamp, acquired)) in &left.truth {
        if let Some((right_stamp, right_acquired)) = right.truth.get(key) {
            assert_eq!(stamp, right_stamp, "sequence {key}: left and right stamps differ");
            assert_eq!(acquired, right_acquired, "sequence {key}: one exposure, one instant");
            pairs += 1;
        }
    }
    let left_stamps: Vec<u64> = left.images.iter().map(|(_, s)| *s).collect();
    let right_stamps: Vec<u64> = right.images.iter().map(|(_, s)| *s).collect();
    eprintln!(
        "{pairs} equal-stamp pairs; {} left and {} right images",
        left_stamps.len(),
        right_stamps.len()
    );
    assert!(pairs as f64 >= 0.98 * left.truth.len().min(right.truth.len()) as f64);
    assert_eq!(left_stamps, right_stamps, "the two image streams carry the same stamps");
}

#[test]
fn a_shared_trigger_pair_is_stamped_at_mid_exposure_with_equal_stamps() {
    let (cams, metadata) = record(&rig_config("shared_trigger", "jitter_us = 500"));
    check_synchronised(&cams, 0.0);
    for name in ["camera_left", "camera_right"] {
        let spec: serde_json::Value =
            serde_json::from_str(&metadata[&format!("device.{name}")]["spec"]).unwrap();
        assert_eq!(spec["sync"], "shared_trigger");
        assert_eq!(spec["synchronised"], true);
        let clock = &metadata[&format!("clock.{name}")];
        eprintln!("{name}: bounded share {}, model {}", clock["bounded_share"], clock["latency_model"]);
        assert_eq!(clock["latency_model"], "half exposure 5.000 ms + read-out 30.000 ms = 35.000 ms");
    }
}

#[test]
fn an_extra_delay_the_host_does_not_know_makes_stamps_that_late() {
    let (cams, _) = record(&rig_config("shared_trigger", "extra_delay_ms = 12.0"));
    check_synchronised(&cams, 12e6);
}

#[test]
fn a_side_by_side_camera_gives_two_views_of_one_exposure() {
    let config = rig_config("side_by_side", "");
    let (cams, metadata) = record(&config);
    check_synchronised(&cams, 0.0);
    let spec: serde_json::Value = serde_json::from_str(&metadata["device.camera_left"]["spec"]).unwrap();
    assert_eq!(spec["sync"], "side_by_side");
    assert_eq!(metadata["device.camera_left"]["model"], "emulated side-by-side stereo camera");
}

#[test]
fn a_free_running_pair_is_reported_as_such_and_still_stamped_right() {
    let (cams, metadata) = record(&rig_config("free_running", ""));
    for (name, cam) in &cams {
        let after = cam.images.iter().filter(|(log, stamp)| stamp > log).count();
        assert_eq!(after, 0, "{name}: {after} stamps after their log_time");
        let (median, p99, worst) = spread(errors(cam));
        eprintln!(
            "{name} (free running): median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            median / 1e6,
            p99 / 1e6,
            worst / 1e6
        );
        assert!(p99.abs() < 1e6);
        let spec: serde_json::Value =
            serde_json::from_str(&metadata[&format!("device.{name}")]["spec"]).unwrap();
        assert_eq!(spec["sync"], "free_running");
        assert_eq!(spec["synchronised"], false);
    }
}

/// The embedded default set (tracker, glove, force board, glasses, the stereo pair) with the
/// cameras' truth on: every device's thread and emulator loading the machine at once.
#[test]
fn the_default_set_under_load_stamps_its_cameras_right() {
    use graspdb::config::DeviceKind;
    let mut config = Config::embedded().unwrap();
    for d in &mut config.devices {
        if let DeviceKind::Camera(c) = &mut d.kind {
            c.emulator.truth = true;
        }
    }
    let (cams, _) = record(&config);
    check_synchronised(&cams, 0.0);
}
