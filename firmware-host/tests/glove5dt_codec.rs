//! Property and unit tests of the sans-IO 5DT glove codec.

mod common;

use firmware_host::codec::Codec;
use firmware_host::glove5dt::codec::*;
use proptest::prelude::*;

fn decode_chunked(bytes: &[u8], acks: u32, chunk: usize) -> Vec<Event> {
    let mut dec = Decoder::new();
    for _ in 0..acks {
        dec.expect_ack();
    }
    common::decode_chunked(dec, bytes, chunk, |_| {})
}

fn samples(events: &[Event]) -> Vec<GloveSample> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Sample(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn is_subsequence(needle: &[GloveSample], hay: &[GloveSample]) -> bool {
    let mut it = hay.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

fn arb_sample(max: u8) -> impl Strategy<Value = GloveSample> + Clone {
    (prop::array::uniform5(0..=max), 0..=max, 0..=max).prop_map(|(fingers, pitch, roll)| GloveSample {
        fingers,
        pitch,
        roll,
    })
}

fn arb_info() -> impl Strategy<Value = GloveInfo> {
    (any::<u8>(), any::<u8>(), any::<bool>(), any::<bool>()).prop_map(
        |(version_major, version_minor, right_hand, pitch_roll)| GloveInfo {
            version_major,
            version_minor,
            right_hand,
            pitch_roll,
        },
    )
}

/// Garbage that contains no possible start (no 0x80, `B` or `U`).
fn garbage() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(
        any::<u8>().prop_map(|b| if matches!(b, 0x80 | b'B' | b'U') { b'~' } else { b }),
        1..40,
    )
}

#[derive(Clone, Debug)]
enum Chunk {
    Sample(GloveSample),
    Garbage(Vec<u8>),
    /// A strict, non-empty prefix of a sample packet: `keep` in [0, 1) of its length.
    Truncated(GloveSample, f64),
    /// A sample with its checksum broken.
    Corrupt(GloveSample),
}

fn arb_chunk(max: u8) -> impl Strategy<Value = Chunk> {
    prop_oneof![
        6 => arb_sample(max).prop_map(Chunk::Sample),
        2 => garbage().prop_map(Chunk::Garbage),
        2 => (arb_sample(max), 0.0..1.0f64).prop_map(|(s, k)| Chunk::Truncated(s, k)),
        1 => arb_sample(max).prop_map(Chunk::Corrupt),
    ]
}

/// Bytes, expected samples, number of damaged chunks.
fn build(chunks: &[Chunk]) -> (Vec<u8>, Vec<GloveSample>, usize) {
    let (mut bytes, mut expected, mut damaged) = (Vec::new(), Vec::new(), 0);
    for c in chunks {
        match c {
            Chunk::Sample(s) => {
                bytes.extend(encode_sample(s));
                expected.push(*s);
            }
            Chunk::Garbage(g) => bytes.extend(g),
            Chunk::Truncated(s, keep) => {
                let p = encode_sample(s);
                let n = ((SAMPLE_LEN as f64 * keep) as usize).clamp(1, SAMPLE_LEN - 1);
                bytes.extend(&p[..n]);
                damaged += 1;
            }
            Chunk::Corrupt(s) => {
                let mut p = encode_sample(s);
                // A wrong checksum, but never the header byte 0x80 (that would make the
                // damaged packet look like the start of another one: garbage, not a bad checksum).
                p[8] = p[8].wrapping_add(if p[8].wrapping_add(1) == SAMPLE_HEADER { 2 } else { 1 });
                bytes.extend(p);
                damaged += 1;
            }
        }
    }
    (bytes, expected, damaged)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000), acks in 0u32..3, chunk in 1usize..300) {
        let events = decode_chunked(&bytes, acks, chunk);
        let skipped: usize = events.iter().map(|e| match e {
            Event::Error(DecodeError::Garbage { skipped } | DecodeError::BadChecksum { skipped, .. }
                | DecodeError::Truncated { skipped, .. } | DecodeError::BadInfo { skipped, .. }) => *skipped,
            _ => 0,
        }).sum();
        prop_assert!(skipped <= bytes.len());
    }

    #[test]
    fn header_heavy_noise_never_panics(
        bytes in prop::collection::vec(prop::sample::select(vec![0x80u8, b'B', b'R', b'U', 0, 1, 0x10, 0xff]), 0..3000),
        chunk in 1usize..100,
    ) {
        decode_chunked(&bytes, 2, chunk);
    }

    #[test]
    fn sample_round_trip(s in arb_sample(255)) {
        let bytes = encode_sample(&s);
        prop_assert_eq!(bytes[0], SAMPLE_HEADER);
        prop_assert_eq!(bytes[8], checksum(&bytes[1..8]));
        prop_assert_eq!(decode_all(&bytes, 0), vec![Event::Sample(s)]);
    }

    #[test]
    fn info_round_trip(info in arb_info()) {
        prop_assert_eq!(decode_all(&encode_info(&info), 0), vec![Event::Info(info)]);
    }

    #[test]
    fn commands_round_trip(b in any::<u8>()) {
        prop_assert_eq!(HostCommand::from_byte(b).to_byte(), b);
    }

    /// Any values: every valid packet without a start-like data byte (0x80, `B`) survives,
    /// in order; damage adds at most one indistinguishable packet per damaged chunk;
    /// chunking is irrelevant. (A packet with such a data byte can lose a 1-in-256
    /// checksum coincidence against an overlapping candidate; see the codec doc.)
    #[test]
    fn recovery_any_values(chunks in prop::collection::vec(arb_chunk(255), 0..30), chunk in 1usize..200) {
        let (bytes, expected, damaged) = build(&chunks);
        let whole = decode_all(&bytes, 0);
        let got = samples(&whole);
        let robust: Vec<GloveSample> = expected.iter().copied().filter(|s| {
            let b = encode_sample(s);
            !b[1..8].iter().any(|&x| x == SAMPLE_HEADER || x == b'B')
        }).collect();
        prop_assert!(is_subsequence(&robust, &got), "lost packets:\nexpected {expected:?}\ngot {got:?}");
        prop_assert!(got.len() <= expected.len() + damaged);
        prop_assert_eq!(decode_chunked(&bytes, 0, chunk), whole);
    }

    /// Valid packets only: decoding is exact, except the documented ambiguity (module
    /// doc): a 0x80 or `B` byte after the header (data or checksum) can start a second
    /// candidate that also passes its checksum, and the boundary rule may pick it.
    #[test]
    fn clean_stream_is_exact(
        ss in prop::collection::vec(arb_sample(255), 0..40)
            .prop_filter("no header-like byte inside a packet", |ss| ss.iter().all(|s| {
                !encode_sample(s)[1..].iter().any(|&x| x == SAMPLE_HEADER || x == b'B')
            })),
        chunk in 1usize..50,
    ) {
        let bytes: Vec<u8> = ss.iter().flat_map(encode_sample).collect();
        let events = decode_chunked(&bytes, 0, chunk);
        prop_assert_eq!(events, ss.into_iter().map(Event::Sample).collect::<Vec<_>>());
    }

    /// Values below 0x80 (no header byte inside packets), damage by garbage and bad
    /// checksums only: recovery is exact and every damage is reported once.
    #[test]
    fn recovery_exact_small_values(
        chunks in prop::collection::vec(arb_chunk(0x7f).prop_filter("no truncation, no header-like checksum", |c| match c {
            Chunk::Truncated(..) => false,
            // A checksum of 0x80 or `B` is the documented ambiguity (see clean_stream_is_exact).
            Chunk::Sample(s) | Chunk::Corrupt(s) => !encode_sample(s)[1..].iter().any(|&x| x == SAMPLE_HEADER || x == b'B'),
            _ => true,
        }), 0..30),
        chunk in 1usize..200,
    ) {
        let (bytes, expected, corrupt) = build(&chunks);
        let events = decode_chunked(&bytes, 0, chunk);
        prop_assert_eq!(samples(&events), expected);
        let bad = events.iter().filter(|e| matches!(e, Event::Error(DecodeError::BadChecksum { .. }))).count();
        prop_assert_eq!(bad, corrupt);
        let runs = chunks.iter().zip(std::iter::once(None).chain(chunks.iter().map(Some)))
            .filter(|(c, prev)| matches!(c, Chunk::Garbage(_)) && !matches!(prev, Some(Chunk::Garbage(_))))
            .count();
        let garbage = events.iter().filter(|e| matches!(e, Event::Error(DecodeError::Garbage { .. }))).count();
        prop_assert_eq!(garbage, runs);
    }

    /// Acks and info blocks between samples (the reply pattern of a driver).
    #[test]
    fn replies_between_samples(ss in prop::collection::vec(arb_sample(255), 0..10), info in arb_info(), acks in 1u32..4) {
        let mut bytes = Vec::new();
        let mut want = Vec::new();
        for _ in 0..acks {
            bytes.push(ACK);
            want.push(Event::Ack);
        }
        bytes.extend(encode_info(&info));
        want.push(Event::Info(info));
        for s in &ss {
            bytes.extend(encode_sample(s));
            want.push(Event::Sample(*s));
        }
        prop_assert_eq!(decode_all(&bytes, acks), want);
    }
}

