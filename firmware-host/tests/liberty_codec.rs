//! Property and unit tests of the sans-IO Liberty codec.

mod common;

use firmware_host::codec::Codec;
use firmware_host::liberty::codec::*;
use proptest::prelude::*;

// ---------------------------------------------------------------- helpers

fn decode_chunked(items: &[Item], mode: DecodeMode, bytes: &[u8], chunk: usize) -> Vec<Event> {
    common::decode_chunked(Decoder::with_mode(items.to_vec(), mode), bytes, chunk, |_| {})
}

/// Keeps only the fields the output list carries.
fn project(mut rec: StationRecord, items: &[Item]) -> StationRecord {
    let has = |i: Item| items.contains(&i);
    if !has(Item::Position) {
        rec.position = None;
    }
    if !has(Item::EulerDeg) {
        rec.euler_deg = None;
    }
    if !has(Item::Dcm) {
        rec.dcm = None;
    }
    if !has(Item::Quaternion) {
        rec.quaternion = None;
    }
    if !has(Item::Timestamp) {
        rec.timestamp_ms = None;
    }
    if !has(Item::FrameCount) {
        rec.frame_count = None;
    }
    rec
}

fn records(events: &[Event]) -> Vec<StationRecord> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Record(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

fn device_errors(events: &[Event]) -> usize {
    events.iter().filter(|e| matches!(e, Event::Error(DecodeError::Device { .. }))).count()
}

fn is_subsequence(needle: &[StationRecord], hay: &[StationRecord]) -> bool {
    let mut it = hay.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

fn finite_f32() -> BoxedStrategy<f32> {
    any::<f32>().prop_map(|v| if v.is_finite() { v } else { 0.0 }).boxed()
}

/// Replaces CR bytes so CR LF appears only where items put it (keeps finite floats finite).
fn strip_cr(bytes: [u8; 4]) -> [u8; 4] {
    bytes.map(|b| if b == b'\r' { b'\r' + 1 } else { b })
}

fn no_cr_f32() -> BoxedStrategy<f32> {
    finite_f32().prop_map(|v| f32::from_le_bytes(strip_cr(v.to_le_bytes()))).boxed()
}

fn no_cr_u32() -> BoxedStrategy<u32> {
    any::<u32>().prop_map(|v| u32::from_le_bytes(strip_cr(v.to_le_bytes()))).boxed()
}

fn arb_tag() -> impl Strategy<Value = Tag> {
    prop::sample::select(vec![Tag::Liberty, Tag::Patriot, Tag::Latus])
}

/// A full record (every field set) with the given value strategies.
fn arb_record(f: BoxedStrategy<f32>, u: BoxedStrategy<u32>) -> BoxedStrategy<StationRecord> {
    (
        (1u8..=16, arb_tag(), prop::sample::select(vec![b'C', b'P'])),
        (
            prop::array::uniform3(f.clone()),
            prop::array::uniform3(f.clone()),
            prop::array::uniform9(f.clone()),
            prop::array::uniform4(f),
        ),
        (u.clone(), u),
    )
        .prop_map(|((station, tag, command), (p, e, d, q), (ts, fc))| {
            let mut r = StationRecord::new(station);
            r.tag = tag;
            r.command = command;
            r.position = Some(p);
            r.euler_deg = Some(e);
            r.dcm = Some(d);
            r.quaternion = Some(q);
            r.timestamp_ms = Some(ts);
            r.frame_count = Some(fc);
            r
        })
        .boxed()
}

fn any_items() -> impl Strategy<Value = Vec<Item>> {
    prop::collection::vec(prop::sample::select(Item::ALL.to_vec()), 1..8)
}

/// Items without CR LF except one at the end (the shape real configurations use).
fn crlf_terminated_items() -> impl Strategy<Value = Vec<Item>> {
    let body: Vec<Item> = Item::ALL.into_iter().filter(|&i| i != Item::CrLf).collect();
    prop::collection::vec(prop::sample::select(body), 1..6).prop_map(|mut v| {
        v.push(Item::CrLf);
        v
    })
}

fn garbage_excluding(excluded: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>().prop_map(move |b| if excluded.contains(&b) { b'~' } else { b }), 1..40)
}

/// One piece of a generated stream.
#[derive(Clone, Debug)]
enum Chunk {
    /// A complete frame; `error` is a non-OK device error byte, if any.
    Frame(StationRecord, Option<u8>),
    /// Bytes between frames.
    Garbage(Vec<u8>),
    /// A strict prefix of a frame: `keep` in [0, 1) of its length.
    Truncated(StationRecord, f64),
}

fn arb_chunk(
    rec: impl Strategy<Value = StationRecord> + Clone,
    garbage: impl Strategy<Value = Vec<u8>>,
    err: impl Strategy<Value = u8>,
) -> impl Strategy<Value = Chunk> {
    prop_oneof![
        5 => rec.clone().prop_map(|r| Chunk::Frame(r, None)),
        1 => (rec.clone(), err).prop_map(|(r, e)| Chunk::Frame(r, Some(e))),
        2 => garbage.prop_map(Chunk::Garbage),
        2 => (rec, 0.0..1.0f64).prop_map(|(r, k)| Chunk::Truncated(r, k)),
    ]
}

fn bad_error_byte() -> impl Strategy<Value = u8> {
    any::<u8>().prop_filter("not OK", |b| !error_code_ok(*b))
}

fn bad_error_char() -> impl Strategy<Value = u8> {
    (b'A'..=b'Z').prop_map(|b| b)
}

/// Serialises chunks; returns the bytes, the expected records and the expected device errors.
fn build(
    chunks: &[Chunk],
    items: &[Item],
    format: OutputFormat,
) -> (Vec<u8>, Vec<StationRecord>, usize, usize) {
    let enc = |r: &StationRecord| match format {
        OutputFormat::Binary => encode_binary(r, items),
        OutputFormat::Ascii => encode_ascii(r, items),
    };
    let (mut bytes, mut expected, mut dev, mut truncated) = (Vec::new(), Vec::new(), 0, 0);
    for c in chunks {
        match c {
            Chunk::Frame(r, None) => {
                bytes.extend(enc(r));
                expected.push(project(r.clone(), items));
            }
            Chunk::Frame(r, Some(e)) => {
                let mut r = r.clone();
                r.error_code = *e;
                bytes.extend(enc(&r));
                dev += 1;
            }
            Chunk::Garbage(g) => bytes.extend(g),
            Chunk::Truncated(r, keep) => {
                let full = enc(r);
                let n = ((full.len() as f64) * keep) as usize;
                bytes.extend(&full[..n.min(full.len() - 1)]);
                truncated += 1;
            }
        }
    }
    (bytes, expected, dev, truncated)
}

/// ASCII records decode with format Ascii, command 0 and a space error char.
fn as_ascii(mut r: StationRecord) -> StationRecord {
    r.tag = Tag::Liberty;
    r.format = OutputFormat::Ascii;
    r.command = 0;
    r.error_code = b' ';
    r
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..2000),
        items in any_items(),
        chunk in 1usize..300,
    ) {
        for mode in [DecodeMode::Auto, DecodeMode::Binary, DecodeMode::Ascii] {
            let events = decode_chunked(&items, mode, &bytes, chunk);
            let skipped: usize = events.iter().map(|e| match e {
                Event::Error(DecodeError::Garbage { skipped }) => *skipped,
                _ => 0,
            }).sum();
            prop_assert!(skipped <= bytes.len());
        }
    }

    #[test]
    fn tag_heavy_noise_never_panics(
        bytes in prop::collection::vec(prop::sample::select(
            b"LYPAU\r\n 0123456789.-CP\x15\x16\x00\x20\x26".to_vec()), 0..3000),
        chunk in 1usize..100,
    ) {
        for mode in [DecodeMode::Auto, DecodeMode::Binary, DecodeMode::Ascii] {
            decode_chunked(&DRIVER_ITEMS, mode, &bytes, chunk);
        }
    }

    #[test]
    fn binary_round_trip(rec in arb_record(finite_f32(), any::<u32>().boxed()), items in any_items()) {
        let bytes = encode_binary(&rec, &items);
        prop_assert_eq!(bytes.len(), HEADER_LEN + payload_len(&items));
        let events = decode_all(&items, DecodeMode::Binary, &bytes);
        prop_assert_eq!(events, vec![Event::Record(project(rec, &items))]);
    }

    #[test]
    fn ascii_round_trip(
        rec in arb_record((-1.0e5f32..1.0e5).boxed(), any::<u32>().boxed()),
        items in any_items(),
    ) {
        let bytes = encode_ascii(&rec, &items);
        let events = decode_all(&items, DecodeMode::Ascii, &bytes);
        prop_assert_eq!(events.len(), 1);
        let Event::Record(got) = &events[0] else { panic!("not a record: {events:?}") };
        let want = project(rec, &items);
        prop_assert_eq!(got.station, want.station);
        prop_assert_eq!(got.timestamp_ms, want.timestamp_ms);
        prop_assert_eq!(got.frame_count, want.frame_count);
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 0.0005 + y.abs() * 1e-6);
        prop_assert_eq!(got.position.is_some(), want.position.is_some());
        if let (Some(a), Some(b)) = (got.position, want.position) { prop_assert!(close(&a, &b)); }
        if let (Some(a), Some(b)) = (got.euler_deg, want.euler_deg) { prop_assert!(close(&a, &b)); }
        if let (Some(a), Some(b)) = (got.dcm, want.dcm) { prop_assert!(close(&a, &b)); }
        if let (Some(a), Some(b)) = (got.quaternion, want.quaternion) { prop_assert!(close(&a, &b)); }
    }

    /// Any item list: every valid frame survives in order; a truncated frame can add at most one
    /// indistinguishable record (its header plus following bytes that happen to pass every check).
    #[test]
    fn binary_recovery_any_items(
        items in any_items(),
        chunks in prop::collection::vec(arb_chunk(
            arb_record(finite_f32(), any::<u32>().boxed()),
            garbage_excluding(b"LP"),
            bad_error_byte()), 0..30),
        chunk in 1usize..200,
    ) {
        let (bytes, expected, _, truncated) = build(&chunks, &items, OutputFormat::Binary);
        for mode in [DecodeMode::Binary, DecodeMode::Auto] {
            let events = decode_chunked(&items, mode, &bytes, chunk);
            let got = records(&events);
            prop_assert!(is_subsequence(&expected, &got), "lost frames:\nexpected {expected:?}\ngot {got:?}");
            prop_assert!(got.len() <= expected.len() + truncated);
        }
    }

    /// CR LF terminated item lists: recovery is exact, device errors are counted, chunking is irrelevant.
    #[test]
    fn binary_recovery_exact(
        items in crlf_terminated_items(),
        chunks in prop::collection::vec(arb_chunk(
            arb_record(no_cr_f32(), no_cr_u32()),
            garbage_excluding(b"LP\r\n"),
            bad_error_byte()), 0..30),
        chunk in 1usize..200,
    ) {
        let (bytes, expected, dev, _) = build(&chunks, &items, OutputFormat::Binary);
        let whole = decode_all(&items, DecodeMode::Binary, &bytes);
        prop_assert_eq!(records(&whole), expected.clone());
        prop_assert_eq!(device_errors(&whole), dev);
        let has_garbage = chunks.iter().any(|c| matches!(c, Chunk::Garbage(_)));
        let errors = whole.iter().filter(|e| matches!(e, Event::Error(_))).count();
        prop_assert!(!has_garbage || errors > dev, "garbage must be reported");
        prop_assert_eq!(decode_chunked(&items, DecodeMode::Binary, &bytes, chunk), whole.clone());
        prop_assert_eq!(records(&decode_chunked(&items, DecodeMode::Auto, &bytes, chunk)), expected);
    }

    #[test]
    fn ascii_recovery_exact(
        items in crlf_terminated_items(),
        chunks in prop::collection::vec(arb_chunk(
            arb_record((-999.0f32..999.0).boxed(), any::<u32>().boxed()),
            garbage_excluding(b"0123456789\r\n"),
            bad_error_char()), 0..30),
        chunk in 1usize..200,
    ) {
        let (bytes, expected, dev, _) = build(&chunks, &items, OutputFormat::Ascii);
        for mode in [DecodeMode::Ascii, DecodeMode::Auto] {
            let events = decode_chunked(&items, mode, &bytes, chunk);
            let got = records(&events);
            prop_assert_eq!(got.len(), expected.len(), "events {:?}", events);
            for (g, w) in got.iter().zip(&expected) {
                prop_assert_eq!(encode_ascii(g, &items), encode_ascii(w, &items));
                prop_assert_eq!(g, &project(as_ascii(g.clone()), &items));
            }
            prop_assert_eq!(device_errors(&events), dev);
        }
    }

    /// Binary frames and ASCII lines mixed in one stream (Auto mode) with damage in between.
    #[test]
    fn mixed_recovery_auto(
        items in crlf_terminated_items(),
        chunks in prop::collection::vec((arb_chunk(
            arb_record((-999.0f32..999.0).prop_map(|v| f32::from_le_bytes(strip_cr(v.to_le_bytes()))).boxed(), no_cr_u32()),
            garbage_excluding(b"LP0123456789\r\n"),
            bad_error_char()), any::<bool>()), 0..30),
    ) {
        let mut bytes = Vec::new();
        let mut expected = Vec::new();
        for (c, ascii) in &chunks {
            let format = if *ascii { OutputFormat::Ascii } else { OutputFormat::Binary };
            let (b, e, _, _) = build(std::slice::from_ref(c), &items, format);
            bytes.extend(b);
            expected.extend(e.into_iter().map(|r| if *ascii { encode_ascii(&r, &items) } else { encode_binary(&r, &items) }));
        }
        let got: Vec<Vec<u8>> = records(&decode_all(&items, DecodeMode::Auto, &bytes))
            .iter()
            .map(|r| match r.format {
                OutputFormat::Ascii => encode_ascii(r, &items),
                OutputFormat::Binary => encode_binary(r, &items),
            })
            .collect();
        prop_assert_eq!(got, expected);
    }

    #[test]
    fn commands_round_trip(
        items in any_items(),
        station in prop::option::of(1u8..=16),
        pick in 0usize..10,
    ) {
        let cmd = match pick {
            0 => HostCommand::Format(OutputFormat::Ascii),
            1 => HostCommand::Format(OutputFormat::Binary),
            2 => HostCommand::Units(Units::Inches),
            3 => HostCommand::Units(Units::Centimetres),
            4 => HostCommand::Continuous,
            5 => HostCommand::Single,
            6 => HostCommand::StationMap,
            7 => HostCommand::WhoAmI,
            8 => HostCommand::Unknown(b"X9".to_vec()),
            _ => HostCommand::OutputList { station, items },
        };
        let mut p = CommandParser::new();
        let bytes = cmd.to_bytes();
        for b in &bytes {
            p.push(std::slice::from_ref(b));
        }
        prop_assert_eq!(p.next_command(), Some(cmd));
        prop_assert_eq!(p.next_command(), None);
    }
}

