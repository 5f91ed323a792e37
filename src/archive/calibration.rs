//! A recorded calibration session as tracker-to-camera correspondences, and the camera
//! streams of any session (for the reprojection overlay).
//!
//! The procedure itself is `calibration::session` (pure); this module reads the file: the
//! tracker stream (via `archive::trajectory`), each camera's `CompressedImage` frames and
//! its `CameraInfo`, and decodes only the frames it examines.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::ops::ControlFlow;
use std::path::Path;

use serde::Serialize;

use super::read::{for_each_message, try_for_each_message, ReadError};
use super::trajectory::{for_each_station_sample, StationRead, TrajectoryReadError};
use crate::calibration::marker::{
    detect_stereo_marker, GrayImage, MarkerDetection, MarkerError, MarkerParams,
};
use crate::calibration::session::{
    pair_frames, position_report, spread, Detection, NearestPositions, SessionCalibrationParams,
    StillDetector, StillInterval, StillReport,
};
use crate::calibration::{stereo_from_rectified, PinholeCamera, StereoCorrespondence, StereoRig};
use crate::encoding::{CameraInfo, CompressedImage};

/// The MCAP schema name of camera frames.
pub const IMAGE_SCHEMA: &str = "sensor_msgs/msg/CompressedImage";
/// The MCAP schema name of camera models.
pub const INFO_SCHEMA: &str = "sensor_msgs/msg/CameraInfo";

/// Errors of the session procedure; each says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum SessionCalibrationError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Tracker(#[from] TrajectoryReadError),
    #[error("{path}: the tracker stream has no station `{station}` (stations: {})", .found.join(", "))]
    NoStation { path: String, station: String, found: Vec<String> },
    #[error("{path}: {detail}")]
    Cameras { path: String, detail: String },
    #[error("{path}: the marker station `{station}` is never still for {min_s} s (speed limit {speed} m/s); was this a calibration session (label scene=wand)?")]
    NeverStill { path: String, station: String, min_s: f64, speed: f64 },
    #[error("{path}: the marker was not found in both images at any of the {stills} still positions (last failure: {last})")]
    MarkerNeverFound { path: String, stills: usize, last: String },
}

/// One camera of a session file: its frames' stamps, not their images (an hour of two
/// cameras is gigabytes); [`load_frames`] reads the few images a procedure looks at.
#[derive(Debug, Clone)]
pub struct CameraStream {
    /// Device prefix, e.g. `/camera_left`.
    pub device: String,
    pub image_topic: String,
    /// The first `CameraInfo` of the camera, when it has one.
    pub info: Option<CameraInfo>,
    /// Frames in stamp order.
    pub frames: Vec<FrameRef>,
}

/// Where a camera frame is: its stamp (header stamp, or log time where the stamp is 0) and its
/// place among the image messages of its topic in file order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRef {
    pub stamp_ns: u64,
    pub index: u32,
}

impl CameraStream {
    /// The camera model of its `CameraInfo`.
    pub fn model(&self) -> Option<PinholeCamera> {
        PinholeCamera::from_camera_info(&self.info.as_ref()?.calibration).ok()
    }

    /// True when the camera's projection matrix carries a baseline (`P[3] = −fx'·B`), i.e.
    /// it is the right camera of a rectified pair.
    pub fn is_right_of_pair(&self) -> bool {
        self.info.as_ref().is_some_and(|i| i.calibration.p[3] < 0.0)
    }
}

