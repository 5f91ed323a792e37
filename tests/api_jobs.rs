//! Jobs are durable: queued jobs run after a restart, jobs left running are re-run, a
//! cancelled one stays cancelled, and `verify` reports a tampered file.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::{Catalog, JobState};
use graspdb::config::Config;
use graspdb::jobs::{Registry, Runner};
use graspdb::paths::DataDir;
use serde_json::json;

fn record(data: &DataDir, subject: &str) -> String {
    let req = SessionRequest { scenario: "demo".into(), subject: subject.into(), ..Default::default() };
    let session = capture::start(data, &Config::embedded().unwrap(), &req).unwrap();
    std::thread::sleep(Duration::from_millis(600));
    session.stop().unwrap().session
}

fn wait_final(cat: &Catalog, id: i64) -> graspdb::catalog::Job {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let j = cat.job(id).unwrap();
        if j.state.is_final() || Instant::now() > deadline {
            return j;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn jobs_survive_a_restart_and_verify_finds_tampering() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let good = record(&data, "s01");
    let bad = record(&data, "s02");
    let cat = Catalog::open(&data.catalog()).unwrap();
    // Tamper with one file: flip a byte in the middle.
    let path = data.resolve(&cat.session(&bad).unwrap().mcap_path);
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&path, bytes).unwrap();

    // What a process that died left behind: one job running, one queued, one cancelled.
    let running = cat.create_job("verify", &json!({"session_ids": [good, bad]})).unwrap();
    assert_eq!(cat.claim_next_job().unwrap().unwrap().id, running.id);
    cat.add_job_result(running.id, Some(&good), &json!({"partial": true})).unwrap();
    let queued = cat.create_job("verify", &json!({"session_ids": [good]})).unwrap();
    let cancelled = cat.create_job("verify", &json!({"session_ids": [good]})).unwrap();
    cat.cancel_job(cancelled.id).unwrap();
    let unknown = cat.create_job("no-such-kind", &json!({"session_ids": [good]})).unwrap();

    let runner = Runner::start(data.clone(), Arc::new(Registry::builtin())).unwrap();
    let rerun = wait_final(&cat, running.id);
    assert_eq!(rerun.state, JobState::Succeeded, "{rerun:?}");
    assert_eq!((rerun.items_done, rerun.items_total, rerun.progress), (2, 2, 1.0));
    let results = cat.job_results(running.id).unwrap();
    assert_eq!(results.len(), 2, "the partial result of the dead run is gone: {results:?}");
    let by_session =
        |id: &str| results.iter().find(|r| r.session_id.as_deref() == Some(id)).unwrap().result.clone();
    assert_eq!(by_session(&good)["ok"], true);
    let tampered = by_session(&bad);
    assert_eq!(tampered["ok"], false);
    assert_eq!(tampered["sha256"]["ok"], false);
    assert!(!tampered["mismatches"].as_array().unwrap().is_empty());
    assert_eq!(wait_final(&cat, queued.id).state, JobState::Succeeded);
    assert_eq!(cat.job(cancelled.id).unwrap().state, JobState::Cancelled);
    let u = wait_final(&cat, unknown.id);
    assert_eq!(u.state, JobState::Failed);
    assert!(u.error.unwrap().contains("no-such-kind"));
    runner.stop();
}
