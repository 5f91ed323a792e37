//! An emulated camera (and stereo pair) that films the synthetic reach-to-grasp scene.
//!
//! [`EmulatedCamera::spawn`] runs a thread named `camemu-<name>` that renders one frame
//! every `1/fps` seconds of device time into a bounded queue (see the drop policy in
//! [`super`]). Each frame shows a plain lab background with vignetting and sensor
//! noise (so JPEG sizes and encode times are realistic), an articulated skin-coloured hand
//! posed from the motion with its fingers flexed by the emulated grip (see [`super::hand`];
//! [`HandStyle::Blob`] keeps the older rounded blob), and a bright white disc — the white-taped sensor — at every station role in
//! [`EmulatedCameraConfig::marker_roles`] (by default the object's), projected through
//! the camera's [`Pinhole`] from `camera_from_tracker · position`.
//!
//! Synchronisation with the emulated Liberty: both run the same
//! [`crate::motion::MotionModel`] config, and both sample it at *host* seconds since
//! their epoch (the Liberty emulator at seconds since it was spawned, the camera at
//! seconds since [`EmulatedCameraConfig::start`]), so giving them one shared start
//! instant makes a camera frame and a Liberty sample taken at the same instant show the
//! same pose. (The Liberty emulator does not take a start instant yet: taking
//! `start = Instant::now()` right before spawning it lines the two up to within the
//! spawn time, well under a millisecond; a Liberty power cycle restarts its model.) Frame `n` is exposed at `start + n / (fps · (1 + drift))` and
//! stamped `device_time_ns = device_clock_offset_ns + n · 10⁹ / fps` on the camera's
//! own device clock, which runs `clock_drift_ppm` fast against the host. The camera sees
//! the *noise-free* world: the model's sensor noise belongs to the Liberty, not to the
//! scene, so the camera runs the model with its noise set to zero (the trial plans do
//! not depend on the noise, so the trajectories are identical).
//!
//! Latency ([`FrameTiming`]): a frame whose exposure is centred on `t` (the instant its
//! scene is rendered at) is handed over at `t + exposure/2 + readout + jitter +
//! extra_delay`, like a real sensor that must finish exposing and reading out before a
//! frame exists; the renderer works ahead but never hands a frame over earlier. The frame's
//! `device_time_ns` marks the instant [`FrameTiming::timestamp`] says (mid-exposure by
//! default; start of exposure or end of frame like V4L2). With a [`TruthLog`] the true
//! mid-exposure instant of every delivered frame is recorded under its sequence.
//!
//! A stereo rig in one thread ([`EmulatedCamera::spawn_rig`]): both views of one exposure
//! are rendered together and delivered together, with one sequence and one device time,
//! either as two frames ([`RigLayout::Separate`], cameras on a shared trigger) or as one
//! double-width frame ([`RigLayout::SideBySide`], a USB stereo camera). [`EmulatedStereo`]
//! is the free-running kind: two threads, two queues.
//!
//! Occlusion is not modelled: markers are drawn on top of the hand, so the taped sensor
//! is always visible (what a calibration recording wants). Besides [`Frame`]s the queue
//! carries a [`FrameTruth`] per frame (motion time, every station's position and pixel,
//! the hand's flexion, open/closed, approach and pixel bounds: [`HandView`]),
//! for tests and for generating labelled data; [`SceneRenderer`] renders the same frames
//! offline, without a thread or a clock.

use super::frame::{encode_jpeg_rgb, rgb_to_yuyv, Frame, PixelFormat, DEFAULT_JPEG_QUALITY};
use super::hand::{draw_hand, HandPose, FLEXED_ABOVE};
use super::pinhole::{default_camera_from_tracker, Isometry, Pinhole, StereoRig};
use super::render::{copy_with_noise, fill_disc, fill_rounded_hull, synthetic_background, NoiseRng};
use super::TimestampRef;
use super::{
    frame_queue, CameraDeviceError, CameraStats, FrameReceiver, FrameSender, Offer, SharedStats, Worker,
};
use crate::emu::grip::GripTracker;
use crate::emu::TruthLog;
use crate::motion::geom::{add, rotate, scale, sub};
use crate::motion::{Approach, MotionConfig, MotionModel, StationPose, ROLES};
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default frame rate, frames per second.
pub const DEFAULT_FPS: f64 = 30.0;
/// Default queue length, frames (~130 ms at 30 fps).
pub const DEFAULT_QUEUE_FRAMES: usize = 4;
/// Default marker radius: a 2 cm ball of white tape, metres.
pub const DEFAULT_MARKER_RADIUS_M: f64 = 0.01;
/// Marker colour (near white; the brightest thing in the scene).
pub const MARKER_RGB: [u8; 3] = [250, 250, 250];
/// Hand colour (a light skin tone).
pub use super::hand::SKIN_RGB;
/// Half-thickness of the hand blob around its outline, metres.
const HAND_RADIUS_M: f64 = 0.009;
/// Distance from the fingertips' centre back to the wrist along the fingers, metres.
const WRIST_BACK_M: f64 = 0.11;
/// Half-width of the wrist, metres.
const WRIST_HALF_WIDTH_M: f64 = 0.028;
/// Longest sleep between checks of the stop flag.
const IDLE_WAIT: Duration = Duration::from_millis(20);
/// Largest image side the emulator accepts.
const MAX_SIDE: u32 = 4096;

