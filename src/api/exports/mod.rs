//! Dataset exports, `GET /api/v1/datasets`: one tar archive of the sessions a query
//! matches, streamed.
//!
//! The archive holds `manifest.json` (sessions, subjects, scenarios, labels, devices,
//! calibrations, each stream's timing — its clock model and its last sync check — and the
//! SHA-256 of every file), `sessions.csv`, and either each session's
//! `.mcap` (`format=mcap`, under `mcap/`) or its tracker and glove streams as BIDS-Motion
//! (`format=bids-motion`: `dataset_description.json` and `README` from the config's
//! `[dataset]`, `participants.tsv`, per subject `sub-*_sessions.tsv`, per session
//! `sub-*_ses-*_scans.tsv` with each motion file's `acq_time`, and
//! `sub-*/ses-*/motion/*`; the format is [`crate::archive::bids`]). A writer thread produces the tar into a bounded channel the
//! response body drains; MCAP files are copied from disk in 64 KiB pieces, BIDS files are
//! spooled to `<data>/exports/spool-*` first (so their checksums can open the archive) and
//! removed afterwards; a start removes the spools a killed export left ([`spool`]). Nothing
//! is built whole in memory.

pub mod spool;

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::Response;
use axum::routing::get;
use axum::Router;
use serde::Deserialize;
use serde_json::{json, Value};
use tokio::sync::mpsc;
use utoipa::{IntoParams, ToSchema};

use crate::api::common::{session_file, session_query};
use crate::api::{ApiError, ApiQuery, AppState};
use crate::archive::bids;
use crate::catalog::{Calibration, SessionDevice, SessionState, SessionSummary, StreamStats, SyncCheckRow};
use crate::config::DatasetConfig;

const MAX_SESSIONS: u32 = 10_000;
const CHUNK: usize = 64 * 1024;

/// What each session is exported as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DatasetFormat {
    /// The session files as recorded.
    Mcap,
    /// Tracker (and glove) streams as BIDS-Motion TSV with sidecars.
    BidsMotion,
}

/// The state of a finished session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum FinishedState {
    Complete,
    Interrupted,
    Failed,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DatasetQuery {
    /// Scenario name.
    #[param(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub scenario: Option<String>,
    /// Subject code.
    #[param(pattern = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]
    pub subject: Option<String>,
    /// `key=value`.
    #[param(
        pattern = "^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}=[^\\x00-\\x1f\\x7f-\\x9f\\u2028\\u2029\\u202a-\\u202e\\u2066-\\u2069]{1,200}$"
    )]
    pub label: Option<String>,
    /// Default: complete and interrupted.
    pub state: Option<FinishedState>,
    /// `mcap` (default) or `bids-motion`.
    pub format: Option<DatasetFormat>,
}

pub fn routes() -> Router<AppState> {
    Router::new().route("/datasets", get(download))
}

/// Everything exported about one session.
struct Item {
    summary: SessionSummary,
    streams: Vec<StreamStats>,
    devices: Vec<SessionDevice>,
    calibrations: Vec<Calibration>,
    /// The last sync check of each stream.
    sync: Vec<SyncCheckRow>,
    annotations: Vec<(u64, String)>,
    path: PathBuf,
    bytes: u64,
}

/// A dataset of sessions as one tar archive (see the module docs for the layout).
#[utoipa::path(get, path = "/api/v1/datasets", tag = "datasets", params(DatasetQuery),
    responses((status = 200, description = "A tar archive", content_type = "application/x-tar", body = inline(crate::api::common::FileBody))))]
