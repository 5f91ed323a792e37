//! Cameras: frame types and JPEG encoding, a small pinhole model, an emulated (stereo)
//! camera driven by the [`crate::motion`] model, and a V4L2 driver (cargo feature `v4l`).
//!
//! Every camera source looks the same to the recorder: a named thread produces
//! [`Frame`]s into a *bounded* queue (`std::sync::mpsc::sync_channel`) and the consumer
//! calls `recv_timeout`. When the consumer falls behind, the producer does not block
//! and memory does not grow: the newest frame is dropped and counted in
//! [`CameraStats::frames_dropped`], and its sequence number is skipped, exactly as a
//! V4L2 driver that runs out of queued buffers does. A producer that itself falls
//! behind schedule (an overloaded machine) skips the late frames and counts them in
//! [`CameraStats::frames_skipped`] rather than delivering a burst with stale content.
//! All stored frames are JPEG ([`PixelFormat::Mjpeg`]) unless a caller asks otherwise.
//!
//! Time: [`Frame::device_time_ns`] is the device's clock, never the host's: the V4L2
//! buffer timestamp (CLOCK_MONOTONIC for uvcvideo) or the emulator's device clock,
//! which can run `clock_drift_ppm` off like the emulated Liberty's. The recorder maps
//! device time to host time with its clock fit, as for every other device.
//!
//! ```no_run
//! use firmware_host::camera::emulator::{EmulatedCameraConfig, EmulatedStereo};
//! use firmware_host::camera::pinhole::StereoRig;
//! use std::time::Duration;
//!
//! # fn main() -> std::io::Result<()> {
//! let stereo = EmulatedStereo::spawn(EmulatedCameraConfig::default(), StereoRig::default())?;
//! if let Some(frame) = stereo.left.recv_timeout(Duration::from_secs(1)) {
//!     println!("frame {} at {} ns: {} JPEG bytes", frame.sequence, frame.device_time_ns, frame.data.len());
//! }
//! println!("{:?}", stereo.right.stats());
//! # Ok(())
//! # }
//! ```

pub mod emulator;
pub mod frame;
pub mod hand;
pub mod pinhole;
mod render;
#[cfg(feature = "v4l")]
pub mod v4l;

pub(crate) use crate::emu::Worker;
pub use frame::{encode_jpeg_rgb, rgb_to_yuyv, yuyv_to_rgb, Frame, PixelFormat, DEFAULT_JPEG_QUALITY};
pub use pinhole::{camera_info, stereo_camera_info, CameraInfo, Isometry, Pinhole, StereoRig};

use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

/// Which instant of a frame [`Frame::device_time_ns`] marks. V4L2 says it in the buffer
/// flags (`V4L2_BUF_FLAG_TSTAMP_SRC_SOE` / `_EOF`); the emulator can stamp any of them.
/// The recorder converts every one to the middle of the exposure, the instant the image
/// shows, with the exposure and read-out times it knows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimestampRef {
    /// The middle of the exposure.
    #[default]
    MidExposure,
    /// The start of the exposure (`TSTAMP_SRC_SOE`, what uvcvideo reports).
    StartOfExposure,
    /// The end of the frame: the last line read out (`TSTAMP_SRC_EOF`).
    EndOfFrame,
}

impl TimestampRef {
    /// The mid-exposure instant of a frame stamped `ns` at this reference, for an exposure
    /// of `exposure_ns` followed by a read-out of `readout_ns` (all on the same clock).
    pub fn mid_exposure_ns(self, ns: i64, exposure_ns: i64, readout_ns: i64) -> i64 {
        match self {
            TimestampRef::MidExposure => ns,
            TimestampRef::StartOfExposure => ns.saturating_add(exposure_ns / 2),
            TimestampRef::EndOfFrame => {
                ns.saturating_sub(readout_ns).saturating_sub(exposure_ns - exposure_ns / 2)
            }
        }
    }

    /// `mid_exposure`, `start_of_exposure` or `end_of_frame`.
    pub fn as_str(self) -> &'static str {
        match self {
            TimestampRef::MidExposure => "mid_exposure",
            TimestampRef::StartOfExposure => "start_of_exposure",
            TimestampRef::EndOfFrame => "end_of_frame",
        }
    }
}

