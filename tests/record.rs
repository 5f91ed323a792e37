//! A session recorded from the embedded default, end to end through the library.

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::{Catalog, SessionState};
use graspdb::config::Config;
use graspdb::encoding::{ClockModel, RawBytes};
use graspdb::paths::DataDir;

const SECONDS: f64 = 3.0;

#[test]
fn default_session_is_complete_consistent_and_well_timed() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let request = SessionRequest {
        scenario: "demo".into(),
        subject: "s01".into(),
        labels: BTreeMap::from([("grasp".into(), "side".into())]),
        ..Default::default()
    };
    let session = capture::start(&data, &config, &request).unwrap();
    std::thread::sleep(Duration::from_secs_f64(SECONDS));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete);
    assert!(report.file.starts_with(dir.path().join("sessions")));

    // The catalog agrees with the file.
    let catalog = Catalog::open(&data.catalog()).unwrap();
    let row = catalog.session(&report.session).unwrap();
    assert_eq!(row.state, SessionState::Complete);
    assert_eq!(row.labels["grasp"], "side");
    assert_eq!(row.sha256.as_deref(), Some(archive::sha256_file(&report.file).unwrap().as_str()));
    assert_eq!(row.bytes as u64, std::fs::metadata(&report.file).unwrap().len());
    let summary = archive::scan(&report.file).unwrap();
    assert!(summary.damage.is_none(), "{:?}", summary.damage);
    let streams = catalog.session_streams(&report.session).unwrap();
    for ch in &summary.channels {
        let st = streams.iter().find(|s| s.topic == ch.topic).expect("stream row per channel");
        assert_eq!(st.messages, ch.messages, "{}", ch.topic);
        assert_eq!(st.first_log_ns, ch.first_log_ns, "{}", ch.topic);
        assert_eq!(st.drops, 0, "{}", ch.topic);
        assert_eq!(st.decode_errors, 0, "{}", ch.topic);
    }
    let names: Vec<&str> = summary.metadata.iter().map(|(n, _)| n.as_str()).collect();
    assert!(
        names.contains(&"session") && names.contains(&"device.tracker") && names.contains(&"clock.tracker")
    );
    let session_meta = &summary.metadata.iter().find(|(n, _)| n == "session").unwrap().1;
    assert_eq!(session_meta["label.grasp"], "side");

    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());

    // log_time never decreases per channel.
    let mut last: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &messages {
        let prev = last.insert(&m.topic, m.log_time_ns);
        assert!(prev.is_none_or(|p| p <= m.log_time_ns), "{} log_time went back", m.topic);
    }

    // Every station present at ~240 Hz, stamps spaced by the period (the clock fit),
    // positions in metres.
    let tf = common::tf_messages(&messages);
    let mut per_role: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for (_, msg) in &tf {
        for t in &msg.transforms {
            assert!(t.translation_m.iter().all(|v| v.abs() < 2.0), "not metres: {:?}", t.translation_m);
            per_role.entry(t.child_frame_id.clone()).or_default().push(t.header.stamp.as_nanos());
        }
    }
    let roles: Vec<&str> = per_role.keys().map(String::as_str).collect();
    assert_eq!(roles, ["index", "little", "middle", "object", "ring", "thumb"]);
    let period_ns = 1e9 / 240.0;
    for (role, stamps) in &per_role {
        // Lenient here (tests share two cores with the build); CI checks 98 % on 10 s.
        assert!(stamps.len() as f64 >= 0.9 * 240.0 * (SECONDS - 0.5), "{role}: {} frames", stamps.len());
        // Stamps are the fitted map, except that one the map puts after its receipt minus
        // the tracker's latency (6.5 ms) is held at that bound: normally within a few
        // hundred µs, but when a loaded machine delayed the frames a refit was made from
        // (the early ones at 8, 16, 32, 64 points most of all) the bound moves a stamp by
        // up to ~2 ms (measured with other builds on the 2 cores: 0.55–1.94 ms, up to 12
        // of 720 frames, i.e. 1.7 %; the tracker's bounded share is 3–4 %). So: nearly
        // all on the period, none far off.
        let mut off_period = 0usize;
        let mut worst = (0.0f64, 0usize);
        for (i, w) in stamps.windows(2).enumerate() {
            let dt = (w[1] as f64) - (w[0] as f64);
            let k = (dt / period_ns).round().max(1.0);
            let off = (dt - k * period_ns).abs();
            off_period += usize::from(off > 0.5e6);
            if off > worst.0 {
                worst = (off, i);
            }
        }
        assert!(
            off_period * 100 <= stamps.len(),
            "{role}: {off_period} of {} stamps off the period by > 0.5 ms",
            stamps.len()
        );
        assert!(
            worst.0 < 3e6,
            "{role}: stamp spacing off the period by {} ns at frame {} of {}",
            worst.0,
            worst.1,
            stamps.len()
        );
    }

    // The clock channel carries a fit close to the emulator's +25 ppm drift.
    let clocks: Vec<ClockModel> = messages
        .iter()
        .filter(|m| m.topic == "/tracker/clock")
        .map(|m| ClockModel::decode(&m.data).unwrap())
        .collect();
    let last_fit = clocks.last().expect("at least one refit in 3 s");
    assert!((last_fit.rate - 1.0).abs() < 500e-6, "rate {}", last_fit.rate);

    // The raw channel is the whole byte stream, contiguous.
    let mut expected_offset = 0u64;
    for m in messages.iter().filter(|m| m.topic == "/tracker/raw") {
        let raw = RawBytes::decode(&m.data).unwrap();
        assert_eq!(raw.offset, expected_offset);
        expected_offset += raw.data.len() as u64;
    }
    assert!(expected_offset > 0);
}