/// Settings of one emulated camera.
#[derive(Clone, Debug)]
pub struct EmulatedCameraConfig {
    /// Short name used in the thread name (`camemu-<name>`) and errors.
    pub name: String,
    /// Intrinsics; the image size is `pinhole.width × pinhole.height`.
    pub pinhole: Pinhole,
    /// Frames per second of device time (1..=240).
    pub fps: f64,
    /// Pixel format of delivered frames (`Mjpeg` encodes each frame as JPEG).
    pub format: PixelFormat,
    /// JPEG quality for `Mjpeg` output (1..=100).
    pub jpeg_quality: u8,
    /// Maps tracker-frame points into this camera's frame.
    pub camera_from_tracker: Isometry,
    /// The motion model; use the same value as the emulated Liberty.
    pub motion: MotionConfig,
    /// Epoch of the motion model, the frame schedule and the device clock; `None` means
    /// the instant of `spawn`. Share one instant between all emulators of a session.
    pub start: Option<Instant>,
    /// Station roles drawn as white markers (see [`crate::motion::ROLES`]).
    pub marker_roles: Vec<String>,
    /// Marker radius, metres.
    pub marker_radius_m: f64,
    /// Draw the hand.
    pub draw_hand: bool,
    /// How the hand is drawn.
    pub hand_style: HandStyle,
    /// A sleeve over the forearm behind the bare wrist (articulated hand only).
    pub sleeve: bool,
    /// Pre-decoded `Rgb8` images of the camera's size, played in a loop as background
    /// (frame `n` uses `backgrounds[n % len]`); empty means the synthetic lab scene.
    /// See [`super::frame::load_image_folder`].
    pub backgrounds: Vec<Frame>,
    /// Sensor noise amplitude, ± grey levels (0 = none).
    pub noise_amplitude: u8,
    /// Device clock rate error against the host, parts per million.
    pub clock_drift_ppm: f64,
    /// Device clock reading at the epoch, nanoseconds.
    pub device_clock_offset_ns: u64,
    /// Frames the queue holds before new ones are dropped (1..=64).
    pub queue_capacity: usize,
    /// Seed of the sensor noise (and of the delivery jitter).
    pub seed: u64,
    /// Exposure, read-out and when frames are handed over.
    pub timing: FrameTiming,
    /// Records every delivered frame's true mid-exposure instant by sequence.
    pub truth: Option<TruthLog>,
}

/// How an emulated camera draws the hand.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HandStyle {
    /// Palm, five fingers of three segments, wrist ([`super::hand`]).
    #[default]
    Articulated,
    /// A rounded blob around the fingertips and two wrist corners (the first emulator's).
    Blob,
}

/// Default exposure: 10 ms, an assumption: a fixed (manual) exposure short enough that a
/// reaching hand (~1 m/s) blurs by about a centimetre, which lab lighting allows.
pub const DEFAULT_EXPOSURE: Duration = Duration::from_millis(10);
/// Default read-out: 30 ms, an assumption for a rolling-shutter VGA sensor at 30 fps,
/// which reads its 480 lines in the frame time less the vertical blanking (e.g. an
/// OV7725-class sensor: 480 of about 510 line times of 65 µs).
pub const DEFAULT_READOUT: Duration = Duration::from_millis(30);

/// When an emulated camera's frames exist and what their device time marks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTiming {
    /// Exposure time (at most the frame period).
    pub exposure: Duration,
    /// Read-out after the exposure.
    pub readout: Duration,
    /// Hand a frame over after its exposure and read-out (`false`: at its mid-exposure,
    /// as if the camera had no latency).
    pub latency: bool,
    /// At most this much more, uniform, per frame (seeded).
    pub jitter: Duration,
    /// A further delay nothing on the host side knows about (fault injection).
    pub extra_delay: Duration,
    /// The instant `device_time_ns` marks.
    pub timestamp: TimestampRef,
}

impl Default for FrameTiming {
    fn default() -> Self {
        FrameTiming {
            exposure: DEFAULT_EXPOSURE,
            readout: DEFAULT_READOUT,
            latency: true,
            jitter: Duration::ZERO,
            extra_delay: Duration::ZERO,
            timestamp: TimestampRef::MidExposure,
        }
    }
}

impl FrameTiming {
    /// From mid-exposure to hand-over, before jitter: half the exposure and the read-out
    /// (when `latency`), plus the extra delay.
    pub fn delay(&self) -> Duration {
        let physical = if self.latency { self.exposure / 2 + self.readout } else { Duration::ZERO };
        physical + self.extra_delay
    }

    /// The jitter of frame `n`: uniform in `0..=jitter`, the same for the same seed.
    fn jitter_of(&self, seed: u64, n: u64) -> Duration {
        if self.jitter.is_zero() {
            return Duration::ZERO;
        }
        let mut x = seed ^ n.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        x ^= x >> 30;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 27;
        x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
        let unit = (x >> 11) as f64 / (1u64 << 53) as f64;
        self.jitter.mul_f64(unit)
    }

    /// Device nanoseconds from mid-exposure to the instant the timestamp marks.
    fn stamp_offset_ns(&self) -> i64 {
        let ns = |d: Duration| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX);
        match self.timestamp {
            TimestampRef::MidExposure => 0,
            TimestampRef::StartOfExposure => -(ns(self.exposure) / 2),
            TimestampRef::EndOfFrame => ns(self.exposure) - ns(self.exposure) / 2 + ns(self.readout),
        }
    }
}