/// Errors from frame conversion, the emulator setup and the V4L2 driver.
#[derive(Debug, thiserror::Error)]
pub enum CameraDeviceError {
    /// Frame data does not match its declared size and format.
    #[error("{format} frame of {width}x{height} needs {expected} bytes, got {actual}")]
    BadFrameSize {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// Declared format.
        format: PixelFormat,
        /// Bytes the format needs.
        expected: usize,
        /// Bytes present.
        actual: usize,
    },
    /// YUYV packs pixel pairs, so the width must be even.
    #[error("YUYV needs an even width, got {width}")]
    OddYuyvWidth {
        /// The offending width.
        width: u32,
    },
    /// An `Mjpeg` frame that does not start with a JPEG SOI marker.
    #[error("MJPEG frame of {len} bytes does not start with a JPEG SOI marker")]
    NotJpeg {
        /// Data length.
        len: usize,
    },
    /// The JPEG encoder refused the image.
    #[error("JPEG encoding of a {width}x{height} image failed: {message}")]
    Jpeg {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Encoder message.
        message: String,
    },
    /// A conversion this module does not do.
    #[error("unsupported: {what}")]
    Unsupported {
        /// What was asked for.
        what: String,
    },
    /// An image file could not be decoded.
    #[error("cannot decode image {path}: {message}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Decoder message.
        message: String,
    },
    /// A configuration value is out of range.
    #[error("invalid camera configuration: {0}")]
    InvalidConfig(String),
    /// A file-system operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done.
        op: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// No device node at the path.
    #[error("no video device at {path} (see `graspdb devices list`)")]
    DeviceNotFound {
        /// The device path.
        path: PathBuf,
    },
    /// Another process is streaming from the device.
    #[error("video device {path} is busy ({op} returned EBUSY): is another program using the camera?")]
    DeviceBusy {
        /// The device path.
        path: PathBuf,
        /// The operation that failed.
        op: &'static str,
    },
    /// The device node cannot be opened by this user.
    #[error("permission denied opening {path}: add the user to the `video` group")]
    PermissionDenied {
        /// The device path.
        path: PathBuf,
    },
    /// The node is not a streaming video-capture device (e.g. a UVC metadata node).
    #[error("{path} ({card}) is not a streaming video capture device")]
    NotACaptureDevice {
        /// The device path.
        path: PathBuf,
        /// The driver's card name.
        card: String,
    },
    /// The device offers neither MJPEG nor YUYV (or not the one asked for).
    #[error("{path} offers no usable format (wanted {wanted}; device offers: {})", offered.join(", "))]
    NoSupportedFormat {
        /// The device path.
        path: PathBuf,
        /// What was acceptable.
        wanted: String,
        /// Fourccs the device lists.
        offered: Vec<String>,
    },
    /// The device was unplugged or its connection broke (ENODEV).
    #[error("video device {path} disappeared (ENODEV) during {op}")]
    Disconnected {
        /// The device path.
        path: PathBuf,
        /// The operation that failed.
        op: &'static str,
    },
    /// No frame arrived in time.
    #[error("no frame from {path} within {timeout:?}")]
    Timeout {
        /// The device path.
        path: PathBuf,
        /// How long the driver waited.
        timeout: Duration,
    },
    /// Any other device error.
    #[error("{op} on {path}: {source}")]
    Device {
        /// The device path.
        path: PathBuf,
        /// The operation that failed.
        op: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
}

impl CameraDeviceError {
    /// Classifies an OS error from an operation on a video device node.
    pub fn from_device_io(path: &Path, op: &'static str, source: io::Error) -> CameraDeviceError {
        let path = path.to_path_buf();
        match source.raw_os_error() {
            Some(2) => CameraDeviceError::DeviceNotFound { path },
            Some(13) => CameraDeviceError::PermissionDenied { path },
            Some(16) => CameraDeviceError::DeviceBusy { path, op },
            Some(19) | Some(6) => CameraDeviceError::Disconnected { path, op },
            _ => CameraDeviceError::Device { path, op, source },
        }
    }
}

/// Counters of a camera source, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CameraStats {
    /// Frames put in the queue for the consumer.
    pub frames_delivered: u64,
    /// Frames dropped because the queue was full (consumer too slow).
    pub frames_dropped: u64,
    /// Frames skipped because the producer fell behind schedule.
    pub frames_skipped: u64,
    /// Render, conversion, encoding or capture errors (the frame is lost).
    pub errors: u64,
    /// Bytes of frame data delivered.
    pub bytes_delivered: u64,
    /// Time the producer thread spent producing delivered frames (render, convert,
    /// encode), nanoseconds: divide by `frames_delivered` for the per-frame CPU cost.
    pub busy_ns: u64,
}

