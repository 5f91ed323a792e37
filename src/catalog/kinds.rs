//! The kinds of calibrations and models the catalog stores (`calibrations.kind`,
//! `models.kind`, `scenario_models.kind`), named once for every layer that reads or writes them.

/// A tracker -> stereo camera extrinsic calibration (`calibrate tracker-camera`).
pub const TRACKER_CAMERA: &str = "tracker_camera";
/// A data glove's per-sensor range calibration (`calibrate glove`).
pub const GLOVE_RANGE: &str = "glove_range";
/// A reach-to-grasp recognition model (`train trajectory`).
pub const TRAJECTORY_MODEL: &str = "trajectory";
/// A hand-posture recognition model (`train posture`, `train hand-state`).
pub const POSTURE_MODEL: &str = "posture";
/// A skin-colour model (`train skin`).
pub const SKIN_MODEL: &str = "skin";
