//! A writer that cannot write (a file-size limit, a full disk): the session stops at once,
//! ends in a state that says why, keeps what was written readable, and shows it on the CLI
//! (exit code, `--json`), the API (`GET /sessions/{id}`, `/live`, `/metrics`) and on disk.
//!
//! The file-size limit is real (`ulimit -f` in `sh`, so RLIMIT_FSIZE for the child). The full
//! disk is a real small tmpfs when this test runs as root and `mount` works; otherwise those
//! tests print "skipped" and pass, unless `GRASPDB_REQUIRE_TMPFS=1` (CI) makes that a failure.
#![allow(clippy::unwrap_used)] // the helpers below are test code too

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use graspdb::archive;

/// The session's requested length; a failed writer must end it long before.
const DURATION_SECS: u64 = 30;
/// `ulimit -f` in 512-byte blocks (dash): 6 MiB, a few seconds of the default sensor set.
const LIMIT_BLOCKS: u64 = 12 * 1024;

/// `graspdb --data-dir dir ARGS` under `ulimit -f blocks`.
fn limited(dir: &Path, blocks: u64, args: &[&str]) -> Command {
    let mut c = Command::new("sh");
    c.arg("-c")
        .arg(format!("ulimit -f {blocks} && exec \"$0\" \"$@\""))
        .arg(common::bin())
        .arg("--data-dir")
        .arg(dir)
        .args(args);
    c
}

fn session_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.join("sessions")];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}

/// Messages a streaming reader gets out of the file, and the file's own damage note.
fn readable_messages(path: &Path) -> (u64, Option<String>) {
    let summary = archive::scan(path).unwrap();
    (summary.channels.iter().map(|c| c.messages).sum(), summary.damage)
}

/// What a failed session must look like on disk and in the catalog (`sessions show`).
fn assert_failed_session_is_honest(dir: &Path, report: &serde_json::Value, cause: &str) {
    let state = report["state"].as_str().unwrap();
    assert!(state == "failed" || state == "interrupted", "{report}");
    let error = report["error"].as_str().unwrap_or_default();
    assert!(error.contains("the writer failed") && error.contains(cause), "{error}");
    assert!(report["writer_error"].as_str().unwrap_or_default().contains(cause), "{report}");
    // Stopped at the failure, not at the requested duration.
    let secs = report["duration_secs"].as_f64().unwrap();
    assert!(secs < (DURATION_SECS / 2) as f64, "ran {secs} s of {DURATION_SECS} s");

    let file = PathBuf::from(report["file"].as_str().unwrap());
    let (messages, _) = readable_messages(&file);
    let counted: u64 =
        report["streams"].as_array().unwrap().iter().map(|s| s["messages"].as_u64().unwrap()).sum();
    assert!(messages > 100, "only {messages} messages readable");
    assert_eq!(messages, counted, "the report counts what the file holds");

    let id = report["session"].as_str().unwrap();
    let show = common::json_of(&common::graspdb(dir, &["--json", "sessions", "show", id]));
    if state == "failed" && show["state"] == "interrupted" {
        // That start (without the limit) had room: it indexed the file kept as written.
        let shown = show["error"].as_str().unwrap();
        assert!(shown.contains(cause) && shown.contains("indexed at a later start"), "{shown}");
        let bytes = std::fs::read(&file).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("an indexed file");
        assert_eq!(summary.stats.unwrap().message_count, messages);
    } else {
        assert_eq!(show["state"], state);
        assert_eq!(show["error"], report["error"]);
    }
    assert_eq!(show["sha256"], archive::sha256_file(&file).unwrap());
    let in_catalog: u64 =
        show["streams"].as_array().unwrap().iter().map(|s| s["messages"].as_u64().unwrap()).sum();
    assert_eq!(in_catalog, messages);
    assert!(!file.with_extension("mcap.recovering").exists());
}

fn record_json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "record printed no JSON report ({e}); status {}, stderr: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

#[test]
fn a_file_size_limit_stops_the_recording_at_once_with_a_message_and_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    // The catalog exists before the limit applies (as it would on a lab box).
    common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    let started = Instant::now();
    let out = limited(
        dir.path(),
        LIMIT_BLOCKS,
        &["--json", "record", "--scenario", "limit", "--subject", "s01", "--duration", "30s"],
    )
    .output()
    .unwrap();
    let wall = started.elapsed();
    // Not killed by SIGXFSZ (exit 153 from the shell's view): an ordinary error exit.
    assert_eq!(out.status.code(), Some(1), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("File too large"), "{stderr}");
    assert!(wall < Duration::from_secs(DURATION_SECS), "ran {wall:?}");
    let report = record_json(&out);
    assert_failed_session_is_honest(dir.path(), &report, "File too large");
}

