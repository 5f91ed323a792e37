//! End-to-end: the force-board emulator on a pseudo-terminal, driven through `ForceDriver::open`.
//!
//! Timing assertions are lenient (the test machines are small and busy).

mod common;

use firmware_host::emu::SerialSetup;
use firmware_host::forceboard::calibration::to_newtons;
use firmware_host::forceboard::codec::{Event, HostCommand, Reading};
use firmware_host::forceboard::driver::{ForceDriver, ForceDriverError};
use firmware_host::forceboard::emulator::{ForceEmulator, ForceEmulatorConfig};
use firmware_host::forceboard::BAUD;
use firmware_host::motion::{CycleTiming, MotionConfig};
use std::time::{Duration, Instant};

type Driver = ForceDriver<serialport::TTYPort>;

fn open(emu: &ForceEmulator) -> Driver {
    ForceDriver::open(&emu.link_path().to_string_lossy(), BAUD).expect("open force-board link")
}

fn stream_for(drv: &mut Driver, secs: f64) -> (Vec<Reading>, Vec<Event>) {
    common::stream_for(drv, secs, |ev| match ev {
        Event::Reading(r) => Ok(r),
        other => Err(other),
    })
}

#[test]
fn force_board_end_to_end() {
    let motion = MotionConfig {
        timing: CycleTiming { rest_s: 0.3, reach_s: 0.8, grasp_s: 0.2, hold_s: 0.8, return_s: 0.6 },
        ..MotionConfig::default()
    };
    let emu = ForceEmulator::spawn(ForceEmulatorConfig {
        setup: SerialSetup { motion, ..SerialSetup::default() },
        ..ForceEmulatorConfig::default()
    })
    .expect("spawn");
    assert!(emu.port_path().starts_with("/dev/"));
    let mut drv = open(&emu);
    let first = drv.configure(5).expect("configure 5 channels");
    assert_eq!(first.counts.len(), 5);
    assert_eq!(drv.channels(), Some(5));

    let started = Instant::now();
    let (readings, other) = stream_for(&mut drv, 3.0);
    let elapsed = started.elapsed().as_secs_f64();
    assert!(other.is_empty(), "no decode errors: {other:?}");
    let rate = readings.len() as f64 / elapsed;
    assert!((rate - 100.0).abs() < 10.0, "{} lines in {elapsed:.2}s = {rate:.1} Hz", readings.len());
    assert!(readings.iter().all(|r| r.counts.len() == 5));

    // Forces: near zero at rest, up to the configured peak while holding.
    let cal = emu.calibration();
    let forces: Vec<Vec<f64>> =
        readings.iter().map(|r| to_newtons(&r.counts, &cal[..5]).expect("forces")).collect();
    let min0 = forces.iter().map(|f| f[0]).fold(f64::INFINITY, f64::min);
    let max0 = forces.iter().map(|f| f[0]).fold(f64::NEG_INFINITY, f64::max);
    assert!(min0.abs() < 0.2, "thumb force at rest {min0} N");
    assert!((5.0..7.0).contains(&max0), "thumb force while holding {max0} N");
    let resting = forces.iter().filter(|f| f[0].abs() < 0.3).count();
    assert!(resting > forces.len() / 4, "{resting} of {} samples unloaded", forces.len());

    // Re-sending N changes the channel count.
    let r = drv.start(8).expect("8 channels");
    assert_eq!(r.counts.len(), 8);
    let (readings, other) = stream_for(&mut drv, 0.5);
    assert!(
        other.is_empty() && readings.len() > 30 && readings.iter().all(|r| r.counts.len() == 8),
        "{other:?}"
    );

    drv.stop().expect("stop");
    let (after, _) = stream_for(&mut drv, 0.2);
    assert!(after.is_empty(), "stopped, got {}", after.len());
    let one = drv.single_reading(2).expect("single reading");
    assert_eq!(one.counts.len(), 2);
    let (after, _) = stream_for(&mut drv, 0.2);
    assert!(after.is_empty());

    assert!(matches!(drv.start(9), Err(ForceDriverError::BadChannelCount(9))));
    drv.send(HostCommand::Channels(12)).expect("send");
    std::thread::sleep(Duration::from_millis(50));
    let stats = emu.stats();
    assert_eq!(stats.bad_commands, 1, "{stats:?}");
    drop(drv);
    emu.stop();
}
