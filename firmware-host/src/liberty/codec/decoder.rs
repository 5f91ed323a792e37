//! The resynchronising stream decoder (see the module doc of `codec` for the rules).

use super::encode::HEADER_LEN;
use super::types::{
    error_code_ok, payload_len, Item, OutputFormat, StationRecord, Tag, CMD_CONTINUOUS, CMD_SINGLE,
    CMD_STATION_MAP, CMD_WHO_AM_I,
};
use super::{MAX_BUFFER, MAX_LINE_LEN, MAX_SKIP, MAX_TEXT_LEN};
use crate::codec::{resync_step, ByteQueue, Codec, Step};
use serde::Serialize;

/// Which output formats the decoder looks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Default)]
pub enum DecodeMode {
    /// Binary frames and ASCII lines, detected per frame.
    #[default]
    Auto,
    /// Binary frames only.
    Binary,
    /// ASCII lines, plus binary reply frames (station map, who-am-I), which the device always frames in binary.
    Ascii,
}

/// Something decoded from the device stream.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Event {
    /// One station's sample.
    Record(StationRecord),
    /// Reply to `^U0`.
    StationMap {
        /// Detected sensors, bit 0 = station 1.
        detected: u16,
        /// Active sensors, bit 0 = station 1.
        active: u16,
    },
    /// Reply to `^V` (trailing CR LF removed).
    WhoAmI(String),
    /// Bytes that were skipped, or a frame the device flagged as bad.
    Error(DecodeError),
}