impl Default for EmulatedCameraConfig {
    fn default() -> Self {
        EmulatedCameraConfig {
            name: "cam0".to_string(),
            pinhole: Pinhole::default(),
            fps: DEFAULT_FPS,
            format: PixelFormat::Mjpeg,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
            camera_from_tracker: default_camera_from_tracker(),
            motion: MotionConfig::default(),
            start: None,
            marker_roles: vec!["object".to_string()],
            marker_radius_m: DEFAULT_MARKER_RADIUS_M,
            draw_hand: true,
            hand_style: HandStyle::Articulated,
            sleeve: true,
            backgrounds: Vec::new(),
            noise_amplitude: 3,
            clock_drift_ppm: 0.0,
            device_clock_offset_ns: 0,
            queue_capacity: DEFAULT_QUEUE_FRAMES,
            seed: 1,
            timing: FrameTiming::default(),
            truth: None,
        }
    }
}

impl EmulatedCameraConfig {
    /// Checks ranges and the backgrounds' sizes.
    pub fn validate(&self) -> Result<(), CameraDeviceError> {
        let bad =
            |msg: String| Err(CameraDeviceError::InvalidConfig(format!("camera {:?}: {msg}", self.name)));
        let (w, h) = (self.pinhole.width, self.pinhole.height);
        if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return bad(format!("image size {w}x{h} must be within 1..={MAX_SIDE} a side"));
        }
        if self.format == PixelFormat::Yuyv && !w.is_multiple_of(2) {
            return bad(format!("YUYV output needs an even width, got {w}"));
        }
        let p = &self.pinhole;
        if !(p.fx > 0.0 && p.fy > 0.0) || [p.cx, p.cy].iter().chain(&p.distortion).any(|v| !v.is_finite()) {
            return bad(format!("bad intrinsics fx={} fy={} cx={} cy={}", p.fx, p.fy, p.cx, p.cy));
        }
        if !(self.fps.is_finite() && (1.0..=240.0).contains(&self.fps)) {
            return bad(format!("fps {} outside 1..=240", self.fps));
        }
        if !(self.marker_radius_m > 0.0 && self.marker_radius_m.is_finite()) {
            return bad(format!("marker radius {} m must be positive", self.marker_radius_m));
        }
        if !self.clock_drift_ppm.is_finite() || self.clock_drift_ppm.abs() > 10_000.0 {
            return bad(format!("clock drift {} ppm outside ±10000", self.clock_drift_ppm));
        }
        let period = Duration::from_secs_f64(1.0 / self.fps);
        if self.timing.exposure.is_zero() || self.timing.exposure > period {
            return bad(format!(
                "exposure {:?} must be positive and at most the frame period {period:?}",
                self.timing.exposure
            ));
        }
        if self.timing.readout > Duration::from_secs(1) || self.timing.jitter > Duration::from_secs(1) {
            return bad(format!(
                "read-out {:?} and jitter {:?} must be at most 1 s",
                self.timing.readout, self.timing.jitter
            ));
        }
        if self.camera_from_tracker.orthonormality_error() > 1e-6 {
            return bad("camera_from_tracker rotation is not orthonormal".to_string());
        }
        for (k, bg) in self.backgrounds.iter().enumerate() {
            if bg.format != PixelFormat::Rgb8 || bg.width != w || bg.height != h {
                return bad(format!(
                    "background {k} is {}x{} {}, expected {w}x{h} rgb8",
                    bg.width, bg.height, bg.format
                ));
            }
            bg.validate()?;
        }
        Ok(())
    }
}

/// Ground truth of one station in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct StationTruth {
    /// Role name.
    pub role: String,
    /// Noise-free position in the tracker frame, metres.
    pub tracker_m: [f64; 3],
    /// The same position in this camera's frame, metres.
    pub camera_m: [f64; 3],
    /// Projection into this camera (may lie outside the image).
    pub pixel: Option<[f64; 2]>,
}

/// What one frame shows of the hand.
#[derive(Clone, Debug, PartialEq)]
pub struct HandView {
    /// Some of the hand is inside the image.
    pub in_view: bool,
    /// Mean flexion at most [`FLEXED_ABOVE`].
    pub open: bool,
    /// Flexion of thumb … little, 0 (straight) to 1 (flexed): the glove emulator's.
    pub flexion: [f64; 5],
    /// Each finger's flexion above [`FLEXED_ABOVE`].
    pub flexed: [bool; 5],
    /// Approach of the reach the frame shows.
    pub approach: Approach,
    /// Pixel bounds `[x0, y0, x1, y1]` (inclusive) of the hand (not the sleeve) inside the
    /// image; `None` when not in view.
    pub bbox: Option<[u32; 4]>,
}

impl HandView {
    /// The hand with these flexions, not (yet) drawn.
    pub fn new(flexion: [f64; 5], approach: Approach) -> HandView {
        let mean = flexion.iter().sum::<f64>() / 5.0;
        HandView {
            in_view: false,
            open: mean <= FLEXED_ABOVE,
            flexion,
            flexed: flexion.map(|f| f > FLEXED_ABOVE),
            approach,
            bbox: None,
        }
    }
}

/// What the emulator drew in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameTruth {
    /// Sequence number of the frame.
    pub sequence: u32,
    /// Motion-model time the frame shows, host seconds since the epoch.
    pub motion_time_s: f64,
    /// All six roles of the model.
    pub stations: Vec<StationTruth>,
    /// The hand (`None` when it is not drawn).
    pub hand: Option<HandView>,
}

impl FrameTruth {
    /// Projection of a role, if it is in front of the camera.
    pub fn pixel_of(&self, role: &str) -> Option<[f64; 2]> {
        self.stations.iter().find(|s| s.role == role).and_then(|s| s.pixel)
    }
}

/// Renders frames of the scene for a config, deterministically, without a thread.
#[derive(Debug)]
pub struct SceneRenderer {
    cfg: EmulatedCameraConfig,
    motion: MotionModel,
    base: Vec<u8>,
    rgb: Vec<u8>,
    rng: NoiseRng,
    grip: GripTracker,
}

