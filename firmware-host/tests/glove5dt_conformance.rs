//! Golden conformance data for the 5DT glove codec: `tests/conformance/glove5dt/*.bin`
//! paired with `*.json` (acknowledgements expected and the events).
//!
//! `cargo test -p firmware-host --test glove5dt_conformance -- --ignored regenerate_conformance`
//! rewrites the files from the recipes below; the other tests check them, once
//! directly and once streamed through a real pty pair and the driver's read path.

mod common;

use common::{assert_golden_decodes, check_recipe, golden_files, to_value, write_golden, Golden};
use firmware_host::glove5dt::codec::*;
use serde_json::json;

const DEVICE: &str = "glove5dt";

/// A deterministic sample; `k` = 3 and 7 put 0x80 into data bytes.
fn sample(k: u8) -> GloveSample {
    let f =
        |i: u8| if k % 4 == 3 && i == 1 { 0x80 } else { k.wrapping_mul(37).wrapping_add(i.wrapping_mul(51)) };
    GloveSample {
        fingers: [f(0), f(1), f(2), f(3), f(4)],
        pitch: 128u8.wrapping_add(k),
        roll: 127u8.wrapping_sub(k),
    }
}

struct Case {
    name: &'static str,
    acks: u32,
    bytes: Vec<u8>,
    events: Vec<Event>,
}

impl Case {
    fn new(name: &'static str, acks: u32) -> Self {
        Case { name, acks, bytes: Vec::new(), events: Vec::new() }
    }

    fn sample(&mut self, s: GloveSample) {
        self.bytes.extend(encode_sample(&s));
        self.events.push(Event::Sample(s));
    }

    fn raw(&mut self, bytes: &[u8], event: Option<Event>) {
        self.bytes.extend(bytes);
        self.events.extend(event);
    }
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();

    let mut c = Case::new("stream_samples", 0);
    (0..12).for_each(|k| c.sample(sample(k)));
    out.push(c);

    let mut c = Case::new("replies", 1);
    c.raw(&[ACK], Some(Event::Ack));
    let info = GloveInfo { version_major: 1, version_minor: 2, right_hand: true, pitch_roll: true };
    c.raw(&encode_info(&info), Some(Event::Info(info)));
    let left = GloveInfo { version_major: 3, version_minor: 0, right_hand: false, pitch_roll: false };
    c.raw(&encode_info(&left), Some(Event::Info(left)));
    c.sample(sample(1));
    out.push(c);

    let mut c = Case::new("garbage_and_truncation", 0);
    c.sample(sample(0));
    c.raw(b"\x01\x02garbage!", Some(Event::Error(DecodeError::Garbage { skipped: 10 })));
    c.sample(sample(1));
    let cut = encode_sample(&sample(2));
    c.raw(
        &cut[..5],
        Some(Event::Error(DecodeError::Truncated { kind: "sample", got: 5, expected: 9, skipped: 5 })),
    );
    c.sample(sample(3));
    let mut bad = encode_sample(&sample(4));
    bad[8] = bad[8].wrapping_add(1);
    let err = DecodeError::BadChecksum { expected: bad[8].wrapping_sub(1), got: bad[8], skipped: 9 };
    c.raw(&bad, Some(Event::Error(err)));
    c.sample(sample(5));
    c.raw(b"U", Some(Event::Error(DecodeError::Garbage { skipped: 1 })));
    c.sample(sample(6));
    let tail = encode_sample(&sample(8));
    c.raw(
        &tail[..6],
        Some(Event::Error(DecodeError::Truncated { kind: "sample", got: 6, expected: 9, skipped: 6 })),
    );
    out.push(c);

    out
}

#[test]
#[ignore = "rewrites the golden files"]
fn regenerate_conformance() {
    for c in cases() {
        let doc = json!({ "acks": c.acks, "events": to_value(&c.events) });
        write_golden(DEVICE, c.name, &c.bytes, &doc);
    }
}

/// The acknowledgements the decoder of a golden file is told to expect.
fn acks(g: &Golden) -> u32 {
    g.doc["acks"].as_u64().expect("acks") as u32
}

#[test]
fn golden_files_decode() {
    assert_golden_decodes(DEVICE, 3, "directly", |g| to_value(&decode_all(&g.bytes, acks(g))));
}

#[test]
fn golden_files_match_recipes() {
    let files = golden_files(DEVICE, 3);
    for c in cases() {
        let file = check_recipe(&files, c.name, &c.bytes, &to_value(&c.events));
        assert_eq!(acks(file), c.acks);
    }
}

/// Streams each golden file through a pty pair and the driver's read path.
#[test]
fn golden_files_over_pty() {
    assert_golden_decodes(DEVICE, 3, "over pty", |g| {
        let mut decoder = Decoder::new();
        for _ in 0..acks(g) {
            decoder.expect_ack();
        }
        to_value(&common::over_pty(decoder, &g.bytes, 7))
    });
}
