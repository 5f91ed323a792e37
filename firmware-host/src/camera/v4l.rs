//! V4L2 capture (USB/UVC webcams) through the `v4l` crate, behind the cargo feature `v4l`.
//!
//! The feature is off by default because the crate's bindings are generated with bindgen
//! at build time, which needs libclang (`apt-get install libclang-dev`).
//!
//! Negotiation: MJPEG is preferred, because UVC cameras compress in hardware and the
//! recorder can store each JPEG as delivered, with no host CPU spent; YUYV is the
//! fallback (every UVC camera offers it, though USB 2 bandwidth limits it to low frame
//! rates at large sizes) and is converted to RGB (BT.601) and encoded to JPEG on the
//! capture thread. The requested size and rate are what the driver is asked for; the
//! driver may pick the nearest it supports, and [`Negotiated`] reports what it chose.
//!
//! Streaming uses mmap buffers. `Frame::device_time_ns` is the driver's buffer timestamp
//! (uvcvideo: CLOCK_MONOTONIC at the start of exposure, `TSTAMP_SRC_SOE`), and
//! [`V4lCamera::timestamps`] says which clock and which instant of the frame the buffers
//! carry (`TIMESTAMP_MONOTONIC`, `TSTAMP_SRC_SOE` / `_EOF` of the buffer flags); and `Frame::sequence` is the
//! driver's frame counter, whose gaps are frames the driver dropped because no buffer was
//! queued; those gaps are counted in [`CameraStats::frames_skipped`]. On the consumer side
//! [`V4lCamera`] follows the same bounded-queue drop policy as the emulator: the capture
//! thread keeps dequeuing (so the driver never starves), and when the queue is full it
//! drops the frame before spending CPU on it.
//!
//! Failure modes get their own [`CameraDeviceError`] variants with the path in the message:
//! missing node, permission, busy (another process streaming), not a capture device
//! (e.g. the metadata node UVC cameras also create), no MJPEG/YUYV, unplugged.

use super::frame::{encode_jpeg_rgb, yuyv_to_rgb, Frame, PixelFormat, DEFAULT_JPEG_QUALITY};
use super::{
    frame_queue, CameraDeviceError, CameraStats, FrameReceiver, Offer, SharedStats, TimestampRef, Worker,
};
use ::v4l::buffer::{Flags as BufferFlags, Metadata, Type};
use ::v4l::capability::Flags as CapFlags;
use ::v4l::format::description::Flags as FormatFlags;
use ::v4l::frameinterval::FrameIntervalEnum;
use ::v4l::framesize::FrameSizeEnum;
use ::v4l::io::mmap::Stream as MmapStream;
use ::v4l::io::traits::CaptureStream;
use ::v4l::video::capture::Parameters;
use ::v4l::video::Capture;
use ::v4l::{Device, Format, FourCC, Fraction};
use std::io;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const MJPG: [u8; 4] = *b"MJPG";
const YUYV: [u8; 4] = *b"YUYV";
/// Longest single wait for a buffer, so the capture thread notices a stop request.
const POLL_SLICE: Duration = Duration::from_millis(100);
/// Consecutive capture errors after which the capture thread gives up.
const MAX_CONSECUTIVE_ERRORS: u32 = 20;
/// How long [`V4lCamera::spawn`] waits for the device to be opened and negotiated.
const SETUP_TIMEOUT: Duration = Duration::from_secs(10);

/// Which pixel format to ask the camera for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FormatPreference {
    /// MJPEG if offered, else YUYV.
    #[default]
    Auto,
    /// MJPEG only.
    Mjpeg,
    /// YUYV only (converted and encoded on the host).
    Yuyv,
}

/// Capture settings.
#[derive(Clone, Debug, PartialEq)]
pub struct V4lConfig {
    /// Requested width, pixels.
    pub width: u32,
    /// Requested height, pixels.
    pub height: u32,
    /// Requested frame rate.
    pub fps: u32,
    /// Pixel format to negotiate.
    pub format: FormatPreference,
    /// JPEG quality for encoding YUYV frames.
    pub jpeg_quality: u8,
    /// Deliver YUYV frames JPEG-encoded (`true`) or raw (`false`).
    pub encode_yuyv: bool,
    /// Driver buffers to map (2..=32).
    pub buffers: u32,
    /// How long [`V4lDevice::capture`] waits for a frame.
    pub timeout: Duration,
    /// Frames the [`V4lCamera`] queue holds before dropping (1..=64).
    pub queue_capacity: usize,
}

