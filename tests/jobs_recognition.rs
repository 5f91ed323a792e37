//! The `posture` and `trajectory` job kinds on sessions recorded from the default emulated
//! devices (stereo cameras + tracker): models trained through the binary, jobs queued through
//! the catalog and run by the job `Runner`, results read back from the catalog.
#![allow(clippy::unwrap_used)]

mod common;

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{graspdb, json_of};
use graspdb::catalog::{Catalog, Job, JobState};
use graspdb::jobs::{Registry, Runner};
use graspdb::paths::DataDir;
use graspdb::workflows::trajectory::cohort::{generate_cohort, CohortParams};
use serde_json::{json, Value};

const EVERY: usize = 25;

fn record(d: &Path, label: &str, secs: u32) -> String {
    let dur = format!("{secs}s");
    let v = json_of(&graspdb(
        d,
        &["--json", "record", "--scenario", "emu", "--subject", "e01", "--label", label, "--duration", &dur],
    ));
    v["session"].as_str().unwrap().to_string()
}

/// A session with a tracker trajectory and no camera: one generated trial imported from CSV.
fn import_without_cameras(d: &Path, dir: &Path) -> String {
    let cohort =
        generate_cohort(&CohortParams { subjects: 1, trials_per_class: 1, ..CohortParams::default() });
    let t = &cohort[0].recording;
    let roles: Vec<&String> = t.roles.keys().collect();
    let mut s = String::from("t_s");
    for r in &roles {
        let _ = write!(s, ",{r}_x,{r}_y,{r}_z");
    }
    s.push('\n');
    for (i, ts) in t.t_s.iter().enumerate() {
        let _ = write!(s, "{ts:.6}");
        for r in &roles {
            let p = t.roles[*r][i];
            let _ = write!(s, ",{:.6},{:.6},{:.6}", p[0], p[1], p[2]);
        }
        s.push('\n');
    }
    let csv = dir.join("trial.csv");
    std::fs::write(&csv, s).unwrap();
    let v = json_of(&graspdb(
        d,
        &["--json", "import", "trajectory", csv.to_str().unwrap(), "--scenario", "csv", "--subject", "c01"],
    ));
    v["session"].as_str().unwrap().to_string()
}

fn queue(catalog: &Catalog, kind: &str, sessions: &[&str], params: Value) -> i64 {
    let reg = Registry::builtin();
    reg.get(kind).unwrap().check_params(&params).unwrap();
    catalog.create_job(kind, &json!({ "session_ids": sessions, "params": params })).unwrap().id
}

