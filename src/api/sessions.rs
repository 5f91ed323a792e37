//! `/api/v1/sessions`: start, stop, annotate, list, show, live counters, download, delete.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::Stream;
use serde::{Deserialize, Serialize};
use tokio::io::{AsyncReadExt, AsyncSeekExt};
use utoipa::{IntoParams, ToSchema};

use super::common::{integral, session_file, session_query, DerivedPath, EntityRef, SessionPath};
use super::contract::{
    out, AnnotationOut, CalibrationOut, DerivedFileOut, EventOut, JobOut, LiveOut, SessionOut,
    SessionStateOut, StreamOut, SyncCheckOut,
};
use super::error::ErrorBody;
use super::{schemas, validate, ApiError, ApiJson, ApiPath, ApiQuery, AppState};
use crate::capture::SessionRequest;
use crate::catalog::{AnnotationRow, Catalog, SessionState, SessionSummary};

pub const DEFAULT_PAGE: u32 = 50;
pub const MAX_PAGE: u32 = 500;
const MAX_DURATION_SECS: f64 = 86_400.0;

/// A page of sessions, newest first.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SessionPage {
    pub items: Vec<SessionOut>,
    /// Pass as `cursor` for the next page; null on the last page.
    pub next_cursor: Option<String>,
}

/// One session with everything about it.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SessionDetail {
    #[serde(flatten)]
    pub session: SessionOut,
    pub streams: Vec<StreamOut>,
    /// Calibrations in force when it was recorded.
    pub calibrations: Vec<CalibrationOut>,
    /// Gaps and faults.
    pub events: Vec<EventOut>,
    pub annotations: Vec<AnnotationOut>,
    /// Jobs run on it, newest first.
    pub jobs: Vec<JobOut>,
    /// Files derived from it by recognition jobs or the CLI (download:
    /// `GET /sessions/{id}/derived/{file_id}`).
    pub derived: Vec<DerivedFileOut>,
    /// The last sync check of each stream: how late its stamps are against the tracker
    /// (`graspdb sync check`, job kind `sync_check`).
    pub sync: Vec<SyncCheckOut>,
    /// Live figures while recording.
    pub live: Option<LiveOut>,
}

fn optional_u64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    match Option::<serde_json::Number>::deserialize(d)? {
        None => Ok(None),
        Some(n) => n
            .as_u64()
            .or_else(|| integral(&n).and_then(|i| u64::try_from(i).ok()))
            .map(Some)
            .ok_or_else(|| serde::de::Error::custom(format!("{n} is not a non-negative integer"))),
    }
}

/// What to record.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StartSession {
    /// Scenario id or name; it must exist (POST /api/v1/scenarios), else 404.
    #[schema(schema_with = schemas::entity_ref)]
    pub scenario: EntityRef,
    /// Subject id or code; it must exist (POST /api/v1/subjects), else 404.
    #[schema(schema_with = schemas::entity_ref)]
    pub subject: EntityRef,
    #[serde(default)]
    #[schema(schema_with = schemas::labels)]
    pub labels: BTreeMap<String, String>,
    /// Stop by itself after this long; until `POST /stop` when absent.
    #[schema(exclusive_minimum = 0.0, maximum = 86400.0)]
    pub duration_secs: Option<f64>,
}

/// A label to put at a time into a recording session.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewAnnotation {
    #[schema(
        pattern = "^[^\\x00-\\x1f\\x7f-\\x9f\\u2028\\u2029\\u202a-\\u202e\\u2066-\\u2069]{1,200}$",
        example = "grasp onset"
    )]
    pub label: String,
    /// Session-clock time (ns since the Unix epoch) it refers to; now when absent. Must lie
    /// inside the session so far.
    #[serde(default, deserialize_with = "optional_u64")]
    pub time_ns: Option<u64>,
}