impl Default for V4lConfig {
    /// 640×480 at 30 fps, MJPEG preferred, 4 buffers, 2 s timeout.
    fn default() -> Self {
        V4lConfig {
            width: 640,
            height: 480,
            fps: 30,
            format: FormatPreference::Auto,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
            encode_yuyv: true,
            buffers: 4,
            timeout: Duration::from_secs(2),
            queue_capacity: 4,
        }
    }
}

/// What the driver agreed to.
#[derive(Clone, Debug, PartialEq)]
pub struct Negotiated {
    /// The device node.
    pub path: PathBuf,
    /// Driver name (e.g. `uvcvideo`).
    pub driver: String,
    /// Card name (the camera's product name).
    pub card: String,
    /// Bus (e.g. `usb-0000:00:14.0-2`), stable across reboots for a given USB port.
    pub bus: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// What the camera sends (`Mjpeg` or `Yuyv`).
    pub source_format: PixelFormat,
    /// Bytes per row of the source buffers (YUYV; 0 for compressed formats).
    pub stride: u32,
    /// Frame rate the driver reports after `VIDIOC_S_PARM`, if it supports rate control.
    pub fps: Option<f64>,
}

/// A frame size a format offers, with its frame rates.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeInfo {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Frame rates; for stepwise/continuous intervals, the fastest and slowest.
    pub fps: Vec<f64>,
}

/// One pixel format a device offers.
#[derive(Clone, Debug, PartialEq)]
pub struct FormatInfo {
    /// Fourcc, e.g. `"MJPG"`.
    pub fourcc: String,
    /// Driver description, e.g. `"Motion-JPEG"`.
    pub description: String,
    /// Compressed format.
    pub compressed: bool,
    /// Emulated in software by libv4l rather than native.
    pub emulated: bool,
    /// Sizes; for stepwise/continuous sizes, the smallest and largest.
    pub sizes: Vec<SizeInfo>,
}

/// What a device node is and offers (for `graspdb devices list`).
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceDescription {
    /// The device node.
    pub path: PathBuf,
    /// Driver name.
    pub driver: String,
    /// Card name.
    pub card: String,
    /// Bus info.
    pub bus: String,
    /// Whether the node can capture video with streaming I/O.
    pub can_capture: bool,
    /// Capture formats (empty unless `can_capture`).
    pub formats: Vec<FormatInfo>,
}

fn fourcc_string(f: FourCC) -> String {
    f.str().map(str::to_string).unwrap_or_else(|_| format!("{:02x?}", f.repr))
}

fn fps_of(interval: Fraction) -> Option<f64> {
    (interval.numerator > 0).then(|| f64::from(interval.denominator) / f64::from(interval.numerator))
}

/// Runs a call into the `v4l` crate, turning its (rare) panics on odd driver data into
/// errors so a misbehaving camera cannot take the recorder down.
fn guarded<T>(
    path: &Path,
    op: &'static str,
    f: impl FnOnce() -> io::Result<T>,
) -> Result<T, CameraDeviceError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(classify(path, op, e)),
        Err(_) => Err(CameraDeviceError::Device {
            path: path.to_path_buf(),
            op,
            source: io::Error::other("the v4l crate panicked on data from the driver"),
        }),
    }
}

/// Like [`CameraDeviceError::from_device_io`], plus ENOTTY meaning "not a V4L2 node".
fn classify(path: &Path, op: &'static str, e: io::Error) -> CameraDeviceError {
    if e.raw_os_error() == Some(25) {
        return CameraDeviceError::NotACaptureDevice {
            path: path.to_path_buf(),
            card: "not a V4L2 device".into(),
        };
    }
    CameraDeviceError::from_device_io(path, op, e)
}

fn open_device(path: &Path) -> Result<Device, CameraDeviceError> {
    if path.as_os_str().as_encoded_bytes().contains(&0) {
        return Err(CameraDeviceError::InvalidConfig(format!("device path {path:?} contains a NUL byte")));
    }
    if !path.exists() {
        return Err(CameraDeviceError::DeviceNotFound { path: path.to_path_buf() });
    }
    guarded(path, "open", || Device::with_path(path))
}

