//! Golden conformance data for the force-board codec: `tests/conformance/forceboard/*.bin`
//! paired with `*.json` (required channel count, or null, and the events).
//!
//! `cargo test -p firmware-host --test forceboard_conformance -- --ignored regenerate_conformance`
//! rewrites the files from the recipes below; the other tests check them, once
//! directly and once streamed through a real pty pair and the driver's read path.

mod common;

use firmware_host::forceboard::codec::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/conformance/forceboard")
}

fn counts(n: usize, k: u16) -> Vec<u16> {
    (0..n as u16).map(|c| (k * 97 + c * 131) % 1024).collect()
}

struct Case {
    name: &'static str,
    channels: Option<u8>,
    bytes: Vec<u8>,
    events: Vec<Event>,
}

impl Case {
    fn new(name: &'static str, channels: Option<u8>) -> Self {
        Case { name, channels, bytes: Vec::new(), events: Vec::new() }
    }

    fn line(&mut self, c: Vec<u16>) {
        self.bytes.extend(encode_reading(&c));
        self.events.push(Event::Reading(Reading { counts: c }));
    }

    fn raw(&mut self, bytes: &[u8], event: Event) {
        self.bytes.extend(bytes);
        self.events.push(event);
    }
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();

    let mut c = Case::new("stream_5ch", Some(5));
    (0..10).for_each(|k| c.line(counts(5, k)));
    c.raw(b"0,0,0,0,0\r\n", Event::Reading(Reading { counts: vec![0; 5] }));
    c.raw(b"1023,1023,1023,1023,1023\n", Event::Reading(Reading { counts: vec![1023; 5] }));
    out.push(c);

    let mut c = Case::new("channel_change", None);
    (0..3).for_each(|k| c.line(counts(3, k)));
    (0..3).for_each(|k| c.line(counts(8, k)));
    c.line(vec![7]);
    out.push(c);

    let mut c = Case::new("bad_lines", Some(4));
    c.line(counts(4, 1));
    c.raw(b"1,2,3\n", Event::Error(DecodeError::WrongCount { expected: 4, got: 3, skipped: 6 }));
    c.raw(b"1,2,3,1024\n", Event::Error(DecodeError::OutOfRange { field: 3, value: 1024, skipped: 11 }));
    c.raw(b"1,,3,4\n", Event::Error(DecodeError::BadNumber { field: 1, text: String::new(), skipped: 7 }));
    c.raw(b"1, 2,3,4\n", Event::Error(DecodeError::BadNumber { field: 1, text: " 2".into(), skipped: 9 }));
    c.raw(
        b"00001,2,3,4\n",
        Event::Error(DecodeError::BadNumber { field: 0, text: "00001".into(), skipped: 12 }),
    );
    c.raw(b"\n", Event::Error(DecodeError::Empty { skipped: 1 }));
    c.raw(b"1,2,3,4,5,6,7,8,9\n", Event::Error(DecodeError::TooManyFields { got: 9, skipped: 18 }));
    let long = [b'5'; 100];
    c.raw(&long, Event::Error(DecodeError::LineTooLong { skipped: 101 }));
    c.bytes.push(b'\n');
    c.line(counts(4, 2));
    c.raw(
        b"\x01\x02garbage!\n",
        Event::Error(DecodeError::BadNumber { field: 0, text: "\u{1}\u{2}garbage!".into(), skipped: 11 }),
    );
    c.line(counts(4, 3));
    c.raw(b"12,34", Event::Error(DecodeError::Truncated { skipped: 5 }));
    out.push(c);

    out
}

fn to_value<T: serde::Serialize>(v: &T) -> Value {
    serde_json::from_str(&serde_json::to_string(v).expect("serialise")).expect("reparse")
}

#[test]
#[ignore = "rewrites the golden files"]
fn regenerate_conformance() {
    std::fs::create_dir_all(dir()).expect("mkdir");
    for c in cases() {
        let doc = json!({ "channels": c.channels, "events": to_value(&c.events) });
        let text = serde_json::to_string_pretty(&doc).expect("json") + "\n";
        std::fs::write(dir().join(format!("{}.bin", c.name)), &c.bytes).expect("write bin");
        std::fs::write(dir().join(format!("{}.json", c.name)), text).expect("write json");
    }
}

/// (name, bytes, channels, expected events)
fn golden() -> Vec<(String, Vec<u8>, Option<u8>, Value)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir())
        .expect("conformance dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    paths.sort();
    let out: Vec<_> = paths
        .into_iter()
        .map(|bin| {
            let doc: Value =
                serde_json::from_str(&std::fs::read_to_string(bin.with_extension("json")).expect("json"))
                    .expect("parse json");
            let channels = doc["channels"].as_u64().map(|n| n as u8);
            let name = bin.file_stem().expect("stem").to_string_lossy().to_string();
            (name, std::fs::read(&bin).expect("bin"), channels, doc["events"].clone())
        })
        .collect();
    assert!(out.len() >= 3, "golden files missing: run regenerate_conformance");
    out
}

#[test]
fn golden_files_decode() {
    for (name, bytes, channels, want) in golden() {
        assert_eq!(to_value(&decode_all(&bytes, channels)), want, "{name}");
    }
}

#[test]
fn golden_files_match_recipes() {
    let files = golden();
    for c in cases() {
        let (_, bytes, channels, want) =
            files.iter().find(|f| f.0 == c.name).unwrap_or_else(|| panic!("{} missing", c.name));
        assert_eq!(bytes, &c.bytes, "{}: bytes differ from recipe", c.name);
        assert_eq!(*channels, c.channels);
        assert_eq!(want, &to_value(&c.events), "{}: json differs from recipe", c.name);
    }
}

/// Streams each golden file through a pty pair and the driver's read path.
#[test]
fn golden_files_over_pty() {
    for (name, bytes, channels, want) in golden() {
        let mut decoder = Decoder::new();
        decoder.set_channels(channels);
        let got = common::over_pty(decoder, &bytes, 13);
        assert_eq!(to_value(&got), want, "{name} over pty");
    }
}
