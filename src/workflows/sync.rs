//! The sync check of a recorded session: how late each camera's and each glove's stamps are
//! against the tracker, measured on the session itself (`calibration::lag` does the math), and
//! stored with the session (`sync_checks`). `graspdb sync check`, the `sync_check` job and the
//! exports' manifests use it.
//!
//! Cameras: the bright marker detected in every frame against the tracker's marker station
//! projected through the tracker_camera calibration in force for the session. Gloves: the mean
//! finger flexure against the thumb–index aperture while the hand is away from the object
//! (reaching or returning, where the fingers' flexion follows the grip aperture; at the object
//! they keep closing on it while the aperture stays put).
//!
//! Two streaming passes (the tracker, then the frames and glove samples); what is held is the
//! marker station's track, two numbers per tracker sample for the hand, and one detection per
//! frame, never an image.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::projection::{calibration_in_force, CameraGeometry};
use crate::archive::calibration::{grey, session_marker_params, CameraStream, IMAGE_SCHEMA, INFO_SCHEMA};
use crate::archive::read::{for_each_message, ReadError, JOINT_STATE_SCHEMA};
use crate::archive::trajectory::{for_each_tracker_sample, TrajectoryReadError};
use crate::calibration::lag::{camera_lag, signal_lag, LagEstimate, LagParams, LagStatus, Track};
use crate::calibration::{detect_marker, GrayImage};
use crate::catalog::{Catalog, CatalogError, NewSyncCheck, SyncCheckRow};
use crate::encoding::{CameraInfo, CompressedImage, JointState};
use crate::paths::DataDir;

/// Interpolation does not bridge tracker gaps longer than this (a dropped second is no line).
const MAX_TRACK_GAP_S: f64 = 0.05;
/// The hand is away from the object beyond this fingertip-centroid distance, metres.
const AWAY_FROM_OBJECT_M: f64 = 0.12;

/// What to check.
#[derive(Debug, Clone)]
pub struct SyncRequest {
    /// Session id (or unique prefix).
    pub session: String,
    /// The tracker station carrying the marker the cameras see.
    pub station: String,
    /// The tracker_camera calibration to project through (default: the one in force for the session).
    pub calibration: Option<i64>,
    /// Store the results with the session (replacing its earlier ones).
    pub store: bool,
    /// The job running the check, recorded with the stored rows.
    pub job_id: Option<i64>,
}

impl SyncRequest {
    /// The defaults for a session: marker station `object`, calibration in force, stored.
    pub fn new(session: impl Into<String>) -> Self {
        SyncRequest {
            session: session.into(),
            station: "object".into(),
            calibration: None,
            store: true,
            job_id: None,
        }
    }
}

