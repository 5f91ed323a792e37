//! Property and unit tests of the sans-IO force-board line codec.

mod common;

use firmware_host::codec::Codec;
use firmware_host::forceboard::codec::*;
use proptest::prelude::*;

fn decode_chunked(bytes: &[u8], channels: Option<u8>, chunk: usize) -> Vec<Event> {
    let mut dec = Decoder::new();
    dec.set_channels(channels);
    common::decode_chunked(dec, bytes, chunk, |dec| {
        assert!(dec.buffered() < MAX_LINE_LEN, "at most one partial line is buffered");
    })
}

fn readings(events: &[Event]) -> Vec<Vec<u16>> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Reading(r) => Some(r.counts.clone()),
            _ => None,
        })
        .collect()
}

fn is_subsequence(needle: &[Vec<u16>], hay: &[Vec<u16>]) -> bool {
    let mut it = hay.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

fn arb_counts(n: usize) -> impl Strategy<Value = Vec<u16>> + Clone {
    prop::collection::vec(0u16..=1023, n)
}

#[derive(Clone, Debug)]
enum Chunk {
    Line(Vec<u16>),
    /// A line of bytes that are not digits, commas or `\n`, with its `\n`.
    GarbageLine(Vec<u8>),
    /// A strict prefix of a line (no `\n`); it merges with whatever follows.
    Truncated(Vec<u16>, f64),
}

fn arb_chunk(n: usize) -> impl Strategy<Value = Chunk> {
    let garbage = prop::collection::vec(
        any::<u8>().prop_map(|b| if b.is_ascii_digit() || b == b',' || b == b'\n' { b'~' } else { b }),
        0..80,
    );
    prop_oneof![
        6 => arb_counts(n).prop_map(Chunk::Line),
        2 => garbage.prop_map(Chunk::GarbageLine),
        2 => (arb_counts(n), 0.0..1.0f64).prop_map(|(c, k)| Chunk::Truncated(c, k)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..3000),
        channels in prop::option::of(1u8..=8),
        chunk in 1usize..300,
    ) {
        let events = decode_chunked(&bytes, channels, chunk);
        let newlines = bytes.iter().filter(|&&b| b == b'\n').count();
        prop_assert!(events.len() <= newlines + 1);
    }

    #[test]
    fn digit_heavy_noise_never_panics(
        bytes in prop::collection::vec(prop::sample::select(b"0123456789,\n\r x".to_vec()), 0..3000),
        chunk in 1usize..100,
    ) {
        decode_chunked(&bytes, Some(4), chunk);
    }

    #[test]
    fn line_round_trip(n in 1usize..=8, counts in prop::collection::vec(0u16..=1023, 8)) {
        let counts = counts[..n].to_vec();
        let bytes = encode_reading(&counts);
        prop_assert!(bytes.len() <= MAX_LINE_LEN);
        prop_assert_eq!(decode_all(&bytes, Some(n as u8)), vec![Event::Reading(Reading { counts: counts.clone() })]);
        let mut crlf = bytes[..bytes.len() - 1].to_vec();
        crlf.extend(b"\r\n");
        prop_assert_eq!(decode_all(&crlf, None), vec![Event::Reading(Reading { counts })]);
    }

    #[test]
    fn commands_round_trip(n in 0u8..=8) {
        let cmd = if n == 0 { HostCommand::Stop } else { HostCommand::Channels(n) };
        let mut p = CommandParser::new();
        for b in cmd.to_bytes() {
            p.push(&[b]);
        }
        prop_assert_eq!(p.next_line(), Some(Some(cmd)));
        prop_assert_eq!(p.next_line(), None);
    }

    /// Every valid line that starts on a line boundary is recovered in order; a truncated
    /// line can only spoil (or merge into) the line after it; garbage lines are errors.
    #[test]
    fn recovery(n in 1usize..=8, chunks in prop::collection::vec(arb_chunk(8), 0..30), chunk in 1usize..200) {
        let chunks: Vec<Chunk> = chunks.into_iter().map(|c| match c {
            Chunk::Line(v) => Chunk::Line(v[..n].to_vec()),
            Chunk::Truncated(v, k) => Chunk::Truncated(v[..n].to_vec(), k),
            g => g,
        }).collect();
        let mut bytes = Vec::new();
        let mut robust = Vec::new();
        let (mut truncated, mut garbage) = (0, 0);
        let mut after_truncation = false;
        for c in &chunks {
            match c {
                Chunk::Line(v) => {
                    bytes.extend(encode_reading(v));
                    if !after_truncation {
                        robust.push(v.clone());
                    }
                    after_truncation = false;
                }
                Chunk::GarbageLine(g) => {
                    bytes.extend(g);
                    bytes.push(b'\n');
                    garbage += 1;
                    after_truncation = false;
                }
                Chunk::Truncated(v, keep) => {
                    let line = encode_reading(v);
                    let cut = ((line.len() as f64 * keep) as usize).min(line.len() - 1);
                    bytes.extend(&line[..cut]);
                    truncated += 1;
                    after_truncation = true;
                }
            }
        }
        let whole = decode_all(&bytes, Some(n as u8));
        let got = readings(&whole);
        prop_assert!(is_subsequence(&robust, &got), "lost lines:\nexpected {robust:?}\ngot {got:?}");
        let lines = chunks.iter().filter(|c| matches!(c, Chunk::Line(_))).count();
        prop_assert!(got.len() <= lines + truncated);
        let errors = whole.iter().filter(|e| matches!(e, Event::Error(_))).count();
        prop_assert!(errors >= garbage.min(1) || garbage == 0);
        prop_assert_eq!(decode_chunked(&bytes, Some(n as u8), chunk), whole);
    }
}

#[test]
fn first_partial_line_is_indistinguishable() {
    // Why the driver drains before starting: a line's tail can be a valid reading.
    let ev = decode_all(b"23,1000,5\n", None);
    assert_eq!(ev, vec![Event::Reading(Reading { counts: vec![23, 1000, 5] })]);
}

#[test]
fn overflow_is_reported_and_decoding_resumes() {
    let mut dec = Decoder::new();
    let line = encode_reading(&[1, 2, 3]);
    for _ in 0..20_000 {
        dec.push(&line);
    }
    assert!(dec.buffered() <= MAX_BUFFER);
    let events: Vec<Event> = std::iter::from_fn(|| dec.next_event()).collect();
    assert!(matches!(events[0], Event::Error(DecodeError::Overflow { .. })), "{:?}", &events[..2]);
    assert!(events.len() > 1000);
    assert!(events[2..].iter().all(|e| matches!(e, Event::Reading(_))));
}
