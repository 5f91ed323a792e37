//! Open or closed hand on the box's own sessions, learnt and scored against the emulated
//! cameras' truth (`/<camera>/hand_truth`, `graspdb_msgs/msg/HandTruth`): `graspdb train
//! hand-state` and `graspdb eval hand-state`.
//!
//! Each session is read in three streaming passes: (1) the hand truth, the cameras'
//! `camera_info` (which view is the right one) and the glove; (2) up to
//! [`BackgroundParams::max_frames`] frames per camera spread over the session, for its
//! background ([`scene::BackgroundBuilder`]), each with the box its hand may cover left out;
//! (3) every N-th frame: the hand mask (differs from the background and skin-like), the region
//! where the hand is ([`scene::guided_region`]), and its shape through a posture model with the
//! classes `open` / `closed` (IDSC features, one SVM, the existing posture model and store).
//!
//! Where the hand is comes from the tracker when the session had a tracker_camera calibration
//! in force (its fingertip stations projected into the camera, the box grown by 10 cm at the
//! hand's depth), otherwise from the truth's bounding box; the evaluation says which. The
//! baseline in the same run is the skin-only pipeline (skin rule, largest region of the whole
//! frame) with the same model. The glove's flexures give a second reference: closed when their
//! mean is above a threshold.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Serialize;

use super::{
    decode_frame_parts, load_posture, save_posture, InputMode, PostureWorkflowError, StoredPostureModel,
    IMAGE_TYPE,
};
use crate::archive::read::{try_for_each_message, ReadError};
use crate::archive::trajectory::read_trajectory;
use crate::catalog::{Catalog, CatalogError};
use crate::encoding::{CameraInfo, GloveSample, HandTruth};
use crate::paths::DataDir;
use crate::public_data::images::{self, Foreground};
use crate::recognition::posture::draw::{draw_polygon, draw_text, tint_mask};
use crate::recognition::posture::scene::{
    guided_region, hand_mask, Background, BackgroundBuilder, BackgroundParams, HandSegmentParams, PixelBox,
    SkinRule,
};
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::skin::{region_from_mask, skin_mask, HandRegion};
use crate::recognition::posture::{Mask, PostureError, PostureModel, PostureParams, RgbPixels};
use crate::workflows::projection::{calibration_in_force, CameraGeometry};

/// ROS type of the emulated cameras' hand truth.
pub const HAND_TRUTH_TYPE: &str = "graspdb_msgs/msg/HandTruth";
const CAMERA_INFO_TYPE: &str = "sensor_msgs/msg/CameraInfo";
const GLOVE_TYPE: &str = "graspdb_msgs/msg/GloveSample";
/// The two classes, in model order.
pub const CLASSES: [&str; 2] = ["open", "closed"];
/// Default glove threshold: closed when the mean flexure is above it (the emulator's
/// flexion threshold; an uncalibrated glove reads about 0.2 open and 0.8 closed).
pub const GLOVE_THRESHOLD: f64 = 0.5;
/// The truth's box is grown by this many pixels to be sure to cover the hand.
const TRUTH_BOX_MARGIN_PX: usize = 6;
/// From the fingertips back to the knuckles and to the wrist, metres: the middle finger and
/// the palm of an adult hand (9.4 and 8.5 cm), with a centimetre to spare for a large hand.
/// Measured against 24 cm back and a 4 cm pad (`recognize posture` on a 60 s session, a
/// model trained on another, every frame): 99.36 % with these, 98.75 % with those.
const KNUCKLES_M: f64 = 0.10;
const WRIST_M: f64 = 0.19;
/// Half the palm's width (7 cm) and a little.
const PALM_HALF_WIDTH_M: f64 = 0.045;
/// Around the projected outline: the hand's thickness, flexed fingers and the calibration.
const HAND_PAD_M: f64 = 0.03;
/// Fingertip roles of the tracker.
const FINGERTIPS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

/// Errors of hand-state training and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum HandStateError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Posture(#[from] PostureWorkflowError),
    #[error("session {session}: no hand truth ({HAND_TRUTH_TYPE}); only emulated cameras record it")]
    NoTruth { session: String },
    #[error("session {session}: no frame of {topics} has a hand truth")]
    NoFrames { session: String, topics: String },
    #[error("no usable training frame in {sessions} session(s)")]
    NoSamples { sessions: usize },
    #[error("training failed")]
    Training(#[source] PostureError),
    #[error("session images")]
    Images(#[source] PostureError),
    #[error("model {id} has classes {classes:?}, not open/closed")]
    NotHandState { id: i64, classes: Vec<String> },
    #[error("cannot read {}", path.display())]
    Read {
        #[source]
        source: ReadError,
        path: PathBuf,
    },
    #[error("cannot read the tracker of {}: {message}", path.display())]
    Tracker { message: String, path: PathBuf },
    #[error("calibration {id}: {message}")]
    Calibration { id: i64, message: String },
    #[error("cannot write {}", path.display())]
    Write {
        #[source]
        source: std::io::Error,
        path: PathBuf,
    },
    #[error(transparent)]
    Overlay(#[from] crate::public_data::DatasetError),
}

impl crate::workflows::CatalogCause for HandStateError {
    fn into_catalog(self) -> Result<CatalogError, Self> {
        match self {
            Self::Catalog(e) | Self::Posture(PostureWorkflowError::Catalog(e)) => Ok(e),
            e => Err(e),
        }
    }
}

type Result<T, E = HandStateError> = std::result::Result<T, E>;

/// Settings shared by training and evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct HandStateOptions {
    /// Every N-th frame of each camera (≥ 1).
    pub every: usize,
    /// Camera devices (`/camera_left`) or image topics to use; empty: every camera with truth.
    pub cameras: Vec<String>,
    pub segment: HandSegmentParams,
    pub background: BackgroundParams,
    /// Overrides the guide's own keep-out margin ([`Guide::keep_out_margin`]) when given.
    pub keep_out_margin: Option<f64>,
}

/// The settings a `scene` model was trained with (stored in its [`InputMode`]).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSettings {
    pub segment: HandSegmentParams,
    pub background: BackgroundParams,
    /// `None`: the guide's own ([`Guide::keep_out_margin`]).
    pub keep_out_margin: Option<f64>,
}

