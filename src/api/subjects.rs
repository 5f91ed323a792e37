//! `/api/v1/subjects`: registered participants, known by a code.

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use utoipa::ToSchema;

use super::contract::{out, SubjectOut};
use super::{validate, ApiError, ApiJson, ApiPath, AppState};

/// A new subject. Only `code` is required; never put a name in it.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewSubject {
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$", example = "s01")]
    pub code: String,
    #[serde(default)]
    #[schema(pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$")]
    pub notes: String,
}

/// Changes to a subject; absent fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateSubject {
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub code: Option<String>,
    #[schema(pattern = "^[^\\x00-\\x08\\x0b-\\x1f\\x7f-\\x9f]{0,1000}$")]
    pub notes: Option<String>,
}

pub fn routes() -> Router<AppState> {
    Router::new().route("/subjects", get(list).post(create)).route("/subjects/{id}", get(show).patch(update))
}

/// Registers a subject.
#[utoipa::path(post, path = "/api/v1/subjects", tag = "subjects", request_body = NewSubject,
    responses((status = 201, description = "Created", body = SubjectOut),
              (status = 409, description = "The code is taken", body = super::error::ErrorBody)))]
pub async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewSubject>,
) -> Result<(StatusCode, Json<SubjectOut>), ApiError> {
    validate::name("subject code", &body.code)?;
    validate::text("notes", &body.notes)?;
    let s = state.db(move |c| Ok(c.create_subject(&body.code, &body.notes)?)).await?;
    Ok((StatusCode::CREATED, Json((&s).into())))
}

/// Every subject, by code.
#[utoipa::path(get, path = "/api/v1/subjects", tag = "subjects",
    responses((status = 200, description = "Subjects", body = Vec<SubjectOut>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Vec<SubjectOut>>, ApiError> {
    let all = state.db(|c| Ok(c.list_subjects()?)).await?;
    Ok(Json(out(&all)))
}

/// One subject.
#[utoipa::path(get, path = "/api/v1/subjects/{id}", tag = "subjects",
    params(("id" = i64, Path, description = "Subject id")),
    responses((status = 200, description = "The subject", body = SubjectOut)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<SubjectOut>, ApiError> {
    Ok(Json((&state.db(move |c| Ok(c.subject(id)?)).await?).into()))
}

/// Changes a subject.
#[utoipa::path(patch, path = "/api/v1/subjects/{id}", tag = "subjects", request_body = UpdateSubject,
    params(("id" = i64, Path, description = "Subject id")),
    responses((status = 200, description = "The changed subject", body = SubjectOut),
              (status = 409, description = "The new code is taken", body = super::error::ErrorBody)))]
pub async fn update(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<UpdateSubject>,
) -> Result<Json<SubjectOut>, ApiError> {
    if let Some(c) = &body.code {
        validate::name("subject code", c)?;
    }
    if let Some(n) = &body.notes {
        validate::text("notes", n)?;
    }
    Ok(Json(
        (&state.db(move |c| Ok(c.update_subject(id, body.code.as_deref(), body.notes.as_deref())?)).await?)
            .into(),
    ))
}
