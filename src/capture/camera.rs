//! Cameras: JPEG frames -> `CompressedImage` + `CameraInfo` per frame.
//!
//! A real camera is a V4L2 device (the `v4l` cargo feature; MJPEG stored as-is, YUYV
//! encoded to JPEG); without the feature, or with `emulated = true`, the emulated camera
//! renders the emulated scene (the tracker's object station as a bright marker, the hand
//! articulated, its fingers flexed by the same grip the emulated glove reads); each emulated
//! image comes with what it shows of the hand on `/<camera>/hand_truth` (`HandTruth`, the
//! image's stamp). A stereo camera is two devices with the same `rig`; the left
//! one is the rig's frame {C}.
//!
//! Time: a frame's stamp is the middle of its exposure. The device time of a frame (V4L2:
//! the buffer timestamp at the start of exposure or the end of the frame, as its flags
//! say; the emulator: its own clock, stamped at the start of exposure like uvcvideo) is
//! first moved to mid-exposure with the camera's `exposure_ms` and `readout_ms`; a
//! CLOCK_MONOTONIC buffer time is then mapped to the session clock directly, any other
//! through the clock fit, whose latency model is half the exposure plus the read-out. No
//! stamp is later than its receipt minus that model.
//!
//! A synchronised rig (`sync = "shared_trigger"` or `"side_by_side"`): the left camera's
//! device owns the one source that delivers both views of each exposure (the emulator's
//! rig thread, or one side-by-side V4L2 device whose frames are split in halves), stamps
//! the exposure once and hands the right view, with that stamp, to the right camera's
//! device over a bounded channel ([`RigLinks`]). Left and right images of one exposure
//! therefore carry the same integer stamp and the same sequence. When the right device
//! falls behind (its channel full) its view of that exposure is dropped and counted on its
//! image stream: that exposure then has a left image and no pair.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use firmware_host::camera::emulator::{
    EmulatedCamera, EmulatedCameraConfig, FrameTiming, FrameTruth, HandView, RigLayout,
};
use firmware_host::camera::pinhole::default_camera_from_tracker;
use firmware_host::camera::{
    stereo_camera_info, CameraInfo as CamInfo, Frame, PixelFormat, StereoRig, TimestampRef,
};
use firmware_host::emu::TruthLog;

use super::device::{
    Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl, TruthChannel, TRUTH_STREAM,
};
use super::gaps::GapTracker;
use super::streams::{Payload, StreamId, WriterGone};
use super::{CaptureError, SessionSetup};
use crate::catalog::kinds::TRACKER_CAMERA;
use crate::catalog::Calibration;
use crate::clock::{ClockFit, ClockFitParams, ClockMap, LatencyModel};
use crate::config::{CameraConfig, CameraSide, CameraSync};
use crate::encoding::{CameraInfo, CompressedImage, HandTruth, Header, MessageType};

const IMAGE: usize = 0;
const INFO: usize = 1;
const CLOCK: usize = 2;
/// Emulated cameras only (so is `TRUTH`, which needs `truth = true` too).
const HAND_TRUTH: usize = 3;
const TRUTH: usize = 4;

/// Right views waiting for the right camera's device, at most (~130 ms at 30 fps).
const RIG_QUEUE: usize = 4;
/// The clock-channel source name of every camera.
const CLOCK_SOURCE: &str = "buffer_timestamp";

/// The right view of one exposure, stamped by the left camera's device.
struct RightView {
    frame: Frame,
    stamp_ns: u64,
    received_ns: u64,
    /// The emulator's true mid-exposure instant (with `truth = true`).
    acquired: Option<Instant>,
    /// What the emulated view shows of the hand.
    hand: Option<HandView>,
    /// A refit of the rig's one clock map, for the right camera's clock stream.
    refit: Option<ClockMap>,
}

/// Where the left and right cameras of a synchronised rig meet when they are opened (in
/// either order): the left takes the sender of the right views, the right the receiver.
#[derive(Default)]
pub struct RigLinks {
    pending: Mutex<HashMap<String, RigLink>>,
}

#[derive(Clone)]
struct RigLink {
    tx: Sender<RightView>,
    rx: Receiver<RightView>,
    /// Right views the right device never got (its channel full).
    dropped: Arc<AtomicU64>,
    left_taken: bool,
    right_taken: bool,
    /// Two V4L2 cameras on a shared trigger: the right one's source, which the left
    /// camera's thread reads and pairs with its own.
    right_source: Arc<Mutex<Option<Source>>>,
}

