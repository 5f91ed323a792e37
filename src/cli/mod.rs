//! Command-line interface: argument types and one function per command.
//!
//! Every command accepts `--data-dir DIR` and `--json` (one JSON document on stdout).

mod calibrate;
mod decode;
mod devices;
mod errors;
mod hand_state;
mod posture;
mod recognition;
mod record;
mod serve;
mod sessions;
mod sync;
mod trajectory;

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use crate::archive;
use crate::catalog::{Catalog, CatalogError};
use crate::paths::{DataDir, DEFAULT_DATA_DIR};

/// graspdb: record grasping sessions from a Polhemus Liberty (and friends) into MCAP + SQLite.
#[derive(Debug, Parser)]
#[command(name = "graspdb", version, about)]
pub struct Cli {
    /// Data directory (catalog, sessions, models, exports).
    #[arg(long, global = true, default_value = DEFAULT_DATA_DIR)]
    pub data_dir: PathBuf,
    /// Print one JSON document on stdout instead of text.
    #[arg(long, global = true)]
    pub json: bool,
    /// Config file (TOML); the embedded default (emulated devices) when absent.
    #[arg(long, global = true, env = "GRASPDB_CONFIG")]
    pub config: Option<PathBuf>,
    /// More log output on stderr (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Record a session from the configured devices.
    Record(record::RecordArgs),
    /// List, show and recover sessions.
    #[command(subcommand)]
    Sessions(sessions::SessionsCommand),
    /// Decode a raw device byte dump (a file or stdin) into JSON lines.
    Decode(decode::DecodeArgs),
    /// Check the streams' time alignment on a recorded session.
    #[command(subcommand)]
    Sync(sync::SyncCommand),
    /// Compute and store a calibration.
    #[command(subcommand)]
    Calibrate(calibrate::CalibrateCommand),
    /// List, show and invalidate stored calibrations.
    #[command(subcommand)]
    Calibrations(calibrate::CalibrationsCommand),
    /// Run the appliance: HTTP API, dashboard and job worker (Ctrl-C / SIGTERM stop it).
    Serve(serve::ServeArgs),
    /// Print the OpenAPI document of the HTTP API (`graspdb openapi > schema/openapi.json`).
    Openapi,
    /// Train a recognition model and store it in the catalog.
    #[command(subcommand)]
    Train(recognition::TrainCommand),
    /// Evaluate a recogniser on a named data set and print its figures.
    #[command(subcommand)]
    Eval(recognition::EvalCommand),
    /// Run a stored model over archived sessions.
    #[command(subcommand)]
    Recognize(recognition::RecognizeCommand),
    /// Turn external data into archived sessions.
    #[command(subcommand)]
    Import(recognition::ImportCommand),
    /// List and export stored models.
    #[command(subcommand)]
    Models(recognition::ModelsCommand),
    /// Serial ports and cameras on this machine; probe the configured devices.
    #[command(subcommand)]
    Devices(devices::DevicesCommand),
}

/// Sets up logging to stderr.
pub fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let out = Output { json: cli.json };
    match &cli.command {
        Command::Decode(args) => decode::run(args, &out),
        Command::Record(args) => {
            let data = open_data_dir(&cli)?;
            record::run(args, &cli, &data, &out)
        }
        Command::Sessions(cmd) => {
            let (data, recovered) = open_data_dir_recovering(&cli)?;
            sessions::run(cmd, &data, cli.config.as_deref(), recovered, &out)
        }
        Command::Calibrate(cmd) => {
            let data = open_data_dir(&cli)?;
            calibrate::run(cmd, &data, cli.config.as_deref(), &out)
        }
        Command::Sync(cmd) => sync::run(cmd, &open_data_dir(&cli)?, &out),
        Command::Calibrations(cmd) => {
            let data = open_data_dir(&cli)?;
            calibrate::run_calibrations(cmd, &data, &out)
        }
        Command::Train(cmd) => recognition::train(cmd, &open_data_dir(&cli)?, &out),
        Command::Eval(cmd) => recognition::eval(cmd, &open_data_dir(&cli)?, &out),
        Command::Recognize(cmd) => recognition::recognize(cmd, &open_data_dir(&cli)?, &out),
        Command::Import(cmd) => recognition::import(cmd, &open_data_dir(&cli)?, &out),
        Command::Devices(cmd) => devices::run(cmd, cli.config.as_deref(), &out),
        Command::Models(cmd) => recognition::models(cmd, &open_data_dir(&cli)?, &out),
        Command::Serve(args) => {
            let data = open_data_dir(&cli)?;
            serve::run(args, &cli, &data, &out)
        }
        Command::Openapi => write_stdout(&crate::api::openapi::to_json()),
    }
}

