//! `graspdb serve` at the process boundary: what it prints when it starts.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Starts `graspdb serve` on a free port, collects what it prints on stdout when it starts,
/// then stops it with SIGTERM and waits for it.
fn start_and_stop(dir: &Path, json: bool) -> String {
    let mut cmd = Command::new(common::bin());
    cmd.arg("--data-dir").arg(dir);
    if json {
        cmd.arg("--json");
    }
    let mut child = cmd
        .args(["serve", "--listen", "127.0.0.1:0"])
        .env_remove("GRASPDB_TOKEN")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = crossbeam_channel::bounded::<String>(64);
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut text = String::new();
    loop {
        let line = rx.recv_timeout(Duration::from_secs(120)).expect("serve prints its banner");
        text.push_str(&line);
        text.push('\n');
        if (json && line == "}") || (!json && line.starts_with("access token")) {
            break;
        }
    }
    // Whatever follows the banner at once belongs to it.
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(2)) {
        text.push_str(&line);
        text.push('\n');
    }
    let pid = child.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "serve ended with {status}");
    text
}

#[test]
fn a_generated_token_is_printed_only_when_it_is_created() {
    let dir = tempfile::tempdir().unwrap();
    let token_file = dir.path().join("api-token");

    let first = start_and_stop(dir.path(), false);
    let token = std::fs::read_to_string(&token_file).unwrap().trim().to_string();
    assert!(token.len() >= 16, "{token:?}");
    assert!(first.contains(&token), "the new token is shown once: {first}");
    assert!(first.contains(&token_file.display().to_string()), "{first}");

    // Every later start (each one lands in the journal) names the file, not the token.
    let second = start_and_stop(dir.path(), false);
    assert!(!second.contains(&token), "the token is printed again: {second}");
    assert!(second.contains(&token_file.display().to_string()), "{second}");

    let json: serde_json::Value = serde_json::from_str(&start_and_stop(dir.path(), true)).unwrap();
    assert!(json["token"].is_null(), "{json}");
    assert_eq!(json["token_file"], token_file.display().to_string());
    assert!(json["address"].as_str().unwrap().starts_with("http://127.0.0.1:"), "{json}");
    // The file is unchanged by the later starts.
    assert_eq!(std::fs::read_to_string(&token_file).unwrap().trim(), token);
}
