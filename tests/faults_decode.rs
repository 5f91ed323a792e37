//! Fault suite: `graspdb decode` over multi-megabyte dumps of every protocol decodes every
//! frame (the input is streamed through the codec in pieces, never pushed past its bound),
//! and a reader that closes the pipe early (`decode … | head`) ends the command quietly.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use firmware_host::forceboard::codec::encode_reading;
use firmware_host::glove5dt::codec::{encode_sample, GloveSample};
use firmware_host::liberty::codec::{encode_ascii_into, encode_binary_into, StationRecord, DRIVER_ITEMS};

fn glove_dump(n: usize) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(9 * n);
    for i in 0..n {
        let k = (i % 251) as u8;
        let s = GloveSample { fingers: [k, 255 - k, k / 3, 40, 90], pitch: 128, roll: (i % 5) as u8 };
        bytes.extend_from_slice(&encode_sample(&s));
    }
    bytes
}

fn force_dump(n: usize) -> Vec<u8> {
    let mut bytes = Vec::new();
    for i in 0..n {
        let c = (i % 1024) as u16;
        bytes.extend_from_slice(&encode_reading(&[c, 1023 - c, 17, 512]));
    }
    bytes
}

fn liberty_record(i: u32) -> StationRecord {
    let mut r = StationRecord::new((i % 6 + 1) as u8);
    let x = i as f32 * 0.01;
    r.position = Some([x, 2.0, -x]);
    r.quaternion = Some([1.0, 0.0, 0.0, 0.0]);
    r.timestamp_ms = Some(i * 4);
    r.frame_count = Some(i / 6);
    r
}

fn liberty_binary_dump(n: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    for i in 0..n {
        encode_binary_into(&mut bytes, &liberty_record(i), &DRIVER_ITEMS);
    }
    bytes
}

fn liberty_ascii_dump(n: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    for i in 0..n {
        encode_ascii_into(&mut bytes, &liberty_record(i), &DRIVER_ITEMS);
    }
    bytes
}

/// Runs `decode --protocol` on the file; (frame lines, summary).
fn decode(dir: &Path, protocol: &str, file: &Path) -> (usize, serde_json::Value) {
    let out = common::graspdb(dir, &["decode", "--protocol", protocol, file.to_str().unwrap()]);
    assert!(out.status.success(), "{protocol}: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let summary: serde_json::Value = serde_json::from_str(lines.last().unwrap()).unwrap();
    (lines.len() - 1, summary["summary"].clone())
}

#[test]
fn decode_keeps_every_frame_of_multi_megabyte_dumps() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, Vec<u8>, usize); 4] = [
        ("glove5dt", "glove.bin", glove_dump(300_000), 300_000),
        ("forceboard", "force.txt", force_dump(250_000), 250_000),
        ("liberty", "liberty.bin", liberty_binary_dump(60_000), 60_000),
        ("liberty", "liberty.txt", liberty_ascii_dump(40_000), 40_000),
    ];
    for (protocol, name, bytes, frames) in cases {
        assert!(bytes.len() > 2 << 20, "{name}: {} bytes is not multi-megabyte", bytes.len());
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        let (lines, summary) = decode(dir.path(), protocol, &path);
        assert_eq!(summary["frames"], frames as u64, "{name}: {summary}");
        assert_eq!(summary["errors"], 0, "{name}: {summary}");
        assert_eq!(summary["bytes"], bytes.len() as u64, "{name}: {summary}");
        assert_eq!(lines, frames, "{name}: one JSON line per frame");
    }
}

#[test]
fn decode_into_a_closed_pipe_exits_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("glove.bin");
    std::fs::write(&path, glove_dump(200_000)).unwrap();
    let mut child = Command::new(common::bin())
        .args(["decode", "--protocol", "glove5dt", path.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut reader = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    for _ in 0..5 {
        first.clear();
        reader.read_line(&mut first).unwrap();
        assert!(first.starts_with("{\"sample\""), "{first}");
    }
    drop(reader); // what `head -5` does: close the pipe with output still to come
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
    assert_eq!(stderr, "", "nothing on stderr");
}

/// Every command's output goes through one writer that ends quietly when the reader has gone
/// (`graspdb openapi | head -3`: before, `print!` panicked with "failed printing to stdout").
#[test]
fn command_output_into_a_closed_pipe_exits_quietly() {
    let dir = tempfile::tempdir().unwrap();
    for args in [&["openapi"][..], &["--json", "openapi"][..]] {
        let mut child = Command::new(common::bin())
            .arg("--data-dir")
            .arg(dir.path())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut reader = BufReader::new(child.stdout.take().unwrap());
        let mut first = String::new();
        reader.read_line(&mut first).unwrap();
        assert!(first.starts_with('{'), "{first}");
        drop(reader); // the document is ~100 KB: far more than the pipe holds
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: stderr: {stderr}");
        assert!(!stderr.contains("panicked") && !stderr.contains("Broken pipe"), "{args:?}: {stderr}");
    }
}
