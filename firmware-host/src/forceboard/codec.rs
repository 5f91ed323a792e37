//! Sans-IO codec for the force board: host commands and data lines.
//!
//! See the [module doc](super) for the format. Every line (terminated by `\n`) gives
//! exactly one event: a [`Reading`] or a [`DecodeError`] saying why the line was
//! rejected and how many bytes it had. A line longer than [`MAX_LINE_LEN`] is
//! discarded as it arrives (after [`Decoder::next_event`] the buffer holds at most one line's worth) and
//! reported once its `\n` arrives. Decisions depend only on where the `\n` bytes are,
//! so the event sequence does not depend on how the input was split into
//! [`Decoder::push`] calls.

use super::{MAX_CHANNELS, MAX_COUNT};
use serde::Serialize;
use std::collections::VecDeque;

/// Longest line accepted, `\n` included (8 × `1023,` is 40 bytes).
pub const MAX_LINE_LEN: usize = 64;
/// Bound on unconsumed buffered bytes.
pub const MAX_BUFFER: usize = 64 * 1024;
/// Longest command line the emulator-side parser buffers.
pub const MAX_COMMAND_LEN: usize = 16;

/// A command line from the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum HostCommand {
    /// `N\n`, N = 1..=8: stream N channels.
    Channels(u8),
    /// `0\n`: stop streaming.
    Stop,
}

impl HostCommand {
    /// Wire bytes including the `\n`; `Channels(n)` is sent as given (the board
    /// ignores counts outside 1..=8).
    pub fn to_bytes(self) -> Vec<u8> {
        match self {
            HostCommand::Channels(n) => format!("{n}\n").into_bytes(),
            HostCommand::Stop => b"0\n".to_vec(),
        }
    }

    /// Parses one command line (without `\n`; a trailing `\r` and spaces are ignored).
    pub fn parse_line(line: &[u8]) -> Option<HostCommand> {
        let text = std::str::from_utf8(line).ok()?.trim();
        if text.is_empty() || text.len() > 3 || !text.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        match text.parse::<u8>().ok()? {
            0 => Some(HostCommand::Stop),
            n if n <= MAX_CHANNELS => Some(HostCommand::Channels(n)),
            _ => None,
        }
    }
}

/// Splits the host's bytes into command lines (emulator side), bounded by [`MAX_COMMAND_LEN`].
#[derive(Clone, Debug, Default)]
pub struct CommandParser {
    line: Vec<u8>,
    overlong: bool,
    out: VecDeque<Option<HostCommand>>,
}

impl CommandParser {
    /// An empty parser.
    pub fn new() -> Self {
        CommandParser::default()
    }

    /// Feeds bytes from the host.
    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if b == b'\n' {
                let cmd = if self.overlong { None } else { HostCommand::parse_line(&self.line) };
                self.out.push_back(cmd);
                self.line.clear();
                self.overlong = false;
            } else if self.line.len() < MAX_COMMAND_LEN {
                self.line.push(b);
            } else {
                self.overlong = true;
            }
        }
    }

    /// The next complete line: `Some(Some(cmd))`, `Some(None)` for a line that is no command.
    pub fn next_line(&mut self) -> Option<Option<HostCommand>> {
        self.out.pop_front()
    }
}

/// One line of readings.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Reading {
    /// Raw ADC counts, channel 0 first (0..=1023).
    pub counts: Vec<u16>,
}

/// Encodes a reading as a data line (values above 1023 are clamped).
pub fn encode_reading(counts: &[u16]) -> Vec<u8> {
    let mut out = Vec::with_capacity(5 * counts.len() + 1);
    for (k, c) in counts.iter().enumerate() {
        if k > 0 {
            out.push(b',');
        }
        out.extend_from_slice((*c).min(MAX_COUNT).to_string().as_bytes());
    }
    out.push(b'\n');
    out
}

/// Something decoded from the board's byte stream.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Event {
    /// A valid data line.
    Reading(Reading),
    /// A rejected line (or the tail of the stream).
    Error(DecodeError),
}

