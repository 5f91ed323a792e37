//! Tracker-camera calibration end to end: CSV + stereo YAML in, or a recorded wand session, a
//! stored versioned calibration out (`workflows::tracker_camera`), put in force for the next
//! session the binary records (/tf_static + metadata), and drawn by `workflows::projection`.
//! Through the binary: recording, and the exit codes and messages of `calibrate`.

#![allow(clippy::unwrap_used)]

mod common;

use graspdb::archive;
use graspdb::archive::calibration::SessionCalibrationOptions;
use graspdb::calibration::session::SessionCalibrationParams;
use graspdb::calibration::{generate_scenario, ScenarioParams};
use graspdb::catalog::Catalog;
use graspdb::encoding::TfMessage;
use graspdb::paths::DataDir;
use graspdb::workflows::projection::{project, ProjectionRequest};
use graspdb::workflows::tracker_camera::{tracker_camera, Input, Outcome, Request};

/// `calibrate tracker-camera`'s defaults for `input`.
fn request(input: Input, stereo: Option<&str>, draws: usize) -> Request {
    Request {
        input,
        stereo: stereo.map(|y| (y.to_string(), "stereo.yaml".to_string())),
        device: "stereo".into(),
        ransac_threshold_m: None,
        refine_pose: true,
        error_vs_n: vec![7, 10, 13, 15],
        draws,
        seed: 1,
        dry_run: false,
    }
}

fn calibrate(dir: &std::path::Path, req: &Request) -> Outcome {
    let data = DataDir::create(dir).unwrap();
    let mut catalog = Catalog::open(&data.catalog()).unwrap();
    tracker_camera(&data, &mut catalog, req).unwrap()
}

fn calibrations(dir: &std::path::Path) -> Vec<graspdb::catalog::Calibration> {
    Catalog::open(&DataDir::create(dir).unwrap().catalog()).unwrap().list_calibrations(None).unwrap()
}

/// The emulator's rig: f = 700 px, 640×480, rectified, 9 cm baseline (OpenCV FileStorage).
const IDEAL_STEREO: &str = include_str!("fixtures/calibration/ideal_stereo.yaml");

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
    let req = request(Input::Csv { text: csv, source: "points.csv".into() }, Some(IDEAL_STEREO), 50);
    let out = calibrate(dir.path(), &req);
    let (rotation, translation) = (out.result.rotation, out.result.translation);
    assert!(rotation_error_deg(&rotation, &scenario.truth.rotation) < 0.6);
    let dt = nalgebra::Vector3::from(translation) - scenario.truth.translation;
    assert!(dt.norm() < 0.010, "translation off by {} m", dt.norm());
    assert_eq!(out.result.n_points, 15);
    assert!(out.result.mean_error_px < 2.0);
    assert_eq!(out.result.error_vs_n.len(), 4);
    assert_eq!(out.calibration.as_ref().map(|c| c.version), Some(1));

    // A second run is version 2; the list shows both.
    assert_eq!(calibrate(dir.path(), &req).calibration.map(|c| c.version), Some(2));
    let list = calibrations(dir.path());
    assert_eq!(list.len(), 2);
    assert_eq!(list[0].version, 2);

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
    let stored: [f64; 3] =
        serde_json::from_value(params["camera_from_tracker"]["translation"].clone()).unwrap();
    for (a, b) in stored.iter().zip(translation) {
        assert!((a - b).abs() < 1e-12, "stored {stored:?}, computed {translation:?}");
    }
    let (msgs, _) = archive::read_messages(&file, Some(&["/tf_static"])).unwrap();
    assert_eq!(msgs.len(), 1);
    // tf2's tree: tracker -> camera_left (the camera's pose: camera_from_tracker inverted)
    // -> camera_right (the rig's stereo extrinsics inverted), each camera once.
    let tf = TfMessage::decode(&msgs[0].data).unwrap();
    let edges: Vec<(&str, &str)> =
        tf.transforms.iter().map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str())).collect();
    assert_eq!(edges, [("tracker", "camera_left"), ("camera_left", "camera_right")]);
    let rotation = nalgebra::Matrix3::from_row_slice(&rotation.concat());
    let camera_in_tracker = -(rotation.transpose() * nalgebra::Vector3::from(translation));
    for (a, b) in tf.transforms[0].translation_m.iter().zip(camera_in_tracker.iter()) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {camera_in_tracker:?}", tf.transforms[0].translation_m);
    }
    let rig: graspdb::calibration::StereoRig = serde_json::from_value(params["stereo"].clone()).unwrap();
    let right_in_left = -(rig.right_from_left.rotation.transpose() * rig.right_from_left.translation);
    for (a, b) in tf.transforms[1].translation_m.iter().zip(right_in_left.iter()) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {right_in_left:?}", tf.transforms[1].translation_m);
    }
    assert!(rig.baseline() > 0.01, "a real baseline: {}", rig.baseline());
    // The images' frame ids are the frames of the tree.
    let (infos, _) = archive::read_messages(&file, Some(&["/camera_right/camera_info"])).unwrap();
    let info = graspdb::encoding::CameraInfo::decode(&infos[0].data).unwrap();
    assert_eq!(info.header.frame_id, "camera_right");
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