// ---------------------------------------------------------------- examples

fn rec(station: u8) -> StationRecord {
    let mut r = StationRecord::new(station);
    r.position = Some([1.5, -2.25, 30.0]);
    r.quaternion = Some([1.0, 0.0, 0.0, 0.0]);
    r.timestamp_ms = Some(123_456);
    r.frame_count = Some(12);
    r
}

#[test]
fn truncated_header_then_valid_frame() {
    let items = DRIVER_ITEMS.to_vec();
    let a = encode_binary(&rec(1), &items);
    let b = encode_binary(&rec(2), &items);
    for cut in 1..a.len() {
        let mut bytes = a[..cut].to_vec();
        bytes.extend(&b);
        bytes.extend(&a);
        let events = decode_all(&items, DecodeMode::Binary, &bytes);
        let got: Vec<u8> = records(&events).iter().map(|r| r.station).collect();
        assert_eq!(got, vec![2, 1], "cut {cut}: {events:?}");
        assert_eq!(events.len(), 3, "one error for the truncated frame (cut {cut}): {events:?}");
    }
}

#[test]
fn valid_frame_followed_by_garbage_survives() {
    let items = vec![Item::Position, Item::FrameCount];
    let mut bytes = encode_binary(&rec(3), &items);
    bytes.extend(b"\x01\x02\x03 garbage");
    let events = decode_all(&items, DecodeMode::Binary, &bytes);
    assert_eq!(records(&events), vec![project(rec(3), &items)]);
    assert_eq!(events[1], Event::Error(DecodeError::Garbage { skipped: 11 }));
}

