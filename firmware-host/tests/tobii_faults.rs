//! Fault injection on the Glasses 2 emulator, seen through `TobiiDriver`.

use firmware_host::emu::Endpoint;
use firmware_host::tobii::codec::{GazeSample, Packet, ParseError};
use firmware_host::tobii::driver::{TobiiDriver, TobiiDriverError};
use firmware_host::tobii::emulator::{TobiiEmulator, TobiiEmulatorConfig};
use std::time::{Duration, Instant};

#[derive(Default)]
struct Seen {
    gaze: Vec<(Instant, GazeSample)>,
    errors: Vec<ParseError>,
    unreachable: usize,
}

fn stream_for(drv: &mut TobiiDriver, secs: f64, seen: &mut Seen) {
    let until = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < until {
        match drv.recv(Duration::from_millis(20)) {
            Ok(Some(d)) => {
                for p in d.packets {
                    match p {
                        Ok(Packet::Gaze(g)) => seen.gaze.push((d.received, g)),
                        Ok(_) => {}
                        Err(e) => seen.errors.push(e),
                    }
                }
            }
            Ok(None) => {}
            Err(TobiiDriverError::Unreachable { .. }) => seen.unreachable += 1,
            Err(e) => panic!("{e}"),
        }
    }
}

#[test]
fn unplug_is_silence_or_refusal_and_replug_resumes() {
    let emu = TobiiEmulator::spawn(TobiiEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = TobiiDriver::open(emu.local_addr()).expect("open");
    drv.set_keep_alive_interval(Duration::from_millis(200));
    let mut seen = Seen::default();
    stream_for(&mut drv, 0.3, &mut seen);
    assert!(seen.gaze.len() > 10);

    faults.unplug().expect("unplug");
    let unplugged = Instant::now();
    let mut during = Seen::default();
    stream_for(&mut drv, 0.6, &mut during);
    let late = during.gaze.iter().filter(|(t, _)| *t > unplugged + Duration::from_millis(50)).count();
    assert_eq!(late, 0, "no data once unplugged");
    assert!(during.unreachable > 0, "keep-alives to a closed port are refused");

    let Endpoint::Udp(addr) = faults.replug().expect("replug") else { panic!("not udp") };
    assert_eq!(addr, emu.local_addr(), "the same port could be bound again");
    assert_eq!(emu.current_addr(), addr);
    let replugged = Instant::now();
    let mut after = Seen::default();
    stream_for(&mut drv, 0.8, &mut after);
    let first = after.gaze.first().map(|(t, _)| *t - replugged).expect("data resumes after a keep-alive");
    assert!(first < Duration::from_millis(500), "first datagram after {first:?}");
    // The device clock restarted.
    assert!(after.gaze[0].1.ts_us < 1_000_000, "{:?}", after.gaze[0].1);
    emu.stop();
}

#[test]
fn garbage_and_corrupt_datagrams_are_errors_and_nothing_else_is_lost() {
    let emu = TobiiEmulator::spawn(TobiiEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = TobiiDriver::open(emu.local_addr()).expect("open");
    let mut seen = Seen::default();
    stream_for(&mut drv, 0.3, &mut seen);
    faults.inject_garbage(b"\x00not json at all".to_vec());
    faults.corrupt_next(3);
    stream_for(&mut drv, 0.5, &mut seen);
    drv.stop().expect("stop");
    stream_for(&mut drv, 0.2, &mut seen);
    // Totals since power-on: the driver is the only host, so it got everything sent.
    let sent = emu.stats().gaze_sent;
    assert_eq!(seen.errors.len(), 4, "{:?}", seen.errors);
    assert!(seen.errors.iter().all(|e| matches!(e, ParseError::Json { .. })), "{:?}", seen.errors);
    assert_eq!(seen.gaze.len() as u64, sent - 3, "every intact gaze sample arrives");
    assert_eq!(faults.stats().packets_corrupted, 3);
    emu.stop();
}

#[test]
fn stall_is_a_gap_then_data_resumes() {
    let emu = TobiiEmulator::spawn(TobiiEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = TobiiDriver::open(emu.local_addr()).expect("open");
    let mut seen = Seen::default();
    stream_for(&mut drv, 0.3, &mut seen);
    faults.stall(Duration::from_millis(300));
    stream_for(&mut drv, 0.7, &mut seen);
    let longest = seen.gaze.windows(2).map(|w| w[1].0 - w[0].0).max().unwrap_or_default();
    assert!(longest >= Duration::from_millis(100), "longest gap {longest:?} (5 periods = 100 ms)");
    assert!(longest < Duration::from_millis(600), "{longest:?}");
    assert!(seen.gaze.last().expect("data").0.elapsed() < Duration::from_millis(100), "resumed");
    assert!(faults.stats().packets_discarded > 0);
    emu.stop();
}
