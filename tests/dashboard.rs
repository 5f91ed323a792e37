//! The dashboard in a real browser: headless Chromium loads `/?token=…` from a running
//! server and the session list must render from the API.
//!
//! Needs `chromium` (Debian: `apt-get install -y chromium`; override the binary with
//! `CHROMIUM=/path`). Without it the test prints "skipped: chromium not installed" and
//! passes — unless `GRASPDB_REQUIRE_CHROMIUM=1` (set in CI after installing it), which
//! makes a missing browser a failure. `GRASPDB_SKIP_CHROMIUM=1` skips it on purpose.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use graspdb::catalog::{Catalog, NewSession, SessionState};

fn chromium() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    ["/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"]
        .into_iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_session_list_renders_in_a_browser() {
    if std::env::var("GRASPDB_SKIP_CHROMIUM").is_ok_and(|v| v == "1") {
        eprintln!("skipped: GRASPDB_SKIP_CHROMIUM=1");
        return;
    }
    let Some(browser) = chromium() else {
        let required = std::env::var("GRASPDB_REQUIRE_CHROMIUM").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "GRASPDB_REQUIRE_CHROMIUM=1 but chromium is not installed (apt-get install -y chromium)"
        );
        eprintln!("skipped: chromium not installed (apt-get install -y chromium; or set CHROMIUM=/path)");
        println!("skipped: chromium not installed");
        return;
    };
    let s = api_common::Server::start().await;
    // Three sessions straight into the catalog (no recording needed to render a list).
    let mut cat: Catalog = s.catalog();
    let sc = cat.ensure_scenario("browser-demo").unwrap();
    let su = cat.ensure_subject("s07").unwrap();
    let mut ids = Vec::new();
    for i in 0..3u64 {
        let id = uuid::Uuid::now_v7().to_string();
        cat.create_session(&NewSession {
            id: &id,
            scenario_id: sc.id,
            subject_id: su.id,
            labels: &BTreeMap::new(),
            started_ns: 1_797_120_000_000_000_000 + i,
            mcap_path: &format!("sessions/2026/12/{id}.mcap"),
        })
        .unwrap();
        cat.finish_session(&id, SessionState::Complete, 1_797_120_010_000_000_000, 1234, "00", &[], None)
            .unwrap();
        ids.push(id);
    }
    let profile = tempfile::tempdir().unwrap();
    let url = format!("{}/?token={}", s.base, api_common::TOKEN);
    let mut cmd = Command::new(&browser);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--virtual-time-budget=5000",
    ])
    .arg(format!("--user-data-dir={}", profile.path().display()))
    .arg("--dump-dom")
    .arg(&url);
    let out =
        tokio::time::timeout(Duration::from_secs(90), tokio::task::spawn_blocking(move || cmd.output()))
            .await
            .expect("chromium finished within 90 s")
            .unwrap()
            .expect("chromium runs");
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "chromium failed: {}", String::from_utf8_lossy(&out.stderr));
    for id in &ids {
        assert!(dom.contains(&format!("data-session-id=\"{id}\"")), "session {id} not rendered; DOM:\n{dom}");
    }
    assert!(dom.contains("data-sessions-loaded=\"3\""), "the list reports 3 rows");
    assert!(dom.contains("data-device=\"tracker\""), "the device table rendered");
    assert!(dom.contains("browser-demo"));
    println!("checked: chromium {} rendered {} sessions", browser.display(), ids.len());
    s.stop().await;
}