/// Driver, card, bus and whether the node streams video capture.
fn capabilities(dev: &Device, path: &Path) -> Result<(String, String, String, bool), CameraDeviceError> {
    let caps = guarded(path, "VIDIOC_QUERYCAP", || dev.query_caps())?;
    let can = caps.capabilities.contains(CapFlags::VIDEO_CAPTURE)
        && caps.capabilities.contains(CapFlags::STREAMING);
    Ok((caps.driver, caps.card, caps.bus, can))
}

fn formats_of(dev: &Device, path: &Path) -> Result<Vec<FormatInfo>, CameraDeviceError> {
    let descriptions = guarded(path, "VIDIOC_ENUM_FMT", || dev.enum_formats())?;
    let mut out = Vec::with_capacity(descriptions.len());
    for d in descriptions {
        let mut sizes = Vec::new();
        let listed =
            guarded(path, "VIDIOC_ENUM_FRAMESIZES", || dev.enum_framesizes(d.fourcc)).unwrap_or_default();
        for size in listed {
            let dims: Vec<(u32, u32)> = match size.size {
                FrameSizeEnum::Discrete(s) => vec![(s.width, s.height)],
                FrameSizeEnum::Stepwise(s) => vec![(s.min_width, s.min_height), (s.max_width, s.max_height)],
            };
            for (width, height) in dims {
                let intervals = guarded(path, "VIDIOC_ENUM_FRAMEINTERVALS", || {
                    dev.enum_frameintervals(d.fourcc, width, height)
                })
                .unwrap_or_default();
                let mut fps = Vec::new();
                for i in intervals {
                    match i.interval {
                        FrameIntervalEnum::Discrete(f) => fps.extend(fps_of(f)),
                        FrameIntervalEnum::Stepwise(s) => {
                            fps.extend(fps_of(s.min));
                            fps.extend(fps_of(s.max));
                        }
                    }
                }
                sizes.push(SizeInfo { width, height, fps });
            }
        }
        out.push(FormatInfo {
            fourcc: fourcc_string(d.fourcc),
            description: d.description,
            compressed: d.flags.contains(FormatFlags::COMPRESSED),
            emulated: d.flags.contains(FormatFlags::EMULATED),
            sizes,
        });
    }
    Ok(out)
}

/// Describes a device node: identity, capture capability and formats.
pub fn describe(path: impl AsRef<Path>) -> Result<DeviceDescription, CameraDeviceError> {
    let path = path.as_ref();
    let dev = open_device(path)?;
    let (driver, card, bus, can_capture) = capabilities(&dev, path)?;
    let formats = if can_capture { formats_of(&dev, path)? } else { Vec::new() };
    Ok(DeviceDescription { path: path.to_path_buf(), driver, card, bus, can_capture, formats })
}

/// The capture formats of a device node.
pub fn list_formats(path: impl AsRef<Path>) -> Result<Vec<FormatInfo>, CameraDeviceError> {
    describe(path).map(|d| d.formats)
}

/// An open, streaming V4L2 capture device, read synchronously.
pub struct V4lDevice {
    // Field order matters: the stream (STREAMOFF, munmap) must drop before the device fd.
    stream: MmapStream<'static>,
    _device: Device,
    negotiated: Negotiated,
    config: V4lConfig,
    last_monotonic: Option<bool>,
    last_reference: Option<TimestampRef>,
    last_sequence: Option<u32>,
}

/// What a device's buffer timestamps are: the clock and the instant of the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferTimestamps {
    /// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`: on CLOCK_MONOTONIC, the clock of `Instant`.
    pub monotonic: bool,
    /// `TSTAMP_SRC_SOE` (start of exposure) or `TSTAMP_SRC_EOF` (end of frame).
    pub reference: TimestampRef,
}

