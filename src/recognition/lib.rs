//! Recognition algorithms: pure, deterministic functions over plain data (no I/O).
//!
//! - [`trajectory`]: reach-to-grasp recognition from tracker trajectories (curvature and
//!   hand-orientation tables, recursive Bayes), with a DTW baseline.
//! - [`posture`]: hand postures from camera frames (skin model, PCA orientation, IDSC, SVMs).
//! - [`keypoints`]: IDSC keypoint detection on body silhouettes.
pub mod keypoints;
pub mod posture;
pub mod trajectory;
