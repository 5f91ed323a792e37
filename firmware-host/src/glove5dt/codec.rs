//! Sans-IO codec for the 5DT Data Glove 5: host commands, sample packets, the info
//! block and the `U` acknowledgement.
//!
//! # Resynchronisation rule
//!
//! Sample values may be anything from 0 to 255, so `0x80` also occurs inside packets;
//! only the checksum tells a real header from a data byte. At the front of the buffer:
//!
//! 1. `0x80` starts a sample candidate: 9 bytes whose checksum must match. A valid
//!    candidate is still compared with every *inner* candidate, i.e. a complete, valid
//!    event starting at offsets 1..9 (the signature of a truncated packet that
//!    swallowed the start of the next one). The inner one wins only if the outer packet
//!    does not end on a boundary (a plausible start or the end of data). A valid packet
//!    followed by another or by garbage therefore survives, and a truncated packet
//!    followed by a valid one loses only its own bytes (unless the byte after the outer
//!    candidate happens to be start-like too).
//! 2. `B R` starts an info candidate: 32 bytes with all undefined bits and reserved
//!    bytes zero.
//! 3. `U` is an acknowledgement only while one is expected
//!    ([`Decoder::expect_ack`], one per `A` sent); otherwise it is an ordinary byte.
//!
//! A sample candidate with a bad checksum (or cut off by the end of data) is reported
//! as [`DecodeError::Truncated`] if a valid event starts inside it (decoding resumes
//! there), otherwise as [`DecodeError::BadChecksum`] and skipped whole. An info
//! candidate failing a content check is reported as [`DecodeError::BadInfo`] and
//! skipped up to the next plausible start, like bytes that start nothing, which are
//! reported as one [`DecodeError::Garbage`]. A valid event is always a plausible start, so it is
//! never skipped by a garbage scan.
//!
//! The remaining ambiguity: when two overlapping candidates both pass the checksum
//! (a 1-in-256 coincidence, possible only where a data byte is `0x80` or `B R`), the
//! boundary rule decides and can pick the wrong one, losing that one packet. In a
//! stream of back-to-back valid packets the outer candidate always ends on the next
//! header and is kept, so such streams decode exactly; after a truncation it takes a
//! second coincidence (a start-like byte right after the outer candidate). An earlier
//! rule that let the inner candidate win whenever it too ended on a boundary lost
//! samples of a level hand (roll = `0x80` in every sample) in live streams.
//!
//! Decisions are only taken once the bytes they depend on are present (or
//! [`Codec::finish`](crate::codec::Codec::finish) was called), so the event sequence does not depend on how the
//! input was split into [`Codec::push`](crate::codec::Codec::push) calls, except when a garbage run longer than
//! [`MAX_SKIP`] is reported in pieces. Because a data byte `0x80` near the end of the
//! buffer can only be judged once the next bytes arrive, a reader should call
//! [`Codec::finish`](crate::codec::Codec::finish) whenever the line has been idle for longer than a packet time
//! (the driver does, after each read timeout); a later push continues the stream.

use crate::codec::{resync_step, ByteQueue, Codec, Step};
use serde::Serialize;

/// First byte of a sample packet.
pub const SAMPLE_HEADER: u8 = 0x80;
/// Length of a sample packet.
pub const SAMPLE_LEN: usize = 9;
/// Length of the info block.
pub const INFO_LEN: usize = 32;
/// The first two bytes of the info block.
pub const INFO_MAGIC: [u8; 2] = *b"BR";
/// Reply to [`HostCommand::Ping`].
pub const ACK: u8 = b'U';
/// Longest garbage run reported as one error.
pub const MAX_SKIP: usize = 4096;
/// Bound on unconsumed buffered bytes.
pub const MAX_BUFFER: usize = 64 * 1024;
/// Bit of info byte 4 set for a right-hand glove.
pub const INFO_RIGHT_HAND: u8 = 0x01;
/// Bit of info byte 5 set when the pitch/roll sensor is fitted.
pub const INFO_PITCH_ROLL: u8 = 0x10;

