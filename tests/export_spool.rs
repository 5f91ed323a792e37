//! A BIDS export killed midway leaves its spool folder in `<data>/exports/`; the next
//! start removes it, and a new export works and leaves nothing behind.
#![allow(clippy::unwrap_used)]

mod api_common;
mod common;

use std::io::Read;
use std::path::Path;

use api_common::Server;
use graspdb::paths::DataDir;

fn spools(exports: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(exports)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("spool-"))
        .collect();
    names.sort();
    names
}

/// Issue 12, item 6: spool folders of a crashed export were never cleaned.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_removes_the_spool_of_a_killed_export_and_a_new_export_works() {
    let dir = tempfile::tempdir().unwrap();
    let recorded = common::graspdb(
        dir.path(),
        &["--json", "record", "--scenario", "mug-top", "--subject", "s01", "--duration", "1s"],
    );
    assert_eq!(common::json_of(&recorded)["state"], "complete");

    // What a kill -9 during a BIDS export leaves: its spool folder, half written.
    let exports = dir.path().join("exports");
    let left = exports.join("spool-0190f0f0-0000-7000-8000-00000000dead");
    std::fs::create_dir_all(left.join("sub-s01")).unwrap();
    std::fs::write(left.join("00000001"), vec![b'1'; 100_000]).unwrap();
    std::fs::write(left.join("00000002"), b"onset\tduration\n").unwrap();
    assert_eq!(spools(&exports).len(), 1);

    // Any start cleans it.
    let out = common::graspdb(dir.path(), &["sessions", "list"]);
    assert!(out.status.success());
    assert!(spools(&exports).is_empty(), "{:?}", spools(&exports));
    assert!(String::from_utf8_lossy(&out.stderr).contains("did not finish"));

    // A new export works and removes its own spool.
    let s = Server::start_in(DataDir::create(dir.path()).unwrap()).await;
    let r = s.get("/api/v1/datasets?subject=s01&format=bids-motion").send().await.unwrap();
    assert_eq!(r.status(), 200);
    let body = r.bytes().await.unwrap();
    let mut names = Vec::new();
    let mut archive = tar::Archive::new(&body[..]);
    for entry in archive.entries().unwrap() {
        let mut e = entry.unwrap();
        names.push(e.path().unwrap().to_string_lossy().to_string());
        let mut data = Vec::new();
        e.read_to_end(&mut data).unwrap();
        assert!(!data.is_empty());
    }
    assert!(names.iter().any(|n| n.ends_with("_tracksys-tracker_run-1_motion.tsv")), "{names:?}");
    assert!(names.contains(&"manifest.json".to_string()));
    s.stop().await;
    // The export's writer thread removes its spool once the archive is written.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while !spools(&exports).is_empty() && std::time::Instant::now() < deadline {
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(spools(&exports).is_empty(), "{:?}", spools(&exports));
}