/// Filters and paging of `GET /sessions`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Scenario name.
    #[param(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub scenario: Option<String>,
    /// Subject code.
    #[param(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub subject: Option<String>,
    pub state: Option<SessionStateOut>,
    /// `key=value`: sessions with this label.
    #[param(
        pattern = "^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}=[^\\x00-\\x1f\\x7f-\\x9f\\u2028\\u2029\\u202a-\\u202e\\u2066-\\u2069]{1,200}$"
    )]
    pub label: Option<String>,
    /// Started at or after (ns since the Unix epoch).
    pub started_after_ns: Option<i64>,
    /// Started before (ns since the Unix epoch).
    pub started_before_ns: Option<i64>,
    /// `next_cursor` of the previous page.
    #[param(pattern = "^[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{12}$")]
    pub cursor: Option<String>,
    /// Page size, 1 to 500 (default 50).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
}

pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/sessions", get(list).post(start))
        .route("/sessions/{id}", get(show).delete(remove))
        .route("/sessions/{id}/stop", post(stop))
        .route("/sessions/{id}/annotations", post(annotate))
        .route("/sessions/{id}/live", get(live))
        .route("/sessions/{id}/mcap", get(download))
        .route("/sessions/{id}/derived/{file_id}", get(download_derived))
        .route("/sessions/{id}/trajectory.svg", get(super::trajectory::svg))
}

/// Sessions, newest first, with filters and a cursor.
#[utoipa::path(get, path = "/api/v1/sessions", tag = "sessions", params(ListQuery),
    responses((status = 200, description = "A page of sessions", body = SessionPage)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<SessionPage>, ApiError> {
    let limit = q.limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::bad_request(format!("limit must be 1 to {MAX_PAGE}")));
    }
    let mut query = session_query(q.scenario.as_ref(), q.subject.as_ref(), q.label.as_ref())?;
    query.state = q.state.map(Into::into);
    // The query takes times since the epoch; a bound before it holds for every session
    // (after) or for none (before), as 0 does.
    let since_epoch = |t: Option<i64>| t.map(|t| u64::try_from(t).unwrap_or(0));
    query.started_after_ns = since_epoch(q.started_after_ns);
    query.started_before_ns = since_epoch(q.started_before_ns);
    query.before_id = q.cursor.as_deref().map(validate::session_id).transpose()?;
    query.limit = Some(limit + 1);
    let mut rows = state.db(move |c| Ok(c.query_sessions(&query)?)).await?;
    let more = rows.len() > limit as usize;
    rows.truncate(limit as usize);
    let next_cursor = if more { rows.last().map(|s| s.session.id.clone()) } else { None };
    Ok(Json(SessionPage { items: rows.iter().map(Into::into).collect(), next_cursor }))
}

fn summary(c: &Catalog, id: &str) -> Result<SessionSummary, ApiError> {
    let session = c.session(id)?;
    let messages = c.session_streams(id)?.iter().map(|s| s.messages).sum();
    Ok(SessionSummary { session, messages })
}

/// Everything about one session, from the catalog (and the live counters while recording).
pub async fn detail(state: &AppState, id: String) -> Result<SessionDetail, ApiError> {
    let live = state.supervisor().live(&id);
    let mut detail = state
        .db(move |c| {
            Ok(SessionDetail {
                session: (&summary(c, &id)?).into(),
                streams: out(&c.session_streams(&id)?),
                calibrations: out(&c.session_calibrations(&id)?),
                events: out(&c.session_events(&id)?),
                annotations: out(&c.annotations(&id)?),
                jobs: out(&c.jobs_for_session(&id)?),
                derived: out(&c.derived_files(&id)?),
                sync: out(&c.sync_checks(&id)?),
                live: None,
            })
        })
        .await?;
    if detail.session.state == SessionStateOut::Recording {
        detail.live = live.as_ref().map(Into::into);
    }
    Ok(detail)
}

