//! The reach-to-grasp recogniser: CSV import and recognition through the library
//! (`archive::import`, `workflows::trajectory`), training and its heatmaps, a bad CSV,
//! emulated recordings and the live posterior channel through the binary.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

mod common;

use std::fmt::Write as _;
use std::path::Path;

use common::{graspdb, json_of};
use graspdb::archive::import::{import_trajectory_csv, ImportRequest};
use graspdb::catalog::Catalog;
use graspdb::encoding::GraspPosterior;
use graspdb::paths::DataDir;
use graspdb::recognition::trajectory::ClassifyParams;
use graspdb::recognition::trajectory::Trajectory;
use graspdb::workflows::trajectory::cohort::{generate_cohort, CohortParams};
use graspdb::workflows::trajectory::{load_model, recognize_session};

fn write_csv(path: &Path, t: &Trajectory, with_object: bool) {
    let roles: Vec<&String> = t.roles.keys().filter(|r| with_object || r.as_str() != "object").collect();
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
    std::fs::write(path, s).unwrap();
}

#[test]
fn csv_round_trip_import_train_recognise() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = DataDir::create(d).unwrap();
    let cohort =
        generate_cohort(&CohortParams { subjects: 3, trials_per_class: 3, ..CohortParams::default() });
    let mut sessions: Vec<(String, String)> = Vec::new();
    for (i, tr) in cohort.iter().enumerate() {
        let csv = d.join(format!("trial{i}.csv"));
        // Every fourth trial without object columns: the object comes from --object.
        let fixed = i % 4 == 3;
        write_csv(&csv, &tr.recording, !fixed);
        let subject = format!("s{:02}", tr.subject);
        let object = if fixed { Some(tr.recording.roles["object"][0]) } else { None };
        let req = ImportRequest {
            file: &csv,
            scenario: "csv",
            subject: &subject,
            labels: [("grasp".to_string(), tr.label.clone())].into(),
            object,
        };
        let report = import_trajectory_csv(&data, &req).unwrap();
        assert!(report.samples > 0 && !report.roles.is_empty(), "{report:?}");
        sessions.push((report.session, tr.label.clone()));
    }
    // A bad CSV names its line.
    let bad = d.join("bad.csv");
    std::fs::write(&bad, "t_s,index_x,index_y,index_z\n0,0,0,0\n0.1,0,zero,0\n").unwrap();
    let out = graspdb(
        d,
        &[
            "import",
            "trajectory",
            bad.to_str().unwrap(),
            "--scenario",
            "csv",
            "--subject",
            "x",
            "--object",
            "1,0,0",
        ],
    );
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("line 3"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let svg = d.join("svg");
    let v = json_of(&graspdb(
        d,
        &[
            "--json",
            "train",
            "trajectory",
            "--scenario",
            "csv",
            "--label-key",
            "grasp",
            "--svg-dir",
            svg.to_str().unwrap(),
        ],
    ));
    let model = v["model"].as_i64().unwrap().to_string();
    assert!(svg.join("top_curvature.svg").exists() && svg.join("side_orientation.svg").exists());

    let catalog = Catalog::open(&data.catalog()).unwrap();
    let model = load_model(&catalog, model.parse().unwrap()).unwrap();
    let mut list = Vec::new();
    for (id, _) in &sessions {
        list.extend(recognize_session(&data, &catalog, id, &model, &ClassifyParams::default()).unwrap());
    }
    assert_eq!(list.len(), sessions.len(), "one reach per imported trial");
    let mut right = 0;
    for r in &list {
        let label = &sessions.iter().find(|(s, _)| *s == r.session).unwrap().1;
        assert_eq!(r.trial, 0);
        assert_eq!(r.parts.len(), 8);
        for p in &r.parts {
            let sum: f64 = p.posterior.values().sum();
            assert!((sum - 1.0).abs() < 1e-6);
        }
        let sum: f64 = r.final_posterior.values().sum();
        assert!((sum - 1.0).abs() < 1e-6, "{:?}", r.final_posterior);
        assert!(r.decision_part.is_none_or(|k| k <= 8), "{:?}", r.decision_part);
        assert_eq!(r.decision.is_some(), r.decision_part.is_some());
        if r.final_class == *label {
            right += 1;
        }
    }
    assert!(right * 10 >= list.len() * 8, "{right} of {} right", list.len());
}