#[test]
fn tags_are_kept() {
    for tag in [Tag::Liberty, Tag::Patriot, Tag::Latus] {
        let mut r = rec(4);
        r.tag = tag;
        let bytes = encode_binary(&r, &DRIVER_ITEMS);
        assert_eq!(&bytes[..2], &tag.bytes());
        let events = decode_all(&DRIVER_ITEMS, DecodeMode::Auto, &bytes);
        assert_eq!(events, vec![Event::Record(project(r, &DRIVER_ITEMS))]);
    }
    let mut unknown = encode_binary(&rec(4), &DRIVER_ITEMS);
    unknown[..2].copy_from_slice(b"XY");
    let events = decode_all(&DRIVER_ITEMS, DecodeMode::Auto, &unknown);
    assert!(records(&events).is_empty());
    assert!(matches!(events[0], Event::Error(DecodeError::Garbage { .. })));
}

#[test]
fn replies_decode() {
    let mut bytes = encode_station_map(0b11_1111, 0b01_1111);
    let text = "Polhemus Liberty 240/8 emulator, serial EMU-0001, firmware 1.0\r\n";
    bytes.extend(encode_who_am_i(text));
    bytes.extend(encode_station_map_tagged(Tag::Patriot, 1, 1));
    for mode in [DecodeMode::Auto, DecodeMode::Binary, DecodeMode::Ascii] {
        let events = decode_all(&DRIVER_ITEMS, mode, &bytes);
        assert_eq!(
            events,
            vec![
                Event::StationMap { detected: 0b11_1111, active: 0b01_1111 },
                Event::WhoAmI(text.trim_end().to_string()),
                Event::StationMap { detected: 1, active: 1 },
            ]
        );
    }
    let map = StationMap { detected: 0b11_1111, active: 0b10_0101 };
    assert_eq!(map.active_stations(), vec![1, 3, 6]);
    assert_eq!(StationMap::bits_for(&[1, 3, 6]), 0b10_0101);
}