/// One session: streams, counts, calibrations in force, events, annotations, jobs.
#[utoipa::path(get, path = "/api/v1/sessions/{id}", tag = "sessions",
    params(SessionPath),
    responses((status = 200, description = "The session", body = SessionDetail)))]
pub async fn show(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
) -> Result<Json<SessionDetail>, ApiError> {
    let id = validate::session_id(&id)?;
    Ok(Json(detail(&state, id).await?))
}

/// Starts recording. 409 when a device of the scenario is already recording; 404 when the
/// scenario or subject does not exist.
#[utoipa::path(post, path = "/api/v1/sessions", tag = "sessions", request_body = StartSession,
    responses((status = 201, description = "Recording", body = SessionDetail),
              (status = 409, description = "A device is already recording", body = ErrorBody),
              (status = 503, description = "A device could not be opened, or shutting down", body = ErrorBody)))]
pub async fn start(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<StartSession>,
) -> Result<(StatusCode, Json<SessionDetail>), ApiError> {
    validate::labels(&body.labels)?;
    let duration = match body.duration_secs {
        None => None,
        Some(d) if d > 0.0 && d <= MAX_DURATION_SECS => Some(Duration::from_secs_f64(d)),
        Some(d) => return Err(ApiError::unprocessable(format!("duration_secs {d}: must be in (0, 86400]"))),
    };
    let (scenario_ref, subject_ref) = (body.scenario, body.subject);
    let (scenario, subject) = state
        .db(move |c| {
            let scenario = match scenario_ref {
                EntityRef::Id(id) => c.scenario(id)?,
                EntityRef::Name(n) => {
                    validate::name("scenario", &n)?;
                    c.scenario_by_name(&n)?
                }
            };
            let subject = match subject_ref {
                EntityRef::Id(id) => c.subject(id)?,
                EntityRef::Name(n) => {
                    validate::name("subject", &n)?;
                    c.subject_by_code(&n)?
                }
            };
            Ok((scenario, subject))
        })
        .await?;
    let mut request = SessionRequest {
        scenario: scenario.name,
        subject: subject.code,
        labels: body.labels,
        ..Default::default()
    };
    let sup = state.supervisor().clone();
    let started = state
        .blocking(move || {
            request.taps = crate::live::scenario_stages(sup.data_dir(), &request.scenario);
            Ok(sup.start(&request, &scenario.device_set, duration)?)
        })
        .await?;
    tracing::info!(session = %started.id, devices = ?started.devices, "started over the API");
    Ok((StatusCode::CREATED, Json(detail(&state, started.id).await?)))
}

/// Stops a recording session; it ends `complete`.
#[utoipa::path(post, path = "/api/v1/sessions/{id}/stop", tag = "sessions",
    params(SessionPath),
    responses((status = 200, description = "The finished session", body = SessionDetail),
              (status = 409, description = "Not recording", body = ErrorBody)))]
pub async fn stop(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
) -> Result<Json<SessionDetail>, ApiError> {
    let id = validate::session_id(&id)?;
    if !state.supervisor().is_recording(&id) {
        let check = id.clone();
        state.db(move |c| Ok(c.session(&check)?)).await?; // 404 for an unknown id
        return Err(ApiError::conflict(format!("session {id} is not recording")));
    }
    let sup = state.supervisor().clone();
    let stop_id = id.clone();
    state.blocking(move || Ok(sup.stop(&stop_id)?)).await?;
    Ok(Json(detail(&state, id).await?))
}

/// Puts an annotation into a recording session (MCAP `/events` and the catalog).
#[utoipa::path(post, path = "/api/v1/sessions/{id}/annotations", tag = "sessions", request_body = NewAnnotation,
    params(SessionPath),
    responses((status = 201, description = "Recorded", body = AnnotationOut),
              (status = 409, description = "Not recording", body = ErrorBody)))]
