//! The command line at the process boundary: record, sessions, decode, errors.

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
    let tf = streams.iter().find(|s| s["topic"] == "/tracker/tf").unwrap();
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
    for t in
        ["/events", "/tracker/tf", "/tracker/clock", "/tracker/raw", "/glove/joints", "/camera_left/image"]
    {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }

    // Text output says the same for people.
    let text = common::graspdb(dir.path(), &["sessions", "show", &id]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(text.contains("/tracker/tf") && text.contains("complete"), "{text}");

    // The raw channel re-decodes to exactly the recorded frames.
    let file = std::path::PathBuf::from(rec["file"].as_str().unwrap());
    let (messages, _) = archive::read_messages(&file, Some(&["/tracker/raw", "/tracker/tf"])).unwrap();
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