/// Opens the data directory and recovers sessions a killed recorder left behind.
fn open_data_dir(cli: &Cli) -> anyhow::Result<DataDir> {
    Ok(open_data_dir_recovering(cli)?.0)
}

/// [`open_data_dir`], also returning what its recovery did. Every start also removes the
/// export spools a killed export left (those no live export holds).
fn open_data_dir_recovering(cli: &Cli) -> anyhow::Result<(DataDir, Vec<archive::RecoveryReport>)> {
    let data = DataDir::create(&cli.data_dir).context("data directory")?;
    let mut catalog = Catalog::open(&data.catalog())?;
    let mut recovered = archive::recover_all(&data, &mut catalog)?;
    recovered.extend(crate::archive::recover::index_kept_files(&data, &mut catalog));
    for r in &recovered {
        match &r.skipped {
            None => eprintln!(
                "recovered unfinished session {} ({} messages) -> interrupted",
                r.session, r.messages
            ),
            Some(why) => eprintln!("session {}: {why}", r.session),
        }
    }
    match crate::api::clean_stale_spools(&data.root().join("exports")) {
        Ok(removed) => {
            for dir in removed {
                eprintln!("removed the spool of an export that did not finish: {}", dir.display());
            }
        }
        Err(e) => eprintln!("cannot clean the export spools: {e}"),
    }
    Ok((data, recovered))
}

/// How results are printed.
pub struct Output {
    pub json: bool,
}

impl Output {
    /// Prints `value` as JSON, or the text made by `text` otherwise.
    pub fn emit<T: serde::Serialize>(&self, value: &T, text: impl FnOnce() -> String) -> anyhow::Result<()> {
        if self.json {
            write_stdout(&format!("{}\n", serde_json::to_string_pretty(value)?))
        } else {
            write_stdout(&text())
        }
    }

    /// Progress bars only on a terminal and never with `--json`.
    pub fn interactive(&self) -> bool {
        !self.json && std::io::stderr().is_terminal()
    }
}

/// Writes a command's output. A reader that went away (`graspdb sessions list | head`) ends the
/// output quietly: what it read is what it wanted, so that is no error.
pub(crate) fn write_stdout(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// Exit codes: 1 any error, 3 not found, 4 conflict (2 is clap's usage error).
pub fn exit_code(err: &anyhow::Error) -> u8 {
    match err.downcast_ref::<CatalogError>() {
        Some(CatalogError::NotFound { .. }) => 3,
        Some(CatalogError::Conflict { .. }) => 4,
        _ => 1,
    }
}

/// Human size.
pub(crate) fn format_bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit < UNITS.len() - 1 {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

/// A per-stream table for people.
/// The timing report: per device clock, its latency model, the fit's drift, spread and
/// uncertainty, and the share of stamps that had to be bounded by their receipt.
pub(crate) fn timing_table(streams: &[crate::catalog::StreamStats]) -> String {
    let clocks: Vec<(&str, &serde_json::Value)> =
        streams.iter().filter_map(|st| Some((st.topic.as_str(), st.clock.as_ref()?))).collect();
    if clocks.is_empty() {
        return String::new();
    }
    let num =
        |c: &serde_json::Value, k: &str| c.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN);
    let mut s = format!(
        "timing\n  {:<22} {:<14} {:>9} {:>9} {:>10} {:>8}  {}\n",
        "clock", "counter", "drift ppm", "rms µs", "± stamp µs", "bounded", "latency model"
    );
    for (topic, c) in clocks {
        s.push_str(&format!(
            "  {:<22} {:<14} {:>9.1} {:>9.1} {:>10.1} {:>7.2}%  {}\n",
            topic,
            c.get("source").and_then(serde_json::Value::as_str).unwrap_or("-"),
            num(c, "drift_ppm"),
            num(c, "residual_rms_ns") / 1e3,
            num(c, "uncertainty_ns") / 1e3,
            100.0 * num(c, "bounded_share"),
            c.get("latency_model").and_then(serde_json::Value::as_str).unwrap_or("not recorded"),
        ));
    }
    s
}

pub(crate) fn streams_table(streams: &[crate::catalog::StreamStats]) -> String {
    let mut s = format!(
        "  {:<26} {:<32} {:>9} {:>9} {:>7} {:>8} {:>6} {:>10}\n",
        "topic", "type", "messages", "rate Hz", "drops", "dec.err", "gaps", "bytes"
    );
    for st in streams {
        s.push_str(&format!(
            "  {:<26} {:<32} {:>9} {:>9.1} {:>7} {:>8} {:>6} {:>10}\n",
            st.topic,
            st.message_type,
            st.messages,
            st.rate_hz(),
            st.drops,
            st.decode_errors,
            st.gaps,
            format_bytes(st.bytes)
        ));
    }
    s
}