#[test]
fn error_byte_handling() {
    let items = DRIVER_ITEMS.to_vec();
    let mut ok = rec(5);
    ok.error_code = 0x20;
    let mut bad = rec(6);
    bad.error_code = 0x41;
    let mut bytes = encode_binary(&ok, &items);
    bytes.extend(encode_binary(&bad, &items));
    bytes.extend(encode_binary(&rec(7), &items));
    let mut dec = Decoder::new(items.clone());
    dec.push(&bytes);
    let events: Vec<Event> = std::iter::from_fn(|| dec.next_event()).collect();
    assert_eq!(records(&events).len(), 2);
    assert_eq!(events[0], Event::Record(project(ok, &items)));
    assert_eq!(events[1], Event::Error(DecodeError::Device { station: 6, code: 0x41 }));
    assert_eq!((dec.frames(), dec.errors()), (2, 1));
    assert_eq!(dec.bytes_skipped(), (HEADER_LEN + payload_len(&items)) as u64);
    let msg = DecodeError::Device { station: 6, code: 0x41 }.to_string();
    assert!(msg.contains("0x41") && msg.contains('6'), "{msg}");
}

#[test]
fn wrong_output_list_reports_lengths() {
    let bytes = encode_binary(&rec(1), &DRIVER_ITEMS);
    let events = decode_all(&DEFAULT_ITEMS, DecodeMode::Binary, &bytes);
    let Event::Error(err @ DecodeError::BadLength { got: 38, expected: 26, .. }) = &events[0] else {
        panic!("{events:?}");
    };
    assert!(err.to_string().contains("38") && err.to_string().contains("26"));
}