impl SceneSettings {
    pub fn of(opts: &HandStateOptions) -> Self {
        SceneSettings {
            segment: opts.segment.clone(),
            background: opts.background.clone(),
            keep_out_margin: opts.keep_out_margin,
        }
    }

    /// `opts` with these settings (frame selection and cameras kept).
    pub fn apply(&self, opts: &HandStateOptions) -> HandStateOptions {
        HandStateOptions {
            segment: self.segment.clone(),
            background: self.background.clone(),
            keep_out_margin: self.keep_out_margin,
            ..opts.clone()
        }
    }
}

impl Default for HandStateOptions {
    fn default() -> Self {
        HandStateOptions {
            every: 3,
            cameras: Vec::new(),
            segment: HandSegmentParams::default(),
            background: BackgroundParams::default(),
            keep_out_margin: None,
        }
    }
}

/// Where each frame's hand is looked for.
enum Guide {
    /// The tracker's fingertips through a calibration, per camera device.
    Tracker { calibration: i64, tracker: Tracker, cameras: HashMap<String, CameraProjection> },
    /// The truth's bounding box (evaluation only: recognition never reads the truth).
    Truth,
    /// Nothing says where the hand is (recognition on a session without a calibration in
    /// force): the background is the plain median of the sampled frames and the hand is the
    /// largest region that differs from it.
    Unguided,
}

struct CameraProjection {
    camera: crate::calibration::PinholeCamera,
    from_tracker: crate::calibration::rigid::RigidTransform,
}

/// The tracker's fingertip positions over the session.
struct Tracker {
    stamps_ns: Vec<u64>,
    tips: Vec<[[f64; 3]; 5]>,
}

impl Tracker {
    fn at(&self, stamp_ns: u64) -> Option<&[[f64; 3]; 5]> {
        let k = self.stamps_ns.partition_point(|&s| s < stamp_ns);
        let best = match (k.checked_sub(1), self.stamps_ns.get(k)) {
            (Some(a), Some(&b)) if stamp_ns - self.stamps_ns[a] > b - stamp_ns => k,
            (Some(a), _) => a,
            (None, Some(_)) => k,
            (None, None) => return None,
        };
        self.tips.get(best)
    }
}

impl Guide {
    /// How far each sampled frame's hand box is grown before the background leaves it out,
    /// as a share of its larger side. The truth's box is tight around the drawn hand: 0.25
    /// ([`BackgroundParams::keep_out_margin`]'s measurement). The tracker's box is padded by
    /// [`HAND_PAD_M`] already, and grown further it covers the spot where the hand rests in
    /// nearly every frame, so the fallback median keeps the hand there: 0 (measured on a 60 s
    /// session, every 10th frame, trained on another, with an outline 24 cm back and a 4 cm pad
    /// and a background of 48 frames, as they were then: 96.7 % with 0, 90.6 % with 0.1,
    /// 84.8 % with 0.25).
    fn keep_out_margin(&self) -> f64 {
        match self {
            Guide::Tracker { .. } => 0.0,
            Guide::Truth | Guide::Unguided => BackgroundParams::default().keep_out_margin,
        }
    }

    fn describe(&self) -> String {
        match self {
            Guide::Tracker { calibration, .. } => {
                format!("tracker fingertips through calibration {calibration}")
            }
            Guide::Truth => "truth bounding box (no tracker_camera calibration in force)".into(),
            Guide::Unguided => "none (no tracker_camera calibration in force): the largest region \
                                differing from a plain median background"
                .into(),
        }
    }

    /// The box the hand is in, in a frame of `device` at `stamp_ns`.
    fn hand_box(
        &self,
        device: &str,
        stamp_ns: u64,
        truth: Option<&HandTruth>,
        width: usize,
        height: usize,
    ) -> Option<PixelBox> {
        match self {
            Guide::Unguided => None,
            Guide::Truth => truth?.bbox().map(|[x0, y0, x1, y1]| {
                let m = TRUTH_BOX_MARGIN_PX;
                let b = [x0 as usize, y0 as usize, x1 as usize, y1 as usize];
                [
                    b[0].saturating_sub(m),
                    b[1].saturating_sub(m),
                    (b[2] + m).min(width - 1),
                    (b[3] + m).min(height - 1),
                ]
            }),
            Guide::Tracker { tracker, cameras, .. } => {
                let cam = cameras.get(device)?;
                let outline = hand_outline(tracker.at(stamp_ns)?);
                let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
                let mut depth = 0.0;
                for p in &outline {
                    let c = cam.from_tracker.apply(p);
                    let uv = cam.camera.project(&c).ok()?;
                    depth += c.z / outline.len() as f64;
                    b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
                }
                let pad = cam.camera.fx * HAND_PAD_M / depth.max(0.05);
                let (x0, y0) = ((b[0] - pad).floor().max(0.0), (b[1] - pad).floor().max(0.0));
                let (x1, y1) = (
                    (b[2] + pad).ceil().min(width as f64 - 1.0),
                    (b[3] + pad).ceil().min(height as f64 - 1.0),
                );
                (x0 <= x1 && y0 <= y1).then_some([x0 as usize, y0 as usize, x1 as usize, y1 as usize])
            }
        }
    }
}

