//! `graspdb sync check SESSION`: each camera's and glove's lag against the tracker, measured on
//! the session (`workflows::sync`), printed and stored with it.

use anyhow::Context;
use clap::{Args, Subcommand};

use super::errors::workflow_error;
use super::Output;
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::workflows::sync::{profile_svg, sync_check, StreamCheck, SyncReport, SyncRequest};

#[derive(Debug, Subcommand)]
pub enum SyncCommand {
    /// Measure how late each camera's and glove's stamps are against the tracker, from a session
    /// where a tracked marker moves in view (the wand session, or a reach with a tracked object)
    /// and the hand reaches (for the glove); store the lags with the session.
    Check(CheckArgs),
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Session id (or unique prefix).
    pub session: String,
    /// The tracker station carrying the marker the cameras see.
    #[arg(long, default_value = "object")]
    pub station: String,
    /// The tracker_camera calibration to project through (default: the one in force for the session).
    #[arg(long)]
    pub calibration: Option<i64>,
    /// Print only; store nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Also draw the misfit against the lag of each stream (SVG).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<std::path::PathBuf>,
}

pub fn run(cmd: &SyncCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let SyncCommand::Check(args) = cmd;
    let catalog = Catalog::open(&data.catalog())?;
    let req = SyncRequest {
        session: args.session.clone(),
        station: args.station.clone(),
        calibration: args.calibration,
        store: !args.dry_run,
        job_id: None,
    };
    // the catalog's own error, so the exit code tells what it was
    let report = sync_check(data, &catalog, &req).map_err(workflow_error)?;
    if let Some(svg) = &args.svg {
        std::fs::write(svg, profile_svg(&report))
            .with_context(|| format!("cannot write {}", svg.display()))?;
    }
    out.emit(&report, || text(&report))
}

fn line(s: &StreamCheck) -> String {
    let lag = match (s.lag_ms, s.uncertainty_ms) {
        (Some(l), Some(u)) => format!("{l:+8.2} ± {u:.2} ms"),
        _ => format!("{:>17}", "-"),
    };
    let used = s.estimate.as_ref().map_or_else(
        || format!("{} messages", s.messages),
        |e| format!("{} used, {} moving of {}", e.used, e.moving, e.samples),
    );
    let mut t = format!("  {:<22} {:<18} {lag}  ({used})\n", s.stream, s.status);
    if let Some(n) = &s.note {
        t.push_str(&format!("  {:<22} {n}\n", ""));
    }
    t
}

fn text(r: &SyncReport) -> String {
    let mut t = format!(
        "session {}: lag of each stream against {} (positive: its stamps are late; subtract to align)\n",
        r.session, r.tracker_topic
    );
    t.push_str(&format!(
        "  calibration: {}; camera marker station: {}\n",
        r.calibration.map_or("none".to_string(), |c| c.to_string()),
        r.station
    ));
    for s in &r.streams {
        t.push_str(&line(s));
    }
    if r.streams.is_empty() {
        t.push_str("  no camera or glove streams\n");
    }
    if let Some(d) = &r.damage {
        t.push_str(&format!("  file damaged: {d} (checked up to there)\n"));
    }
    if r.stored {
        t.push_str("stored with the session (sessions show)\n");
    }
    t
}