#[derive(Debug, Default)]
pub(crate) struct SharedStats {
    delivered: AtomicU64,
    dropped: AtomicU64,
    skipped: AtomicU64,
    errors: AtomicU64,
    bytes: AtomicU64,
    busy_ns: AtomicU64,
}

impl SharedStats {
    pub(crate) fn snapshot(&self) -> CameraStats {
        CameraStats {
            frames_delivered: self.delivered.load(Ordering::Relaxed),
            frames_dropped: self.dropped.load(Ordering::Relaxed),
            frames_skipped: self.skipped.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
            bytes_delivered: self.bytes.load(Ordering::Relaxed),
            busy_ns: self.busy_ns.load(Ordering::Relaxed),
        }
    }

    pub(crate) fn dropped(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn skipped(&self, n: u64) {
        self.skipped.fetch_add(n, Ordering::Relaxed);
    }

    pub(crate) fn error(&self) {
        self.errors.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn delivered(&self, bytes: usize, busy: Duration) {
        self.delivered.fetch_add(1, Ordering::Relaxed);
        self.bytes.fetch_add(bytes as u64, Ordering::Relaxed);
        let ns = u64::try_from(busy.as_nanos()).unwrap_or(u64::MAX);
        self.busy_ns.fetch_add(ns, Ordering::Relaxed);
    }
}

/// Longest queue a camera source may be configured with.
pub const MAX_QUEUE_FRAMES: usize = 64;

/// Outcome of offering a frame to the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Offer {
    Sent,
    Full,
    Closed,
}

/// Producer side of a bounded frame queue that knows how full it is, so the producer
/// can skip rendering a frame that would only be dropped.
#[derive(Debug)]
pub(crate) struct FrameSender<T> {
    tx: SyncSender<T>,
    queued: Arc<AtomicUsize>,
    capacity: usize,
}

/// Consumer side of the queue.
#[derive(Debug)]
pub(crate) struct FrameReceiver<T> {
    rx: Receiver<T>,
    queued: Arc<AtomicUsize>,
}

pub(crate) fn frame_queue<T>(capacity: usize) -> (FrameSender<T>, FrameReceiver<T>) {
    let capacity = capacity.clamp(1, MAX_QUEUE_FRAMES);
    let (tx, rx) = std::sync::mpsc::sync_channel(capacity);
    let queued = Arc::new(AtomicUsize::new(0));
    (FrameSender { tx, queued: queued.clone(), capacity }, FrameReceiver { rx, queued })
}

impl<T> FrameSender<T> {
    /// Whether a frame offered now would fit.
    pub(crate) fn has_room(&self) -> bool {
        self.queued.load(Ordering::Acquire) < self.capacity
    }

    pub(crate) fn offer(&self, item: T) -> Offer {
        // Count before sending so the consumer's decrement can never run first.
        self.queued.fetch_add(1, Ordering::AcqRel);
        match self.tx.try_send(item) {
            Ok(()) => Offer::Sent,
            Err(e) => {
                self.queued.fetch_sub(1, Ordering::AcqRel);
                match e {
                    TrySendError::Full(_) => Offer::Full,
                    TrySendError::Disconnected(_) => Offer::Closed,
                }
            }
        }
    }
}

impl<T> FrameReceiver<T> {
    pub(crate) fn recv_timeout(&self, timeout: Duration) -> Option<T> {
        match self.rx.recv_timeout(timeout) {
            Ok(item) => {
                self.queued.fetch_sub(1, Ordering::AcqRel);
                Some(item)
            }
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => None,
        }
    }

    pub(crate) fn try_recv(&self) -> Option<T> {
        let item = self.rx.try_recv().ok()?;
        self.queued.fetch_sub(1, Ordering::AcqRel);
        Some(item)
    }
}

/// A video device node found on the system.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VideoDeviceInfo {
    /// Device node, e.g. `/dev/video0`.
    pub path: PathBuf,
    /// The `N` of `videoN`.
    pub index: u32,
    /// Name from sysfs (`/sys/class/video4linux/videoN/name`), if readable.
    pub name: Option<String>,
    /// Node index within its physical device (sysfs `index`): UVC cameras expose the
    /// capture node as 0 and a metadata node as 1.
    pub node_index: Option<u32>,
}

/// Lists `/dev/video*` nodes with their sysfs names, sorted by number. Works without
/// the `v4l` feature (no ioctls); use `v4l::list_formats` to see what a node offers.
pub fn list_devices() -> io::Result<Vec<VideoDeviceInfo>> {
    list_devices_in(Path::new("/dev"), Path::new("/sys/class/video4linux"))
}

