//! `/api/v1/jobs`: submit (202), list, show with progress and results, cancel.

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::common::session_query;
use super::contract::{out, JobOut, JobResultOut, JobStateOut, SessionStateOut};
use super::error::ErrorBody;
use super::schemas::{self, MAX_IDS};
use super::{validate, ApiError, ApiJson, ApiPath, ApiQuery, AppState};

/// A job with its results.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct JobDetail {
    #[serde(flatten)]
    pub job: JobOut,
    /// Items that could not be processed.
    pub errors: Vec<String>,
    pub results: Vec<JobResultOut>,
}

/// Which sessions a job runs over: the same filters as `GET /sessions`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobQuery {
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub scenario: Option<String>,
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub subject: Option<String>,
    /// `key=value`.
    #[schema(
        pattern = "^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}=[^\\x00-\\x1f\\x7f-\\x9f\\u2028\\u2029\\u202a-\\u202e\\u2066-\\u2069]{1,200}$"
    )]
    pub label: Option<String>,
    pub state: Option<SessionStateOut>,
}

/// A job over given sessions.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobByIds {
    #[schema(schema_with = schemas::job_kind)]
    pub kind: String,
    #[schema(schema_with = schemas::session_ids)]
    pub session_ids: Vec<String>,
    #[schema(schema_with = schemas::job_params)]
    pub params: Option<serde_json::Value>,
}

/// A job over the sessions a query matches (resolved when it is queued).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobByQuery {
    #[schema(schema_with = schemas::job_kind)]
    pub kind: String,
    pub query: JobQuery,
    #[schema(schema_with = schemas::job_params)]
    pub params: Option<serde_json::Value>,
}

/// A job to queue: a kind, and either `session_ids` or a `query`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum NewJob {
    ByIds(JobByIds),
    ByQuery(JobByQuery),
}

/// A kind of job this server runs.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct JobKindOut {
    pub name: String,
    pub description: String,
}

/// A page of jobs, newest first.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct JobPage {
    pub items: Vec<JobOut>,
    pub next_cursor: Option<i64>,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobListQuery {
    pub state: Option<JobStateOut>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<i64>,
    /// 1 to 500 (default 50).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
}

pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/jobs", get(list).post(submit))
        .route("/jobs/kinds", get(kinds))
        .route("/jobs/{id}", get(show).delete(cancel))
}

fn invalid_job(e: serde_json::Error) -> ApiError {
    ApiError::unprocessable(format!("invalid job: {}", crate::input::short_message(&e.to_string())))
}

/// Sessions a query may match.
const MAX_SESSIONS: usize = 10_000;

/// Queues a job over sessions (given, or matched by a query). 202: it runs in the background.
#[utoipa::path(post, path = "/api/v1/jobs", tag = "jobs", request_body = NewJob,
    responses((status = 202, description = "Queued", body = JobOut)))]
