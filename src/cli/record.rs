//! `graspdb record`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;

use super::{streams_table, Cli, Output};
use crate::capture::{self, SessionRequest};
use crate::config::Config;
use crate::paths::DataDir;

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Scenario name (created if new).
    #[arg(long)]
    pub scenario: String,
    /// Subject code (registered if new).
    #[arg(long)]
    pub subject: String,
    /// A session label, KEY=VALUE; repeatable (at most 32). Keys: letters, digits, _ . : -;
    /// values: one line, at most 200 characters. `grasp=top|side` steers the emulated reach
    /// (without it the emulated reaches alternate, top first).
    #[arg(long = "label", value_parser = parse_label)]
    pub labels: Vec<(String, String)>,
    /// How long to record, e.g. 10s, 2min; until Ctrl-C when absent.
    #[arg(long, value_parser = humantime::parse_duration)]
    pub duration: Option<Duration>,
}

fn parse_label(s: &str) -> Result<(String, String), String> {
    crate::labels::parse_pair(s).map_err(|e| e.to_string())
}

pub fn run(args: &RecordArgs, cli: &Cli, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let config = Config::load(cli.config.as_deref())?;
    let labels = crate::labels::collect(&args.labels)?;
    let mut request = SessionRequest {
        scenario: args.scenario.clone(),
        subject: args.subject.clone(),
        labels,
        ..Default::default()
    };
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        // Ctrl-C / SIGTERM end the session cleanly (state `complete`).
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("signal handler")?;
    }
    request.taps = crate::live::scenario_stages(data, &request.scenario);
    if config.lsl.outlets {
        request.taps.push(Arc::new(crate::live::lsl_outlets::LslOutletSource::new(&config)));
    }
    let session = capture::start(data, &config, &request)?;
    if !out.json {
        eprintln!("recording session {} -> {}", session.id, session.mcap_path.display());
    }
    let bar = progress_bar(out, args.duration);
    let started = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(100));
        let elapsed = started.elapsed();
        if let Some(bar) = &bar {
            bar.set_position(elapsed.as_millis() as u64);
            let messages: u64 = session.live().iter().map(|s| s.messages).sum();
            bar.set_message(format!("{messages} messages"));
        }
        if interrupted.load(Ordering::Relaxed) {
            break;
        }
        if args.duration.is_some_and(|d| elapsed >= d) {
            break;
        }
        if session.writer_ended() {
            // The writer has logged its error; the session ends now, not at --duration.
            break;
        }
        if session.devices_ended() {
            tracing::error!("every device stopped; finishing the session");
            break;
        }
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let report = session.stop()?;
    out.emit(&report, || {
        let mut s = format!(
            "session  {}\nstate    {}\nfile     {}\nduration {:.2} s, {}\nsha256   {}\n",
            report.session,
            report.state.as_str(),
            report.file.display(),
            report.duration_secs,
            super::format_bytes(report.bytes),
            report.sha256
        );
        if let Some(e) = &report.error {
            s.push_str(&format!("error    {e}\n"));
        }
        s.push_str(&streams_table(&report.streams));
        let secs = report.duration_secs.max(1e-9);
        s.push_str(&format!(
            "cpu      recorder {:.2} s ({:.1} % of one core), live {:.2} s ({:.1} %), emulators {:.2} s ({:.1} %)\n",
            report.cpu.recorder_secs,
            100.0 * report.cpu.recorder_secs / secs,
            report.cpu.live_secs,
            100.0 * report.cpu.live_secs / secs,
            report.cpu.emulator_secs,
            100.0 * report.cpu.emulator_secs / secs
        ));
        s
    })?;
    if let Some(e) = &report.writer_error {
        // Printed above (state and error, text or JSON); the exit code says it too.
        return Err(RecordFailed {
            session: report.session.clone(),
            state: report.state.as_str(),
            error: e.clone(),
        }
        .into());
    }
    Ok(())
}

/// A session that ended early because its file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("session {session} ended {state}: {error}")]
pub struct RecordFailed {
    pub session: String,
    pub state: &'static str,
    pub error: String,
}

fn progress_bar(out: &Output, duration: Option<Duration>) -> Option<indicatif::ProgressBar> {
    if !out.interactive() {
        return None;
    }
    let bar = match duration {
        Some(d) => indicatif::ProgressBar::new(d.as_millis() as u64),
        None => indicatif::ProgressBar::new_spinner(),
    };
    let style = indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {msg}")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    Some(bar)
}