fn wait(catalog: &Catalog, id: i64) -> Job {
    let t = Instant::now();
    loop {
        let j = catalog.job(id).unwrap();
        if j.state.is_final() {
            return j;
        }
        assert!(t.elapsed() < Duration::from_secs(1800), "job {id} still {:?}", j.state);
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The result of `job` for `session`.
fn result_of(catalog: &Catalog, job: i64, session: &str) -> Value {
    let rs = catalog.job_results(job).unwrap();
    rs.into_iter().find(|r| r.session_id.as_deref() == Some(session)).map(|r| r.result).unwrap()
}

/// Camera frames per topic in the session's file.
fn camera_frames(data: &DataDir, catalog: &Catalog, session: &str) -> Vec<(String, usize)> {
    let s = catalog.session(session).unwrap();
    let (msgs, damage) = graspdb::archive::read_messages(&data.resolve(&s.mcap_path), None).unwrap();
    assert!(damage.is_none());
    let mut per: std::collections::BTreeMap<String, usize> = Default::default();
    for m in msgs.iter().filter(|m| m.schema_name == "sensor_msgs/msg/CompressedImage") {
        *per.entry(m.topic.clone()).or_default() += 1;
    }
    per.into_iter().collect()
}

/// The derived posture channel of a result: one `PostureResult` per classified or failed frame,
/// on `/posture/<camera topic>`, in step with the frames (log time and sequence), registered in
/// the catalog with the file's SHA-256.
fn check_derived(data: &DataDir, catalog: &Catalog, session: &str, r: &Value, job: Option<i64>) {
    use graspdb::encoding::PostureResult;
    let d = &r["derived"];
    let rel = d["path"].as_str().unwrap_or_else(|| panic!("no derived file in {r}"));
    let path = data.resolve(rel);
    let (msgs, damage) = graspdb::archive::read_messages(&path, None).unwrap();
    assert!(damage.is_none(), "{damage:?}");
    let frames = r["frames"].as_array().unwrap();
    assert_eq!(msgs.len(), frames.len());
    assert_eq!(d["messages"].as_u64(), Some(frames.len() as u64));
    // the job and the CLI list the derived topics alike
    let written: std::collections::BTreeSet<&str> = msgs.iter().map(|m| m.topic.as_str()).collect();
    let listed: std::collections::BTreeSet<&str> = d["topics"]
        .as_array()
        .unwrap_or_else(|| panic!("no topics in {d}"))
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    assert_eq!(written, listed, "{d}");
    let mut ok = 0;
    for (m, f) in msgs.iter().zip(frames) {
        assert_eq!(m.schema_name, "graspdb_msgs/msg/PostureResult");
        let src = f["topic"].as_str().unwrap();
        assert_eq!(m.topic, format!("/posture{src}"));
        assert_eq!(Some(m.log_time_ns), f["log_time_ns"].as_u64());
        let p = PostureResult::decode(&m.data).unwrap();
        assert_eq!(p.source_topic, src);
        assert_eq!(Some(u64::from(p.source_sequence)), f["sequence"].as_u64());
        assert_eq!(p.ok, f["class"].is_string(), "{f}");
        if p.ok {
            ok += 1;
            assert_eq!(Some(p.class_name.as_str()), f["class"].as_str());
            assert_eq!(p.probabilities.len(), p.classes.len());
            let i = p.classes.iter().position(|c| c == &p.class_name).unwrap();
            assert_eq!(p.probabilities[i], p.probability);
            assert!((0.0..=180.0).contains(&p.orientation_deg), "{p:?}");
            assert!(p.header.stamp.as_nanos() > 0 && !p.header.frame_id.is_empty(), "{p:?}");
        } else {
            assert!(!p.error.is_empty() && p.probabilities.is_empty(), "{p:?}");
        }
    }
    assert!(ok > 0);
    let rows = catalog.derived_files(session).unwrap();
    let row = rows.iter().find(|f| f.path == rel).unwrap_or_else(|| panic!("{rel} not registered: {rows:?}"));
    assert_eq!(row.job_id, job);
    assert_eq!(row.kind, "posture");
    assert_eq!(row.sha256, graspdb::archive::sha256_file(&path).unwrap());
    assert_eq!(row.messages, frames.len() as u64);
}

#[test]
fn posture_and_trajectory_jobs_on_recorded_sessions() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("data");
    let top = record(&d, "grasp=top", 9);
    let side = record(&d, "grasp=side", 9);
    let nocam = import_without_cameras(&d, tmp.path());

    // models from drawn inputs: this test is about the jobs, not about accuracy
    let px = tmp.path().join("pixels.txt");
    common::write_drawn_pixels(&px);
    let skin = json_of(&graspdb(&d, &["--json", "train", "skin", "--pixels", px.to_str().unwrap()]))["model"]
        .as_i64()
        .unwrap();
    let hands = tmp.path().join("hands");
    common::write_drawn_hands(&hands, 10, 0);
    let posture = json_of(&graspdb(
        &d,
        &["--json", "train", "posture", "--images", hands.to_str().unwrap(), "--silhouette"],
    ))["model"]
        .as_i64()
        .unwrap();
    let traj = json_of(&graspdb(&d, &["--json", "train", "trajectory", "--scenario", "emu"]))["model"]
        .as_i64()
        .unwrap();

    let data = DataDir::create(&d).unwrap();
    let catalog = Catalog::open(&data.catalog()).unwrap();
    // bad parameters are refused at submit time
    let reg = Registry::builtin();
    assert!(reg.get("posture").unwrap().check_params(&json!({ "every": 2 })).is_err());
    assert!(reg.get("posture").unwrap().check_params(&json!({ "model": 1, "every": 0 })).is_err());
    assert!(reg.get("trajectory").unwrap().check_params(&json!({ "model": 1, "threshold": 2.0 })).is_err());

    let pj = queue(&catalog, "posture", &[&top, &side, &nocam], json!({ "model": posture, "every": EVERY }));
    let tj = queue(&catalog, "trajectory", &[&top, &side], json!({ "model": traj }));
    let missing_p = queue(&catalog, "posture", &[&top], json!({ "model": 987654 }));
    let missing_t = queue(&catalog, "trajectory", &[&top], json!({ "model": 987655 }));
    let wrong_kind = queue(&catalog, "trajectory", &[&top], json!({ "model": posture }));
    let runner = Runner::start(data.clone(), Arc::new(Registry::builtin())).unwrap();
    runner.wake();

    // posture: every camera topic of both recorded sessions, every 25th frame classified
    let job = wait(&catalog, pj);
    assert_eq!(job.state, JobState::Succeeded);
    assert_eq!((job.items_done, job.items_total), (3, 3));
    let err = job.error.clone().unwrap_or_default();
    assert!(err.contains("1 of 3 items failed") && err.contains(&nocam), "{err}");
    for id in [&top, &side] {
        let r = result_of(&catalog, pj, id);
        assert_eq!(r["ok"], true, "{r}");
        assert_eq!(r["skin_model"].as_i64(), Some(skin));
        let expected = camera_frames(&data, &catalog, id);
        assert_eq!(expected.len(), 2, "two cameras: {expected:?}");
        let topics = r["topics"].as_array().unwrap();
        assert_eq!(topics.len(), expected.len());
        let mut classified = 0;
        for (t, (topic, n)) in topics.iter().zip(&expected) {
            assert_eq!(t["topic"].as_str(), Some(topic.as_str()));
            assert!(*n > 100, "{topic}: only {n} frames in 9 s at 30 fps");
            assert_eq!(t["frames_in_file"].as_u64(), Some(*n as u64));
            let done = t["frames_classified"].as_u64().unwrap() + t["frames_failed"].as_u64().unwrap();
            assert_eq!(done as usize, n.div_ceil(EVERY), "{topic}");
            let counts: u64 =
                t["class_counts"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
            assert_eq!(counts, t["frames_classified"].as_u64().unwrap());
            let seg_frames: u64 =
                t["segments"].as_array().unwrap().iter().map(|s| s["frames"].as_u64().unwrap()).sum();
            assert_eq!(seg_frames, done);
            classified += t["frames_classified"].as_u64().unwrap();
        }
        assert!(classified > 0, "no frame of {id} classified: {r}");
        eprintln!("posture job, session {id}: {expected:?} frames in the file, {classified} classified");
        let frames = r["frames"].as_array().unwrap();
        assert_eq!(
            frames.len() as u64,
            topics
                .iter()
                .map(|t| t["frames_classified"].as_u64().unwrap() + t["frames_failed"].as_u64().unwrap())
                .sum::<u64>()
        );
        for f in frames.iter().filter(|f| f["class"].is_string()) {
            let p = f["probability"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&p), "{f}");
        }
        check_derived(&data, &catalog, id, &r, Some(pj));
    }
    let r = result_of(&catalog, pj, &nocam);
    assert_eq!(r["ok"], false);
    assert!(r["error"].as_str().unwrap().contains("no camera"), "{r}");

    // a `scene` model (open/closed from `train hand-state`): the job reads the session's
    // background first and needs no skin model; no calibration here, so it says how it
    // located the hand
    let hand_state =
        json_of(&graspdb(&d, &["--json", "train", "hand-state", "--session", &top, "--every", "6"]))["model"]
            .as_i64()
            .unwrap();
    let sj = queue(&catalog, "posture", &[&side], json!({ "model": hand_state, "every": EVERY }));
    runner.wake();
    let job = wait(&catalog, sj);
    assert_eq!((job.state, job.error.as_deref()), (JobState::Succeeded, None), "{job:?}");
    let r = result_of(&catalog, sj, &side);
    assert_eq!((r["ok"].as_bool(), r["segmentation"].as_str()), (Some(true), Some("scene")), "{r}");
    assert!(r["skin_model"].is_null(), "{r}");
    let guide = r["scene"]["guide"].as_str().unwrap_or_default();
    assert!(guide.starts_with("none (no tracker_camera calibration in force)"), "{r}");
    assert!(r["frames_classified"].as_u64().unwrap() > 0, "{r}");
    check_derived(&data, &catalog, &side, &r, Some(sj));

    // trajectory: reaches with a posterior per part
    let job = wait(&catalog, tj);
    assert_eq!((job.state, job.error.as_deref()), (JobState::Succeeded, None), "{job:?}");
    for id in [&top, &side] {
        let r = result_of(&catalog, tj, id);
        assert_eq!(r["ok"], true, "{r}");
        let n = r["reaches"].as_u64().unwrap();
        assert!(n >= 1, "{r}");
        let classes: Vec<&str> =
            r["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
        let results = r["results"].as_array().unwrap();
        assert_eq!(results.len() as u64, n);
        for reach in results {
            assert_eq!(reach["parts"].as_array().unwrap().len(), 8);
            let post = reach["final_posterior"].as_object().unwrap();
            assert!((post.values().map(|v| v.as_f64().unwrap()).sum::<f64>() - 1.0).abs() < 1e-6);
            assert!(classes.contains(&reach["final_class"].as_str().unwrap()));
            assert!(reach["decision"].is_null() || classes.contains(&reach["decision"].as_str().unwrap()));
        }
        eprintln!("trajectory job, session {id}: {n} reaches, decisions {}", r["decisions"]);
        let finals: u64 = r["final_classes"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(finals, n);
    }

    // clear errors: missing models, a model of the wrong kind
    for (job, needle) in [(missing_p, "987654"), (missing_t, "987655"), (wrong_kind, "not trajectory")] {
        let j = wait(&catalog, job);
        let r = result_of(&catalog, job, &top);
        assert_eq!(r["ok"], false);
        let e = r["error"].as_str().unwrap();
        assert!(e.contains(needle), "{e}");
        assert!(j.error.unwrap_or_default().contains(needle));
    }

    // the CLI writes the same derived channel (no job), and a re-run replaces its file
    let model = posture.to_string();
    for _ in 0..2 {
        let v = json_of(&graspdb(
            &d,
            &["--json", "recognize", "posture", &top, "--model", &model, "--every", "50"],
        ));
        let r = json!({ "derived": v["derived"], "frames": v["result"]["frames"] });
        assert!(
            v["derived"]["path"].as_str().unwrap().ends_with(&format!("posture-model{posture}.mcap")),
            "{v}"
        );
        check_derived(&data, &catalog, &top, &r, None);
    }
    assert_eq!(catalog.derived_files(&top).unwrap().len(), 2, "the job's file and the CLI's");

    // a damaged file: the second half of a session's file cut off
    let s = catalog.session(&side).unwrap();
    let path = data.resolve(&s.mcap_path);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let pd = queue(&catalog, "posture", &[&side], json!({ "model": posture, "every": EVERY }));
    let td = queue(&catalog, "trajectory", &[&side], json!({ "model": traj }));
    runner.wake();
    for job in [pd, td] {
        wait(&catalog, job);
        let r = result_of(&catalog, job, &side);
        assert_eq!(r["ok"], false);
        assert!(r["error"].as_str().unwrap().contains("damaged"), "{r}");
    }
    runner.stop();
}