/// Every camera of a session file, in topic order, read in one streaming pass (no image is
/// kept). Undecodable messages are skipped.
pub fn read_cameras(path: &Path) -> Result<(Vec<CameraStream>, Option<String>), ReadError> {
    let mut cams: BTreeMap<String, CameraStream> = BTreeMap::new();
    let mut seen_per_topic: BTreeMap<String, u32> = BTreeMap::new();
    let damage = for_each_message(
        path,
        |_, schema| schema == IMAGE_SCHEMA || schema == INFO_SCHEMA,
        |m| {
            let Some((device, _)) = m.topic.rsplit_once('/') else { return };
            let cam = cams.entry(device.to_string()).or_insert_with(|| CameraStream {
                device: device.to_string(),
                image_topic: String::new(),
                info: None,
                frames: Vec::new(),
            });
            if m.schema == IMAGE_SCHEMA {
                // one image topic per camera: the first one of its device
                if cam.image_topic.is_empty() {
                    cam.image_topic = m.topic.to_string();
                } else if cam.image_topic != m.topic {
                    return;
                }
                let seen = seen_per_topic.entry(m.topic.to_string()).or_default();
                let this = *seen;
                *seen += 1;
                let Ok(img) = CompressedImage::decode(m.data) else { return };
                let stamp_ns = Some(img.header.stamp.as_nanos()).filter(|&s| s > 0).unwrap_or(m.log_time_ns);
                cam.frames.push(FrameRef { stamp_ns, index: this });
            } else if cam.info.is_none() {
                cam.info = CameraInfo::decode(m.data).ok();
            }
        },
    )?;
    let mut out: Vec<CameraStream> = cams.into_values().filter(|c| !c.frames.is_empty()).collect();
    for c in &mut out {
        c.frames.sort_by_key(|f| f.stamp_ns);
    }
    Ok((out, damage))
}

/// The images of the given frames (`(image topic, FrameRef::index)`), in one streaming pass that
/// ends once all are found. A frame that is not in the file (or does not decode) is missing
/// from the result. Holds every image it returns: for a few frames; a procedure over many uses
/// [`for_each_frame`].
pub fn load_frames(
    path: &Path,
    wanted: &[(&str, u32)],
) -> Result<BTreeMap<(String, u32), CompressedImage>, ReadError> {
    let mut out = BTreeMap::new();
    for_each_frame(path, wanted, |topic, index, img| {
        if let Some(img) = img {
            out.insert((topic.to_string(), index), img);
        }
        ControlFlow::Continue(())
    })?;
    Ok(out)
}

/// Calls `f` with each wanted frame (`(image topic, FrameRef::index)`) in file order, its image
/// or `None` when it does not decode, and nothing else held: one streaming pass that ends once
/// every wanted frame has been seen or `f` breaks.
pub fn for_each_frame(
    path: &Path,
    wanted: &[(&str, u32)],
    mut f: impl FnMut(&str, u32, Option<CompressedImage>) -> ControlFlow<()>,
) -> Result<(), ReadError> {
    let mut want: BTreeMap<&str, BTreeSet<u32>> = BTreeMap::new();
    for &(topic, index) in wanted {
        want.entry(topic).or_default().insert(index);
    }
    let mut left = want.values().map(BTreeSet::len).sum::<usize>();
    if left == 0 {
        return Ok(());
    }
    let mut seen: BTreeMap<String, u32> = BTreeMap::new();
    try_for_each_message(
        path,
        |topic, schema| schema == IMAGE_SCHEMA && want.contains_key(topic),
        |m| {
            let index = seen.entry(m.topic.to_string()).or_default();
            let this = *index;
            *index += 1;
            if want.get(m.topic).is_some_and(|set| set.contains(&this)) {
                left -= 1;
                f(m.topic, this, CompressedImage::decode(m.data).ok())?;
            }
            if left == 0 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )?;
    Ok(())
}

/// The camera of device `name` (`camera_left` or `/camera_left`).
pub fn camera_by_name<'a>(cams: &'a [CameraStream], name: &str) -> Result<&'a CameraStream, String> {
    let want = if name.starts_with('/') { name.to_string() } else { format!("/{name}") };
    cams.iter().find(|c| c.device == want).ok_or_else(|| {
        let names: Vec<&str> = cams.iter().map(|c| c.device.as_str()).collect();
        format!("no camera {name} in the file (cameras: {})", names.join(", "))
    })
}

