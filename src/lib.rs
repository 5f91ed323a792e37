//! graspdb: a recording appliance for grasping research.
//!
//! Sensors (a Polhemus Liberty tracker first) are recorded into one MCAP file per session
//! with ROS 2 message types, plus rows in a SQLite catalog. See `ARCHITECTURE.md` for the
//! layer map.
//!
//! ```no_run
//! use graspdb::{capture, config::Config, paths::DataDir};
//! # fn main() -> anyhow::Result<()> {
//! let data = DataDir::create("./graspdb-data")?;
//! let config = Config::embedded()?; // emulated devices, no hardware needed
//! let request = capture::SessionRequest {
//!     scenario: "demo".into(),
//!     subject: "s01".into(),
//!     ..Default::default()
//! };
//! let session = capture::start(&data, &config, &request)?;
//! std::thread::sleep(std::time::Duration::from_secs(2));
//! let report = session.stop()?;
//! println!("{} -> {}", report.session, report.file.display());
//! # Ok(()) }
//! ```

pub mod api;
pub mod archive;
pub mod capture;
pub mod catalog;
pub mod cli;
pub mod clock;
pub mod config;
pub mod encoding;
pub mod input;
pub mod jobs;
pub mod labels;
pub mod live;
pub mod lsl;
pub mod paths;
pub mod public_data;
pub mod workflows;

/// The pure crates, under the paths the rest of the tree uses.
pub use calibration;
pub use recognition;

/// An error and the errors under it, joined by ": " as the CLI prints them ("I/O error from
/// writing: No space left on device"): what a job, a session note or a log line stores, since
/// what the operator needs is usually the innermost one.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}
