//! Open or closed hand on the box's own sessions, learnt and scored against the emulated
//! cameras' truth (`/<camera>/hand_truth`, `graspdb_msgs/msg/HandTruth`): `graspdb train
//! hand-state` and `graspdb eval hand-state`.
//!
//! Each session is read in three streaming passes: (1) the hand truth, the cameras'
//! `camera_info` (which view is the right one) and the glove; (2) up to
//! [`BackgroundParams::max_frames`] frames per camera spread over the session, for its
//! background ([`BackgroundBuilder`]), each with the box its hand may cover left out; (3) every
//! N-th frame: the hand mask (differs from the background and skin-like), the region where the
//! hand is ([`guided_region`]), and its shape through a posture model with the
//! classes `open` / `closed` (IDSC features, one SVM, the existing posture model and store).
//!
//! Where the hand is comes from the tracker when the session had a tracker_camera calibration
//! in force (its fingertip stations projected into the camera, the box grown by 10 cm at the
//! hand's depth), otherwise from the truth's bounding box; the evaluation says which. The
//! baseline in the same run is the skin-only pipeline (skin rule, largest region of the whole
//! frame) with the same model. The glove's flexures give a second reference: closed when their
//! mean is above a threshold.
//!
//! The rooms: `guide` (where the hand is: the tracker's fingertips through a calibration, or
//! the truth's box), `session` (the three passes over a session file and [`SessionScene`] for
//! recognition), `training`, `evaluation` (with the overlays), `scoring` (scores, the glove's
//! agreement, a recognition against the truth) and `timeline` (the SVG plot).
//!
//! [`BackgroundBuilder`]: crate::recognition::posture::scene::BackgroundBuilder
//! [`guided_region`]: crate::recognition::posture::scene::guided_region

mod evaluation;
mod guide;
mod scoring;
mod session;
mod timeline;
mod training;

use std::path::PathBuf;

use serde::Serialize;

use super::PostureWorkflowError;
use crate::archive::read::ReadError;
use crate::catalog::CatalogError;
use crate::recognition::posture::scene::{BackgroundParams, HandSegmentParams};
use crate::recognition::posture::{PostureError, PostureParams};

pub use evaluation::{evaluate, EvalOptions, HandStateEval};
pub use scoring::{score_recognition, FramePoint, GloveAgreement, RecognitionTruth, Score, Scores};
pub use session::{SceneSummary, SessionScene};
pub use timeline::write_timeline;
pub use training::{train, HandStateTraining, TrainingSession};

/// ROS type of the emulated cameras' hand truth.
pub const HAND_TRUTH_TYPE: &str = "graspdb_msgs/msg/HandTruth";
const CAMERA_INFO_TYPE: &str = "sensor_msgs/msg/CameraInfo";
const GLOVE_TYPE: &str = "graspdb_msgs/msg/GloveSample";
/// The two classes, in model order.
pub const CLASSES: [&str; 2] = ["open", "closed"];
/// Default glove threshold: closed when the mean flexure is above it (the emulator's
/// flexion threshold; an uncalibrated glove reads about 0.2 open and 0.8 closed).
pub const GLOVE_THRESHOLD: f64 = 0.5;
/// Errors of hand-state training and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum HandStateError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Posture(PostureWorkflowError),
    #[error("session {session}: no hand truth ({HAND_TRUTH_TYPE}); only emulated cameras record it")]
    NoTruth { session: String },
    #[error("session {session}: no frame of {topics} has a hand truth")]
    NoFrames { session: String, topics: String },
    #[error("no usable training frame in {sessions} session(s)")]
    NoSamples { sessions: usize },
    #[error("training failed")]
    Training(#[source] PostureError),
    #[error("session images")]
    Images(#[source] PostureError),
    #[error("model {id} has classes {classes:?}, not open/closed")]
    NotHandState { id: i64, classes: Vec<String> },
    #[error("cannot read {}", path.display())]
    Read {
        #[source]
        source: ReadError,
        path: PathBuf,
    },
    #[error("cannot read the tracker of {}: {message}", path.display())]
    Tracker { message: String, path: PathBuf },
    #[error("calibration {id}: {message}")]
    Calibration { id: i64, message: String },
    #[error("cannot write {}", path.display())]
    Write {
        #[source]
        source: std::io::Error,
        path: PathBuf,
    },
    #[error(transparent)]
    Overlay(#[from] crate::public_data::DatasetError),
}

impl From<PostureWorkflowError> for HandStateError {
    /// The posture workflow's catalog error becomes this one's, so that
    /// [`CatalogCause`](crate::workflows::CatalogCause) finds it.
    fn from(e: PostureWorkflowError) -> Self {
        match e {
            PostureWorkflowError::Catalog(c) => Self::Catalog(c),
            e => Self::Posture(e),
        }
    }
}

type Result<T, E = HandStateError> = std::result::Result<T, E>;

/// Settings shared by training and evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct HandStateOptions {
    /// Every N-th frame of each camera (≥ 1).
    pub every: usize,
    /// Camera devices (`/camera_left`) or image topics to use; empty: every camera with truth.
    pub cameras: Vec<String>,
    pub segment: HandSegmentParams,
    pub background: BackgroundParams,
    /// Overrides the guide's own keep-out margin (`Guide::keep_out_margin`) when given.
    pub keep_out_margin: Option<f64>,
}

/// The settings a `scene` model was trained with (stored in its [`InputMode`]).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSettings {
    pub segment: HandSegmentParams,
    pub background: BackgroundParams,
    /// `None`: the guide's own (`Guide::keep_out_margin`).
    pub keep_out_margin: Option<f64>,
}

impl SceneSettings {
    pub fn of(opts: &HandStateOptions) -> Self {
        SceneSettings {
            segment: opts.segment.clone(),
            background: opts.background.clone(),
            keep_out_margin: opts.keep_out_margin,
        }
    }

    /// `opts` with these settings (frame selection and cameras kept).
    pub fn apply(&self, opts: &HandStateOptions) -> HandStateOptions {
        HandStateOptions {
            segment: self.segment.clone(),
            background: self.background.clone(),
            keep_out_margin: self.keep_out_margin,
            ..opts.clone()
        }
    }
}

impl Default for HandStateOptions {
    fn default() -> Self {
        HandStateOptions {
            every: 3,
            cameras: Vec::new(),
            segment: HandSegmentParams::default(),
            background: BackgroundParams::default(),
            keep_out_margin: None,
        }
    }
}

/// Posture parameters of a hand-state model: one orientation bin (IDSC is rotation-invariant;
/// the posture defaults' measurement found one bin best as well), the rest the defaults.
pub fn default_params() -> PostureParams {
    PostureParams { n_orientation_bins: 1, ..PostureParams::default() }
}