/// Why bytes were skipped; every variant says how many.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
pub enum DecodeError {
    /// Bytes that start no frame or line.
    #[error("skipped {skipped} bytes of garbage")]
    Garbage {
        /// Bytes skipped.
        skipped: usize,
    },
    /// A header whose station is impossible for its command.
    #[error(
        "frame header with impossible station {station} (command 0x{command:02x}); skipped {skipped} bytes"
    )]
    BadStation {
        /// Station byte.
        station: u8,
        /// Command byte.
        command: u8,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A header whose payload length does not fit its command and the output list.
    #[error("frame header with payload length {got}, expected {expected} (command 0x{command:02x}); skipped {skipped} bytes")]
    BadLength {
        /// Command byte.
        command: u8,
        /// Length in the header.
        got: usize,
        /// Length the command and output list require (for who-am-I: the maximum).
        expected: usize,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A header with a command byte this decoder does not know.
    #[error("frame header with unknown command byte 0x{command:02x}; skipped {skipped} bytes")]
    UnknownCommand {
        /// Command byte.
        command: u8,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A frame whose payload fails a content check.
    #[error("frame for station {station} has a bad payload ({reason}); skipped {skipped} bytes")]
    BadPayload {
        /// Station byte.
        station: u8,
        /// Which check failed.
        reason: &'static str,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A header followed by fewer payload bytes than it announces.
    #[error(
        "truncated frame for station {station}: {got} of {expected} payload bytes; skipped {skipped} bytes"
    )]
    Truncated {
        /// Station byte.
        station: u8,
        /// Payload bytes present before the next frame or the end of data.
        got: usize,
        /// Payload bytes announced.
        expected: usize,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A structurally valid frame or line whose device error byte is not OK.
    #[error("device reported error 0x{code:02x} for station {station}")]
    Device {
        /// Station number (0 for replies).
        station: u8,
        /// Error byte or ASCII error character.
        code: u8,
    },
    /// A line that starts like an ASCII record but does not parse.
    #[error("bad ASCII line ({reason}); skipped {skipped} bytes")]
    BadAsciiLine {
        /// What was wrong.
        reason: String,
        /// Bytes skipped.
        skipped: usize,
    },
    /// The caller pushed more than the buffer bound without taking events.
    #[error("input buffer full: dropped {dropped} bytes")]
    Overflow {
        /// Bytes dropped.
        dropped: usize,
    },
}

/// Why a position is not the start of an acceptable frame.
#[derive(Clone, Debug)]
enum Reason {
    NotStart,
    BadStation { station: u8, command: u8 },
    BadLength { command: u8, got: usize, expected: usize },
    UnknownCommand { command: u8 },
    BadPayload { station: u8, reason: &'static str },
    Truncated { station: u8, got: usize, expected: usize },
    BadAscii(String),
}

impl Reason {
    fn into_error(self, skipped: usize) -> DecodeError {
        match self {
            Reason::NotStart => DecodeError::Garbage { skipped },
            Reason::BadStation { station, command } => DecodeError::BadStation { station, command, skipped },
            Reason::BadLength { command, got, expected } => {
                DecodeError::BadLength { command, got, expected, skipped }
            }
            Reason::UnknownCommand { command } => DecodeError::UnknownCommand { command, skipped },
            Reason::BadPayload { station, reason } => DecodeError::BadPayload { station, reason, skipped },
            Reason::Truncated { station, got, expected } => {
                DecodeError::Truncated { station, got, expected, skipped }
            }
            Reason::BadAscii(reason) => DecodeError::BadAsciiLine { reason, skipped },
        }
    }
}

type Check<T> = crate::codec::Check<T, Reason>;
type Decision = crate::codec::Decision<Event, Reason>;

/// A parsed, plausibility-checked binary header.
#[derive(Clone, Copy, Debug)]
struct Header {
    tag: Tag,
    station: u8,
    command: u8,
    error: u8,
    len: usize,
}

/// Read-only view of the unconsumed bytes plus the decoding context.
struct View<'a> {
    data: &'a [u8],
    fin: bool,
    items: &'a [Item],
    expected: usize,
    mode: DecodeMode,
}

impl View<'_> {
    /// Binary header plausibility at `i`.
    fn header_at(&self, i: usize) -> Check<Header> {
        let d = &self.data[i.min(self.data.len())..];
        match d {
            [] => return Check::No(Reason::NotStart),
            [b'L' | b'P'] if !self.fin => return Check::More,
            [_] => return Check::No(Reason::NotStart),
            _ => {}
        }
        let Some(tag) = Tag::from_bytes(d[0], d[1]) else {
            return Check::No(Reason::NotStart);
        };
        if d.len() < HEADER_LEN {
            return self.short(d.get(2).copied().unwrap_or(0), 0, 0);
        }
        let h = Header {
            tag,
            station: d[2],
            command: d[3],
            error: d[4],
            len: usize::from(u16::from_le_bytes([d[6], d[7]])),
        };
        match self.validate_header(&h) {
            Some(reason) => Check::No(reason),
            None => Check::Yes(h),
        }
    }

    /// `More` while the stream goes on, a truncation once it has ended.
    fn short<T>(&self, station: u8, got: usize, expected: usize) -> Check<T> {
        if self.fin {
            Check::No(Reason::Truncated { station, got, expected })
        } else {
            Check::More
        }
    }

    fn validate_header(&self, h: &Header) -> Option<Reason> {
        let (command, station) = (h.command, h.station);
        let (max_station_ok, len_ok, expected) = match command {
            CMD_CONTINUOUS | CMD_SINGLE if self.mode == DecodeMode::Ascii => return Some(Reason::NotStart),
            CMD_CONTINUOUS | CMD_SINGLE => {
                ((1..=16).contains(&station), h.len == self.expected, self.expected)
            }
            CMD_STATION_MAP => (station <= 16, h.len == 4, 4),
            CMD_WHO_AM_I => (station <= 16, (1..=MAX_TEXT_LEN).contains(&h.len), MAX_TEXT_LEN),
            _ => return Some(Reason::UnknownCommand { command }),
        };
        if !max_station_ok {
            return Some(Reason::BadStation { station, command });
        }
        if !len_ok {
            return Some(Reason::BadLength { command, got: h.len, expected });
        }
        None
    }

    /// ASCII record prefix (`SS`, error char, space) plausibility at `i`.
    fn line_prefix_at(&self, i: usize) -> Check<u8> {
        if self.mode == DecodeMode::Binary {
            return Check::No(Reason::NotStart);
        }
        let d = &self.data[i.min(self.data.len())..];
        let ok = |k: usize, b: u8| match k {
            0 => matches!(b, b'0' | b'1'),
            1 => b.is_ascii_digit(),
            2 => b == b' ' || b.is_ascii_alphabetic(),
            _ => b == b' ',
        };
        for (k, &b) in d.iter().take(4).enumerate() {
            if !ok(k, b) {
                return Check::No(Reason::NotStart);
            }
        }
        if d.len() < 4 {
            return if self.fin || d.is_empty() { Check::No(Reason::NotStart) } else { Check::More };
        }
        let station = (d[0] - b'0') * 10 + (d[1] - b'0');
        if (1..=16).contains(&station) {
            Check::Yes(station)
        } else {
            Check::No(Reason::NotStart)
        }
    }

    /// Whether a frame or line could start at `i` (header-level checks only).
    fn start_at(&self, i: usize) -> Check<()> {
        match (self.header_at(i), self.line_prefix_at(i)) {
            (Check::Yes(_), _) | (_, Check::Yes(_)) => Check::Yes(()),
            (Check::More, _) | (_, Check::More) => Check::More,
            _ => Check::No(Reason::NotStart),
        }
    }

    /// A complete frame or line at `i` passing all of its own checks: (length, event, is_binary).
    fn frame_at(&self, i: usize) -> Check<(usize, Event, bool)> {
        let d = &self.data[i.min(self.data.len())..];
        let has_tag = d.len() >= 2 && Tag::from_bytes(d[0], d[1]).is_some();
        match self.header_at(i) {
            Check::Yes(h) => return self.binary_frame(i, h),
            Check::More => return Check::More,
            Check::No(reason) if has_tag => return Check::No(reason),
            Check::No(_) => {}
        }
        match self.line_prefix_at(i) {
            Check::Yes(station) => self.ascii_line(i, station),
            Check::More => Check::More,
            Check::No(r) => Check::No(r),
        }
    }

    fn binary_frame(&self, i: usize, h: Header) -> Check<(usize, Event, bool)> {
        let total = HEADER_LEN + h.len;
        let avail = self.data.len() - i;
        if avail < total {
            return self.short(h.station, avail - HEADER_LEN, h.len);
        }
        let payload = &self.data[i + HEADER_LEN..i + total];
        match binary_event(&h, payload, self.items) {
            Ok(ev) => Check::Yes((total, ev, true)),
            Err(reason) => Check::No(Reason::BadPayload { station: h.station, reason }),
        }
    }

    fn ascii_line(&self, i: usize, station: u8) -> Check<(usize, Event, bool)> {
        let d = &self.data[i..];
        let window = &d[..d.len().min(MAX_LINE_LEN)];
        let Some(cr) = window.windows(2).position(|w| w == b"\r\n") else {
            if self.fin || d.len() >= MAX_LINE_LEN {
                let why = format!("no CR LF within {} bytes", window.len());
                return Check::No(Reason::BadAscii(why));
            }
            return Check::More;
        };
        match ascii_record(station, d[2], &d[4..cr], self.items) {
            Ok(ev) => Check::Yes((cr + 2, ev, false)),
            Err(why) => Check::No(Reason::BadAscii(why)),
        }
    }

    /// Whether the end of a candidate at `e` is a frame boundary (a start or the end of data).
    fn boundary_at(&self, e: usize) -> Check<bool> {
        if e >= self.data.len() {
            return if self.fin { Check::Yes(true) } else { Check::More };
        }
        match self.start_at(e) {
            Check::Yes(()) => Check::Yes(true),
            Check::No(_) => Check::Yes(false),
            Check::More => Check::More,
        }
    }

    /// The full decision for the front of the buffer, including the inner-frame rule.
    fn decide(&self) -> Decision {
        let (total, event, binary) = match self.frame_at(0) {
            Check::More => return Decision::More,
            Check::No(Reason::BadPayload { station, reason }) => {
                return self.classify_bad_payload(station, reason)
            }
            Check::No(reason) => return Decision::Reject(reason, None),
            Check::Yes(found) => found,
        };
        if !binary {
            return Decision::Accept(total, event);
        }
        for q in 1..total {
            match self.inner_conflict(total, q) {
                Check::More => return Decision::More,
                Check::No(_) => continue,
                Check::Yes(false) => return Decision::Accept(total, event),
                Check::Yes(true) => {
                    let d = self.data;
                    let reason = Reason::Truncated {
                        station: d[2],
                        got: q.saturating_sub(HEADER_LEN),
                        expected: total - HEADER_LEN,
                    };
                    return Decision::Reject(reason, Some(q));
                }
            }
        }
        Decision::Accept(total, event)
    }

    /// A payload that fails its checks but holds a plausible start is reported as truncated there.
    fn classify_bad_payload(&self, station: u8, reason: &'static str) -> Decision {
        let len = match self.header_at(0) {
            Check::Yes(h) => h.len,
            _ => return Decision::Reject(Reason::BadPayload { station, reason }, None),
        };
        for q in 1..HEADER_LEN + len {
            match self.start_at(q) {
                Check::Yes(()) => {
                    let got = q.saturating_sub(HEADER_LEN);
                    let why = Reason::Truncated { station, got, expected: len };
                    return Decision::Reject(why, Some(q));
                }
                Check::More => return Decision::More,
                Check::No(_) => {}
            }
        }
        Decision::Reject(Reason::BadPayload { station, reason }, None)
    }

    /// For a valid inner frame at `q`: Yes(true) = prefer the inner frame, Yes(false) = keep the outer.
    fn inner_conflict(&self, outer_total: usize, q: usize) -> Check<bool> {
        match self.start_at(q) {
            Check::Yes(()) => {}
            Check::More => return Check::More,
            Check::No(r) => return Check::No(r),
        }
        let inner_total = match self.frame_at(q) {
            Check::Yes((len, _, _)) => len,
            Check::More => return Check::More,
            Check::No(r) => return Check::No(r),
        };
        let outer_ok = match self.boundary_at(outer_total) {
            Check::Yes(b) => b,
            Check::No(r) => return Check::No(r),
            Check::More => return Check::More,
        };
        let inner_ok = match self.boundary_at(q + inner_total) {
            Check::Yes(b) => b,
            Check::No(r) => return Check::No(r),
            Check::More => return Check::More,
        };
        Check::Yes(!outer_ok || inner_ok)
    }
}

fn f32s<const N: usize>(bytes: &[u8]) -> Result<[f32; N], &'static str> {
    let mut out = [0f32; N];
    for (k, v) in out.iter_mut().enumerate() {
        let b = bytes.get(4 * k..4 * k + 4).ok_or("payload too short")?;
        *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        if !v.is_finite() {
            return Err("non-finite value");
        }
    }
    Ok(out)
}

