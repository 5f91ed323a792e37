//! Sans-IO codec for the Glasses 2 live data stream: one datagram in, packets out;
//! keep-alive messages out (host) and in (emulator).
//!
//! A datagram holds one JSON object; several objects separated by `\n` are accepted
//! too (each line decodes on its own, so one bad line does not spoil the others).
//! Value fields (`gp`, `pd`, `gd`, `l`) may be absent or `null` (decoded as `None`);
//! the encoders omit a missing `gp` and write `null` for a missing `pd` / `gd`, so an
//! invalid gaze sample is recognised by its `l` and `gidx` fields.
//! Datagrams longer than [`MAX_DATAGRAM`] bytes are rejected unparsed.

use rand::Rng;
use serde::Serialize;
use serde_json::{Map, Value};
use std::time::Duration;

/// The glasses' live data port.
pub const DEFAULT_PORT: u16 = 49152;
/// Largest datagram parsed.
pub const MAX_DATAGRAM: usize = 4096;
/// How often the host sends a keep-alive.
pub const KEEP_ALIVE_INTERVAL: Duration = Duration::from_secs(1);
/// Silence after which the glasses stop sending to a host.
pub const KEEP_ALIVE_TIMEOUT: Duration = Duration::from_secs(3);
/// The `type` of a data keep-alive.
pub const LIVE_DATA: &str = "live.data.unicast";

/// Which eye a per-eye packet is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Eye {
    /// `"left"`.
    Left,
    /// `"right"`.
    Right,
}

impl Eye {
    /// The wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            Eye::Left => "left",
            Eye::Right => "right",
        }
    }
}

/// A gaze position packet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GazeSample {
    /// Device timestamp, µs.
    pub ts_us: i64,
    /// Status, 0 = valid.
    pub status: i64,
    /// Gaze index (shared by the packets of one eye-camera frame).
    pub gidx: Option<u64>,
    /// The `l` field (latency, as the device reports it).
    pub latency: Option<f64>,
    /// Normalised scene-camera coordinates, if present.
    pub gp: Option<[f64; 2]>,
}

impl GazeSample {
    /// The gaze point if the sample is valid (status 0 and a point present).
    pub fn valid_gp(&self) -> Option<[f64; 2]> {
        self.gp.filter(|_| self.status == 0)
    }
}

/// A pupil diameter packet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PupilSample {
    /// Device timestamp, µs.
    pub ts_us: i64,
    /// Status, 0 = valid.
    pub status: i64,
    /// Gaze index.
    pub gidx: Option<u64>,
    /// Eye.
    pub eye: Eye,
    /// Diameter, mm, if present.
    pub pd: Option<f64>,
}

/// A gaze direction packet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GazeDirection {
    /// Device timestamp, µs.
    pub ts_us: i64,
    /// Status, 0 = valid.
    pub status: i64,
    /// Gaze index.
    pub gidx: Option<u64>,
    /// Eye.
    pub eye: Eye,
    /// Unit direction vector, if present.
    pub gd: Option<[f64; 3]>,
}

/// One decoded JSON object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Packet {
    /// Gaze position (`gp`; or `l` without a value, an invalid gaze sample).
    Gaze(GazeSample),
    /// Pupil diameter (`pd`).
    Pupil(PupilSample),
    /// Gaze direction (`gd`).
    Direction(GazeDirection),
    /// Anything else: its timestamp if it has one, and its keys (sorted).
    Other {
        /// `ts`, if an integer.
        ts_us: Option<i64>,
        /// The object's keys.
        keys: Vec<String>,
    },
}

/// Why a datagram (or one line of it) could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
pub enum ParseError {
    /// The datagram exceeds [`MAX_DATAGRAM`].
    #[error("datagram of {len} bytes exceeds {max}")]
    TooLarge {
        /// Datagram length.
        len: usize,
        /// The bound.
        max: usize,
    },
    /// Not valid JSON.
    #[error("bad JSON: {reason}")]
    Json {
        /// serde_json's message.
        reason: String,
    },
    /// Valid JSON that is not an object.
    #[error("JSON value is a {kind}, not an object")]
    NotAnObject {
        /// What it is.
        kind: &'static str,
    },
    /// A required field is missing.
    #[error("missing field {field:?}")]
    MissingField {
        /// Field name.
        field: &'static str,
    },
    /// A field of the wrong type.
    #[error("field {field:?} should be {expected}, got {got}")]
    WrongType {
        /// Field name.
        field: &'static str,
        /// What it should be.
        expected: &'static str,
        /// What it is (at most 40 characters of its JSON).
        got: String,
    },
}