impl SceneRenderer {
    /// Validates `config` and precomputes the background.
    pub fn new(config: &EmulatedCameraConfig) -> Result<SceneRenderer, CameraDeviceError> {
        config.validate()?;
        let (w, h) = (config.pinhole.width as usize, config.pinhole.height as usize);
        let quiet = MotionConfig { noise_m: 0.0, orientation_noise_rad: 0.0, ..config.motion.clone() };
        Ok(SceneRenderer {
            motion: MotionModel::new(quiet),
            base: if config.backgrounds.is_empty() { synthetic_background(w, h) } else { Vec::new() },
            rgb: vec![0; w * h * 3],
            rng: NoiseRng::new(config.seed),
            grip: GripTracker::default(),
            cfg: config.clone(),
        })
    }

    /// The config being rendered.
    pub fn config(&self) -> &EmulatedCameraConfig {
        &self.cfg
    }

    /// Renders the scene at `motion_time_s` into a frame of the configured format.
    pub fn render(
        &mut self,
        sequence: u32,
        device_time_ns: u64,
        motion_time_s: f64,
    ) -> Result<(Frame, FrameTruth), CameraDeviceError> {
        let truth = self.render_rgb(sequence, motion_time_s);
        let (w, h) = (self.cfg.pinhole.width, self.cfg.pinhole.height);
        let data = match self.cfg.format {
            PixelFormat::Mjpeg => encode_jpeg_rgb(&self.rgb, w, h, self.cfg.jpeg_quality)?,
            PixelFormat::Rgb8 => self.rgb.clone(),
            PixelFormat::Yuyv => rgb_to_yuyv(&self.rgb, w, h)?,
        };
        let frame = Frame { width: w, height: h, format: self.cfg.format, data, sequence, device_time_ns };
        Ok((frame, truth))
    }

    /// Draws into the internal RGB buffer (`width × height × 3`) and returns it with what
    /// was drawn.
    fn render_view(&mut self, sequence: u32, motion_time_s: f64) -> (&[u8], FrameTruth) {
        let truth = self.render_rgb(sequence, motion_time_s);
        (&self.rgb, truth)
    }

    /// Draws into the internal RGB buffer and returns what was drawn.
    fn render_rgb(&mut self, sequence: u32, motion_time_s: f64) -> FrameTruth {
        let (w, h) = (self.cfg.pinhole.width as usize, self.cfg.pinhole.height as usize);
        let base: &[u8] = match self.cfg.backgrounds.len() {
            0 => &self.base,
            n => &self.cfg.backgrounds[sequence as usize % n].data,
        };
        copy_with_noise(&mut self.rgb, base, self.cfg.noise_amplitude, &mut self.rng);

        let poses = self.motion.sample(motion_time_s);
        let cam = &self.cfg.camera_from_tracker;
        let pinhole = &self.cfg.pinhole;
        let stations: Vec<StationTruth> = poses
            .iter()
            .map(|p| {
                let camera_m = cam.transform_point(p.position_m);
                StationTruth {
                    role: p.role.clone(),
                    tracker_m: p.position_m,
                    camera_m,
                    pixel: pinhole.project(camera_m),
                }
            })
            .collect();

        let subject = &self.cfg.motion.subject;
        let flexion = self.grip.update(motion_time_s, &poses, subject).finger_flexion();
        let mut hand = self.cfg.draw_hand.then(|| HandView::new(flexion, self.motion.approach()));
        match (&mut hand, self.cfg.hand_style) {
            (None, _) => {}
            (Some(view), HandStyle::Articulated) => {
                if let Some(pose) = HandPose::from_stations(&poses, subject.hand_scale) {
                    let sleeve = self.cfg.sleeve;
                    view.bbox = draw_hand(&mut self.rgb, w, h, &pose, flexion, sleeve, cam, pinhole);
                }
            }
            (Some(view), HandStyle::Blob) => {
                if let Some((outline, radius)) = hand_outline(&poses, cam, pinhole, subject.hand_scale) {
                    fill_rounded_hull(&mut self.rgb, w, h, &outline, radius, SKIN_RGB);
                    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
                    for p in &outline {
                        b = [
                            b[0].min(p[0] - radius),
                            b[1].min(p[1] - radius),
                            b[2].max(p[0] + radius),
                            b[3].max(p[1] + radius),
                        ];
                    }
                    let (x0, y0) = (b[0].ceil().max(0.0), b[1].ceil().max(0.0));
                    let (x1, y1) = (b[2].floor().min(w as f64 - 1.0), b[3].floor().min(h as f64 - 1.0));
                    view.bbox =
                        (x0 <= x1 && y0 <= y1).then_some([x0 as u32, y0 as u32, x1 as u32, y1 as u32]);
                }
            }
        }
        if let Some(view) = &mut hand {
            view.in_view = view.bbox.is_some();
        }
        for role in &self.cfg.marker_roles {
            let Some(s) = stations.iter().find(|s| &s.role == role) else { continue };
            if let Some(px) = s.pixel {
                let radius = pinhole.fx * self.cfg.marker_radius_m / s.camera_m[2];
                fill_disc(&mut self.rgb, w, h, px, radius, MARKER_RGB);
            }
        }
        FrameTruth { sequence, motion_time_s, stations, hand }
    }
}

