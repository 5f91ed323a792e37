//! Learned probability tables and the recursive Bayesian classifier.
//!
//! **Learning.** For class `G` and part `D`, `P(C | G, D)` is the mean of the per-trajectory
//! normalised curvature histograms of the training trials of `G` (trials whose part `D` has no
//! step do not take part in that mean), then smoothed additively:
//! `P(c | G, D) = (mean_c + α) / (1 + K α)` with `K` = 9 features, so every entry is positive and
//! each part's table sums to 1. The same for `P(O | G, D)` with `K` = 2 (trials without an
//! orientation in that part are left out). A part that no training trial observed gets the uniform
//! table.
//!
//! **Classification.** Prior `P(G)` uniform. For each part `k` in order,
//! `P(G | c, o, k) ∝ L_C(G, k) · L_O(G, k) · P(G)` normalised, and the result is the prior of
//! part `k + 1`. How a part's observation enters is [`PartLikelihood`]:
//!
//! * [`PartLikelihood::StepProduct`] — every step is an independent observation:
//!   `ln L_C = Σ_c n_c ln P(c | G, k)` (counts `n_c`), likewise for orientation;
//! * [`PartLikelihood::Histogram`] (default) — the part's normalised histogram `h` is one
//!   observation: `ln L_C = Σ_c h_c ln P(c | G, k)`, i.e. the step product's geometric mean per
//!   step. Steps along one smooth path are strongly correlated, so the step product is
//!   over-confident (one part can saturate the posterior); the histogram form gives every part the
//!   same weight, like the reference's one-table-per-part model. Both are measured in the
//!   evaluation.
//!
//! A part without steps (or, for orientation, without oriented steps) contributes no factor. After
//! each update every class's posterior is raised to at least [`ClassifyParams::posterior_floor`]
//! and renormalised, so a single misleading part cannot make a class impossible. The decision is
//! the first part at which the largest posterior reaches [`ClassifyParams::decision_threshold`].

use crate::trajectory::features::{
    extract_features, FeatureParams, PartCounts, TrajectoryFeatures, N_CURVATURE, N_ORIENTATION,
};
use crate::trajectory::{Trajectory, TrajectoryError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// Training choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainParams {
    /// Additive smoothing `α` on the mean tables (default 0.01: an unseen feature gets ≈ 1 % of a
    /// part's mass, ln-penalty ≈ −4.6 per step, small against the typical 9-feature entropy).
    pub alpha: f64,
}

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams { alpha: 0.01 }
    }
}

/// How a part's observed features combine with the learned table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum PartLikelihood {
    /// Product over the part's steps (log-probs weighted by counts).
    StepProduct,
    /// Likelihood of the part's normalised histogram (log-probs weighted by frequencies).
    #[default]
    Histogram,
}

/// Classification choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassifyParams {
    /// Combination of a part's observations (default [`PartLikelihood::Histogram`]).
    pub likelihood: PartLikelihood,
    /// Posterior needed for a decision (default 0.7).
    pub decision_threshold: f64,
    /// Use the orientation feature when the data and the model have it (default true).
    pub use_orientation: bool,
    /// Lower bound of each class's posterior after an update (default 1e-6).
    pub posterior_floor: f64,
}

impl Default for ClassifyParams {
    fn default() -> Self {
        ClassifyParams {
            likelihood: PartLikelihood::Histogram,
            decision_threshold: 0.7,
            use_orientation: true,
            posterior_floor: 1e-6,
        }
    }
}

/// The learned tables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Class labels, sorted.
    pub classes: Vec<String>,
    /// Feature extraction the model was trained with (classification uses the same).
    pub features: FeatureParams,
    /// Training choices.
    pub train: TrainParams,
    /// `P(C | G, D)`: `[class][part][feature]`.
    pub curvature: Vec<Vec<[f64; N_CURVATURE]>>,
    /// `P(O | G, D)`: `[class][part][top, side]`.
    pub orientation: Vec<Vec<[f64; N_ORIENTATION]>>,
    /// True when some training trial had a usable fingertip plane.
    pub orientation_trained: bool,
    /// Training trials per class.
    pub trials_per_class: Vec<usize>,
}

/// A decision.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Class index into [`Classification::classes`].
    pub class: usize,
    /// Class label.
    pub label: String,
    /// Part (1-based) after which the threshold was reached.
    pub part: usize,
    /// Posterior of the class then.
    pub probability: f64,
}

/// Result of classifying one reach.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Classification {
    /// Class labels (the model's order).
    pub classes: Vec<String>,
    /// The prior (uniform).
    pub prior: Vec<f64>,
    /// Posterior after each part (`posteriors[k]` after part `k + 1`); each sums to 1.
    pub posteriors: Vec<Vec<f64>>,
    /// Whether part `k + 1` had any step.
    pub parts_observed: Vec<bool>,
    /// First part whose largest posterior reached the threshold; `None` when none did.
    pub decision: Option<Decision>,
    /// Index of the largest final posterior (lowest index on ties).
    pub final_class: usize,
    /// Its label.
    pub final_label: String,
    /// False when classification used curvature alone (no fingertip plane in the data or model,
    /// or disabled).
    pub orientation_used: bool,
}