impl BufferTimestamps {
    /// From a buffer's flags.
    pub fn of_flags(flags: BufferFlags) -> BufferTimestamps {
        let monotonic = flags & BufferFlags::TIMESTAMP_MASK == BufferFlags::TIMESTAMP_MONOTONIC;
        let reference = if flags & BufferFlags::TSTAMP_SRC_MASK == BufferFlags::TSTAMP_SRC_SOE {
            TimestampRef::StartOfExposure
        } else {
            TimestampRef::EndOfFrame
        };
        BufferTimestamps { monotonic, reference }
    }

    fn encode(self) -> u8 {
        let r = match self.reference {
            TimestampRef::StartOfExposure => 2,
            TimestampRef::EndOfFrame => 4,
            TimestampRef::MidExposure => 6,
        };
        1 | r | if self.monotonic { 8 } else { 0 }
    }

    fn decode(v: u8) -> Option<BufferTimestamps> {
        let reference = match v & 6 {
            2 => TimestampRef::StartOfExposure,
            4 => TimestampRef::EndOfFrame,
            6 => TimestampRef::MidExposure,
            _ => return None,
        };
        (v & 1 == 1).then_some(BufferTimestamps { monotonic: v & 8 != 0, reference })
    }
}

impl std::fmt::Debug for V4lDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4lDevice").field("negotiated", &self.negotiated).finish_non_exhaustive()
    }
}

/// Result of dequeuing one buffer.
enum Dequeued<T> {
    Frame(T),
    /// The driver flagged the buffer as corrupt or it was empty.
    Corrupt,
}

impl V4lDevice {
    /// Opens `path`, negotiates format, size and rate, and maps the buffers.
    pub fn open(path: impl AsRef<Path>, config: &V4lConfig) -> Result<V4lDevice, CameraDeviceError> {
        let path = path.as_ref();
        if config.width == 0 || config.height == 0 || config.fps == 0 {
            return Err(CameraDeviceError::InvalidConfig(format!(
                "{}x{} at {} fps",
                config.width, config.height, config.fps
            )));
        }
        let dev = open_device(path)?;
        let (driver, card, bus, can_capture) = capabilities(&dev, path)?;
        if !can_capture {
            return Err(CameraDeviceError::NotACaptureDevice { path: path.to_path_buf(), card });
        }
        let offered: Vec<FourCC> =
            guarded(path, "VIDIOC_ENUM_FMT", || dev.enum_formats())?.into_iter().map(|d| d.fourcc).collect();
        let has = |code: [u8; 4]| offered.contains(&FourCC::new(&code));
        let (wanted, choice) = match config.format {
            FormatPreference::Auto => ("MJPG or YUYV", [MJPG, YUYV].into_iter().find(|c| has(*c))),
            FormatPreference::Mjpeg => ("MJPG", has(MJPG).then_some(MJPG)),
            FormatPreference::Yuyv => ("YUYV", has(YUYV).then_some(YUYV)),
        };
        let no_format = |offered: &[FourCC]| CameraDeviceError::NoSupportedFormat {
            path: path.to_path_buf(),
            wanted: wanted.to_string(),
            offered: offered.iter().map(|f| fourcc_string(*f)).collect(),
        };
        let Some(code) = choice else {
            return Err(no_format(&offered));
        };
        let request = Format::new(config.width, config.height, FourCC::new(&code));
        let got = guarded(path, "VIDIOC_S_FMT", || dev.set_format(&request))?;
        if got.fourcc != FourCC::new(&code) {
            return Err(no_format(&[got.fourcc]));
        }
        let source_format = if code == MJPG { PixelFormat::Mjpeg } else { PixelFormat::Yuyv };
        if source_format == PixelFormat::Yuyv && (!got.width.is_multiple_of(2) || got.stride < got.width * 2)
        {
            return Err(CameraDeviceError::Unsupported {
                what: format!("YUYV {}x{} with stride {}", got.width, got.height, got.stride),
            });
        }
        // Rate control is optional in V4L2; a camera without it just runs at its own rate.
        let fps = guarded(path, "VIDIOC_S_PARM", || dev.set_params(&Parameters::with_fps(config.fps)))
            .ok()
            .and_then(|p| fps_of(p.interval));
        let buffers = config.buffers.clamp(2, 32);
        let stream =
            guarded(path, "VIDIOC_REQBUFS", || MmapStream::with_buffers(&dev, Type::VideoCapture, buffers))?;
        Ok(V4lDevice {
            stream,
            _device: dev,
            negotiated: Negotiated {
                path: path.to_path_buf(),
                driver,
                card,
                bus,
                width: got.width,
                height: got.height,
                source_format,
                stride: if source_format == PixelFormat::Yuyv { got.stride } else { 0 },
                fps,
            },
            config: config.clone(),
            last_monotonic: None,
            last_reference: None,
            last_sequence: None,
        })
    }

