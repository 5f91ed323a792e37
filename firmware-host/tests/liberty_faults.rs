//! Fault injection on the Liberty emulator: stable link, unplug / replug, garbage,
//! corrupted frames and stalls, seen through `LibertyDriver`.

mod common;

use firmware_host::emu::Endpoint;
use firmware_host::liberty::codec::{payload_len, DecodeError, Event, Units, DRIVER_ITEMS, HEADER_LEN};
use firmware_host::liberty::driver::LibertyDriver;
use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator};
use std::time::Duration;

type Driver = LibertyDriver<serialport::TTYPort>;

fn open_link(emu: &LibertyEmulator) -> Driver {
    LibertyDriver::open(&emu.link_path().to_string_lossy(), 115_200).expect("open liberty link")
}

use common::{assert_hung_up, collect, data_count as records, decode_errors, stall_gap};

#[test]
fn link_points_at_the_pty() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    assert!(emu.link_path().ends_with("liberty"));
    assert_eq!(std::fs::read_link(emu.link_path()).expect("link"), emu.port_path());
    assert_eq!(emu.current_port_path(), emu.port_path());
    let dir = emu.link_path().parent().expect("dir").to_path_buf();
    emu.stop();
    assert!(!dir.exists(), "link directory removed on stop");
}

#[test]
fn unplug_then_replug_via_link() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    drv.start_continuous().expect("start");
    assert!(records(&collect(&mut drv, 0.3)) > 100);

    faults.unplug().expect("unplug");
    assert!(!emu.port_path().exists());
    assert_hung_up(&mut drv);
    assert!(drv.who_am_i().is_err());
    drop(drv);

    let Endpoint::Pty(path) = faults.replug().expect("replug") else { panic!("not a pty") };
    assert_eq!(std::fs::read_link(emu.link_path()).expect("link"), path);
    let mut drv = open_link(&emu);
    assert_eq!(records(&collect(&mut drv, 0.2)), 0, "power cycle: not streaming");
    // Power-on defaults again (ASCII): the host has to configure binary output again.
    drv.decoder_mut().set_items(firmware_host::liberty::codec::DEFAULT_ITEMS.to_vec());
    let single = drv.single_record().expect("single record after replug");
    assert!(single.iter().all(|r| r.format == firmware_host::liberty::codec::OutputFormat::Ascii));
    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    drv.start_continuous().expect("start");
    let evs = collect(&mut drv, 0.3);
    assert!(records(&evs) > 100);
    let fc: Vec<u32> = evs
        .iter()
        .filter_map(|(_, e)| match e {
            Event::Record(r) if r.station == 1 => r.frame_count,
            _ => None,
        })
        .collect();
    assert!(fc[0] < 10, "frame count restarted: {}", fc[0]);
    drv.stop().expect("stop");
    drop(drv);
    emu.stop();
}

#[test]
fn garbage_and_corrupt_frames_are_counted_and_nothing_else_is_lost() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    let before = emu.stats().records;
    drv.start_continuous().expect("start");
    let mut evs = collect(&mut drv, 0.2);
    faults.inject_garbage(b"\x01\x02\x03garbage!".to_vec());
    faults.corrupt_next(3);
    evs.extend(collect(&mut drv, 0.3));
    drv.send(&firmware_host::liberty::codec::HostCommand::Single).expect("stop");
    evs.extend(collect(&mut drv, 0.3));
    let sent = emu.stats().records - before;
    let errors = decode_errors(&evs);
    // A corrupted frame right after garbage is skipped within the same garbage run (its
    // header is implausible), so count bytes rather than errors.
    let skipped: usize = errors
        .iter()
        .map(|e| match e {
            DecodeError::Garbage { skipped }
            | DecodeError::BadLength { skipped, .. }
            | DecodeError::BadPayload { skipped, .. }
            | DecodeError::Truncated { skipped, .. }
            | DecodeError::BadAsciiLine { skipped, .. } => *skipped,
            other => panic!("unexpected {other:?}"),
        })
        .sum();
    let frame = HEADER_LEN + payload_len(&DRIVER_ITEMS);
    assert!(!errors.is_empty());
    assert_eq!(skipped, 11 + 3 * frame, "{errors:?}");
    assert_eq!(records(&evs) as u64, sent - 3, "every intact record arrives");
    drop(drv);
    emu.stop();
}

#[test]
fn stall_is_a_gap_then_data_resumes() {
    let emu = LibertyEmulator::spawn(EmulatorConfig::default()).expect("spawn");
    let faults = emu.faults();
    let mut drv = open_link(&emu);
    drv.configure(Units::Centimetres, &DRIVER_ITEMS).expect("configure");
    drv.start_continuous().expect("start");
    let mut evs = collect(&mut drv, 0.3);
    faults.stall(Duration::from_millis(200));
    evs.extend(collect(&mut drv, 0.5));
    let (longest, since_last) = stall_gap(&evs);
    assert!(longest >= Duration::from_secs_f64(5.0 / 240.0), "longest gap {longest:?}");
    assert!(longest >= Duration::from_millis(150), "longest gap {longest:?}");
    assert!(since_last < Duration::from_millis(100), "data resumed");
    drv.stop().expect("stop");
    drop(drv);
    emu.stop();
}

#[test]
fn handles_and_emulators_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<firmware_host::emu::FaultHandle>();
    check::<LibertyEmulator>();
    check::<firmware_host::glove5dt::emulator::GloveEmulator>();
    check::<firmware_host::forceboard::emulator::ForceEmulator>();
    check::<firmware_host::tobii::emulator::TobiiEmulator>();
}
