//! Fault injection on the force-board emulator, seen through the driver.

mod common;

use firmware_host::emu::Endpoint;
use firmware_host::forceboard::codec::DecodeError;
use firmware_host::forceboard::driver::ForceDriver;
use firmware_host::forceboard::emulator::{ForceEmulator, ForceEmulatorConfig};
use firmware_host::forceboard::BAUD;
use std::time::Duration;

type Driver = ForceDriver<serialport::TTYPort>;

fn open_link(emu: &ForceEmulator) -> Driver {
    ForceDriver::open(&emu.link_path().to_string_lossy(), BAUD).expect("open force-board link")
}

use common::{assert_hung_up, collect, data_count as readings, decode_errors, stall_gap};

#[test]
fn unplug_then_replug_via_link() {
    let emu = ForceEmulator::spawn(ForceEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(4).expect("configure");
    assert!(readings(&collect(&mut drv, 0.3)) > 15);
    faults.unplug().expect("unplug");
    assert_hung_up(&mut drv);
    assert!(std::fs::symlink_metadata(emu.link_path()).is_err());
    drop(drv);

    let Endpoint::Pty(path) = faults.replug().expect("replug") else { panic!("not a pty") };
    assert_eq!(std::fs::read_link(emu.link_path()).expect("link"), path);
    let mut drv = open_link(&emu);
    assert_eq!(readings(&collect(&mut drv, 0.2)), 0, "power cycle: not streaming");
    drv.configure(3).expect("configure after replug");
    let evs = collect(&mut drv, 0.3);
    assert!(readings(&evs) > 15);
    drv.stop().expect("stop");
    drop(drv);
    emu.stop();
}

#[test]
fn garbage_and_corrupt_lines_are_counted_and_nothing_else_is_lost() {
    let emu = ForceEmulator::spawn(ForceEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(6).expect("configure");
    let mut evs = collect(&mut drv, 0.2);
    faults.inject_garbage(b"\x01\x02garbage!\n".to_vec());
    evs.extend(collect(&mut drv, 0.2));
    faults.corrupt_next(3);
    evs.extend(collect(&mut drv, 0.2));
    // Garbage without a newline merges with the next line, which is lost with it.
    faults.inject_garbage(b"junk".to_vec());
    evs.extend(collect(&mut drv, 0.2));
    drv.send(firmware_host::forceboard::codec::HostCommand::Stop).expect("stop");
    evs.extend(collect(&mut drv, 0.3));
    // Totals since power-on: configure() consumed the first line.
    let sent = emu.stats().lines - 1;
    let errors = decode_errors(&evs);
    assert_eq!(errors.len(), 5, "{errors:?}");
    let bad_numbers = errors.iter().filter(|e| matches!(e, DecodeError::BadNumber { .. })).count();
    assert_eq!(bad_numbers, 5, "{errors:?}");
    assert_eq!(readings(&evs) as u64, sent - 4, "only the corrupted lines and the merged one are lost");
    assert_eq!(faults.stats().packets_corrupted, 3);
    drop(drv);
    emu.stop();
}

#[test]
fn stall_is_a_gap_then_data_resumes() {
    let emu = ForceEmulator::spawn(ForceEmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(2).expect("configure");
    let mut evs = collect(&mut drv, 0.3);
    faults.stall(Duration::from_millis(250));
    evs.extend(collect(&mut drv, 0.6));
    let (longest, since_last) = stall_gap(&evs);
    assert!(longest >= Duration::from_millis(50), "longest gap {longest:?} (5 periods = 50 ms)");
    assert!(longest < Duration::from_millis(500), "longest gap {longest:?}");
    assert!(since_last < Duration::from_millis(100), "data resumed");
    drv.stop().expect("stop");
    drop(drv);
    emu.stop();
}