/// Picks the left and right camera: by device name when given, otherwise the pair whose
/// `CameraInfo` marks one as the right camera.
pub fn stereo_pair<'a>(
    cams: &'a [CameraStream],
    left: Option<&str>,
    right: Option<&str>,
) -> Result<(&'a CameraStream, &'a CameraStream), String> {
    let names: Vec<&str> = cams.iter().map(|c| c.device.as_str()).collect();
    let by_name = |n: &str| camera_by_name(cams, n);
    match (left, right) {
        (Some(l), Some(r)) => Ok((by_name(l)?, by_name(r)?)),
        (None, None) => {
            let rights: Vec<&CameraStream> = cams.iter().filter(|c| c.is_right_of_pair()).collect();
            let lefts: Vec<&CameraStream> =
                cams.iter().filter(|c| c.info.is_some() && !c.is_right_of_pair()).collect();
            match (lefts.as_slice(), rights.as_slice()) {
                ([l], [r]) => Ok((l, r)),
                _ => Err(format!(
                    "cannot tell the left and right camera apart among {} (give --left and --right)",
                    if names.is_empty() { "no cameras".to_string() } else { names.join(", ") }
                )),
            }
        }
        _ => Err("give both --left and --right, or neither".into()),
    }
}

/// Marker detection for calibration sessions: the taped sensor saturates the image, so the
/// threshold sits three quarters of the way from the background to the peak. Halfway (the
/// detector's general default) lets skin next to the marker — the hand that holds the wand
/// — join the blob and pull its centroid by several pixels; measured on the emulated rig,
/// see the README's calibration figures.
pub fn session_marker_params() -> MarkerParams {
    MarkerParams { relative_threshold: 0.75, ..MarkerParams::default() }
}

/// What to read and how.
#[derive(Debug, Clone)]
pub struct SessionCalibrationOptions {
    /// Tracker station role of the taped sensor.
    pub station: String,
    /// Camera devices (e.g. `camera_left`); None = from the `CameraInfo`s.
    pub left: Option<String>,
    pub right: Option<String>,
    pub params: SessionCalibrationParams,
    pub marker: MarkerParams,
}

impl Default for SessionCalibrationOptions {
    fn default() -> Self {
        SessionCalibrationOptions {
            station: "object".into(),
            left: None,
            right: None,
            params: SessionCalibrationParams::default(),
            marker: session_marker_params(),
        }
    }
}

/// The correspondences of a calibration session and how they were found.
#[derive(Debug, Clone, Serialize)]
pub struct SessionCorrespondences {
    pub file: String,
    pub tracker_topic: String,
    pub station: String,
    pub left_topic: String,
    pub right_topic: String,
    /// Frames in the file per camera.
    pub frames: [usize; 2],
    /// One report per still position, in time order.
    pub stills: Vec<StillReport>,
    /// The usable ones.
    pub correspondences: Vec<StereoCorrespondence>,
    /// The stereo model of the session's `CameraInfo`s, when both cameras have one.
    #[serde(skip)]
    pub rig: Option<StereoRig>,
    pub damage: Option<String>,
}

/// A frame decoded to grey: width, height, pixels.
pub fn grey(img: &CompressedImage) -> Result<(usize, usize, Vec<u8>), String> {
    let decoded = image::load_from_memory(&img.data)
        .map_err(|e| format!("{} frame does not decode: {e}", img.format))?;
    let g = decoded.to_luma8();
    Ok((g.width() as usize, g.height() as usize, g.into_raw()))
}