    /// What the driver agreed to.
    pub fn negotiated(&self) -> &Negotiated {
        &self.negotiated
    }

    /// Whether the last buffer's timestamp was CLOCK_MONOTONIC (`None` before the first).
    pub fn last_timestamp_monotonic(&self) -> Option<bool> {
        self.last_monotonic
    }

    /// The last buffer's clock and timestamp instant (`None` before the first).
    pub fn last_timestamps(&self) -> Option<BufferTimestamps> {
        Some(BufferTimestamps { monotonic: self.last_monotonic?, reference: self.last_reference? })
    }

    /// Waits up to the configured timeout for the next good frame (JPEG unless
    /// `encode_yuyv` is off for a YUYV camera). Streaming starts on the first call.
    pub fn capture(&mut self) -> Result<Frame, CameraDeviceError> {
        let deadline = Instant::now() + self.config.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(CameraDeviceError::Timeout {
                    path: self.negotiated.path.clone(),
                    timeout: self.config.timeout,
                });
            }
            if let Some(frame) = self.try_capture(left.min(POLL_SLICE))? {
                return Ok(frame);
            }
        }
    }

    /// Waits up to `wait` for one buffer; `Ok(None)` on timeout or a corrupt buffer.
    pub fn try_capture(&mut self, wait: Duration) -> Result<Option<Frame>, CameraDeviceError> {
        let n = self.negotiated.clone();
        let (quality, encode) = (self.config.jpeg_quality, self.config.encode_yuyv);
        match self.dequeue(wait, |data, meta| convert(&n, quality, encode, data, meta))? {
            Some(Dequeued::Frame(frame)) => frame.map(Some),
            Some(Dequeued::Corrupt) | None => Ok(None),
        }
    }

    /// Dequeues one buffer and hands its bytes to `f` (the buffer is requeued on the
    /// next call). `None` on timeout.
    fn dequeue<T>(
        &mut self,
        wait: Duration,
        f: impl FnOnce(&[u8], &Metadata) -> T,
    ) -> Result<Option<Dequeued<T>>, CameraDeviceError> {
        self.stream.set_timeout(wait.clamp(Duration::from_millis(1), Duration::from_secs(60)));
        let path = self.negotiated.path.clone();
        let result = catch_unwind(AssertUnwindSafe(|| match CaptureStream::next(&mut self.stream) {
            Ok((buf, meta)) => {
                let meta = *meta;
                let used = (meta.bytesused as usize).min(buf.len());
                if meta.flags.contains(BufferFlags::ERROR) || used == 0 {
                    return Ok(Some((Dequeued::Corrupt, meta)));
                }
                Ok(Some((Dequeued::Frame(f(&buf[..used], &meta)), meta)))
            }
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Ok(None),
            Err(e) => Err(classify(&path, "VIDIOC_DQBUF", e)),
        }));
        let outcome = match result {
            Ok(r) => r?,
            Err(_) => {
                return Err(CameraDeviceError::Device {
                    path,
                    op: "VIDIOC_DQBUF",
                    source: io::Error::other("the v4l crate panicked while dequeuing"),
                })
            }
        };
        Ok(outcome.map(|(d, meta)| {
            let ts = BufferTimestamps::of_flags(meta.flags);
            self.last_monotonic = Some(ts.monotonic);
            self.last_reference = Some(ts.reference);
            self.last_sequence = Some(meta.sequence);
            d
        }))
    }
}

/// Buffer timestamp in nanoseconds (negative times clamp to 0).
fn timestamp_ns(meta: &Metadata) -> u64 {
    let sec = u64::try_from(meta.timestamp.sec).unwrap_or(0);
    let usec = u64::try_from(meta.timestamp.usec).unwrap_or(0);
    sec.saturating_mul(1_000_000_000).saturating_add(usec.saturating_mul(1_000))
}

