//! Emulated camera timing: frame rate, sequence numbers and device time, the drop
//! policy under a slow consumer, and shutdown. Kept apart from `camera_emulator` so the
//! real-time tests do not share the two cores with the heavy rendering tests.

mod common;

use firmware_host::camera::emulator::{EmulatedCamera, EmulatedCameraConfig, EmulatedStereo};
use firmware_host::camera::pinhole::StereoRig;
use std::time::{Duration, Instant};

/// Config for the threaded (real-time) tests.
fn live_config() -> EmulatedCameraConfig {
    common::live_camera_config()
}

#[test]
fn frame_rate_sequence_and_device_time() {
    let fps = 30.0;
    let cfg = EmulatedCameraConfig {
        fps,
        device_clock_offset_ns: 1_000_000_000,
        queue_capacity: 8,
        ..live_config()
    };
    let cam = EmulatedCamera::spawn(cfg).unwrap();
    // Let the thread settle, then count frames over 2.5 s of host time.
    while cam.recv_timeout(Duration::from_millis(500)).is_some_and(|f| f.sequence < 3) {}
    let began = Instant::now();
    let mut frames = Vec::new();
    while began.elapsed() < Duration::from_millis(2500) {
        if let Some(f) = cam.recv_timeout(Duration::from_millis(200)) {
            frames.push(f);
        }
    }
    let elapsed = began.elapsed().as_secs_f64();
    let rate = frames.len() as f64 / elapsed;
    let stats = cam.stats();
    cam.stop();
    eprintln!("{} frames in {elapsed:.2} s = {rate:.2} fps; {stats:?}", frames.len());
    assert!((rate - fps).abs() < 0.1 * fps, "rate {rate:.2} fps (stats {stats:?})");
    let period_ns = 1e9 / fps;
    for pair in frames.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        assert!(b.sequence > a.sequence, "sequence {} then {}", a.sequence, b.sequence);
        let steps = f64::from(b.sequence - a.sequence);
        let dt = (b.device_time_ns - a.device_time_ns) as f64;
        assert!((dt - steps * period_ns).abs() <= 1.0, "device time step {dt} ns over {steps} frames");
    }
    // Device time is offset + n / fps exactly.
    let f = &frames[0];
    let want = 1e9 + f64::from(f.sequence) * period_ns;
    assert!((f.device_time_ns as f64 - want).abs() <= 1.0);
}

#[test]
fn slow_consumer_gets_counted_drops_and_bounded_memory() {
    let cfg = EmulatedCameraConfig { queue_capacity: 3, ..live_config() };
    let cam = EmulatedCamera::spawn(cfg).unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    let stats = cam.stats();
    // Only the queue's worth was rendered and delivered; everything else was dropped
    // without being rendered.
    assert!(stats.frames_delivered <= 3, "{stats:?}");
    assert!(stats.frames_dropped >= 20, "{stats:?}");
    let mut queued = Vec::new();
    while let Some(f) = cam.try_recv() {
        queued.push(f);
    }
    assert!(queued.len() <= 3, "queue held {}", queued.len());
    // Once read again, frames flow and the sequence shows the gap.
    let next = cam.recv_timeout(Duration::from_secs(2)).expect("frames resume");
    let last = queued.last().expect("queued frames").sequence;
    assert!(next.sequence > last + 20, "gap from {last} to {}", next.sequence);
    let t0 = Instant::now();
    cam.stop();
    assert!(t0.elapsed() < Duration::from_millis(500), "stop took {:?}", t0.elapsed());
}

#[test]
fn stop_and_drop_never_deadlock() {
    for capacity in [1, 4] {
        let t0 = Instant::now();
        let cam = EmulatedCamera::spawn(EmulatedCameraConfig { queue_capacity: capacity, ..live_config() })
            .unwrap();
        assert!(cam.is_running());
        std::thread::sleep(Duration::from_millis(150));
        drop(cam); // with a full queue
        let stereo = EmulatedStereo::spawn(live_config(), StereoRig::default()).unwrap();
        stereo.stop(); // right away
        assert!(t0.elapsed() < Duration::from_secs(1), "took {:?}", t0.elapsed());
    }
    // A start instant in the future: the thread sleeps until it, and still stops at once.
    let later = Instant::now() + Duration::from_secs(30);
    let cam = EmulatedCamera::spawn(EmulatedCameraConfig { start: Some(later), ..live_config() }).unwrap();
    assert!(cam.recv_timeout(Duration::from_millis(100)).is_none());
    let t0 = Instant::now();
    cam.stop();
    assert!(t0.elapsed() < Duration::from_millis(200));
}

/// A frame is handed over after its exposure and read-out, never before; its truth is its
/// mid-exposure; a rig's two views share sequence and device time; side by side is one
/// frame twice as wide.
#[test]
fn frames_arrive_after_exposure_and_readout_with_their_truth() {
    use firmware_host::camera::emulator::{FrameTiming, RigLayout};
    use firmware_host::camera::TimestampRef;
    use firmware_host::emu::TruthLog;
    let truth = TruthLog::new();
    let timing = FrameTiming {
        jitter: Duration::from_micros(500),
        timestamp: TimestampRef::StartOfExposure,
        ..FrameTiming::default()
    };
    let start = Instant::now();
    let cfg = EmulatedCameraConfig {
        start: Some(start),
        timing,
        truth: Some(truth.clone()),
        device_clock_offset_ns: 1_000_000_000,
        ..live_config()
    };
    let cam = EmulatedCamera::spawn_rig(cfg.clone(), &StereoRig::default(), RigLayout::Separate).unwrap();
    let mut late = Vec::new();
    for _ in 0..20 {
        let e = cam.recv_exposure(Duration::from_secs(1)).expect("an exposure");
        let received = Instant::now();
        let [l, r] = &e.frames[..] else { panic!("two views") };
        assert_eq!((l.sequence, l.device_time_ns), (r.sequence, r.device_time_ns));
        let acquired = truth.take(u64::from(l.sequence)).expect("truth of a delivered frame");
        let mid_ns = l.device_time_ns as f64 + 5e6 - 1e9;
        let from_start = acquired.duration_since(start).as_nanos() as f64;
        assert!((mid_ns - from_start).abs() < 1e3, "device time is the start of exposure");
        late.push(received.duration_since(acquired));
    }
    cam.stop();
    let earliest = late.iter().min().unwrap();
    eprintln!("hand-over after mid-exposure: {earliest:?} .. {:?}", late.iter().max().unwrap());
    assert!(*earliest >= Duration::from_millis(35), "a frame came before its read-out ended: {earliest:?}");
    let sbs = EmulatedCamera::spawn_rig(cfg, &StereoRig::default(), RigLayout::SideBySide).unwrap();
    let e = sbs.recv_exposure(Duration::from_secs(1)).unwrap();
    sbs.stop();
    assert_eq!((e.frames.len(), e.truths.len()), (1, 2));
    assert_eq!(e.frames[0].width, 2 * StereoRig::default().left.width);
}
