//! `/api/v1/calibrations`: a run from correspondences is stored and listed; a glove range
//! run on the emulated glove is stored for its subject; bad input is a clear 4xx and stores
//! nothing.
#![allow(clippy::unwrap_used)]

mod api_common;

use api_common::{expect_error, scenario_and_subject, Server};
use graspdb::calibration::{generate_scenario, ScenarioParams};
use serde_json::json;

/// The emulator's rig: f = 700 px, 640×480, rectified, 9 cm baseline (OpenCV FileStorage).
const IDEAL_STEREO: &str = include_str!("fixtures/calibration/ideal_stereo.yaml");

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_is_stored_listed_and_bad_input_is_refused() {
    let server = Server::start().await;
    let scenario = generate_scenario(11, 15, &ScenarioParams::default()).unwrap();
    let mut csv = String::from("tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n");
    for i in 0..scenario.tracker.len() {
        let (p, l, r) = (scenario.tracker[i], scenario.left[i], scenario.right[i]);
        csv.push_str(&format!("{},{},{},{},{},{},{}\n", p.x, p.y, p.z, l.x, l.y, r.x, r.y));
    }

    // Dry run: 200, figures, nothing stored.
    let r = server
        .post(
            "/api/v1/calibrations",
            json!({"points_csv": csv, "stereo_yaml": IDEAL_STEREO, "dry_run": true}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let dry: serde_json::Value = r.json().await.unwrap();
    assert!(dry["calibration"].is_null());
    assert_eq!(dry["n_points"], 15);
    assert!(server.json("/api/v1/calibrations").await.as_array().unwrap().is_empty());

    // A real run: 201, stored as version 1 of the rig, the same numbers as the dry run.
    let r = server
        .post(
            "/api/v1/calibrations",
            json!({"points_csv": csv, "stereo_yaml": IDEAL_STEREO, "device": "stereo"}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let run: serde_json::Value = r.json().await.unwrap();
    assert_eq!(run["rotation"], dry["rotation"]);
    assert_eq!(run["error_vs_n"].as_array().unwrap().len(), 4);
    let id = run["calibration"]["id"].as_i64().unwrap();
    assert_eq!(run["calibration"]["version"], 1);
    let rotation: [[f64; 3]; 3] = serde_json::from_value(run["rotation"].clone()).unwrap();
    let r = nalgebra::Matrix3::from_fn(|i, j| rotation[i][j]);
    let angle = (((r.transpose() * scenario.truth.rotation).trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
    assert!(angle.to_degrees() < 0.6);

    let shown = server.json(&format!("/api/v1/calibrations/{id}")).await;
    assert_eq!(shown["kind"], "tracker_camera");
    assert_eq!(shown["params"]["camera_from_tracker"]["translation"], run["translation"]);
    let listed = server.json("/api/v1/calibrations?kind=tracker_camera").await;
    assert_eq!(listed.as_array().unwrap().len(), 1);
    assert!(server.json("/api/v1/calibrations?kind=glove_range").await.as_array().unwrap().is_empty());

    // Refusals, each with a clear message; nothing more is stored.
    let cases = [
        (json!({}), 422, "points_csv or session"),
        (json!({"points_csv": csv, "session": "abc"}), 422, "not both"),
        (json!({"points_csv": csv}), 422, "stereo"),
        (json!({"points_csv": "x,y\n1,2\n", "stereo_yaml": IDEAL_STEREO}), 422, "column"),
        (json!({"points_csv": csv, "stereo_yaml": "K1: [1, 2"}), 422, "stereo_yaml"),
        (json!({"points_csv": csv, "stereo_yaml": IDEAL_STEREO, "draws": 0}), 422, "draws"),
        (json!({"session": "nosuchsession"}), 404, "nosuchsession"),
        (json!({"session": "a b"}), 422, "session"),
    ];
    for (body, status, needle) in cases {
        let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
        let code = if status == 404 { "not_found" } else { "unprocessable" };
        let message = expect_error(r, status, code).await;
        assert!(message.to_lowercase().contains(needle), "{body}: {message}");
    }
    let r =
        server.post("/api/v1/calibrations", json!({"points_csv": csv, "nonsense": 1})).send().await.unwrap();
    assert!(r.status().is_client_error());
    assert_eq!(server.json("/api/v1/calibrations").await.as_array().unwrap().len(), 1);
    let r = server.get("/api/v1/calibrations/999999").send().await.unwrap();
    expect_error(r, 404, "not_found").await;
    server.stop().await;
}

/// `kind: glove_range` on the embedded config's emulated glove, as `graspdb calibrate glove`:
/// 201 with the stored row, in force for the subject; refused while a session holds the glove,
/// for a glove the config lacks, and with fields of the other kind.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_glove_range_run_is_stored_for_its_subject() {
    let server = Server::start().await;
    let body = json!({"kind": "glove_range", "subject": "s07", "duration_secs": 5});
    let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let run: serde_json::Value = r.json().await.unwrap();
    assert_eq!(run["kind"], "glove_range");
    assert_eq!(run["device"], "glove");
    assert_eq!(run["subject"], "s07");
    assert_eq!(run["version"], 1);
    assert!(run["inputs"]["samples"].as_u64().unwrap() > 75, "{run}");
    assert_eq!(run["inputs"]["duration_secs"], 5.0);
    let (min, max) = (run["params"]["min"].as_array().unwrap(), run["params"]["max"].as_array().unwrap());
    assert_eq!((min.len(), max.len()), (5, 5));
    for (lo, hi) in min.iter().zip(max) {
        assert!(hi.as_u64().unwrap() > lo.as_u64().unwrap(), "{run}");
    }
    let id = run["id"].as_i64().unwrap();
    let shown = server.json(&format!("/api/v1/calibrations/{id}")).await;
    assert_eq!((shown["kind"].clone(), shown["subject"].clone()), (json!("glove_range"), json!("s07")));
    assert_eq!(shown["params"], run["params"]);
    assert!(server.json("/api/v1/subjects").await.to_string().contains("s07"), "the subject is registered");

    // Refusals: nothing more is stored.
    let cases = [
        (json!({"kind": "glove_range"}), 422, "unprocessable", "subject"),
        (
            json!({"kind": "glove_range", "subject": "s07", "device": "liberty"}),
            422,
            "unprocessable",
            "glove5dt",
        ),
        (json!({"kind": "glove_range", "subject": "s07", "device": "nope"}), 422, "unprocessable", "nope"),
        (json!({"kind": "glove_range", "subject": "../x"}), 422, "unprocessable", "subject"),
        (
            json!({"kind": "glove_range", "subject": "s07", "duration_secs": 0}),
            422,
            "unprocessable",
            "duration_secs",
        ),
        (
            json!({"kind": "glove_range", "subject": "s07", "duration_secs": 1e9}),
            422,
            "unprocessable",
            "duration_secs",
        ),
        (json!({"kind": "glove_range", "subject": "s07", "session": "abc"}), 422, "unprocessable", "session"),
        (json!({"subject": "s07", "points_csv": "x"}), 422, "unprocessable", "glove_range"),
    ];
    for (body, status, code, needle) in cases {
        let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
        let message = expect_error(r, status, code).await;
        assert!(message.to_lowercase().contains(needle), "{body}: {message}");
    }

    let r = server
        .post("/api/v1/calibrations", json!({"kind": "gloves", "subject": "s07"}))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_client_error(), "{}", r.status());

    // While a session records the glove, a calibration of it is refused.
    scenario_and_subject(&server, "demo", "s01").await;
    let r =
        server.post("/api/v1/sessions", json!({"scenario": "demo", "subject": "s01"})).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let session = r.json::<serde_json::Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
    let message = expect_error(r, 409, "device_busy").await;
    assert!(message.contains("glove") && message.contains(&session), "{message}");
    let r = server.post(&format!("/api/v1/sessions/{session}/stop"), json!({})).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let listed = server.json("/api/v1/calibrations?kind=glove_range").await;
    assert_eq!(listed.as_array().unwrap().len(), 1);
    server.stop().await;
}

/// A glove calibration takes the glove through the supervisor: a session start that needs
/// the glove while it runs is refused (409 `device_busy`), and succeeds once it ended.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_start_during_a_glove_calibration_is_refused() {
    let server = Server::start().await;
    scenario_and_subject(&server, "demo", "s01").await;
    let body = json!({"kind": "glove_range", "subject": "s07", "duration_secs": 5});
    let calibration = tokio::spawn(server.post("/api/v1/calibrations", body.clone()).send());
    // The calibration streams for 5 s; its request reaches the handler well within 1 s.
    tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    assert!(!calibration.is_finished(), "the calibration ended early");
    let session = json!({"scenario": "demo", "subject": "s01"});
    let r = server.post("/api/v1/sessions", session.clone()).send().await.unwrap();
    let message = expect_error(r, 409, "device_busy").await;
    assert!(message.contains("glove") && message.contains("glove calibration"), "{message}");
    let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
    let message = expect_error(r, 409, "device_busy").await;
    assert!(message.contains("being calibrated"), "{message}");

    let r = calibration.await.unwrap().unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let r = server.post("/api/v1/sessions", session).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let id = r.json::<serde_json::Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let r = server.post(&format!("/api/v1/sessions/{id}/stop"), json!({})).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert_eq!(server.json("/api/v1/calibrations?kind=glove_range").await.as_array().unwrap().len(), 1);
    server.stop().await;
}
