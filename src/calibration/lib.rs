//! Stereo-camera ↔ tracker extrinsic calibration: the pure math.
//!
//! The stereo camera frame {C} (the left camera) and the tracker frame {P} are rigid to each other:
//! `p_camera = R · p_tracker + t`. A taped tracker sensor is moved to N positions; the tracker reports
//! its point in {P}, the stereo pair sees the marker, and triangulation gives its point in {C}.
//! `R`, `t` are the least-squares fit (Arun's SVD method); the quality figure is the reprojection
//! error in pixels of the tracker points mapped into the image.
//!
//! Everything here is pure and deterministic: no files, no printing, no threads. Parsers take
//! `&str`; randomness is always driven by an explicit seed.
//!
//! * [`camera`] — pinhole + plumb-bob cameras, stereo rigs, projection, undistortion,
//!   triangulation (DLT + Levenberg–Marquardt), CameraInfo export, simple rectification.
//! * [`pinhole`] — the same camera as plain arrays, as the emulated cameras render through it
//!   (the device crate re-exports it), and the ROS `CameraInfo` fields.
//! * [`import`] — OpenCV `FileStorage` YAML and ROS `camera_info` YAML readers.
//! * [`marker`] — bright round blob detection with sub-pixel centroid.
//! * [`arun`] — rigid fit (Arun / SVD) and a seeded RANSAC wrapper.
//! * [`procedure`] — correspondence CSV parsing, the whole calibration, AE-vs-N table.
//! * [`lag`] — time lag of a camera or a scalar stream against the tracker (the sync check).
//! * [`session`] — still positions, frame pairing and averaging for a recorded calibration
//!   session (the file reading is `archive::calibration`).
//! * [`synthetic`] — seeded ground-truth scenarios and the evaluation report.
//! * [`text`] — excerpts of outside text for error messages, the byte-order mark.
//! * [`vec3`] — small helpers on `[f64; 3]` vectors and `[[f64; 3]; 3]` matrices.

pub mod arun;
pub mod camera;
pub mod import;
pub mod lag;
mod lm;
pub mod marker;
pub mod pinhole;
pub mod procedure;
pub mod rigid;
pub mod serde_mat;
pub mod session;
pub mod synthetic;
pub mod text;
pub mod vec3;

pub use arun::{solve_arun, solve_ransac, ArunError, ArunSolution, RansacParams, RansacSolution};
pub use camera::{
    CameraError, CameraInfo, Distortion, PinholeCamera, Rectification, StereoRig, Triangulation,
    TriangulationMethod,
};
pub use import::{
    parse_opencv_camera, parse_opencv_stereo, parse_ros_camera_info, parse_ros_stereo, stereo_from_rectified,
    CameraFileError,
};
pub use marker::{
    detect_marker, detect_stereo_marker, GrayImage, MarkerDetection, MarkerError, MarkerParams, NotFound,
};
pub use procedure::{
    calibrate, parse_correspondences_csv, CalibrationError, CalibrationOptions, CalibrationResult,
    CameraCorrespondence, Correspondences, CsvError, ErrorVsN, ErrorVsNParams, PointReport,
    StereoCorrespondence,
};
pub use rigid::RigidTransform;
pub use synthetic::{evaluate_synthetic, generate_scenario, MethodStats, Report, Scenario, ScenarioParams};