pub async fn download(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<DatasetQuery>,
) -> Result<Response, ApiError> {
    let format = q.format.unwrap_or(DatasetFormat::Mcap);
    let mut query = session_query(q.scenario.as_ref(), q.subject.as_ref(), q.label.as_ref())?;
    let wanted_state: Option<SessionState> = q.state.map(|s| match s {
        FinishedState::Complete => SessionState::Complete,
        FinishedState::Interrupted => SessionState::Interrupted,
        FinishedState::Failed => SessionState::Failed,
    });
    query.state = wanted_state;
    query.limit = Some(MAX_SESSIONS + 1);
    let data = state.data().clone();
    let (items, scenarios, subjects) = state
        .db(move |c| {
            let mut found = c.query_sessions(&query)?;
            found.retain(|s| match wanted_state {
                Some(st) => s.session.state == st,
                None => matches!(s.session.state, SessionState::Complete | SessionState::Interrupted),
            });
            if found.len() > MAX_SESSIONS as usize {
                return Err(ApiError::unprocessable(format!(
                    "the query matches more than {MAX_SESSIONS} sessions; narrow it"
                )));
            }
            if found.is_empty() {
                return Err(ApiError::not_found("no finished session matches the query"));
            }
            found.reverse(); // oldest first
            let mut items = Vec::new();
            let mut scenarios = BTreeMap::new();
            let mut subjects = BTreeMap::new();
            for s in found {
                let id = s.session.id.clone();
                let path = session_file(&data, &s.session.mcap_path)?;
                let bytes = std::fs::metadata(&path)
                    .map_err(|e| ApiError::not_found(format!("the file of session {id} is missing: {e}")))?
                    .len();
                if !scenarios.contains_key(&s.session.scenario) {
                    let sc = c.scenario_by_name(&s.session.scenario)?;
                    scenarios.insert(s.session.scenario.clone(), sc);
                }
                if !subjects.contains_key(&s.session.subject) {
                    let su = c.subject_by_code(&s.session.subject)?;
                    subjects.insert(s.session.subject.clone(), su);
                }
                items.push(Item {
                    streams: c.session_streams(&id)?,
                    devices: c.session_devices(&id)?,
                    calibrations: c.session_calibrations(&id)?,
                    sync: c.sync_checks(&id)?,
                    annotations: c.annotations(&id)?.into_iter().map(|a| (a.time_ns, a.label)).collect(),
                    summary: s,
                    path,
                    bytes,
                });
            }
            Ok((items, scenarios, subjects))
        })
        .await?;
    let (tx, mut rx) = mpsc::channel::<Result<Bytes, std::io::Error>>(8);
    let exports = state.data().root().join("exports");
    let dataset = state.supervisor().config().dataset.clone();
    let name =
        format!("graspdb-dataset-{}.tar", if format == DatasetFormat::Mcap { "mcap" } else { "bids-motion" });
    std::thread::Builder::new()
        .name("dataset".into())
        .spawn(move || {
            let out = ChannelWriter { tx: tx.clone(), buf: Vec::with_capacity(CHUNK) };
            if let Err(e) = write_archive(out, format, &items, &scenarios, &subjects, &exports, &dataset) {
                if e.kind() == std::io::ErrorKind::BrokenPipe {
                    tracing::info!("dataset download abandoned by the client");
                } else {
                    tracing::error!(
                        "dataset archive failed mid-stream (the client gets a truncated tar): {e}"
                    );
                    let _ = tx.blocking_send(Err(e));
                }
            }
        })
        .map_err(|e| ApiError::internal(format!("cannot start the dataset writer: {e}")))?;
    let stream = futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx));
    let mut r = Response::new(Body::from_stream(stream));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/x-tar"));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        r.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(r)
}

/// `Write` into the response body: 64 KiB pieces into a bounded channel (back-pressure:
/// the writer thread waits for the client).
struct ChannelWriter {
    tx: mpsc::Sender<Result<Bytes, std::io::Error>>,
    buf: Vec<u8>,
}

impl ChannelWriter {
    fn send(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let piece = Bytes::from(std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK)));
        self.tx.blocking_send(Ok(piece)).map_err(|_| std::io::Error::from(std::io::ErrorKind::BrokenPipe))
    }
}

impl Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let room = CHUNK - self.buf.len();
        let n = room.min(data.len());
        self.buf.extend_from_slice(&data[..n]);
        if self.buf.len() >= CHUNK {
            self.send()?;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.send()
    }
}

fn header(size: u64) -> tar::Header {
    let mut h = tar::Header::new_gnu();
    h.set_size(size);
    h.set_mode(0o644);
    h.set_entry_type(tar::EntryType::Regular);
    let now =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    h.set_mtime(now);
    h
}

fn append_bytes<W: Write>(b: &mut tar::Builder<W>, name: &str, data: &[u8]) -> std::io::Result<()> {
    b.append_data(&mut header(data.len() as u64), name, data)
}

fn append_file<W: Write>(b: &mut tar::Builder<W>, name: &str, path: &Path, size: u64) -> std::io::Result<()> {
    let file = std::fs::File::open(path)?;
    // Exactly `size` bytes: a file that grew since would otherwise corrupt the archive.
    let reader = std::io::Read::take(file, size);
    b.append_data(&mut header(size), name, reader)
}