/// The end-to-end check: a recorded calibration session of the emulated stereo pair
/// and tracker (the taped `object` station held still at 18 positions) gives back the
/// emulator's true camera_from_tracker; the calibration is then in force for the next
/// session (its CameraInfo and /tf_static), and `calibrate project` draws that session with
/// the marker where the calibration says.
#[test]
fn a_recorded_wand_session_recovers_the_emulators_transform() {
    use firmware_host::camera::pinhole::default_camera_from_tracker;
    let dir = tempfile::tempdir().unwrap();
    let rec = common::record_wand(dir.path(), None, 18, 24);
    let session = rec["session"].as_str().unwrap().to_string();
    let input = Input::Session {
        id: session,
        options: SessionCalibrationOptions {
            station: "object".into(),
            params: SessionCalibrationParams {
                still_speed_m_s: 0.01,
                min_still_s: 0.3,
                ..Default::default()
            },
            ..Default::default()
        },
    };
    // 200 subsets per N (default 50) so the AE-vs-N means are steady enough to compare.
    let out = calibrate(dir.path(), &request(input, None, 200));
    let truth = default_camera_from_tracker();
    let true_rotation = nalgebra::Matrix3::from_fn(|i, j| truth.rotation[i][j]);
    let (rotation, translation) = (out.result.rotation, out.result.translation);
    let rot_err = rotation_error_deg(&rotation, &true_rotation);
    let t_err = (nalgebra::Vector3::from(translation) - nalgebra::Vector3::from(truth.translation)).norm();
    eprintln!(
        "emulator calibration: rotation error {rot_err:.4} deg, translation error {:.3} mm",
        t_err * 1e3
    );
    assert!(rot_err < 0.6, "rotation off by {rot_err} deg");
    assert!(t_err < 0.010, "translation off by {t_err} m");
    let sc = out.session.as_ref().expect("the session's still positions");
    let used = out.result.n_points;
    assert!(sc.stills.len() >= 16 && used >= 16, "{} stills, {used} used", sc.stills.len());
    assert!(out.result.mean_error_px < 1.0, "{}", out.result.mean_error_px);
    assert!(out.stereo_source.contains("CameraInfo"), "{}", out.stereo_source);
    // AE against N falls with N, as in the reference work.
    let ae: Vec<f64> = out.result.error_vs_n.iter().map(|r| r.mean_px).collect();
    eprintln!("AE vs N: {ae:?}");
    assert_eq!(ae.len(), 4);
    assert!(ae.windows(2).all(|w| w[1] < w[0]), "AE does not fall with N: {ae:?}");
    let cal_id = out.calibration.as_ref().unwrap().id;

    // The next session records it: CameraInfo from the calibration, /tf_static.
    let next = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "record", "--scenario", "reach", "--subject", "s01", "--duration", "3s"],
    ));
    let file = std::path::PathBuf::from(next["file"].as_str().unwrap());
    let (tf, _) = archive::read_messages(&file, Some(&["/tf_static"])).unwrap();
    assert_eq!(tf.len(), 1);
    let summary = archive::scan(&file).unwrap();
    for cam in ["device.camera_left", "device.camera_right"] {
        let spec =
            summary.metadata.iter().find(|(n, _)| n == cam).map(|(_, m)| m["spec"].clone()).expect(cam);
        let spec: serde_json::Value = serde_json::from_str(&spec).unwrap();
        assert_eq!(spec["camera_info"]["source"]["calibration"], cal_id, "{cam}: {spec}");
    }

    // The overlay: the detected marker sits where the calibration projects the object station.
    let png = dir.path().join("overlay.png");
    let next_id = next["session"].as_str().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let req = ProjectionRequest {
        session: next_id.to_string(),
        calibration: None,
        camera: None,
        time_s: None,
        station: "object".into(),
        out: Some(png.clone()),
    };
    let proj = project(&data, &Catalog::open(&data.catalog()).unwrap(), &req).unwrap();
    assert_eq!(proj.calibration, cal_id);
    let err = proj.marker_error_px.expect("marker detected and projected");
    assert!(err < 2.0, "marker {err} px from its projection");
    assert_eq!(proj.stations.len(), 6);
    assert_eq!(proj.png, png.display().to_string());
    // the binary prints the same document on stdout
    let printed = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "calibrate", "project", next_id, "--out", png.to_str().unwrap()],
    ));
    assert_eq!(printed["calibration"], cal_id);
    // serde_json's default float parser may miss the last bit of a printed f64
    let printed_err = printed["marker_error_px"].as_f64().unwrap();
    assert!((printed_err - err).abs() <= 1e-12 * err.abs().max(1.0), "{printed_err} vs {err}");
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (640, 480));

    // A reach session is no calibration session: one still position, a clear error.
    let before = serde_json::to_value(calibrations(dir.path())).unwrap();
    let bad = common::graspdb(dir.path(), &["calibrate", "tracker-camera", "--session", next_id]);
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr).to_lowercase();
    assert!(err.contains("3") && err.contains("point"), "{err}");
    let after = serde_json::to_value(calibrations(dir.path())).unwrap();
    assert_eq!(before, after, "nothing stored");
}

/// `calibrate glove` with a glove the config lacks: exit code 1, the device named, nothing stored.
#[test]
fn a_glove_the_config_lacks_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::graspdb(dir.path(), &["calibrate", "glove", "--subject", "s01", "--device", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no glove5dt device nope in the config"), "{err}");
    assert!(out.stdout.is_empty());
    assert!(calibrations(dir.path()).is_empty());
}
