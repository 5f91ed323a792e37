//! Open / closed hand through `graspdb recognize posture` on the box's own calibrated
//! sessions: a wand session calibrates the cameras, a model is trained with `train
//! hand-state` on one reach session, and `recognize posture` runs it on another (`scene`
//! segmentation: the session's background, the hand located by the tracker's fingertips
//! through the calibration, never the emulator's truth). Scored against that truth.

#![allow(clippy::unwrap_used)]

mod common;

use serde_json::Value;

fn record(dir: &std::path::Path, subject: &str, secs: u32) -> String {
    let d = format!("{secs}s");
    let v = common::json_of(&common::graspdb(
        dir,
        &["--json", "record", "--scenario", "reach", "--subject", subject, "--duration", &d],
    ));
    v["session"].as_str().unwrap().to_string()
}

#[test]
fn recognize_posture_finds_the_hand_state_by_the_tracker() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cal = common::record_wand(dir, None, 8, 10)["session"].as_str().unwrap().to_string();
    let calibrated =
        common::json_of(&common::graspdb(dir, &["--json", "calibrate", "tracker-camera", "--session", &cal]));
    let calibration = calibrated["calibration"]["id"].as_i64().unwrap();
    let a = record(dir, "s01", 14);
    let b = record(dir, "s02", 12);

    let t = common::json_of(&common::graspdb(dir, &["--json", "train", "hand-state", "--session", &a]));
    let model = t["model"].as_i64().unwrap().to_string();
    let guide = t["sessions"][0]["guide"].as_str().unwrap();
    assert!(guide.starts_with("tracker fingertips through calibration"), "{guide}");

    let plot = dir.join("class_over_time.svg");
    let overlays = dir.join("overlays");
    let r = common::json_of(&common::graspdb(
        dir,
        &[
            "--json",
            "recognize",
            "posture",
            &b,
            "--model",
            &model,
            "--every",
            "4",
            "--plot",
            plot.to_str().unwrap(),
            "--overlay-dir",
            overlays.to_str().unwrap(),
        ],
    ));
    assert_eq!(r["segmentation"], "scene");
    assert_eq!(r["skin_model"], Value::Null, "a scene model needs no skin model");
    let located = r["result"]["scene"]["guide"].as_str().unwrap();
    assert!(located.starts_with("tracker fingertips through calibration"), "{located}");
    let truth = &r["truth"];
    let in_view = truth["frames_in_view"].as_u64().unwrap();
    let accuracy = truth["scores"]["all"]["accuracy"].as_f64().unwrap();
    assert!(in_view >= 100, "{in_view} frames in view: {truth}");
    // A floor for a 14 s training session (0.82 with it when this was written): above always
    // saying the more frequent class. The figure is measured on 60 s sessions (README).
    let confusion = &truth["scores"]["confusion"];
    let count = |t: usize, p: usize| confusion[t][p].as_f64().unwrap();
    let majority = (count(0, 0) + count(0, 1)).max(count(1, 0) + count(1, 1)) / in_view as f64;
    assert!(
        accuracy >= 0.75 && accuracy >= majority + 0.05,
        "open/closed {accuracy} of {in_view} frames (majority class {majority}): {truth}"
    );
    for approach in ["top", "side"] {
        assert!(truth["scores"][approach]["frames"].as_u64().unwrap() > 0, "no {approach} frames: {truth}");
    }
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains(">truth<") && svg.contains(">glove<") && svg.contains(">predicted<"));
    assert!(!svg.contains(">skin only<"), "a recognition has no baseline lane");
    let pngs = std::fs::read_dir(&overlays).unwrap().count();
    assert!(pngs > 0);
    let derived = r["derived"]["path"].as_str().unwrap();
    assert!(dir.join(derived).is_file(), "{derived}");

    // Without a calibration in force for the session, the method says how it located the hand.
    let out = common::graspdb(dir, &["calibrations", "invalidate", &calibration.to_string()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let c = record(dir, "s03", 4);
    let u = common::json_of(&common::graspdb(
        dir,
        &["--json", "recognize", "posture", &c, "--model", &model, "--every", "10", "--no-derived"],
    ));
    let located = u["result"]["scene"]["guide"].as_str().unwrap();
    assert!(located.starts_with("none (no tracker_camera calibration in force)"), "{located}");
}