impl RigLink {
    fn new() -> Self {
        let (tx, rx) = crossbeam_channel::bounded(RIG_QUEUE);
        RigLink {
            tx,
            rx,
            dropped: Arc::default(),
            left_taken: false,
            right_taken: false,
            right_source: Arc::default(),
        }
    }
}

impl RigLinks {
    /// The link of `rig` for one side; the entry goes once both sides have theirs (a side
    /// taken twice, as when a rig is probed again, starts a fresh link).
    fn take(&self, rig: &str, side: CameraSide) -> RigLink {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        let link = pending.entry(rig.to_string()).or_insert_with(RigLink::new);
        let taken = match side {
            CameraSide::Left => &mut link.left_taken,
            CameraSide::Right => &mut link.right_taken,
        };
        if *taken {
            *link = RigLink::new();
        }
        match side {
            CameraSide::Left => link.left_taken = true,
            CameraSide::Right => link.right_taken = true,
        }
        let out = link.clone();
        if link.left_taken && link.right_taken {
            pending.remove(rig);
        }
        out
    }
}

/// Counts the right views the rig's left camera could not hand over (this device fell behind)
/// as drops of the image stream, beyond the `counted` so far; returns the new count.
fn count_lost_views(ctx: &DeviceContext, out: &Out, dropped: &AtomicU64, counted: u64) -> u64 {
    let lost = dropped.load(Ordering::Relaxed);
    if lost > counted {
        if let Some(c) = ctx.tx.counters(out.image) {
            c.drops.fetch_add(lost - counted, Ordering::Relaxed);
        }
        tracing::error!(device = %ctx.name, "{} right views lost: this device fell behind its rig's left camera", lost - counted);
    }
    lost.max(counted)
}

/// Where frames come from.
enum Source {
    Emulated(EmulatedCamera),
    #[cfg(feature = "v4l")]
    V4l(firmware_host::camera::v4l::V4lCamera),
}

impl Source {
    /// Drops frames rendered or captured before the session started.
    fn drain(&self) {
        while self.recv(Duration::ZERO).is_some() {}
    }

    /// The frames of the next exposure (one, or a rig's two).
    fn recv(&self, timeout: Duration) -> Option<Vec<Frame>> {
        self.recv_with_hands(timeout).map(|(frames, _)| frames)
    }

    /// The frames of the next exposure and, from an emulator, what each view shows of the
    /// hand (left first; empty from a real camera).
    fn recv_with_hands(&self, timeout: Duration) -> Option<(Vec<Frame>, Vec<Option<HandView>>)> {
        match self {
            Source::Emulated(c) => c.recv_exposure(timeout).map(|e| {
                let hands = e.truths.into_iter().map(|t: FrameTruth| t.hand).collect();
                (e.frames, hands)
            }),
            #[cfg(feature = "v4l")]
            Source::V4l(c) => c.recv_timeout(timeout).map(|f| (vec![f], Vec::new())),
        }
    }

    /// What the device times mark, and whether they are on CLOCK_MONOTONIC (then they
    /// are mapped to the session clock directly).
    fn timestamps(&self) -> (TimestampRef, bool) {
        match self {
            Source::Emulated(c) => (c.timing().timestamp, false),
            #[cfg(feature = "v4l")]
            Source::V4l(c) => {
                c.timestamps().map_or((TimestampRef::EndOfFrame, false), |t| (t.reference, t.monotonic))
            }
        }
    }
}

/// The host's model of a camera's latency: from mid-exposure to the frame on the host is
/// at least half the exposure and the read-out (USB transfer overlaps the read-out). An
/// emulated camera with `latency = false` hands frames over at mid-exposure: no latency.
pub fn latency_model(cfg: &CameraConfig) -> LatencyModel {
    if cfg.emulated && !cfg.emulator.latency {
        return LatencyModel::default();
    }
    LatencyModel {
        exposure_ns: cfg.exposure_ns() / 2,
        readout_ns: cfg.readout_ns(),
        ..LatencyModel::default()
    }
}

