//! The whole sensor set and device faults, against the emulators: each fault injected
//! while recording, the session still `complete`, the gap recorded in the MCAP and catalog.
#![allow(clippy::unwrap_used)] // the helpers below unwrap like the #[test] functions do

mod common;

use common::emulated::{emulated, index_and_object_tracker};
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::{Catalog, SessionState, StreamStats};
use graspdb::config::Config;
use graspdb::encoding::{CompressedImage, Event, ForceSample, Gaze, GloveSample, JointState};
use graspdb::paths::DataDir;

fn tracker() -> String {
    index_and_object_tracker("tracker")
}

fn config(extra: &str, recorder: &str) -> Config {
    Config::parse(&format!("{recorder}\n{}\n{extra}", tracker()), "test").unwrap()
}

fn record(
    config: &Config,
    subject: &str,
    during: impl FnOnce(&capture::ActiveSession),
) -> (DataDir, capture::SessionReport, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let request = SessionRequest { scenario: "faults".into(), subject: subject.into(), ..Default::default() };
    let session = capture::start(&data, config, &request).unwrap();
    during(&session);
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    (data, report, dir)
}

fn stream<'a>(report: &'a capture::SessionReport, topic: &str) -> &'a StreamStats {
    report.streams.iter().find(|s| s.topic == topic).unwrap_or_else(|| panic!("no {topic}"))
}

fn gap_events(report: &capture::SessionReport, device: &str) -> Vec<serde_json::Value> {
    let (messages, _) = archive::read_messages(&report.file, Some(&["/events"])).unwrap();
    messages
        .iter()
        .map(|m| Event::decode(&m.data).unwrap())
        .filter(|e| e.kind == "gap" && e.device == device)
        .map(|e| {
            assert!(e.end_ns >= e.start_ns);
            serde_json::from_str(&e.detail).unwrap()
        })
        .collect()
}

#[test]
fn the_default_set_records_every_sensor_and_every_message_decodes() {
    let config = Config::embedded().unwrap();
    let (_, report, _dir) = record(&config, "s01", |_| std::thread::sleep(Duration::from_secs(3)));
    let secs = report.duration_secs;
    for (topic, nominal) in [
        ("/tf", 240.0),
        ("/glove/joints", 75.0),
        ("/force/forces", 100.0),
        ("/gaze/gaze", 50.0),
        ("/camera_left/image", 30.0),
        ("/camera_right/image", 30.0),
    ] {
        let s = stream(&report, topic);
        // Lenient here (debug build, shared cores); CI checks 60 s within 1 % in release.
        assert!(s.messages as f64 >= 0.8 * nominal * (secs - 1.0), "{topic}: {} in {secs:.1} s", s.messages);
        assert_eq!(s.drops, 0, "{topic}");
    }
    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());
    let mut jpegs = 0;
    for m in &messages {
        match m.schema_name.as_str() {
            "sensor_msgs/msg/JointState" => {
                let j = JointState::decode(&m.data).unwrap();
                assert_eq!(j.name.len(), 5);
                assert!(j.position.iter().all(|p| (0.0..=1.0).contains(p)));
            }
            "graspdb_msgs/msg/GloveSample" => {
                GloveSample::decode(&m.data).unwrap();
            }
            "graspdb_msgs/msg/ForceSample" => {
                let f = ForceSample::decode(&m.data).unwrap();
                assert_eq!(f.counts.len(), 4);
                assert_eq!(f.force_n.len(), 4);
            }
            "graspdb_msgs/msg/Gaze" => {
                let g = Gaze::decode(&m.data).unwrap();
                assert!(!g.valid || (0.0..=1.0).contains(&g.x));
            }
            "sensor_msgs/msg/CompressedImage" if jpegs < 4 => {
                let img = CompressedImage::decode(&m.data).unwrap();
                assert_eq!(img.format, "jpeg");
                let decoded =
                    image::load_from_memory_with_format(&img.data, image::ImageFormat::Jpeg).unwrap();
                assert_eq!((decoded.width(), decoded.height()), (640, 480));
                jpegs += 1;
            }
            _ => {}
        }
    }
    assert_eq!(jpegs, 4);
    assert!(report.cpu.recorder_secs > 0.0);
}

