//! Reach-to-grasp recognition from hand trajectories: pure, deterministic algorithms (no I/O).
//!
//! The method follows a Bayesian recognition of the grasp class (e.g. *top* / *side*) from the
//! reaching movement alone, so that a decision can be made before the hand touches the object:
//!
//! 1. [`normalize`] — each reach is expressed in a frame with the start of the reach at the
//!    origin, the start→object direction as the first axis, the (orthogonalised) world vertical as
//!    the third axis, and lengths divided by the initial hand–object distance `d0`;
//! 2. [`features`] — the normalised path is resampled by distance (equal chords of
//!    [`FeatureParams::step`]), split into [`FeatureParams::parts`] parts by the progress
//!    `1 − d(t)/d0`, and every step yields a *curvature* feature (one of nine directions in
//!    cylindrical coordinates about the start→object axis) and a *hand orientation* feature (top /
//!    side, from the plane of the index, middle and ring fingertips);
//! 3. [`model`] — per class and part, the learned probability tables `P(C | G, D)` and
//!    `P(O | G, D)` (mean of the training trials' tables, additively smoothed), and the recursive
//!    classifier in which each part's posterior becomes the next part's prior;
//! 4. [`segment`] — onset / end detection of movements (hand speed with hysteresis) to cut
//!    continuous recordings into reaches;
//! 5. [`online`] — a recogniser fed one sample at a time that reports the posterior after each
//!    completed part (for live use during recording);
//! 6. [`dtw`] — a dynamic-time-warping 1-nearest-neighbour baseline on the same normalised paths;
//! 7. [`eval`] — leave-one-subject-out evaluation returning serialisable reports;
//! 8. [`svg`] — drawings (learned tables as heatmaps, paths, posteriors) as SVG text;
//!
//! Input is plain data ([`Trajectory`]); models and reports are serde-serialisable. Units: seconds
//! and metres, world z up.

pub mod dtw;
pub mod eval;
pub mod features;
pub mod model;
pub mod normalize;
pub mod online;
pub mod segment;
pub mod svg;

pub use dtw::{DtwModel, DtwParams};
pub use eval::{evaluate_dtw_loso, evaluate_loso, EvalTrial, LosoReport};
pub use features::{
    extract_features, CurvatureFeature, FeatureParams, HandOrientation, PartCounts, TrajectoryFeatures,
};
pub use model::{
    classify, train, train_trajectories, Classification, ClassifyParams, Decision, Model, PartLikelihood,
    TrainParams,
};
pub use normalize::{Frame, HandPoint};
pub use online::{OnlineEvent, OnlineRecogniser};
pub use segment::{segment_reaches, Movement, SegmentParams};

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Role names of the fingertip stations.
pub const FINGERTIP_ROLES: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
/// The three fingertips whose plane gives the hand orientation.
pub const PLANE_ROLES: [&str; 3] = ["index", "middle", "ring"];
/// Role of the object station.
pub const OBJECT_ROLE: &str = "object";
/// Role of an optional wrist station.
pub const WRIST_ROLE: &str = "wrist";

/// A recorded movement: sample times and per-role positions (metres, world frame, z up).
///
/// Every role's vector has the same length as `t_s`. The object position is taken from the
/// `"object"` role when it is present, otherwise from `object` (a fixed position).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Sample times, seconds, strictly increasing.
    pub t_s: Vec<f64>,
    /// Positions per role (`thumb`, `index`, `middle`, `ring`, `little`, `wrist`, `object`).
    pub roles: BTreeMap<String, Vec<[f64; 3]>>,
    /// Fixed object position, used when there is no `"object"` role.
    pub object: Option<[f64; 3]>,
}