fn describe(v: &Value) -> String {
    let mut s = v.to_string();
    if s.len() > 40 {
        let mut cut = 40;
        while !s.is_char_boundary(cut) {
            cut -= 1;
        }
        s.truncate(cut);
        s.push('…');
    }
    s
}

fn wrong(field: &'static str, expected: &'static str, v: &Value) -> ParseError {
    ParseError::WrongType { field, expected, got: describe(v) }
}

fn int(obj: &Map<String, Value>, field: &'static str) -> Result<Option<i64>, ParseError> {
    match obj.get(field) {
        None => Ok(None),
        Some(v) => v.as_i64().map(Some).ok_or_else(|| wrong(field, "an integer", v)),
    }
}

fn uint(obj: &Map<String, Value>, field: &'static str) -> Result<Option<u64>, ParseError> {
    match obj.get(field) {
        None => Ok(None),
        Some(v) => v.as_u64().map(Some).ok_or_else(|| wrong(field, "a non-negative integer", v)),
    }
}

fn number(obj: &Map<String, Value>, field: &'static str) -> Result<Option<f64>, ParseError> {
    match obj.get(field) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => v.as_f64().map(Some).ok_or_else(|| wrong(field, "a number", v)),
    }
}

fn array<const N: usize>(
    obj: &Map<String, Value>,
    field: &'static str,
    expected: &'static str,
) -> Result<Option<[f64; N]>, ParseError> {
    let v = match obj.get(field) {
        None | Some(Value::Null) => return Ok(None),
        Some(v) => v,
    };
    let items = v.as_array().filter(|a| a.len() == N).ok_or_else(|| wrong(field, expected, v))?;
    let mut out = [0.0; N];
    for (o, item) in out.iter_mut().zip(items) {
        *o = item.as_f64().ok_or_else(|| wrong(field, expected, v))?;
    }
    Ok(Some(out))
}

fn eye(obj: &Map<String, Value>) -> Result<Eye, ParseError> {
    match obj.get("eye") {
        None => Err(ParseError::MissingField { field: "eye" }),
        Some(Value::String(s)) if s == "left" => Ok(Eye::Left),
        Some(Value::String(s)) if s == "right" => Ok(Eye::Right),
        Some(v) => Err(wrong("eye", "\"left\" or \"right\"", v)),
    }
}

fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

fn object(bytes: &[u8]) -> Result<Map<String, Value>, ParseError> {
    if bytes.len() > MAX_DATAGRAM {
        return Err(ParseError::TooLarge { len: bytes.len(), max: MAX_DATAGRAM });
    }
    match serde_json::from_slice::<Value>(bytes) {
        Ok(Value::Object(map)) => Ok(map),
        Ok(other) => Err(ParseError::NotAnObject { kind: kind_of(&other) }),
        Err(e) => Err(ParseError::Json { reason: e.to_string() }),
    }
}

/// Decodes one JSON object.
pub fn parse_packet(bytes: &[u8]) -> Result<Packet, ParseError> {
    let obj = object(bytes)?;
    let required_ts =
        |obj: &Map<String, Value>| int(obj, "ts")?.ok_or(ParseError::MissingField { field: "ts" });
    let required_s = |obj: &Map<String, Value>| int(obj, "s")?.ok_or(ParseError::MissingField { field: "s" });
    if obj.contains_key("gp") || (obj.contains_key("l") && obj.contains_key("gidx")) {
        return Ok(Packet::Gaze(GazeSample {
            ts_us: required_ts(&obj)?,
            status: required_s(&obj)?,
            gidx: uint(&obj, "gidx")?,
            latency: number(&obj, "l")?,
            gp: array::<2>(&obj, "gp", "an array of 2 numbers")?,
        }));
    }
    if obj.contains_key("pd") {
        return Ok(Packet::Pupil(PupilSample {
            ts_us: required_ts(&obj)?,
            status: required_s(&obj)?,
            gidx: uint(&obj, "gidx")?,
            eye: eye(&obj)?,
            pd: number(&obj, "pd")?,
        }));
    }
    if obj.contains_key("gd") {
        return Ok(Packet::Direction(GazeDirection {
            ts_us: required_ts(&obj)?,
            status: required_s(&obj)?,
            gidx: uint(&obj, "gidx")?,
            eye: eye(&obj)?,
            gd: array::<3>(&obj, "gd", "an array of 3 numbers")?,
        }));
    }
    let mut keys: Vec<String> = obj.keys().cloned().collect();
    keys.sort();
    Ok(Packet::Other { ts_us: obj.get("ts").and_then(Value::as_i64), keys })
}

