//! Golden conformance data for the Liberty codec: `tests/conformance/liberty/*.bin`
//! paired with `*.json` (output list, decode mode and expected events).
//!
//! `cargo test -p firmware-host --test liberty_conformance -- --ignored regenerate_conformance`
//! rewrites the files from the recipes below; the other tests check them, once
//! directly and once streamed through a real pty pair and the driver.

mod common;

use common::{assert_golden_decodes, check_recipe, golden_files, to_value, write_golden, Golden};
use firmware_host::liberty::codec::*;
use serde_json::json;

const DEVICE: &str = "liberty";

/// A deterministic sample with exactly representable values.
fn sample(station: u8, k: u32) -> StationRecord {
    let s = f32::from(station);
    let kf = k as f32;
    let mut r = StationRecord::new(station);
    r.position = Some([10.0 + s * 1.5, -2.25 + 0.5 * kf, 30.0 + 0.125 * kf]);
    r.euler_deg = Some([s * 10.0, -45.0 + kf, 0.5]);
    r.quaternion = Some([0.5, -0.5, 0.5, 0.5]);
    r.timestamp_ms = Some(1_000 + 4 * k);
    r.frame_count = Some(100 + k);
    r
}

fn project(r: &StationRecord, items: &[Item]) -> StationRecord {
    let mut r = r.clone();
    let has = |i: Item| items.contains(&i);
    r.position = r.position.filter(|_| has(Item::Position));
    r.euler_deg = r.euler_deg.filter(|_| has(Item::EulerDeg));
    r.dcm = r.dcm.filter(|_| has(Item::Dcm));
    r.quaternion = r.quaternion.filter(|_| has(Item::Quaternion));
    r.timestamp_ms = r.timestamp_ms.filter(|_| has(Item::Timestamp));
    r.frame_count = r.frame_count.filter(|_| has(Item::FrameCount));
    r
}

/// One golden case: bytes plus what the codec must make of them.
struct Case {
    name: &'static str,
    items: Vec<Item>,
    mode: DecodeMode,
    bytes: Vec<u8>,
    events: Vec<Event>,
}

impl Case {
    fn new(name: &'static str, items: &[Item], mode: DecodeMode) -> Self {
        Case { name, items: items.to_vec(), mode, bytes: Vec::new(), events: Vec::new() }
    }

    fn binary(&mut self, r: StationRecord) {
        self.bytes.extend(encode_binary(&r, &self.items));
        self.events.push(Event::Record(project(&r, &self.items)));
    }

    fn ascii(&mut self, r: StationRecord) {
        self.bytes.extend(encode_ascii(&r, &self.items));
        let mut want = project(&r, &self.items);
        want.format = OutputFormat::Ascii;
        want.command = 0;
        want.error_code = b' ';
        self.events.push(Event::Record(want));
    }

    fn raw(&mut self, bytes: &[u8], event: Option<Event>) {
        self.bytes.extend(bytes);
        self.events.extend(event);
    }
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();

    let mut c = Case::new("binary_driver_items", &DRIVER_ITEMS, DecodeMode::Auto);
    for k in 0..3 {
        (1..=6).for_each(|s| c.binary(sample(s, k)));
    }
    out.push(c);

    let mut c = Case::new("binary_items_2_4_1", &DEFAULT_ITEMS, DecodeMode::Binary);
    (1..=6).for_each(|s| c.binary(sample(s, 0)));
    out.push(c);

    let mut c = Case::new("ascii_items_2_4_1", &DEFAULT_ITEMS, DecodeMode::Auto);
    for k in 0..2 {
        (1..=6).for_each(|s| c.ascii(sample(s, k)));
    }
    out.push(c);

    let mut c = Case::new("garbage_between_frames", &DRIVER_ITEMS, DecodeMode::Auto);
    c.binary(sample(1, 0));
    c.raw(b"\x01\x02\x03garbage!", Some(Event::Error(DecodeError::Garbage { skipped: 11 })));
    c.binary(sample(2, 0));
    let cut = encode_binary(&sample(3, 0), &DRIVER_ITEMS);
    let truncated = DecodeError::Truncated { station: 3, got: 12, expected: 38, skipped: 20 };
    c.raw(&cut[..20], Some(Event::Error(truncated)));
    c.binary(sample(4, 0));
    let mut bad = sample(5, 0);
    bad.error_code = 0x41;
    let dev = DecodeError::Device { station: 5, code: 0x41 };
    c.raw(&encode_binary(&bad, &DRIVER_ITEMS), Some(Event::Error(dev)));
    c.binary(sample(6, 0));
    c.raw(b"\xff\xfe", Some(Event::Error(DecodeError::Garbage { skipped: 2 })));
    out.push(c);

    let mut c = Case::new("tags_patriot_latus", &DRIVER_ITEMS, DecodeMode::Binary);
    for (s, tag) in [(1, Tag::Patriot), (2, Tag::Latus), (3, Tag::Liberty), (1, Tag::Patriot)] {
        let mut r = sample(s, 7);
        r.tag = tag;
        c.binary(r);
    }
    out.push(c);

    let mut c = Case::new("station_map_and_who_am_i", &DRIVER_ITEMS, DecodeMode::Auto);
    c.raw(
        &encode_station_map(0b11_1111, 0b11_1111),
        Some(Event::StationMap { detected: 0b11_1111, active: 0b11_1111 }),
    );
    let text = "Polhemus Liberty 240/8 emulator, serial EMU-0001, firmware 1.0\r\n";
    c.raw(&encode_who_am_i(text), Some(Event::WhoAmI(text.trim_end().to_string())));
    out.push(c);

    out
}

fn mode_name(m: DecodeMode) -> &'static str {
    match m {
        DecodeMode::Auto => "Auto",
        DecodeMode::Binary => "Binary",
        DecodeMode::Ascii => "Ascii",
    }
}

#[test]
#[ignore = "rewrites the golden files"]
fn regenerate_conformance() {
    for c in cases() {
        let codes: Vec<u8> = c.items.iter().map(|i| i.code()).collect();
        let doc = json!({ "items": codes, "mode": mode_name(c.mode), "events": to_value(&c.events) });
        write_golden(DEVICE, c.name, &c.bytes, &doc);
    }
}

/// The output list and decode mode a golden file is decoded with.
fn settings(g: &Golden) -> (Vec<Item>, DecodeMode) {
    let items: Vec<Item> = g.doc["items"]
        .as_array()
        .expect("items")
        .iter()
        .map(|v| Item::from_code(v.as_u64().expect("code") as u8).expect("item"))
        .collect();
    let mode = match g.doc["mode"].as_str().expect("mode") {
        "Binary" => DecodeMode::Binary,
        "Ascii" => DecodeMode::Ascii,
        _ => DecodeMode::Auto,
    };
    (items, mode)
}

#[test]
fn golden_files_decode() {
    assert_golden_decodes(DEVICE, 6, "directly", |g| {
        let (items, mode) = settings(g);
        to_value(&decode_all(&items, mode, &g.bytes))
    });
}

#[test]
fn golden_files_match_recipes() {
    let files = golden_files(DEVICE, 6);
    for c in cases() {
        check_recipe(&files, c.name, &c.bytes, &to_value(&c.events));
    }
}

/// Streams each golden file through a pty pair and the driver's read path.
#[test]
fn golden_files_over_pty() {
    assert_golden_decodes(DEVICE, 6, "over pty", |g| {
        let (items, mode) = settings(g);
        to_value(&common::over_pty(Decoder::with_mode(items, mode), &g.bytes, 37))
    });
}
