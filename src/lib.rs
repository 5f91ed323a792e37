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
pub mod calibration;
pub mod capture;
pub mod catalog;
pub mod cli;
pub mod clock;
pub mod config;
pub mod encoding;
pub mod input;
pub mod jobs;
pub mod labels;
pub mod paths;
pub mod public_data;
pub mod recognition;
pub mod workflows;
