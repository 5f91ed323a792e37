//! The session recorder: device threads -> bounded channel -> one writer thread. It opens
//! devices, stamps and writes; what watches a session while it records (live views, LSL
//! outlets, recognition stages) is handed in as taps (`tap`, implemented in `live/`).
//!
//! [`start`] opens every configured device (starting emulators where configured), creates
//! the catalog rows and the MCAP file, then runs one named thread per device and one
//! writer thread. [`ActiveSession::stop`] stops the devices, lets the writer drain and
//! finish the file, and closes the catalog row with counts, size and SHA-256.
//!
//! - `start.rs`: [`start`] and its steps; `session.rs`: [`ActiveSession`] and its stop;
//! - `device.rs`: the [`device::Device`] trait; one module per device kind (`liberty`,
//!   `glove`, `force`, `tobii`, `camera`, `lsl_inlet`), the serial ones on `serial.rs`'s loop;
//! - `streams.rs` (what flows to the writer), `writer.rs` (the writer and checkpointer),
//!   `tap.rs` (the opening for live readers), `gaps.rs`, `limits.rs`, `cpu.rs`;
//! - `scene.rs` (the emulated scene from the labels), `static_tf.rs` (`/tf_static` and the
//!   calibration records), `probe.rs` (`devices probe`), `supervisor.rs` (the API's recorder).

pub mod camera;
pub mod cpu;
pub mod device;
pub mod force;
pub mod gaps;
pub mod glove;
pub mod liberty;
pub mod limits;
pub mod lsl_inlet;
mod probe;
pub mod scene;
pub mod serial;
mod session;
mod start;
pub mod static_tf;
pub mod streams;
pub mod supervisor;
pub mod tap;
pub mod tobii;
pub mod writer;

use std::collections::BTreeMap;
use std::path::PathBuf;

use firmware_host::motion::MotionConfig;

use crate::catalog::{Calibration, CatalogError};

pub use probe::{probe, ProbeResult};
pub use scene::{SCENE_LABEL, WAND_POSITIONS_LABEL, WAND_SCENE};
pub use session::{ActiveSession, Annotation, SessionReport};
pub use start::start;

/// The session-wide event channel (gaps, annotations, faults).
pub const EVENTS_TOPIC: &str = "/events";

/// Every `/events` event again as an `rcl_interfaces/msg/Log` line, for log viewers
/// (Foxglove's Log panel, `ros2 topic echo /rosout`); the writer derives them.
pub const ROSOUT_TOPIC: &str = "/rosout";

/// Errors of the capture boundary.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("device {device}: {message}")]
    Device { device: String, message: String },
    #[error("no devices configured")]
    NoDevices,
    #[error(transparent)]
    Labels(#[from] crate::labels::LabelError),
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Writer(#[from] writer::WriterError),
    #[error("cannot create {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot start thread {name}: {source}")]
    Thread { name: String, source: std::io::Error },
    #[error("the {0} thread panicked")]
    Panicked(String),
}

/// What a user asks to record.
#[derive(Clone, Default)]
pub struct SessionRequest {
    pub scenario: String,
    pub subject: String,
    pub labels: BTreeMap<String, String>,
    /// What watches this session while it records, besides what the recorder was set up
    /// with: the live stages of the scenario's attached models (`live::scenario_stages`),
    /// the live view and LSL outlets of `serve` or `record`.
    pub taps: tap::TapSources,
}

impl std::fmt::Debug for SessionRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionRequest")
            .field("scenario", &self.scenario)
            .field("subject", &self.subject)
            .field("labels", &self.labels)
            .field("taps", &self.taps.len())
            .finish()
    }
}

/// What every device of a session may need when it is opened.
pub struct SessionSetup {
    /// The motion every emulated device observes.
    pub motion: MotionConfig,
    /// When the emulated scene's motion starts (emulators sample it from here).
    pub scene_start: std::time::Instant,
    /// Calibrations in force for this session (rig-wide and the subject's own).
    pub calibrations: Vec<Calibration>,
    /// The two cameras of a synchronised rig meet here when they are opened.
    pub rigs: camera::RigLinks,
    /// The session's Liberty devices in config order: they name their tf2 frames apart
    /// when there are several (see [`liberty::TrackerFrames`]).
    pub trackers: Vec<String>,
}

impl SessionSetup {
    /// No calibrations, the default scene, now.
    pub fn empty() -> Self {
        Self {
            motion: MotionConfig::default(),
            scene_start: std::time::Instant::now(),
            calibrations: Vec::new(),
            rigs: camera::RigLinks::default(),
            trackers: Vec::new(),
        }
    }

    /// The tf2 frame the tracker->camera calibrations are in: the first tracker's.
    pub fn tracker_frame(&self) -> String {
        let first = self.trackers.first().map_or(liberty::TRACKER_FRAME, String::as_str);
        liberty::TrackerFrames::of(first, &self.trackers).parent
    }

    /// The calibration in force of a kind for a device, if any.
    pub fn calibration(&self, kind: &str, device: &str) -> Option<&Calibration> {
        self.calibrations.iter().find(|c| c.kind == kind && c.device == device)
    }
}