pub fn open(name: &str, cfg: &CameraConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let rig = StereoRig::default();
    let pinhole = match cfg.side {
        CameraSide::Left => rig.left.clone(),
        CameraSide::Right => rig.right.clone(),
    };
    let (info_model, info_source) = match calibrated_camera_info(cfg, &setup.calibrations) {
        Some((info, id)) => (info, serde_json::json!({ "calibration": id })),
        None => {
            let (left_info, right_info) = stereo_camera_info(&rig);
            let info = match cfg.side {
                CameraSide::Left => left_info,
                CameraSide::Right => right_info,
            };
            (
                info,
                serde_json::json!(if cfg.emulated {
                    "emulator model"
                } else {
                    "nominal 640x480 f=700 px model (no calibration in force)"
                }),
            )
        }
    };
    let truth_log = (cfg.emulated && cfg.emulator.truth).then(TruthLog::new);
    let rig_name = cfg.rig.clone().unwrap_or_default();
    let role = match (cfg.sync.synchronised(), cfg.side) {
        (false, _) => Role::Single(open_source(name, cfg, setup, &rig, None, truth_log.clone())?),
        (true, CameraSide::Left) => {
            let link = setup.rigs.take(&rig_name, CameraSide::Left);
            let layout =
                if cfg.sync == CameraSync::SideBySide { RigLayout::SideBySide } else { RigLayout::Separate };
            let source = open_source(name, cfg, setup, &rig, Some(layout), truth_log.clone())?;
            Role::RigLeft {
                source,
                layout,
                to_right: link.tx,
                dropped: link.dropped,
                partner: link.right_source,
            }
        }
        (true, CameraSide::Right) => {
            let link = setup.rigs.take(&rig_name, CameraSide::Right);
            if !cfg.emulated && cfg.sync == CameraSync::SharedTrigger {
                let source = open_v4l(name, cfg, false)?;
                *link.right_source.lock().unwrap_or_else(|e| e.into_inner()) = Some(source);
            }
            Role::RigRight { from_left: link.rx, dropped: link.dropped }
        }
    };
    let latency = latency_model(cfg);
    // One view's size (a side-by-side device's frame is twice as wide).
    let (width, height) =
        if cfg.emulated { (pinhole.width, pinhole.height) } else { (cfg.width, cfg.height) };
    let info = serde_json::json!({
        "path": cfg.path,
        "emulated": cfg.emulated,
        "rig": cfg.rig,
        "side": cfg.side,
        "width": width,
        "height": height,
        "fps": cfg.fps,
        "sync": cfg.sync.as_str(),
        "synchronised": cfg.sync.synchronised(),
        "exposure_ms": cfg.exposure_ms,
        "readout_ms": cfg.readout_ms,
        "latency_model": latency.describe(),
        "min_latency_ns": latency.min_ns(),
        "camera_info": { "k": info_model.k, "d": info_model.d, "p": info_model.p, "source": info_source },
    });
    let mut streams = vec![
        StreamDecl { suffix: "image", message_type: MessageType::CompressedImage },
        StreamDecl { suffix: "camera_info", message_type: MessageType::CameraInfo },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    if cfg.emulated {
        streams.push(StreamDecl { suffix: "hand_truth", message_type: MessageType::HandTruth });
    }
    if truth_log.is_some() {
        streams.push(TRUTH_STREAM);
    }
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "camera",
        model: match (cfg.emulated, cfg.sync) {
            (true, CameraSync::SideBySide) => "emulated side-by-side stereo camera".into(),
            (true, _) => "emulated camera".into(),
            (false, CameraSync::SideBySide) => "V4L2 side-by-side stereo camera".into(),
            (false, _) => "V4L2 camera".into(),
        },
        serial: String::new(),
        info,
        streams,
        emulator: None,
        faults: None,
        body: Box::new(CameraDevice {
            role,
            truth: truth_log,
            hand_truth: cfg.emulated,
            info: info_model,
            period_ns: 1e9 / cfg.fps,
            jpeg_quality: cfg.jpeg_quality,
            latency,
            exposure_ns: cfg.exposure_ns(),
            readout_ns: cfg.readout_ns(),
        }),
    })
}

