//! Property and unit tests of the sans-IO Glasses 2 live-data codec.

use firmware_host::tobii::codec::*;
use proptest::prelude::*;

fn finite() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![-1.0e6..1.0e6f64, any::<f64>().prop_filter("finite", |v| v.is_finite())]
}

fn arb_gaze() -> impl Strategy<Value = GazeSample> {
    (
        any::<i64>(),
        any::<i64>(),
        any::<u64>(),
        prop::option::of(finite()),
        prop::option::of([finite(), finite()]),
    )
        .prop_map(|(ts_us, status, gidx, latency, gp)| GazeSample {
            ts_us,
            status,
            gidx: Some(gidx),
            latency: latency.or(Some(0.0)),
            gp,
        })
}

fn arb_eye() -> impl Strategy<Value = Eye> {
    prop_oneof![Just(Eye::Left), Just(Eye::Right)]
}

fn arb_pupil() -> impl Strategy<Value = PupilSample> {
    (any::<i64>(), any::<i64>(), prop::option::of(any::<u64>()), arb_eye(), prop::option::of(finite()))
        .prop_map(|(ts_us, status, gidx, eye, pd)| PupilSample { ts_us, status, gidx, eye, pd })
}

fn arb_direction() -> impl Strategy<Value = GazeDirection> {
    (
        any::<i64>(),
        any::<i64>(),
        prop::option::of(any::<u64>()),
        arb_eye(),
        prop::option::of([finite(), finite(), finite()]),
    )
        .prop_map(|(ts_us, status, gidx, eye, gd)| GazeDirection { ts_us, status, gidx, eye, gd })
}

fn arb_packet() -> impl Strategy<Value = (Vec<u8>, Packet)> {
    prop_oneof![
        arb_gaze().prop_map(|g| (encode_gaze(&g), Packet::Gaze(g))),
        arb_pupil().prop_map(|p| (encode_pupil(&p), Packet::Pupil(p))),
        arb_direction().prop_map(|d| (encode_direction(&d), Packet::Direction(d))),
    ]
}

/// Float fields within a few ulps (serde_json's default parser is not always
/// correctly rounded); everything else equal.
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs()) || (a - b).abs() < 1e-300
}

fn close_opt<const N: usize>(a: Option<[f64; N]>, b: Option<[f64; N]>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.iter().zip(&b).all(|(x, y)| close(*x, *y)),
        _ => false,
    }
}

fn same(a: &Packet, b: &Packet) -> bool {
    match (a, b) {
        (Packet::Gaze(x), Packet::Gaze(y)) => {
            (x.ts_us, x.status, x.gidx) == (y.ts_us, y.status, y.gidx)
                && close_opt(x.latency.map(|v| [v]), y.latency.map(|v| [v]))
                && close_opt(x.gp, y.gp)
        }
        (Packet::Pupil(x), Packet::Pupil(y)) => {
            (x.ts_us, x.status, x.gidx, x.eye) == (y.ts_us, y.status, y.gidx, y.eye)
                && close_opt(x.pd.map(|v| [v]), y.pd.map(|v| [v]))
        }
        (Packet::Direction(x), Packet::Direction(y)) => {
            (x.ts_us, x.status, x.gidx, x.eye) == (y.ts_us, y.status, y.gidx, y.eye) && close_opt(x.gd, y.gd)
        }
        _ => a == b,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..5000)) {
        let results = parse_datagram(&bytes);
        prop_assert!(!results.is_empty());
        let _ = parse_keep_alive(&bytes);
    }

    #[test]
    fn json_like_noise_never_panics(bytes in prop::collection::vec(prop::sample::select(b"{}[]\":,0123456789.e-tsgpldnul \n".to_vec()), 0..500)) {
        let _ = parse_datagram(&bytes);
    }

    #[test]
    fn arbitrary_json_objects_never_panic(v in prop::collection::btree_map("[a-z]{1,3}", prop_oneof![
        any::<i64>().prop_map(serde_json::Value::from),
        finite().prop_map(serde_json::Value::from),
        "[a-z]{0,4}".prop_map(serde_json::Value::from),
        Just(serde_json::Value::Null),
        prop::collection::vec(finite(), 0..4).prop_map(serde_json::Value::from),
    ], 0..8)) {
        let text = serde_json::to_vec(&v).expect("json");
        let _ = parse_packet(&text);
    }

    #[test]
    fn encode_decode_round_trip((bytes, packet) in arb_packet()) {
        let got = parse_packet(&bytes).expect("parses");
        prop_assert!(same(&got, &packet), "{:?} vs {:?}", got, packet);
    }

    #[test]
    fn keep_alive_round_trip(key in "[ -~]{0,40}") {
        let k = parse_keep_alive(&keep_alive(&key)).expect("keep-alive");
        prop_assert_eq!(k, KeepAlive { kind: LIVE_DATA.into(), key: key.clone(), op: "start".into() });
        prop_assert_eq!(parse_keep_alive(&keep_alive_stop(&key)).expect("stop").op, "stop");
    }

    /// Valid lines interleaved with garbage lines in one datagram: every valid packet is
    /// recovered in order and every garbage line is one error.
    #[test]
    fn lines_with_garbage(items in prop::collection::vec(prop_oneof![
        arb_packet().prop_map(Ok),
        "[^\n]{0,30}".prop_map(|g| Err(format!("!{g}"))),
    ], 1..10)) {
        let mut bytes = Vec::new();
        for item in &items {
            match item {
                Ok((b, _)) => bytes.extend(b),
                Err(g) => bytes.extend(g.as_bytes()),
            }
            bytes.push(b'\n');
        }
        prop_assume!(bytes.len() <= MAX_DATAGRAM);
        let got = parse_datagram(&bytes);
        prop_assert_eq!(got.len(), items.len());
        for (g, want) in got.iter().zip(&items) {
            match want {
                Ok((_, p)) => {
                    let ok = g.as_ref().is_ok_and(|g| same(g, p));
                    prop_assert!(ok, "{:?} vs {:?}", g, p);
                }
                Err(_) => {
                    let is_json_error = matches!(g, Err(ParseError::Json { .. }));
                    prop_assert!(is_json_error, "{:?}", g);
                }
            }
        }
    }
}

#[test]
fn invalid_gaze_sample_has_no_point() {
    let g = GazeSample { ts_us: 5, status: 1, gidx: Some(9), latency: Some(2.0), gp: None };
    let p = parse_packet(&encode_gaze(&g)).expect("parse");
    assert_eq!(p, Packet::Gaze(g.clone()));
    assert_eq!(g.valid_gp(), None);
    let ok = GazeSample { status: 0, gp: Some([0.5, 0.25]), ..g };
    assert_eq!(ok.valid_gp(), Some([0.5, 0.25]));
}

#[test]
fn nesting_is_bounded() {
    let deep = "[".repeat(100_000);
    assert!(matches!(parse_packet(deep.as_bytes()), Err(ParseError::TooLarge { .. })));
    let deep = "[".repeat(1000);
    assert!(matches!(parse_packet(deep.as_bytes()), Err(ParseError::Json { .. })));
}
