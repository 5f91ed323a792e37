//! `graspdb sessions list | show | recover | export-rosbag2 | export-bids`.

use clap::Subcommand;
use serde::Serialize;

use super::{format_bytes, streams_table, Output};
use crate::archive;
use crate::catalog::{Catalog, Session, SessionQuery, SessionState, StreamStats};
use crate::paths::{format_utc, DataDir};

#[derive(Debug, Subcommand)]
pub enum SessionsCommand {
    /// Sessions, newest first.
    List {
        #[arg(long)]
        scenario: Option<String>,
        #[arg(long)]
        subject: Option<String>,
        /// recording, complete, interrupted or failed.
        #[arg(long)]
        state: Option<SessionState>,
        /// Only sessions with this label (`key=value`).
        #[arg(long, value_name = "KEY=VALUE", value_parser = parse_label)]
        label: Option<(String, String)>,
        /// At most this many sessions (the newest).
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..))]
        limit: u32,
        /// Cursor: only sessions older than this one (the last id of the previous page).
        #[arg(long, value_name = "ID")]
        after: Option<String>,
    },
    /// One session with its streams.
    Show { id: String },
    /// Recover sessions left in `recording` by a killed or crashed recorder.
    Recover,
    /// Write a session as a rosbag2 folder (its MCAP and a metadata.yaml) for `ros2 bag play`.
    #[command(name = "export-rosbag2")]
    ExportRosbag2 {
        id: String,
        /// The folder to create (or an empty one).
        dir: std::path::PathBuf,
    },
    /// Write a session's tracker and glove streams as a BIDS-Motion dataset folder (one run;
    /// `GET /api/v1/datasets?format=bids-motion` bundles many sessions).
    #[command(name = "export-bids")]
    ExportBids {
        id: String,
        /// The folder to create (or an empty one).
        dir: std::path::PathBuf,
    },
}

#[derive(Serialize)]
struct SessionDetail {
    #[serde(flatten)]
    session: Session,
    file: String,
    streams: Vec<StreamStats>,
    /// Files derived from the session (e.g. per-frame postures), paths under the data dir.
    derived: Vec<crate::catalog::DerivedFile>,
    /// The last sync check of each stream (`graspdb sync check`).
    sync: Vec<crate::catalog::SyncCheckRow>,
}

/// `recovered_at_start`: what the start of this process recovered (before the command ran);
/// `config`: the config file (`export-bids` takes its `[dataset]`).
pub fn run(
    cmd: &SessionsCommand,
    data: &DataDir,
    config: Option<&std::path::Path>,
    recovered_at_start: Vec<archive::RecoveryReport>,
    out: &Output,
) -> anyhow::Result<()> {
    let mut catalog = Catalog::open(&data.catalog())?;
    match cmd {
        SessionsCommand::List { scenario, subject, state, label, limit, after } => {
            let query = SessionQuery {
                scenario: scenario.clone(),
                subject: subject.clone(),
                state: *state,
                label: label.clone(),
                before_id: after.clone(),
                limit: Some(limit.saturating_add(1)),
                ..SessionQuery::default()
            };
            let mut sessions: Vec<Session> =
                catalog.query_sessions(&query)?.into_iter().map(|s| s.session).collect();
            let more = sessions.len() > *limit as usize;
            sessions.truncate(*limit as usize);
            let next = if more { sessions.last().map(|s| s.id.clone()) } else { None };
            out.emit(&sessions, || list_text(&sessions, next.as_deref()))
        }
        SessionsCommand::Show { id } => {
            let session = catalog.session(id)?;
            let streams = catalog.session_streams(id)?;
            let file = data.resolve(&session.mcap_path).display().to_string();
            let derived = catalog.derived_files(id)?;
            let sync = catalog.sync_checks(&session.id)?;
            let detail = SessionDetail { session, file, streams, derived, sync };
            out.emit(&detail, || show_text(&detail))
        }
        SessionsCommand::ExportRosbag2 { id, dir } => {
            let session = finished(&catalog, id)?;
            let folder = archive::rosbag2::export_folder(&data.resolve(&session.mcap_path), dir)?;
            out.emit(&folder, || {
                format!(
                    "{}: {} messages on {} topics ({}); play with: ros2 bag play {}\n",
                    folder.folder.display(),
                    folder.messages,
                    folder.topics,
                    if folder.linked { "the session file linked" } else { "the session file copied" },
                    folder.folder.display()
                )
            })
        }
        SessionsCommand::ExportBids { id, dir } => {
            let session = finished(&catalog, id)?;
            let dataset = crate::config::Config::load(config)?.dataset;
            let task = catalog.scenario_by_name(&session.scenario)?.task;
            let devices = catalog.session_devices(id)?;
            let annotations: Vec<(u64, String)> =
                catalog.annotations(id)?.into_iter().map(|a| (a.time_ns, a.label)).collect();
            let ses = archive::bids::session_label(&session.labels, session.started_ns);
            let info = archive::bids::SessionInfo {
                id: &session.id,
                subject: &session.subject,
                scenario: &session.scenario,
                task_description: &task,
                devices: &devices,
                annotations: &annotations,
                ses: &ses,
                run: 1,
                dataset: &dataset,
            };
            let file = data.resolve(&session.mcap_path);
            let folder = archive::bids::export_folder(&file, dir, &info, session.started_ns)?;
            out.emit(&folder, || {
                let mut t = format!(
                    "{}: {} files ({}), sub-{} ses-{ses} run-1\n",
                    folder.folder.display(),
                    folder.files.len(),
                    format_bytes(folder.bytes),
                    archive::bids::label(&session.subject)
                );
                for n in &folder.notes {
                    t.push_str(&format!("note: {n}\n"));
                }
                t
            })
        }
        SessionsCommand::Recover => {
            // Opening the data directory already recovered what could be: that is this
            // command's work, reported with what a second pass does (a session whose
            // recorder ended meanwhile, a retry, a kept file now indexed). A session in both
            // keeps the later report.
            let mut reports = recovered_at_start;
            let mut again = archive::recover_all(data, &mut catalog)?;
            again.extend(crate::archive::recover::index_kept_files(data, &mut catalog));
            for r in again {
                reports.retain(|earlier| earlier.session != r.session);
                reports.push(r);
            }
            out.emit(&reports, || {
                if reports.is_empty() {
                    return "no unfinished sessions\n".to_string();
                }
                reports
                    .iter()
                    .map(|r| match &r.skipped {
                        None => format!(
                            "{}: interrupted, {} messages kept ({} -> {})\n",
                            r.session,
                            r.messages,
                            format_bytes(r.original_bytes),
                            format_bytes(r.recovered_bytes)
                        ),
                        Some(why) => format!("{}: {why}\n", r.session),
                    })
                    .collect()
            })
        }
    }
}