/// Opens the frame source of a free-running camera (`layout` None) or of a rig's left camera.
fn open_source(
    name: &str,
    cfg: &CameraConfig,
    setup: &SessionSetup,
    rig: &StereoRig,
    layout: Option<RigLayout>,
    truth: Option<TruthLog>,
) -> Result<Source, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    if !cfg.emulated {
        return open_v4l(name, cfg, layout == Some(RigLayout::SideBySide));
    }
    let left_from_tracker = default_camera_from_tracker();
    let camera_from_tracker = match cfg.side {
        CameraSide::Left => left_from_tracker,
        CameraSide::Right => rig.right_from_left.compose(&left_from_tracker),
    };
    let e = &cfg.emulator;
    let config = EmulatedCameraConfig {
        name: name.to_string(),
        pinhole: if cfg.side == CameraSide::Left { rig.left.clone() } else { rig.right.clone() },
        fps: cfg.fps,
        jpeg_quality: cfg.jpeg_quality,
        camera_from_tracker,
        motion: setup.motion.clone(),
        start: Some(setup.scene_start),
        clock_drift_ppm: e.clock_drift_ppm,
        // A second of device time before the scene starts, so a start-of-exposure stamp
        // of the first frame is not negative.
        device_clock_offset_ns: 1_000_000_000,
        timing: FrameTiming {
            exposure: Duration::from_nanos(cfg.exposure_ns()),
            readout: Duration::from_nanos(cfg.readout_ns()),
            latency: e.latency,
            jitter: Duration::from_secs_f64(e.jitter_us / 1e6),
            extra_delay: Duration::from_secs_f64(e.extra_delay_ms / 1e3),
            timestamp: TimestampRef::StartOfExposure,
        },
        truth,
        // A side-by-side frame comes raw, as YUYV from a V4L2 stereo camera does, and is
        // split before encoding: each half is encoded on its own camera's thread.
        format: if layout == Some(RigLayout::SideBySide) { PixelFormat::Yuyv } else { PixelFormat::Mjpeg },
        ..EmulatedCameraConfig::default()
    };
    let camera = match layout {
        None => EmulatedCamera::spawn(config),
        Some(layout) => EmulatedCamera::spawn_rig(config, rig, layout),
    };
    Ok(Source::Emulated(camera.map_err(|e| device_err(format!("emulator: {e}")))?))
}

#[cfg(feature = "v4l")]
fn open_v4l(name: &str, cfg: &CameraConfig, side_by_side: bool) -> Result<Source, CaptureError> {
    use firmware_host::camera::v4l::{V4lCamera, V4lConfig};
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let path = cfg.path.as_deref().ok_or_else(|| device_err("no path configured".into()))?;
    let config = V4lConfig {
        // A side-by-side device's frame holds both views.
        width: if side_by_side { cfg.width * 2 } else { cfg.width },
        height: cfg.height,
        fps: cfg.fps.round() as u32,
        jpeg_quality: cfg.jpeg_quality,
        // Split before encoding: a YUYV side-by-side frame stays raw until it is halved.
        encode_yuyv: !side_by_side,
        ..V4lConfig::default()
    };
    V4lCamera::spawn(path, config).map(Source::V4l).map_err(|e| device_err(format!("{path}: {e}")))
}

#[cfg(not(feature = "v4l"))]
fn open_v4l(name: &str, cfg: &CameraConfig, _side_by_side: bool) -> Result<Source, CaptureError> {
    Err(CaptureError::Device {
        device: name.to_string(),
        message: format!(
            "{}: this build has no V4L2 support; rebuild with `--features v4l` (needs libclang-dev) or set emulated = true",
            cfg.path.as_deref().unwrap_or("?")
        ),
    })
}

/// What a camera's device thread does.
enum Role {
    /// A free-running camera: its own source, its own stamps.
    Single(Source),
    /// The left camera of a synchronised rig: the rig's source and its one clock fit.
    /// (Two V4L2 cameras on a shared trigger: `partner` holds the right one's source.)
    RigLeft {
        source: Source,
        layout: RigLayout,
        to_right: Sender<RightView>,
        dropped: Arc<AtomicU64>,
        partner: Arc<Mutex<Option<Source>>>,
    },
    /// The right camera of a synchronised rig: views stamped by the left.
    RigRight { from_left: Receiver<RightView>, dropped: Arc<AtomicU64> },
}

struct CameraDevice {
    role: Role,
    truth: Option<TruthLog>,
    /// Write `/<camera>/hand_truth` (emulated cameras).
    hand_truth: bool,
    info: CamInfo,
    period_ns: f64,
    jpeg_quality: u8,
    latency: LatencyModel,
    exposure_ns: u64,
    readout_ns: u64,
}

/// A device thread's streams and counters.
struct Out {
    image: StreamId,
    info: StreamId,
    clock: StreamId,
    hand_truth: Option<StreamId>,
    truth: Option<TruthChannel>,
    gaps: GapTracker,
    report: DeviceReport,
}

