//! Workflows: what a user runs end to end, shared by the CLI, the HTTP API and the job runner.
//! Each one takes inputs (files, recorded sessions, devices), runs the pure math of
//! `calibration` / `recognition`, and stores or returns the result. The CLI keeps only
//! argument parsing and output.
//!
//! - `error`: [`CatalogCause`], the one way a workflow error hands back the catalog's own
//! - `glove`: a subject's glove range calibration on a configured glove
//! - `model_file`: large models as compact binary files under `models/`, checked against their row
//! - `projection`: a session's tracker stations drawn into a camera frame through a calibration
//! - `sync`: the sync check, each camera's and glove's lag against the tracker, measured on a
//!   session and stored with it
//! - `tracker_camera`: tracker-to-camera calibration from a CSV or a recorded session
//! - `posture`: hand postures over the camera frames of an archived session; the stored model
//!   format (`posture::model`), training and evaluation on labelled images (`posture::training`),
//!   the skin model (`posture::skin`), the IDSC shape benchmarks (`posture::shapes`) and open/closed
//!   hands against the emulated cameras' truth (`posture::hand_state`)
//! - `trajectory`: reaches of an archived session through a stored trajectory model

mod error;
pub mod glove;
pub mod model_file;
pub mod posture;
pub mod projection;
pub mod sync;
pub mod tracker_camera;
pub mod trajectory;

pub use error::CatalogCause;

error::catalog_cause!(
    glove::GloveError,
    posture::PostureWorkflowError,
    posture::hand_state::HandStateError,
    posture::skin::SkinTrainError,
    projection::ProjectionError,
    sync::SyncError,
    tracker_camera::CalibrateError,
    trajectory::TrajectoryWorkflowError,
);