/// Decodes a datagram: one result per non-blank line (usually exactly one).
pub fn parse_datagram(bytes: &[u8]) -> Vec<Result<Packet, ParseError>> {
    if bytes.len() > MAX_DATAGRAM {
        return vec![Err(ParseError::TooLarge { len: bytes.len(), max: MAX_DATAGRAM })];
    }
    let lines: Vec<&[u8]> =
        bytes.split(|&b| b == b'\n').filter(|l| !l.iter().all(|b| b.is_ascii_whitespace())).collect();
    if lines.is_empty() {
        return vec![Err(ParseError::Json { reason: "empty datagram".to_string() })];
    }
    lines.into_iter().map(parse_packet).collect()
}

fn put_common(map: &mut Map<String, Value>, ts_us: i64, status: i64, gidx: Option<u64>) {
    map.insert("ts".into(), ts_us.into());
    map.insert("s".into(), status.into());
    if let Some(g) = gidx {
        map.insert("gidx".into(), g.into());
    }
}

fn to_bytes(map: Map<String, Value>) -> Vec<u8> {
    Value::Object(map).to_string().into_bytes()
}

fn json_f64(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

/// Encodes a gaze packet (a missing `gp` is omitted; non-finite values become `null`).
pub fn encode_gaze(g: &GazeSample) -> Vec<u8> {
    let mut map = Map::new();
    put_common(&mut map, g.ts_us, g.status, g.gidx);
    if let Some(l) = g.latency {
        map.insert("l".into(), json_f64(l));
    }
    if let Some(gp) = g.gp {
        map.insert("gp".into(), Value::Array(gp.iter().map(|v| json_f64(*v)).collect()));
    }
    to_bytes(map)
}

/// Encodes a pupil packet (`pd` omitted if `None`).
pub fn encode_pupil(p: &PupilSample) -> Vec<u8> {
    let mut map = Map::new();
    put_common(&mut map, p.ts_us, p.status, p.gidx);
    map.insert("eye".into(), p.eye.as_str().into());
    if let Some(pd) = p.pd {
        map.insert("pd".into(), json_f64(pd));
    } else {
        map.insert("pd".into(), Value::Null);
    }
    to_bytes(map)
}

/// Encodes a gaze direction packet.
pub fn encode_direction(d: &GazeDirection) -> Vec<u8> {
    let mut map = Map::new();
    put_common(&mut map, d.ts_us, d.status, d.gidx);
    map.insert("eye".into(), d.eye.as_str().into());
    match d.gd {
        Some(gd) => map.insert("gd".into(), Value::Array(gd.iter().map(|v| json_f64(*v)).collect())),
        None => map.insert("gd".into(), Value::Null),
    };
    to_bytes(map)
}

/// A keep-alive (or stop) message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct KeepAlive {
    /// `type`, e.g. [`LIVE_DATA`].
    pub kind: String,
    /// Session key.
    pub key: String,
    /// `op`: `"start"` or `"stop"`.
    pub op: String,
}

/// The data keep-alive `{"type":"live.data.unicast","key":…,"op":"start"}`.
pub fn keep_alive(key: &str) -> Vec<u8> {
    keep_alive_op(key, "start")
}

/// The message ending the data stream (`"op":"stop"`).
pub fn keep_alive_stop(key: &str) -> Vec<u8> {
    keep_alive_op(key, "stop")
}

fn keep_alive_op(key: &str, op: &str) -> Vec<u8> {
    let mut map = Map::new();
    map.insert("type".into(), LIVE_DATA.into());
    map.insert("key".into(), key.into());
    map.insert("op".into(), op.into());
    to_bytes(map)
}