pub async fn annotate(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
    ApiJson(body): ApiJson<NewAnnotation>,
) -> Result<(StatusCode, Json<AnnotationOut>), ApiError> {
    let id = validate::session_id(&id)?;
    let label = body.label;
    validate::annotation_label(&label)?;
    let Some(live) = state.supervisor().live(&id) else {
        let check = id.clone();
        state.db(move |c| Ok(c.session(&check)?)).await?;
        return Err(ApiError::conflict(format!("session {id} is not recording")));
    };
    if let Some(t) = body.time_ns {
        let now = live.started_ns + (live.elapsed_secs * 1e9) as u64;
        if t < live.started_ns || t > now + 1_000_000_000 {
            return Err(ApiError::unprocessable(format!(
                "time_ns {t} lies outside the session so far ({} .. {now})",
                live.started_ns
            )));
        }
    }
    let sup = state.supervisor().clone();
    let a = state.blocking(move || Ok(sup.annotate(&id, &label, body.time_ns)?)).await?;
    let created = crate::catalog::now_ns();
    Ok((
        StatusCode::CREATED,
        Json(
            (&AnnotationRow {
                id: a.id,
                time_ns: a.time_ns,
                label: a.label,
                source: "api".into(),
                created_ns: created,
            })
                .into(),
        ),
    ))
}

/// Server-Sent Events: a `counters` event (a `LiveOut`) once a second while recording, then
/// one `end` event (`{"session", "state", "error"}`: the final state, and why it ended early
/// when it did) and the stream closes.
#[utoipa::path(get, path = "/api/v1/sessions/{id}/live", tag = "sessions",
    params(SessionPath),
    responses((status = 200, description = "An event stream", content_type = "text/event-stream", body = String)))]
