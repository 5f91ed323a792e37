//! Fault injection on the glove emulator: unplug / replug through the stable link,
//! garbage, corrupted packets and stalls, seen through the driver.

mod common;

use firmware_host::emu::{Endpoint, FaultError};
use firmware_host::glove5dt::codec::{DecodeError, HostCommand};
use firmware_host::glove5dt::driver::GloveDriver;
use firmware_host::glove5dt::emulator::{GloveEmulator, GloveEmulatorConfig};
use firmware_host::glove5dt::BAUD;
use std::time::Duration;

type Driver = GloveDriver<serialport::TTYPort>;

fn open_link(emu: &GloveEmulator) -> Driver {
    GloveDriver::open(&emu.link_path().to_string_lossy(), BAUD).expect("open glove link")
}

use common::{assert_hung_up, collect, data_count as samples, decode_errors, stall_gap};

#[test]
fn unplug_then_replug_via_link() {
    let emu = GloveEmulator::spawn(GloveEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let first = emu.port_path().to_path_buf();
    let mut drv = open_link(&emu);
    drv.configure().expect("configure");
    drv.start().expect("start");
    assert!(samples(&collect(&mut drv, 0.3)) > 10);

    faults.unplug().expect("unplug");
    assert!(!faults.is_plugged());
    assert!(std::fs::symlink_metadata(emu.link_path()).is_err(), "link removed");
    assert!(!first.exists(), "pty node gone");
    // The host sees an error right away (serialport reports the hang-up as BrokenPipe).
    assert_hung_up(&mut drv);
    assert!(drv.send(HostCommand::Ping).is_err());
    assert!(
        GloveDriver::open(&emu.link_path().to_string_lossy(), BAUD).is_err(),
        "nothing to open while unplugged"
    );
    faults.unplug().expect("unplugging twice is a no-op");
    drop(drv);

    let endpoint = faults.replug().expect("replug");
    let Endpoint::Pty(path) = endpoint.clone() else { panic!("{endpoint:?}") };
    assert_eq!(std::fs::read_link(emu.link_path()).expect("link"), path);
    assert_eq!(emu.current_port_path(), path);
    let mut drv = open_link(&emu);
    // Power cycle: not streaming any more; the host re-configures.
    assert_eq!(samples(&collect(&mut drv, 0.2)), 0);
    drv.configure().expect("configure after replug");
    drv.start().expect("start");
    assert!(samples(&collect(&mut drv, 0.4)) > 15);
    drv.stop().expect("stop");
    let stats = faults.stats();
    assert_eq!((stats.unplugs, stats.replugs), (1, 1), "{stats:?}");
    drop(drv);
    emu.stop();
    assert_eq!(faults.unplug(), Err(FaultError::Stopped));
}

#[test]
fn garbage_and_corrupt_packets_are_counted_and_nothing_else_is_lost() {
    let emu = GloveEmulator::spawn(GloveEmulatorConfig { rate_hz: 100.0, ..GloveEmulatorConfig::default() })
        .expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure().expect("configure");
    let before = emu.stats().samples;
    drv.start().expect("start");
    let mut evs = collect(&mut drv, 0.3);
    faults.inject_garbage(b"\x01\x02garbage!".to_vec());
    faults.corrupt_next(3);
    evs.extend(collect(&mut drv, 0.3));
    faults.inject_garbage(vec![0x00, 0x7f, 0xff]);
    evs.extend(collect(&mut drv, 0.3));
    drv.send(HostCommand::Other(b'x')).expect("stop with a byte");
    evs.extend(collect(&mut drv, 0.3));
    let sent = emu.stats().samples - before;
    let stats = faults.stats();
    assert_eq!(stats.packets_corrupted, 3);
    assert_eq!(stats.garbage_bytes, 13);
    let errors = decode_errors(&evs);
    let bad = errors
        .iter()
        .filter(|e| matches!(e, DecodeError::BadChecksum { .. } | DecodeError::Truncated { .. }))
        .count();
    let garbage = errors.iter().filter(|e| matches!(e, DecodeError::Garbage { .. })).count();
    assert!(bad >= 3 && garbage >= 2, "{errors:?}");
    assert_eq!(samples(&evs) as u64, sent - 3, "every uncorrupted sample arrives");
    drop(drv);
    emu.stop();
}

#[test]
fn stall_is_a_gap_then_data_resumes() {
    let emu = GloveEmulator::spawn(GloveEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure().expect("configure");
    drv.start().expect("start");
    let mut evs = collect(&mut drv, 0.3);
    faults.stall(Duration::from_millis(300));
    assert!(faults.is_stalled());
    evs.extend(collect(&mut drv, 0.7));
    let (longest, since_last) = stall_gap(&evs);
    let period = Duration::from_secs_f64(1.0 / 75.0);
    assert!(longest >= period * 5, "longest gap {longest:?}");
    assert!(longest < Duration::from_millis(600), "longest gap {longest:?}");
    assert!(since_last < Duration::from_millis(100), "data resumed");
    assert!(faults.stats().packets_discarded >= 15, "{:?}", faults.stats());
    drv.stop().expect("stop");
    drop(drv);
    emu.stop();
}