impl Trajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Checks lengths, time order and finiteness of every value.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        if self.t_s.is_empty() {
            return Err(TrajectoryError::Empty);
        }
        for (i, t) in self.t_s.iter().enumerate() {
            if !t.is_finite() {
                return Err(TrajectoryError::NonFinite { role: "t_s".into(), index: i });
            }
            if i > 0 && *t <= self.t_s[i - 1] {
                return Err(TrajectoryError::TimeNotIncreasing { index: i });
            }
        }
        for (role, v) in &self.roles {
            if v.len() != self.t_s.len() {
                return Err(TrajectoryError::LengthMismatch {
                    role: role.clone(),
                    len: v.len(),
                    expected: self.t_s.len(),
                });
            }
            if let Some(i) = v.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
                return Err(TrajectoryError::NonFinite { role: role.clone(), index: i });
            }
        }
        if let Some(o) = self.object {
            if !o.iter().all(|c| c.is_finite()) {
                return Err(TrajectoryError::NonFinite { role: "object (fixed)".into(), index: 0 });
            }
        }
        Ok(())
    }

    /// Samples `start..=end` (clamped to the trajectory) as a new trajectory.
    pub fn slice(&self, start: usize, end: usize) -> Trajectory {
        let n = self.t_s.len();
        if n == 0 || start >= n || end < start {
            return Trajectory { t_s: Vec::new(), roles: BTreeMap::new(), object: self.object };
        }
        let end = end.min(n - 1);
        Trajectory {
            t_s: self.t_s[start..=end].to_vec(),
            roles: self
                .roles
                .iter()
                .map(|(k, v)| (k.clone(), v.get(start..=end).map(<[_]>::to_vec).unwrap_or_default()))
                .collect(),
            object: self.object,
        }
    }

    /// Positions of all roles at sample `i`.
    pub fn sample(&self, i: usize) -> BTreeMap<String, [f64; 3]> {
        self.roles.iter().filter_map(|(k, v)| v.get(i).map(|p| (k.clone(), *p))).collect()
    }
}

/// Errors of the trajectory algorithms (never a panic on bad input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("the trajectory has no sample")]
    Empty,
    #[error("role {role:?} has {len} samples, expected {expected}")]
    LengthMismatch { role: String, len: usize, expected: usize },
    #[error("non-finite value in {role:?} at sample {index}")]
    NonFinite { role: String, index: usize },
    #[error("sample times must increase strictly (sample {index})")]
    TimeNotIncreasing { index: usize },
    #[error("no hand position: none of the roles {wanted:?} is present")]
    MissingHand { wanted: Vec<String> },
    #[error("no object position: neither an \"object\" role nor a fixed object is given")]
    MissingObject,
    #[error("initial hand-object distance {d0_m} m is below the minimum {min_m} m")]
    DegenerateStart { d0_m: f64, min_m: f64 },
    #[error("invalid parameter: {0}")]
    InvalidParam(String),
    #[error("no training data: {0}")]
    NoTrainingData(String),
    #[error("the features have {got} parts, the model {expected}")]
    PartMismatch { expected: usize, got: usize },
}

/// Small 3-vector helpers (the calibration crate's, on the same `[f64; 3]` arrays).
pub(crate) use calibration::vec3 as v3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_reports_degenerate_input() {
        assert_eq!(Trajectory::default().validate(), Err(TrajectoryError::Empty));
        let mut t = Trajectory { t_s: vec![0.0, 0.1], ..Default::default() };
        t.roles.insert("index".into(), vec![[0.0; 3]]);
        assert!(matches!(t.validate(), Err(TrajectoryError::LengthMismatch { .. })));
        t.roles.insert("index".into(), vec![[0.0; 3], [f64::NAN, 0.0, 0.0]]);
        assert_eq!(t.validate(), Err(TrajectoryError::NonFinite { role: "index".into(), index: 1 }));
        t.roles.insert("index".into(), vec![[0.0; 3]; 2]);
        t.t_s = vec![0.0, 0.0];
        assert_eq!(t.validate(), Err(TrajectoryError::TimeNotIncreasing { index: 1 }));
    }

    #[test]
    fn slice_is_clamped() {
        let mut t = Trajectory { t_s: vec![0.0, 1.0, 2.0], ..Default::default() };
        t.roles.insert("index".into(), vec![[0.0; 3], [1.0; 3], [2.0; 3]]);
        let s = t.slice(1, 10);
        assert_eq!(s.t_s, vec![1.0, 2.0]);
        assert_eq!(s.roles["index"], vec![[1.0; 3], [2.0; 3]]);
        assert!(t.slice(5, 6).is_empty());
    }
}