/// The still intervals of the marker station, found as its samples stream by (an error when
/// the station is missing or never still).
fn still_intervals(
    path: &Path,
    opts: &SessionCalibrationOptions,
) -> Result<(StationRead, Vec<StillInterval>), SessionCalibrationError> {
    let p = &opts.params;
    let mut detector = StillDetector::new(p);
    let tracker = for_each_station_sample(path, None, &opts.station, |t, pos| detector.push(t, pos))?;
    if tracker.samples == 0 {
        return Err(SessionCalibrationError::NoStation {
            path: path.display().to_string(),
            station: opts.station.clone(),
            found: tracker.stations.into_iter().collect(),
        });
    }
    let stills = detector.finish();
    if stills.is_empty() {
        return Err(SessionCalibrationError::NeverStill {
            path: path.display().to_string(),
            station: opts.station.clone(),
            min_s: p.min_still_s,
            speed: p.still_speed_m_s,
        });
    }
    Ok((tracker, stills))
}

/// The marker in the left and right images of each examined pair, found in one pass over the
/// file: a pair is examined as soon as both of its images have gone by (the two cameras'
/// frames of one instant lie close together in the file), so only the images of pairs
/// waiting for their other half are held. `None`: a frame of the pair is not in the file.
fn detect_in_pairs(
    path: &Path,
    (left, right): (&CameraStream, &CameraStream),
    examined: &[Vec<(usize, usize)>],
    marker: &MarkerParams,
) -> Result<Vec<Vec<PairOutcome>>, SessionCalibrationError> {
    let mut slots_of: HashMap<(bool, u32), Vec<(usize, usize)>> = HashMap::new();
    for (k, chosen) in examined.iter().enumerate() {
        for (s, &(i, j)) in chosen.iter().enumerate() {
            slots_of.entry((false, left.frames[i].index)).or_default().push((k, s));
            slots_of.entry((true, right.frames[j].index)).or_default().push((k, s));
        }
    }
    let wanted: Vec<(&str, u32)> = slots_of
        .keys()
        .map(|&(is_right, index)| {
            (if is_right { right.image_topic.as_str() } else { left.image_topic.as_str() }, index)
        })
        .collect();
    /// The left and right image of a pair, as each arrives (or why it cannot be used).
    type Halves = [Option<Result<CompressedImage, String>>; 2];
    let mut waiting: HashMap<(usize, usize), Halves> = HashMap::new();
    let mut outcomes: Vec<Vec<PairOutcome>> =
        examined.iter().map(|chosen| vec![None; chosen.len()]).collect();
    let detect = |l: &CompressedImage, r: &CompressedImage| -> Result<Pixels, String> {
        let (lw, lh, ld) = grey(l)?;
        let (rw, rh, rd) = grey(r)?;
        let li = GrayImage::new(lw, lh, &ld).map_err(|e| e.to_string())?;
        let ri = GrayImage::new(rw, rh, &rd).map_err(|e| e.to_string())?;
        detect_stereo_marker(&li, &ri, marker).map_err(|e: MarkerError| e.to_string())
    };
    for_each_frame(path, &wanted, |topic, index, img| {
        let is_right = topic == right.image_topic;
        let Some(slots) = slots_of.get(&(is_right, index)) else { return ControlFlow::Continue(()) };
        for &(k, s) in slots {
            let half = img.clone().ok_or_else(|| format!("{topic} frame {index} does not decode"));
            let both = waiting.entry((k, s)).or_insert([None, None]);
            both[usize::from(is_right)] = Some(half);
            if let [Some(l), Some(r)] = both {
                outcomes[k][s] = Some(match (l, r) {
                    (Ok(l), Ok(r)) => detect(l, r),
                    (Err(e), _) | (_, Err(e)) => Err(e.clone()),
                });
                waiting.remove(&(k, s));
            }
        }
        ControlFlow::Continue(())
    })?;
    Ok(outcomes)
}

/// A marker's detection in the left and the right image.
type Pixels = (MarkerDetection, MarkerDetection);
/// What the examination of one pair found (`None`: a frame of it is not in the file).
type PairOutcome = Option<Result<Pixels, String>>;