fn u32_at(bytes: &[u8]) -> Result<u32, &'static str> {
    match bytes {
        [a, b, c, d, ..] => Ok(u32::from_le_bytes([*a, *b, *c, *d])),
        _ => Err("payload too short"),
    }
}

/// Fills `rec` from a binary payload laid out per `items`, checking every fixed byte.
fn fill_binary(rec: &mut StationRecord, payload: &[u8], items: &[Item]) -> Result<(), &'static str> {
    let mut at = 0;
    for &item in items {
        let b = payload.get(at..at + item.binary_size()).ok_or("payload too short")?;
        match item {
            Item::Space if b != b" " => return Err("space item is not a space"),
            Item::CrLf if b != b"\r\n" => return Err("CR LF item is not CR LF"),
            Item::Space | Item::CrLf => {}
            Item::Position => rec.position = Some(f32s(b)?),
            Item::EulerDeg => rec.euler_deg = Some(f32s(b)?),
            Item::Dcm => rec.dcm = Some(f32s(b)?),
            Item::Quaternion => rec.quaternion = Some(f32s(b)?),
            Item::Timestamp => rec.timestamp_ms = Some(u32_at(b)?),
            Item::FrameCount => rec.frame_count = Some(u32_at(b)?),
        }
        at += item.binary_size();
    }
    Ok(())
}

