//! Session labels follow one rule wherever they enter (`record --label`, `import trajectory
//! --label`, `POST /api/v1/sessions`): keys are identifiers, values one line of at most 200
//! characters without control characters, at most 32 labels.
#![allow(clippy::unwrap_used)]

mod api_common;
mod common;

use std::path::Path;

use serde_json::json;

/// `KEY=VALUE` arguments no entry point may take, and why.
fn refused() -> Vec<(String, &'static str)> {
    vec![
        ("note=a\rb".into(), "carriage return"),
        ("note=a\nb".into(), "line feed"),
        ("note=a\tb".into(), "tab"),
        ("note=bell\u{7}".into(), "BEL"),
        ("note=a\u{85}b".into(), "NEL"),
        ("note=a\u{2028}b".into(), "line separator"),
        ("note=a\u{2029}b".into(), "paragraph separator"),
        ("note=abc\u{202e}cba".into(), "right-to-left override"),
        ("note=".into(), "empty value"),
        ("=x".into(), "empty key"),
        ("bad key=x".into(), "space in the key"),
        ("-x=y".into(), "key starting with -"),
        (format!("{}=x", "k".repeat(65)), "key of 65 characters"),
        (format!("note={}", "v".repeat(201)), "value of 201 characters"),
    ]
}

fn sessions(dir: &Path) -> Vec<serde_json::Value> {
    let list = common::json_of(&common::graspdb(dir, &["--json", "sessions", "list"]));
    list.as_array().unwrap().clone()
}

fn write_reach_csv(path: &Path) {
    let mut text = String::from("t_s,thumb_x,thumb_y,thumb_z,object_x,object_y,object_z\n");
    for i in 0..50 {
        text.push_str(&format!(
            "{:.2},{:.3},0.1,0.2,0.5,0.0,0.0\n",
            0.01 * f64::from(i),
            0.01 * f64::from(i)
        ));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn the_cli_refuses_bad_labels_before_recording_or_importing() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("reach.csv");
    write_reach_csv(&csv);
    let csv = csv.to_str().unwrap();
    // `--label=VALUE`, so that a value starting with `-` is not taken for an option.
    let record = |label: &str| {
        let label = format!("--label={label}");
        common::graspdb(
            dir.path(),
            &["record", "--scenario", "demo", "--subject", "s01", &label, "--duration", "1s"],
        )
    };
    let import = |labels: &[&str]| {
        let labels: Vec<String> = labels.iter().map(|l| format!("--label={l}")).collect();
        let mut args = vec!["import", "trajectory", csv, "--scenario", "demo", "--subject", "s01"];
        args.extend(labels.iter().map(String::as_str));
        common::graspdb(dir.path(), &args)
    };
    for (label, why) in refused() {
        for (what, out) in [("record", record(&label)), ("import", import(&[&label]))] {
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{what} --label {label:?} ({why}): {stderr}");
            assert!(stderr.contains("label"), "{what} {why}: {stderr}");
        }
    }
    // More than 32 labels, and a key given twice.
    let many: Vec<String> = (0..33).map(|i| format!("k{i}=v")).collect();
    let many: Vec<&str> = many.iter().map(String::as_str).collect();
    let out = import(&many);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("at most 32 labels"), "{stderr}");
    let out = import(&["grasp=top", "grasp=side"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(sessions(dir.path()).is_empty(), "a refused label left a session behind");

    // What the rule allows is kept as given: spaces, punctuation, non-ASCII letters, 200
    // characters, 32 labels.
    let long = format!("long={}", "é".repeat(200));
    let mut fine: Vec<String> = vec!["note=power grip, left hand".into(), "lab:site=Zürich".into(), long];
    fine.extend((0..29).map(|i| format!("k{i}=v{i}")));
    let fine_refs: Vec<&str> = fine.iter().map(String::as_str).collect();
    let out = import(&fine_refs);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let listed = sessions(dir.path());
    assert_eq!(listed.len(), 1);
    let labels = listed[0]["labels"].as_object().unwrap();
    assert_eq!(labels.len(), 32);
    assert_eq!(labels["note"], "power grip, left hand");
    assert_eq!(labels["lab:site"], "Zürich");
    assert_eq!(labels["long"].as_str().unwrap().chars().count(), 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_refuses_bad_labels_with_422() {
    let s = api_common::Server::start().await;
    api_common::scenario_and_subject(&s, "mug-top", "s01").await;
    for (label, why) in refused() {
        let (k, v) = label.split_once('=').unwrap();
        let body = json!({"scenario": "mug-top", "subject": "s01", "labels": {k: v}, "duration_secs": 1});
        let r = s.post("/api/v1/sessions", body).send().await.unwrap();
        let message = api_common::expect_error(r, 422, "unprocessable").await;
        assert!(message.contains("label"), "{why}: {message}");
    }
    let many: serde_json::Map<String, serde_json::Value> =
        (0..33).map(|i| (format!("k{i}"), json!("v"))).collect();
    let body = json!({"scenario": "mug-top", "subject": "s01", "labels": many, "duration_secs": 1});
    let r = s.post("/api/v1/sessions", body).send().await.unwrap();
    let message = api_common::expect_error(r, 422, "unprocessable").await;
    assert!(message.contains("at most 32 labels"), "{message}");
    // The list filter takes the same rule (a bad filter is a 400).
    let r = s.get("/api/v1/sessions?label=note%3Da%E2%80%A8b").send().await.unwrap();
    api_common::expect_error(r, 400, "bad_request").await;
    let page = s.json("/api/v1/sessions").await;
    assert!(page["items"].as_array().unwrap().is_empty(), "a refused label started a session");
    s.stop().await;
}