pub async fn live(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let id = validate::session_id(&id)?;
    let check = id.clone();
    state.db(move |c| Ok(c.session(&check)?)).await?;
    let closing = state.closing();
    let stream = futures_util::stream::unfold(
        (state, id, closing, 0u64, false),
        |(state, id, mut closing, n, done)| async move {
            if done {
                return None;
            }
            if n > 0 && !*closing.borrow() {
                tokio::select! {
                    () = tokio::time::sleep(Duration::from_secs(1)) => {}
                    _ = closing.changed() => {}
                }
            }
            let live = state.supervisor().live(&id).filter(|_| !*closing.borrow());
            if let Some(live) = live {
                return Some(match Event::default().event("counters").json_data(LiveOut::from(&live)) {
                    Ok(e) => (Ok(e), (state, id, closing, n + 1, false)),
                    // Never an empty `data:`: the client gets an `error` event, and the
                    // stream ends (it would fail the same way each second).
                    Err(e) => {
                        tracing::error!(session = %id, "live counters not sent: {e}");
                        let body = serde_json::json!({ "session": id, "error": e.to_string() }).to_string();
                        (Ok(Event::default().event("error").data(body)), (state, id, closing, n + 1, true))
                    }
                });
            }
            let lookup = id.clone();
            let (st, error) = state
                .db(move |c| {
                    let s = c.session(&lookup)?;
                    Ok((s.state.as_str(), s.error))
                })
                .await
                .unwrap_or(("unknown", None));
            let body = serde_json::json!({ "session": id, "state": st, "error": error }).to_string();
            Some((Ok(Event::default().event("end").data(body)), (state, id, closing, n + 1, true)))
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

/// A byte range of a file of `len` bytes, from a `Range` header.
#[derive(Debug, PartialEq)]
enum RangeSpec {
    Full,
    Part(u64, u64),
    Unsatisfiable,
}

/// One `bytes=` range; anything else (several ranges, other units, bad syntax) is served
/// whole, as RFC 9110 allows.
fn parse_range(header: Option<&str>, len: u64) -> RangeSpec {
    let Some(spec) = header.and_then(|h| h.trim().strip_prefix("bytes=")) else {
        return RangeSpec::Full;
    };
    if spec.contains(',') {
        return RangeSpec::Full;
    }
    let Some((a, b)) = spec.trim().split_once('-') else {
        return RangeSpec::Full;
    };
    let (a, b) = (a.trim(), b.trim());
    let parsed = match (a.is_empty(), b.is_empty()) {
        (true, true) => return RangeSpec::Full,
        (true, false) => match b.parse::<u64>() {
            Ok(0) => return RangeSpec::Unsatisfiable,
            Ok(n) => Some((len.saturating_sub(n), len.saturating_sub(1))),
            Err(_) => None,
        },
        (false, _) => match (a.parse::<u64>(), if b.is_empty() { Ok(u64::MAX) } else { b.parse::<u64>() }) {
            (Ok(s), Ok(e)) if s <= e => Some((s, e.min(len.saturating_sub(1)))),
            _ => None,
        },
    };
    match parsed {
        None => RangeSpec::Full,
        Some((s, _)) if s >= len => RangeSpec::Unsatisfiable,
        Some((s, e)) => RangeSpec::Part(s, e),
    }
}

/// The session's MCAP file, streamed from disk, with `ETag` (its SHA-256) and `Range`.
#[utoipa::path(get, path = "/api/v1/sessions/{id}/mcap", tag = "sessions",
    params(SessionPath, ("Range" = Option<String>, Header, description = "bytes=START-END (one range)")),
    responses((status = 200, description = "The file", content_type = "application/octet-stream", body = inline(super::common::FileBody)),
              (status = 206, description = "A range of the file", content_type = "application/octet-stream", body = inline(super::common::FileBody)),
              (status = 304, description = "Not modified (If-None-Match)"),
              (status = 409, description = "Still recording", body = ErrorBody),
              (status = 416, description = "Range not satisfiable", body = ErrorBody)))]
pub async fn download(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = validate::session_id(&id)?;
    let lookup = id.clone();
    let session = state.db(move |c| Ok(c.session(&lookup)?)).await?;
    if session.state == SessionState::Recording {
        return Err(ApiError::conflict(format!(
            "session {id} is still recording; download it when it has stopped"
        )));
    }
    let path = session_file(state.data(), &session.mcap_path)?;
    let etag = session.sha256.as_ref().map(|s| format!("\"{s}\""));
    serve_file(&path, etag, &format!("{id}.mcap"), &headers, &format!("the file of session {id}")).await
}

/// A derived file of the session (an MCAP file of its own), streamed like the session's file.
#[utoipa::path(get, path = "/api/v1/sessions/{id}/derived/{file_id}", tag = "sessions",
    params(DerivedPath, ("Range" = Option<String>, Header, description = "bytes=START-END (one range)")),
    responses((status = 200, description = "The file", content_type = "application/octet-stream", body = inline(super::common::FileBody)),
              (status = 206, description = "A range of the file", content_type = "application/octet-stream", body = inline(super::common::FileBody)),
              (status = 304, description = "Not modified (If-None-Match)"),
              (status = 404, description = "No such session or derived file", body = ErrorBody),
              (status = 416, description = "Range not satisfiable", body = ErrorBody)))]
pub async fn download_derived(
    State(state): State<AppState>,
    ApiPath(DerivedPath { id, file_id }): ApiPath<DerivedPath>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = validate::session_id(&id)?;
    let lookup = id.clone();
    let files = state.db(move |c| Ok(c.derived_files(&lookup)?)).await?;
    let f = files
        .into_iter()
        .find(|f| f.id == file_id)
        .ok_or_else(|| ApiError::not_found(format!("session {id} has no derived file {file_id}")))?;
    let path = session_file(state.data(), &f.path)?;
    let name =
        path.file_name().map_or_else(|| format!("{file_id}.mcap"), |n| n.to_string_lossy().into_owned());
    let etag = Some(format!("\"{}\"", f.sha256));
    serve_file(
        &path,
        etag,
        &format!("{id}-{name}"),
        &headers,
        &format!("derived file {file_id} of session {id}"),
    )
    .await
}