/// The session, refused while it records.
fn finished(catalog: &Catalog, id: &str) -> anyhow::Result<Session> {
    let session = catalog.session(id)?;
    if session.state == SessionState::Recording {
        anyhow::bail!("session {id} is still recording");
    }
    Ok(session)
}

fn parse_label(s: &str) -> Result<(String, String), String> {
    crate::labels::parse_pair(s).map_err(|e| e.to_string())
}

fn duration_text(s: &Session) -> String {
    match s.stopped_ns {
        Some(stop) => format!("{:.1} s", stop.saturating_sub(s.started_ns) as f64 / 1e9),
        None => "-".into(),
    }
}

/// `next`: the cursor of the next page, when there is one.
fn list_text(sessions: &[Session], next: Option<&str>) -> String {
    if sessions.is_empty() {
        return "no sessions\n".into();
    }
    let mut s = format!(
        "{:<36}  {:<11}  {:<16}  {:<10}  {:<24}  {:>9}  {:>10}\n",
        "id", "state", "scenario", "subject", "started (UTC)", "duration", "size"
    );
    for x in sessions {
        s.push_str(&format!(
            "{:<36}  {:<11}  {:<16}  {:<10}  {:<24}  {:>9}  {:>10}\n",
            x.id,
            x.state.as_str(),
            x.scenario,
            x.subject,
            format_utc(x.started_ns),
            duration_text(x),
            format_bytes(x.bytes)
        ));
    }
    if let Some(id) = next {
        s.push_str(&format!("more: --after {id}\n"));
    }
    s
}

fn show_text(d: &SessionDetail) -> String {
    let s = &d.session;
    let labels: Vec<String> = s.labels.iter().map(|(k, v)| format!("{k}={v}")).collect();
    let mut t = format!(
        "session   {}\nstate     {}\nscenario  {}\nsubject   {}\nlabels    {}\nstarted   {}\nduration  {}\nfile      {}\nsize      {}\nsha256    {}\n",
        s.id,
        s.state.as_str(),
        s.scenario,
        s.subject,
        if labels.is_empty() { "-".into() } else { labels.join(" ") },
        format_utc(s.started_ns),
        duration_text(s),
        d.file,
        format_bytes(s.bytes),
        s.sha256.as_deref().unwrap_or("-"),
    );
    if let Some(e) = &s.error {
        t.push_str(&format!("note      {e}\n"));
    }
    t.push_str(&streams_table(&d.streams));
    t.push_str(&super::timing_table(&d.streams));
    for f in &d.derived {
        let by = f.job_id.map_or_else(|| "the CLI".to_string(), |j| format!("job {j}"));
        t.push_str(&format!(
            "derived   {} ({}, {} messages on {}, by {by})\n",
            f.path,
            f.kind,
            f.messages,
            f.topics.join(", ")
        ));
    }
    for c in &d.sync {
        t.push_str(&format!("sync      {}\n", crate::workflows::sync::describe(c)));
    }
    t
}