impl Device for CameraDevice {
    fn run(self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let mut out = Out {
            image: ctx.stream(IMAGE),
            info: ctx.stream(INFO),
            clock: ctx.stream(CLOCK),
            hand_truth: self.hand_truth.then(|| ctx.stream(HAND_TRUTH)),
            truth: self.truth.clone().map(|log| TruthChannel { log, stream: ctx.stream(TRUTH) }),
            gaps: GapTracker::new(self.period_ns, 5.0),
            report: DeviceReport::default(),
        };
        let result = match &self.role {
            Role::Single(source) => self.run_source(&mut ctx, &mut out, source, None, None),
            Role::RigLeft { source, layout, to_right, dropped, partner } => {
                let partner = partner.lock().unwrap_or_else(|e| e.into_inner()).take();
                self.run_source(
                    &mut ctx,
                    &mut out,
                    source,
                    partner.as_ref(),
                    Some((*layout, to_right, dropped)),
                )
            }
            Role::RigRight { from_left, dropped } => self.run_right(&mut ctx, &mut out, from_left, dropped),
        };
        if result.is_err() {
            tracing::debug!(device = %ctx.name, "writer gone");
        }
        if let Some(gap) = out.gaps.finish(ctx.clock.now_ns()) {
            let _ = ctx.send_gap(out.image, &gap);
            out.report.gaps.push(gap);
        }
        out.report
    }
}

