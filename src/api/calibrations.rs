//! `/api/v1/calibrations`: stored calibrations, and calibration runs: tracker-to-camera (the
//! same workflow as `graspdb calibrate tracker-camera`, see `crate::workflows::tracker_camera`)
//! and a subject's glove ranges (`kind: glove_range`, as `graspdb calibrate glove`, see
//! `crate::workflows::glove`).

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

use super::contract::{out, CalibrationOut};
use super::{validate, ApiError, ApiJson, ApiPath, ApiQuery, AppState};
use crate::archive::calibration::SessionCalibrationOptions;
use crate::calibration::session::SessionCalibrationParams;
use crate::capture::supervisor::SupervisorError;
use crate::workflows::glove::{glove_device, record_glove_range, store_glove_range, GloveError};
use crate::workflows::tracker_camera::{CalibrateError, Input, Request};

/// Longest correspondence CSV or stereo YAML accepted, bytes.
const MAX_TEXT_BYTES: usize = 1 << 20;

/// Glove streaming time: default, and the accepted range, seconds.
const GLOVE_DEFAULT_SECS: f64 = 6.0;
const GLOVE_MIN_SECS: f64 = 0.5;
const GLOVE_MAX_SECS: f64 = 120.0;

/// What a run calibrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunKind {
    /// Tracker -> stereo camera extrinsics (the default).
    TrackerCamera,
    /// A subject's glove ranges: the glove streams while the hand opens fully and makes a fist.
    GloveRange,
}

/// A calibration run. `kind` `tracker_camera` (default): give exactly one of `points_csv` and
/// `session`. `kind` `glove_range`: give `subject`, and optionally `device` (the glove of the
/// config, default the first `glove5dt`) and `duration_secs`; no other field.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCalibrationRun {
    /// `tracker_camera` (default) or `glove_range`.
    pub kind: Option<RunKind>,
    /// With `glove_range`: the subject code the range is stored for (registered if new).
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub subject: Option<String>,
    /// With `glove_range`: how long the glove streams, seconds (default 6); open the hand
    /// fully and make a fist, several times.
    #[schema(minimum = 0.5, maximum = 120.0)]
    pub duration_secs: Option<f64>,
    /// Correspondences as CSV text: `tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v`
    /// (metres, pixels) or `tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z`.
    #[schema(max_length = 1048576)]
    pub points_csv: Option<String>,
    /// A recorded calibration session (id or unique prefix): the taped marker station held
    /// still at several positions in view of both cameras.
    #[schema(pattern = "^[A-Za-z0-9_-]{1,64}$")]
    pub session: Option<String>,
    /// OpenCV FileStorage stereo YAML (`K1 D1 K2 D2 R T image_width image_height`). Required
    /// with `points_csv`; with `session` the session's recorded CameraInfo is used when absent.
    #[schema(max_length = 1048576)]
    pub stereo_yaml: Option<String>,
    /// Rig name (the cameras' `rig`); default `stereo`. With `glove_range`: the glove device
    /// of the config (default: the first `glove5dt`).
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub device: Option<String>,
    /// Marker station role, with `session`; default `object`.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub station: Option<String>,
    /// Camera devices of the session; both or neither.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub left: Option<String>,
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub right: Option<String>,
    /// RANSAC 3D residual threshold, metres (no RANSAC when absent).
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub ransac_threshold_m: Option<f64>,
    /// Refine the pose on the pixel reprojection error after Arun's fit (default true).
    pub refine_pose: Option<bool>,
    /// Subset sizes of the AE-vs-N table (default 7, 10, 13, 15).
    #[schema(max_items = 20)]
    pub error_vs_n: Option<Vec<u32>>,
    /// Random subsets per N (default 50).
    #[schema(minimum = 1, maximum = 1000)]
    pub draws: Option<u32>,
    pub seed: Option<u64>,
    /// Compute and answer, store nothing (200 instead of 201).
    pub dry_run: Option<bool>,
}

/// Filter of the list.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    /// Only this kind (`tracker_camera`, `glove_range`); another value lists nothing.
    pub kind: Option<String>,
}

pub fn routes() -> Router<AppState> {
    Router::new().route("/calibrations", get(list).post(run)).route("/calibrations/{id}", get(show))
}

