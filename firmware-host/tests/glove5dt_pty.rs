//! End-to-end: the 5DT glove emulator on a pseudo-terminal, driven through `GloveDriver::open`.
//!
//! Timing assertions are lenient (the test machines are small and busy).

mod common;

use firmware_host::emu::SerialSetup;
use firmware_host::glove5dt::calibration::GloveRange;
use firmware_host::glove5dt::codec::{Event, GloveSample};
use firmware_host::glove5dt::driver::GloveDriver;
use firmware_host::glove5dt::emulator::{GloveEmulator, GloveEmulatorConfig};
use firmware_host::glove5dt::BAUD;
use firmware_host::motion::{CycleTiming, MotionConfig};
use std::time::Instant;

type Driver = GloveDriver<serialport::TTYPort>;

fn open(emu: &GloveEmulator) -> Driver {
    GloveDriver::open(&emu.link_path().to_string_lossy(), BAUD).expect("open glove link")
}

/// Reads and decodes for `secs`; returns samples and other events.
fn stream_for(drv: &mut Driver, secs: f64) -> (Vec<GloveSample>, Vec<Event>) {
    common::stream_for(drv, secs, |ev| match ev {
        Event::Sample(s) => Ok(s),
        other => Err(other),
    })
}

fn fast_motion() -> MotionConfig {
    MotionConfig {
        timing: CycleTiming { rest_s: 0.3, reach_s: 0.8, grasp_s: 0.2, hold_s: 0.6, return_s: 0.6 },
        ..MotionConfig::default()
    }
}

#[test]
fn glove_end_to_end() {
    let cfg = GloveEmulatorConfig {
        setup: SerialSetup { motion: fast_motion(), ..SerialSetup::default() },
        ..GloveEmulatorConfig::default()
    };
    let emu = GloveEmulator::spawn(cfg.clone()).expect("spawn");
    assert!(emu.port_path().starts_with("/dev/"), "{:?}", emu.port_path());
    assert_eq!(std::fs::read_link(emu.link_path()).expect("link"), emu.port_path());
    let mut drv = open(&emu);

    drv.ping().expect("ping");
    let info = drv.configure().expect("configure");
    assert_eq!(info, cfg.info());
    assert!(info.right_hand && info.pitch_roll);

    drv.start().expect("start");
    let started = Instant::now();
    let (samples, other) = stream_for(&mut drv, 3.0);
    let elapsed = started.elapsed().as_secs_f64();
    assert!(other.is_empty(), "no decode errors: {other:?}");
    let rate = samples.len() as f64 / elapsed;
    assert!((rate - 75.0).abs() < 7.5, "{} samples in {elapsed:.2}s = {rate:.1} Hz", samples.len());

    // An open-hand / fist capture: the learnt range matches the glove's raw ranges.
    let truth = emu.raw_range();
    let learnt = GloveRange::learn(samples.iter().map(|s| s.fingers)).expect("learn");
    for f in 0..5 {
        let span = f64::from(truth.max[f] - truth.min[f]);
        assert!(
            (i32::from(learnt.min[f]) - i32::from(truth.min[f])).abs() <= 6,
            "finger {f}: {learnt:?} vs {truth:?}"
        );
        let max = f64::from(learnt.max[f]);
        assert!(
            max >= f64::from(truth.min[f]) + 0.7 * span && max <= f64::from(truth.max[f]) + 4.0,
            "finger {f}: {learnt:?} vs {truth:?}"
        );
    }
    assert!(samples.iter().any(|s| s.pitch != 128 || s.roll != 128));

    drv.stop().expect("stop");
    assert!(!drv.is_streaming());
    let (after, _) = stream_for(&mut drv, 0.2);
    assert!(after.is_empty(), "stream stopped, got {} samples", after.len());

    for _ in 0..5 {
        let s = drv.single_sample().expect("single sample");
        assert!(s.fingers.iter().zip(truth.min).all(|(v, lo)| *v + 8 >= lo), "{s:?}");
    }
    let stats = emu.stats();
    assert!(stats.samples as usize >= samples.len() + 5 && stats.commands >= 8, "{stats:?}");
    drop(drv);
    emu.stop();
}

#[test]
fn any_byte_stops_the_stream_and_d_restarts() {
    let emu = GloveEmulator::spawn(GloveEmulatorConfig { rate_hz: 150.0, ..GloveEmulatorConfig::default() })
        .expect("spawn");
    let mut drv = open(&emu);
    drv.start().expect("start");
    let (a, _) = stream_for(&mut drv, 0.5);
    assert!(a.len() > 50, "{}", a.len());
    drv.send(firmware_host::glove5dt::codec::HostCommand::Other(b'x')).expect("send");
    let _ = stream_for(&mut drv, 0.1);
    let (b, _) = stream_for(&mut drv, 0.3);
    assert!(b.is_empty(), "stopped by an unknown byte, got {}", b.len());
    drv.start().expect("restart");
    let (c, errs) = stream_for(&mut drv, 0.5);
    assert!(c.len() > 50 && errs.is_empty(), "{} {errs:?}", c.len());
    // Single sample while streaming stops first.
    drv.single_sample().expect("single");
    let (d, _) = stream_for(&mut drv, 0.2);
    assert!(d.is_empty());
    drop(drv);
    emu.stop();
}

#[test]
fn no_tilt_sensor_left_hand() {
    let cfg = GloveEmulatorConfig { pitch_roll: false, right_hand: false, ..GloveEmulatorConfig::default() };
    let emu = GloveEmulator::spawn(cfg).expect("spawn");
    let mut drv = open(&emu);
    let info = drv.configure().expect("configure");
    assert!(!info.right_hand && !info.pitch_roll);
    let s = drv.single_sample().expect("sample");
    assert_eq!((s.pitch, s.roll), (0, 0));
    drop(drv);
    emu.stop();
}