/// Points that outline a hand, in the tracker frame, from its five fingertips (thumb first):
/// the tips, and where the knuckles and the wrist lie. The tracker gives positions only; the
/// way back to the wrist is the thumb's side of the line through the index and little tips,
/// away from the fingers (the thumb's tip sits about 4 cm behind the others, along the hand),
/// and the knuckles and the wrist are [`KNUCKLES_M`] and [`WRIST_M`] back, each
/// [`PALM_HALF_WIDTH_M`] to either side. When the tips are degenerate (all on one line),
/// every point within [`WRIST_M`] of them is the hand's (a cube around them).
fn hand_outline(tips: &[[f64; 3]; 5]) -> Vec<Vector3<f64>> {
    let tips: Vec<Vector3<f64>> = tips.iter().map(|p| Vector3::from(*p)).collect();
    let fingers = (tips[1] + tips[2] + tips[3] + tips[4]) / 4.0;
    let across = tips[4] - tips[1];
    let back =
        (tips[0] - fingers) - across * ((tips[0] - fingers).dot(&across) / across.norm_squared().max(1e-12));
    let mut out = tips.clone();
    if across.norm() < 1e-3 || back.norm() < 1e-3 || !back.iter().chain(across.iter()).all(|v| v.is_finite())
    {
        for k in 0..8 {
            let corner = Vector3::new(
                if k & 1 == 0 { -WRIST_M } else { WRIST_M },
                if k & 2 == 0 { -WRIST_M } else { WRIST_M },
                if k & 4 == 0 { -WRIST_M } else { WRIST_M },
            );
            out.push(fingers + corner);
        }
        return out;
    }
    let (back, side) = (back.normalize(), across.normalize());
    for along in [KNUCKLES_M, WRIST_M] {
        for s in [-PALM_HALF_WIDTH_M, PALM_HALF_WIDTH_M] {
            out.push(fingers + back * along + side * s);
        }
    }
    out
}

/// What the first pass found in a session file.
struct Scan {
    /// Per camera device: hand truth by image stamp.
    truth: BTreeMap<String, HashMap<u64, HandTruth>>,
    /// Per camera device: frames in the file.
    frames: BTreeMap<String, usize>,
    /// Camera devices whose `camera_info` says they are the right of a pair.
    right: Vec<String>,
    /// Glove samples: stamp and mean flexure, in stamp order.
    glove: Vec<(u64, f64)>,
}

fn device_of(topic: &str) -> &str {
    topic.rsplit_once('/').map_or(topic, |(d, _)| d)
}

fn scan(path: &Path) -> Result<Scan> {
    let mut s =
        Scan { truth: BTreeMap::new(), frames: BTreeMap::new(), right: Vec::new(), glove: Vec::new() };
    try_for_each_message(
        path,
        |_, schema| [HAND_TRUTH_TYPE, CAMERA_INFO_TYPE, GLOVE_TYPE, IMAGE_TYPE].contains(&schema),
        |m| {
            let device = device_of(m.topic).to_string();
            match m.schema {
                IMAGE_TYPE => *s.frames.entry(device).or_insert(0) += 1,
                HAND_TRUTH_TYPE => {
                    if let Ok(t) = HandTruth::decode(m.data) {
                        s.truth.entry(device).or_default().insert(t.header.stamp.as_nanos(), t);
                    }
                }
                CAMERA_INFO_TYPE => {
                    if !s.right.contains(&device) {
                        if let Ok(info) = CameraInfo::decode(m.data) {
                            if info.calibration.p[3] < 0.0 {
                                s.right.push(device);
                            }
                        }
                    }
                }
                _ => {
                    if let Ok(g) = GloveSample::decode(m.data) {
                        s.glove.push((g.header.stamp.as_nanos(), g.flexure.iter().sum::<f64>() / 5.0));
                    }
                }
            }
            ControlFlow::Continue(())
        },
    )
    .map_err(|source| HandStateError::Read { source, path: path.to_path_buf() })?;
    s.glove.sort_by_key(|g| g.0);
    Ok(s)
}

/// The tracker guide when the session had a tracker_camera calibration in force and its
/// tracker has the five fingertips; otherwise `fallback`.
fn guide_for(
    catalog: &Catalog,
    session: &str,
    path: &Path,
    devices: &[String],
    right: &[String],
    fallback: Guide,
) -> Result<Guide> {
    let Some(calibration) = calibration_in_force(catalog, session)? else { return Ok(fallback) };
    let geometry = CameraGeometry::of(&calibration)
        .map_err(|message| HandStateError::Calibration { id: calibration.id, message })?;
    let traj = read_trajectory(path, None)
        .map_err(|e| HandStateError::Tracker { message: e.to_string(), path: path.to_path_buf() })?;
    let roles: Vec<&Vec<[f64; 3]>> =
        FINGERTIPS.iter().filter_map(|r| traj.trajectory.roles.get(*r)).collect();
    if roles.len() != FINGERTIPS.len() {
        return Ok(fallback);
    }
    let n = traj.trajectory.t_s.len();
    let stamps_ns = traj.trajectory.t_s.iter().map(|s| traj.t0_ns + (s * 1e9).round() as u64).collect();
    let tips =
        (0..n).map(|i| std::array::from_fn(|k| roles[k].get(i).copied().unwrap_or_default())).collect();
    let cameras = devices
        .iter()
        .map(|device| {
            let (camera, from_tracker) = geometry.camera(right.contains(device));
            (device.clone(), CameraProjection { camera, from_tracker })
        })
        .collect();
    Ok(Guide::Tracker { calibration: calibration.id, tracker: Tracker { stamps_ns, tips }, cameras })
}

/// The devices to use: those with truth, filtered by `cameras`.
fn devices(scan: &Scan, cameras: &[String]) -> Vec<String> {
    scan.truth
        .keys()
        .filter(|d| cameras.is_empty() || cameras.iter().any(|c| c == *d || device_of(c) == d.as_str()))
        .cloned()
        .collect()
}

/// One frame of pass 3, segmented.
struct Segmented<'a> {
    device: &'a str,
    stamp_ns: u64,
    sequence: u32,
    truth: &'a HandTruth,
    frame: RgbPixels,
    guide: Option<PixelBox>,
    region: std::result::Result<HandRegion, PostureError>,
}