#[test]
fn ascii_line_format() {
    let items = vec![Item::Position, Item::Space, Item::FrameCount, Item::CrLf];
    let line = encode_ascii(&rec(2), &items);
    assert_eq!(
        String::from_utf8(line.clone()).expect("ascii"),
        "02     1.500   -2.250   30.000   12.000 \r\n"
    );
    let events = decode_all(&items, DecodeMode::Auto, &line);
    let r = &records(&events)[0];
    assert_eq!((r.station, r.frame_count, r.format), (2, Some(12), OutputFormat::Ascii));
}

#[test]
fn truncated_tail_reported_on_finish() {
    let items = DRIVER_ITEMS.to_vec();
    let bytes = encode_binary(&rec(1), &items);
    let mut dec = Decoder::new(items);
    dec.push(&bytes[..20]);
    assert_eq!(dec.next_event(), None, "waits for the rest");
    dec.finish();
    let ev = dec.next_event();
    assert!(
        matches!(
            ev,
            Some(Event::Error(DecodeError::Truncated { station: 1, got: 12, expected: 38, skipped: 20 }))
        ),
        "{ev:?}"
    );
    assert_eq!(dec.next_event(), None);
}

#[test]
fn garbage_spew_keeps_buffer_bounded() {
    let mut dec = Decoder::new(DRIVER_ITEMS.to_vec());
    let junk: Vec<u8> = (0..10_000u32).map(|i| (i % 7) as u8 + b'a').collect();
    let mut errors = 0;
    for _ in 0..100 {
        dec.push(&junk);
        while let Some(ev) = dec.next_event() {
            assert!(matches!(ev, Event::Error(_)));
            errors += 1;
        }
        assert!(dec.buffered() < MAX_SKIP + 16, "buffered {}", dec.buffered());
    }
    assert!(errors > 0);
    // a caller that never drains hits the hard bound
    let mut lazy = Decoder::new(DRIVER_ITEMS.to_vec());
    for _ in 0..100 {
        lazy.push(&junk);
    }
    assert!(lazy.buffered() <= MAX_BUFFER);
    assert!(matches!(lazy.next_event(), Some(Event::Error(DecodeError::Overflow { .. }))));
}

