//! The tracker-to-camera calibration workflow shared by `graspdb calibrate tracker-camera`
//! and `POST /api/v1/calibrations`: inputs (a correspondence CSV, or a recorded calibration
//! session) → `calibration::calibrate` → a versioned catalog row with its inputs.

use serde::Serialize;

use crate::archive::calibration::{
    session_correspondences, SessionCalibrationError, SessionCalibrationOptions, SessionCorrespondences,
};
use crate::calibration::{
    calibrate, parse_correspondences_csv, parse_opencv_stereo, CalibrationOptions, CalibrationResult,
    Correspondences, ErrorVsNParams, RansacParams, StereoRig,
};
use crate::catalog::kinds::TRACKER_CAMERA;
use crate::catalog::{Calibration, Catalog, CatalogError, NewCalibration};
use crate::paths::DataDir;

/// Where the correspondences come from.
#[derive(Debug, Clone)]
pub enum Input {
    /// CSV text (`tracker_x,…,left_u,left_v,right_u,right_v` or `…,camera_x,camera_y,camera_z`)
    /// and where it was read from.
    Csv { text: String, source: String },
    /// A recorded calibration session (id or unique prefix).
    Session { id: String, options: SessionCalibrationOptions },
}

/// One calibration request.
#[derive(Debug, Clone)]
pub struct Request {
    pub input: Input,
    /// OpenCV stereo YAML and where it came from; required for a CSV, optional for a
    /// session (default: the session's recorded `CameraInfo`s).
    pub stereo: Option<(String, String)>,
    /// Rig name the calibration belongs to (the cameras' `rig`).
    pub device: String,
    pub ransac_threshold_m: Option<f64>,
    pub refine_pose: bool,
    pub error_vs_n: Vec<usize>,
    pub draws: usize,
    pub seed: u64,
    pub dry_run: bool,
}

/// Errors: the input is wrong (the caller's to fix), or the catalog failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error("{0}")]
    Input(String),
    #[error("session {0} not found")]
    SessionNotFound(String),
    #[error(transparent)]
    Catalog(#[from] CatalogError),
}

/// The stored row, when one was stored.
#[derive(Debug, Clone, Serialize)]
pub struct StoredRef {
    pub id: i64,
    pub version: i64,
    pub device: String,
}

/// What a calibration run gives.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    pub calibration: Option<StoredRef>,
    #[serde(flatten)]
    pub result: CalibrationResult,
    /// For a session: the still positions and what was found at each.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub session: Option<SessionCorrespondences>,
    /// Where the stereo model came from.
    pub stereo_source: String,
}

fn input_err(e: impl std::fmt::Display) -> CalibrateError {
    CalibrateError::Input(e.to_string())
}

/// Runs one calibration; stores it unless `dry_run`. Nothing is stored on any error.
pub fn tracker_camera(
    data: &DataDir,
    catalog: &mut Catalog,
    req: &Request,
) -> Result<Outcome, CalibrateError> {
    let parsed_stereo = match &req.stereo {
        Some((text, source)) => {
            Some(parse_opencv_stereo(text).map_err(|e| CalibrateError::Input(format!("{source}: {e}")))?)
        }
        None => None,
    };
    let (correspondences, session, session_id, rig_and_source): (Correspondences, _, _, (StereoRig, String)) =
        match &req.input {
            Input::Csv { text, source } => {
                let c = parse_correspondences_csv(text)
                    .map_err(|e| CalibrateError::Input(format!("{source}: {e}")))?;
                let Some(rig) = parsed_stereo else {
                    return Err(CalibrateError::Input(
                        "a correspondence CSV needs the stereo model (--stereo)".into(),
                    ));
                };
                let src = req.stereo.as_ref().map(|s| s.1.clone()).unwrap_or_default();
                (c, None, None, (rig, src))
            }
            Input::Session { id, options } => {
                let s = match catalog.session(id) {
                    Ok(s) => s,
                    Err(CatalogError::NotFound { .. }) => {
                        return Err(CalibrateError::SessionNotFound(id.clone()))
                    }
                    Err(e) => return Err(e.into()),
                };
                let path = data.resolve(&s.mcap_path);
                let found = session_correspondences(&path, options)
                    .map_err(|e: SessionCalibrationError| input_err(e))?;
                let rig = match (parsed_stereo, &found.rig) {
                    (Some(r), _) => (r, req.stereo.as_ref().map(|s| s.1.clone()).unwrap_or_default()),
                    (None, Some(r)) => (r.clone(), format!("CameraInfo of {} and {}", found.left_topic, found.right_topic)),
                    (None, None) => {
                        return Err(CalibrateError::Input(format!(
                            "session {}: its cameras carry no usable CameraInfo; give the stereo model (--stereo)",
                            s.id
                        )))
                    }
                };
                (Correspondences::Stereo(found.correspondences.clone()), Some(found), Some(s.id), rig)
            }
        };
    let (rig, stereo_source) = rig_and_source;
    let options = CalibrationOptions {
        ransac: req.ransac_threshold_m.map(|t| RansacParams {
            threshold_m: t,
            seed: req.seed,
            ..Default::default()
        }),
        refine_pose: req.refine_pose,
        error_vs_n: Some(ErrorVsNParams { ns: req.error_vs_n.clone(), draws: req.draws, seed: req.seed }),
        ..Default::default()
    };
    let result = calibrate(&correspondences, &rig, &options)
        .map_err(|e| CalibrateError::Input(format!("calibration failed, nothing stored: {e}")))?;
    let calibration = if req.dry_run {
        None
    } else {
        let c = store(
            catalog,
            req,
            &rig,
            &stereo_source,
            &result,
            &correspondences,
            session_id.as_deref(),
            session.as_ref(),
        )?;
        Some(StoredRef { id: c.id, version: c.version, device: c.device })
    };
    Ok(Outcome { calibration, result, session, stereo_source })
}

