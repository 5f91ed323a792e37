//! End-to-end: the Glasses 2 emulator on a loopback UDP socket, read through `TobiiDriver`.

use firmware_host::motion::MotionConfig;
use firmware_host::tobii::codec::{GazeSample, Packet};
use firmware_host::tobii::driver::TobiiDriver;
use firmware_host::tobii::emulator::{project, TobiiEmulator, TobiiEmulatorConfig};
use std::time::{Duration, Instant};

/// Receives for `secs`: (arrival, gaze samples) plus counts of other packets and errors.
fn stream_for(drv: &mut TobiiDriver, secs: f64) -> (Vec<(Instant, GazeSample)>, usize, usize) {
    let (mut gaze, mut other, mut errors) = (Vec::new(), 0, 0);
    let until = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < until {
        let Some(d) = drv.recv(Duration::from_millis(50)).expect("recv") else { continue };
        for p in d.packets {
            match p {
                Ok(Packet::Gaze(g)) => gaze.push((d.received, g)),
                Ok(_) => other += 1,
                Err(_) => errors += 1,
            }
        }
    }
    (gaze, other, errors)
}

#[test]
fn glasses_end_to_end() {
    let emu = TobiiEmulator::spawn(TobiiEmulatorConfig::default()).expect("spawn");
    let addr = emu.local_addr();
    assert!(addr.ip().is_loopback() && addr.port() != 0);
    let mut drv = TobiiDriver::open(addr).expect("open");
    assert!(drv.local_addr().expect("local").ip().is_loopback());
    let _ = stream_for(&mut drv, 0.2);
    let started = Instant::now();
    let (gaze, other, errors) = stream_for(&mut drv, 2.0);
    let elapsed = started.elapsed().as_secs_f64();
    assert_eq!(errors, 0);
    let rate = gaze.len() as f64 / elapsed;
    assert!((rate - 50.0).abs() < 5.0, "{} gaze samples in {elapsed:.2}s = {rate:.1} Hz", gaze.len());
    // Four more packets (pupil and direction per eye) come with every gaze sample; the
    // window's start and end can each cut one such group, so allow one group either way.
    let expected = 4 * gaze.len();
    assert!(other.abs_diff(expected) <= 4, "{other} other packets for {} gaze samples", gaze.len());
    for w in gaze.windows(2) {
        let (a, b) = (&w[0].1, &w[1].1);
        assert_eq!(b.gidx, a.gidx.map(|g| g + 1));
        let dt = b.ts_us - a.ts_us;
        assert!((19_000..=21_000).contains(&dt), "ts step {dt} µs");
    }
    let valid: Vec<[f64; 2]> = gaze.iter().filter_map(|(_, g)| g.valid_gp()).collect();
    assert!(valid.len() * 10 >= gaze.len() * 8, "{} of {} valid", valid.len(), gaze.len());
    assert!(valid.iter().all(|p| p.iter().all(|v| (0.0..=1.0).contains(v))));
    for (_, g) in &gaze {
        assert_eq!(g.gp.is_none(), g.status != 0, "invalid samples carry no point: {g:?}");
    }
    // Mostly looking at the object.
    let target = project(MotionConfig::default().object_m);
    let near = valid.iter().filter(|p| (p[0] - target[0]).hypot(p[1] - target[1]) < 0.06).count();
    assert!(near * 2 > valid.len(), "{near} of {} near the object at {target:?}", valid.len());
    assert!(drv.stats().keep_alives >= 2, "{:?}", drv.stats());

    drv.stop().expect("stop");
    let _ = stream_for(&mut drv, 0.1);
    let (after, _, _) = stream_for(&mut drv, 0.3);
    assert!(after.is_empty(), "stopped, got {}", after.len());
    drv.start().expect("start again");
    let (again, _, _) = stream_for(&mut drv, 0.3);
    assert!(again.len() > 10);
    emu.stop();
}

#[test]
fn data_stops_without_keep_alives_and_continues_with_them() {
    let cfg = TobiiEmulatorConfig {
        keep_alive_timeout: Duration::from_millis(600),
        ..TobiiEmulatorConfig::default()
    };
    let emu = TobiiEmulator::spawn(cfg).expect("spawn");
    let mut drv = TobiiDriver::open(emu.local_addr()).expect("open");
    drv.set_keep_alive_interval(Duration::from_millis(250));
    let (gaze, _, _) = stream_for(&mut drv, 1.5);
    let longest = gaze.windows(2).map(|w| w[1].0 - w[0].0).max().unwrap_or_default();
    assert!(
        gaze.len() > 60 && longest < Duration::from_millis(200),
        "{} samples, gap {longest:?}",
        gaze.len()
    );

    // One keep-alive, then silence: data stops after the timeout.
    drv.set_keep_alive_interval(Duration::from_secs(3600));
    drv.send_keep_alive().expect("keep-alive");
    let t0 = Instant::now();
    let (gaze, _, _) = stream_for(&mut drv, 1.5);
    let last = gaze.last().map(|(t, _)| *t - t0).expect("some data");
    assert!(
        last > Duration::from_millis(400) && last < Duration::from_millis(900),
        "last datagram after {last:?}"
    );
    emu.stop();
}