/// Stored calibrations, newest first.
#[utoipa::path(get, path = "/api/v1/calibrations", tag = "calibrations", params(ListQuery),
    responses((status = 200, description = "Calibrations", body = Vec<CalibrationOut>)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<Vec<CalibrationOut>>, ApiError> {
    let all = state.db(move |c| Ok(c.list_calibrations(q.kind.as_deref())?)).await?;
    Ok(Json(out(&all)))
}

/// One calibration.
#[utoipa::path(get, path = "/api/v1/calibrations/{id}", tag = "calibrations",
    params(("id" = i64, Path, description = "Calibration id")),
    responses((status = 200, description = "The calibration", body = CalibrationOut)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<CalibrationOut>, ApiError> {
    Ok(Json((&state.db(move |c| Ok(c.calibration(id)?)).await?).into()))
}

fn request_of(body: NewCalibrationRun) -> Result<Request, ApiError> {
    if body.subject.is_some() || body.duration_secs.is_some() {
        return Err(ApiError::unprocessable("subject and duration_secs go with kind glove_range"));
    }
    let input = match (body.points_csv, body.session) {
        (Some(_), Some(_)) => {
            return Err(ApiError::unprocessable("give one of points_csv and session, not both"))
        }
        (None, None) => return Err(ApiError::unprocessable("give points_csv or session")),
        (Some(text), None) => {
            if text.len() > MAX_TEXT_BYTES {
                return Err(ApiError::unprocessable(format!("points_csv: at most {MAX_TEXT_BYTES} bytes")));
            }
            Input::Csv { text, source: "points_csv".into() }
        }
        (None, Some(id)) => {
            validate::name("session", &id)?;
            let station = body.station.unwrap_or_else(|| "object".into());
            validate::name("station", &station)?;
            for cam in body.left.iter().chain(&body.right) {
                validate::name("camera", cam)?;
            }
            if body.left.is_some() != body.right.is_some() {
                return Err(ApiError::unprocessable("give both left and right, or neither"));
            }
            Input::Session {
                id,
                options: SessionCalibrationOptions {
                    station,
                    left: body.left,
                    right: body.right,
                    params: SessionCalibrationParams::default(),
                    ..Default::default()
                },
            }
        }
    };
    if body.stereo_yaml.as_ref().is_some_and(|y| y.len() > MAX_TEXT_BYTES) {
        return Err(ApiError::unprocessable(format!("stereo_yaml: at most {MAX_TEXT_BYTES} bytes")));
    }
    let device = body.device.unwrap_or_else(|| "stereo".into());
    validate::name("device", &device)?;
    if let Some(t) = body.ransac_threshold_m {
        if !(t.is_finite() && t > 0.0 && t <= 10.0) {
            return Err(ApiError::unprocessable("ransac_threshold_m: a number in (0, 10] metres"));
        }
    }
    let error_vs_n: Vec<usize> =
        body.error_vs_n.unwrap_or_else(|| vec![7, 10, 13, 15]).into_iter().map(|n| n as usize).collect();
    if error_vs_n.len() > 20 {
        return Err(ApiError::unprocessable("error_vs_n: at most 20 sizes"));
    }
    let draws = body.draws.unwrap_or(50);
    if !(1..=1000).contains(&draws) {
        return Err(ApiError::unprocessable("draws: 1 to 1000"));
    }
    Ok(Request {
        input,
        stereo: body.stereo_yaml.map(|y| (y, "stereo_yaml".into())),
        device,
        ransac_threshold_m: body.ransac_threshold_m,
        refine_pose: body.refine_pose.unwrap_or(true),
        error_vs_n,
        draws: draws as usize,
        seed: body.seed.unwrap_or(1),
        dry_run: body.dry_run.unwrap_or(false),
    })
}

/// A glove run: which device, whose range, how long.
struct GloveRun {
    subject: String,
    device: Option<String>,
    duration: std::time::Duration,
}

fn glove_run_of(body: NewCalibrationRun) -> Result<GloveRun, ApiError> {
    let others = [
        ("points_csv", body.points_csv.is_some()),
        ("session", body.session.is_some()),
        ("stereo_yaml", body.stereo_yaml.is_some()),
        ("station", body.station.is_some()),
        ("left", body.left.is_some()),
        ("right", body.right.is_some()),
        ("ransac_threshold_m", body.ransac_threshold_m.is_some()),
        ("refine_pose", body.refine_pose.is_some()),
        ("error_vs_n", body.error_vs_n.is_some()),
        ("draws", body.draws.is_some()),
        ("seed", body.seed.is_some()),
        ("dry_run", body.dry_run.is_some()),
    ];
    if let Some((field, _)) = others.iter().find(|(_, given)| *given) {
        return Err(ApiError::unprocessable(format!("{field} does not go with kind glove_range")));
    }
    let subject =
        body.subject.ok_or_else(|| ApiError::unprocessable("subject: required with kind glove_range"))?;
    validate::name("subject", &subject)?;
    if let Some(d) = &body.device {
        validate::name("device", d)?;
    }
    let secs = body.duration_secs.unwrap_or(GLOVE_DEFAULT_SECS);
    if !(secs.is_finite() && (GLOVE_MIN_SECS..=GLOVE_MAX_SECS).contains(&secs)) {
        return Err(ApiError::unprocessable(format!(
            "duration_secs: {GLOVE_MIN_SECS} to {GLOVE_MAX_SECS} seconds"
        )));
    }
    Ok(GloveRun { subject, device: body.device, duration: std::time::Duration::from_secs_f64(secs) })
}

fn glove_error(e: GloveError) -> ApiError {
    match e {
        GloveError::NotConfigured(_) | GloveError::NoRange(_) => ApiError::unprocessable(e.to_string()),
        // A glove that does not open or stream is the box's problem, and may pass (unplugged).
        GloveError::Device { .. } => {
            ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", e.to_string())
        }
        GloveError::Catalog(e) => e.into(),
    }
}

/// Streams the glove on the blocking pool (no catalog connection held meanwhile), then
/// stores the range.
async fn run_glove(state: AppState, run: GloveRun) -> Result<serde_json::Value, ApiError> {
    let supervisor = state.supervisor().clone();
    let name = glove_device(supervisor.config(), run.device.as_deref()).map_err(glove_error)?.0.to_string();
    // Taken through the supervisor: a session start needing the glove is refused (409) until
    // the calibration ends. A `graspdb calibrate glove` in another process is not seen.
    let taken = supervisor.reserve(&name, "glove calibration").map_err(|e| match e {
        SupervisorError::Busy { sessions, .. } if !sessions.is_empty() => ApiError::new(
            StatusCode::CONFLICT,
            "device_busy",
            format!("device {name} is recording session {}; stop it first", sessions.join(", ")),
        ),
        SupervisorError::Busy { .. } => ApiError::new(
            StatusCode::CONFLICT,
            "device_busy",
            format!("device {name} is being calibrated by another request"),
        ),
        e => e.into(),
    })?;
    let duration = run.duration;
    let recording = tokio::task::spawn_blocking(move || {
        let _taken = taken;
        record_glove_range(supervisor.config(), Some(&name), duration, |_| {})
    })
    .await
    .map_err(|e| ApiError::internal(format!("the glove calibration task failed: {e}")))?
    .map_err(glove_error)?;
    let subject = run.subject;
    let stored = state.db(move |c| Ok(store_glove_range(c, &subject, &recording)?)).await?;
    serde_json::to_value(&stored).map_err(|e| ApiError::internal(format!("encoding the result: {e}")))
}

/// Runs a calibration and stores it. `tracker_camera` (in force for new sessions of the rig):
/// the answer is what `graspdb calibrate tracker-camera --json` prints: `calibration` (the
/// stored row), `rotation`, `translation`, `quaternion`, `mean_error_px`, `sd_error_px`,
/// `n_points`, `error_vs_n`, and for a session its still positions. `glove_range` (applied to
/// the subject's next sessions; the request lasts `duration_secs`): the answer is the stored
/// calibration, as `graspdb calibrate glove --json` prints it (`params.min`, `params.max` per
/// finger, `inputs.samples`).
#[utoipa::path(post, path = "/api/v1/calibrations", tag = "calibrations", request_body = NewCalibrationRun,
    responses((status = 201, description = "Calibrated and stored", body = Object),
              (status = 200, description = "Calibrated (dry run, nothing stored)", body = Object),
              (status = 404, description = "No such session", body = super::error::ErrorBody),
              (status = 409, description = "The glove is recording a session, or being calibrated (`device_busy`)", body = super::error::ErrorBody),
              (status = 422, description = "Unusable input, or no such glove in the config (nothing stored)", body = super::error::ErrorBody),
              (status = 503, description = "The glove does not open or stream", body = super::error::ErrorBody)))]
pub async fn run(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewCalibrationRun>,
) -> Result<(StatusCode, Json<serde_json::Value>), ApiError> {
    if body.kind == Some(RunKind::GloveRange) {
        let run = glove_run_of(body)?;
        return Ok((StatusCode::CREATED, Json(run_glove(state, run).await?)));
    }
    let req = request_of(body)?;
    let data = state.data().clone();
    let dry = req.dry_run;
    let outcome = state
        .db(move |c| {
            crate::workflows::tracker_camera::tracker_camera(&data, c, &req).map_err(|e| match e {
                CalibrateError::Input(m) => ApiError::unprocessable(m),
                CalibrateError::SessionNotFound(_) => ApiError::not_found(e.to_string()),
                CalibrateError::Catalog(e) => e.into(),
            })
        })
        .await?;
    let value = serde_json::to_value(&outcome)
        .map_err(|e| ApiError::internal(format!("encoding the result: {e}")))?;
    Ok((if dry { StatusCode::OK } else { StatusCode::CREATED }, Json(value)))
}
