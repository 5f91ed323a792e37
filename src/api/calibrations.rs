//! `/api/v1/calibrations`: stored calibrations, and tracker-to-camera calibration runs
//! (the same workflow as `graspdb calibrate tracker-camera`, see `crate::workflows::tracker_camera`).

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

use super::sessions::CalibrationOut;
use super::{validate, ApiError, ApiJson, ApiPath, ApiQuery, AppState};
use crate::archive::calibration::SessionCalibrationOptions;
use crate::calibration::session::SessionCalibrationParams;
use crate::workflows::tracker_camera::{CalibrateError, Input, Request};

/// Longest correspondence CSV or stereo YAML accepted, bytes.
const MAX_TEXT_BYTES: usize = 1 << 20;

/// A tracker-to-camera calibration run. Give exactly one of `points_csv` and `session`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCalibrationRun {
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
    /// Rig name (the cameras' `rig`); default `stereo`.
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
    Ok(Json(all.into_iter().map(Into::into).collect()))
}

/// One calibration.
#[utoipa::path(get, path = "/api/v1/calibrations/{id}", tag = "calibrations",
    params(("id" = i64, Path, description = "Calibration id")),
    responses((status = 200, description = "The calibration", body = CalibrationOut)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<CalibrationOut>, ApiError> {
    Ok(Json(state.db(move |c| Ok(c.calibration(id)?)).await?.into()))
}

fn request_of(body: NewCalibrationRun) -> Result<Request, ApiError> {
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

/// Runs a tracker-to-camera calibration and stores it (in force for new sessions of the
/// rig). The answer is what `graspdb calibrate tracker-camera --json` prints: `calibration`
/// (the stored row), `rotation`, `translation`, `quaternion`, `mean_error_px`, `sd_error_px`,
/// `n_points`, `error_vs_n`, and for a session its still positions.
#[utoipa::path(post, path = "/api/v1/calibrations", tag = "calibrations", request_body = NewCalibrationRun,
    responses((status = 201, description = "Calibrated and stored", body = Object),
              (status = 200, description = "Calibrated (dry run, nothing stored)", body = Object),
              (status = 404, description = "No such session", body = super::error::ErrorBody),
              (status = 422, description = "Unusable input (nothing stored)", body = super::error::ErrorBody)))]
pub async fn run(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewCalibrationRun>,
) -> Result<(StatusCode, Json<serde_json::Value>), ApiError> {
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