#[test]
fn glove_unplug_and_replug_is_a_gap_and_the_session_goes_on() {
    let config = config(&emulated("glove", "glove5dt", ""), "");
    let (data, report, _dir) = record(&config, "s02", |s| {
        let faults = s.emulator_faults("glove").expect("emulated glove");
        std::thread::sleep(Duration::from_millis(1200));
        faults.unplug().unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        faults.replug().unwrap();
        std::thread::sleep(Duration::from_millis(2500));
    });
    let gaps = gap_events(&report, "glove");
    assert!(!gaps.is_empty(), "no gap recorded");
    assert!(gaps.iter().any(|g| g["cause"] == "disconnected"), "{gaps:?}");
    assert!(stream(&report, "/glove/joints").gaps >= 1);
    // Data came back after the replug: the last glove sample is near the end.
    let joints = stream(&report, "/glove/joints");
    let tf = stream(&report, "/tf");
    assert!(
        tf.last_log_ns.unwrap().abs_diff(joints.last_log_ns.unwrap()) < 500_000_000,
        "glove did not resume"
    );
    // The tracker was not disturbed.
    assert_eq!(tf.gaps, 0);
    let catalog = Catalog::open(&data.catalog()).unwrap();
    let events = catalog.session_events(&report.session).unwrap();
    assert!(events.iter().any(|e| e.kind == "gap" && e.device == "glove"));
}

#[test]
fn force_board_stall_is_a_gap_then_data_resumes() {
    let config =
        config(&emulated("force", "forceboard", "channels = [{ name = \"a\" }, { name = \"b\" }]"), "");
    let (_, report, _dir) = record(&config, "s03", |s| {
        let faults = s.emulator_faults("force").expect("emulated force board");
        std::thread::sleep(Duration::from_millis(1000));
        faults.stall(Duration::from_millis(400));
        std::thread::sleep(Duration::from_millis(1500));
    });
    let gaps = gap_events(&report, "force");
    assert!(gaps.iter().any(|g| g["cause"] == "stall"), "{gaps:?}");
    let forces = stream(&report, "/force/forces");
    assert!(forces.gaps >= 1);
    assert!(forces.messages > 150, "{}", forces.messages);
}

#[test]
fn garbage_and_corrupt_frames_are_counted_and_valid_frames_survive() {
    let config = config("", "");
    let (_, report, _dir) = record(&config, "s04", |s| {
        let faults = s.emulator_faults("tracker").expect("emulated tracker");
        std::thread::sleep(Duration::from_millis(800));
        for _ in 0..5 {
            faults.inject_garbage(b"\x00\xffLY\x07garbage!!\r\n".to_vec());
            faults.corrupt_next(2);
            std::thread::sleep(Duration::from_millis(200));
        }
        std::thread::sleep(Duration::from_millis(500));
    });
    let tf = stream(&report, "/tf");
    assert!(tf.decode_errors >= 5, "decode errors {}", tf.decode_errors);
    // Corrupted frames are lost (10 samples at most); everything else arrives.
    let expected = 240.0 * (report.duration_secs - 0.3);
    assert!(tf.messages as f64 >= 0.9 * expected, "{} of ~{expected:.0}", tf.messages);
}

#[test]
fn a_slow_writer_drops_counted_samples_with_bounded_memory() {
    // A queue of 2 cannot hold one Liberty read's raw + tf samples and the glove's:
    // drops must be counted, the session must still complete.
    let config = config(&emulated("glove", "glove5dt", ""), "[recorder]\nqueue_capacity = 1\n");
    let (_, report, _dir) = record(&config, "s05", |_| std::thread::sleep(Duration::from_secs(2)));
    let drops: u64 = report.streams.iter().map(|s| s.drops).sum();
    assert!(drops > 0, "expected counted drops with a one-sample queue");
    let tf = stream(&report, "/tf");
    assert!(tf.messages > 0);
}

#[test]
fn glove_range_calibration_is_stored_and_applied_at_record_time() {
    let dir = tempfile::tempdir().unwrap();
    let cal = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "calibrate", "glove", "--subject", "s07", "--duration", "5s"],
    ));
    assert_eq!(cal["kind"], "glove_range");
    assert_eq!(cal["subject"], "s07");
    let min: [u8; 5] = serde_json::from_value(cal["params"]["min"].clone()).unwrap();
    let max: [u8; 5] = serde_json::from_value(cal["params"]["max"].clone()).unwrap();
    assert!(min.iter().zip(max).all(|(a, b)| b > *a + 16));

    let cfg = dir.path().join("glove.toml");
    std::fs::write(&cfg, format!("{}\n{}", tracker(), emulated("glove", "glove5dt", ""))).unwrap();
    let rec = common::json_of(&common::graspdb(
        dir.path(),
        &[
            "--json",
            "--config",
            cfg.to_str().unwrap(),
            "record",
            "--scenario",
            "g",
            "--subject",
            "s07",
            "--duration",
            "2s",
        ],
    ));
    let file = std::path::PathBuf::from(rec["file"].as_str().unwrap());
    let (messages, _) = archive::read_messages(&file, Some(&["/glove/sample"])).unwrap();
    assert!(!messages.is_empty());
    for m in &messages {
        let s = GloveSample::decode(&m.data).unwrap();
        assert!(s.calibrated);
        assert_eq!((s.range_min, s.range_max), (min, max));
    }
    let summary = archive::scan(&file).unwrap();
    assert!(summary.metadata.iter().any(|(n, _)| n == "calibration.glove_range.glove"));
}
