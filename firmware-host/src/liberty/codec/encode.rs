//! Encoders for device output: binary frames, ASCII lines and command replies.

use super::types::{error_code_ok, payload_len, Item, StationRecord, Tag, CMD_STATION_MAP, CMD_WHO_AM_I};

/// Size of a binary frame header.
pub const HEADER_LEN: usize = 8;

/// Appends a frame header.
fn put_header(out: &mut Vec<u8>, tag: Tag, station: u8, command: u8, error: u8, len: u16) {
    out.extend_from_slice(&tag.bytes());
    out.extend_from_slice(&[station, command, error, 0]);
    out.extend_from_slice(&len.to_le_bytes());
}

fn put_f32s(out: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Appends the binary payload bytes of one item (missing values encode as zeros).
fn put_item(out: &mut Vec<u8>, rec: &StationRecord, item: Item) {
    match item {
        Item::Space => out.push(b' '),
        Item::CrLf => out.extend_from_slice(b"\r\n"),
        Item::Position => put_f32s(out, &rec.position.unwrap_or_default()),
        Item::EulerDeg => put_f32s(out, &rec.euler_deg.unwrap_or_default()),
        Item::Dcm => put_f32s(out, &rec.dcm.unwrap_or_default()),
        Item::Quaternion => put_f32s(out, &rec.quaternion.unwrap_or_default()),
        Item::Timestamp => out.extend_from_slice(&rec.timestamp_ms.unwrap_or(0).to_le_bytes()),
        Item::FrameCount => out.extend_from_slice(&rec.frame_count.unwrap_or(0).to_le_bytes()),
    }
}

/// Appends one binary (F1) frame for `rec` with the given output list.
pub fn encode_binary_into(out: &mut Vec<u8>, rec: &StationRecord, items: &[Item]) {
    let len = u16::try_from(payload_len(items)).unwrap_or(u16::MAX);
    put_header(out, rec.tag, rec.station, rec.command, rec.error_code, len);
    for &item in items {
        put_item(out, rec, item);
    }
}

/// One binary (F1) frame for `rec` with the given output list.
pub fn encode_binary(rec: &StationRecord, items: &[Item]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload_len(items));
    encode_binary_into(&mut out, rec, items);
    out
}

/// The values an item contributes to an ASCII line.
fn ascii_values(rec: &StationRecord, item: Item) -> Vec<f64> {
    let f = |v: &[f32]| v.iter().map(|x| f64::from(*x)).collect::<Vec<_>>();
    match item {
        Item::Space | Item::CrLf => Vec::new(),
        Item::Position => f(&rec.position.unwrap_or_default()),
        Item::EulerDeg => f(&rec.euler_deg.unwrap_or_default()),
        Item::Dcm => f(&rec.dcm.unwrap_or_default()),
        Item::Quaternion => f(&rec.quaternion.unwrap_or_default()),
        Item::Timestamp => vec![f64::from(rec.timestamp_ms.unwrap_or(0))],
        Item::FrameCount => vec![f64::from(rec.frame_count.unwrap_or(0))],
    }
}

/// ASCII error character for a device error code: space when OK.
pub fn ascii_error_char(code: u8) -> u8 {
    if error_code_ok(code) {
        b' '
    } else if code.is_ascii_alphabetic() {
        code
    } else {
        b'E'
    }
}

/// Appends one ASCII (F0) line: `SS` + error char + space + `%8.3f ` per value + CR LF.
pub fn encode_ascii_into(out: &mut Vec<u8>, rec: &StationRecord, items: &[Item]) {
    let mut line = format!("{:02}", rec.station);
    line.push(char::from(ascii_error_char(rec.error_code)));
    line.push(' ');
    for &item in items {
        for v in ascii_values(rec, item) {
            line.push_str(&format!("{v:8.3} "));
        }
    }
    line.push_str("\r\n");
    out.extend_from_slice(line.as_bytes());
}

/// One ASCII (F0) line for `rec` with the given output list.
pub fn encode_ascii(rec: &StationRecord, items: &[Item]) -> Vec<u8> {
    let mut out = Vec::new();
    encode_ascii_into(&mut out, rec, items);
    out
}

/// Station map reply (^U0): header with command 0x15, payload detected + active bitmaps.
pub fn encode_station_map(detected: u16, active: u16) -> Vec<u8> {
    encode_station_map_tagged(Tag::Liberty, detected, active)
}

/// Station map reply with an explicit tag.
pub fn encode_station_map_tagged(tag: Tag, detected: u16, active: u16) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + 4);
    put_header(&mut out, tag, 0, CMD_STATION_MAP, 0, 4);
    out.extend_from_slice(&detected.to_le_bytes());
    out.extend_from_slice(&active.to_le_bytes());
    out
}

/// Who-am-I reply (^V): header with command 0x16, payload the ASCII text.
///
/// Text longer than [`super::MAX_TEXT_LEN`] is cut to that length.
pub fn encode_who_am_i(text: &str) -> Vec<u8> {
    let bytes = &text.as_bytes()[..text.len().min(super::MAX_TEXT_LEN)];
    let mut out = Vec::with_capacity(HEADER_LEN + bytes.len());
    let len = u16::try_from(bytes.len()).unwrap_or(u16::MAX);
    put_header(&mut out, Tag::Liberty, 0, CMD_WHO_AM_I, 0, len);
    out.extend_from_slice(bytes);
    out
}