impl Classification {
    /// Final posterior (the prior if there are no parts).
    pub fn final_posterior(&self) -> &[f64] {
        self.posteriors.last().map_or(&self.prior, |p| p.as_slice())
    }
}

fn smoothed<const N: usize>(sum: &[f64; N], n: usize, alpha: f64) -> [f64; N] {
    let mut out = [1.0 / N as f64; N];
    if n == 0 {
        return out;
    }
    let z = 1.0 + N as f64 * alpha;
    for (o, s) in out.iter_mut().zip(sum) {
        *o = (s / n as f64 + alpha) / z;
    }
    out
}

/// Learns the tables from labelled features (any number of classes, string labels).
pub fn train(
    examples: &[(&str, &TrajectoryFeatures)],
    features: &FeatureParams,
    params: &TrainParams,
) -> Result<Model, TrajectoryError> {
    features.validate()?;
    if !(params.alpha.is_finite() && params.alpha > 0.0) {
        return Err(TrajectoryError::InvalidParam("alpha must be > 0 so that no entry is zero".into()));
    }
    if examples.is_empty() {
        return Err(TrajectoryError::NoTrainingData("no example".into()));
    }
    let classes: Vec<String> =
        examples.iter().map(|(l, _)| l.to_string()).collect::<BTreeSet<_>>().into_iter().collect();
    let parts = features.parts;
    let mut model = Model {
        classes: classes.clone(),
        features: features.clone(),
        train: params.clone(),
        curvature: Vec::new(),
        orientation: Vec::new(),
        orientation_trained: examples.iter().any(|(_, f)| f.orientation_available),
        trials_per_class: Vec::new(),
    };
    for class in &classes {
        let mine: Vec<&TrajectoryFeatures> =
            examples.iter().filter(|(l, _)| *l == class.as_str()).map(|(_, f)| *f).collect();
        let mut ctab = Vec::with_capacity(parts);
        let mut otab = Vec::with_capacity(parts);
        for k in 0..parts {
            let (mut cs, mut cn) = ([0.0; N_CURVATURE], 0);
            let (mut os, mut on) = ([0.0; N_ORIENTATION], 0);
            for f in &mine {
                if f.parts.len() != parts {
                    return Err(TrajectoryError::PartMismatch { expected: parts, got: f.parts.len() });
                }
                if let Some(h) = f.curvature_table(k) {
                    cs.iter_mut().zip(h).for_each(|(a, b)| *a += b);
                    cn += 1;
                }
                if let Some(h) = f.orientation_table(k) {
                    os.iter_mut().zip(h).for_each(|(a, b)| *a += b);
                    on += 1;
                }
            }
            ctab.push(smoothed(&cs, cn, params.alpha));
            otab.push(smoothed(&os, on, params.alpha));
        }
        model.curvature.push(ctab);
        model.orientation.push(otab);
        model.trials_per_class.push(mine.len());
    }
    Ok(model)
}

/// Extracts features and trains in one go.
pub fn train_trajectories(
    examples: &[(&str, &Trajectory)],
    features: &FeatureParams,
    params: &TrainParams,
) -> Result<Model, TrajectoryError> {
    let feats: Vec<(&str, TrajectoryFeatures)> = examples
        .iter()
        .map(|(l, t)| extract_features(t, features).map(|f| (*l, f)))
        .collect::<Result<_, _>>()?;
    let refs: Vec<(&str, &TrajectoryFeatures)> = feats.iter().map(|(l, f)| (*l, f)).collect();
    train(&refs, features, params)
}

fn log_weighted<const N: usize>(counts: &[u32; N], table: &[f64; N], mode: PartLikelihood) -> f64 {
    let total: u32 = counts.iter().sum();
    if total == 0 {
        return 0.0;
    }
    let w = match mode {
        PartLikelihood::StepProduct => 1.0,
        PartLikelihood::Histogram => 1.0 / f64::from(total),
    };
    counts.iter().zip(table).map(|(c, p)| w * f64::from(*c) * p.ln()).sum()
}

impl Model {
    /// Number of parts.
    pub fn parts(&self) -> usize {
        self.features.parts
    }

    /// Uniform prior over the classes.
    pub fn uniform_prior(&self) -> Vec<f64> {
        vec![1.0 / self.classes.len().max(1) as f64; self.classes.len()]
    }