/// Turns one driver buffer into a frame.
fn convert(
    n: &Negotiated,
    quality: u8,
    encode: bool,
    data: &[u8],
    meta: &Metadata,
) -> Result<Frame, CameraDeviceError> {
    let (width, height) = (n.width, n.height);
    let header = |format, data| Frame {
        width,
        height,
        format,
        data,
        sequence: meta.sequence,
        device_time_ns: timestamp_ns(meta),
    };
    match n.source_format {
        PixelFormat::Mjpeg => {
            if !data.starts_with(&[0xFF, 0xD8]) {
                return Err(CameraDeviceError::NotJpeg { len: data.len() });
            }
            Ok(header(PixelFormat::Mjpeg, data.to_vec()))
        }
        PixelFormat::Yuyv if encode => {
            let rgb = yuyv_to_rgb(data, width, height, n.stride)?;
            Ok(header(PixelFormat::Mjpeg, encode_jpeg_rgb(&rgb, width, height, quality)?))
        }
        PixelFormat::Yuyv => {
            let row = width as usize * 2;
            let stride = n.stride as usize;
            let mut packed = Vec::with_capacity(row * height as usize);
            for r in 0..height as usize {
                let line = data.get(r * stride..r * stride + row).ok_or(CameraDeviceError::BadFrameSize {
                    width,
                    height,
                    format: PixelFormat::Yuyv,
                    expected: stride * height as usize,
                    actual: data.len(),
                })?;
                packed.extend_from_slice(line);
            }
            Ok(header(PixelFormat::Yuyv, packed))
        }
        PixelFormat::Rgb8 => Err(CameraDeviceError::Unsupported { what: "RGB3 capture".to_string() }),
    }
}

/// A V4L2 camera captured on a named thread into a bounded queue.
#[derive(Debug)]
pub struct V4lCamera {
    rx: FrameReceiver<Frame>,
    stats: Arc<SharedStats>,
    last_error: Arc<Mutex<Option<String>>>,
    worker: Worker,
    negotiated: Negotiated,
    /// [`BufferTimestamps::encode`] of the last buffer (0 before the first).
    timestamps: Arc<AtomicU8>,
}