/// Streams `path` with `Content-Length`, `ETag` / `If-None-Match` and one `Range`
/// (`If-Range` honoured); never reads the file whole.
async fn serve_file(
    path: &std::path::Path,
    etag: Option<String>,
    filename: &str,
    headers: &HeaderMap,
    what: &str,
) -> Result<Response, ApiError> {
    let mut file = tokio::fs::File::open(path)
        .await
        .map_err(|e| ApiError::not_found(format!("{what} is missing: {e}")))?;
    let len =
        file.metadata().await.map_err(|e| ApiError::internal(format!("{}: {e}", path.display())))?.len();
    let header_str = |name: header::HeaderName| headers.get(name).and_then(|v| v.to_str().ok());
    if let (Some(tag), Some(inm)) = (&etag, header_str(header::IF_NONE_MATCH)) {
        if if_none_match_matches(inm, tag) {
            let mut r = StatusCode::NOT_MODIFIED.into_response();
            insert(&mut r, header::ETAG, tag);
            return Ok(r);
        }
    }
    let mut range = parse_range(header_str(header::RANGE), len);
    if let Some(if_range) = header_str(header::IF_RANGE) {
        if etag.as_deref() != Some(if_range.trim()) {
            range = RangeSpec::Full;
        }
    }
    let (status, start, count) = match range {
        RangeSpec::Full => (StatusCode::OK, 0, len),
        RangeSpec::Part(s, e) => (StatusCode::PARTIAL_CONTENT, s, e - s + 1),
        RangeSpec::Unsatisfiable => {
            let mut r = ApiError::new(
                StatusCode::RANGE_NOT_SATISFIABLE,
                "range_not_satisfiable",
                format!("the file has {len} bytes"),
            )
            .into_response();
            insert(&mut r, header::CONTENT_RANGE, &format!("bytes */{len}"));
            return Ok(r);
        }
    };
    if start > 0 {
        file.seek(std::io::SeekFrom::Start(start))
            .await
            .map_err(|e| ApiError::internal(format!("{}: {e}", path.display())))?;
    }
    let stream = tokio_util::io::ReaderStream::with_capacity(file.take(count), 256 * 1024);
    let mut r = Response::new(Body::from_stream(stream));
    *r.status_mut() = status;
    insert(&mut r, header::CONTENT_TYPE, "application/octet-stream");
    insert(&mut r, header::CONTENT_LENGTH, &count.to_string());
    insert(&mut r, header::ACCEPT_RANGES, "bytes");
    insert(&mut r, header::CONTENT_DISPOSITION, &format!("attachment; filename=\"{filename}\""));
    if let Some(tag) = &etag {
        insert(&mut r, header::ETAG, tag);
    }
    if status == StatusCode::PARTIAL_CONTENT {
        insert(&mut r, header::CONTENT_RANGE, &format!("bytes {start}-{}/{len}", start + count - 1));
    }
    Ok(r)
}

/// Whether an `If-None-Match` header matches the entity tag `tag` (`"..."`, strong): `*`,
/// or a list of tags compared weakly, so `W/"x"` matches `"x"` (RFC 9110 sections 8.8.3.2
/// and 13.1.2). A malformed header matches nothing: the full answer is always safe.
fn if_none_match_matches(header: &str, tag: &str) -> bool {
    let header = header.trim();
    if header == "*" {
        return true;
    }
    let wanted = tag.strip_prefix("W/").unwrap_or(tag);
    let mut rest = header;
    loop {
        rest = rest.trim_start_matches([' ', '\t', ',']);
        if rest.is_empty() {
            return false;
        }
        let Some(opaque) = leading_entity_tag(rest) else { return false };
        let bare = opaque.strip_prefix("W/").unwrap_or(opaque);
        if bare == wanted {
            return true;
        }
        rest = &rest[opaque.len()..];
        // Tags are separated by commas (with optional whitespace), nothing else.
        let after = rest.trim_start_matches([' ', '\t']);
        if !after.is_empty() && !after.starts_with(',') {
            return false;
        }
        rest = after;
    }
}

