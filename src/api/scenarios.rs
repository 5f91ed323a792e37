//! `/api/v1/scenarios`: a grasping task with its object and the devices it records.

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use utoipa::ToSchema;

use super::contract::{out, ScenarioOut};
use super::{schemas, validate, ApiError, ApiJson, ApiPath, AppState};
use crate::catalog::ScenarioPatch;

/// A new scenario. Only `name` is required.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewScenario {
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$", example = "mug-top")]
    pub name: String,
    #[serde(default)]
    #[schema(
        pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$",
        example = "take the mug from the top"
    )]
    pub task: String,
    #[serde(default)]
    #[schema(pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$", example = "mug")]
    pub object: String,
    /// Device names; empty, the default: every configured device. Starting a session of a
    /// scenario that names a device this box does not have is refused (422).
    #[serde(default)]
    #[schema(schema_with = schemas::device_set)]
    pub device_set: Vec<String>,
}

/// Changes to a scenario; absent fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateScenario {
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub name: Option<String>,
    #[schema(pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$")]
    pub task: Option<String>,
    #[schema(pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$")]
    pub object: Option<String>,
    #[schema(schema_with = schemas::device_set_opt)]
    pub device_set: Option<Vec<String>>,
}

pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/scenarios", get(list).post(create))
        .route("/scenarios/{id}", get(show).patch(update))
}

/// Device names are checked for form only: a scenario may name a device this box lacks
/// (configs change); starting a session of it is refused then (422).
fn check_devices(set: &[String]) -> Result<(), ApiError> {
    if set.len() > 32 {
        return Err(ApiError::unprocessable("device_set: at most 32 devices"));
    }
    for d in set {
        validate::name("device", d)?;
    }
    Ok(())
}

/// Creates a scenario.
#[utoipa::path(post, path = "/api/v1/scenarios", tag = "scenarios", request_body = NewScenario,
    responses((status = 201, description = "Created", body = ScenarioOut),
              (status = 409, description = "The name is taken", body = super::error::ErrorBody)))]
pub async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewScenario>,
) -> Result<(StatusCode, Json<ScenarioOut>), ApiError> {
    validate::name("scenario name", &body.name)?;
    validate::text("task", &body.task)?;
    validate::text("object", &body.object)?;
    check_devices(&body.device_set)?;
    let s = state
        .db(move |c| Ok(c.create_scenario(&body.name, &body.task, &body.object, &body.device_set)?))
        .await?;
    Ok((StatusCode::CREATED, Json((&s).into())))
}

/// Every scenario, by name.
#[utoipa::path(get, path = "/api/v1/scenarios", tag = "scenarios",
    responses((status = 200, description = "Scenarios", body = Vec<ScenarioOut>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Vec<ScenarioOut>>, ApiError> {
    let all = state.db(|c| Ok(c.list_scenarios()?)).await?;
    Ok(Json(out(&all)))
}

/// One scenario.
#[utoipa::path(get, path = "/api/v1/scenarios/{id}", tag = "scenarios",
    params(("id" = i64, Path, description = "Scenario id")),
    responses((status = 200, description = "The scenario", body = ScenarioOut)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<ScenarioOut>, ApiError> {
    Ok(Json((&state.db(move |c| Ok(c.scenario(id)?)).await?).into()))
}

/// Changes a scenario (new sessions use the new device set).
#[utoipa::path(patch, path = "/api/v1/scenarios/{id}", tag = "scenarios", request_body = UpdateScenario,
    params(("id" = i64, Path, description = "Scenario id")),
    responses((status = 200, description = "The changed scenario", body = ScenarioOut),
              (status = 409, description = "The new name is taken", body = super::error::ErrorBody)))]
pub async fn update(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<UpdateScenario>,
) -> Result<Json<ScenarioOut>, ApiError> {
    if let Some(n) = &body.name {
        validate::name("scenario name", n)?;
    }
    for (what, t) in [("task", &body.task), ("object", &body.object)] {
        if let Some(t) = t {
            validate::text(what, t)?;
        }
    }
    if let Some(set) = &body.device_set {
        check_devices(set)?;
    }
    let patch =
        ScenarioPatch { name: body.name, task: body.task, object: body.object, device_set: body.device_set };
    Ok(Json((&state.db(move |c| Ok(c.update_scenario(id, &patch)?)).await?).into()))
}