/// A command byte from the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum HostCommand {
    /// `A`: are you there? (reply `U`).
    Ping,
    /// `G`: glove information (reply: the info block).
    GetInfo,
    /// `C`: one sample.
    Single,
    /// `D`: stream samples.
    Stream,
    /// Any other byte (stops a stream, nothing else).
    Other(u8),
}

impl HostCommand {
    /// The wire byte.
    pub fn to_byte(self) -> u8 {
        match self {
            HostCommand::Ping => b'A',
            HostCommand::GetInfo => b'G',
            HostCommand::Single => b'C',
            HostCommand::Stream => b'D',
            HostCommand::Other(b) => b,
        }
    }

    /// The command a byte stands for.
    pub fn from_byte(b: u8) -> HostCommand {
        match b {
            b'A' => HostCommand::Ping,
            b'G' => HostCommand::GetInfo,
            b'C' => HostCommand::Single,
            b'D' => HostCommand::Stream,
            other => HostCommand::Other(other),
        }
    }
}

/// One sample: raw flexure per finger and the tilt sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Default)]
pub struct GloveSample {
    /// Thumb, index, middle, ring, little; 0–255, larger = more flexed.
    pub fingers: [u8; 5],
    /// Pitch sensor, 0–255 (128 = level; 0 if no tilt sensor is fitted).
    pub pitch: u8,
    /// Roll sensor, 0–255 (128 = level; 0 if no tilt sensor is fitted).
    pub roll: u8,
}

/// The glove information block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct GloveInfo {
    /// Firmware version, major part (byte 2).
    pub version_major: u8,
    /// Firmware version, minor part (byte 3).
    pub version_minor: u8,
    /// Right-hand glove (byte 4, bit 0).
    pub right_hand: bool,
    /// Pitch/roll sensor fitted (byte 5, bit 4).
    pub pitch_roll: bool,
}

/// Checksum of a sample: the low byte of the sum of `bytes` (bytes 1–7 of a packet).
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |acc, b| acc.wrapping_add(*b))
}

/// Encodes a sample packet.
pub fn encode_sample(s: &GloveSample) -> [u8; SAMPLE_LEN] {
    let f = s.fingers;
    let mut out = [SAMPLE_HEADER, f[0], f[1], f[2], f[3], f[4], s.pitch, s.roll, 0];
    out[8] = checksum(&out[1..8]);
    out
}

/// Encodes the info block.
pub fn encode_info(info: &GloveInfo) -> [u8; INFO_LEN] {
    let mut out = [0u8; INFO_LEN];
    out[..2].copy_from_slice(&INFO_MAGIC);
    out[2] = info.version_major;
    out[3] = info.version_minor;
    out[4] = if info.right_hand { INFO_RIGHT_HAND } else { 0 };
    out[5] = if info.pitch_roll { INFO_PITCH_ROLL } else { 0 };
    out
}

/// Something decoded from the glove's byte stream.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Event {
    /// A sample packet.
    Sample(GloveSample),
    /// The info block.
    Info(GloveInfo),
    /// The `U` reply to `A`.
    Ack,
    /// Bytes that were skipped.
    Error(DecodeError),
}