#[test]
fn item_lists_parse() {
    assert_eq!(parse_item_list("2,7,8,9,1"), Ok(DRIVER_ITEMS.to_vec()));
    assert_eq!(parse_item_list(" 2, 4 ,1"), Ok(DEFAULT_ITEMS.to_vec()));
    assert!(parse_item_list("2,3").is_err());
    assert!(parse_item_list("").is_err());
    assert_eq!(format_item_list(&DRIVER_ITEMS), "2,7,8,9,1");
    for item in Item::ALL {
        assert_eq!(Item::from_code(item.code()), Some(item));
        assert!(!item.name().is_empty());
    }
    assert_eq!(payload_len(&DRIVER_ITEMS), 38);
    assert_eq!(
        HostCommand::OutputList { station: None, items: DRIVER_ITEMS.to_vec() }.to_bytes(),
        b"O*,2,7,8,9,1\r"
    );
    assert_eq!(HostCommand::StationMap.to_bytes(), b"\x150\r");
    assert_eq!(HostCommand::WhoAmI.to_bytes(), b"\x16\r");
    assert!((Units::Inches.metres_per_unit() - 0.0254).abs() < 1e-12);
}

/// A multi-megabyte dump decodes every frame through `decode_all` (binary and ASCII): the
/// input is fed in pieces below the decoder's buffer bound, not dropped beyond it.
#[test]
fn decode_all_keeps_every_frame_of_a_multi_megabyte_dump() {
    let items = DRIVER_ITEMS.to_vec();
    let n = 60_000u32;
    let rec = |i: u32| {
        let mut r = StationRecord::new((i % 4 + 1) as u8);
        let x = i as f32 * 0.001;
        r.position = Some([x, -x, 12.5]);
        r.quaternion = Some([1.0, 0.0, 0.0, 0.0]);
        r.timestamp_ms = Some(i * 4);
        r.frame_count = Some(i / 4);
        r
    };
    let mut binary = Vec::new();
    for i in 0..n {
        encode_binary_into(&mut binary, &rec(i), &items);
    }
    assert!(binary.len() > 2 << 20, "{} bytes", binary.len());
    let ev = decode_all(&items, DecodeMode::Auto, &binary);
    let got = records(&ev);
    assert_eq!((got.len(), ev.len()), (n as usize, n as usize), "every event a record");
    assert_eq!(got.last(), Some(&project(rec(n - 1), &items)));

    let mut ascii = Vec::new();
    for i in 0..n {
        encode_ascii_into(&mut ascii, &rec(i), &items);
    }
    assert!(ascii.len() > 4 << 20, "{} bytes", ascii.len());
    for mode in [DecodeMode::Auto, DecodeMode::Ascii] {
        let ev = decode_all(&items, mode, &ascii);
        let got = records(&ev);
        assert_eq!((got.len(), ev.len()), (n as usize, n as usize), "{mode:?}: every event a record");
        assert_eq!(got.last().and_then(|r| r.frame_count), Some((n - 1) / 4));
    }
}
