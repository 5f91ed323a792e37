//! Sans-IO codec for the force board: host commands and data lines.
//!
//! See the [module doc](super) for the format. Every line (terminated by `\n`) gives
//! exactly one event: a [`Reading`] or a [`DecodeError`] saying why the line was
//! rejected and how many bytes it had. A line longer than [`MAX_LINE_LEN`] is
//! discarded as it arrives (after [`Codec::next_event`](crate::codec::Codec::next_event) the buffer holds at most one line's worth) and
//! reported once its `\n` arrives. Decisions depend only on where the `\n` bytes are,
//! so the event sequence does not depend on how the input was split into
//! [`Codec::push`](crate::codec::Codec::push) calls.

use super::{MAX_CHANNELS, MAX_COUNT};
use crate::codec::{ByteQueue, Codec};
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

/// Sans-IO line decoder (a [`Codec`]).
///
/// Push bytes as they arrive, then call [`Codec::next_event`] until it returns
/// `None`; call [`Codec::finish`] at the end of the stream.
#[derive(Clone, Debug)]
pub struct Decoder {
    queue: ByteQueue,
    /// Bytes of an overlong line already dropped, while discarding it.
    discarding: Option<usize>,
    channels: Option<u8>,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder { queue: ByteQueue::new(MAX_BUFFER), discarding: None, channels: None }
    }
}

impl Decoder {
    /// A decoder accepting any count of 1..=8 values per line.
    pub fn new() -> Self {
        Decoder::default()
    }

    /// The required value count (`None`: any of 1..=8).
    pub fn channels(&self) -> Option<u8> {
        self.channels
    }

    /// Changes the required value count (from the next line decoded).
    pub fn set_channels(&mut self, channels: Option<u8>) {
        self.channels = channels;
    }

    fn error(&mut self, e: DecodeError, skipped: usize) -> Event {
        self.queue.reject(skipped);
        Event::Error(e)
    }
}

impl Codec for Decoder {
    type Event = Event;

    crate::codec::queue_in_field!(queue);

    /// Dropped bytes leave the front inside a line: decoding resumes after the next `\n`.
    fn on_overflow(&mut self) {
        self.discarding = Some(0);
    }

    fn on_clear(&mut self) {
        self.discarding = None;
    }

    fn next_event(&mut self) -> Option<Event> {
        if let Some(dropped) = self.queue.take_overflow() {
            return Some(Event::Error(DecodeError::Overflow { dropped }));
        }
        loop {
            let data = self.queue.data();
            let len = data.len();
            let from = self.queue.scan_hint().min(len);
            let newline = data[from..].iter().position(|&b| b == b'\n').map(|i| from + i);
            let fin = self.queue.fin();
            if let Some(done) = self.discarding {
                match newline {
                    Some(i) => {
                        let skipped = done + i + 1;
                        self.discarding = None;
                        self.queue.consume(i + 1);
                        self.queue.count_error(skipped);
                        return Some(Event::Error(DecodeError::LineTooLong { skipped }));
                    }
                    None if fin && done + len > 0 => {
                        let skipped = done + len;
                        self.discarding = None;
                        self.queue.consume(len);
                        self.queue.count_error(skipped);
                        return Some(Event::Error(DecodeError::LineTooLong { skipped }));
                    }
                    None => {
                        self.discarding = Some(done + len);
                        self.queue.consume(len);
                        return None;
                    }
                }
            }
            match newline {
                Some(i) if i < MAX_LINE_LEN => {
                    return Some(match parse_line(&data[..i], self.channels, i + 1) {
                        Ok(r) => {
                            self.queue.accept(i + 1);
                            Event::Reading(r)
                        }
                        Err(e) => self.error(e, i + 1),
                    });
                }
                Some(_) => self.discarding = Some(0),
                None if len >= MAX_LINE_LEN => self.discarding = Some(0),
                None if fin && len > 0 => {
                    return Some(self.error(DecodeError::Truncated { skipped: len }, len))
                }
                None => {
                    self.queue.set_scan_hint(len);
                    return None;
                }
            }
        }
    }
}

/// Decodes a complete byte string of any length: pushed in pieces well below [`MAX_BUFFER`]
/// with the events drained after each, then finished.
pub fn decode_all(bytes: &[u8], channels: Option<u8>) -> Vec<Event> {
    crate::codec::decode_all(Decoder { channels, ..Decoder::default() }, MAX_BUFFER, bytes)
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