/// One CSV field (RFC 4180 quoting).
fn csv(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_string()
    }
}

fn sessions_csv(items: &[Item]) -> String {
    let mut s = String::from(
        "id,scenario,subject,state,started_ns,stopped_ns,duration_secs,messages,bytes,sha256,labels\n",
    );
    for it in items {
        let x = &it.summary.session;
        let labels: Vec<String> = x.labels.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let duration =
            x.stopped_ns.map(|t| format!("{:.3}", (t - x.started_ns) as f64 / 1e9)).unwrap_or_default();
        let row = [
            x.id.clone(),
            x.scenario.clone(),
            x.subject.clone(),
            x.state.as_str().to_string(),
            x.started_ns.to_string(),
            x.stopped_ns.map(|v| v.to_string()).unwrap_or_default(),
            duration,
            it.summary.messages.to_string(),
            x.bytes.to_string(),
            x.sha256.clone().unwrap_or_default(),
            labels.join(";"),
        ];
        s.push_str(&row.iter().map(|f| csv(f)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

fn write_archive<W: Write>(
    out: W,
    format: DatasetFormat,
    items: &[Item],
    scenarios: &BTreeMap<String, crate::catalog::Scenario>,
    subjects: &BTreeMap<String, crate::catalog::Subject>,
    exports: &Path,
    dataset: &DatasetConfig,
) -> std::io::Result<()> {
    let mut files: Vec<Value> = Vec::new();
    let mut spooled: Vec<bids::SpooledFile> = Vec::new();
    let mut tables = bids::Tables::default();
    let mut runs_of: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut notes: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let _spool;
    match format {
        DatasetFormat::Mcap => {
            for it in items {
                let x = &it.summary.session;
                files.push(json!({ "path": format!("mcap/{}.mcap", x.id), "session": x.id, "bytes": it.bytes, "sha256": x.sha256 }));
            }
        }
        DatasetFormat::BidsMotion => {
            let spool = spool::Spool::create(exports)?;
            let dir = spool.path().to_path_buf();
            _spool = spool;
            // Items are oldest first: runs count up in recording order within one subject,
            // BIDS session and task.
            for it in items {
                let x = &it.summary.session;
                let task = scenarios.get(&x.scenario).map_or("", |s| s.task.as_str());
                let ses = bids::session_label(&x.labels, x.started_ns);
                let sub = bids::label(&x.subject);
                let run = tables.next_run(&x.subject, &ses, &x.scenario);
                tables.add_participant(&x.subject);
                let info = bids::SessionInfo {
                    id: &x.id,
                    subject: &x.subject,
                    scenario: &x.scenario,
                    task_description: task,
                    devices: &it.devices,
                    annotations: &it.annotations,
                    ses: &ses,
                    run,
                    dataset,
                };
                let converted =
                    bids::convert_session(&it.path, &dir, &info).map_err(std::io::Error::other)?;
                let made = converted.files;
                if !converted.notes.is_empty() {
                    notes.insert(x.id.clone(), converted.notes);
                }
                if !converted.scans.is_empty() {
                    runs_of.entry(x.id.clone()).or_default().push(format!("sub-{sub} ses-{ses} run-{run}"));
                    tables.add_scans(&x.subject, &ses, x.started_ns, converted.scans);
                }
                for f in &made {
                    files.push(
                        json!({ "path": f.name, "session": x.id, "bytes": f.bytes, "sha256": f.sha256 }),
                    );
                }
                spooled.extend(made);
            }
        }
    }
    let csv_text = sessions_csv(items);
    let manifest = manifest(format, items, scenarios, subjects, &files, &notes);
    let mut b = tar::Builder::new(out);
    append_bytes(&mut b, "manifest.json", manifest.as_bytes())?;
    append_bytes(&mut b, "sessions.csv", csv_text.as_bytes())?;
    match format {
        DatasetFormat::Mcap => {
            for it in items {
                append_file(&mut b, &format!("mcap/{}.mcap", it.summary.session.id), &it.path, it.bytes)?;
            }
        }
        DatasetFormat::BidsMotion => {
            append_bytes(&mut b, "dataset_description.json", bids::dataset_description(dataset).as_bytes())?;
            append_bytes(&mut b, "README.md", readme(dataset, items, scenarios, &runs_of).as_bytes())?;
            for (name, text) in tables.files() {
                append_bytes(&mut b, &name, text.as_bytes())?;
            }
            append_bytes(&mut b, ".bidsignore", b"manifest.json\nsessions.csv\n")?;
            for f in &spooled {
                append_file(&mut b, &f.name, &f.path, f.bytes)?;
            }
        }
    }
    let mut out = b.into_inner()?;
    out.flush()
}

/// The export's README: the config's description, then what was recorded and how the
/// files relate to the sessions and to each other in time.
fn readme(
    dataset: &DatasetConfig,
    items: &[Item],
    scenarios: &BTreeMap<String, crate::catalog::Scenario>,
    runs_of: &BTreeMap<String, Vec<String>>,
) -> String {
    let name = dataset.name.clone().unwrap_or_else(|| "graspdb export".into());
    let mut s = format!("# {name}\n\n");
    if let Some(d) = &dataset.description {
        s.push_str(&format!("{}\n\n", d.trim()));
    }
    if !dataset.authors.is_empty() {
        s.push_str(&format!("Authors: {}.\n\n", dataset.authors.join(", ")));
    }
    if let Some(l) = &dataset.license {
        s.push_str(&format!("Licence: {l}.\n\n"));
    }
    let subjects: BTreeSet<&str> = items.iter().map(|i| i.summary.session.subject.as_str()).collect();
    s.push_str(&format!(
        "Reach-to-grasp recordings exported by graspdb {}: {} session(s) of {} participant(s). \
         Each graspdb session is one run (`run-<index>`) of a BIDS session: its `bids_session` \
         label when it has one, else the UTC day it was recorded; runs are numbered in \
         recording order per participant, session and task.\n\n",
        env!("CARGO_PKG_VERSION"),
        items.len(),
        subjects.len()
    ));
    s.push_str("## Tasks\n\n");
    let used: BTreeSet<&str> = items.iter().map(|i| i.summary.session.scenario.as_str()).collect();
    for name in used {
        match scenarios.get(name) {
            Some(sc) => {
                let object =
                    if sc.object.is_empty() { String::new() } else { format!(" (object: {})", sc.object) };
                let task = if sc.task.is_empty() { "no task description" } else { sc.task.as_str() };
                s.push_str(&format!("- `task-{}`: {task}{object}\n", bids::label(name)));
            }
            None => s.push_str(&format!("- `task-{}`\n", bids::label(name))),
        }
    }
    s.push_str(
        "\n## Files and time\n\n\
         Per run, every tracking system (`tracksys-<device>`: the magnetic tracker's stations as \
         positions and quaternions, the data glove's normalised flexures as MISC channels) has a \
         `_motion.tsv` whose first column (LATENCY) is the acquisition time in seconds from the \
         run's one time origin: the first sample of any of its systems. That instant is every \
         motion file's `acq_time` in the session's `_scans.tsv`, and annotations in `_events.tsv` \
         count from it too, so systems and events align as recorded. Stamps are estimated \
         acquisition times (each device's counter through a clock fit); `manifest.json` states \
         each stream's clock model and last sync check. Camera images and the raw device bytes \
         are not part of BIDS-Motion: export with `format=mcap` for the full sessions.\n\n",
    );
    s.push_str("## Sessions\n\n| graspdb session | run |\n|---|---|\n");
    for it in items {
        let id = &it.summary.session.id;
        let runs =
            runs_of.get(id).map_or_else(|| "not converted (see manifest.json)".to_string(), |r| r.join(", "));
        s.push_str(&format!("| `{id}` | {runs} |\n"));
    }
    s
}

/// How far to trust each data stream's stamps: its clock model (the last fit of its device's
/// counter against the session clock, from `/<device>/clock`; null when the stamps are host
/// receive times) and its last sync check against the tracker (null when never checked).
fn timing(streams: &[StreamStats], sync: &[SyncCheckRow]) -> Vec<Value> {
    streams
        .iter()
        .filter(|s| {
            !s.topic.ends_with("/clock") && !s.topic.ends_with("/raw") && s.topic != "/events" && s.topic != "/rosout"
        })
        .map(|s| {
            let device = s.topic.rsplit_once('/').map_or("", |(d, _)| d);
            let clock_topic = format!("{device}/clock");
            let clock = streams.iter().find(|c| c.topic == clock_topic).and_then(|c| c.clock.clone());
            let check = sync.iter().find(|c| c.stream == s.topic).map(|c| {
                json!({
                    "status": c.status,
                    "lag_ns": c.lag_ns,
                    "uncertainty_ns": c.uncertainty_ns,
                    "reference": c.reference,
                    "checked_ns": c.checked_ns,
                })
            });
            json!({
                "topic": s.topic,
                "stamps": if clock.is_some() { "device counter through the clock model" } else { "host receive time" },
                "clock_model": clock,
                "sync_check": check,
            })
        })
        .collect()
}

fn manifest(
    format: DatasetFormat,
    items: &[Item],
    scenarios: &BTreeMap<String, crate::catalog::Scenario>,
    subjects: &BTreeMap<String, crate::catalog::Subject>,
    files: &[Value],
    notes: &BTreeMap<String, Vec<String>>,
) -> String {
    let mut labels: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    let mut devices: BTreeMap<&str, Value> = BTreeMap::new();
    let mut calibrations: BTreeMap<i64, Value> = BTreeMap::new();
    let sessions: Vec<Value> = items
        .iter()
        .map(|it| {
            let x = &it.summary.session;
            for (k, v) in &x.labels {
                labels.entry(k).or_default().insert(v);
            }
            for d in &it.devices {
                devices.insert(&d.name, json!({ "name": d.name, "kind": d.kind, "model": d.model, "serial": d.serial }));
            }
            for c in &it.calibrations {
                calibrations.insert(c.id, serde_json::to_value(c).unwrap_or(Value::Null));
            }
            json!({
                "id": x.id,
                "scenario": x.scenario,
                "subject": x.subject,
                "state": x.state.as_str(),
                "labels": x.labels,
                "started_ns": x.started_ns,
                "stopped_ns": x.stopped_ns,
                "bytes": it.bytes,
                "sha256": x.sha256,
                "messages": it.summary.messages,
                "streams": it.streams,
                "devices": it.devices,
                "calibrations": it.calibrations.iter().map(|c| c.id).collect::<Vec<_>>(),
                "timing": timing(&it.streams, &it.sync),
                "annotations": it.annotations.iter().map(|(t, l)| json!({"time_ns": t, "label": l})).collect::<Vec<_>>(),
                "notes": notes.get(&x.id),
            })
        })
        .collect();
    let m = json!({
        "graspdb_version": env!("CARGO_PKG_VERSION"),
        "format": if format == DatasetFormat::Mcap { "mcap" } else { "bids-motion" },
        "created_ns": crate::catalog::now_ns(),
        "sessions": sessions,
        "scenarios": scenarios.values().collect::<Vec<_>>(),
        "subjects": subjects.values().collect::<Vec<_>>(),
        "labels": labels,
        "devices": devices.into_values().collect::<Vec<_>>(),
        "calibrations": calibrations.into_values().collect::<Vec<_>>(),
        "files": files,
    });
    serde_json::to_string_pretty(&m).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_names_each_streams_clock_model_and_sync_check() {
        let stream = |topic: &str, clock: Option<Value>| StreamStats {
            topic: topic.into(),
            clock,
            ..StreamStats::default()
        };
        let streams = [
            stream("/camera_left/image", None),
            stream("/camera_left/clock", Some(json!({"offset_ns": 5}))),
            stream("/camera_left/raw", None),
            stream("/force/forces", None),
        ];
        let sync = [SyncCheckRow {
            session_id: "a".into(),
            stream: "/camera_left/image".into(),
            kind: "camera".into(),
            reference: "/tracker/tf:object".into(),
            status: "ok".into(),
            lag_ns: Some(12_000_000),
            uncertainty_ns: Some(30_000),
            samples: 300,
            used: 290,
            detail: json!({}),
            checked_ns: 1,
            job_id: None,
        }];
        let t = timing(&streams, &sync);
        assert_eq!(t.len(), 2, "{t:?}");
        assert_eq!(t[0]["clock_model"]["offset_ns"], 5);
        assert_eq!(t[0]["sync_check"]["lag_ns"], 12_000_000);
        assert_eq!(t[1]["topic"], "/force/forces");
        assert!(t[1]["clock_model"].is_null() && t[1]["sync_check"].is_null());
        assert_eq!(t[1]["stamps"], "host receive time");
    }

    #[test]
    fn csv_quotes() {
        assert_eq!(csv("a,b"), "\"a,b\"");
        assert_eq!(csv("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv("plain"), "plain");
    }
}