fn binary_event(h: &Header, payload: &[u8], items: &[Item]) -> Result<Event, &'static str> {
    let event = match h.command {
        CMD_STATION_MAP => Event::StationMap {
            detected: u16::from_le_bytes([payload[0], payload[1]]),
            active: u16::from_le_bytes([payload[2], payload[3]]),
        },
        CMD_WHO_AM_I => {
            let printable = |b: &u8| (0x20..0x7f).contains(b) || matches!(b, b'\r' | b'\n' | b'\t');
            if !payload.iter().all(printable) {
                return Err("who-am-I text is not printable ASCII");
            }
            let text = String::from_utf8_lossy(payload);
            Event::WhoAmI(text.trim_end_matches(['\r', '\n']).to_string())
        }
        _ => {
            let mut rec = StationRecord::new(h.station);
            rec.tag = h.tag;
            rec.command = h.command;
            rec.error_code = h.error;
            fill_binary(&mut rec, payload, items)?;
            Event::Record(rec)
        }
    };
    if error_code_ok(h.error) {
        Ok(event)
    } else {
        Ok(Event::Error(DecodeError::Device { station: h.station, code: h.error }))
    }
}

/// Whether a token looks like `%8.3f` output: optional minus, digits, point, exactly three digits.
fn is_fixed3(token: &str) -> bool {
    let t = token.strip_prefix('-').unwrap_or(token);
    match t.split_once('.') {
        Some((int, frac)) => {
            !int.is_empty()
                && int.bytes().all(|b| b.is_ascii_digit())
                && frac.len() == 3
                && frac.bytes().all(|b| b.is_ascii_digit())
        }
        None => false,
    }
}

fn take_f32<const N: usize>(values: &mut std::slice::Iter<'_, f64>) -> [f32; N] {
    let mut out = [0f32; N];
    for v in out.iter_mut() {
        *v = values.next().copied().unwrap_or(0.0) as f32;
    }
    out
}

fn take_u32(values: &mut std::slice::Iter<'_, f64>) -> u32 {
    let v = values.next().copied().unwrap_or(0.0).round();
    v.clamp(0.0, f64::from(u32::MAX)) as u32
}

