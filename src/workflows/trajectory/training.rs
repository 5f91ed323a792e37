//! Training a trajectory model on labelled archived sessions, and leave-one-subject-out
//! evaluation on a generated cohort or on a scenario's sessions. `graspdb train|eval
//! trajectory` keep the arguments, the heatmaps they write and the output.

use std::collections::{BTreeMap, BTreeSet};

use serde_json::json;

use super::cohort::{cut_reaches, generate_cohort, CohortParams};
use super::{session_reaches, Result, TrajectoryWorkflowError as Error, MODEL_KIND};
use crate::catalog::{Catalog, Session, SessionQuery, SessionState};
use crate::paths::DataDir;
use crate::recognition::trajectory::{
    evaluate_dtw_loso, evaluate_loso, extract_features, train, ClassifyParams, DtwParams, EvalTrial,
    FeatureParams, LosoReport, Model, SegmentParams, TrainParams, TrajectoryFeatures,
};

/// The feature and segmentation parameters of training and evaluation.
fn default_params() -> (FeatureParams, SegmentParams) {
    let features = FeatureParams::default();
    let segment = SegmentParams { hand: features.hand.clone(), ..SegmentParams::default() };
    (features, segment)
}

/// A scenario's complete or interrupted sessions that carry `label_key`.
pub fn labelled_sessions(catalog: &Catalog, scenario: &str, label_key: &str) -> Result<Vec<Session>> {
    catalog.scenario_by_name(scenario)?;
    Ok(catalog
        .query_sessions(&SessionQuery { scenario: Some(scenario.to_string()), ..SessionQuery::default() })?
        .into_iter()
        .map(|s| s.session)
        .filter(|s| matches!(s.state, SessionState::Complete | SessionState::Interrupted))
        .filter(|s| s.labels.contains_key(label_key))
        .collect())
}

/// A trained trajectory model and what the catalog row keeps about it.
#[derive(Debug, Clone)]
pub struct TrainedTrajectory {
    pub model: Model,
    /// The row's `params`: features, training, segmentation, label key.
    pub params: serde_json::Value,
    /// The row's `training`: scenario, label key, sessions used, reaches per class, skipped.
    pub training: serde_json::Value,
    pub sessions_used: usize,
    pub reaches_per_class: BTreeMap<String, usize>,
    /// Reaches or sessions that gave no features, with why.
    pub skipped: Vec<serde_json::Value>,
}

/// Trains on the reaches of `sessions`, each labelled by its `label_key` label; `scenario`
/// is recorded with the training.
pub fn train_on_sessions(
    data: &DataDir,
    sessions: &[Session],
    label_key: &str,
    scenario: Option<&str>,
) -> Result<TrainedTrajectory> {
    let (features, segment) = default_params();
    let mut examples: Vec<(String, TrajectoryFeatures)> = Vec::new();
    let mut used = Vec::new();
    let mut skipped: Vec<serde_json::Value> = Vec::new();
    for s in sessions {
        let Some(label) = s.labels.get(label_key) else {
            return Err(Error::Unlabelled { session: s.id.clone(), label_key: label_key.to_string() });
        };
        let reaches = session_reaches(data, s, &segment)?;
        let mut n = 0;
        for r in &reaches {
            match extract_features(&r.trajectory, &features) {
                Ok(f) => {
                    examples.push((label.clone(), f));
                    n += 1;
                }
                Err(e) => skipped.push(json!({"session": s.id, "trial": r.trial, "error": e.to_string()})),
            }
        }
        if n == 0 {
            skipped.push(json!({"session": s.id, "error": "no reach detected"}));
        }
        used.push(json!({"session": s.id, "label": label, "reaches": n}));
    }
    let refs: Vec<(&str, &TrajectoryFeatures)> = examples.iter().map(|(l, f)| (l.as_str(), f)).collect();
    let train_params = TrainParams::default();
    let model = train(&refs, &features, &train_params).map_err(Error::Train)?;
    if model.classes.len() < 2 {
        return Err(Error::OneClass { classes: model.classes });
    }
    let reaches_per_class: BTreeMap<String, usize> =
        model.classes.iter().cloned().zip(model.trials_per_class.iter().copied()).collect();
    let params =
        json!({"features": features, "train": train_params, "segment": segment, "label_key": label_key});
    let training = json!({
        "scenario": scenario,
        "label_key": label_key,
        "sessions": used,
        "reaches_per_class": reaches_per_class,
        "skipped": skipped,
    });
    Ok(TrainedTrajectory { model, params, training, sessions_used: used.len(), reaches_per_class, skipped })
}

/// Stores a trained model (kind `trajectory`) and, with `attach_to`, attaches it to that
/// scenario (its recordings then publish the live posterior); returns its id.
pub fn save_trajectory_model(
    catalog: &Catalog,
    name: &str,
    t: &TrainedTrajectory,
    attach_to: Option<&str>,
) -> Result<i64> {
    let id = catalog.add_model(MODEL_KIND, name, &t.params, &serde_json::to_value(&t.model)?, &t.training)?;
    if let Some(sc) = attach_to {
        catalog.attach_scenario_model(sc, MODEL_KIND, id)?;
    }
    Ok(id)
}