impl CameraDevice {
    /// Reads a source: stamps each exposure once, writes the (left) view, hands a rig's
    /// right view on.
    fn run_source(
        &self,
        ctx: &mut DeviceContext,
        out: &mut Out,
        source: &Source,
        partner: Option<&Source>,
        rig: Option<(RigLayout, &Sender<RightView>, &AtomicU64)>,
    ) -> Result<(), WriterGone> {
        let mut fit = ClockFit::with_params_and_latency(camera_fit_params(), self.latency);
        source.drain();
        let mut pairer = Pairer::new((self.period_ns / 4.0) as u64);
        if let Some(p) = partner {
            p.drain();
        }
        let to_i64 = |ns: u64| i64::try_from(ns).unwrap_or(i64::MAX);
        while !ctx.stopped() {
            let timeout = Duration::from_millis(100);
            let received = match partner {
                None => source.recv_with_hands(timeout),
                Some(right) => recv_pair(source, right, &mut pairer, timeout).map(|f| (f, Vec::new())),
            };
            if let Some(rig) = &rig {
                let (left_lost, right_lost) = pairer.take_unpaired();
                if let Some(c) = ctx.tx.counters(out.image) {
                    c.drops.fetch_add(left_lost, Ordering::Relaxed);
                }
                rig.2.fetch_add(right_lost, Ordering::Relaxed);
            }
            let Some((frames, hands)) = received else {
                out.gaps.on_idle(ctx.clock.now_ns());
                continue;
            };
            let mut hands = hands.into_iter();
            let (left_hand, right_hand) = (hands.next().flatten(), hands.next().flatten());
            let host_ns = ctx.clock.now_ns();
            let Some(first) = frames.first() else { continue };
            let (reference, monotonic) = source.timestamps();
            let mid_ns = reference.mid_exposure_ns(
                to_i64(first.device_time_ns),
                to_i64(self.exposure_ns),
                to_i64(self.readout_ns),
            );
            let refit = if fit.add(mid_ns, host_ns) { fit.map() } else { None };
            if let Some(map) = &refit {
                ctx.send_clock(out.clock, CLOCK_SOURCE, map, host_ns)?;
            }
            let fitted = fit.stamp_bounded(mid_ns, host_ns);
            let stamp = if monotonic {
                // The buffer time is on the session clock's own clock: no fit needed.
                monotonic_at(&ctx.clock, mid_ns)
                    .map_or(fitted, |t| t.min(host_ns.saturating_sub(self.latency.min_ns())))
            } else {
                fitted
            };
            let sequence = u64::from(first.sequence);
            let acquired = out.truth.as_ref().and_then(|t| t.log.take(sequence));
            let (left, right) = match (&rig, frames.len()) {
                (Some((RigLayout::SideBySide, _, _)), _) => {
                    let mut frames = frames;
                    let sbs = frames.swap_remove(0);
                    match sbs.split_side_by_side(self.jpeg_quality) {
                        Ok((l, r)) => (l, Some(r)),
                        Err(e) => {
                            self.count_bad_frame(ctx, out, sequence, &e.to_string());
                            continue;
                        }
                    }
                }
                _ => {
                    let mut it = frames.into_iter();
                    let Some(l) = it.next() else { continue };
                    (l, it.next())
                }
            };
            if let (Some((_, to_right, dropped)), Some(frame)) = (&rig, right) {
                let view = RightView {
                    frame,
                    stamp_ns: stamp,
                    received_ns: host_ns,
                    acquired,
                    hand: right_hand,
                    refit,
                };
                match to_right.try_send(view) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    // The right camera is not part of this session (a probe): nothing to do.
                    Err(TrySendError::Disconnected(_)) => {}
                }
            }
            self.write(ctx, out, left, stamp, host_ns, acquired, left_hand.as_ref())?;
        }
        out.report.final_clock = fit.map().map(|m| (CLOCK_SOURCE.to_string(), m));
        Ok(())
    }

    /// Writes the right views the rig's left camera stamped.
    fn run_right(
        &self,
        ctx: &mut DeviceContext,
        out: &mut Out,
        from_left: &Receiver<RightView>,
        dropped: &AtomicU64,
    ) -> Result<(), WriterGone> {
        let mut last_map = None;
        let mut counted = 0;
        while !ctx.stopped() {
            counted = count_lost_views(ctx, out, dropped, counted);
            let Ok(view) = from_left.recv_timeout(Duration::from_millis(100)) else {
                out.gaps.on_idle(ctx.clock.now_ns());
                continue;
            };
            self.write_right(ctx, out, view, &mut last_map)?;
        }
        // The left camera may stamp a pair after this loop saw the stop: its right view is in
        // the channel or on its way, and the channel closes when the left's thread ends. Both
        // views of every exposure the session holds are written (the left ends within a frame
        // of the stop; the deadline only guards against a left that hangs).
        let deadline = std::time::Instant::now() + Duration::from_secs(2);
        while let Ok(view) = from_left.recv_deadline(deadline) {
            self.write_right(ctx, out, view, &mut last_map)?;
        }
        count_lost_views(ctx, out, dropped, counted);
        out.report.final_clock = last_map.map(|m| (CLOCK_SOURCE.to_string(), m));
        Ok(())
    }

    /// A right view from the rig's left camera: its clock refit, if any, then the view.
    fn write_right(
        &self,
        ctx: &mut DeviceContext,
        out: &mut Out,
        view: RightView,
        last_map: &mut Option<ClockMap>,
    ) -> Result<(), WriterGone> {
        if let Some(map) = &view.refit {
            ctx.send_clock(out.clock, CLOCK_SOURCE, map, view.received_ns)?;
            *last_map = Some(*map);
        }
        let hand = view.hand.as_ref();
        self.write(ctx, out, view.frame, view.stamp_ns, view.received_ns, view.acquired, hand)
    }

    /// One view: the JPEG on `image`, its `camera_info`, what it shows of the hand, and its truth.
    #[allow(clippy::too_many_arguments)]
    fn write(
        &self,
        ctx: &mut DeviceContext,
        out: &mut Out,
        frame: Frame,
        stamp: u64,
        host_ns: u64,
        acquired: Option<Instant>,
        hand: Option<&HandView>,
    ) -> Result<(), WriterGone> {
        let sequence = frame.sequence;
        let jpeg = match frame.format {
            PixelFormat::Mjpeg => frame.data,
            _ => match frame.to_jpeg(self.jpeg_quality) {
                Ok(f) => f.data,
                Err(e) => {
                    self.count_bad_frame(ctx, out, u64::from(sequence), &e.to_string());
                    return Ok(());
                }
            },
        };
        let header = Header::new(stamp, ctx.name.clone());
        let image = CompressedImage { header: header.clone(), format: "jpeg".into(), data: jpeg };
        ctx.send_sequenced(out.image, host_ns, stamp, sequence, Payload::Image(image))?;
        let info = Payload::CameraInfo(camera_info(&self.info, header));
        ctx.send_sequenced(out.info, host_ns, stamp, sequence, info)?;
        if let (Some(stream), Some(hand)) = (out.hand_truth, hand) {
            let msg = Payload::HandTruth(hand_truth(Header::new(stamp, ctx.name.clone()), hand));
            ctx.send_sequenced(stream, host_ns, stamp, sequence, msg)?;
        }
        if let (Some(truth), Some(at)) = (&out.truth, acquired) {
            truth.log.record(u64::from(sequence), at);
            truth.send(ctx, u64::from(sequence), stamp, host_ns)?;
        }
        out.report.samples += 1;
        if let Some(gap) = out.gaps.on_data(host_ns) {
            ctx.send_gap(out.image, &gap)?;
            out.report.gaps.push(gap);
        }
        Ok(())
    }

    fn count_bad_frame(&self, ctx: &DeviceContext, out: &mut Out, sequence: u64, why: &str) {
        out.report.decode_errors += 1;
        ctx.count_decode_errors(out.image, 1);
        tracing::warn!(device = %ctx.name, "frame {sequence} not usable: {why}");
    }
}