impl V4lCamera {
    /// Opens and negotiates the device on a new thread named `v4l-<videoN>` and starts
    /// streaming; setup errors (missing, busy, no format…) are returned from here.
    pub fn spawn(path: impl AsRef<Path>, config: V4lConfig) -> Result<V4lCamera, CameraDeviceError> {
        let path = path.as_ref().to_path_buf();
        let (tx, rx) = frame_queue::<Frame>(config.queue_capacity);
        let (setup_tx, setup_rx) = sync_channel::<Result<Negotiated, CameraDeviceError>>(1);
        let stats = Arc::new(SharedStats::default());
        let last_error = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let name = format!("v4l-{}", path.file_name().and_then(|n| n.to_str()).unwrap_or("camera"));
        let thread_stats = stats.clone();
        let thread_error = last_error.clone();
        let thread_stop = stop.clone();
        let thread_path = path.clone();
        let timestamps = Arc::new(AtomicU8::new(0));
        let thread_timestamps = timestamps.clone();
        let worker = Worker::spawn(name, stop, move || {
            let mut dev = match V4lDevice::open(&thread_path, &config) {
                Ok(d) => d,
                Err(e) => {
                    let _ = setup_tx.send(Err(e));
                    return;
                }
            };
            if setup_tx.send(Ok(dev.negotiated().clone())).is_err() {
                return;
            }
            let n = dev.negotiated().clone();
            let (quality, encode) = (config.jpeg_quality, config.encode_yuyv);
            let record = |e: &CameraDeviceError| {
                thread_stats.error();
                if let Ok(mut slot) = thread_error.lock() {
                    *slot = Some(e.to_string());
                }
            };
            let mut consecutive_errors = 0u32;
            let mut last_frame = Instant::now();
            while !thread_stop.load(Ordering::SeqCst) {
                let previous = dev.last_sequence;
                let result = dev.dequeue(POLL_SLICE, |data, meta| {
                    if !tx.has_room() {
                        return None;
                    }
                    let began = Instant::now();
                    Some((convert(&n, quality, encode, data, meta), began.elapsed()))
                });
                match result {
                    Ok(None) => {
                        if last_frame.elapsed() > config.timeout {
                            record(&CameraDeviceError::Timeout {
                                path: n.path.clone(),
                                timeout: config.timeout,
                            });
                            last_frame = Instant::now();
                        }
                        continue;
                    }
                    Ok(Some(d)) => {
                        last_frame = Instant::now();
                        if let Some(ts) = dev.last_timestamps() {
                            thread_timestamps.store(ts.encode(), Ordering::Relaxed);
                        }
                        if let (Some(prev), Some(now)) = (previous, dev.last_sequence) {
                            let gap = now.wrapping_sub(prev);
                            if gap > 1 && gap < u32::MAX / 2 {
                                thread_stats.skipped(u64::from(gap - 1));
                            }
                        }
                        match d {
                            Dequeued::Corrupt => thread_stats.error(),
                            Dequeued::Frame(None) => thread_stats.dropped(),
                            Dequeued::Frame(Some((Err(e), _))) => record(&e),
                            Dequeued::Frame(Some((Ok(frame), busy))) => {
                                consecutive_errors = 0;
                                let bytes = frame.data.len();
                                match tx.offer(frame) {
                                    Offer::Sent => thread_stats.delivered(bytes, busy),
                                    Offer::Full => thread_stats.dropped(),
                                    Offer::Closed => break,
                                }
                            }
                        }
                    }
                    Err(e) => {
                        record(&e);
                        consecutive_errors += 1;
                        if matches!(e, CameraDeviceError::Disconnected { .. })
                            || consecutive_errors >= MAX_CONSECUTIVE_ERRORS
                        {
                            break;
                        }
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
            }
        })
        .map_err(|source| CameraDeviceError::Device {
            path: path.clone(),
            op: "spawn capture thread",
            source,
        })?;
        let negotiated = match setup_rx.recv_timeout(SETUP_TIMEOUT) {
            Ok(Ok(n)) => n,
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(CameraDeviceError::Timeout { path, timeout: SETUP_TIMEOUT }),
        };
        Ok(V4lCamera { rx, stats, last_error, worker, negotiated, timestamps })
    }

    /// What the driver agreed to.
    pub fn negotiated(&self) -> &Negotiated {
        &self.negotiated
    }

    /// Next frame, waiting up to `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Frame> {
        self.rx.recv_timeout(timeout)
    }

    /// The clock and frame instant of the buffer timestamps (`None` before the first
    /// buffer; the same for every buffer of a device in practice).
    pub fn timestamps(&self) -> Option<BufferTimestamps> {
        BufferTimestamps::decode(self.timestamps.load(Ordering::Relaxed))
    }

    /// A queued frame, without waiting.
    pub fn try_recv(&self) -> Option<Frame> {
        self.rx.try_recv()
    }

    /// Counters so far.
    pub fn stats(&self) -> CameraStats {
        self.stats.snapshot()
    }

    /// The most recent capture error, if any.
    pub fn last_error(&self) -> Option<String> {
        self.last_error.lock().ok().and_then(|e| e.clone())
    }

    /// Whether the capture thread is still running (it ends when the device disappears).
    pub fn is_running(&self) -> bool {
        self.worker.is_running()
    }

    /// Stops streaming and joins the thread.
    pub fn stop(mut self) {
        self.worker.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffer_flags_say_the_clock_and_the_instant() {
        let soe = BufferFlags::TIMESTAMP_MONOTONIC | BufferFlags::TSTAMP_SRC_SOE | BufferFlags::DONE;
        let t = BufferTimestamps::of_flags(soe);
        assert_eq!(t, BufferTimestamps { monotonic: true, reference: TimestampRef::StartOfExposure });
        let eof = BufferTimestamps::of_flags(BufferFlags::TIMESTAMP_COPY);
        assert_eq!(eof, BufferTimestamps { monotonic: false, reference: TimestampRef::EndOfFrame });
        for ts in [t, eof] {
            assert_eq!(BufferTimestamps::decode(ts.encode()), Some(ts));
        }
        assert_eq!(BufferTimestamps::decode(0), None, "nothing before the first buffer");
    }
}