/// The correspondences as the CSV the procedure reads, so a stored calibration can be re-run.
pub fn correspondences_csv(c: &Correspondences) -> String {
    let mut s = String::new();
    match c {
        Correspondences::Stereo(v) => {
            s.push_str("tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n");
            for p in v {
                s.push_str(&format!(
                    "{},{},{},{},{},{},{}\n",
                    p.tracker[0], p.tracker[1], p.tracker[2], p.left[0], p.left[1], p.right[0], p.right[1]
                ));
            }
        }
        Correspondences::Camera(v) => {
            s.push_str("tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z\n");
            for p in v {
                s.push_str(&format!(
                    "{},{},{},{},{},{}\n",
                    p.tracker[0], p.tracker[1], p.tracker[2], p.camera[0], p.camera[1], p.camera[2]
                ));
            }
        }
    }
    s
}

fn sha256_text(text: &str) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(text.as_bytes()))
}

#[allow(clippy::too_many_arguments)]
fn store(
    catalog: &mut Catalog,
    req: &Request,
    rig: &StereoRig,
    stereo_source: &str,
    r: &CalibrationResult,
    correspondences: &Correspondences,
    session_id: Option<&str>,
    session: Option<&SessionCorrespondences>,
) -> Result<Calibration, CatalogError> {
    let params = serde_json::json!({
        "camera_from_tracker": {
            "rotation": r.rotation,
            "translation": r.translation,
            "quaternion_wxyz": r.quaternion,
        },
        "stereo": rig,
        "method": if req.refine_pose { "arun+pose_refinement" } else { "arun" },
    });
    let csv = correspondences_csv(correspondences);
    let mut inputs = serde_json::json!({
        "points_csv": csv,
        "points_sha256": sha256_text(&csv),
        "stereo_source": stereo_source,
        "stereo_yaml": req.stereo.as_ref().map(|s| s.0.clone()),
        "ransac_threshold_m": req.ransac_threshold_m,
    });
    if let Input::Csv { source, .. } = &req.input {
        inputs["points_file"] = serde_json::json!(source);
    }
    if let (Some(id), Some(s)) = (session_id, session) {
        inputs["session"] = serde_json::json!(id);
        inputs["station"] = serde_json::json!(s.station);
        inputs["left_topic"] = serde_json::json!(s.left_topic);
        inputs["right_topic"] = serde_json::json!(s.right_topic);
        inputs["stills"] = serde_json::json!(s.stills);
    }
    let quality = serde_json::json!({
        "mean_error_px": r.mean_error_px,
        "sd_error_px": r.sd_error_px,
        "mean_error_right_px": r.mean_error_right_px,
        "sd_error_right_px": r.sd_error_right_px,
        "rms_residual_m": r.rms_residual_m,
        "n_points": r.n_points,
        "rejected": r.rejected,
        "error_vs_n": r.error_vs_n,
    });
    catalog.add_calibration(&NewCalibration {
        kind: TRACKER_CAMERA,
        device: &req.device,
        subject_id: None,
        params: &params,
        inputs: &inputs,
        quality: &quality,
    })
}