/// The recorded form of what an emulated view shows of the hand.
fn hand_truth(header: Header, hand: &HandView) -> HandTruth {
    let [x0, y0, x1, y1] = hand.bbox.unwrap_or_default();
    let (width, height) = if hand.bbox.is_some() { (x1 - x0 + 1, y1 - y0 + 1) } else { (0, 0) };
    HandTruth {
        header,
        in_view: hand.in_view,
        open: hand.open,
        flexion: hand.flexion.map(|f| f as f32),
        flexed: hand.flexed,
        approach: hand.approach.as_str().to_string(),
        bbox_x: x0,
        bbox_y: y0,
        bbox_width: width,
        bbox_height: height,
    }
}

/// Frames of two cameras on one trigger, paired by their buffer times (the same trigger
/// gives both a time within `tolerance_ns`); a frame whose partner never comes is counted
/// and dropped, and the right frame takes the left's sequence. Sans I/O.
struct Pairer {
    tolerance_ns: u64,
    left: std::collections::VecDeque<Frame>,
    right: std::collections::VecDeque<Frame>,
    /// Unpaired frames dropped, left and right, since the last `take_unpaired`.
    unpaired: (u64, u64),
}

impl Pairer {
    /// Frames a side may hold while its partner is awaited.
    const MAX_WAITING: usize = 4;

    fn new(tolerance_ns: u64) -> Self {
        Pairer { tolerance_ns, left: Default::default(), right: Default::default(), unpaired: (0, 0) }
    }

    fn push(&mut self, side: CameraSide, frame: Frame) {
        let (queue, lost) = match side {
            CameraSide::Left => (&mut self.left, &mut self.unpaired.0),
            CameraSide::Right => (&mut self.right, &mut self.unpaired.1),
        };
        if queue.len() == Self::MAX_WAITING {
            queue.pop_front();
            *lost += 1;
        }
        queue.push_back(frame);
    }

    /// The oldest pair, dropping the frames older than it that have no partner.
    fn pop_pair(&mut self) -> Option<(Frame, Frame)> {
        loop {
            let (l, r) = (self.left.front()?.device_time_ns, self.right.front()?.device_time_ns);
            if l.abs_diff(r) <= self.tolerance_ns {
                let (left, mut right) = (self.left.pop_front()?, self.right.pop_front()?);
                right.sequence = left.sequence;
                return Some((left, right));
            }
            if l < r {
                self.left.pop_front();
                self.unpaired.0 += 1;
            } else {
                self.right.pop_front();
                self.unpaired.1 += 1;
            }
        }
    }

    fn take_unpaired(&mut self) -> (u64, u64) {
        std::mem::take(&mut self.unpaired)
    }
}

/// The next pair of two sources on one trigger, waiting up to `timeout`.
fn recv_pair(left: &Source, right: &Source, pairer: &mut Pairer, timeout: Duration) -> Option<Vec<Frame>> {
    let deadline = Instant::now() + timeout;
    loop {
        while let Some(frames) = right.recv(Duration::ZERO) {
            frames.into_iter().for_each(|f| pairer.push(CameraSide::Right, f));
        }
        if let Some((l, r)) = pairer.pop_pair() {
            return Some(vec![l, r]);
        }
        let wait = deadline.saturating_duration_since(Instant::now()).min(Duration::from_millis(2));
        if wait.is_zero() {
            return None;
        }
        if let Some(frames) = left.recv(wait) {
            frames.into_iter().for_each(|f| pairer.push(CameraSide::Left, f));
        }
    }
}

/// The clock fit of a camera: a change of the map is slewed in at up to 3 % of the frame
/// period per frame (1 ms at 30 fps) instead of the default 0.5 %. A camera frame's stamp
/// matters more than the evenness of its spacing while the map settles, and at 30 fps a
/// correction of a few milliseconds would otherwise take seconds.
fn camera_fit_params() -> ClockFitParams {
    ClockFitParams { max_slew_ppm: 30_000.0, ..ClockFitParams::default() }
}

/// The session time of a CLOCK_MONOTONIC reading (V4L2 buffer times): `Instant` is
/// CLOCK_MONOTONIC on Linux, so the reading is placed against a pair of "now"s.
fn monotonic_at(clock: &crate::clock::SessionClock, monotonic_ns: i64) -> Option<u64> {
    let now = Instant::now();
    let ts = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC).ok()?;
    let now_ns = ts.tv_sec().checked_mul(1_000_000_000)?.checked_add(ts.tv_nsec())?;
    let ago = u64::try_from(now_ns.checked_sub(monotonic_ns)?).ok()?;
    Some(clock.at(now.checked_sub(Duration::from_nanos(ago))?))
}

