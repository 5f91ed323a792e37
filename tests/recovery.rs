//! A recorder killed with SIGKILL: the next start recovers the session.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use graspdb::archive;

#[test]
fn kill_9_then_any_start_recovers_an_indexed_file_missing_at_most_one_second() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(common::bin())
        .arg("--data-dir")
        .arg(dir.path())
        .args(["record", "--scenario", "crash", "--subject", "s01", "--duration", "60s"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the file, then record for 3.5 s more.
    let deadline = Instant::now() + Duration::from_secs(30);
    let file = loop {
        let found = walk(&dir.path().join("sessions"));
        if let Some(f) = found {
            break f;
        }
        assert!(Instant::now() < deadline, "no session file appeared");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(3500));
    let killed_ns = common::now_ns();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    // Any start of the program recovers.
    let list = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    let sessions = list.as_array().unwrap();
    assert_eq!(sessions.len(), 1);
    assert_eq!(sessions[0]["state"], "interrupted");
    assert!(!file.with_extension("mcap.partial").exists());
    assert!(!file.with_extension("mcap.recovering").exists());

    // The file is now complete: the strict, indexed reader of the mcap crate opens it.
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary section");
    let stats = summary.stats.expect("statistics");
    let mut last_log = 0;
    let mut n = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        last_log = last_log.max(m.log_time);
        n += 1;
    }
    assert_eq!(n, stats.message_count);
    assert!(n > 240 * 3, "only {n} messages survived");
    let lost_s = (killed_ns as f64 - last_log as f64) / 1e9;
    assert!(lost_s <= 1.0, "lost {lost_s:.3} s of data");

    // The catalog agrees with the recovered file.
    let show = common::json_of(&common::graspdb(
        dir.path(),
        &["--json", "sessions", "show", sessions[0]["id"].as_str().unwrap()],
    ));
    assert_eq!(show["sha256"], archive::sha256_file(&file).unwrap());
    let tf = show["streams"].as_array().unwrap().iter().find(|s| s["topic"] == "/tracker/tf").unwrap();
    let scanned = archive::scan(&file).unwrap();
    let tf_scan = scanned.channels.iter().find(|c| c.topic == "/tracker/tf").unwrap();
    assert_eq!(tf["messages"].as_u64().unwrap(), tf_scan.messages);

    // Recovering again finds nothing to do.
    let again = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "recover"]));
    assert_eq!(again.as_array().unwrap().len(), 0);
}

fn walk(dir: &std::path::Path) -> Option<std::path::PathBuf> {
    for entry in std::fs::read_dir(dir).ok()? {
        let path = entry.ok()?.path();
        if path.is_dir() {
            if let Some(f) = walk(&path) {
                return Some(f);
            }
        } else if path.extension().is_some_and(|e| e == "mcap") {
            return Some(path);
        }
    }
    None
}
