//! `graspdb calibrate tracker-camera` end to end: CSV + stereo YAML in, a stored versioned
//! calibration out, put in force for the next session (/tf_static + metadata).

mod common;

use graspdb::archive;
use graspdb::calibration::{generate_scenario, ScenarioParams};
use graspdb::encoding::TfMessage;

const IDEAL_STEREO: &str = "%YAML:1.0
---
image_width: 640
image_height: 480
K1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 700., 0., 320., 0., 700., 240., 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
K2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 700., 0., 320., 0., 700., 240., 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.09, 0., 0. ]
";

fn rotation_error_deg(a: &[[f64; 3]; 3], b: &nalgebra::Matrix3<f64>) -> f64 {
    let a = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let d = a.transpose() * b;
    (((d.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos().to_degrees()
}

#[test]
fn csv_calibration_is_stored_and_put_in_force() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = generate_scenario(5, 15, &ScenarioParams::default()).unwrap();
    let mut csv = String::from("tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n");
    for i in 0..scenario.tracker.len() {
        let (p, l, r) = (scenario.tracker[i], scenario.left[i], scenario.right[i]);
        csv.push_str(&format!("{},{},{},{},{},{},{}\n", p.x, p.y, p.z, l.x, l.y, r.x, r.y));
    }
    let points = dir.path().join("points.csv");
    let stereo = dir.path().join("stereo.yaml");
    std::fs::write(&points, &csv).unwrap();
    std::fs::write(&stereo, IDEAL_STEREO).unwrap();
    let (p, s) = (points.to_str().unwrap(), stereo.to_str().unwrap());

    let out = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "calibrate", "tracker-camera", "--points", p, "--stereo", s],
    ));
    let rotation: [[f64; 3]; 3] = serde_json::from_value(out["rotation"].clone()).unwrap();
    let translation: [f64; 3] = serde_json::from_value(out["translation"].clone()).unwrap();
    assert!(rotation_error_deg(&rotation, &scenario.truth.rotation) < 0.6);
    let dt = nalgebra::Vector3::from(translation) - scenario.truth.translation;
    assert!(dt.norm() < 0.010, "translation off by {} m", dt.norm());
    assert_eq!(out["n_points"], 15);
    assert!(out["mean_error_px"].as_f64().unwrap() < 2.0);
    let table = out["error_vs_n"].as_array().unwrap();
    assert_eq!(table.len(), 4);
    assert_eq!(out["calibration"]["version"], 1);

    // A second run is version 2; the list shows both.
    common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "calibrate", "tracker-camera", "--points", p, "--stereo", s],
    ));
    let list = common::json_of(&common::graspdb(dir.path(), &["--json", "calibrations", "list"]));
    assert_eq!(list.as_array().unwrap().len(), 2);
    assert_eq!(list[0]["version"], 2);

    // The next session records the calibration in force.
    let rec = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "record", "--scenario", "cal", "--subject", "s01", "--duration", "1s"],
    ));
    let file = std::path::PathBuf::from(rec["file"].as_str().unwrap());
    let summary = archive::scan(&file).unwrap();
    let meta = summary
        .metadata
        .iter()
        .find(|(n, _)| n == "calibration.tracker_camera.stereo")
        .expect("calibration metadata record");
    assert_eq!(meta.1["version"], "2");
    let params: serde_json::Value = serde_json::from_str(&meta.1["params"]).unwrap();
    assert_eq!(params["camera_from_tracker"]["translation"], out["translation"]);
    let (msgs, _) = archive::read_messages(&file, Some(&["/tf_static"])).unwrap();
    assert_eq!(msgs.len(), 1);
    let tf = TfMessage::decode(&msgs[0].data).unwrap();
    assert_eq!(tf.transforms[0].header.frame_id, "stereo");
    assert_eq!(tf.transforms[0].child_frame_id, "tracker");
    for (a, b) in tf.transforms[0].translation_m.iter().zip(translation) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn degenerate_input_is_a_clear_error_and_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let stereo = dir.path().join("stereo.yaml");
    std::fs::write(&stereo, IDEAL_STEREO).unwrap();
    let cases = [
        ("two.csv", "tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z\n0,0,0,0,0,1\n1,0,0,1,0,1\n", "3"),
        (
            "collinear.csv",
            "tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z\n0,0,0,0,0,1\n0.1,0,0,0.1,0,1\n0.2,0,0,0.2,0,1\n0.3,0,0,0.3,0,1\n",
            "collinear",
        ),
        ("nan.csv", "tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z\n0,0,0,0,0,1\n1,0,NaN,1,0,1\n0,1,0,0,1,1\n1,1,1,1,1,2\n", "non-finite"),
        ("header.csv", "x,y\n1,2\n", "column"),
    ];
    for (name, text, expect) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let out = common::graspdb(
            dir.path(),
            &[
                "calibrate",
                "tracker-camera",
                "--points",
                path.to_str().unwrap(),
                "--stereo",
                stereo.to_str().unwrap(),
            ],
        );
        assert_eq!(out.status.code(), Some(1), "{name}");
        let err = String::from_utf8_lossy(&out.stderr).to_lowercase();
        assert!(err.contains(expect), "{name}: {err}");
    }
    let list = common::json_of(&common::graspdb(dir.path(), &["--json", "calibrations", "list"]));
    assert!(list.as_array().unwrap().is_empty());
}
