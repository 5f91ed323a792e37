//! A session's tracker stations drawn into one of its camera frames (PNG) through a
//! tracker_camera calibration, with the bright marker detected in the frame and its distance
//! from the marker station's projection: a direct check of the calibration. `graspdb calibrate
//! project` keeps the arguments and the output.

use std::path::PathBuf;

use nalgebra::Vector3;
use serde::Serialize;

use crate::archive::calibration::{camera_by_name, load_frames, read_cameras, stereo_pair};
use crate::archive::read::ReadError;
use crate::archive::trajectory::{read_trajectory, TrajectoryReadError};
use crate::calibration::serde_mat::mat3_from_rows;
use crate::calibration::session::nearest_sample;
use crate::calibration::{detect_marker, GrayImage, MarkerParams, PinholeCamera, RigidTransform, StereoRig};
use crate::catalog::kinds::TRACKER_CAMERA;
use crate::catalog::{Calibration, Catalog, CatalogError};
use crate::paths::DataDir;
use crate::public_data::DatasetError;
use crate::recognition::posture::draw::{draw_polygon, draw_text};
use crate::recognition::posture::RgbPixels;

/// What to draw.
#[derive(Debug, Clone)]
pub struct ProjectionRequest {
    /// Session id (or unique prefix).
    pub session: String,
    /// The tracker_camera calibration to draw through (default: the one in force for the session).
    pub calibration: Option<i64>,
    /// Camera device of the session (default: the left camera of the stereo pair).
    pub camera: Option<String>,
    /// Frame time, seconds from the camera's first frame (default: the middle frame).
    pub time_s: Option<f64>,
    /// Marker station (role) whose projection is compared with the detected marker.
    pub station: String,
    /// Output PNG (default: `<session>-projection.png` in the current directory).
    pub out: Option<PathBuf>,
}

