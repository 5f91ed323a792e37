//! The OpenAPI 3.1 document, generated from the handlers' annotations (utoipa). The
//! checked-in copy `schema/openapi.json` is compared against it by a test; regenerate with
//! `graspdb openapi > schema/openapi.json`.

use axum::http::header;
use axum::response::IntoResponse;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::{ContentBuilder, Ref, RefOr, ResponseBuilder};
use utoipa::{Modify, OpenApi, ToSchema};

use super::{calibrations, devices, exports, jobs, metrics, scenarios, sessions, subjects, trajectory};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "graspdb",
        description = "The HTTP API of the graspdb recording appliance: scenarios, subjects, devices, \
            sessions (start, stop, annotate, live counters, MCAP download), datasets (tar of MCAP or \
            BIDS-Motion) and jobs. Every route but /healthz needs `Authorization: Bearer <token>`. \
            Errors are `{\"error\": {\"code\", \"message\"}}`."
    ),
    paths(
        super::healthz,
        metrics::metrics,
        openapi_json,
        scenarios::create, scenarios::list, scenarios::show, scenarios::update,
        subjects::create, subjects::list, subjects::show, subjects::update,
        devices::list,
        sessions::list, sessions::start, sessions::show, sessions::stop, sessions::annotate,
        sessions::live, sessions::download, sessions::download_derived, sessions::remove, trajectory::svg,
        exports::download,
        calibrations::list, calibrations::show, calibrations::run,
        jobs::submit, jobs::list, jobs::kinds, jobs::show, jobs::cancel,
    ),
    components(schemas(super::error::ErrorBody, exports::DatasetFormat, exports::FinishedState)),
    modifiers(&Security, &StandardErrors),
    security(("bearer" = [])),
    tags(
        (name = "scenarios", description = "Grasping tasks: object and device set"),
        (name = "subjects", description = "Participants, by code"),
        (name = "devices", description = "Configured devices and their live status"),
        (name = "sessions", description = "Recording sessions"),
        (name = "calibrations", description = "Tracker-to-camera and glove calibrations"),
        (name = "datasets", description = "Bundles of sessions as tar archives"),
        (name = "jobs", description = "The durable job queue"),
        (name = "metrics", description = "Prometheus metrics"),
        (name = "health", description = "Liveness"),
    )
)]
pub struct ApiDoc;

// The body of a file download (an MCAP file, a tar archive): bytes, which the document
// declares as a binary string (a `Vec<u8>` would come out as an array of integers). Not a
// doc comment: that would become the schema's description in every response.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(dead_code)]
pub struct FileBody(Vec<u8>);

struct Security;

impl Modify for Security {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some("The appliance's access token"))
                    .build(),
            ),
        );
    }
}

/// Adds the error answers every operation can give, so the document lists every status
/// the server sends.
struct StandardErrors;

impl Modify for StandardErrors {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let error = |description: &str| {
            RefOr::T(
                ResponseBuilder::new()
                    .description(description)
                    .content(
                        "application/json",
                        ContentBuilder::new().schema(Some(Ref::from_schema_name("ErrorBody"))).build(),
                    )
                    .build(),
            )
        };
        for (path, item) in openapi.paths.paths.iter_mut() {
            let public = path == "/healthz";
            let ops = [&mut item.get, &mut item.post, &mut item.patch, &mut item.put, &mut item.delete];
            for op in ops.into_iter().flatten() {
                let r = &mut op.responses.responses;
                let mut add = |code: &str, description: &str| {
                    r.entry(code.to_string()).or_insert_with(|| error(description));
                };
                if public {
                    continue;
                }
                add("400", "Bad request: malformed parameters or JSON");
                add("401", "Missing or invalid bearer token");
                add("404", "Unknown resource");
                add("422", "Well-formed but invalid input");
                add("503", "Shutting down, or a device is unavailable");
                if op.request_body.is_some() {
                    add("413", "Body larger than 64 KiB");
                    add("415", "Body is not application/json");
                }
                add("500", "Internal error (a bug: please report)");
            }
        }
    }
}

/// The document as pretty JSON (what `schema/openapi.json` holds), with a final newline.
pub fn to_json() -> String {
    let mut doc = ApiDoc::openapi();
    doc.info.version = "v1".into();
    let mut s = doc.to_pretty_json().unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    s.push('\n');
    s
}

/// This document.
#[utoipa::path(get, path = "/api/v1/openapi.json", tag = "health",
    responses((status = 200, description = "The OpenAPI document", body = Object)))]
pub async fn openapi_json() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], to_json())
}