#[test]
fn bad_checksum_is_skipped_whole() {
    let a = GloveSample { fingers: [1, 2, 3, 4, 5], pitch: 6, roll: 7 };
    let mut bad = encode_sample(&a);
    bad[8] ^= 0x40;
    let mut bytes = bad.to_vec();
    bytes.extend(encode_sample(&a));
    let ev = decode_all(&bytes, 0);
    assert_eq!(
        ev,
        vec![
            Event::Error(DecodeError::BadChecksum { expected: bad[8] ^ 0x40, got: bad[8], skipped: 9 }),
            Event::Sample(a)
        ]
    );
}

#[test]
fn valid_packet_followed_by_garbage_survives() {
    let a = GloveSample { fingers: [0x80, 0x80, 3, 4, 5], pitch: 6, roll: 7 };
    let mut bytes = encode_sample(&a).to_vec();
    bytes.extend(b"\x01\x02\x03");
    let ev = decode_all(&bytes, 0);
    assert_eq!(ev, vec![Event::Sample(a), Event::Error(DecodeError::Garbage { skipped: 3 })]);
}

#[test]
fn garbage_spew_keeps_buffer_bounded() {
    let mut dec = Decoder::new();
    let junk = vec![0x11u8; 10_000];
    for _ in 0..20 {
        dec.push(&junk);
        while dec.next_event().is_some() {}
        assert!(dec.buffered() <= MAX_SKIP, "{}", dec.buffered());
    }
    let mut dec = Decoder::new();
    for _ in 0..20 {
        dec.push(&junk);
    }
    assert!(dec.buffered() <= MAX_BUFFER);
    assert!(matches!(dec.next_event(), Some(Event::Error(DecodeError::Overflow { .. }))));
}