/// The entity tag at the start of `text` (`"..."` or `W/"..."`, the quotes included), if
/// there is a well-formed one.
fn leading_entity_tag(text: &str) -> Option<&str> {
    let start = if text.starts_with("W/") { 2 } else { 0 };
    let body = text[start..].strip_prefix('"')?;
    let close = body.find('"')?;
    Some(&text[..start + 1 + close + 1])
}

fn insert(r: &mut Response, name: header::HeaderName, value: &str) {
    if let Ok(v) = HeaderValue::from_str(value) {
        r.headers_mut().insert(name, v);
    }
}

/// Deletes a session: its file and its rows. Refused while it is recording.
#[utoipa::path(delete, path = "/api/v1/sessions/{id}", tag = "sessions",
    params(SessionPath),
    responses((status = 204, description = "Deleted"),
              (status = 409, description = "Still recording", body = ErrorBody)))]
pub async fn remove(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
) -> Result<StatusCode, ApiError> {
    let id = validate::session_id(&id)?;
    if state.supervisor().is_recording(&id) {
        return Err(ApiError::conflict(format!("session {id} is recording; stop it first")));
    }
    let data = state.data().clone();
    state
        .db(move |c| {
            let session = c.session(&id)?;
            let path = session_file(&data, &session.mcap_path)?;
            c.delete_session(&id)?;
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    tracing::error!(session = %id, "rows deleted but the file {} stays: {e}", path.display())
                }
            }
            let derived = crate::archive::derived::derived_dir(&data, &id);
            match std::fs::remove_dir_all(&derived) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    tracing::error!(session = %id, "rows deleted but the derived files in {} stay: {e}", derived.display())
                }
            }
            tracing::info!(session = %id, "deleted");
            Ok(())
        })
        .await?;
    Ok(StatusCode::NO_CONTENT)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(parse_range(None, 100), RangeSpec::Full);
        assert_eq!(parse_range(Some("bytes=0-9"), 100), RangeSpec::Part(0, 9));
        assert_eq!(parse_range(Some("bytes=90-"), 100), RangeSpec::Part(90, 99));
        assert_eq!(parse_range(Some("bytes=-10"), 100), RangeSpec::Part(90, 99));
        assert_eq!(parse_range(Some("bytes=50-500"), 100), RangeSpec::Part(50, 99));
        assert_eq!(parse_range(Some("bytes=100-"), 100), RangeSpec::Unsatisfiable);
        assert_eq!(parse_range(Some("bytes=-0"), 100), RangeSpec::Unsatisfiable);
        assert_eq!(parse_range(Some("bytes=0-1,5-6"), 100), RangeSpec::Full);
        assert_eq!(parse_range(Some("bytes=9-1"), 100), RangeSpec::Full);
        assert_eq!(parse_range(Some("items=0-1"), 100), RangeSpec::Full);
        assert_eq!(parse_range(Some("bytes=x-"), 100), RangeSpec::Full);
    }

    #[test]
    fn if_none_match_is_a_weak_comparison() {
        let tag = "\"abc\"";
        for h in [
            "\"abc\"",
            "W/\"abc\"",
            " W/\"abc\" ",
            "\"x\", W/\"abc\"",
            "W/\"x\",\"abc\"",
            "\"a,b\" ,\"abc\"",
            "*",
            ", \"abc\"",
        ] {
            assert!(if_none_match_matches(h, tag), "{h:?}");
        }
        for h in ["\"x\"", "W/\"x\"", "abc", "\"abc", "w/\"abc\"", "W/ \"abc\"", "", "\"x\" \"abc\"", "**"] {
            assert!(!if_none_match_matches(h, tag), "{h:?}");
        }
    }
}
