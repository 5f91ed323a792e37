//! A session file's passes: (1) [`scan`] the truth, the cameras' `camera_info` and the glove;
//! (2) each camera's background; (3) every N-th frame segmented ([`for_each_segmented`]).
//! [`SessionScene`] is passes 1 and 2 for recognition, without the truth.

use std::collections::{BTreeMap, HashMap};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::guide::{guide_for, Guide};
use super::{HandStateError, HandStateOptions, Result, CAMERA_INFO_TYPE, GLOVE_TYPE, HAND_TRUTH_TYPE};
use crate::archive::read::try_for_each_message;
use crate::catalog::Catalog;
use crate::encoding::{CameraInfo, GloveSample, HandTruth};
use crate::paths::DataDir;
use crate::recognition::posture::scene::{
    guided_region, hand_mask, Background, BackgroundBuilder, BackgroundParams, HandSegmentParams, PixelBox,
};
use crate::recognition::posture::skin::HandRegion;
use crate::recognition::posture::{PostureError, RgbPixels};
use crate::workflows::posture::{decode_frame_parts, IMAGE_TYPE};

/// What the first pass found in a session file.
pub(super) struct Scan {
    /// Per camera device: hand truth by image stamp.
    pub(super) truth: BTreeMap<String, HashMap<u64, HandTruth>>,
    /// Per camera device: frames in the file.
    pub(super) frames: BTreeMap<String, usize>,
    /// Camera devices whose `camera_info` says they are the right of a pair.
    pub(super) right: Vec<String>,
    /// Glove samples: stamp and mean flexure, in stamp order.
    pub(super) glove: Vec<(u64, f64)>,
}

pub(super) fn device_of(topic: &str) -> &str {
    topic.rsplit_once('/').map_or(topic, |(d, _)| d)
}

pub(super) fn scan(path: &Path) -> Result<Scan> {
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

/// The devices to use: those with truth, filtered by `cameras`.
fn devices(scan: &Scan, cameras: &[String]) -> Vec<String> {
    scan.truth
        .keys()
        .filter(|d| cameras.is_empty() || cameras.iter().any(|c| c == *d || device_of(c) == d.as_str()))
        .cloned()
        .collect()
}

/// One frame of pass 3, segmented.
pub(super) struct Segmented<'a> {
    pub(super) device: &'a str,
    pub(super) stamp_ns: u64,
    pub(super) sequence: u32,
    pub(super) truth: &'a HandTruth,
    pub(super) frame: RgbPixels,
    pub(super) guide: Option<PixelBox>,
    pub(super) region: std::result::Result<HandRegion, PostureError>,
}

/// A session prepared for pass 3: its truth, backgrounds and guide.
pub(super) struct Prepared {
    pub(super) path: PathBuf,
    pub(super) scan: Scan,
    pub(super) devices: Vec<String>,
    pub(super) guide: Guide,
    pub(super) backgrounds: BTreeMap<String, Background>,
}

pub(super) fn prepare(
    data: &DataDir,
    catalog: &Catalog,
    session: &str,
    opts: &HandStateOptions,
) -> Result<Prepared> {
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
pub(super) fn for_each_segmented(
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