/// [`list_devices`] with other roots for `/dev` and `/sys/class/video4linux` (tests).
pub fn list_devices_in(dev_dir: &Path, sysfs_dir: &Path) -> io::Result<Vec<VideoDeviceInfo>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dev_dir)? {
        let Ok(entry) = entry else { continue };
        let file_name = entry.file_name();
        let Some(name) = file_name.to_str() else { continue };
        let Some(index) = name.strip_prefix("video").and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        let sys = sysfs_dir.join(name);
        let read = |f: &str| std::fs::read_to_string(sys.join(f)).ok().map(|s| s.trim().to_string());
        out.push(VideoDeviceInfo {
            path: entry.path(),
            index,
            name: read("name").filter(|s| !s.is_empty()),
            node_index: read("index").and_then(|s| s.parse().ok()),
        });
    }
    out.sort_by_key(|d| d.index);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_counts_and_bounds() {
        let (tx, rx) = frame_queue::<u32>(2);
        assert!(tx.has_room());
        assert_eq!(tx.offer(1), Offer::Sent);
        assert_eq!(tx.offer(2), Offer::Sent);
        assert!(!tx.has_room());
        assert_eq!(tx.offer(3), Offer::Full);
        assert_eq!(rx.try_recv(), Some(1));
        assert!(tx.has_room());
        assert_eq!(rx.recv_timeout(Duration::from_millis(1)), Some(2));
        assert_eq!(rx.recv_timeout(Duration::from_millis(1)), None);
        drop(rx);
        assert_eq!(tx.offer(4), Offer::Closed);
    }

    #[test]
    fn lists_fake_device_nodes() {
        let root = std::env::temp_dir().join(format!("graspdb-cam-list-{}", std::process::id()));
        let (dev, sys) = (root.join("dev"), root.join("sys"));
        for d in [&dev, &sys.join("video2"), &sys.join("video0")] {
            std::fs::create_dir_all(d).unwrap();
        }
        for f in ["video2", "video0", "video-bogus", "vcs1"] {
            std::fs::write(dev.join(f), b"").unwrap();
        }
        std::fs::write(sys.join("video0/name"), "HD Webcam: HD Webcam\n").unwrap();
        std::fs::write(sys.join("video0/index"), "0\n").unwrap();
        let list = list_devices_in(&dev, &sys).unwrap();
        let _ = std::fs::remove_dir_all(&root);
        assert_eq!(list.len(), 2);
        assert_eq!(list[0].index, 0);
        assert_eq!(list[0].name.as_deref(), Some("HD Webcam: HD Webcam"));
        assert_eq!(list[0].node_index, Some(0));
        assert_eq!(list[1].index, 2);
        assert_eq!(list[1].name, None);
    }

    #[test]
    fn device_errors_are_classified() {
        let p = Path::new("/dev/video9");
        let e =
            |code| CameraDeviceError::from_device_io(p, "VIDIOC_S_FMT", io::Error::from_raw_os_error(code));
        assert!(matches!(e(2), CameraDeviceError::DeviceNotFound { .. }));
        assert!(matches!(e(16), CameraDeviceError::DeviceBusy { .. }));
        assert!(matches!(e(19), CameraDeviceError::Disconnected { .. }));
        assert!(matches!(e(5), CameraDeviceError::Device { .. }));
        assert!(e(16).to_string().contains("/dev/video9"));
        let nf = CameraDeviceError::NoSupportedFormat {
            path: p.to_path_buf(),
            wanted: "MJPG or YUYV".into(),
            offered: vec!["GREY".into(), "Y16 ".into()],
        };
        assert!(nf.to_string().contains("GREY, Y16"), "{nf}");
    }

    #[test]
    fn every_timestamp_reference_maps_to_mid_exposure() {
        let (exposure, readout) = (10_000_000, 30_000_000);
        let mid = 1_000_000_000i64;
        assert_eq!(TimestampRef::MidExposure.mid_exposure_ns(mid, exposure, readout), mid);
        assert_eq!(TimestampRef::StartOfExposure.mid_exposure_ns(mid - 5_000_000, exposure, readout), mid);
        assert_eq!(TimestampRef::EndOfFrame.mid_exposure_ns(mid + 35_000_000, exposure, readout), mid);
        // An odd exposure: start + half rounded down, end - the other half.
        assert_eq!(TimestampRef::StartOfExposure.mid_exposure_ns(0, 3, 0), 1);
        assert_eq!(TimestampRef::EndOfFrame.mid_exposure_ns(3, 3, 0), 1);
    }
}