/// Errors of a sync check (a stream that cannot be checked is a status, not an error).
#[derive(Debug, thiserror::Error)]
pub enum SyncError {
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Tracker(#[from] TrajectoryReadError),
}

/// The check of one stream.
#[derive(Debug, Clone, Serialize)]
pub struct StreamCheck {
    /// The topic checked.
    pub stream: String,
    /// `camera` or `glove`.
    pub kind: String,
    /// What it was checked against, e.g. `/tf:object`.
    pub reference: String,
    /// `ok`, `too_little_motion`, `no_calibration`, `no_reference`, `no_data`.
    pub status: String,
    /// How late the stream's stamps are, ms (subtract to align); only when `ok`.
    pub lag_ms: Option<f64>,
    /// Standard error of the lag, ms.
    pub uncertainty_ms: Option<f64>,
    /// Frames or samples the stream has.
    pub messages: usize,
    /// Camera frames in which the marker was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detected: Option<usize>,
    /// The estimator's figures, when it ran.
    pub estimate: Option<LagEstimate>,
    /// Why a stream could not be checked, for a person.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A session's sync check.
#[derive(Debug, Clone, Serialize)]
pub struct SyncReport {
    pub session: String,
    pub tracker_topic: String,
    pub station: String,
    /// The calibration the cameras were checked through.
    pub calibration: Option<i64>,
    pub camera_params: LagParams,
    pub glove_params: LagParams,
    pub streams: Vec<StreamCheck>,
    /// Set when the file ended early or was damaged (what came before was checked).
    pub damage: Option<String>,
    pub stored: bool,
}

/// What the tracker pass keeps.
struct TrackerSide {
    topic: String,
    marker: Track<3>,
    /// Thumb–index distance, metres.
    aperture: Track<1>,
    /// Fingertip centroid to object, metres.
    hand_to_object: Track<1>,
    damage: Option<String>,
}

/// One camera as the frame pass sees it.
struct CameraSide {
    image_topic: String,
    info: Option<CameraInfo>,
    /// `(stamp_s, detected marker)` per frame.
    frames: Vec<(f64, Option<[f64; 2]>)>,
}

/// Seconds of `stamp_ns` from `origin_ns` (signed: an early stamp is negative).
fn seconds_from(origin_ns: u64, stamp_ns: u64) -> f64 {
    (i128::from(stamp_ns) - i128::from(origin_ns)) as f64 * 1e-9
}

fn read_tracker(path: &Path, station: &str) -> Result<(u64, TrackerSide), SyncError> {
    let mut origin: Option<u64> = None;
    let mut side = TrackerSide {
        topic: String::new(),
        marker: Track::new(MAX_TRACK_GAP_S),
        aperture: Track::new(MAX_TRACK_GAP_S),
        hand_to_object: Track::new(MAX_TRACK_GAP_S),
        damage: None,
    };
    let read = for_each_tracker_sample(path, None, |stamp, transforms| {
        let t = seconds_from(*origin.get_or_insert(stamp), stamp);
        let at = |role: &str| transforms.iter().find(|x| x.child_frame_id == role).map(|x| x.translation_m);
        if let Some(p) = at(station) {
            side.marker.push(t, p);
        }
        if let (Some(thumb), Some(index)) = (at("thumb"), at("index")) {
            let d: f64 = (0..3).map(|i| (index[i] - thumb[i]).powi(2)).sum::<f64>().sqrt();
            side.aperture.push(t, [d]);
            let tips: Vec<[f64; 3]> =
                firmware_host::motion::ROLES[..5].iter().filter_map(|r| at(r)).collect();
            if let Some(object) = at("object") {
                let n = tips.len() as f64;
                let c: [f64; 3] = std::array::from_fn(|i| tips.iter().map(|p| p[i]).sum::<f64>() / n);
                let d: f64 = (0..3).map(|i| (c[i] - object[i]).powi(2)).sum::<f64>().sqrt();
                side.hand_to_object.push(t, [d]);
            }
        }
    })?;
    side.topic = read.topic;
    side.damage = read.damage;
    Ok((origin.unwrap_or(0), side))
}

/// The cameras and gloves of a session file, read in one pass.
struct CheckedStreams {
    /// Per camera device: its frames, one marker detection each.
    cameras: BTreeMap<String, CameraSide>,
    /// Per glove topic: `(stamp_s, mean flexure)`.
    gloves: BTreeMap<String, Vec<(f64, f64)>>,
    /// What of the file could not be read, if anything.
    damage: Option<String>,
}

/// The cameras' frames (one marker detection each) and the gloves' samples, in one pass.
fn read_cameras_and_gloves(path: &Path, origin: u64) -> Result<CheckedStreams, SyncError> {
    let marker_params = session_marker_params();
    let mut cameras: BTreeMap<String, CameraSide> = BTreeMap::new();
    let mut gloves: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let damage = for_each_message(
        path,
        |_, schema| schema == IMAGE_SCHEMA || schema == INFO_SCHEMA || schema == JOINT_STATE_SCHEMA,
        |m| {
            if m.schema == JOINT_STATE_SCHEMA {
                let Ok(js) = JointState::decode(m.data) else { return };
                let n = js.position.len();
                let stamp = Some(js.header.stamp.as_nanos()).filter(|&s| s > 0).unwrap_or(m.log_time_ns);
                if n > 0 {
                    let mean = js.position.iter().sum::<f64>() / n as f64;
                    gloves.entry(m.topic.to_string()).or_default().push((seconds_from(origin, stamp), mean));
                }
                return;
            }
            let Some((device, _)) = m.topic.rsplit_once('/') else { return };
            let cam = cameras.entry(device.to_string()).or_insert_with(|| CameraSide {
                image_topic: String::new(),
                info: None,
                frames: Vec::new(),
            });
            if m.schema == INFO_SCHEMA {
                if cam.info.is_none() {
                    cam.info = CameraInfo::decode(m.data).ok();
                }
                return;
            }
            if cam.image_topic.is_empty() {
                cam.image_topic = m.topic.to_string();
            } else if cam.image_topic != m.topic {
                return;
            }
            let Ok(img) = CompressedImage::decode(m.data) else { return };
            let stamp = Some(img.header.stamp.as_nanos()).filter(|&s| s > 0).unwrap_or(m.log_time_ns);
            let found = grey(&img).ok().and_then(|(w, h, g)| {
                let d = detect_marker(&GrayImage::new(w, h, &g).ok()?, &marker_params).ok()?;
                Some([d.u, d.v])
            });
            cam.frames.push((seconds_from(origin, stamp), found));
        },
    )?;
    Ok(CheckedStreams { cameras, gloves, damage })
}

/// Runs the sync check of `req.session` and stores it when asked.
pub fn sync_check(data: &DataDir, catalog: &Catalog, req: &SyncRequest) -> Result<SyncReport, SyncError> {
    let session = catalog.session(&req.session)?;
    let calibration = match req.calibration {
        Some(id) => Some(catalog.calibration(id)?),
        None => calibration_in_force(catalog, &session.id)?,
    };
    let geometry = calibration.as_ref().map(CameraGeometry::of).transpose().map_err(SyncError::Input)?;
    let path = data.resolve(&session.mcap_path);
    let (origin, tracker) = read_tracker(&path, &req.station)?;

    let CheckedStreams { cameras, gloves, damage } = read_cameras_and_gloves(&path, origin)?;

    let camera_params = LagParams::camera();
    let glove_params = LagParams::glove();
    let mut streams = Vec::new();
    let marker_ref = format!("{}:{}", tracker.topic, req.station);
    for (device, cam) in cameras.into_iter().filter(|(_, c)| !c.frames.is_empty()) {
        let detected = cam.frames.iter().filter(|f| f.1.is_some()).count();
        let mut check = StreamCheck {
            stream: cam.image_topic.clone(),
            kind: "camera".into(),
            reference: marker_ref.clone(),
            status: String::new(),
            lag_ms: None,
            uncertainty_ms: None,
            messages: cam.frames.len(),
            detected: Some(detected),
            estimate: None,
            note: None,
        };
        let Some(geometry) = &geometry else {
            check.status = "no_calibration".into();
            check.note = Some(format!(
                "session {} was recorded with no tracker_camera calibration in force",
                session.id
            ));
            streams.push(check);
            continue;
        };
        if tracker.marker.is_empty() {
            check.status = "no_reference".into();
            check.note =
                Some(format!("the tracker stream {} has no station `{}`", tracker.topic, req.station));
            streams.push(check);
            continue;
        }
        if detected == 0 {
            check.status = "no_data".into();
            check.note = Some("the marker was found in no frame".into());
            streams.push(check);
            continue;
        }
        let right = CameraStream { device, image_topic: cam.image_topic, info: cam.info, frames: Vec::new() }
            .is_right_of_pair();
        let (pinhole, cam_from_tracker) = geometry.camera(right);
        let project = |p: &[f64; 3]| {
            let uv = pinhole.project(&cam_from_tracker.apply(&Vector3::from(*p))).ok()?;
            Some([uv.x, uv.y])
        };
        let est = camera_lag(&tracker.marker, &cam.frames, project, &camera_params);
        streams.push(with_estimate(check, est));
    }
    for (topic, samples) in gloves {
        let mut check = StreamCheck {
            stream: topic,
            kind: "glove".into(),
            reference: format!("{}:thumb-index", tracker.topic),
            status: String::new(),
            lag_ms: None,
            uncertainty_ms: None,
            messages: samples.len(),
            detected: None,
            estimate: None,
            note: None,
        };
        if tracker.aperture.is_empty() {
            check.status = "no_reference".into();
            check.note =
                Some(format!("the tracker stream {} has no `thumb` and `index` stations", tracker.topic));
            streams.push(check);
            continue;
        }
        // away from the object (when the object is tracked)
        let away = |t: f64| {
            tracker.hand_to_object.is_empty()
                || tracker.hand_to_object.at(t).is_some_and(|[d]| d > AWAY_FROM_OBJECT_M)
        };
        let est = signal_lag(&tracker.aperture, &samples, away, &glove_params);
        streams.push(with_estimate(check, est));
    }

    let report = SyncReport {
        session: session.id.clone(),
        tracker_topic: tracker.topic,
        station: req.station.clone(),
        calibration: geometry.as_ref().map(|g| g.calibration),
        camera_params,
        glove_params,
        streams,
        damage: damage.or(tracker.damage),
        stored: req.store,
    };
    if req.store {
        store(catalog, &report, req.job_id)?;
    }
    Ok(report)
}

fn with_estimate(mut check: StreamCheck, est: LagEstimate) -> StreamCheck {
    check.status = est.status.as_str().into();
    check.lag_ms = est.lag_ms;
    check.uncertainty_ms = est.uncertainty_ms;
    if est.status == LagStatus::TooLittleMotion {
        check.note = Some(format!(
            "{} of {} samples move; the lag is not known to within {} ms",
            est.moving,
            est.samples,
            if check.kind == "camera" { LagParams::camera() } else { LagParams::glove() }.max_uncertainty_ms
        ));
    }
    check.estimate = Some(est);
    check
}

fn ms_to_ns(ms: f64) -> i64 {
    (ms * 1e6).round() as i64
}

fn store(catalog: &Catalog, report: &SyncReport, job_id: Option<i64>) -> Result<(), CatalogError> {
    let details: Vec<serde_json::Value> = report
        .streams
        .iter()
        .map(|s| {
            serde_json::json!({
                "check": s,
                "calibration": report.calibration,
                "params": if s.kind == "camera" { report.camera_params } else { report.glove_params },
            })
        })
        .collect();
    let rows: Vec<NewSyncCheck<'_>> = report
        .streams
        .iter()
        .zip(&details)
        .map(|(s, detail)| NewSyncCheck {
            session_id: &report.session,
            stream: &s.stream,
            kind: &s.kind,
            reference: &s.reference,
            status: &s.status,
            lag_ns: s.lag_ms.map(ms_to_ns),
            uncertainty_ns: s.uncertainty_ms.map(|u| ms_to_ns(u).unsigned_abs()),
            samples: s.estimate.as_ref().map_or(s.messages, |e| e.samples) as u64,
            used: s.estimate.as_ref().map_or(0, |e| e.used) as u64,
            detail,
            job_id,
        })
        .collect();
    catalog.replace_sync_checks(&report.session, &rows)
}

/// One line for a stored check, e.g. `/camera_left/image  ok  +12.03 ± 0.04 ms (290 of 300)`.
pub fn describe(row: &SyncCheckRow) -> String {
    match (row.lag_ns, row.uncertainty_ns) {
        (Some(lag), Some(se)) => format!(
            "{:<22} {:<18} {:+8.2} ± {:.2} ms  ({} of {} used, against {})",
            row.stream,
            row.status,
            lag as f64 * 1e-6,
            se as f64 * 1e-6,
            row.used,
            row.samples,
            row.reference
        ),
        _ => format!(
            "{:<22} {:<18} {:>8}  ({} samples, against {})",
            row.stream, row.status, "-", row.samples, row.reference
        ),
    }
}

/// The misfit against the lag of every checked stream, one panel each (SVG text): a sharp dip
/// at the fitted lag is a lag well told, a flat curve too little motion.
pub fn profile_svg(report: &SyncReport) -> String {
    let checked: Vec<(&StreamCheck, &LagEstimate)> = report
        .streams
        .iter()
        .filter_map(|s| Some((s, s.estimate.as_ref().filter(|e| !e.profile.is_empty())?)))
        .collect();
    let (w, h, l, top, gap) = (420.0, 150.0, 60.0, 46.0, 70.0);
    let height = top + checked.len().max(1) as f64 * (h + gap);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{height:.0}" font-family="sans-serif">"#,
        l + w + 30.0
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        out,
        r#"<text x="10" y="22" font-size="14" font-weight="bold">sync check of {} against {}</text>"#,
        report.session, report.tracker_topic
    );
    if checked.is_empty() {
        let _ = writeln!(out, r#"<text x="10" y="60" font-size="12">no stream was fitted</text>"#);
    }
    for (k, (s, e)) in checked.iter().enumerate() {
        let y0 = top + k as f64 * (h + gap);
        let (x_lo, x_hi) = (e.profile[0][0], e.profile[e.profile.len() - 1][0]);
        let y_hi = e.profile.iter().map(|p| p[1]).fold(0.0, f64::max).max(1e-12);
        let sx = |x: f64| l + (x - x_lo) / (x_hi - x_lo).max(1e-9) * w;
        let sy = |y: f64| y0 + 20.0 + h - y / y_hi * h;
        let lag = match (e.fitted_lag_ms, e.uncertainty_ms) {
            (Some(f), Some(u)) => format!("{f:+.2} ± {u:.2} ms"),
            _ => "-".into(),
        };
        let unit = if s.kind == "camera" { "RMS px error of the moving frames" } else { "RMS residual" };
        let _ = writeln!(
            out,
            r#"<text x="{l}" y="{:.1}" font-size="12" font-weight="bold">{} ({}): {lag}, {}</text>"#,
            y0 + 12.0,
            s.stream,
            s.kind,
            s.status
        );
        let _ = writeln!(
            out,
            r##"<rect x="{l}" y="{:.1}" width="{w}" height="{h}" fill="none" stroke="#888"/>"##,
            y0 + 20.0
        );
        let pts: Vec<String> = e.profile.iter().map(|p| format!("{:.1},{:.1}", sx(p[0]), sy(p[1]))).collect();
        let _ = writeln!(
            out,
            r##"<polyline points="{}" fill="none" stroke="#1f77b4" stroke-width="2"/>"##,
            pts.join(" ")
        );
        if let Some(f) = e.fitted_lag_ms {
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#c00" stroke-dasharray="4 3"/>"##,
                y0 + 20.0,
                y0 + 20.0 + h,
                x = sx(f)
            );
        }
        for (x, anchor) in [(x_lo, "start"), ((x_lo + x_hi) / 2.0, "middle"), (x_hi, "end")] {
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="{anchor}">{x:+.0} ms</text>"#,
                sx(x),
                y0 + h + 34.0
            );
        }
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{y_hi:.3}</text><text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">0</text>"#,
            l - 4.0,
            y0 + 24.0,
            l - 4.0,
            y0 + 20.0 + h
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="middle">lag (stamps late by), {unit} against it</text>"#,
            l + w / 2.0,
            y0 + h + 48.0
        );
    }
    out.push_str("</svg>\n");
    out
}