fn record(d: &Path, scenario: &str, label: &str, secs: u32) -> String {
    let dur = format!("{secs}s");
    let v = json_of(&graspdb(
        d,
        &[
            "--json",
            "record",
            "--scenario",
            scenario,
            "--subject",
            "e01",
            "--label",
            label,
            "--duration",
            &dur,
        ],
    ));
    v["session"].as_str().unwrap().to_string()
}

#[test]
fn emulated_sessions_have_several_reaches_and_live_posterior() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let top = record(d, "emu", "grasp=top", 13);
    let side = record(d, "emu", "grasp=side", 13);
    let v = json_of(&graspdb(d, &["--json", "train", "trajectory", "--scenario", "emu", "--attach"]));
    let model = v["model"].as_i64().unwrap().to_string();
    let v = json_of(&graspdb(d, &["--json", "recognize", "trajectory", &top, &side, "--model", &model]));
    let list = v.as_array().unwrap();
    for id in [&top, &side] {
        let n = list.iter().filter(|r| r["session"] == id.as_str()).count();
        assert!(n >= 2, "session {id}: {n} reaches: {v}");
    }
    let text = graspdb(d, &["recognize", "trajectory", &top, "--model", &model]);
    assert!(text.status.success() && String::from_utf8_lossy(&text.stdout).contains("part"));

    // Live: the scenario has the model attached, so the tracker publishes the posterior.
    let live = record(d, "emu", "grasp=side", 7);
    let v = json_of(&graspdb(d, &["--json", "sessions", "show", &live]));
    let rel = v["mcap_path"].as_str().or(v["session"]["mcap_path"].as_str()).unwrap().to_string();
    let (messages, damage) =
        graspdb::archive::read_messages(&d.join(rel), Some(&["/tracker/grasp_posterior"])).unwrap();
    assert!(damage.is_none());
    assert!(!messages.is_empty(), "no /tracker/grasp_posterior message");
    let mut live_trials: BTreeMap<u32, Vec<GraspPosterior>> = BTreeMap::new();
    for m in &messages {
        assert_eq!(m.schema_name, "graspdb_msgs/msg/GraspPosterior");
        let p = GraspPosterior::decode(&m.data).unwrap();
        assert_eq!(p.classes.len(), p.posterior.len());
        assert!((p.posterior.iter().sum::<f64>() - 1.0).abs() < 1e-6, "{p:?}");
        assert!((1..=8).contains(&p.part));
        assert!(
            m.log_time_ns >= m.publish_time_ns,
            "decided ({}) after its frame ({})",
            m.log_time_ns,
            m.publish_time_ns
        );
        live_trials.entry(p.trial).or_default().push(p);
    }

    // The live stage says what `recognize trajectory` finds on the file: every reach of the
    // file is a live trial with the same posterior after each part.
    let v = json_of(&graspdb(d, &["--json", "recognize", "trajectory", &live, "--model", &model]));
    let offline = v.as_array().unwrap();
    assert!(!offline.is_empty(), "no reach in the live session: {v}");
    for reach in offline {
        let parts = reach["parts"].as_array().unwrap();
        let same = |live: &Vec<GraspPosterior>| {
            live.len() == parts.len()
                && live.iter().zip(parts).all(|(l, o)| {
                    u64::from(l.part) == o["part"].as_u64().unwrap()
                        && l.classes
                            .iter()
                            .zip(&l.posterior)
                            .all(|(c, p)| (o["posterior"][c].as_f64().unwrap() - p).abs() < 1e-9)
                })
        };
        assert!(
            live_trials.values().any(same),
            "reach {} ({} parts) of recognize trajectory has no live trial with the same posteriors: {:?}",
            reach["trial"],
            parts.len(),
            live_trials
                .values()
                .map(|t| t.iter().map(|p| (p.part, p.posterior.clone())).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        );
    }
}
