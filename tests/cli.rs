//! The command line at the process boundary: record, sessions (list, show, export-bids),
//! decode, errors.

mod common;

use graspdb::archive;
use graspdb::encoding::RawBytes;

#[test]
fn record_list_show_and_decode_the_raw_channel() {
    let dir = tempfile::tempdir().unwrap();
    let rec = common::json_of(&common::graspdb(
        dir.path(),
        &[
            "--json",
            "record",
            "--scenario",
            "demo",
            "--subject",
            "s01",
            "--label",
            "grasp=top",
            "--duration",
            "2s",
        ],
    ));
    assert_eq!(rec["state"], "complete");
    let id = rec["session"].as_str().unwrap().to_string();
    let streams = rec["streams"].as_array().unwrap();
    let tf = streams.iter().find(|s| s["topic"] == "/tf").unwrap();
    assert!(tf["messages"].as_u64().unwrap() > 240);
    assert_eq!(tf["drops"], 0);
    assert_eq!(tf["decode_errors"], 0);

    let list = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    assert_eq!(list[0]["id"], id.as_str());
    assert_eq!(list[0]["labels"]["grasp"], "top");
    let show = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "show", &id]));
    assert_eq!(show["state"], "complete");
    let topics: Vec<&str> =
        show["streams"].as_array().unwrap().iter().map(|s| s["topic"].as_str().unwrap()).collect();
    for t in ["/events", "/tf", "/tracker/clock", "/tracker/raw", "/glove/joints", "/camera_left/image"] {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }

    // Text output says the same for people.
    let text = common::graspdb(dir.path(), &["sessions", "show", &id]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(text.contains("/tf") && text.contains("complete"), "{text}");

    // The raw channel re-decodes to exactly the recorded frames.
    let file = std::path::PathBuf::from(rec["file"].as_str().unwrap());
    let (messages, _) = archive::read_messages(&file, Some(&["/tracker/raw", "/tf"])).unwrap();
    let mut dump = Vec::new();
    for m in messages.iter().filter(|m| m.topic == "/tracker/raw") {
        dump.extend(RawBytes::decode(&m.data).unwrap().data);
    }
    let transforms: usize = common::tf_messages(&messages).iter().map(|(_, m)| m.transforms.len()).sum();
    let dump_path = dir.path().join("tracker.bin");
    std::fs::write(&dump_path, &dump).unwrap();
    let out = common::graspdb(dir.path(), &["decode", "--protocol", "liberty", dump_path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let summary = &lines.last().unwrap()["summary"];
    // The raw channel starts with streaming; at most the frame cut by the stop is partial.
    assert!(summary["errors"].as_u64().unwrap() <= 1, "{summary}");
    assert_eq!(summary["frames"].as_u64().unwrap() as usize, transforms);
    let first = lines.iter().find(|l| l.get("station").is_some()).unwrap();
    assert!(first["position"].is_array() && first["quaternion"].is_array() && first["frame_count"].is_u64());
}

#[test]
fn sessions_list_filters_by_label_and_pages_with_after() {
    let dir = tempfile::tempdir().unwrap();
    let data = graspdb::paths::DataDir::create(dir.path()).unwrap();
    let cat = graspdb::catalog::Catalog::open(&data.catalog()).unwrap();
    let sc = cat.ensure_scenario("demo").unwrap();
    let su = cat.ensure_subject("s01").unwrap();
    for (i, grasp) in ["side", "top", "side", "side"].iter().enumerate() {
        let id = format!("id{i}");
        let labels = std::collections::BTreeMap::from([("grasp".to_string(), grasp.to_string())]);
        cat.create_session(&graspdb::catalog::NewSession {
            id: &id,
            scenario_id: sc.id,
            subject_id: su.id,
            labels: &labels,
            started_ns: 1_797_120_000_000_000_000 + i as u64,
            mcap_path: &format!("sessions/{id}.mcap"),
        })
        .unwrap();
        cat.fail_session(&id, 1_797_120_000_000_000_000 + i as u64, "made by the test").unwrap();
    }
    drop(cat);
    let ids = |args: &[&str]| -> Vec<String> {
        let list =
            common::json_of(&common::graspdb(dir.path(), &[&["--json", "sessions", "list"], args].concat()));
        list.as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap().to_string()).collect()
    };
    assert_eq!(ids(&["--label", "grasp=side", "--limit", "2"]), ["id3", "id2"]);
    assert_eq!(ids(&["--label", "grasp=side", "--limit", "2", "--after", "id2"]), ["id0"]);
    let text = common::graspdb(dir.path(), &["sessions", "list", "--label", "grasp=side", "--limit", "2"]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(text.contains("id3") && text.ends_with("more: --after id2\n"), "{text}");
    let last = common::graspdb(dir.path(), &["sessions", "list", "--label", "grasp=side", "--after", "id2"]);
    assert!(!String::from_utf8(last.stdout).unwrap().contains("more:"));
    let bad = common::graspdb(dir.path(), &["sessions", "list", "--label", "grasp"]);
    assert_eq!(bad.status.code(), Some(2), "{}", String::from_utf8_lossy(&bad.stderr));
}

/// `sessions export-bids` writes one session as a BIDS-Motion dataset folder, in the layout
/// of the API's `format=bids-motion` tar (the session is `run-1`); a folder with something
/// in it is refused.
#[test]
fn sessions_export_bids_writes_a_dataset_folder() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--json", "record", "--scenario", "mug-top", "--subject", "s01", "--duration", "2s"];
    let rec = common::json_of(&common::graspdb(dir.path(), &args));
    let id = rec["session"].as_str().unwrap().to_string();
    let out_dir = dir.path().join("bids");
    let out_arg = out_dir.to_str().unwrap();
    let folder =
        common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "export-bids", &id, out_arg]));
    let files: Vec<&str> = folder["files"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    for f in &files {
        assert!(out_dir.join(f).is_file(), "{f} listed but not written");
    }
    assert!(!out_dir.join(".spool").exists(), "the spool is removed");
    let description: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("dataset_description.json")).unwrap()).unwrap();
    assert_eq!(description["BIDSVersion"], "1.10.0");
    assert_eq!(
        std::fs::read_to_string(out_dir.join("participants.tsv")).unwrap(),
        "participant_id\nsub-s01\n"
    );
    let ses =
        files.iter().find_map(|f| f.strip_prefix("sub-s01/ses-").and_then(|r| r.split('/').next())).unwrap();
    let stem = format!("sub-s01/ses-{ses}/motion/sub-s01_ses-{ses}_task-mugtop_tracksys-tracker_run-1");
    let motion = std::fs::read_to_string(out_dir.join(format!("{stem}_motion.tsv"))).unwrap();
    assert!(motion.lines().count() > 240, "{} rows", motion.lines().count());
    let scans =
        std::fs::read_to_string(out_dir.join(format!("sub-s01/ses-{ses}/sub-s01_ses-{ses}_scans.tsv")))
            .unwrap();
    assert!(
        scans.lines().any(|l| l.contains("tracksys-tracker_run-1_motion.tsv\t") && l.ends_with(&id)),
        "{scans}"
    );
    let bytes: u64 = files.iter().map(|f| std::fs::metadata(out_dir.join(f)).unwrap().len()).sum();
    assert_eq!(folder["bytes"].as_u64(), Some(bytes));

    let again = common::graspdb(dir.path(), &["sessions", "export-bids", &id, out_arg]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("not an empty folder"), "{again:?}");
}

#[test]
fn wrong_input_gets_a_clear_error_and_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::graspdb(dir.path(), &["sessions", "show", "no-such-session"]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not found"));

    let out =
        common::graspdb(dir.path(), &["record", "--scenario", "d", "--subject", "s", "--label", "oops"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("KEY=VALUE"));

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[[devices]]\nname = 'x'\nkind = 'liberty'\n").unwrap();
    let out = common::graspdb(
        dir.path(),
        &[
            "--config",
            bad.to_str().unwrap(),
            "record",
            "--scenario",
            "d",
            "--subject",
            "s",
            "--duration",
            "1s",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("exactly one of `port`"));

    let out = common::graspdb(dir.path(), &["decode", "--protocol", "liberty", "--items", "2,99"]);
    assert_eq!(out.status.code(), Some(1));
}