/// A session prepared for pass 3: its truth, backgrounds and guide.
struct Prepared {
    path: PathBuf,
    scan: Scan,
    devices: Vec<String>,
    guide: Guide,
    backgrounds: BTreeMap<String, Background>,
}

fn prepare(data: &DataDir, catalog: &Catalog, session: &str, opts: &HandStateOptions) -> Result<Prepared> {
    let row = catalog.session(session)?;
    let path = data.resolve(&row.mcap_path);
    let scan = scan(&path)?;
    if scan.truth.is_empty() {
        return Err(HandStateError::NoTruth { session: session.to_string() });
    }
    let devices = devices(&scan, &opts.cameras);
    if devices.is_empty() {
        return Err(HandStateError::NoFrames {
            session: session.to_string(),
            topics: opts.cameras.join(", "),
        });
    }
    let guide = guide_for(catalog, session, &path, &devices, &scan.right, Guide::Truth)?;
    let backgrounds = backgrounds(&path, &scan, &devices, &guide, &background_params(opts, &guide))?;
    Ok(Prepared { path, scan, devices, guide, backgrounds })
}

fn background_params(opts: &HandStateOptions, guide: &Guide) -> BackgroundParams {
    BackgroundParams {
        keep_out_margin: opts.keep_out_margin.unwrap_or_else(|| guide.keep_out_margin()),
        ..opts.background.clone()
    }
}

/// Pass 2: up to `params.max_frames` frames spread over the session per device, each with the
/// box its hand may cover (from `guide`) left out, into each device's background.
fn backgrounds(
    path: &Path,
    scan: &Scan,
    devices: &[String],
    guide: &Guide,
    params: &BackgroundParams,
) -> Result<BTreeMap<String, Background>> {
    let mut builders: BTreeMap<String, (BackgroundBuilder, usize)> = BTreeMap::new();
    let mut failure = None;
    try_for_each_message(
        path,
        |topic, schema| schema == IMAGE_TYPE && devices.iter().any(|d| d == device_of(topic)),
        |m| {
            let device = device_of(m.topic);
            let Ok((header, Ok(frame))) = decode_frame_parts(m.data) else {
                return ControlFlow::Continue(());
            };
            let n = scan.frames.get(device).copied().unwrap_or(0);
            let stride = (n / params.max_frames.max(1)).max(1);
            let (builder, seen) = builders
                .entry(device.to_string())
                .or_insert_with(|| (BackgroundBuilder::new(frame.width, frame.height, params.clone()), 0));
            *seen += 1;
            if !(*seen - 1).is_multiple_of(stride) || !builder.wants_more() {
                return ControlFlow::Continue(());
            }
            let stamp = header.stamp.as_nanos();
            let truth = scan.truth.get(device).and_then(|t| t.get(&stamp));
            let keep_out = guide.hand_box(device, stamp, truth, frame.width, frame.height);
            if let Err(e) = builder.add(&frame, keep_out) {
                failure = Some(e);
                return ControlFlow::Break(());
            }
            ControlFlow::Continue(())
        },
    )
    .map_err(|source| HandStateError::Read { source, path: path.to_path_buf() })?;
    if let Some(e) = failure {
        return Err(HandStateError::Images(e));
    }
    let mut out = BTreeMap::new();
    for (device, (b, _)) in builders {
        out.insert(device, b.build().map_err(HandStateError::Images)?);
    }
    Ok(out)
}

/// The session-level half of `scene` segmentation for `recognize posture` and the `posture`
/// job: each camera's background and where the hand is, from the session alone (the tracker
/// through the calibration in force; never the emulator's truth).
pub struct SessionScene {
    guide: Guide,
    backgrounds: BTreeMap<String, Background>,
    segment: HandSegmentParams,
}

impl std::fmt::Debug for SessionScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionScene")
            .field("guide", &self.guide.describe())
            .field("backgrounds", &self.backgrounds.keys().collect::<Vec<_>>())
            .finish()
    }
}

/// What [`SessionScene`] found, for a recognition's result.
#[derive(Debug, Clone, Serialize)]
pub struct SceneSummary {
    pub guide: String,
    /// Per camera: frames in the background and pixels never clear of the hand.
    pub backgrounds: BTreeMap<String, [usize; 2]>,
}

impl SessionScene {
    /// Reads session `session` (file `path`) twice: the cameras' `camera_info` and frame
    /// counts, then each camera's background; `topics` are its image topics (empty: all).
    pub fn prepare(
        catalog: &Catalog,
        session: &str,
        path: &Path,
        topics: &[String],
        opts: &HandStateOptions,
    ) -> Result<Self> {
        let scan = scan(path)?;
        let devices: Vec<String> = scan
            .frames
            .keys()
            .filter(|d| topics.is_empty() || topics.iter().any(|t| device_of(t) == d.as_str()))
            .cloned()
            .collect();
        let guide = guide_for(catalog, session, path, &devices, &scan.right, Guide::Unguided)?;
        if matches!(guide, Guide::Unguided) {
            tracing::warn!(
                session,
                "no tracker_camera calibration was in force: the hand is the largest region that \
                 differs from a plain median background, which keeps the hand where it rests \
                 (76.8 % against 99.4 % with a calibration on the README's 60 s sessions)"
            );
        }
        let backgrounds = backgrounds(path, &scan, &devices, &guide, &background_params(opts, &guide))?;
        Ok(SessionScene { guide, backgrounds, segment: opts.segment.clone() })
    }

    pub fn summary(&self) -> SceneSummary {
        SceneSummary {
            guide: self.guide.describe(),
            backgrounds: self.backgrounds.iter().map(|(d, b)| (d.clone(), [b.frames, b.uncovered])).collect(),
        }
    }

