//! A recorder killed with SIGKILL: the next start recovers the session, also when the
//! recovery itself is killed at any step or two processes recover at once.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use graspdb::archive;
use graspdb::archive::recover::{FAULT_ENV, FAULT_EXIT_CODE, PAUSE_ENV, RECOVERY_STEPS};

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
    let tf = show["streams"].as_array().unwrap().iter().find(|s| s["topic"] == "/tf").unwrap();
    let scanned = archive::scan(&file).unwrap();
    let tf_scan = scanned.channels.iter().find(|c| c.topic == "/tf").unwrap();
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

/// Records into `dir` and kills the recorder with SIGKILL once `secs` of data are on disk;
/// returns the session file's path relative to `dir`.
fn killed_recording(dir: &Path, secs: f64) -> PathBuf {
    let mut child = Command::new(common::bin())
        .arg("--data-dir")
        .arg(dir)
        .args(["record", "--scenario", "crash", "--subject", "s01", "--duration", "60s"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let file = loop {
        if let Some(f) = walk(&dir.join("sessions")) {
            break f;
        }
        assert!(Instant::now() < deadline, "no session file appeared");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_secs_f64(secs));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    file.strip_prefix(dir).unwrap().to_path_buf()
}

/// A copy of a data directory (no process uses it: the catalog's WAL is copied too).
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// The names in the session file's folder.
fn files_beside(file: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(file.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    names
}

/// Starts the program once (`sessions list`) with `env` set; returns its output.
fn start_with(dir: &Path, env: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = Command::new(common::bin());
    cmd.arg("--data-dir").arg(dir).args(["sessions", "list"]);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

/// The only session of `dir`, with its streams (`sessions show --json`).
fn only_session(dir: &Path) -> serde_json::Value {
    let list = common::json_of(&common::graspdb(dir, &["--json", "sessions", "list"]));
    let sessions = list.as_array().unwrap();
    assert_eq!(sessions.len(), 1, "{list}");
    let id = sessions[0]["id"].as_str().unwrap();
    common::json_of(&common::graspdb(dir, &["--json", "sessions", "show", id]))
}

/// Messages per topic of a session as the catalog has them.
fn catalog_counts(show: &serde_json::Value) -> BTreeMap<String, u64> {
    show["streams"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["topic"].as_str().unwrap().to_string(), s["messages"].as_u64().unwrap()))
        .collect()
}

/// The session of `dir` ended `interrupted` with `expected` messages per topic, in one
/// complete indexed file the catalog's checksum matches, and nothing else beside it.
fn assert_recovered(dir: &Path, file: &Path, expected: &BTreeMap<String, u64>, case: &str) {
    let show = only_session(dir);
    assert_eq!(show["state"], "interrupted", "{case}: {show}");
    let file = dir.join(file);
    assert_eq!(files_beside(&file), vec![file.file_name().unwrap().to_string_lossy().to_string()], "{case}");
    assert_eq!(&catalog_counts(&show), expected, "{case}");
    assert_eq!(show["sha256"], archive::sha256_file(&file).unwrap(), "{case}");
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary section");
    let total: u64 = expected.values().sum();
    assert_eq!(summary.stats.expect("statistics").message_count, total, "{case}");
    let mut read = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap();
        read += 1;
    }
    assert_eq!(read, total, "{case}");
}

/// Issue 12, item 2: killed between `rename(<id>.mcap -> .partial)` and
/// `rename(.recovering -> <id>.mcap)`, the next start marked the session `failed`
/// ("nothing was recorded") and left the data in `.partial` and `.recovering`. Now every
/// step is restartable: a kill at any step, then another kill at any step of the restart,
/// and the start after that ends the session `interrupted` with every recoverable message.
#[test]
fn a_recovery_killed_at_any_step_is_finished_by_the_next_start() {
    let crashed = tempfile::tempdir().unwrap();
    // 2 s after the file appears: more than a second of tracker frames flushed, even when
    // the devices took a while to start streaming (a tracker configured over its paced line).
    let file = killed_recording(crashed.path(), 2.0);
    // What an uninterrupted recovery keeps.
    let clean = tempfile::tempdir().unwrap();
    copy_dir(crashed.path(), clean.path());
    let expected = catalog_counts(&only_session(clean.path()));
    assert!(expected.get("/tf").is_some_and(|&n| n > 240), "{expected:?}");

    for first in RECOVERY_STEPS {
        for second in std::iter::once(None).chain(RECOVERY_STEPS.map(Some)) {
            let case = format!("killed at {first}, then at {second:?}");
            let dir = tempfile::tempdir().unwrap();
            copy_dir(crashed.path(), dir.path());
            let out = start_with(dir.path(), &[(FAULT_ENV, first)]);
            assert_eq!(out.status.code(), Some(FAULT_EXIT_CODE), "{case}: the hook did not fire");
            if first == "original-moved" {
                // The state the issue found: no `<id>.mcap`, the data in the two others.
                let names = files_beside(&dir.path().join(&file));
                assert!(names.iter().all(|n| !n.ends_with(".mcap")), "{names:?}");
                assert_eq!(names.len(), 2, "{names:?}");
            }
            if let Some(second) = second {
                let out = start_with(dir.path(), &[(FAULT_ENV, second)]);
                let code = out.status.code();
                assert!(code == Some(0) || code == Some(FAULT_EXIT_CODE), "{case}: {code:?}");
            }
            assert_recovered(dir.path(), &file, &expected, &case);
        }
    }
}

/// Issue 12, item 3: two processes starting at once both wrote the same `.recovering` and
/// the session stayed `recording` beside a garbage file. Now the second waits for the
/// first (with a message) and finds the session already recovered.
#[test]
fn two_recoverers_at_once_leave_one_clean_interrupted_session() {
    let dir = tempfile::tempdir().unwrap();
    let file = killed_recording(dir.path(), 1.5);
    let clean = tempfile::tempdir().unwrap();
    copy_dir(dir.path(), clean.path());
    let expected = catalog_counts(&only_session(clean.path()));

    // The first recoverer stops for 2 s in the middle of writing the copy...
    let first = Command::new(common::bin())
        .arg("--data-dir")
        .arg(dir.path())
        .args(["sessions", "list"])
        .env(PAUSE_ENV, "copying:2000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let recovering = dir.path().join(&file).with_extension("mcap.recovering");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !recovering.exists() {
        assert!(Instant::now() < deadline, "the first recoverer never started its copy");
        std::thread::sleep(Duration::from_millis(5));
    }
    // ...while a second process starts on the same data directory.
    let second = start_with(dir.path(), &[]);
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));

    assert_recovered(dir.path(), &file, &expected, "two recoverers");
    let said = String::from_utf8_lossy(&second.stderr);
    assert!(said.contains("waiting for it"), "{said}");
    assert!(said.contains("already interrupted"), "{said}");
}

/// Issue 12, item 6: `sessions recover --json` printed `[]` right after its own start had
/// recovered the session. It reports what this invocation's start did.
#[test]
fn sessions_recover_reports_what_its_own_start_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let file = killed_recording(dir.path(), 1.0);
    let reports = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "recover"]));
    let reports = reports.as_array().unwrap();
    assert_eq!(reports.len(), 1, "{reports:?}");
    let id = file.file_stem().unwrap().to_string_lossy().to_string();
    assert_eq!(reports[0]["session"], id.as_str());
    assert!(reports[0]["skipped"].is_null(), "{:?}", reports[0]);
    let show = only_session(dir.path());
    let total: u64 = catalog_counts(&show).values().sum();
    assert_eq!(reports[0]["messages"].as_u64().unwrap(), total);
    assert_eq!(reports[0]["recovered_bytes"], show["bytes"]);
    // A second run has nothing left to do.
    let again = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "recover"]));
    assert_eq!(again.as_array().unwrap().len(), 0);
}