/// Decodes a keep-alive (emulator side).
pub fn parse_keep_alive(bytes: &[u8]) -> Result<KeepAlive, ParseError> {
    let obj = object(bytes)?;
    let text = |field: &'static str| match obj.get(field) {
        None => Err(ParseError::MissingField { field }),
        Some(Value::String(s)) => Ok(s.clone()),
        Some(v) => Err(wrong(field, "a string", v)),
    };
    Ok(KeepAlive { kind: text("type")?, key: text("key")?, op: text("op")? })
}

/// A random UUID-like session key (`xxxxxxxx-xxxx-4xxx-yxxx-xxxxxxxxxxxx`, lower-case hex).
pub fn session_key<R: Rng + ?Sized>(rng: &mut R) -> String {
    let mut b: [u8; 16] = rng.gen();
    b[6] = (b[6] & 0x0f) | 0x40;
    b[8] = (b[8] & 0x3f) | 0x80;
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!("{}-{}-{}-{}-{}", &hex[0..8], &hex[8..12], &hex[12..16], &hex[16..20], &hex[20..32])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaze_and_others() {
        let p = parse_packet(br#"{"ts":123,"s":0,"gidx":5,"l":2,"gp":[0.25,0.5]}"#).expect("gaze");
        assert_eq!(
            p,
            Packet::Gaze(GazeSample {
                ts_us: 123,
                status: 0,
                gidx: Some(5),
                latency: Some(2.0),
                gp: Some([0.25, 0.5])
            })
        );
        let p = parse_packet(br#"{"ts":1,"s":0,"gidx":5,"eye":"left","pd":3.5}"#).expect("pd");
        assert!(matches!(p, Packet::Pupil(PupilSample { eye: Eye::Left, pd: Some(v), .. }) if v == 3.5));
        let p = parse_packet(br#"{"ts":1,"s":0,"pts":9,"pv":7}"#).expect("other");
        assert_eq!(
            p,
            Packet::Other { ts_us: Some(1), keys: vec!["pts".into(), "pv".into(), "s".into(), "ts".into()] }
        );
        let invalid = parse_packet(br#"{"ts":1,"s":1,"gidx":5,"l":2}"#).expect("invalid gaze");
        assert!(matches!(invalid, Packet::Gaze(GazeSample { status: 1, gp: None, .. })));
    }

    #[test]
    fn errors() {
        assert!(matches!(parse_packet(b"{\"ts\":"), Err(ParseError::Json { .. })));
        assert_eq!(parse_packet(b"[1]"), Err(ParseError::NotAnObject { kind: "array" }));
        assert_eq!(parse_packet(br#"{"s":0,"gp":[0,0]}"#), Err(ParseError::MissingField { field: "ts" }));
        assert!(matches!(
            parse_packet(br#"{"ts":1,"s":0,"gp":[0,"x"]}"#),
            Err(ParseError::WrongType { field: "gp", .. })
        ));
        assert!(matches!(
            parse_packet(br#"{"ts":1.5,"s":0,"gp":[0,0]}"#),
            Err(ParseError::WrongType { field: "ts", .. })
        ));
        let big = vec![b' '; MAX_DATAGRAM + 1];
        assert_eq!(
            parse_datagram(&big),
            vec![Err(ParseError::TooLarge { len: MAX_DATAGRAM + 1, max: MAX_DATAGRAM })]
        );
    }

    #[test]
    fn keep_alives() {
        let k = keep_alive("abc");
        let v: Value = serde_json::from_slice(&k).expect("json");
        assert_eq!(v, serde_json::json!({"type": "live.data.unicast", "key": "abc", "op": "start"}));
        let parsed = parse_keep_alive(&k).expect("parse");
        assert_eq!(parsed, KeepAlive { kind: LIVE_DATA.into(), key: "abc".into(), op: "start".into() });
        assert_eq!(parse_keep_alive(&keep_alive_stop("abc")).expect("stop").op, "stop");
        let key = session_key(&mut rand::thread_rng());
        assert_eq!(key.len(), 36);
        assert_eq!(key.matches('-').count(), 4);
    }
}