#[test]
fn a_live_session_is_not_recovered_by_another_start() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let request = SessionRequest { scenario: "demo".into(), subject: "s02".into(), ..Default::default() };
    let session = capture::start(&data, &config, &request).unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let mut catalog = Catalog::open(&data.catalog()).unwrap();
    let recovered = archive::recover_all(&data, &mut catalog).unwrap();
    assert!(recovered.is_empty(), "a live session was touched: {recovered:?}");
    assert_eq!(catalog.session(&session.id).unwrap().state, SessionState::Recording);
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete);
}

#[test]
fn annotations_go_to_the_file_and_the_catalog() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let request = SessionRequest { scenario: "demo".into(), subject: "s03".into(), ..Default::default() };
    let session = capture::start(&data, &config, &request).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let a = session.annotate("grasp onset", None, "test").unwrap();
    let b = session.annotate("release", Some(a.time_ns + 1_000), "test").unwrap();
    let report = session.stop().unwrap();
    let catalog = Catalog::open(&data.catalog()).unwrap();
    let rows = catalog.annotations(&report.session).unwrap();
    assert_eq!(rows.iter().map(|r| r.label.as_str()).collect::<Vec<_>>(), ["grasp onset", "release"]);
    assert_eq!(rows[1].time_ns as u64, b.time_ns);
    let (messages, _) = archive::read_messages(&report.file, Some(&["/events"])).unwrap();
    let events: Vec<graspdb::encoding::Event> =
        messages.iter().map(|m| graspdb::encoding::Event::decode(&m.data).unwrap()).collect();
    let labels: Vec<String> = events
        .iter()
        .filter(|e| e.kind == "annotation")
        .map(|e| {
            serde_json::from_str::<serde_json::Value>(&e.detail).unwrap()["label"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(labels, ["grasp onset", "release"]);
}

/// The recording does not wait for the catalog. Another process holds SQLite's write lock for
/// 3 s (a long job, a backup, `sqlite3` left in a transaction). Meanwhile the session records
/// with a queue of 512 samples, a sixth of a second of the default set. Nothing is dropped,
/// the catalog checkpoints resume once the lock is free, and the final row is written.
#[test]
fn a_locked_catalog_does_not_stall_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let mut config = Config::embedded().unwrap();
    config.recorder.queue_capacity = 512;
    config.recorder.checkpoint_interval_ms = 200;
    let request = SessionRequest { scenario: "demo".into(), subject: "s04".into(), ..Default::default() };
    let session = capture::start(&data, &config, &request).unwrap();
    std::thread::sleep(Duration::from_millis(600));
    let checkpoint = |conn: &rusqlite::Connection| -> i64 {
        conn.query_row("SELECT COALESCE(checkpoint_ns, 0) FROM sessions WHERE id = ?1", [&session.id], |r| {
            r.get(0)
        })
        .unwrap()
    };
    let locker = rusqlite::Connection::open(data.catalog()).unwrap();
    locker.execute_batch("BEGIN IMMEDIATE").unwrap();
    let held_from = checkpoint(&locker);
    let written = |live: &[graspdb::catalog::StreamStats]| live.iter().map(|s| s.messages).sum::<u64>();
    let at_lock = written(&session.live());
    std::thread::sleep(Duration::from_secs(3));
    let live = session.live();
    assert!(live.iter().all(|s| s.drops == 0), "drops while the catalog was locked: {live:?}");
    // The default set sends about 1 000 messages a second; the writer kept writing them.
    assert!(written(&live) > at_lock + 2000, "written while locked: {at_lock} -> {}", written(&live));
    locker.execute_batch("COMMIT").unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let resumed = checkpoint(&locker);
    assert!(resumed > held_from, "checkpoints resumed after the lock: {held_from} -> {resumed}");
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete);
    for st in &report.streams {
        assert_eq!(st.drops, 0, "{}", st.topic);
    }
    let catalog = Catalog::open(&data.catalog()).unwrap();
    assert_eq!(catalog.session(&report.session).unwrap().state, SessionState::Complete);
    let summary = archive::scan(&report.file).unwrap();
    let streams = catalog.session_streams(&report.session).unwrap();
    for ch in &summary.channels {
        let st = streams.iter().find(|s| s.topic == ch.topic).unwrap();
        assert_eq!(st.messages, ch.messages, "{}", ch.topic);
    }
}
