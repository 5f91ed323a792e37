//! End-to-end: the emulator on a pseudo-terminal, driven through `LibertyDriver::open`.
//!
//! Timing assertions are lenient (the test machines are small and busy).

mod common;

use firmware_host::codec::Codec;
use firmware_host::liberty::codec::{
    Event, Item, OutputFormat, StationRecord, Units, CMD_SINGLE, DEFAULT_ITEMS, DRIVER_ITEMS,
};
use firmware_host::liberty::driver::LibertyDriver;
use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

type Driver = LibertyDriver<serialport::TTYPort>;

fn open(emu: &LibertyEmulator) -> Driver {
    LibertyDriver::open(&emu.port_path().to_string_lossy(), 115_200).expect("open pty slave")
}

/// Reads and decodes for `secs`; returns records and the number of decode errors.
fn stream_for(drv: &mut Driver, secs: f64) -> (Vec<StationRecord>, Vec<Event>) {
    common::stream_for(drv, secs, |ev| match ev {
        Event::Record(r) => Ok(r),
        other => Err(other),
    })
}

#[test]
fn emulator_end_to_end() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    assert!(emu.port_path().starts_with("/dev/"), "{:?}", emu.port_path());
    let mut drv = open(&emu);

    let who = drv.who_am_i().expect("who am i");
    assert!(who.contains("Polhemus Liberty") && who.contains("EMU-0001"), "{who}");
    let map = drv.station_map().expect("station map");
    assert_eq!(map.active_stations(), vec![1, 2, 3, 4, 5, 6]);
    assert_eq!(map.detected_stations(), vec![1, 2, 3, 4, 5, 6]);

    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    drv.start_continuous().expect("start");
    let started = Instant::now();
    let (recs, errs) = stream_for(&mut drv, 1.5);
    let elapsed = started.elapsed().as_secs_f64();
    assert!(errs.is_empty(), "no decode errors: {errs:?}");
    assert_eq!(drv.decoder().errors(), 0);

    let mut by_station: BTreeMap<u8, Vec<&StationRecord>> = BTreeMap::new();
    for r in &recs {
        by_station.entry(r.station).or_default().push(r);
    }
    assert_eq!(by_station.keys().copied().collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6]);
    for (station, rs) in &by_station {
        // The first sample may lag the start by scheduling; allow 10 % plus one period.
        let want = 240.0 * (elapsed - 0.05) * 0.9;
        assert!(rs.len() as f64 >= want, "station {station}: {} records in {elapsed:.2}s", rs.len());
        for w in rs.windows(2) {
            let (a, b) = (w[0].frame_count.expect("fc"), w[1].frame_count.expect("fc"));
            assert_eq!(b, a.wrapping_add(1), "station {station}: frame counts step by one");
            let (ta, tb) = (w[0].timestamp_ms.expect("ts"), w[1].timestamp_ms.expect("ts"));
            assert!((3..=6).contains(&(tb - ta)), "timestamps step ~4.17 ms: {ta} -> {tb}");
        }
        for r in rs {
            assert_eq!(r.command, b'C');
            let p = r.position.expect("position");
            assert!(p.iter().all(|v| v.abs() < 100.0), "station {station} at {p:?} cm");
            let q = r.quaternion.expect("quaternion");
            let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-3);
            assert!(r.euler_deg.is_none() && r.dcm.is_none());
        }
    }
    let object = by_station[&6][0].position.expect("object position");
    assert!(
        (object[0] - 35.0).abs() < 4.0 && object[1].abs() < 4.0 && (object[2] - 5.0).abs() < 1.0,
        "object at {object:?} cm"
    );

    drv.stop().expect("stop");
    let (after, _) = stream_for(&mut drv, 0.2);
    assert!(after.is_empty(), "stream stopped, got {} records", after.len());

    let single = drv.single_record().expect("single record");
    assert_eq!(single.iter().map(|r| r.station).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6]);
    assert!(single.iter().all(|r| r.command == CMD_SINGLE));
    let last_fc = by_station[&1].last().and_then(|r| r.frame_count).expect("fc");
    assert!(single[0].frame_count.expect("fc") > last_fc);

    let stats = emu.stats();
    assert!(stats.commands >= 6 && stats.ticks > 0, "{stats:?}");
    drop(drv);
    emu.stop();
}

#[test]
fn power_on_defaults_are_ascii_inches() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    let mut drv = open(&emu);
    drv.decoder_mut().set_items(DEFAULT_ITEMS.to_vec());
    let single = drv.single_record().expect("single record in ASCII");
    assert_eq!(single.len(), 6);
    assert!(single.iter().all(|r| r.format == OutputFormat::Ascii));
    let object = single[5].position.expect("position");
    // 0.35 m is 13.78 in.
    assert!((object[0] - 13.78).abs() < 1.6, "object x {} in", object[0]);
    assert!(single[0].euler_deg.is_some());
    drop(drv);
    emu.stop();
}

#[test]
fn custom_output_list_and_drifting_clock() {
    let cfg = EmulatorConfig { rate_hz: 100.0, clock_drift_ppm: 50_000.0, ..EmulatorConfig::default() };
    let emu = LibertyEmulator::spawn(cfg).expect("spawn");
    let mut drv = open(&emu);
    let items = vec![Item::Timestamp, Item::FrameCount, Item::CrLf];
    drv.configure(Units::Inches, &items).expect("configure");
    drv.start_continuous().expect("start");
    let (recs, errs) = stream_for(&mut drv, 1.0);
    drv.stop().expect("stop");
    assert!(errs.is_empty(), "{errs:?}");
    let ones: Vec<&StationRecord> = recs.iter().filter(|r| r.station == 1).collect();
    assert!(ones.len() >= 80, "{} samples", ones.len());
    let (first, last) = (ones[0], ones[ones.len() - 1]);
    let dt = last.timestamp_ms.expect("ts") - first.timestamp_ms.expect("ts");
    let dn = last.frame_count.expect("fc") - first.frame_count.expect("fc");
    let per_frame = f64::from(dt) / f64::from(dn);
    assert!((per_frame - 10.0).abs() < 0.5, "device period {per_frame} ms");
    drop(drv);
    emu.stop();
}

#[test]
fn host_that_never_reads_does_not_block_stop() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    let mut drv = open(&emu);
    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    drv.start_continuous().expect("start");
    std::thread::sleep(Duration::from_millis(1500));
    let stats = emu.stats();
    assert!(stats.ticks > 0);
    // Output is held back once the pty buffer is full instead of blocking the thread.
    assert!(stats.bytes_written < 64 * 1024, "{stats:?}");
    let t = Instant::now();
    emu.stop();
    assert!(t.elapsed() < Duration::from_secs(3), "stop took {:?}", t.elapsed());
    drop(drv);
}