pub async fn submit(
    State(state): State<AppState>,
    ApiJson(raw): ApiJson<serde_json::Value>,
) -> Result<(StatusCode, Json<JobOut>), ApiError> {
    let has = |k: &str| raw.get(k).is_some();
    let body = match (has("session_ids"), has("query")) {
        (true, true) | (false, false) => {
            return Err(ApiError::unprocessable("give exactly one of session_ids and query"))
        }
        (true, false) => NewJob::ByIds(serde_json::from_value(raw).map_err(invalid_job)?),
        (false, true) => NewJob::ByQuery(serde_json::from_value(raw).map_err(invalid_job)?),
    };
    let (kind_name, params, ids, query) = match body {
        NewJob::ByIds(b) => (b.kind, b.params, Some(b.session_ids), None),
        NewJob::ByQuery(b) => (b.kind, b.params, None, Some(b.query)),
    };
    let kind = state
        .inner
        .registry
        .get(&kind_name)
        .ok_or_else(|| {
            let known: Vec<&str> = state.inner.registry.kinds().map(|k| k.name()).collect();
            ApiError::unprocessable(format!(
                "unknown job kind {:?} (known: {})",
                crate::input::excerpt(&kind_name),
                known.join(", ")
            ))
        })?
        .clone();
    let params = params.unwrap_or(serde_json::Value::Null);
    kind.check_params(&params).map_err(ApiError::unprocessable)?;
    let ids: Option<Vec<String>> = match ids {
        Some(ids) => {
            if ids.is_empty() || ids.len() > MAX_IDS {
                return Err(ApiError::unprocessable(format!(
                    "session_ids: 1 to {MAX_IDS} ids (use a query for more)"
                )));
            }
            Some(ids.iter().map(|s| validate::session_id(s)).collect::<Result<_, _>>()?)
        }
        None => None,
    };
    let mut catalog_query = match &query {
        Some(q) => {
            let mut cq = session_query(q.scenario.as_ref(), q.subject.as_ref(), q.label.as_ref())?;
            cq.state = q.state.map(Into::into);
            cq.limit = Some(MAX_SESSIONS as u32 + 1);
            Some(cq)
        }
        None => None,
    };
    let name = kind.name().to_string();
    let job = state
        .db(move |c| {
            let ids = match (ids, catalog_query.take()) {
                (Some(ids), _) => {
                    let missing: Vec<&String> = ids.iter().filter(|id| c.session(id).is_err()).collect();
                    if !missing.is_empty() {
                        let list: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
                        return Err(ApiError::not_found(format!("unknown session(s): {}", list.join(", "))));
                    }
                    ids
                }
                (None, Some(q)) => {
                    let found = c.query_sessions(&q)?;
                    if found.len() > MAX_SESSIONS {
                        return Err(ApiError::unprocessable(format!(
                            "the query matches more than {MAX_SESSIONS} sessions"
                        )));
                    }
                    // Oldest first: results read in recording order.
                    found.into_iter().rev().map(|s| s.session.id).collect()
                }
                (None, None) => Vec::new(),
            };
            let stored = serde_json::json!({ "session_ids": ids, "query": query, "params": params });
            Ok(c.create_job(&name, &stored)?)
        })
        .await?;
    state.inner.jobs.wake();
    Ok((StatusCode::ACCEPTED, Json((&job).into())))
}

/// Jobs, newest first.
#[utoipa::path(get, path = "/api/v1/jobs", tag = "jobs", params(JobListQuery),
    responses((status = 200, description = "A page of jobs", body = JobPage)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<JobListQuery>,
) -> Result<Json<JobPage>, ApiError> {
    let limit = q.limit.unwrap_or(50);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::bad_request("limit must be 1 to 500"));
    }
    let st = q.state.map(Into::into);
    let mut jobs = state.db(move |c| Ok(c.list_jobs(st, q.cursor, limit + 1)?)).await?;
    let more = jobs.len() > limit as usize;
    jobs.truncate(limit as usize);
    let next_cursor = if more { jobs.last().map(|j| j.id) } else { None };
    Ok(Json(JobPage { items: out(&jobs), next_cursor }))
}

/// The job kinds this server runs.
#[utoipa::path(get, path = "/api/v1/jobs/kinds", tag = "jobs",
    responses((status = 200, description = "Kinds", body = Vec<JobKindOut>)))]
pub async fn kinds(State(state): State<AppState>) -> Json<Vec<JobKindOut>> {
    Json(
        state
            .inner
            .registry
            .kinds()
            .map(|k| JobKindOut { name: k.name().into(), description: k.description().into() })
            .collect(),
    )
}

/// A job: state, progress, errors and results.
#[utoipa::path(get, path = "/api/v1/jobs/{id}", tag = "jobs",
    params(("id" = i64, Path, description = "Job id")),
    responses((status = 200, description = "The job", body = JobDetail)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<JobDetail>, ApiError> {
    let (job, results) = state.db(move |c| Ok((c.job(id)?, c.job_results(id)?))).await?;
    let errors = results
        .iter()
        .filter_map(|r| {
            r.result.get("error").and_then(|e| e.as_str()).map(|e| {
                let s = r
                    .session_id
                    .as_deref()
                    .or_else(|| r.result.get("session").and_then(|s| s.as_str()))
                    .unwrap_or("?");
                format!("{s}: {e}")
            })
        })
        .collect();
    Ok(Json(JobDetail { job: (&job).into(), errors, results: out(&results) }))
}

/// Cancels a queued or running job (a running one stops before its next session).
#[utoipa::path(delete, path = "/api/v1/jobs/{id}", tag = "jobs",
    params(("id" = i64, Path, description = "Job id")),
    responses((status = 200, description = "Cancelled", body = JobOut),
              (status = 409, description = "Already finished", body = ErrorBody)))]
pub async fn cancel(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<JobOut>, ApiError> {
    Ok(Json((&state.db(move |c| Ok(c.cancel_job(id)?)).await?).into()))
}