/// Parses the value part of an ASCII line (between the 4-byte prefix and CR LF).
fn ascii_record(station: u8, err: u8, body: &[u8], items: &[Item]) -> Result<Event, String> {
    let text = std::str::from_utf8(body).map_err(|_| "line is not ASCII".to_string())?;
    let mut values = Vec::new();
    for token in text.split(' ').filter(|t| !t.is_empty()) {
        if !is_fixed3(token) {
            return Err(format!("token {token:?} is not a %8.3f number"));
        }
        values.push(token.parse::<f64>().map_err(|e| e.to_string())?);
    }
    let want: usize = items.iter().map(|i| i.ascii_values()).sum();
    if values.len() != want {
        return Err(format!("expected {want} values, got {}", values.len()));
    }
    let mut rec = StationRecord::new(station);
    rec.format = OutputFormat::Ascii;
    rec.command = 0;
    rec.error_code = err;
    let mut it = values.iter();
    for &item in items {
        match item {
            Item::Space | Item::CrLf => {}
            Item::Position => rec.position = Some(take_f32(&mut it)),
            Item::EulerDeg => rec.euler_deg = Some(take_f32(&mut it)),
            Item::Dcm => rec.dcm = Some(take_f32(&mut it)),
            Item::Quaternion => rec.quaternion = Some(take_f32(&mut it)),
            Item::Timestamp => rec.timestamp_ms = Some(take_u32(&mut it)),
            Item::FrameCount => rec.frame_count = Some(take_u32(&mut it)),
        }
    }
    if err == b' ' {
        Ok(Event::Record(rec))
    } else {
        Ok(Event::Error(DecodeError::Device { station, code: err }))
    }
}

/// Sans-IO decoder for Liberty binary frames and ASCII lines (a [`Codec`]).
///
/// Push bytes as they arrive, then call [`Codec::next_event`] until it returns
/// `None`; call [`Codec::finish`] at the end of the stream.
#[derive(Debug, Clone)]
pub struct Decoder {
    items: Vec<Item>,
    expected: usize,
    mode: DecodeMode,
    queue: ByteQueue,
}

impl Decoder {
    /// A decoder for the given output list, in [`DecodeMode::Auto`].
    pub fn new(items: Vec<Item>) -> Self {
        Self::with_mode(items, DecodeMode::Auto)
    }

    /// A decoder for the given output list and mode.
    pub fn with_mode(items: Vec<Item>, mode: DecodeMode) -> Self {
        Decoder { expected: payload_len(&items), items, mode, queue: ByteQueue::new(MAX_BUFFER) }
    }

    /// The output list records are decoded with.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Changes the output list (takes effect for the next frame decoded).
    pub fn set_items(&mut self, items: Vec<Item>) {
        self.expected = payload_len(&items);
        self.items = items;
        self.queue.set_scan_hint(0);
    }

    /// Current mode.
    pub fn mode(&self) -> DecodeMode {
        self.mode
    }

    /// Changes the mode (takes effect for the next frame decoded).
    pub fn set_mode(&mut self, mode: DecodeMode) {
        self.mode = mode;
        self.queue.set_scan_hint(0);
    }
}

impl Codec for Decoder {
    type Event = Event;

    crate::codec::queue_in_field!(queue);

    /// Frames the device flagged as bad count as errors and skipped bytes.
    fn next_event(&mut self) -> Option<Event> {
        if let Some(dropped) = self.queue.take_overflow() {
            return Some(Event::Error(DecodeError::Overflow { dropped }));
        }
        let view = View {
            data: self.queue.data(),
            fin: self.queue.fin(),
            items: &self.items,
            expected: self.expected,
            mode: self.mode,
        };
        let front = (view.data.len(), view.fin);
        match resync_step(front, self.queue.scan_hint(), MAX_SKIP, || view.decide(), |i| view.start_at(i)) {
            Step::More { scan_hint } => {
                self.queue.set_scan_hint(scan_hint);
                None
            }
            Step::Accept(len, event @ Event::Error(_)) => {
                self.queue.reject(len);
                Some(event)
            }
            Step::Accept(len, event) => {
                self.queue.accept(len);
                Some(event)
            }
            Step::Reject(reason, skip) => {
                self.queue.reject(skip);
                Some(Event::Error(reason.into_error(skip)))
            }
        }
    }
}

/// Decodes a complete byte string of any length: pushed in pieces well below [`MAX_BUFFER`]
/// with the events drained after each, then finished.
pub fn decode_all(items: &[Item], mode: DecodeMode, bytes: &[u8]) -> Vec<Event> {
    crate::codec::decode_all(Decoder::with_mode(items.to_vec(), mode), MAX_BUFFER, bytes)
}