/// Image outline of the hand (fingertips plus two wrist corners) and its blob radius in
/// pixels; `None` unless all points are in front of the camera.
fn hand_outline(
    poses: &[StationPose],
    camera_from_tracker: &Isometry,
    pinhole: &Pinhole,
    hand_scale: f64,
) -> Option<(Vec<[f64; 2]>, f64)> {
    let tips: Vec<&StationPose> =
        ROLES[..5].iter().filter_map(|r| poses.iter().find(|p| p.role == *r)).collect();
    if tips.len() < 3 {
        return None;
    }
    let n = tips.len() as f64;
    let centre = scale(tips.iter().fold([0.0; 3], |acc, p| add(acc, p.position_m)), 1.0 / n);
    // Every fingertip station carries the hand orientation: x along the fingers, y to the thumb.
    let q = tips[0].quaternion_wxyz;
    let (along, across) = (rotate(q, [1.0, 0.0, 0.0]), rotate(q, [0.0, 1.0, 0.0]));
    let wrist = sub(centre, scale(along, WRIST_BACK_M * hand_scale));
    let mut points: Vec<[f64; 3]> = tips.iter().map(|p| p.position_m).collect();
    points.push(add(wrist, scale(across, WRIST_HALF_WIDTH_M * hand_scale)));
    points.push(sub(wrist, scale(across, WRIST_HALF_WIDTH_M * hand_scale)));
    let mut outline = Vec::with_capacity(points.len());
    let mut depth = 0.0;
    for p in points {
        let c = camera_from_tracker.transform_point(p);
        if c[2] < 0.05 {
            return None;
        }
        depth += c[2];
        outline.push(pinhole.project(c)?);
    }
    let mean_depth = depth / outline.len() as f64;
    Some((outline, pinhole.fx * HAND_RADIUS_M * hand_scale / mean_depth))
}

/// What one exposure of an emulated camera or rig yields: one frame per view (or one
/// side-by-side frame), with what each view shows, left first.
#[derive(Clone, Debug)]
pub struct Exposure {
    /// The frames handed over (all with the same sequence and device time).
    pub frames: Vec<Frame>,
    /// What each view shows.
    pub truths: Vec<FrameTruth>,
}

/// How a rig in one thread hands over its two views.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RigLayout {
    /// Two frames, left then right (two cameras on a shared trigger).
    #[default]
    Separate,
    /// One frame twice as wide, left view in the left half (a USB stereo camera).
    SideBySide,
}

type Item = Exposure;

/// A running emulated camera; stops its thread on [`EmulatedCamera::stop`] or drop.
#[derive(Debug)]
pub struct EmulatedCamera {
    rx: FrameReceiver<Item>,
    stats: Arc<SharedStats>,
    worker: Worker,
    pinhole: Pinhole,
    camera_from_tracker: Isometry,
    start: Instant,
    timing: FrameTiming,
}

impl EmulatedCamera {
    /// Validates the config and starts the rendering thread.
    ///
    /// Errors: `InvalidInput` for a bad config (message from [`EmulatedCameraConfig::validate`]),
    /// or the OS error of spawning the thread.
    pub fn spawn(config: EmulatedCameraConfig) -> io::Result<EmulatedCamera> {
        Self::spawn_views(config, Vec::new(), RigLayout::Separate)
    }

    /// A stereo rig in one thread: both views of every exposure rendered and handed over
    /// together (see [`RigLayout`]). `config` is the left camera's (its pinhole is replaced
    /// by the rig's left one); the right is at `rig.right_from_left ∘ camera_from_tracker`.
    pub fn spawn_rig(
        config: EmulatedCameraConfig,
        rig: &StereoRig,
        layout: RigLayout,
    ) -> io::Result<EmulatedCamera> {
        let left = EmulatedCameraConfig { pinhole: rig.left.clone(), ..config };
        let right = EmulatedCameraConfig {
            pinhole: rig.right.clone(),
            camera_from_tracker: rig.right_from_left.compose(&left.camera_from_tracker),
            seed: left.seed ^ 0x5DEE_CE66,
            ..left.clone()
        };
        if layout == RigLayout::SideBySide
            && (left.pinhole.width, left.pinhole.height) != (right.pinhole.width, right.pinhole.height)
        {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "side-by-side views must have one size"));
        }
        Self::spawn_views(left, vec![right], layout)
    }

    fn spawn_views(
        config: EmulatedCameraConfig,
        more: Vec<EmulatedCameraConfig>,
        layout: RigLayout,
    ) -> io::Result<EmulatedCamera> {
        let invalid = |e| io::Error::new(io::ErrorKind::InvalidInput, e);
        let mut renderers = vec![SceneRenderer::new(&config).map_err(invalid)?];
        for c in &more {
            renderers.push(SceneRenderer::new(c).map_err(invalid)?);
        }
        let start = config.start.unwrap_or_else(Instant::now);
        let (tx, rx) = frame_queue(config.queue_capacity);
        let stats = Arc::new(SharedStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let clock = Clock::new(start, config.fps, config.clock_drift_ppm, config.device_clock_offset_ns);
        let producer = Producer {
            renderers,
            layout,
            timing: config.timing,
            truth: config.truth.clone(),
            seed: config.seed,
            tx,
            stats: stats.clone(),
            stop: stop.clone(),
            clock,
        };
        let worker = Worker::spawn(format!("camemu-{}", config.name), stop, move || producer.run())?;
        Ok(EmulatedCamera {
            rx,
            stats,
            worker,
            pinhole: config.pinhole,
            camera_from_tracker: config.camera_from_tracker,
            start,
            timing: config.timing,
        })
    }

    /// Next frame, waiting up to `timeout`; `None` on timeout or after the thread ended.
    /// (A rig's: its first frame.)
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Frame> {
        self.rx.recv_timeout(timeout).and_then(|e| e.frames.into_iter().next())
    }

    /// Next frame with what was drawn in it (a rig's: the first).
    pub fn recv_timeout_with_truth(&self, timeout: Duration) -> Option<(Frame, FrameTruth)> {
        let e = self.rx.recv_timeout(timeout)?;
        e.frames.into_iter().zip(e.truths).next()
    }

    /// Next exposure: every view's frame (a rig's two, or its side-by-side one).
    pub fn recv_exposure(&self, timeout: Duration) -> Option<Exposure> {
        self.rx.recv_timeout(timeout)
    }

    /// A queued frame, without waiting.
    pub fn try_recv(&self) -> Option<Frame> {
        self.rx.try_recv().and_then(|e| e.frames.into_iter().next())
    }

    /// Counters so far.
    pub fn stats(&self) -> CameraStats {
        self.stats.snapshot()
    }

    /// The camera's intrinsics.
    pub fn pinhole(&self) -> &Pinhole {
        &self.pinhole
    }

    /// The camera's pose.
    pub fn camera_from_tracker(&self) -> &Isometry {
        &self.camera_from_tracker
    }

    /// Exposure, read-out, hand-over and what the device times mark.
    pub fn timing(&self) -> FrameTiming {
        self.timing
    }

    /// The epoch of the motion model and the device clock.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Whether the rendering thread is still running.
    pub fn is_running(&self) -> bool {
        self.worker.is_running()
    }

    /// Stops and joins the thread (gives up after 2 s rather than deadlock).
    pub fn stop(mut self) {
        self.worker.shutdown();
    }
}

