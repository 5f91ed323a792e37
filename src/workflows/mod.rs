//! Workflows: what a user runs end to end, shared by the CLI, the HTTP API and the job runner.
//! Each one takes inputs (files, recorded sessions, devices), runs the pure math of
//! `calibration` / `recognition`, and stores or returns the result. The CLI keeps only
//! argument parsing and output.
//!
//! - `tracker_camera`: tracker-to-camera calibration from a CSV or a recorded session
//! - `posture`: hand postures over the camera frames of an archived session
//! - `trajectory`: reaches of an archived session through a stored trajectory model

pub mod posture;
pub mod tracker_camera;
pub mod trajectory;
