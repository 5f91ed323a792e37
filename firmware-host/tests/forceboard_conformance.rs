//! Golden conformance data for the force-board codec: `tests/conformance/forceboard/*.bin`
//! paired with `*.json` (required channel count, or null, and the events).
//!
//! `cargo test -p firmware-host --test forceboard_conformance -- --ignored regenerate_conformance`
//! rewrites the files from the recipes below; the other tests check them, once
//! directly and once streamed through a real pty pair and the driver's read path.

mod common;

use common::{assert_golden_decodes, check_recipe, golden_files, to_value, write_golden, Golden};
use firmware_host::forceboard::codec::*;
use serde_json::json;

const DEVICE: &str = "forceboard";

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

#[test]
#[ignore = "rewrites the golden files"]
fn regenerate_conformance() {
    for c in cases() {
        let doc = json!({ "channels": c.channels, "events": to_value(&c.events) });
        write_golden(DEVICE, c.name, &c.bytes, &doc);
    }
}

/// The required channel count a golden file is decoded with.
fn channels(g: &Golden) -> Option<u8> {
    g.doc["channels"].as_u64().map(|n| n as u8)
}

#[test]
fn golden_files_decode() {
    assert_golden_decodes(DEVICE, 3, "directly", |g| to_value(&decode_all(&g.bytes, channels(g))));
}

#[test]
fn golden_files_match_recipes() {
    let files = golden_files(DEVICE, 3);
    for c in cases() {
        let file = check_recipe(&files, c.name, &c.bytes, &to_value(&c.events));
        assert_eq!(channels(file), c.channels);
    }
}

/// Streams each golden file through a pty pair and the driver's read path.
#[test]
fn golden_files_over_pty() {
    assert_golden_decodes(DEVICE, 3, "over pty", |g| {
        let mut decoder = Decoder::new();
        decoder.set_channels(channels(g));
        to_value(&common::over_pty(decoder, &g.bytes, 13))
    });
}