/// Errors of a projection.
#[derive(Debug, thiserror::Error)]
pub enum ProjectionError {
    /// The request or the session does not allow a projection (the caller's to fix).
    #[error("{0}")]
    Input(String),
    /// No calibration given, and none was in force when the session was recorded.
    #[error("session {session} was recorded with no {TRACKER_CAMERA} calibration in force")]
    NoCalibration { session: String },
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Trajectory(#[from] TrajectoryReadError),
    #[error(transparent)]
    Image(#[from] DatasetError),
    #[error("{what} does not decode")]
    Decode {
        what: String,
        #[source]
        source: image::ImageError,
    },
}

fn input(message: String) -> ProjectionError {
    ProjectionError::Input(message)
}

/// One station drawn.
#[derive(Debug, Clone, Serialize)]
pub struct ProjectedStation {
    pub role: String,
    pub tracker_m: [f64; 3],
    /// None when it falls behind the camera.
    pub pixel: Option<[f64; 2]>,
}

/// A drawn projection.
#[derive(Debug, Clone, Serialize)]
pub struct Projection {
    pub session: String,
    pub calibration: i64,
    pub camera: String,
    pub frame_time_s: f64,
    /// Time from the frame to the tracker sample drawn, ms.
    pub tracker_offset_ms: f64,
    pub png: String,
    pub stations: Vec<ProjectedStation>,
    /// The bright marker found in the frame, if any, and its distance from the marker
    /// station's projection: a direct check of the calibration.
    pub marker_detected_px: Option<[f64; 2]>,
    pub marker_error_px: Option<f64>,
}

/// Distinct colours per station, in `ROLES` order (thumb … object).
const STATION_COLOURS: [[u8; 3]; 7] = [
    [255, 80, 80],
    [255, 170, 0],
    [240, 240, 0],
    [80, 220, 80],
    [0, 200, 255],
    [255, 0, 255],
    [255, 255, 255],
];

/// The newest tracker_camera calibration that was in force when session `session_id` was
/// recorded, if any.
pub fn calibration_in_force(
    catalog: &Catalog,
    session_id: &str,
) -> Result<Option<Calibration>, CatalogError> {
    Ok(catalog
        .session_calibrations(session_id)?
        .into_iter()
        .filter(|c| c.kind == TRACKER_CAMERA)
        .max_by_key(|c| c.id))
}

/// What a tracker_camera calibration says about the cameras: the stereo rig and where the
/// left camera is in the tracker frame.
#[derive(Debug, Clone)]
pub struct CameraGeometry {
    pub calibration: i64,
    pub rig: StereoRig,
    pub left_from_tracker: RigidTransform,
}

impl CameraGeometry {
    /// The geometry of a stored calibration; the message says what is wrong with it.
    pub fn of(calibration: &Calibration) -> Result<Self, String> {
        if calibration.kind != TRACKER_CAMERA {
            return Err(format!(
                "calibration {} is a {}, not a {TRACKER_CAMERA}",
                calibration.id, calibration.kind
            ));
        }
        let bad = |what: &str| format!("calibration {}: {what} missing or malformed", calibration.id);
        let x = calibration.params.get("camera_from_tracker").ok_or_else(|| bad("camera_from_tracker"))?;
        let rows: [[f64; 3]; 3] = serde_json::from_value(x.get("rotation").cloned().unwrap_or_default())
            .map_err(|_| bad("rotation"))?;
        let t: [f64; 3] = serde_json::from_value(x.get("translation").cloned().unwrap_or_default())
            .map_err(|_| bad("translation"))?;
        let rig: StereoRig =
            serde_json::from_value(calibration.params.get("stereo").cloned().unwrap_or_default())
                .map_err(|_| bad("stereo"))?;
        let left_from_tracker = RigidTransform::new(mat3_from_rows(&rows), Vector3::from(t));
        Ok(CameraGeometry { calibration: calibration.id, rig, left_from_tracker })
    }

    /// The model of the left (or right) camera and the transform into its frame.
    pub fn camera(&self, right: bool) -> (PinholeCamera, RigidTransform) {
        if right {
            (self.rig.right.clone(), self.rig.right_from_left.compose(&self.left_from_tracker))
        } else {
            (self.rig.left.clone(), self.left_from_tracker)
        }
    }
}

/// Finds the marker in `img` and draws it (a cross), then each station as a coloured ring
/// with its role; returns where the marker was found.
fn draw_marker_and_stations(img: &mut RgbPixels, stations: &[ProjectedStation]) -> Option<[f64; 2]> {
    let grey: Vec<u8> = img
        .data
        .chunks_exact(3)
        .map(|c| ((u16::from(c[0]) * 77 + u16::from(c[1]) * 150 + u16::from(c[2]) * 29) >> 8) as u8)
        .collect();
    let detected = GrayImage::new(img.width, img.height, &grey)
        .ok()
        .and_then(|g| detect_marker(&g, &MarkerParams::default()).ok())
        .map(|d| [d.u, d.v]);
    if let Some([u, v]) = detected {
        draw_polygon(img, &[[u - 12.0, v], [u + 12.0, v]], [0, 0, 0]);
        draw_polygon(img, &[[u, v - 12.0], [u, v + 12.0]], [0, 0, 0]);
    }
    let roles = firmware_host::motion::ROLES;
    for s in stations {
        let Some([u, v]) = s.pixel else { continue };
        let colour =
            roles.iter().position(|r| *r == s.role).map_or(STATION_COLOURS[6], |k| STATION_COLOURS[k]);
        for radius in [7.0, 8.0] {
            let ring: Vec<[f64; 2]> = (0..32)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 32.0;
                    [u + radius * a.cos(), v + radius * a.sin()]
                })
                .collect();
            draw_polygon(img, &ring, colour);
        }
        if u >= 0.0 && v >= 0.0 {
            draw_text(
                img,
                u as usize + 10,
                (v as usize).saturating_sub(3),
                &s.role.to_uppercase(),
                colour,
                1,
            );
        }
    }
    detected
}