    /// The hand region of a frame of image topic `topic` stamped `stamp_ns`.
    pub fn region(&self, topic: &str, stamp_ns: u64, frame: &RgbPixels) -> Result<HandRegion, PostureError> {
        let device = device_of(topic);
        let bg = self.backgrounds.get(device).ok_or_else(|| {
            PostureError::InvalidParam(format!("no background of {device}: none of its frames decoded"))
        })?;
        let mask = hand_mask(frame, bg, &self.segment)?;
        match (&self.guide, self.guide.hand_box(device, stamp_ns, None, frame.width, frame.height)) {
            (Guide::Unguided, _) => guided_region(&mask, None, &self.segment),
            (_, Some(g)) => guided_region(&mask, Some(g), &self.segment),
            (_, None) => {
                Err(PostureError::NotInView(format!("the tracker's fingertips project outside {device}")))
            }
        }
    }
}

/// Pass 3: every `every`-th frame of each device with a truth, segmented, handed to `f`.
fn for_each_segmented(
    p: &Prepared,
    opts: &HandStateOptions,
    mut f: impl FnMut(Segmented<'_>) -> Result<()>,
) -> Result<()> {
    let every = opts.every.max(1);
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut failure = None;
    try_for_each_message(
        &p.path,
        |topic, schema| schema == IMAGE_TYPE && p.devices.iter().any(|d| d == device_of(topic)),
        |m| {
            let device = device_of(m.topic);
            let k = seen.entry(device.to_string()).or_insert(0);
            *k += 1;
            if !(*k - 1).is_multiple_of(every) {
                return ControlFlow::Continue(());
            }
            let (Some(truths), Some(bg)) = (p.scan.truth.get(device), p.backgrounds.get(device)) else {
                return ControlFlow::Continue(());
            };
            let Ok((header, Ok(frame))) = decode_frame_parts(m.data) else {
                return ControlFlow::Continue(());
            };
            let stamp_ns = header.stamp.as_nanos();
            let Some(truth) = truths.get(&stamp_ns) else { return ControlFlow::Continue(()) };
            let guide = p.guide.hand_box(device, stamp_ns, Some(truth), frame.width, frame.height);
            let region = hand_mask(&frame, bg, &opts.segment).and_then(|mask| match guide {
                Some(g) => guided_region(&mask, Some(g), &opts.segment),
                None => Err(PostureError::NoSkin),
            });
            let item = Segmented { device, stamp_ns, sequence: m.sequence, truth, frame, guide, region };
            match f(item) {
                Ok(()) => ControlFlow::Continue(()),
                Err(e) => {
                    failure = Some(e);
                    ControlFlow::Break(())
                }
            }
        },
    )
    .map_err(|source| HandStateError::Read { source, path: p.path.clone() })?;
    failure.map_or(Ok(()), Err)
}

/// Posture parameters of a hand-state model: one orientation bin (IDSC is rotation-invariant;
/// the posture defaults' measurement found one bin best as well), the rest the defaults.
pub fn default_params() -> PostureParams {
    PostureParams { n_orientation_bins: 1, ..PostureParams::default() }
}

/// What a training run used.
#[derive(Debug, Clone, Serialize)]
pub struct HandStateTraining {
    /// The model's id (`model`, as `train posture --json` says it).
    #[serde(rename = "model")]
    pub model_id: i64,
    pub name: String,
    pub sessions: Vec<TrainingSession>,
    pub samples: BTreeMap<String, usize>,
    pub failed_segmentations: usize,
    pub summary: crate::recognition::posture::classify::TrainingSummary,
}

/// One training session's share.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingSession {
    pub session: String,
    pub guide: String,
    pub frames_in_view: usize,
    pub samples: usize,
}

/// Trains an open/closed posture model on `sessions` labelled by their hand truth and stores it
/// (kind `posture`, classes `open`, `closed`).
pub fn train(
    data: &DataDir,
    catalog: &Catalog,
    sessions: &[String],
    name: &str,
    params: PostureParams,
    opts: &HandStateOptions,
) -> Result<HandStateTraining> {
    let mut masks: Vec<Mask> = Vec::new();
    let mut labels: Vec<usize> = Vec::new();
    let mut failed = 0;
    let mut per_session = Vec::new();
    for session in sessions {
        let p = prepare(data, catalog, session, opts)?;
        let (mut in_view, mut samples) = (0, 0);
        for_each_segmented(&p, opts, |s| {
            if !s.truth.in_view {
                return Ok(());
            }
            in_view += 1;
            match s.region {
                Ok(r) => {
                    masks.push(r.mask);
                    labels.push(usize::from(!s.truth.open));
                    samples += 1;
                }
                Err(_) => failed += 1,
            }
            Ok(())
        })?;
        per_session.push(TrainingSession {
            session: session.clone(),
            guide: p.guide.describe(),
            frames_in_view: in_view,
            samples,
        });
    }
    if masks.is_empty() {
        return Err(HandStateError::NoSamples { sessions: sessions.len() });
    }
    let names: Vec<String> = CLASSES.iter().map(|c| c.to_string()).collect();
    let (model, summary) =
        PostureModel::train(&masks, &labels, names, params.clone()).map_err(HandStateError::Training)?;
    let mut counts = BTreeMap::new();
    for &l in &labels {
        *counts.entry(CLASSES[l].to_string()).or_insert(0) += 1;
    }
    let input = InputMode {
        silhouette: false,
        threshold: 0,
        foreground: Foreground::Light,
        skin_model: None,
        segmentation: Segmentation::Scene,
        scene: Some(SceneSettings::of(opts)),
    };
    let training = serde_json::json!({
        "input": "hand_state",
        "sessions": sessions,
        "samples": counts,
        "options": opts,
        "summary": summary,
    });
    let model_id = save_posture(catalog, name, &params, &StoredPostureModel::new(input, model), &training)?;
    Ok(HandStateTraining {
        model_id,
        name: name.to_string(),
        sessions: per_session,
        samples: counts,
        failed_segmentations: failed,
        summary,
    })
}