    /// One recursive step: the posterior after observing `counts` in part `part` (0-based) given
    /// `prior`. Returns the prior unchanged when the part has no usable observation.
    pub fn update(
        &self,
        prior: &[f64],
        counts: &PartCounts,
        part: usize,
        orientation: bool,
        params: &ClassifyParams,
    ) -> Vec<f64> {
        let mut logp: Vec<f64> = prior.iter().map(|p| p.max(f64::MIN_POSITIVE).ln()).collect();
        for (g, lp) in logp.iter_mut().enumerate() {
            if let Some(t) = self.curvature.get(g).and_then(|c| c.get(part)) {
                *lp += log_weighted(&counts.curvature, t, params.likelihood);
            }
            if orientation {
                if let Some(t) = self.orientation.get(g).and_then(|c| c.get(part)) {
                    *lp += log_weighted(&counts.orientation, t, params.likelihood);
                }
            }
        }
        let max = logp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut post: Vec<f64> = logp.iter().map(|l| (l - max).exp()).collect();
        normalise(&mut post);
        let floor = params.posterior_floor.clamp(0.0, 1.0 / post.len().max(1) as f64);
        if floor > 0.0 {
            post.iter_mut().for_each(|p| *p = p.max(floor));
            normalise(&mut post);
        }
        post
    }

    /// Whether orientation takes part for features `f` under `params`.
    pub fn uses_orientation(&self, f: &TrajectoryFeatures, params: &ClassifyParams) -> bool {
        params.use_orientation && self.orientation_trained && f.orientation_available
    }
}

fn normalise(p: &mut [f64]) {
    let s: f64 = p.iter().sum();
    if s > 0.0 && s.is_finite() {
        p.iter_mut().for_each(|v| *v /= s);
    } else {
        let n = p.len().max(1) as f64;
        p.iter_mut().for_each(|v| *v = 1.0 / n);
    }
}

/// Index of the largest value (lowest index on ties).
pub fn argmax(p: &[f64]) -> usize {
    let mut best = 0;
    for (i, v) in p.iter().enumerate() {
        if *v > p[best] {
            best = i;
        }
    }
    best
}

/// Builds a [`Classification`] from a posterior sequence (shared with the online recogniser).
pub(crate) fn summarise(
    model: &Model,
    posteriors: Vec<Vec<f64>>,
    parts_observed: Vec<bool>,
    orientation_used: bool,
    params: &ClassifyParams,
) -> Classification {
    let prior = model.uniform_prior();
    let decision = posteriors.iter().enumerate().find_map(|(k, p)| {
        let g = argmax(p);
        (p.get(g).copied().unwrap_or(0.0) >= params.decision_threshold).then(|| Decision {
            class: g,
            label: model.classes.get(g).cloned().unwrap_or_default(),
            part: k + 1,
            probability: p[g],
        })
    });
    let final_class = argmax(posteriors.last().unwrap_or(&prior));
    Classification {
        classes: model.classes.clone(),
        final_label: model.classes.get(final_class).cloned().unwrap_or_default(),
        prior,
        posteriors,
        parts_observed,
        decision,
        final_class,
        orientation_used,
    }
}