/// Two emulated cameras filming the same scene from the two poses of a [`StereoRig`].
///
/// Both share one epoch and frame schedule, so frames with the same `sequence` were
/// exposed at the same instant and carry the same `device_time_ns` (a hardware-synced
/// pair); each has its own thread, queue and drop counters.
#[derive(Debug)]
pub struct EmulatedStereo {
    /// The left (reference) camera; `config.camera_from_tracker` is its pose.
    pub left: EmulatedCamera,
    /// The right camera, at `rig.right_from_left ∘ camera_from_tracker`.
    pub right: EmulatedCamera,
    /// The rig.
    pub rig: StereoRig,
}

impl EmulatedStereo {
    /// Spawns both cameras; `config.pinhole` is replaced by the rig's cameras, and the
    /// names get `-l` / `-r` suffixes.
    pub fn spawn(config: EmulatedCameraConfig, rig: StereoRig) -> io::Result<EmulatedStereo> {
        let start = config.start.unwrap_or_else(Instant::now);
        let left_cfg = EmulatedCameraConfig {
            name: format!("{}-l", config.name),
            pinhole: rig.left.clone(),
            start: Some(start),
            ..config.clone()
        };
        let right_cfg = EmulatedCameraConfig {
            name: format!("{}-r", config.name),
            pinhole: rig.right.clone(),
            camera_from_tracker: rig.right_from_left.compose(&config.camera_from_tracker),
            start: Some(start),
            seed: config.seed ^ 0x5DEE_CE66,
            ..config
        };
        let left = EmulatedCamera::spawn(left_cfg)?;
        let right = EmulatedCamera::spawn(right_cfg)?;
        Ok(EmulatedStereo { left, right, rig })
    }

    /// Stops both cameras.
    pub fn stop(self) {
        self.left.stop();
        self.right.stop();
    }
}

/// Frame schedule and device clock of one emulated camera.
#[derive(Clone, Copy, Debug)]
struct Clock {
    start: Instant,
    /// Host nanoseconds between frames.
    host_period_ns: f64,
    /// Device nanoseconds between frames.
    device_period_ns: f64,
    offset_ns: u64,
}

impl Clock {
    fn new(start: Instant, fps: f64, drift_ppm: f64, offset_ns: u64) -> Clock {
        let speed = (1.0 + drift_ppm * 1e-6).max(0.5);
        Clock { start, host_period_ns: 1e9 / (fps * speed), device_period_ns: 1e9 / fps, offset_ns }
    }

    fn due(&self, n: u64) -> Instant {
        self.start + Duration::from_nanos((n as f64 * self.host_period_ns).round() as u64)
    }

    fn device_ns(&self, n: u64) -> u64 {
        self.offset_ns.saturating_add((n as f64 * self.device_period_ns).round() as u64)
    }

    fn period(&self) -> Duration {
        Duration::from_nanos(self.host_period_ns.round() as u64)
    }

    /// First frame index not earlier than `now`.
    fn first_index(&self, now: Instant) -> u64 {
        let since = now.saturating_duration_since(self.start).as_nanos() as f64;
        (since / self.host_period_ns).ceil() as u64
    }
}

/// The rendering thread's state.
struct Producer {
    /// One per view, left first.
    renderers: Vec<SceneRenderer>,
    layout: RigLayout,
    timing: FrameTiming,
    truth: Option<TruthLog>,
    seed: u64,
    tx: FrameSender<Item>,
    stats: Arc<SharedStats>,
    stop: Arc<AtomicBool>,
    clock: Clock,
}

/// A rendered exposure waiting for its hand-over instant.
struct Ready {
    item: Item,
    hand_over: Instant,
    busy: Duration,
}

/// Exposures rendered ahead of their hand-over at most: a render that takes longer than
/// a frame period now and then (a loaded host) then does not make frames late, as it
/// would not make a real camera's.
const RENDER_AHEAD: usize = 3;