/// Correct of scored frames; a frame whose segmentation or shape failed counts as wrong.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Score {
    pub frames: usize,
    pub correct: usize,
    pub failed: usize,
    pub accuracy: f64,
}

impl Score {
    fn add(&mut self, correct: Option<bool>) {
        self.frames += 1;
        match correct {
            Some(true) => self.correct += 1,
            Some(false) => {}
            None => self.failed += 1,
        }
    }

    fn finish(&mut self) {
        self.accuracy = if self.frames == 0 { 0.0 } else { self.correct as f64 / self.frames as f64 };
    }
}

/// Scores of one segmentation, overall and split.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Scores {
    pub all: Score,
    pub top: Score,
    pub side: Score,
    pub per_camera: BTreeMap<String, Score>,
    /// `[truth][predicted]`, open = 0, closed = 1 (failed frames left out).
    pub confusion: [[usize; 2]; 2],
}

impl Scores {
    fn add(&mut self, device: &str, approach: &str, truth: usize, predicted: Option<usize>) {
        let correct = predicted.map(|p| p == truth);
        self.all.add(correct);
        match approach {
            "top" => self.top.add(correct),
            "side" => self.side.add(correct),
            _ => {}
        }
        self.per_camera.entry(device.to_string()).or_default().add(correct);
        if let Some(p) = predicted {
            self.confusion[truth][p] += 1;
        }
    }

    fn finish(&mut self) {
        for s in
            [&mut self.all, &mut self.top, &mut self.side].into_iter().chain(self.per_camera.values_mut())
        {
            s.finish();
        }
    }
}

/// The predicted class against the glove's.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GloveAgreement {
    pub threshold: f64,
    /// Frames with a glove sample within 50 ms.
    pub frames: usize,
    /// Share of those whose predicted class (a failed frame: no class) is the glove's.
    pub predicted: f64,
    /// Share of those whose true class is the glove's (how far the glove is a reference).
    pub truth: f64,
}

/// One scored frame.
#[derive(Debug, Clone, Serialize)]
pub struct FramePoint {
    pub camera: String,
    pub sequence: u32,
    pub stamp_ns: u64,
    pub approach: String,
    pub truth: String,
    pub predicted: Option<String>,
    pub baseline: Option<String>,
    pub glove: Option<String>,
}

/// Result of [`evaluate`].
#[derive(Debug, Clone, Serialize)]
pub struct HandStateEval {
    pub session: String,
    pub model: i64,
    pub guide: String,
    pub every: usize,
    pub frames_in_view: usize,
    pub frames_out_of_view: usize,
    /// Background model + guided region (this module).
    pub scene: Scores,
    /// Skin rule only, largest region of the frame, same model.
    pub baseline: Scores,
    pub glove: GloveAgreement,
    /// Per camera: frames in the background and pixels never clear of the hand.
    pub backgrounds: BTreeMap<String, [usize; 2]>,
    pub plot: Option<String>,
    pub overlays: usize,
    #[serde(skip)]
    pub timeline: Vec<FramePoint>,
}

/// Options of [`evaluate`] beyond the shared ones.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub glove_threshold: f64,
    pub plot: Option<PathBuf>,
    pub overlay_dir: Option<PathBuf>,
}

fn class_of(p: &PostureModel, mask: &Mask) -> Option<usize> {
    let pred = p.predict_mask(mask).ok()?;
    CLASSES.iter().position(|c| *c == pred.class_name)
}

/// Scores model `model_id` on `session` against its hand truth, with the skin-only baseline
/// and the glove in the same run.
pub fn evaluate(
    data: &DataDir,
    catalog: &Catalog,
    session: &str,
    model_id: i64,
    opts: &HandStateOptions,
    eval: &EvalOptions,
) -> Result<HandStateEval> {
    let stored = load_posture(catalog, model_id)?;
    let model = stored.model;
    if model.class_names.len() != 2 || CLASSES.iter().any(|c| !model.class_names.iter().any(|n| n == c)) {
        return Err(HandStateError::NotHandState { id: model_id, classes: model.class_names.clone() });
    }
    if let Some(dir) = &eval.overlay_dir {
        std::fs::create_dir_all(dir).map_err(|source| HandStateError::Write { source, path: dir.clone() })?;
    }
    // the settings the model was trained with; a keep-out margin given here wins
    let stored_opts = stored.input.scene.as_ref().map(|s| {
        let mut o = s.apply(opts);
        o.keep_out_margin = opts.keep_out_margin.or(s.keep_out_margin);
        o
    });
    let opts = stored_opts.as_ref().unwrap_or(opts);
    let p = prepare(data, catalog, session, opts)?;
    if let Some(dir) = &eval.overlay_dir {
        for (device, bg) in &p.backgrounds {
            let png = dir.join(format!("background_{}.png", device.trim_matches('/').replace('/', "_")));
            images::save_png(&bg.image, &png)?;
        }
    }
    let rule = SkinRule::default();
    let (mut scene_scores, mut base_scores) = (Scores::default(), Scores::default());
    let (mut in_view, mut out_of_view, mut overlays) = (0, 0, 0);
    let mut timeline = Vec::new();
    let mut glove = GloveAgreement { threshold: eval.glove_threshold, ..GloveAgreement::default() };
    let (mut agree_pred, mut agree_truth) = (0usize, 0usize);
    for_each_segmented(&p, opts, |s| {
        if !s.truth.in_view {
            out_of_view += 1;
            return Ok(());
        }
        in_view += 1;
        let truth = usize::from(!s.truth.open);
        let predicted = s.region.as_ref().ok().and_then(|r| class_of(&model, &r.mask));
        let baseline = skin_mask(&s.frame, &rule)
            .and_then(|m| region_from_mask(m, &opts.segment.segment))
            .ok()
            .and_then(|r| class_of(&model, &r.mask));
        scene_scores.add(s.device, &s.truth.approach, truth, predicted);
        base_scores.add(s.device, &s.truth.approach, truth, baseline);
        let glove_class = glove_at(&p.scan.glove, s.stamp_ns).map(|f| usize::from(f > eval.glove_threshold));
        if let Some(g) = glove_class {
            glove.frames += 1;
            agree_pred += usize::from(predicted == Some(g));
            agree_truth += usize::from(truth == g);
        }
        let name = |c: Option<usize>| c.map(|c| CLASSES[c].to_string());
        if let Some(dir) = &eval.overlay_dir {
            let png =
                dir.join(format!("{}_{:08}.png", s.device.trim_matches('/').replace('/', "_"), s.sequence));
            images::save_png(&overlay(&s, truth, predicted), &png)?;
            overlays += 1;
        }
        timeline.push(FramePoint {
            camera: s.device.to_string(),
            sequence: s.sequence,
            stamp_ns: s.stamp_ns,
            approach: s.truth.approach.clone(),
            truth: CLASSES[truth].to_string(),
            predicted: name(predicted),
            baseline: name(baseline),
            glove: name(glove_class),
        });
        Ok(())
    })?;
    scene_scores.finish();
    base_scores.finish();
    if glove.frames > 0 {
        glove.predicted = agree_pred as f64 / glove.frames as f64;
        glove.truth = agree_truth as f64 / glove.frames as f64;
    }
    let plot = match &eval.plot {
        Some(path) => {
            std::fs::write(path, timeline_svg(&timeline))
                .map_err(|source| HandStateError::Write { source, path: path.clone() })?;
            Some(path.display().to_string())
        }
        None => None,
    };
    Ok(HandStateEval {
        session: session.to_string(),
        model: model_id,
        guide: p.guide.describe(),
        every: opts.every.max(1),
        frames_in_view: in_view,
        frames_out_of_view: out_of_view,
        scene: scene_scores,
        baseline: base_scores,
        glove,
        backgrounds: p.backgrounds.iter().map(|(d, b)| (d.clone(), [b.frames, b.uncovered])).collect(),
        plot,
        overlays,
        timeline,
    })
}

