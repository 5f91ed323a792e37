//! Sessions as ROS 2 tools read them: tf2's topics and frames, every channel's offered QoS
//! profiles, the `rosbag2` metadata record; and several trackers on the one `/tf`.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::rosbag2;
use graspdb::encoding::TfMessage;
use graspdb::paths::DataDir;
use yaml_rust2::{Yaml, YamlLoader};

fn record(config: &Config, secs: f64) -> (capture::SessionReport, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let request = SessionRequest { scenario: "ros".into(), subject: "s01".into(), ..Default::default() };
    let session = capture::start(&data, config, &request).unwrap();
    std::thread::sleep(Duration::from_secs_f64(secs));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    (report, dir)
}

fn load(text: &str) -> Yaml {
    YamlLoader::load_from_str(text).unwrap().remove(0)
}

#[test]
fn every_channel_offers_qos_and_the_file_has_a_rosbag2_record() {
    let config = Config::embedded().unwrap();
    let (report, _dir) = record(&config, 2.0);
    let bytes = std::fs::read(&report.file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let topics: BTreeSet<&str> = summary.channels.values().map(|c| c.topic.as_str()).collect();
    assert!(topics.contains("/tf"), "the tracker on tf2's /tf: {topics:?}");
    assert!(!topics.contains("/tracker/tf"), "{topics:?}");
    assert_eq!(topics.len(), summary.channels.len(), "one channel per topic");
    for c in summary.channels.values() {
        let text = c.metadata.get(rosbag2::QOS_KEY).unwrap_or_else(|| panic!("{}: no QoS", c.topic));
        let profiles = load(text);
        let p = &profiles[0];
        assert_eq!(profiles.as_vec().map(Vec::len), Some(1), "{}", c.topic);
        assert_eq!(p["history"].as_i64(), Some(1), "{}: keep last", c.topic);
        assert_eq!(p["reliability"].as_i64(), Some(1), "{}: reliable", c.topic);
        assert_eq!(p["durability"].as_i64(), Some(2), "{}: volatile", c.topic);
        let depth = if c.topic == "/tf" { 100 } else { 10 };
        assert_eq!(p["depth"].as_i64(), Some(depth), "{}: tf2's depth on /tf", c.topic);
    }

    // The rosbag2 record lists every topic with the file's own counts.
    let counts: BTreeMap<String, u64> = {
        let mut m = BTreeMap::new();
        for (id, n) in &summary.stats.as_ref().unwrap().channel_message_counts {
            *m.entry(summary.channels[id].topic.clone()).or_default() += n;
        }
        m
    };
    let scanned = archive::scan(&report.file).unwrap();
    let records: Vec<_> = scanned.metadata.iter().filter(|(n, _)| n == rosbag2::METADATA_RECORD).collect();
    assert_eq!(records.len(), 1);
    let record = &records[0].1;
    assert_eq!(record[rosbag2::ROS_DISTRO_KEY], rosbag2::ROS_DISTRO);
    let bag = load(&record[rosbag2::SERIALIZED_METADATA_KEY]);
    assert_eq!(bag["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(bag["ros_distro"].as_str(), Some(rosbag2::ROS_DISTRO));
    let total: u64 = counts.values().sum();
    assert_eq!(bag["message_count"].as_i64(), Some(total as i64));
    let name = report.file.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(bag["relative_file_paths"][0].as_str(), Some(name.as_str()));
    let listed: BTreeMap<String, u64> = bag["topics_with_message_count"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|t| {
            let m = &t["topic_metadata"];
            let topic = m["name"].as_str().unwrap().to_string();
            let channel = summary.channels.values().find(|c| c.topic == topic).unwrap();
            let schema = channel.schema.as_ref().unwrap();
            assert_eq!(m["type"].as_str(), Some(schema.name.as_str()), "{topic}");
            assert_eq!(m["serialization_format"].as_str(), Some("cdr"));
            assert_eq!(
                m["offered_qos_profiles"].as_str(),
                channel.metadata.get(rosbag2::QOS_KEY).map(String::as_str)
            );
            (topic, t["message_count"].as_i64().unwrap() as u64)
        })
        .collect();
    // topics without a message yet (a truth channel) are listed with 0
    let nonzero: BTreeMap<String, u64> =
        listed.iter().filter(|(_, n)| **n > 0).map(|(t, n)| (t.clone(), *n)).collect();
    assert_eq!(nonzero, counts);
    assert_eq!(listed.len(), topics.len());
    let first = scanned.channels.iter().filter_map(|c| c.first_log_ns).min().unwrap();
    assert_eq!(bag["starting_time"]["nanoseconds_since_epoch"].as_i64(), Some(first as i64));
}

#[test]
fn two_trackers_share_tf_with_frames_told_apart() {
    let two_trackers = ["tracker", "tracker2"].map(common::emulated::index_and_object_tracker).concat();
    let config = Config::parse(&two_trackers, "test").unwrap();
    let (report, _dir) = record(&config, 1.5);
    let tf_streams: Vec<_> = report.streams.iter().filter(|s| s.topic.ends_with("/tf")).collect();
    assert_eq!(tf_streams.len(), 1, "one /tf channel: {tf_streams:?}");
    let (messages, _) = archive::read_messages(&report.file, Some(&["/tf"])).unwrap();
    let mut children: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for m in &messages {
        for t in TfMessage::decode(&m.data).unwrap().transforms {
            assert!(!t.child_frame_id.starts_with('/') && !t.header.frame_id.starts_with('/'));
            children.entry(t.child_frame_id).or_default().insert(t.header.frame_id);
        }
    }
    let expected: BTreeMap<String, BTreeSet<String>> = [
        ("tracker/index", "tracker"),
        ("tracker/object", "tracker"),
        ("tracker2/index", "tracker2"),
        ("tracker2/object", "tracker2"),
    ]
    .iter()
    .map(|(c, p)| (c.to_string(), BTreeSet::from([p.to_string()])))
    .collect();
    assert_eq!(children, expected, "each child frame once, with one parent");
    let per_tracker = |parent: &str| {
        messages
            .iter()
            .filter(|m| TfMessage::decode(&m.data).unwrap().transforms[0].header.frame_id == parent)
            .count()
    };
    assert!(per_tracker("tracker") > 240 && per_tracker("tracker2") > 240);
    // The trajectory reader takes the first tracker, its stations by role.
    let t = archive::trajectory::read_trajectory(&report.file, None).unwrap();
    assert_eq!(t.topic, "/tf");
    let roles: Vec<&str> = t.trajectory.roles.keys().map(String::as_str).collect();
    assert_eq!(roles, ["index", "object"]);
    assert!(t.trajectory.t_s.len() > 240 && t.trajectory.t_s.len() <= per_tracker("tracker"));
}
