//! V4L2 driver tests (feature `v4l`).
//!
//! The error-path tests run anywhere. The capture tests need a real camera and run only
//! with `--features v4l,hardware-tests`; the device is `$GRASPDB_TEST_CAMERA`
//! (default `/dev/video0`):
//!
//! ```text
//! GRASPDB_TEST_CAMERA=/dev/video2 cargo test -p firmware-host --features v4l,hardware-tests --test camera_v4l
//! ```
#![cfg(feature = "v4l")]

use firmware_host::camera::v4l::{describe, FormatPreference, V4lCamera, V4lConfig, V4lDevice};
use firmware_host::camera::{list_devices, CameraDeviceError, Frame, PixelFormat};
use std::time::{Duration, Instant};

fn camera_path() -> String {
    std::env::var("GRASPDB_TEST_CAMERA").unwrap_or_else(|_| "/dev/video0".to_string())
}

#[test]
fn missing_device_is_reported_by_path() {
    let err = V4lDevice::open("/dev/video-does-not-exist", &V4lConfig::default()).unwrap_err();
    assert!(matches!(err, CameraDeviceError::DeviceNotFound { .. }), "{err:?}");
    assert!(err.to_string().contains("/dev/video-does-not-exist"), "{err}");
    let err = V4lCamera::spawn("/dev/video-does-not-exist", V4lConfig::default()).unwrap_err();
    assert!(matches!(err, CameraDeviceError::DeviceNotFound { .. }), "{err:?}");
}

#[test]
fn non_v4l_node_is_not_a_capture_device() {
    let err = describe("/dev/null").unwrap_err();
    assert!(matches!(err, CameraDeviceError::NotACaptureDevice { .. }), "{err:?}");
    let err = V4lCamera::spawn("/dev/null", V4lConfig::default()).unwrap_err();
    assert!(err.to_string().contains("/dev/null"), "{err}");
}

#[test]
fn listing_works_without_devices() {
    // Whatever the machine has; must not fail on a machine without cameras.
    for d in list_devices().unwrap() {
        assert!(d.path.to_string_lossy().contains("video"));
    }
}

fn decode(frame: &Frame) -> image::RgbImage {
    assert_eq!(frame.format, PixelFormat::Mjpeg);
    image::load_from_memory_with_format(&frame.data, image::ImageFormat::Jpeg)
        .expect("JPEG decodes")
        .to_rgb8()
}

fn check_stream(frames: &[Frame], width: u32, height: u32) {
    for f in frames {
        assert_eq!((f.width, f.height), (width, height));
        assert_eq!(decode(f).dimensions(), (width, height));
    }
    for w in frames.windows(2) {
        assert!(w[1].sequence > w[0].sequence, "sequence {} then {}", w[0].sequence, w[1].sequence);
        assert!(w[1].device_time_ns > w[0].device_time_ns, "timestamps increase");
    }
}

#[test]
#[cfg_attr(not(feature = "hardware-tests"), ignore)]
fn hardware_describe_and_capture_mjpeg_or_yuyv() {
    let path = camera_path();
    let d = describe(&path).unwrap();
    eprintln!("{path}: {} ({}, {})", d.card, d.driver, d.bus);
    for f in &d.formats {
        eprintln!("  {} {:?}: {} sizes", f.fourcc, f.description, f.sizes.len());
    }
    assert!(d.can_capture);
    assert!(d.formats.iter().any(|f| f.fourcc == "MJPG" || f.fourcc == "YUYV"));

    let mut dev = V4lDevice::open(&path, &V4lConfig::default()).unwrap();
    let n = dev.negotiated().clone();
    eprintln!("negotiated {n:?}");
    let frames: Vec<Frame> = (0..30).map(|_| dev.capture().unwrap()).collect();
    check_stream(&frames, n.width, n.height);
    assert_eq!(dev.last_timestamp_monotonic(), Some(true));
    // Device time tracks CLOCK_MONOTONIC: frames are 1/fps apart on average.
    let span = (frames[29].device_time_ns - frames[0].device_time_ns) as f64 / 1e9;
    let seq = f64::from(frames[29].sequence - frames[0].sequence);
    if let Some(fps) = n.fps {
        assert!((seq / span - fps).abs() < 0.15 * fps, "{:.1} fps from timestamps vs {fps}", seq / span);
    }
}

#[test]
#[cfg_attr(not(feature = "hardware-tests"), ignore)]
fn hardware_yuyv_is_encoded_to_jpeg() {
    let path = camera_path();
    let cfg = V4lConfig { format: FormatPreference::Yuyv, width: 320, height: 240, ..V4lConfig::default() };
    let mut dev = match V4lDevice::open(&path, &cfg) {
        Err(CameraDeviceError::NoSupportedFormat { offered, .. }) => {
            eprintln!("camera offers no YUYV ({offered:?}); skipping");
            return;
        }
        other => other.unwrap(),
    };
    assert_eq!(dev.negotiated().source_format, PixelFormat::Yuyv);
    let n = dev.negotiated().clone();
    let frames: Vec<Frame> = (0..5).map(|_| dev.capture().unwrap()).collect();
    check_stream(&frames, n.width, n.height);
}

#[test]
#[cfg_attr(not(feature = "hardware-tests"), ignore)]
fn hardware_threaded_capture_rate_busy_and_stop() {
    let path = camera_path();
    let cam = V4lCamera::spawn(&path, V4lConfig::default()).unwrap();
    let n = cam.negotiated().clone();
    // A second open while streaming is refused with a clear error.
    match V4lDevice::open(&path, &V4lConfig::default()) {
        Err(CameraDeviceError::DeviceBusy { .. }) => {}
        other => panic!("expected DeviceBusy, got {other:?}"),
    }
    let _ = cam.recv_timeout(Duration::from_secs(3)).expect("first frame");
    let began = Instant::now();
    let mut frames = Vec::new();
    while began.elapsed() < Duration::from_secs(3) {
        frames.extend(cam.recv_timeout(Duration::from_millis(500)));
    }
    let rate = frames.len() as f64 / began.elapsed().as_secs_f64();
    eprintln!("{rate:.1} fps, stats {:?}, last error {:?}", cam.stats(), cam.last_error());
    check_stream(&frames, n.width, n.height);
    if let Some(fps) = n.fps {
        assert!((rate - fps).abs() < 0.15 * fps, "{rate:.1} fps vs {fps}");
    }
    let t0 = Instant::now();
    cam.stop();
    assert!(t0.elapsed() < Duration::from_secs(1));
}