/// A tmpfs of `size` mounted on `at`, unmounted on drop; None when this is not possible here.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Option<Self> {
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self(at.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_the_recording_at_once_and_the_row_leaves_recording() {
    let dir = tempfile::tempdir().unwrap();
    let Some(_fs) = Tmpfs::mount(dir.path(), "8m") else {
        common::skip_without_peer("GRASPDB_REQUIRE_TMPFS", "cannot mount a tmpfs here (needs root)");
        return;
    };
    common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    let out = common::graspdb(
        dir.path(),
        &["--json", "record", "--scenario", "full", "--subject", "s01", "--duration", "30s"],
    );
    assert_eq!(out.status.code(), Some(1), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let report = record_json(&out);
    assert_failed_session_is_honest(dir.path(), &report, "No space left on device");
    // No room for an indexed copy: the file is kept as written, and the row says so.
    assert_eq!(report["state"], "failed", "{report}");
    assert!(report["error"].as_str().unwrap().contains("kept as written"), "{report}");
}

#[test]
fn a_start_on_a_full_disk_leaves_no_file_and_no_session_row() {
    let dir = tempfile::tempdir().unwrap();
    let Some(_fs) = Tmpfs::mount(dir.path(), "3m") else {
        common::skip_without_peer("GRASPDB_REQUIRE_TMPFS", "cannot mount a tmpfs here (needs root)");
        return;
    };
    common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    // The scenario and subject rows exist; then the disk fills up.
    let out = common::graspdb(
        dir.path(),
        &["record", "--scenario", "full", "--subject", "s01", "--duration", "1s"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let before = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    // An open connection keeps the catalog's WAL and shared-memory files (and their space),
    // so it is the session file that finds the disk full, as on a box whose disk fills up.
    let _catalog = graspdb::catalog::Catalog::open(&dir.path().join("graspdb.sqlite")).unwrap();
    let filler = dir.path().join("filler");
    let mut f = std::fs::File::create(&filler).unwrap();
    let block = vec![0u8; 4096];
    while std::io::Write::write_all(&mut f, &block).is_ok() {}
    drop(f);
    let files_before = session_files(dir.path());

    let out = common::graspdb(
        dir.path(),
        &["record", "--scenario", "full", "--subject", "s01", "--duration", "5s"],
    );
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("No space left on device") || stderr.contains("disk is full"), "{stderr}");
    assert_eq!(session_files(dir.path()), files_before, "a refused start left a file");
    std::fs::remove_file(&filler).unwrap();
    let after = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    assert_eq!(after, before, "a refused start left a catalog row");
}

// ---- the API ------------------------------------------------------------------------------

const TOKEN: &str = "full-disk-test-token-0123";

/// `graspdb serve` on 127.0.0.1:0 under a file-size limit; its base URL.
fn serve_limited(dir: &Path, blocks: u64) -> (Child, String) {
    let mut child = limited(dir, blocks, &["--json", "serve", "--listen", "127.0.0.1:0", "--token", TOKEN])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    // Read stdout to its end on a thread: a closed pipe would fail the server's next print.
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(rest) = line.split("\"address\": \"").nth(1) {
                let _ = tx.send(rest.split('"').next().unwrap_or_default().trim_end_matches('/').to_string());
            }
        }
    });
    let base = rx.recv_timeout(Duration::from_secs(60)).expect("serve printed its address");
    (child, base)
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_the_api_a_file_size_limit_ends_the_session_failed_on_live_show_and_metrics() {
    let dir = tempfile::tempdir().unwrap();
    common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    let (child, base) = serve_limited(dir.path(), LIMIT_BLOCKS);
    let _server = Killed(child);
    let client = reqwest::Client::builder().timeout(Duration::from_secs(60)).build().unwrap();
    let post = |path: &str, body: serde_json::Value| {
        client.post(format!("{base}/api/v1{path}")).bearer_auth(TOKEN).json(&body).send()
    };
    assert_eq!(post("/scenarios", serde_json::json!({"name": "limit"})).await.unwrap().status(), 201);
    assert_eq!(post("/subjects", serde_json::json!({"code": "s01"})).await.unwrap().status(), 201);
    let r = post(
        "/sessions",
        serde_json::json!({"scenario": "limit", "subject": "s01", "duration_secs": DURATION_SECS}),
    )
    .await
    .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<serde_json::Value>().await.unwrap()["id"].as_str().unwrap().to_string();

    // `/live` until its `end` event: the final state and the error.
    let started = Instant::now();
    let mut live =
        client.get(format!("{base}/api/v1/sessions/{id}/live")).bearer_auth(TOKEN).send().await.unwrap();
    assert_eq!(live.status(), 200);
    let mut text = String::new();
    while !text.contains("event: end") {
        match live.chunk().await.unwrap() {
            Some(c) => text.push_str(&String::from_utf8_lossy(&c)),
            None => break,
        }
    }
    assert!(started.elapsed() < Duration::from_secs(DURATION_SECS), "the session ran on");
    let end_data = text.split("event: end").nth(1).and_then(|t| t.split("data: ").nth(1)).unwrap();
    let end: serde_json::Value = serde_json::from_str(end_data.lines().next().unwrap()).unwrap();
    assert_eq!(end["state"], "failed", "{end}");
    assert!(end["error"].as_str().unwrap().contains("File too large"), "{end}");

    let get = |path: String| client.get(format!("{base}{path}")).bearer_auth(TOKEN).send();
    let show: serde_json::Value = get(format!("/api/v1/sessions/{id}")).await.unwrap().json().await.unwrap();
    assert_eq!(show["state"], "failed");
    assert_eq!(show["error"], end["error"]);
    assert!(show["live"].is_null());
    assert!(show["duration_secs"].as_f64().unwrap() < (DURATION_SECS / 2) as f64, "{show}");
    let counted: u64 =
        show["streams"].as_array().unwrap().iter().map(|s| s["messages"].as_u64().unwrap()).sum();

    // The file is served (not 409) and holds what the catalog counts.
    let r = get(format!("/api/v1/sessions/{id}/mcap")).await.unwrap();
    assert_eq!(r.status(), 200);
    let bytes = r.bytes().await.unwrap();
    let copy = dir.path().join("download.mcap");
    std::fs::write(&copy, &bytes).unwrap();
    let (messages, _) = readable_messages(&copy);
    assert!(messages > 100);
    assert_eq!(messages, counted);

    let metrics = get("/metrics".into()).await.unwrap().text().await.unwrap();
    assert!(metrics.contains("graspdb_writer_failures_total 1"), "{metrics}");
    assert!(metrics.contains("graspdb_sessions{state=\"failed\"} 1"), "{metrics}");
}