impl Producer {
    /// Renders exposures ahead (up to [`RENDER_AHEAD`]) and hands each over once its
    /// exposure and read-out are over (`due(n) + timing.delay() + jitter`): like a real
    /// camera, a frame is not available before it exists, and it shows the scene at its
    /// mid-exposure `due(n)`. (Rendering at the due time and delivering after the render
    /// instead would add the render-and-encode time, which no camera model knows.)
    fn run(mut self) {
        let period = self.clock.period();
        // A frame later than this is skipped, not rendered: a burst of stale frames
        // helps nobody and a real sensor does not wait for the host either.
        let max_lag = (period * 2).max(Duration::from_millis(50));
        let mut next = self.clock.first_index(Instant::now());
        let mut ready: std::collections::VecDeque<(u64, Ready)> = std::collections::VecDeque::new();
        while !self.stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            if let Some((n, r)) = ready.front() {
                if r.hand_over <= now {
                    let n = *n;
                    let Some((_, r)) = ready.pop_front() else { continue };
                    if !self.deliver(n, r) {
                        break;
                    }
                    continue;
                }
            }
            if ready.len() < RENDER_AHEAD {
                let due = self.clock.due(next);
                let hand_over = due + self.timing.delay() + self.timing.jitter_of(self.seed, next);
                if now > hand_over && now - hand_over > max_lag {
                    let late = now - hand_over;
                    let behind = (late.as_nanos() as f64 / self.clock.host_period_ns).floor().max(1.0) as u64;
                    self.stats.skipped(behind);
                    next += behind;
                    continue;
                }
                let began = Instant::now();
                match self.render(next, due) {
                    Ok(item) => ready.push_back((next, Ready { item, hand_over, busy: began.elapsed() })),
                    Err(_) => self.stats.error(),
                }
                next += 1;
                continue;
            }
            if let Some((_, r)) = ready.front() {
                std::thread::park_timeout(r.hand_over.saturating_duration_since(now).min(IDLE_WAIT));
            }
        }
    }

    /// Hands exposure `n` over (or counts it dropped); false once the consumer is gone.
    fn deliver(&mut self, n: u64, r: Ready) -> bool {
        if !self.tx.has_room() {
            self.stats.dropped();
            return true;
        }
        let bytes = r.item.frames.iter().map(|f| f.data.len()).sum();
        if let (Some(log), Some(f)) = (&self.truth, r.item.frames.first()) {
            log.record(u64::from(f.sequence), self.clock.due(n));
        }
        match self.tx.offer(r.item) {
            Offer::Sent => self.stats.delivered(bytes, r.busy),
            Offer::Full => self.stats.dropped(),
            Offer::Closed => return false,
        }
        true
    }

    /// Renders every view of exposure `n`, centred on `due`.
    fn render(&mut self, n: u64, due: Instant) -> Result<Item, CameraDeviceError> {
        let motion_t = due.saturating_duration_since(self.clock.start).as_secs_f64();
        let sequence = (n % (1u64 << 32)) as u32;
        let mid = i64::try_from(self.clock.device_ns(n)).unwrap_or(i64::MAX);
        let device_time_ns =
            u64::try_from(mid.saturating_add(self.timing.stamp_offset_ns()).max(0)).unwrap_or(0);
        match self.layout {
            RigLayout::Separate => {
                let mut frames = Vec::with_capacity(self.renderers.len());
                let mut truths = Vec::with_capacity(self.renderers.len());
                for r in &mut self.renderers {
                    let (frame, truth) = r.render(sequence, device_time_ns, motion_t)?;
                    frames.push(frame);
                    truths.push(truth);
                }
                Ok(Exposure { frames, truths })
            }
            RigLayout::SideBySide => {
                let Some(first) = self.renderers.first() else {
                    return Err(CameraDeviceError::InvalidConfig("a rig without views".into()));
                };
                let cfg = first.config();
                let (w, h, views) =
                    (cfg.pinhole.width as usize, cfg.pinhole.height as usize, self.renderers.len());
                let (format, quality) = (cfg.format, cfg.jpeg_quality);
                let row = w * 3;
                let mut rgb = vec![0u8; row * views * h];
                let mut truths = Vec::with_capacity(views);
                for (k, r) in self.renderers.iter_mut().enumerate() {
                    let (view, truth) = r.render_view(sequence, motion_t);
                    for (y, line) in view.chunks_exact(row).enumerate() {
                        let at = y * row * views + k * row;
                        rgb[at..at + row].copy_from_slice(line);
                    }
                    truths.push(truth);
                }
                let (width, height) = ((w * views) as u32, h as u32);
                let data = match format {
                    PixelFormat::Mjpeg => encode_jpeg_rgb(&rgb, width, height, quality)?,
                    PixelFormat::Rgb8 => rgb,
                    PixelFormat::Yuyv => rgb_to_yuyv(&rgb, width, height)?,
                };
                let frame = Frame { width, height, format, data, sequence, device_time_ns };
                Ok(Exposure { frames: vec![frame], truths })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_schedule_and_device_time() {
        let start = Instant::now();
        let c = Clock::new(start, 30.0, 100.0, 5_000);
        assert_eq!(c.device_ns(0), 5_000);
        assert_eq!(c.device_ns(3), 5_000 + 100_000_000);
        // A fast device clock makes host periods slightly shorter.
        let host = c.due(30).duration_since(start).as_secs_f64();
        assert!((host - 1.0 / 1.0001).abs() < 1e-6, "{host}");
        assert_eq!(c.first_index(start), 0);
        assert_eq!(c.first_index(start + Duration::from_millis(40)), 2);
    }

    #[test]
    fn renderer_is_deterministic_and_validates() {
        let cfg = EmulatedCameraConfig { format: PixelFormat::Rgb8, ..EmulatedCameraConfig::default() };
        let mut a = SceneRenderer::new(&cfg).unwrap();
        let mut b = SceneRenderer::new(&cfg).unwrap();
        for k in 0..3 {
            let t = 1.5 + f64::from(k) * 0.5;
            assert_eq!(a.render(k, 0, t).unwrap(), b.render(k, 0, t).unwrap());
        }
        let bad = EmulatedCameraConfig { fps: 0.0, ..EmulatedCameraConfig::default() };
        let msg = SceneRenderer::new(&bad).unwrap_err().to_string();
        assert!(msg.contains("fps 0"), "{msg}");
        let wrong_bg = EmulatedCameraConfig {
            backgrounds: vec![Frame {
                width: 2,
                height: 2,
                format: PixelFormat::Rgb8,
                data: vec![0; 12],
                sequence: 0,
                device_time_ns: 0,
            }],
            ..EmulatedCameraConfig::default()
        };
        let msg = wrong_bg.validate().unwrap_err().to_string();
        assert!(msg.contains("2x2") && msg.contains("640x480"), "{msg}");
    }

    #[test]
    fn hand_blob_is_skin_coloured_at_the_fingertips() {
        let cfg = EmulatedCameraConfig {
            format: PixelFormat::Rgb8,
            noise_amplitude: 0,
            marker_roles: Vec::new(),
            hand_style: HandStyle::Blob,
            ..EmulatedCameraConfig::default()
        };
        let mut r = SceneRenderer::new(&cfg).unwrap();
        let (frame, truth) = r.render(0, 0, 0.5).unwrap();
        for role in ["index", "middle", "ring"] {
            let px = truth.pixel_of(role).unwrap();
            let (x, y) = (px[0].round() as usize, px[1].round() as usize);
            let i = (y * 640 + x) * 3;
            assert_eq!(&frame.data[i..i + 3], &SKIN_RGB, "{role} at {px:?}");
        }
        let off = EmulatedCameraConfig { draw_hand: false, ..cfg };
        let (plain, none) = SceneRenderer::new(&off).unwrap().render(0, 0, 0.5).unwrap();
        assert_ne!(plain.data, frame.data);
        assert_eq!(none.hand, None);
    }

    #[test]
    fn the_articulated_hand_closes_with_the_grip_and_says_so() {
        let cfg = EmulatedCameraConfig {
            format: PixelFormat::Rgb8,
            noise_amplitude: 0,
            marker_roles: Vec::new(),
            motion: MotionConfig { alternate_approach: true, ..MotionConfig::default() },
            ..EmulatedCameraConfig::default()
        };
        let mut r = SceneRenderer::new(&cfg).unwrap();
        let mut seen_open = [false; 2];
        let mut seen_closed = [false; 2];
        for k in 0..300 {
            let t = f64::from(k) / 30.0;
            let (frame, truth) = r.render(k, 0, t).unwrap();
            let hand = truth.hand.expect("hand drawn");
            assert_eq!(hand.in_view, hand.bbox.is_some());
            for (f, flexed) in hand.flexion.iter().zip(hand.flexed) {
                assert_eq!(flexed, *f > FLEXED_ABOVE);
            }
            let Some([x0, y0, x1, y1]) = hand.bbox else { continue };
            assert!(x0 <= x1 && y0 <= y1 && x1 < 640 && y1 < 480);
            // The box holds a hand's worth of skin.
            let skin = (y0..=y1)
                .flat_map(|y| (x0..=x1).map(move |x| ((y * 640 + x) * 3) as usize))
                .filter(|&i| frame.data[i] > 150 && frame.data[i] > frame.data[i + 2] + 40)
                .count();
            assert!(skin > 1000, "t {t}: {skin} skin pixels in {:?}", hand.bbox);
            let a = usize::from(hand.approach == Approach::Side);
            if hand.open {
                seen_open[a] = true;
            } else {
                seen_closed[a] = true;
            }
        }
        assert_eq!((seen_open, seen_closed), ([true; 2], [true; 2]), "both states in both approaches");
    }

    #[test]
    fn hand_over_delay_jitter_and_stamp_offsets() {
        let t = FrameTiming { jitter: Duration::from_micros(500), ..FrameTiming::default() };
        assert_eq!(t.delay(), Duration::from_millis(35));
        let jitters: Vec<Duration> = (0..1000).map(|n| t.jitter_of(1, n)).collect();
        assert!(jitters.iter().all(|j| *j <= Duration::from_micros(500)));
        let mean = jitters.iter().sum::<Duration>() / 1000;
        assert!((200..300).contains(&mean.as_micros()), "mean jitter {mean:?}");
        assert_eq!(t.jitter_of(1, 5), t.jitter_of(1, 5));
        let extra = FrameTiming { latency: false, extra_delay: Duration::from_millis(12), ..t };
        assert_eq!(extra.delay(), Duration::from_millis(12));
        // The offsets invert what the host's TimestampRef::mid_exposure_ns does.
        for timestamp in [TimestampRef::MidExposure, TimestampRef::StartOfExposure, TimestampRef::EndOfFrame]
        {
            let t = FrameTiming { timestamp, ..t };
            let stamped = 1_000_000_000 + t.stamp_offset_ns();
            assert_eq!(
                timestamp.mid_exposure_ns(stamped, 10_000_000, 30_000_000),
                1_000_000_000,
                "{timestamp:?}"
            );
        }
        let long = EmulatedCameraConfig {
            timing: FrameTiming { exposure: Duration::from_millis(40), ..FrameTiming::default() },
            ..EmulatedCameraConfig::default()
        };
        assert!(long.validate().unwrap_err().to_string().contains("frame period"));
    }
}