/// Classifies one reach's features.
pub fn classify(
    model: &Model,
    features: &TrajectoryFeatures,
    params: &ClassifyParams,
) -> Result<Classification, TrajectoryError> {
    if model.classes.is_empty() {
        return Err(TrajectoryError::NoTrainingData("the model has no class".into()));
    }
    if features.parts.len() != model.parts() {
        return Err(TrajectoryError::PartMismatch { expected: model.parts(), got: features.parts.len() });
    }
    if !(params.decision_threshold.is_finite() && params.posterior_floor.is_finite()) {
        return Err(TrajectoryError::InvalidParam(
            "decision_threshold and posterior_floor must be finite".into(),
        ));
    }
    let orientation = model.uses_orientation(features, params);
    let mut prior = model.uniform_prior();
    let mut posteriors = Vec::with_capacity(model.parts());
    for (k, counts) in features.parts.iter().enumerate() {
        prior = model.update(&prior, counts, k, orientation, params);
        posteriors.push(prior.clone());
    }
    let observed = features.parts.iter().map(|c| c.steps() > 0).collect();
    Ok(summarise(model, posteriors, observed, orientation, params))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::features::{CurvatureFeature, HandOrientation};
    use crate::trajectory::normalize::Frame;

    fn feats(up_first: bool, side: bool, parts: usize) -> TrajectoryFeatures {
        let mut p = vec![PartCounts::default(); parts];
        for (k, c) in p.iter_mut().enumerate() {
            let rising = (k < parts / 2) == up_first;
            let f = if rising { CurvatureFeature::Up } else { CurvatureFeature::Down };
            c.curvature[f.index()] = 5;
            c.curvature[CurvatureFeature::NonMovement.index()] = 1;
            let o = if side && k >= parts / 2 { HandOrientation::Side } else { HandOrientation::Top };
            c.orientation[o.index()] = 6;
        }
        TrajectoryFeatures {
            parts: p,
            orientation_available: true,
            frame: Frame::new([0.0; 3], [0.3, 0.0, 0.0], 0.01).expect("frame"),
            path: Vec::new(),
            final_progress: 1.0,
            samples: 0,
            outliers: 0,
        }
    }

    fn model() -> Model {
        let (a, b, c) = (feats(true, false, 8), feats(false, true, 8), feats(true, true, 8));
        let ex = [("top", &a), ("side", &b), ("side", &c), ("top", &a)];
        train(&ex, &FeatureParams::default(), &TrainParams::default()).expect("train")
    }

    #[test]
    fn tables_sum_to_one_and_are_positive() {
        let m = model();
        assert_eq!(m.classes, vec!["side".to_string(), "top".to_string()]);
        assert_eq!(m.trials_per_class, vec![2, 2]);
        for g in 0..2 {
            for k in 0..8 {
                let s: f64 = m.curvature[g][k].iter().sum();
                let o: f64 = m.orientation[g][k].iter().sum();
                assert!((s - 1.0).abs() < 1e-12 && (o - 1.0).abs() < 1e-12);
                assert!(m.curvature[g][k].iter().chain(&m.orientation[g][k]).all(|p| *p > 0.0));
            }
        }
        // unseen feature gets exactly alpha / (1 + 9 alpha)
        let left = CurvatureFeature::Left.index();
        assert!((m.curvature[1][0][left] - 0.01 / 1.09).abs() < 1e-12);
    }

    #[test]
    fn posterior_normalised_and_decides() {
        let m = model();
        for mode in [PartLikelihood::StepProduct, PartLikelihood::Histogram] {
            let params = ClassifyParams { likelihood: mode, ..ClassifyParams::default() };
            let c = classify(&m, &feats(true, false, 8), &params).expect("classify");
            for p in &c.posteriors {
                assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
            }
            assert_eq!(c.final_label, "top");
            let d = c.decision.clone().expect("decided");
            assert_eq!(d.label, "top");
            assert!(d.part >= 1 && d.probability >= 0.7);
            assert!(c.orientation_used);
            assert_eq!(c, classify(&m, &feats(true, false, 8), &params).expect("again"));
        }
    }

    #[test]
    fn curvature_only_when_no_plane() {
        let m = model();
        let mut f = feats(false, true, 8);
        f.orientation_available = false;
        let c = classify(&m, &f, &ClassifyParams::default()).expect("classify");
        assert!(!c.orientation_used);
        assert_eq!(c.final_label, "side");
    }

    #[test]
    fn empty_parts_leave_the_prior_and_errors() {
        let m = model();
        let mut f = feats(true, false, 8);
        f.parts.iter_mut().for_each(|p| *p = PartCounts::default());
        let c = classify(&m, &f, &ClassifyParams::default()).expect("classify");
        assert!(c.decision.is_none());
        assert!(c.final_posterior().iter().all(|p| (p - 0.5).abs() < 1e-12));
        assert!(c.parts_observed.iter().all(|o| !o));
        let short = feats(true, false, 4);
        assert!(matches!(
            classify(&m, &short, &ClassifyParams::default()),
            Err(TrajectoryError::PartMismatch { .. })
        ));
        assert!(matches!(
            train(&[], &FeatureParams::default(), &TrainParams::default()),
            Err(TrajectoryError::NoTrainingData(_))
        ));
        let a = feats(true, false, 8);
        assert!(train(&[("x", &a)], &FeatureParams::default(), &TrainParams { alpha: 0.0 }).is_err());
    }

    #[test]
    fn model_round_trips_through_json() {
        let m = model();
        let back: Model = serde_json::from_str(&serde_json::to_string(&m).expect("ser")).expect("de");
        assert_eq!(back.classes, m.classes);
        for (a, b) in back.curvature.iter().flatten().flatten().zip(m.curvature.iter().flatten().flatten()) {
            assert!((a - b).abs() < 1e-15);
        }
        let f = feats(false, true, 8);
        let (c1, c2) =
            (classify(&m, &f, &ClassifyParams::default()), classify(&back, &f, &ClassifyParams::default()));
        assert_eq!(c1.expect("c1").final_label, c2.expect("c2").final_label);
    }

    #[test]
    fn three_classes() {
        let (a, b, c) = (feats(true, false, 8), feats(false, true, 8), feats(true, true, 8));
        let m = train(&[("a", &a), ("b", &b), ("c", &c)], &FeatureParams::default(), &TrainParams::default())
            .expect("train");
        let r = classify(&m, &c, &ClassifyParams::default()).expect("classify");
        assert_eq!(r.final_label, "c");
        assert_eq!(r.prior.len(), 3);
    }
}