/// The `CameraInfo` of this camera from the tracker->camera calibration in force for its rig
/// (its stereo model), with that calibration's id; None when there is none or it has no
/// usable stereo model. The emulated camera keeps rendering through the emulator's true
/// model either way: the calibration describes the camera, it does not change the scene.
fn calibrated_camera_info(cfg: &CameraConfig, calibrations: &[Calibration]) -> Option<(CamInfo, i64)> {
    let rig_name = cfg.rig.as_deref()?;
    let c = calibrations
        .iter()
        .filter(|c| c.kind == TRACKER_CAMERA && c.device == rig_name)
        .max_by_key(|c| c.id)?;
    let rig: crate::calibration::StereoRig = serde_json::from_value(c.params.get("stereo")?.clone()).ok()?;
    let (left, right) = match rig.camera_infos() {
        Ok(v) => v,
        Err(e) => {
            tracing::warn!(calibration = c.id, "stereo model of the calibration in force is unusable: {e}");
            return None;
        }
    };
    let m = match cfg.side {
        CameraSide::Left => left,
        CameraSide::Right => right,
    };
    Some((m, c.id))
}

fn camera_info(m: &CamInfo, header: Header) -> CameraInfo {
    CameraInfo { header, calibration: m.clone() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_sides_of_a_rig_meet_in_either_order() {
        let links = RigLinks::default();
        let right = links.take("stereo", CameraSide::Right);
        let left = links.take("stereo", CameraSide::Left);
        assert!(links.pending.lock().unwrap().is_empty(), "a met pair leaves nothing behind");
        left.tx.try_send(view(3)).unwrap();
        assert_eq!(right.rx.try_recv().unwrap().frame.sequence, 3);
        left.dropped.fetch_add(1, Ordering::Relaxed);
        assert_eq!(right.dropped.load(Ordering::Relaxed), 1, "one drop counter for the pair");
        // The same side twice (a rig probed after a start) starts a fresh link.
        let first = links.take("stereo", CameraSide::Left);
        let again = links.take("stereo", CameraSide::Left);
        let r = links.take("stereo", CameraSide::Right);
        again.tx.try_send(view(4)).unwrap();
        assert_eq!(r.rx.try_recv().unwrap().frame.sequence, 4);
        assert!(first.tx.try_send(view(5)).is_ok() && r.rx.try_recv().is_err());
    }

    #[test]
    fn frames_of_one_trigger_are_paired_and_lonely_ones_counted() {
        let frame = |sequence: u32, t: u64| Frame {
            width: 1,
            height: 1,
            format: PixelFormat::Rgb8,
            data: vec![0; 3],
            sequence,
            device_time_ns: t,
        };
        let mut p = Pairer::new(8_000_000);
        p.push(CameraSide::Left, frame(10, 1_000_000_000));
        assert!(p.pop_pair().is_none(), "the right frame is awaited");
        p.push(CameraSide::Right, frame(500, 1_000_000_300));
        let (l, r) = p.pop_pair().unwrap();
        assert_eq!((l.sequence, r.sequence), (10, 10), "the right takes the left's sequence");
        // The right camera missed a trigger: the left frame of it goes, counted.
        p.push(CameraSide::Left, frame(11, 1_033_333_333));
        p.push(CameraSide::Left, frame(12, 1_066_666_666));
        p.push(CameraSide::Right, frame(502, 1_066_667_000));
        let (l, r) = p.pop_pair().unwrap();
        assert_eq!((l.sequence, r.device_time_ns), (12, 1_066_667_000));
        assert_eq!(p.take_unpaired(), (1, 0));
        for k in 0..6 {
            p.push(CameraSide::Right, frame(600 + k, 2_000_000_000 + u64::from(k) * 33_333_333));
        }
        assert_eq!(p.take_unpaired(), (0, 2), "at most four wait");
    }

    fn view(sequence: u32) -> RightView {
        let frame = Frame {
            width: 1,
            height: 1,
            format: PixelFormat::Rgb8,
            data: vec![0; 3],
            sequence,
            device_time_ns: 0,
        };
        RightView { frame, stamp_ns: 1, received_ns: 2, acquired: None, hand: None, refit: None }
    }

    #[test]
    fn a_cameras_latency_is_half_its_exposure_and_its_readout() {
        let mut cfg: CameraConfig = toml::from_str("emulated = true").unwrap();
        assert_eq!(latency_model(&cfg).min_ns(), 35_000_000);
        assert_eq!(latency_model(&cfg).describe(), "half exposure 5.000 ms + read-out 30.000 ms = 35.000 ms");
        cfg.emulator.latency = false;
        assert_eq!(latency_model(&cfg).min_ns(), 0, "an emulator without latency delivers at mid-exposure");
    }
}