/// Why bytes were skipped; every variant says how many.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
pub enum DecodeError {
    /// Bytes that start no packet.
    #[error("skipped {skipped} bytes of garbage")]
    Garbage {
        /// Bytes skipped.
        skipped: usize,
    },
    /// A complete sample packet whose checksum does not match.
    #[error("sample packet checksum 0x{got:02x}, expected 0x{expected:02x}; skipped {skipped} bytes")]
    BadChecksum {
        /// Checksum computed over bytes 1–7.
        expected: u8,
        /// Checksum byte received.
        got: u8,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A packet cut short by the start of the next one or by the end of data.
    #[error("truncated {kind}: {got} of {expected} bytes; skipped {skipped} bytes")]
    Truncated {
        /// `"sample"` or `"info block"`.
        kind: &'static str,
        /// Bytes present.
        got: usize,
        /// Bytes a complete packet has.
        expected: usize,
        /// Bytes skipped.
        skipped: usize,
    },
    /// A block starting `B R` that fails a content check.
    #[error("bad info block ({reason}); skipped {skipped} bytes")]
    BadInfo {
        /// Which check failed.
        reason: &'static str,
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

/// Why a position is not the start of an acceptable event.
#[derive(Clone, Copy, Debug)]
enum Reason {
    NotStart,
    BadChecksum { expected: u8, got: u8 },
    Truncated { kind: &'static str, got: usize, expected: usize },
    BadInfo(&'static str),
}

impl Reason {
    fn into_error(self, skipped: usize) -> DecodeError {
        match self {
            Reason::NotStart => DecodeError::Garbage { skipped },
            Reason::BadChecksum { expected, got } => DecodeError::BadChecksum { expected, got, skipped },
            Reason::Truncated { kind, got, expected } => {
                DecodeError::Truncated { kind, got, expected, skipped }
            }
            Reason::BadInfo(reason) => DecodeError::BadInfo { reason, skipped },
        }
    }
}

type Check<T> = crate::codec::Check<T, Reason>;
type Decision = crate::codec::Decision<Event, Reason>;

/// Read-only view of the unconsumed bytes plus the decoding context.
struct View<'a> {
    data: &'a [u8],
    fin: bool,
    acks: u32,
}

impl View<'_> {
    fn at(&self, i: usize) -> &[u8] {
        &self.data[i.min(self.data.len())..]
    }

    /// A complete, valid event at `i`: (length, event).
    fn event_at(&self, i: usize) -> Check<(usize, Event)> {
        let d = self.at(i);
        match d.first() {
            None => Check::No(Reason::NotStart),
            Some(&SAMPLE_HEADER) => self.sample_at(d),
            Some(&b) if b == INFO_MAGIC[0] => self.info_at(d),
            Some(&ACK) if self.acks > 0 => Check::Yes((1, Event::Ack)),
            Some(_) => Check::No(Reason::NotStart),
        }
    }

    fn sample_at(&self, d: &[u8]) -> Check<(usize, Event)> {
        if d.len() < SAMPLE_LEN {
            return self.short("sample", d.len(), SAMPLE_LEN);
        }
        let expected = checksum(&d[1..8]);
        if d[8] != expected {
            return Check::No(Reason::BadChecksum { expected, got: d[8] });
        }
        let s = GloveSample { fingers: [d[1], d[2], d[3], d[4], d[5]], pitch: d[6], roll: d[7] };
        Check::Yes((SAMPLE_LEN, Event::Sample(s)))
    }

    fn info_at(&self, d: &[u8]) -> Check<(usize, Event)> {
        match d.get(1) {
            None if self.fin => return Check::No(Reason::NotStart),
            None => return Check::More,
            Some(&b) if b != INFO_MAGIC[1] => return Check::No(Reason::NotStart),
            Some(_) => {}
        }
        if d.get(4).is_some_and(|b| b & !INFO_RIGHT_HAND != 0) {
            return Check::No(Reason::BadInfo("undefined bits set in the hand byte"));
        }
        if d.get(5).is_some_and(|b| b & !INFO_PITCH_ROLL != 0) {
            return Check::No(Reason::BadInfo("undefined bits set in the sensor byte"));
        }
        if d.iter().take(INFO_LEN).skip(6).any(|&b| b != 0) {
            return Check::No(Reason::BadInfo("reserved bytes are not zero"));
        }
        if d.len() < INFO_LEN {
            return self.short("info block", d.len(), INFO_LEN);
        }
        let info = GloveInfo {
            version_major: d[2],
            version_minor: d[3],
            right_hand: d[4] & INFO_RIGHT_HAND != 0,
            pitch_roll: d[5] & INFO_PITCH_ROLL != 0,
        };
        Check::Yes((INFO_LEN, Event::Info(info)))
    }

    /// `More` while the stream goes on, a truncation once it has ended.
    fn short<T>(&self, kind: &'static str, got: usize, expected: usize) -> Check<T> {
        if self.fin {
            Check::No(Reason::Truncated { kind, got, expected })
        } else {
            Check::More
        }
    }

    /// Whether an event could start at `i` (first-byte checks only).
    fn plausible_at(&self, i: usize) -> Check<()> {
        let d = self.at(i);
        match d {
            [] => Check::No(Reason::NotStart),
            [SAMPLE_HEADER, ..] => Check::Yes(()),
            [ACK, ..] if self.acks > 0 => Check::Yes(()),
            [b'B'] if !self.fin => Check::More,
            [b'B', b'R', ..] => Check::Yes(()),
            _ => Check::No(Reason::NotStart),
        }
    }

    /// Whether position `p` is a packet boundary (a plausible start or the end of data).
    fn boundary_at(&self, p: usize) -> Check<bool> {
        if p >= self.data.len() {
            return if self.fin { Check::Yes(true) } else { Check::More };
        }
        match self.plausible_at(p) {
            Check::Yes(()) => Check::Yes(true),
            Check::More => Check::More,
            Check::No(_) => Check::Yes(false),
        }
    }

    /// The first valid event starting in `1..span`: `Yes(offset)`, `No` if none.
    fn inner_event(&self, span: usize) -> Check<usize> {
        for q in 1..span {
            if let Check::No(_) = self.plausible_at(q) {
                continue;
            }
            match self.event_at(q) {
                Check::Yes(_) => return Check::Yes(q),
                Check::More => return Check::More,
                Check::No(_) => {}
            }
        }
        Check::No(Reason::NotStart)
    }

    /// The decision at the front of the buffer, including the inner-packet rule.
    fn decide(&self) -> Decision {
        let front = self.data.first().copied();
        match self.event_at(0) {
            Check::More => Decision::More,
            Check::No(reason @ (Reason::NotStart | Reason::BadInfo(_))) => Decision::Reject(reason, None),
            Check::No(reason) => {
                let (kind, expected) = if front == Some(SAMPLE_HEADER) {
                    ("sample", SAMPLE_LEN)
                } else {
                    ("info block", INFO_LEN)
                };
                let span = expected.min(self.data.len()).max(1);
                match self.inner_event(span) {
                    Check::More => Decision::More,
                    Check::Yes(q) => Decision::Reject(Reason::Truncated { kind, got: q, expected }, Some(q)),
                    Check::No(_) => Decision::Reject(reason, Some(span)),
                }
            }
            Check::Yes((len, event)) => {
                if !matches!(event, Event::Sample(_)) {
                    return Decision::Accept(len, event);
                }
                for q in 1..len {
                    match self.inner_conflict(len, q) {
                        Check::More => return Decision::More,
                        Check::No(_) | Check::Yes(false) => {}
                        Check::Yes(true) => {
                            let reason = Reason::Truncated { kind: "sample", got: q, expected: SAMPLE_LEN };
                            return Decision::Reject(reason, Some(q));
                        }
                    }
                }
                Decision::Accept(len, event)
            }
        }
    }

    /// For a valid inner event at `q`: Yes(true) = prefer the inner event, Yes(false) = keep the outer.
    ///
    /// The outer packet is kept whenever it ends on a boundary: in a stream of back-to-back
    /// samples the front candidate is the synchronised one, and the inner one often *also*
    /// ends on a boundary (a level hand's roll byte is 128 = `0x80` in every sample, so the
    /// byte that would follow the inner candidate is again start-like).
    fn inner_conflict(&self, outer_len: usize, q: usize) -> Check<bool> {
        match self.plausible_at(q) {
            Check::Yes(()) => {}
            Check::More => return Check::More,
            Check::No(r) => return Check::No(r),
        }
        match self.event_at(q) {
            Check::Yes(_) => {}
            Check::More => return Check::More,
            Check::No(r) => return Check::No(r),
        }
        match self.boundary_at(outer_len) {
            Check::Yes(outer_ok) => Check::Yes(!outer_ok),
            Check::No(r) => Check::No(r),
            Check::More => Check::More,
        }
    }
}

/// Sans-IO decoder for the glove's byte stream (a [`Codec`]).
///
/// Push bytes as they arrive, then call [`Codec::next_event`] until it returns
/// `None`; call [`Codec::finish`] at the end of the stream or when the line is idle.
#[derive(Debug, Clone)]
pub struct Decoder {
    queue: ByteQueue,
    acks: u32,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder { queue: ByteQueue::new(MAX_BUFFER), acks: 0 }
    }
}

impl Decoder {
    /// An empty decoder expecting no acknowledgement.
    pub fn new() -> Self {
        Decoder::default()
    }

    /// Announces that an `A` was sent: the next `U` not inside a packet is its reply.
    pub fn expect_ack(&mut self) {
        self.acks = self.acks.saturating_add(1);
        self.queue.set_scan_hint(0);
    }

    /// Acknowledgements still expected.
    pub fn acks_expected(&self) -> u32 {
        self.acks
    }
}

impl Codec for Decoder {
    type Event = Event;

    /// A data byte `0x80` near the end of the buffer is judged only once the next bytes
    /// arrive or the line is idle.
    const FINISH_WHEN_IDLE: bool = true;

    crate::codec::queue_in_field!(queue);

    /// Forgets expected acknowledgements too (e.g. after a device reset).
    fn on_clear(&mut self) {
        self.acks = 0;
    }

    /// Events decoded successfully are samples, info blocks and acknowledgements.
    fn next_event(&mut self) -> Option<Event> {
        if let Some(dropped) = self.queue.take_overflow() {
            return Some(Event::Error(DecodeError::Overflow { dropped }));
        }
        let view = View { data: self.queue.data(), fin: self.queue.fin(), acks: self.acks };
        let front = (view.data.len(), view.fin);
        match resync_step(front, self.queue.scan_hint(), MAX_SKIP, || view.decide(), |i| view.plausible_at(i))
        {
            Step::More { scan_hint } => {
                self.queue.set_scan_hint(scan_hint);
                None
            }
            Step::Accept(len, event) => {
                self.queue.accept(len);
                if event == Event::Ack {
                    self.acks = self.acks.saturating_sub(1);
                }
                Some(event)
            }
            Step::Reject(reason, skip) => {
                self.queue.reject(skip);
                Some(Event::Error(reason.into_error(skip)))
            }
        }
    }
}

/// Decodes a complete byte string of any length, expecting `acks` acknowledgements: pushed in
/// pieces well below [`MAX_BUFFER`] with the events drained after each, then finished.
pub fn decode_all(bytes: &[u8], acks: u32) -> Vec<Event> {
    let mut dec = Decoder::new();
    for _ in 0..acks {
        dec.expect_ack();
    }
    crate::codec::decode_all(dec, MAX_BUFFER, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::Codec;

    #[test]
    fn decode_all_keeps_every_sample_of_a_multi_megabyte_dump() {
        // 18,048 samples is the dump that used to come back with only its last 7,281.
        let n = 400_000usize;
        let mut bytes = encode_info(&GloveInfo {
            version_major: 1,
            version_minor: 2,
            right_hand: true,
            pitch_roll: true,
        })
        .to_vec();
        for i in 0..n {
            let k = (i % 251) as u8;
            let s = GloveSample { fingers: [k, k / 2, 255 - k, 7, 200], pitch: 128, roll: (i % 7) as u8 };
            bytes.extend_from_slice(&encode_sample(&s));
        }
        assert!(bytes.len() > 3 << 20, "{} bytes", bytes.len());
        let ev = decode_all(&bytes, 0);
        let samples = ev.iter().filter(|e| matches!(e, Event::Sample(_))).count();
        let errors: Vec<_> = ev.iter().filter(|e| matches!(e, Event::Error(_))).take(3).collect();
        assert_eq!((samples, errors.len()), (n, 0), "first errors {errors:?}");
        assert!(matches!(ev[0], Event::Info(GloveInfo { right_hand: true, .. })));
        let k = ((n - 1) % 251) as u8;
        let last =
            GloveSample { fingers: [k, k / 2, 255 - k, 7, 200], pitch: 128, roll: ((n - 1) % 7) as u8 };
        assert_eq!(ev.last(), Some(&Event::Sample(last)));
    }

    fn sample(k: u8) -> GloveSample {
        GloveSample { fingers: [k, 10, 20, 30, 40], pitch: 128, roll: 127 }
    }

    #[test]
    fn checksum_is_low_byte_of_sum() {
        let p = encode_sample(&GloveSample { fingers: [255, 255, 255, 255, 255], pitch: 255, roll: 255 });
        assert_eq!(p[8], ((255u32 * 7) & 0xff) as u8);
        assert_eq!(
            decode_all(&p, 0),
            vec![Event::Sample(GloveSample { fingers: [255; 5], pitch: 255, roll: 255 })]
        );
    }

    #[test]
    fn truncated_then_valid_keeps_the_valid_one() {
        let a = encode_sample(&sample(0x80));
        let b = encode_sample(&sample(7));
        let mut bytes = a[..4].to_vec();
        bytes.extend(b);
        let ev = decode_all(&bytes, 0);
        assert_eq!(
            ev,
            vec![
                Event::Error(DecodeError::Truncated { kind: "sample", got: 4, expected: 9, skipped: 4 }),
                Event::Sample(sample(7)),
            ]
        );
    }

    /// A level hand (roll = 128 = 0x80 in every sample): where the inner candidate at the
    /// roll byte also passes its checksum, both candidates end on a start-like byte; the
    /// synchronised outer samples must all be kept (an earlier rule lost them).
    #[test]
    fn level_hand_stream_with_a_coincident_inner_checksum_decodes_exactly() {
        let a = GloveSample { fingers: [12, 40, 41, 42, 43], pitch: 128, roll: 0x80 };
        let ea = encode_sample(&a);
        // the inner candidate at offset 7 of `a` is [0x80, cs_a, 0x80, b.f0..b.f4, b.pitch]:
        // choose b.pitch equal to its checksum
        let fingers = [50u8, 60, 70, 80, 90];
        let inner_sum: u32 = [ea[8], 0x80].iter().chain(&fingers).map(|&v| u32::from(v)).sum();
        let b = GloveSample { fingers, pitch: (inner_sum & 0xff) as u8, roll: 0x80 };
        let c = GloveSample { fingers: [1, 2, 3, 4, 5], pitch: 128, roll: 0x80 };
        let mut bytes = ea.to_vec();
        bytes.extend(encode_sample(&b));
        bytes.extend(encode_sample(&c));
        let inner = &bytes[7..16];
        assert_eq!(checksum(&inner[1..8]), inner[8], "the test must build the coincidence");
        assert_eq!(decode_all(&bytes, 0), vec![Event::Sample(a), Event::Sample(b), Event::Sample(c)]);
    }

    #[test]
    fn ack_only_when_expected() {
        assert_eq!(decode_all(b"U", 1), vec![Event::Ack]);
        assert_eq!(decode_all(b"U", 0), vec![Event::Error(DecodeError::Garbage { skipped: 1 })]);
        let mut d = Decoder::new();
        d.expect_ack();
        d.push(b"UU");
        d.finish();
        assert_eq!(d.next_event(), Some(Event::Ack));
        assert_eq!(d.next_event(), Some(Event::Error(DecodeError::Garbage { skipped: 1 })));
        assert_eq!(d.acks_expected(), 0);
    }

    #[test]
    fn info_round_trip_and_checks() {
        let info = GloveInfo { version_major: 2, version_minor: 1, right_hand: true, pitch_roll: true };
        let bytes = encode_info(&info);
        assert_eq!(&bytes[..6], &[b'B', b'R', 2, 1, 1, 0x10]);
        assert_eq!(decode_all(&bytes, 0), vec![Event::Info(info)]);
        let mut bad = bytes;
        bad[20] = 1;
        let ev = decode_all(&bad, 0);
        assert_eq!(
            ev,
            vec![Event::Error(DecodeError::BadInfo { reason: "reserved bytes are not zero", skipped: 32 })]
        );
    }

    #[test]
    fn single_packet_with_inner_header_needs_finish() {
        let s = GloveSample { fingers: [0x80, 1, 2, 3, 4], pitch: 5, roll: 6 };
        let mut d = Decoder::new();
        d.push(&encode_sample(&s));
        // The data byte 0x80 at offset 1 could start a packet: wait for more bytes or finish.
        assert_eq!(d.next_event(), None);
        d.finish();
        assert_eq!(d.next_event(), Some(Event::Sample(s)));
        assert_eq!(d.next_event(), None);
    }
}