/// The glove's mean flexure nearest `stamp_ns`, within 50 ms.
fn glove_at(glove: &[(u64, f64)], stamp_ns: u64) -> Option<f64> {
    let k = glove.partition_point(|g| g.0 < stamp_ns);
    let near = [k.checked_sub(1), Some(k)]
        .into_iter()
        .flatten()
        .filter_map(|i| glove.get(i))
        .min_by_key(|g| g.0.abs_diff(stamp_ns))?;
    (near.0.abs_diff(stamp_ns) <= 50_000_000).then_some(near.1)
}

/// A frame with its hand region tinted, the guide box and the classes written on it.
fn overlay(s: &Segmented<'_>, truth: usize, predicted: Option<usize>) -> RgbPixels {
    let mut img = s.frame.clone();
    if let Ok(r) = &s.region {
        let mut full = Mask::new(img.width, img.height);
        for y in 0..r.mask.height {
            for x in 0..r.mask.width {
                if r.mask.get(x, y) {
                    full.set(x + r.bbox.0, y + r.bbox.1, true);
                }
            }
        }
        tint_mask(&mut img, &full, [0, 255, 0], 0.45);
    }
    if let Some([x0, y0, x1, y1]) = s.guide {
        let (a, b) = ([x0 as f64, y0 as f64], [x1 as f64, y1 as f64]);
        draw_polygon(&mut img, &[a, [b[0], a[1]], b, [a[0], b[1]]], [255, 255, 0]);
    }
    let label = format!(
        "TRUTH {}  PREDICTED {}  {}",
        CLASSES[truth].to_uppercase(),
        predicted.map_or("NONE".to_string(), |c| CLASSES[c].to_uppercase()),
        s.truth.approach.to_uppercase()
    );
    let colour = if predicted == Some(truth) { [80, 255, 80] } else { [255, 80, 80] };
    draw_text(&mut img, 6, 6, &label, colour, 2);
    img
}