/// Draws the stations of `req.session` into a frame of its camera and writes the PNG.
pub fn project(
    data: &DataDir,
    catalog: &Catalog,
    req: &ProjectionRequest,
) -> Result<Projection, ProjectionError> {
    let session = catalog.session(&req.session)?;
    let calibration = match req.calibration {
        Some(id) => catalog.calibration(id)?,
        None => calibration_in_force(catalog, &session.id)?
            .ok_or_else(|| ProjectionError::NoCalibration { session: session.id.clone() })?,
    };
    let geometry = CameraGeometry::of(&calibration).map_err(input)?;

    let path = data.resolve(&session.mcap_path);
    let (cams, _) = read_cameras(&path)?;
    let cam = match &req.camera {
        Some(name) => camera_by_name(&cams, name).map_err(|e| input(format!("{}: {e}", path.display())))?,
        None => match stereo_pair(&cams, None, None) {
            Ok((l, _)) => l,
            Err(e) => {
                cams.first().ok_or_else(|| input(format!("{}: no camera frames ({e})", path.display())))?
            }
        },
    };
    let (pinhole, cam_from_tracker) = geometry.camera(cam.is_right_of_pair());
    let t0 = cam.frames.first().map(|f| f.stamp_ns).unwrap_or(0);
    let stamps: Vec<u64> = cam.frames.iter().map(|f| f.stamp_ns).collect();
    let k = match req.time_s {
        Some(s) if s.is_finite() && s >= 0.0 => nearest_sample(&stamps, t0 + (s * 1e9) as u64).unwrap_or(0),
        Some(s) => return Err(input(format!("frame time {s}: expected seconds ≥ 0"))),
        None => stamps.len() / 2,
    };
    let at = *cam.frames.get(k).ok_or_else(|| input(format!("{}: no frame {k}", cam.image_topic)))?;
    let stamp = &at.stamp_ns;
    let frame = load_frames(&path, &[(cam.image_topic.as_str(), at.index)])?
        .remove(&(cam.image_topic.clone(), at.index))
        .ok_or_else(|| input(format!("{} frame {k} is not in the file", cam.image_topic)))?;
    let decoded = image::load_from_memory(&frame.data)
        .map_err(|source| ProjectionError::Decode { what: format!("{} frame {k}", cam.image_topic), source })?
        .to_rgb8();
    let mut img = RgbPixels {
        width: decoded.width() as usize,
        height: decoded.height() as usize,
        data: decoded.into_raw(),
    };

    let traj = read_trajectory(&path, None)?;
    let ts: Vec<u64> = traj.trajectory.t_s.iter().map(|s| traj.t0_ns + (s * 1e9).round() as u64).collect();
    let i = nearest_sample(&ts, *stamp)
        .ok_or_else(|| input(format!("{}: no tracker samples", path.display())))?;
    let mut stations = Vec::new();
    for (role, positions) in &traj.trajectory.roles {
        let p = positions[i];
        let in_cam = cam_from_tracker.apply(&Vector3::from(p));
        let pixel = pinhole.project(&in_cam).ok().map(|uv| [uv.x, uv.y]);
        stations.push(ProjectedStation { role: role.clone(), tracker_m: p, pixel });
    }
    let detected = draw_marker_and_stations(&mut img, &stations);
    let legend = format!(
        "CALIBRATION {}  {}  T {:.2} S",
        calibration.id,
        cam.device.trim_start_matches('/').to_uppercase(),
        (*stamp - t0) as f64 * 1e-9
    );
    draw_text(&mut img, 6, 6, &legend, [255, 255, 255], 2);
    let marker_error_px =
        match (detected, stations.iter().find(|s| s.role == req.station).and_then(|s| s.pixel)) {
            (Some(d), Some(p)) => Some(((d[0] - p[0]).powi(2) + (d[1] - p[1]).powi(2)).sqrt()),
            _ => None,
        };
    let png = req.out.clone().unwrap_or_else(|| PathBuf::from(format!("{}-projection.png", session.id)));
    crate::public_data::images::save_png(&img, &png)?;
    Ok(Projection {
        session: session.id.clone(),
        calibration: calibration.id,
        camera: cam.device.clone(),
        frame_time_s: (*stamp - t0) as f64 * 1e-9,
        tracker_offset_ms: (ts[i] as f64 - *stamp as f64) * 1e-6,
        png: png.display().to_string(),
        stations,
        marker_detected_px: detected,
        marker_error_px,
    })
}
