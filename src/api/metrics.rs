//! `GET /metrics`: Prometheus text exposition (sessions, messages, bytes, drops and errors
//! per device, jobs). Totals come from the catalog (checkpointed every second while
//! recording), so they survive restarts.

use std::fmt::Write;

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;

use super::{ApiError, AppState};
use crate::catalog::{JobState, SessionState};

/// A per-device metric: name, help text, and how to read it from the totals.
type MetricOf = (&'static str, &'static str, fn(&crate::catalog::DeviceTotals) -> u64);

/// Prometheus text: sessions, messages, bytes, drops and errors per device, jobs.
#[utoipa::path(get, path = "/metrics", tag = "metrics",
    responses((status = 200, description = "Prometheus text exposition format 0.0.4", content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let recording = state.supervisor().recording().len();
    let (sessions, devices, jobs) =
        state.db(|c| Ok((c.session_counts()?, c.device_totals()?, c.job_counts()?))).await?;
    let mut text = String::from(
        "# HELP graspdb_sessions Sessions in the catalog by state.\n# TYPE graspdb_sessions gauge\n",
    );
    for st in
        [SessionState::Recording, SessionState::Complete, SessionState::Interrupted, SessionState::Failed]
    {
        let n = sessions.iter().find(|(x, _, _)| *x == st).map_or(0, |(_, n, _)| *n);
        let _ = writeln!(text, "graspdb_sessions{{state=\"{}\"}} {n}", st.as_str());
    }
    let _ = writeln!(text, "# HELP graspdb_sessions_active Sessions this server is recording now.\n# TYPE graspdb_sessions_active gauge\ngraspdb_sessions_active {recording}");
    let failures = state.supervisor().writer_failures();
    let _ = writeln!(text, "# HELP graspdb_writer_failures_total Sessions ended early since this start because their file could not be written (full disk, file-size limit).\n# TYPE graspdb_writer_failures_total counter\ngraspdb_writer_failures_total {failures}");
    let total_bytes: u64 = sessions.iter().map(|(_, _, b)| b).sum();
    let _ = writeln!(text, "# HELP graspdb_session_bytes Bytes of session files in the catalog.\n# TYPE graspdb_session_bytes gauge\ngraspdb_session_bytes {total_bytes}");
    let per_device: [MetricOf; 5] = [
        ("graspdb_messages_total", "Messages recorded per device.", |d| d.messages),
        ("graspdb_bytes_total", "Message bytes recorded per device.", |d| d.bytes),
        ("graspdb_drops_total", "Samples dropped (full queue) per device.", |d| d.drops),
        ("graspdb_decode_errors_total", "Decode errors per device.", |d| d.decode_errors),
        ("graspdb_gaps_total", "Gaps in the data per device.", |d| d.gaps),
    ];
    for (name, help, value) in per_device {
        let _ = writeln!(text, "# HELP {name} {help}\n# TYPE {name} counter");
        for d in &devices {
            let device = if d.device.is_empty() { "session" } else { d.device.as_str() };
            let _ = writeln!(text, "{name}{{device=\"{}\"}} {}", escape(device), value(d));
        }
    }
    let _ = writeln!(text, "# HELP graspdb_jobs Jobs by state.\n# TYPE graspdb_jobs gauge");
    for st in JobState::ALL {
        let n = jobs.iter().find(|(x, _)| *x == st).map_or(0, |(_, n)| *n);
        let _ = writeln!(text, "graspdb_jobs{{state=\"{}\"}} {n}", st.as_str());
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text))
}

fn escape(label: &str) -> String {
    label.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}