/// Why a line was rejected; every variant says how many bytes were skipped.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
pub enum DecodeError {
    /// A field that is not 1–4 decimal digits.
    #[error("field {field} is not a number ({text:?}); skipped {skipped} bytes")]
    BadNumber {
        /// Field index, 0 first.
        field: usize,
        /// The field (at most 16 characters, lossy UTF-8).
        text: String,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A value above 1023.
    #[error("field {field} value {value} exceeds 1023; skipped {skipped} bytes")]
    OutOfRange {
        /// Field index.
        field: usize,
        /// The value.
        value: u32,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A line with a different number of values than configured.
    #[error("line has {got} values, expected {expected}; skipped {skipped} bytes")]
    WrongCount {
        /// Configured channel count.
        expected: u8,
        /// Values in the line.
        got: usize,
        /// Bytes skipped.
        skipped: usize,
    },
    /// More than 8 values.
    #[error("line has {got} values, the board has 8 channels; skipped {skipped} bytes")]
    TooManyFields {
        /// Values in the line.
        got: usize,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A line with nothing before its `\n`.
    #[error("empty line; skipped {skipped} bytes")]
    Empty {
        /// Bytes skipped.
        skipped: usize,
    },
    /// A line longer than [`MAX_LINE_LEN`].
    #[error("line longer than {max} bytes; skipped {skipped} bytes", max = MAX_LINE_LEN)]
    LineTooLong {
        /// Bytes skipped.
        skipped: usize,
    },
    /// Bytes without a `\n` at the end of the stream.
    #[error("unterminated line at the end of data; skipped {skipped} bytes")]
    Truncated {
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

/// Parses one line (without its `\n`; a trailing `\r` is removed). `skipped` is the
/// line's length on the wire, reported in errors.
pub fn parse_line(line: &[u8], channels: Option<u8>, skipped: usize) -> Result<Reading, DecodeError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.is_empty() {
        return Err(DecodeError::Empty { skipped });
    }
    let fields = line.split(|&b| b == b',').count();
    if fields > usize::from(MAX_CHANNELS) {
        return Err(DecodeError::TooManyFields { got: fields, skipped });
    }
    let mut counts = Vec::with_capacity(fields);
    for (field, text) in line.split(|&b| b == b',').enumerate() {
        if text.is_empty() || text.len() > 4 || !text.iter().all(u8::is_ascii_digit) {
            let shown: String = String::from_utf8_lossy(text).chars().take(16).collect();
            return Err(DecodeError::BadNumber { field, text: shown, skipped });
        }
        let value = text.iter().fold(0u32, |acc, d| acc * 10 + u32::from(d - b'0'));
        if value > u32::from(MAX_COUNT) {
            return Err(DecodeError::OutOfRange { field, value, skipped });
        }
        counts.push(value as u16);
    }
    if let Some(expected) = channels {
        if counts.len() != usize::from(expected) {
            return Err(DecodeError::WrongCount { expected, got: counts.len(), skipped });
        }
    }
    Ok(Reading { counts })
}

/// Sans-IO line decoder.
///
/// Push bytes as they arrive, then call [`Decoder::next_event`] until it returns
/// `None`; call [`Decoder::finish`] at the end of the stream.
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    pos: usize,
    scanned: usize,
    discarding: Option<usize>,
    fin: bool,
    channels: Option<u8>,
    pending: VecDeque<Event>,
    readings: u64,
    errors: u64,
    skipped: u64,
}

impl Decoder {
    /// A decoder accepting any count of 1..=8 values per line.
    pub fn new() -> Self {
        Decoder::default()
    }

    /// A decoder requiring `channels` values per line.
    pub fn with_channels(channels: u8) -> Self {
        Decoder { channels: Some(channels), ..Decoder::default() }
    }

    /// The required value count (`None`: any of 1..=8).
    pub fn channels(&self) -> Option<u8> {
        self.channels
    }

    /// Changes the required value count (from the next line decoded).
    pub fn set_channels(&mut self, channels: Option<u8>) {
        self.channels = channels;
    }

    /// Feeds received bytes; after [`Decoder::finish`], pushing starts a new stream.
    ///
    /// The unconsumed buffer is bounded by [`MAX_BUFFER`]: if the caller keeps pushing
    /// without taking events, the oldest bytes are dropped and reported as `Overflow`
    /// (decoding resumes after the next `\n`).
    pub fn push(&mut self, bytes: &[u8]) {
        self.fin = false;
        if self.pos > 0 && (self.pos == self.buf.len() || self.pos >= 4096) {
            self.buf.drain(..self.pos);
            self.scanned = self.scanned.saturating_sub(self.pos);
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        let excess = (self.buf.len() - self.pos).saturating_sub(MAX_BUFFER);
        if excess > 0 {
            self.pos += excess;
            self.scanned = self.pos;
            self.discarding = Some(0);
            self.skipped += excess as u64;
            if let Some(Event::Error(DecodeError::Overflow { dropped })) = self.pending.back_mut() {
                *dropped += excess;
            } else {
                self.errors += 1;
                self.pending.push_back(Event::Error(DecodeError::Overflow { dropped: excess }));
            }
        }
    }

    /// Marks the end of the stream: an unterminated tail is reported.
    pub fn finish(&mut self) {
        self.fin = true;
    }

    /// Drops buffered bytes and pending events without reporting them.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
        self.scanned = 0;
        self.discarding = None;
        self.pending.clear();
    }

    /// Bytes buffered and not yet decoded.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Lines decoded successfully.
    pub fn frames(&self) -> u64 {
        self.readings
    }

    /// Error events produced.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// Bytes not part of any accepted line.
    pub fn bytes_skipped(&self) -> u64 {
        self.skipped
    }

    /// Resets `frames`, `errors` and `bytes_skipped` to zero.
    pub fn reset_counters(&mut self) {
        self.readings = 0;
        self.errors = 0;
        self.skipped = 0;
    }

    fn error(&mut self, e: DecodeError, skipped: usize) -> Event {
        self.errors += 1;
        self.skipped += skipped as u64;
        Event::Error(e)
    }

    /// Next decoded event, or `None` when more bytes are needed.
    pub fn next_event(&mut self) -> Option<Event> {
        if let Some(ev) = self.pending.pop_front() {
            return Some(ev);
        }
        loop {
            let data = &self.buf[self.pos..];
            let from = self.scanned.saturating_sub(self.pos).min(data.len());
            let newline = data[from..].iter().position(|&b| b == b'\n').map(|i| from + i);
            if let Some(done) = self.discarding {
                match newline {
                    Some(i) => {
                        let skipped = done + i + 1;
                        self.consume(i + 1);
                        self.discarding = None;
                        return Some(self.error(DecodeError::LineTooLong { skipped }, skipped));
                    }
                    None if self.fin && done + data.len() > 0 => {
                        let skipped = done + data.len();
                        self.consume(data.len());
                        self.discarding = None;
                        return Some(self.error(DecodeError::LineTooLong { skipped }, skipped));
                    }
                    None => {
                        let n = data.len();
                        self.discarding = Some(done + n);
                        self.consume(n);
                        return None;
                    }
                }
            }
            match newline {
                Some(i) if i < MAX_LINE_LEN => {
                    let result = parse_line(&data[..i], self.channels, i + 1);
                    self.consume(i + 1);
                    return Some(match result {
                        Ok(r) => {
                            self.readings += 1;
                            Event::Reading(r)
                        }
                        Err(e) => self.error(e, i + 1),
                    });
                }
                Some(_) => self.discarding = Some(0),
                None if data.len() >= MAX_LINE_LEN => self.discarding = Some(0),
                None if self.fin && !data.is_empty() => {
                    let skipped = data.len();
                    self.consume(skipped);
                    return Some(self.error(DecodeError::Truncated { skipped }, skipped));
                }
                None => {
                    self.scanned = self.buf.len();
                    return None;
                }
            }
        }
    }

    fn consume(&mut self, n: usize) {
        self.pos += n;
        self.scanned = self.pos;
    }
}

/// Decodes a complete byte string of any length: pushed in pieces well below [`MAX_BUFFER`]
/// with the events drained after each, then finished.
pub fn decode_all(bytes: &[u8], channels: Option<u8>) -> Vec<Event> {
    let mut dec = Decoder::new();
    dec.set_channels(channels);
    let mut out = Vec::new();
    for piece in bytes.chunks(MAX_BUFFER / 16) {
        dec.push(piece);
        out.extend(std::iter::from_fn(|| dec.next_event()));
    }
    dec.finish();
    out.extend(std::iter::from_fn(|| dec.next_event()));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(counts: &[u16]) -> Event {
        Event::Reading(Reading { counts: counts.to_vec() })
    }

    #[test]
    fn decode_all_keeps_every_reading_of_a_multi_megabyte_dump() {
        // 24,040 readings is the dump that used to come back with only its last 5,013.
        let n = 300_000usize;
        let mut bytes = Vec::new();
        for i in 0..n {
            let c = (i % 1024) as u16;
            bytes.extend_from_slice(&encode_reading(&[c, 1023 - c, 5, 600]));
        }
        assert!(bytes.len() > 3 << 20, "{} bytes", bytes.len());
        for channels in [None, Some(4)] {
            let ev = decode_all(&bytes, channels);
            assert_eq!(ev.len(), n, "every event is a reading, no error");
            assert!(ev.iter().all(|e| matches!(e, Event::Reading(_))));
            let c = ((n - 1) % 1024) as u16;
            assert_eq!(ev.last(), Some(&reading(&[c, 1023 - c, 5, 600])));
            assert_eq!(ev[0], reading(&[0, 1023, 5, 600]));
        }
    }

    #[test]
    fn lines_and_errors() {
        let bytes = b"1,2,3\n1023,0,7\r\n\n1024,1,1\n1,x,3\n1,2\n1,2,3,4,5,6,7,8,9\n5,6,7";
        let ev = decode_all(bytes, Some(3));
        assert_eq!(
            ev,
            vec![
                reading(&[1, 2, 3]),
                reading(&[1023, 0, 7]),
                Event::Error(DecodeError::Empty { skipped: 1 }),
                Event::Error(DecodeError::OutOfRange { field: 0, value: 1024, skipped: 9 }),
                Event::Error(DecodeError::BadNumber { field: 1, text: "x".into(), skipped: 6 }),
                Event::Error(DecodeError::WrongCount { expected: 3, got: 2, skipped: 4 }),
                Event::Error(DecodeError::TooManyFields { got: 9, skipped: 18 }),
                Event::Error(DecodeError::Truncated { skipped: 5 }),
            ]
        );
    }

    #[test]
    fn long_line_is_bounded_and_reported_once() {
        let mut d = Decoder::new();
        for _ in 0..100 {
            d.push(&[b'7'; 100]);
            assert_eq!(d.next_event(), None);
            assert_eq!(d.buffered(), 0, "an overlong line is discarded as it arrives");
        }
        d.push(b"\n4,5\n");
        assert_eq!(d.next_event(), Some(Event::Error(DecodeError::LineTooLong { skipped: 10_001 })));
        assert_eq!(d.next_event(), Some(reading(&[4, 5])));
    }

    #[test]
    fn commands() {
        assert_eq!(HostCommand::parse_line(b"8"), Some(HostCommand::Channels(8)));
        assert_eq!(HostCommand::parse_line(b"3\r"), Some(HostCommand::Channels(3)));
        assert_eq!(HostCommand::parse_line(b"0"), Some(HostCommand::Stop));
        assert_eq!(HostCommand::parse_line(b"9"), None);
        assert_eq!(HostCommand::parse_line(b"x"), None);
        let mut p = CommandParser::new();
        p.push(b"4\n12345678901234567890\n0\n");
        assert_eq!(p.next_line(), Some(Some(HostCommand::Channels(4))));
        assert_eq!(p.next_line(), Some(None));
        assert_eq!(p.next_line(), Some(Some(HostCommand::Stop)));
        assert_eq!(p.next_line(), None);
        assert_eq!(encode_reading(&[0, 1023, 2000]), b"0,1023,1023\n".to_vec());
    }
}
