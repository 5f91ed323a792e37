//! Reach-to-grasp recognition over archived sessions: a session's `/tf` as a trajectory
//! (`archive::trajectory`), cut into reaches and classified part by part with a stored model.
//! Used by `graspdb recognize|train trajectory` and the `trajectory` job kind; training and
//! leave-one-subject-out evaluation are in `training`, the synthetic cohort from the
//! emulator's motion model in `cohort`.

pub mod cohort;
pub mod training;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::archive::trajectory::{read_trajectory, TrajectoryReadError};
use crate::catalog::{Catalog, CatalogError, Session};
use crate::paths::DataDir;
use crate::recognition::trajectory::{
    classify, extract_features, ClassifyParams, Model, SegmentParams, Trajectory, TrajectoryError,
};

/// The catalog kind of trajectory models.
pub const MODEL_KIND: &str = crate::catalog::kinds::TRAJECTORY_MODEL;

/// Errors of trajectory recognition, training and evaluation over sessions and cohorts. A
/// catalog error stays itself ([`TrajectoryWorkflowError::Catalog`]: `NotFound` is a 404 or
/// exit code 3).
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryWorkflowError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    /// The session's `/tf` does not read.
    #[error("session {session}")]
    Read {
        session: String,
        #[source]
        source: TrajectoryReadError,
    },
    #[error("session {session}: segmenting reaches")]
    Segment {
        session: String,
        #[source]
        source: TrajectoryError,
    },
    #[error("session {session} reach {trial}: features")]
    Features {
        session: String,
        trial: usize,
        #[source]
        source: TrajectoryError,
    },
    #[error("session {session} reach {trial}")]
    Classify {
        session: String,
        trial: usize,
        #[source]
        source: TrajectoryError,
    },
    #[error("model {id}: stored data is not a trajectory model")]
    Model {
        id: i64,
        #[source]
        source: serde_json::Error,
    },
    #[error("session {session} has no label {label_key}")]
    Unlabelled { session: String, label_key: String },
    #[error("training")]
    Train(#[source] TrajectoryError),
    #[error(
        "only one class ({classes:?}) in the training reaches: label the sessions with at least two values"
    )]
    OneClass { classes: Vec<String> },
    #[error("leave-one-subject-out needs --subjects >= 2 and --trials >= 1")]
    CohortTooSmall,
    #[error("cutting the cohort's reaches")]
    Cohort(#[source] TrajectoryError),
    #[error("leave-one-subject-out needs reaches of at least two subjects (found {0})")]
    TooFewSubjects(usize),
    #[error("LOSO")]
    Loso(#[source] TrajectoryError),
    #[error("DTW LOSO")]
    DtwLoso(#[source] TrajectoryError),
    #[error(transparent)]
    Recognition(#[from] TrajectoryError),
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

type Result<T, E = TrajectoryWorkflowError> = std::result::Result<T, E>;

/// The segmentation used with a model: default parameters, the model's hand point.
pub fn segment_params(model: &Model) -> SegmentParams {
    SegmentParams { hand: model.features.hand.clone(), ..SegmentParams::default() }
}

/// One reach of a session: its trajectory slice and times.
pub struct Reach {
    pub trial: usize,
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub trajectory: Trajectory,
}

/// The reaches of an archived session (its `/tf` trajectory cut by `segment`).
pub fn session_reaches(data: &DataDir, s: &Session, segment: &SegmentParams) -> Result<Vec<Reach>> {
    Ok(read_reaches(data, s, segment)?.0)
}

/// [`session_reaches`] and the file's damage (set when it ended early or was damaged: the
/// reaches before it are kept).
pub fn read_reaches(
    data: &DataDir,
    s: &Session,
    segment: &SegmentParams,
) -> Result<(Vec<Reach>, Option<String>)> {
    let path = data.resolve(&s.mcap_path);
    let st = read_trajectory(&path, None)
        .map_err(|source| TrajectoryWorkflowError::Read { session: s.id.clone(), source })?;
    let moves = crate::recognition::trajectory::segment_reaches(&st.trajectory, segment)
        .map_err(|source| TrajectoryWorkflowError::Segment { session: s.id.clone(), source })?;
    let reaches = moves
        .iter()
        .filter(|m| m.is_reach)
        .enumerate()
        .map(|(trial, m)| Reach {
            trial,
            t_start_s: m.t_start_s,
            t_end_s: m.t_end_s,
            trajectory: st.trajectory.slice(m.start, m.end),
        })
        .collect();
    Ok((reaches, st.damage))
}

/// The recognition of one reach, as `recognize trajectory --json` prints it.
#[derive(Debug, Clone, Serialize)]
pub struct ReachRecognition {
    pub session: String,
    pub trial: usize,
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub parts: Vec<PartPosterior>,
    pub decision: Option<String>,
    pub decision_part: Option<usize>,
    pub final_posterior: BTreeMap<String, f64>,
    pub final_class: String,
    pub orientation_used: bool,
}

/// The posterior after one part.
#[derive(Debug, Clone, Serialize)]
pub struct PartPosterior {
    pub part: usize,
    pub posterior: BTreeMap<String, f64>,
}

fn named(classes: &[String], p: &[f64]) -> BTreeMap<String, f64> {
    classes.iter().cloned().zip(p.iter().copied()).collect()
}

/// Recognises every reach of an archived session with `model`.
pub fn recognize_session(
    data: &DataDir,
    catalog: &Catalog,
    session_id: &str,
    model: &Model,
    params: &ClassifyParams,
) -> Result<Vec<ReachRecognition>> {
    let s = catalog.session(session_id)?;
    classify_reaches(&s.id, &session_reaches(data, &s, &segment_params(model))?, model, params)
}

/// Classifies reaches of session `session_id` with `model`.
pub fn classify_reaches(
    session_id: &str,
    reaches: &[Reach],
    model: &Model,
    params: &ClassifyParams,
) -> Result<Vec<ReachRecognition>> {
    let mut out = Vec::new();
    for r in reaches {
        let session = || session_id.to_string();
        let f = extract_features(&r.trajectory, &model.features).map_err(|source| {
            TrajectoryWorkflowError::Features { session: session(), trial: r.trial, source }
        })?;
        let c = classify(model, &f, params).map_err(|source| TrajectoryWorkflowError::Classify {
            session: session(),
            trial: r.trial,
            source,
        })?;
        out.push(ReachRecognition {
            session: session_id.to_string(),
            trial: r.trial,
            t_start_s: r.t_start_s,
            t_end_s: r.t_end_s,
            parts: c
                .posteriors
                .iter()
                .enumerate()
                .map(|(k, p)| PartPosterior { part: k + 1, posterior: named(&c.classes, p) })
                .collect(),
            decision: c.decision.as_ref().map(|d| d.label.clone()),
            decision_part: c.decision.as_ref().map(|d| d.part),
            final_posterior: named(&c.classes, c.final_posterior()),
            final_class: c.final_label.clone(),
            orientation_used: c.orientation_used,
        });
    }
    Ok(out)
}

/// Loads a stored trajectory model.
pub fn load_model(catalog: &Catalog, id: i64) -> Result<Model> {
    let row = catalog.model_of_kind(id, MODEL_KIND)?;
    serde_json::from_value(row.data).map_err(|source| TrajectoryWorkflowError::Model { id, source })
}