/// Labelled reaches to evaluate on, where they came from, and how their reaches were found.
#[derive(Debug, Clone)]
pub struct EvalTrials {
    pub trials: Vec<EvalTrial>,
    pub source: serde_json::Value,
    pub detection: serde_json::Value,
}

/// The reaches of a cohort generated from the emulator's motion model.
pub fn cohort_trials(p: &CohortParams) -> Result<EvalTrials> {
    if p.subjects < 2 || p.trials_per_class == 0 {
        return Err(Error::CohortTooSmall);
    }
    let (_, segment) = default_params();
    let cohort = generate_cohort(p);
    let (trials, rep) = cut_reaches(&cohort, &segment).map_err(Error::Cohort)?;
    let source = json!({"cohort": p, "generator": "firmware_host::motion (the emulator's motion model)"});
    Ok(EvalTrials { trials, source, detection: serde_json::to_value(rep)? })
}

/// The reaches of a scenario's sessions labelled `label_key`.
pub fn scenario_trials(
    data: &DataDir,
    catalog: &Catalog,
    scenario: &str,
    label_key: &str,
) -> Result<EvalTrials> {
    let (_, segment) = default_params();
    let sessions = labelled_sessions(catalog, scenario, label_key)?;
    let mut trials = Vec::new();
    for s in &sessions {
        let label = s.labels.get(label_key).cloned().unwrap_or_default();
        for r in session_reaches(data, s, &segment)? {
            trials.push(EvalTrial {
                id: format!("{}#{}", s.id, r.trial),
                subject: s.subject.clone(),
                label: label.clone(),
                trajectory: r.trajectory,
            });
        }
    }
    let source = json!({"scenario": scenario, "label_key": label_key, "sessions": sessions.len()});
    let detection = json!({"reaches": trials.len()});
    Ok(EvalTrials { trials, source, detection })
}

/// Leave-one-subject-out figures of the recursive Bayes recogniser and the DTW 1-NN baseline.
#[derive(Debug, Clone)]
pub struct TrajectoryEvaluation {
    pub bayes: LosoReport,
    pub dtw: LosoReport,
    /// The posterior of one trial part by part (a `side` one when there is one).
    pub posterior_table: Option<serde_json::Value>,
}

/// Evaluates `trials` leaving one subject out at a time, deciding at `threshold`.
pub fn evaluate(trials: &[EvalTrial], threshold: f64) -> Result<TrajectoryEvaluation> {
    let subjects: BTreeSet<&str> = trials.iter().map(|t| t.subject.as_str()).collect();
    if subjects.len() < 2 {
        return Err(Error::TooFewSubjects(subjects.len()));
    }
    let (features, _) = default_params();
    let classify_params = ClassifyParams { decision_threshold: threshold, ..ClassifyParams::default() };
    let bayes =
        evaluate_loso(trials, &features, &TrainParams::default(), &classify_params).map_err(Error::Loso)?;
    let dtw = evaluate_dtw_loso(trials, &features, &DtwParams::default()).map_err(Error::DtwLoso)?;
    let classes = bayes.confusion.classes.clone();
    let posterior_table =
        bayes.outcomes.iter().find(|o| o.label == "side").or_else(|| bayes.outcomes.first()).map(|o| {
            json!({
                "trial": o.id,
                "label": o.label,
                "classes": classes,
                "rows": o.posteriors.iter().enumerate().map(|(k, p)| {
                    let mut row = json!({"part": k + 1});
                    for (c, v) in classes.iter().zip(p) { row[c] = json!(100.0 * v); }
                    row
                }).collect::<Vec<_>>(),
                "decision": o.decision,
            })
        });
    Ok(TrajectoryEvaluation { bayes, dtw, posterior_table })
}

/// A model trained on every trial (for its tables), skipping trials without features.
pub fn train_on_trials(trials: &[EvalTrial]) -> Result<Model> {
    let (features, _) = default_params();
    let prepared: Vec<(String, TrajectoryFeatures)> = trials
        .iter()
        .filter_map(|t| extract_features(&t.trajectory, &features).ok().map(|f| (t.label.clone(), f)))
        .collect();
    let refs: Vec<(&str, &TrajectoryFeatures)> = prepared.iter().map(|(l, f)| (l.as_str(), f)).collect();
    Ok(train(&refs, &features, &TrainParams::default())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_cohort_is_recognised_leaving_one_subject_out() {
        let p = CohortParams { subjects: 3, trials_per_class: 4, seed: 7, ..CohortParams::default() };
        let t = cohort_trials(&p).unwrap();
        assert!(t.trials.len() >= 20, "{} of 24 reaches found", t.trials.len());
        let e = evaluate(&t.trials, 0.7).unwrap();
        assert_eq!(e.bayes.subjects, 3);
        assert!(e.bayes.accuracy > 0.6, "{}", e.bayes.accuracy);
        assert!(e.posterior_table.is_some());
        let one: Vec<EvalTrial> =
            t.trials.iter().filter(|x| x.subject == t.trials[0].subject).cloned().collect();
        let err = evaluate(&one, 0.7).unwrap_err().to_string();
        assert!(err.contains("at least two subjects"), "{err}");
        let bad = CohortParams { subjects: 1, ..p };
        assert!(cohort_trials(&bad).is_err());
    }
}