/// Runs the procedure of `calibration::session` on a session file.
pub fn session_correspondences(
    path: &Path,
    opts: &SessionCalibrationOptions,
) -> Result<SessionCorrespondences, SessionCalibrationError> {
    let shown = path.display().to_string();
    let p = &opts.params;
    // 1. still intervals of the marker station, found as its samples stream by
    let (tracker, stills) = still_intervals(path, opts)?;
    // 2. the cameras' frame stamps, and the frame pairs each still position examines
    let (cams, damage) = read_cameras(path)?;
    let cam_err = |detail: String| SessionCalibrationError::Cameras { path: shown.clone(), detail };
    let (left, right) = stereo_pair(&cams, opts.left.as_deref(), opts.right.as_deref()).map_err(cam_err)?;
    if left.device == right.device {
        return Err(cam_err(format!("the left and the right camera are both {}", left.device)));
    }
    let rig = match (left.model(), right.model()) {
        (Some(l), Some(r)) => stereo_from_rectified(l, r).ok(),
        _ => None,
    };
    let lt: Vec<u64> = left.frames.iter().map(|f| f.stamp_ns).collect();
    let rt: Vec<u64> = right.frames.iter().map(|f| f.stamp_ns).collect();
    let pairs = pair_frames(&lt, &rt, (p.max_stereo_offset_s.max(0.0) * 1e9) as u64);
    let examined: Vec<Vec<(usize, usize)>> = stills
        .iter()
        .map(|iv| {
            let inside: Vec<(usize, usize)> = pairs
                .iter()
                .copied()
                .filter(|&(i, j)| [lt[i], rt[j]].iter().all(|t| (iv.start_ns..=iv.end_ns).contains(t)))
                .collect();
            spread(inside.len(), p.frames_per_still).into_iter().map(|k| inside[k]).collect()
        })
        .collect();
    drop(pairs);
    // 3. the marker in the images of those pairs, one pass
    let outcomes = detect_in_pairs(path, (left, right), &examined, &opts.marker)?;
    // 4. the tracker position nearest to each examined left frame, in a second pass over the
    // station (its samples are not held between the passes)
    let left_stamps: Vec<u64> = examined.iter().flatten().map(|&(i, _)| lt[i]).collect();
    let mut nearest = NearestPositions::new(&left_stamps);
    for_each_station_sample(path, Some(&tracker.topic), &opts.station, |t, pos| nearest.push(t, pos))?;
    let mut positions = nearest.finish().into_iter();
    let mut reports = Vec::with_capacity(stills.len());
    let mut last_failure = String::from("no frame pair inside any still interval");
    for ((iv, chosen), outcome) in stills.iter().zip(&examined).zip(outcomes) {
        let mut detections: Vec<Detection> = Vec::new();
        let mut failure = None;
        for (o, &(i, j)) in outcome.into_iter().zip(chosen) {
            let position = positions.next().flatten();
            let found = o
                .unwrap_or_else(|| {
                    Err(format!(
                        "{} frame {} or {} frame {} is not in the file",
                        left.image_topic, left.frames[i].index, right.image_topic, right.frames[j].index
                    ))
                })
                .and_then(|(l, r)| Ok((position.ok_or("no tracker sample")?, l, r)));
            match found {
                Ok(d) => detections.push(d),
                Err(e) => failure = Some(e),
            }
        }
        if let Some(f) = &failure {
            last_failure = f.clone();
        }
        reports.push(position_report(*iv, chosen.len(), &detections, failure, p));
    }
    let correspondences: Vec<StereoCorrespondence> =
        reports.iter().filter_map(|r| r.correspondence).collect();
    if correspondences.is_empty() {
        return Err(SessionCalibrationError::MarkerNeverFound {
            path: shown,
            stills: reports.len(),
            last: last_failure,
        });
    }
    Ok(SessionCorrespondences {
        file: shown,
        tracker_topic: tracker.topic,
        station: opts.station.clone(),
        left_topic: left.image_topic.clone(),
        right_topic: right.image_topic.clone(),
        frames: [left.frames.len(), right.frames.len()],
        stills: reports,
        correspondences,
        rig,
        damage: damage.or(tracker.damage),
    })
}