/// Class over time (first camera): truth, predicted, skin-only baseline and glove as lanes.
fn timeline_svg(points: &[FramePoint]) -> String {
    let first = points.first().map(|p| p.camera.clone()).unwrap_or_default();
    let mine: Vec<&FramePoint> = points.iter().filter(|p| p.camera == first).collect();
    let (w, lane, top) = (1200.0, 60.0, 40.0);
    let t0 = mine.first().map_or(0, |p| p.stamp_ns);
    let t1 = mine.last().map_or(1, |p| p.stamp_ns).max(t0 + 1);
    let x = |t: u64| 120.0 + (w - 140.0) * (t - t0) as f64 / (t1 - t0) as f64;
    type Pick = fn(&FramePoint) -> Option<&str>;
    let all: [(&str, &str, Pick); 4] = [
        ("truth", "black", |p| Some(p.truth.as_str())),
        ("predicted", "#1a7f37", |p| p.predicted.as_deref()),
        ("skin only", "#b26b00", |p| p.baseline.as_deref()),
        ("glove", "#0550ae", |p| p.glove.as_deref()),
    ];
    // a lane no frame has (no baseline in a recognition's plot) is left out
    let lanes: Vec<(&str, &str, Pick)> =
        all.into_iter().filter(|(_, _, pick)| mine.iter().any(|p| pick(p).is_some())).collect();
    let mut svg = String::new();
    let height = top + lanes.len() as f64 * lane + 40.0;
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{height}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="10" y="22">{first}: open (up) / closed (down) over {:.1} s</text>"#,
        (t1 - t0) as f64 * 1e-9
    );
    for (k, (name, colour, pick)) in lanes.iter().enumerate() {
        let y0 = top + k as f64 * lane;
        let _ = writeln!(svg, r#"<text x="10" y="{}">{name}</text>"#, y0 + lane / 2.0);
        let mut d = String::new();
        for p in &mine {
            let Some(c) = pick(p) else { continue };
            let y = if c == "open" { y0 + 12.0 } else { y0 + lane - 16.0 };
            let _ = write!(d, "{}{:.1},{:.1} ", if d.is_empty() { "M" } else { "L" }, x(p.stamp_ns), y);
        }
        let _ = writeln!(svg, r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="1.5"/>"#);
        for p in &mine {
            if pick(p).is_none() {
                let _ = writeln!(
                    svg,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="2" fill="red"/>"#,
                    x(p.stamp_ns),
                    y0 + lane / 2.0
                );
            }
        }
    }
    svg.push_str("</svg>\n");
    svg
}

/// A recognition's open/closed classes against the emulator's hand truth and the glove.
#[derive(Debug, Clone, Serialize)]
pub struct RecognitionTruth {
    /// Recognised frames with a truth, the hand in view.
    pub frames_in_view: usize,
    pub frames_out_of_view: usize,
    /// Recognised frames without a truth (a stamp the truth channel lacks).
    pub frames_without_truth: usize,
    pub scores: Scores,
    pub glove: GloveAgreement,
    #[serde(skip)]
    pub timeline: Vec<FramePoint>,
}

/// Scores recognition `r` of the session file `path` against its hand truth: `None` when the
/// model's classes are not `open`/`closed` or the file has no truth (a real camera).
pub fn score_recognition(
    path: &Path,
    classes: &[String],
    r: &super::SessionRecognition,
    glove_threshold: f64,
) -> Result<Option<RecognitionTruth>> {
    if classes.len() != 2 || CLASSES.iter().any(|c| !classes.iter().any(|n| n == c)) {
        return Ok(None);
    }
    let scan = scan(path)?;
    if scan.truth.is_empty() {
        return Ok(None);
    }
    let mut out = RecognitionTruth {
        frames_in_view: 0,
        frames_out_of_view: 0,
        frames_without_truth: 0,
        scores: Scores::default(),
        glove: GloveAgreement { threshold: glove_threshold, ..GloveAgreement::default() },
        timeline: Vec::new(),
    };
    let (mut agree_pred, mut agree_truth) = (0usize, 0usize);
    for f in &r.frames {
        let device = device_of(&f.topic);
        let Some(t) = scan.truth.get(device).and_then(|t| t.get(&f.stamp_ns)) else {
            out.frames_without_truth += 1;
            continue;
        };
        if !t.in_view {
            out.frames_out_of_view += 1;
            continue;
        }
        out.frames_in_view += 1;
        let truth = usize::from(!t.open);
        let predicted = f.class.as_deref().and_then(|c| CLASSES.iter().position(|k| *k == c));
        out.scores.add(device, &t.approach, truth, predicted);
        let glove_class = glove_at(&scan.glove, f.stamp_ns).map(|m| usize::from(m > glove_threshold));
        if let Some(g) = glove_class {
            out.glove.frames += 1;
            agree_pred += usize::from(predicted == Some(g));
            agree_truth += usize::from(truth == g);
        }
        let name = |c: Option<usize>| c.map(|c| CLASSES[c].to_string());
        out.timeline.push(FramePoint {
            camera: device.to_string(),
            sequence: f.sequence,
            stamp_ns: f.stamp_ns,
            approach: t.approach.clone(),
            truth: CLASSES[truth].to_string(),
            predicted: name(predicted),
            baseline: None,
            glove: name(glove_class),
        });
    }
    out.scores.finish();
    if out.glove.frames > 0 {
        out.glove.predicted = agree_pred as f64 / out.glove.frames as f64;
        out.glove.truth = agree_truth as f64 / out.glove.frames as f64;
    }
    Ok(Some(out))
}

/// Writes the class-over-time plot of `timeline` (first camera) as SVG.
pub fn write_timeline(path: &Path, timeline: &[FramePoint]) -> Result<()> {
    std::fs::write(path, timeline_svg(timeline))
        .map_err(|source| HandStateError::Write { source, path: path.to_path_buf() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outline_reaches_back_from_the_tips_to_the_wrist() {
        // The motion model's fingertip layout of an average hand (x along the fingers from
        // the knuckles, y towards the thumb, z out of the back), turned and moved.
        let layout = [
            [0.045, 0.055, -0.025],
            [0.085, 0.028, -0.010],
            [0.095, 0.005, -0.010],
            [0.088, -0.017, -0.010],
            [0.072, -0.036, -0.008],
        ];
        let turn = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 1.1);
        let at = Vector3::new(0.4, -0.1, 0.2);
        let tips: [[f64; 3]; 5] = std::array::from_fn(|k| {
            let p = turn * Vector3::from(layout[k]) + at;
            [p.x, p.y, p.z]
        });
        let outline = hand_outline(&tips);
        assert_eq!(outline.len(), 9);
        // the wrist lies behind the knuckle line (the hand frame's origin), about 10 cm back
        // along -x whatever the pose; positions alone tilt "back" ~10° towards the thumb and
        // ~15° towards the palm (by hand: x -0.095, y 0.030, z -0.059), which the pad absorbs
        let local: Vec<Vector3<f64>> = outline.iter().map(|p| turn.inverse() * (p - at)).collect();
        let wrist = (local[7] + local[8]) / 2.0;
        assert!(wrist.x < -0.07 && wrist.x > -0.13, "wrist at {wrist:?}");
        assert!(wrist.y.abs() < 0.05 && wrist.z.abs() < 0.07, "wrist at {wrist:?}");
        assert!((local[7] - local[8]).norm() > 0.089, "the wrist's two sides {:?}", &local[7..9]);
        // degenerate tips (all at one point) give a cube around them
        let same = [[0.1, 0.2, 0.3]; 5];
        let cube = hand_outline(&same);
        assert_eq!(cube.len(), 13);
        assert!(cube.iter().all(|p| (p - Vector3::new(0.1, 0.2, 0.3)).amax() <= WRIST_M + 1e-12));
    }
}
