//! Leave-one-subject-out evaluation of the Bayesian recogniser and of the DTW baseline.
//!
//! Each fold trains on every subject but one and tests on that subject's reaches; the figures are
//! pooled over all folds. A trial whose features cannot be extracted is listed in
//! [`LosoReport::failures`] and left out of every figure.

use crate::trajectory::dtw::{DtwModel, DtwParams};
use crate::trajectory::features::{extract_features, FeatureParams, TrajectoryFeatures};
use crate::trajectory::model::{
    argmax, classify, train, Classification, ClassifyParams, Decision, TrainParams,
};
use crate::trajectory::{Trajectory, TrajectoryError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// One labelled reach (already cut to the reach).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalTrial {
    /// Identifier for the reports.
    pub id: String,
    /// Subject (the unit left out).
    pub subject: String,
    /// Class label.
    pub label: String,
    /// The reach.
    pub trajectory: Trajectory,
}

/// Confusion counts, `counts[true][predicted]` in `classes` order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// Class labels.
    pub classes: Vec<String>,
    /// Counts.
    pub counts: Vec<Vec<usize>>,
}

/// Recall of one class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassRecall {
    /// Class.
    pub class: String,
    /// Correctly recognised.
    pub correct: usize,
    /// Trials of the class.
    pub total: usize,
}

/// The early-decision curve after part `part`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EarlyPoint {
    /// Part (1-based).
    pub part: usize,
    /// Accuracy of the argmax posterior after this part.
    pub accuracy_argmax: f64,
    /// Fraction of trials decided (threshold reached) by this part.
    pub fraction_decided: f64,
    /// Accuracy among the trials decided by this part (`None` if none).
    pub accuracy_decided: Option<f64>,
}

/// Outcome of one test trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialOutcome {
    /// Trial id.
    pub id: String,
    /// Subject.
    pub subject: String,
    /// True label.
    pub label: String,
    /// Final prediction.
    pub predicted: String,
    /// Threshold decision (Bayesian method only).
    pub decision: Option<Decision>,
    /// Posterior after each part (Bayesian method only).
    pub posteriors: Vec<Vec<f64>>,
    /// Orientation took part.
    pub orientation_used: bool,
}

/// Accuracy of one subject's fold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubjectAccuracy {
    /// Subject left out.
    pub subject: String,
    /// Its trials.
    pub trials: usize,
    /// Accuracy on them.
    pub accuracy: f64,
}

/// Pooled leave-one-subject-out figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LosoReport {
    /// Method name.
    pub method: String,
    /// Trials evaluated.
    pub trials: usize,
    /// Subjects (folds).
    pub subjects: usize,
    /// Accuracy of the final prediction.
    pub accuracy: f64,
    /// Confusion of the final prediction.
    pub confusion: ConfusionMatrix,
    /// Recall per class.
    pub recall: Vec<ClassRecall>,
    /// Fraction of trials with a threshold decision (Bayesian method).
    pub decided_fraction: Option<f64>,
    /// Accuracy of the threshold decisions.
    pub decision_accuracy: Option<f64>,
    /// Mean part of the decisions.
    pub mean_decision_part: Option<f64>,
    /// Early-decision curve (Bayesian method; empty for DTW).
    pub early: Vec<EarlyPoint>,
    /// Per fold.
    pub per_subject: Vec<SubjectAccuracy>,
    /// Fraction of trials classified with orientation.
    pub orientation_used_fraction: f64,
    /// Per trial.
    pub outcomes: Vec<TrialOutcome>,
    /// `(trial id, error)` for trials whose features could not be extracted.
    pub failures: Vec<(String, String)>,
}

/// A per-trial posterior table like the reference's Table 2: one row per part, percentages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosteriorTable {
    /// Trial id.
    pub id: String,
    /// True label.
    pub label: String,
    /// Class labels (columns).
    pub classes: Vec<String>,
    /// `(part, percentage per class)`.
    pub rows: Vec<(usize, Vec<f64>)>,
    /// The decision.
    pub decision: Option<Decision>,
}

/// Builds the Table-2-like view of one classification.
pub fn posterior_table(id: &str, label: &str, c: &Classification) -> PosteriorTable {
    PosteriorTable {
        id: id.to_string(),
        label: label.to_string(),
        classes: c.classes.clone(),
        rows: c
            .posteriors
            .iter()
            .enumerate()
            .map(|(k, p)| (k + 1, p.iter().map(|v| 100.0 * v).collect()))
            .collect(),
        decision: c.decision.clone(),
    }
}

struct Prepared<'a> {
    trial: &'a EvalTrial,
    features: TrajectoryFeatures,
}

/// `(trial id, error message)` of trials that could not be used.
type Failures = Vec<(String, String)>;

fn prepare<'a>(
    trials: &'a [EvalTrial],
    params: &FeatureParams,
) -> Result<(Vec<Prepared<'a>>, Failures), TrajectoryError> {
    params.validate()?;
    if trials.is_empty() {
        return Err(TrajectoryError::NoTrainingData("no trial".into()));
    }
    let mut ok = Vec::new();
    let mut failures = Vec::new();
    for t in trials {
        match extract_features(&t.trajectory, params) {
            Ok(features) => ok.push(Prepared { trial: t, features }),
            Err(e) => failures.push((t.id.clone(), e.to_string())),
        }
    }
    let subjects: BTreeSet<&str> = ok.iter().map(|p| p.trial.subject.as_str()).collect();
    if subjects.len() < 2 {
        return Err(TrajectoryError::NoTrainingData("leave-one-subject-out needs two subjects".into()));
    }
    Ok((ok, failures))
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

fn finish_report(
    method: &str,
    classes: Vec<String>,
    outcomes: Vec<TrialOutcome>,
    failures: Vec<(String, String)>,
    parts: usize,
    bayes: bool,
) -> LosoReport {
    let idx = |l: &str| classes.iter().position(|c| c == l);
    let mut counts = vec![vec![0; classes.len()]; classes.len()];
    for o in &outcomes {
        if let (Some(a), Some(b)) = (idx(&o.label), idx(&o.predicted)) {
            counts[a][b] += 1;
        }
    }
    let n = outcomes.len();
    let correct = outcomes.iter().filter(|o| o.label == o.predicted).count();
    let recall = classes
        .iter()
        .enumerate()
        .map(|(i, c)| ClassRecall { class: c.clone(), correct: counts[i][i], total: counts[i].iter().sum() })
        .collect();
    let subjects: BTreeSet<&str> = outcomes.iter().map(|o| o.subject.as_str()).collect();
    let per_subject = subjects
        .iter()
        .map(|s| {
            let mine: Vec<&TrialOutcome> = outcomes.iter().filter(|o| o.subject == *s).collect();
            let ok = mine.iter().filter(|o| o.label == o.predicted).count();
            SubjectAccuracy { subject: s.to_string(), trials: mine.len(), accuracy: ratio(ok, mine.len()) }
        })
        .collect();
    let (mut decided_fraction, mut decision_accuracy, mut mean_decision_part, mut early) =
        (None, None, None, Vec::new());
    if bayes {
        let decided: Vec<&TrialOutcome> = outcomes.iter().filter(|o| o.decision.is_some()).collect();
        let dec_ok =
            decided.iter().filter(|o| o.decision.as_ref().is_some_and(|d| d.label == o.label)).count();
        decided_fraction = Some(ratio(decided.len(), n));
        decision_accuracy = (!decided.is_empty()).then(|| ratio(dec_ok, decided.len()));
        mean_decision_part = (!decided.is_empty()).then(|| {
            decided.iter().filter_map(|o| o.decision.as_ref()).map(|d| d.part as f64).sum::<f64>()
                / decided.len() as f64
        });
        for k in 0..parts {
            let arg_ok = outcomes
                .iter()
                .filter(|o| o.posteriors.get(k).is_some_and(|p| classes.get(argmax(p)) == Some(&o.label)))
                .count();
            let by_now: Vec<&&TrialOutcome> =
                decided.iter().filter(|o| o.decision.as_ref().is_some_and(|d| d.part <= k + 1)).collect();
            let by_now_ok =
                by_now.iter().filter(|o| o.decision.as_ref().is_some_and(|d| d.label == o.label)).count();
            early.push(EarlyPoint {
                part: k + 1,
                accuracy_argmax: ratio(arg_ok, n),
                fraction_decided: ratio(by_now.len(), n),
                accuracy_decided: (!by_now.is_empty()).then(|| ratio(by_now_ok, by_now.len())),
            });
        }
    }
    LosoReport {
        method: method.to_string(),
        trials: n,
        subjects: subjects.len(),
        accuracy: ratio(correct, n),
        confusion: ConfusionMatrix { classes, counts },
        recall,
        decided_fraction,
        decision_accuracy,
        mean_decision_part,
        early,
        per_subject,
        orientation_used_fraction: ratio(outcomes.iter().filter(|o| o.orientation_used).count(), n),
        outcomes,
        failures,
    }
}

/// What a trained fold says about one test trial: the fields of [`TrialOutcome`] that depend on
/// the method.
struct Verdict {
    predicted: String,
    decision: Option<Decision>,
    posteriors: Vec<Vec<f64>>,
    orientation_used: bool,
}

/// The leave-one-subject-out loop of every method: for each subject, `train` on the others'
/// reaches, then `test` each of that subject's reaches with the trained model; the outcomes are
/// pooled in subject order.
fn loso<M>(
    prepared: &[Prepared<'_>],
    mut train: impl FnMut(&[(&str, &TrajectoryFeatures)]) -> Result<M, TrajectoryError>,
    mut test: impl FnMut(&M, &TrajectoryFeatures) -> Result<Verdict, TrajectoryError>,
) -> Result<Vec<TrialOutcome>, TrajectoryError> {
    let subjects: BTreeSet<&str> = prepared.iter().map(|p| p.trial.subject.as_str()).collect();
    let mut outcomes = Vec::with_capacity(prepared.len());
    for s in &subjects {
        let training: Vec<(&str, &TrajectoryFeatures)> = prepared
            .iter()
            .filter(|p| p.trial.subject != *s)
            .map(|p| (p.trial.label.as_str(), &p.features))
            .collect();
        let model = train(&training)?;
        for p in prepared.iter().filter(|p| p.trial.subject == *s) {
            let v = test(&model, &p.features)?;
            outcomes.push(TrialOutcome {
                id: p.trial.id.clone(),
                subject: p.trial.subject.clone(),
                label: p.trial.label.clone(),
                predicted: v.predicted,
                decision: v.decision,
                posteriors: v.posteriors,
                orientation_used: v.orientation_used,
            });
        }
    }
    Ok(outcomes)
}

/// The class labels of the usable trials, sorted.
fn classes_of(prepared: &[Prepared<'_>]) -> Vec<String> {
    prepared.iter().map(|p| p.trial.label.clone()).collect::<BTreeSet<_>>().into_iter().collect()
}

/// Leave-one-subject-out evaluation of the Bayesian recogniser.
pub fn evaluate_loso(
    trials: &[EvalTrial],
    features: &FeatureParams,
    train_params: &TrainParams,
    classify_params: &ClassifyParams,
) -> Result<LosoReport, TrajectoryError> {
    let (prepared, failures) = prepare(trials, features)?;
    let outcomes = loso(
        &prepared,
        |training| train(training, features, train_params),
        |model, f| {
            let c = classify(model, f, classify_params)?;
            Ok(Verdict {
                predicted: c.final_label,
                decision: c.decision,
                posteriors: c.posteriors,
                orientation_used: c.orientation_used,
            })
        },
    )?;
    let method = format!("bayes-{:?}", classify_params.likelihood).to_lowercase();
    Ok(finish_report(&method, classes_of(&prepared), outcomes, failures, features.parts, true))
}

/// Leave-one-subject-out evaluation of the DTW 1-NN baseline on the same splits.
pub fn evaluate_dtw_loso(
    trials: &[EvalTrial],
    features: &FeatureParams,
    params: &DtwParams,
) -> Result<LosoReport, TrajectoryError> {
    let (prepared, failures) = prepare(trials, features)?;
    let outcomes = loso(
        &prepared,
        |training| DtwModel::train(training, params),
        |model, f| {
            Ok(Verdict {
                predicted: model.classify(f)?.label,
                decision: None,
                posteriors: Vec::new(),
                orientation_used: params.orientation_weight > 0.0 && f.orientation_available,
            })
        },
    )?;
    let method = if params.orientation_weight > 0.0 { "dtw-1nn-path+orientation" } else { "dtw-1nn-path" };
    Ok(finish_report(method, classes_of(&prepared), outcomes, failures, features.parts, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Arched reaches (`top`, up then down) and lateral ones (`side`) for `subjects` subjects.
    fn toy(subjects: usize) -> Vec<EvalTrial> {
        let mut out = Vec::new();
        for s in 0..subjects {
            for (label, up, lat) in [("top", 0.08, 0.0), ("side", 0.02, -0.06)] {
                for k in 0..3 {
                    let j = 0.01 * (s as f64 - 1.0) + 0.003 * k as f64;
                    let mut t =
                        Trajectory { object: Some([0.3, 0.0, 0.0]), t_s: Vec::new(), roles: BTreeMap::new() };
                    for i in 0..240 {
                        let u = i as f64 / 239.0;
                        let b = 4.0 * u * (1.0 - u);
                        t.t_s.push(i as f64 / 240.0);
                        t.roles.entry("index".into()).or_default().push([
                            0.3 * u,
                            (lat + j) * b,
                            (up + j) * b,
                        ]);
                    }
                    out.push(EvalTrial {
                        id: format!("s{s}-{label}-{k}"),
                        subject: format!("s{s}"),
                        label: label.into(),
                        trajectory: t,
                    });
                }
            }
        }
        out
    }

    #[test]
    fn loso_on_separable_toy_data() {
        let trials = toy(3);
        let f = FeatureParams::default();
        let r =
            evaluate_loso(&trials, &f, &TrainParams::default(), &ClassifyParams::default()).expect("eval");
        assert_eq!(r.trials, 18);
        assert_eq!(r.subjects, 3);
        assert!((r.accuracy - 1.0).abs() < 1e-12, "{:?}", r.confusion);
        assert_eq!(r.early.len(), 8);
        assert!(r.early.windows(2).all(|w| w[1].fraction_decided >= w[0].fraction_decided));
        assert_eq!(r.orientation_used_fraction, 0.0);
        let d = evaluate_dtw_loso(&trials, &f, &DtwParams::default()).expect("dtw");
        assert!((d.accuracy - 1.0).abs() < 1e-12);
        assert_eq!(
            evaluate_loso(&trials, &f, &TrainParams::default(), &ClassifyParams::default()).expect("again"),
            r
        );
    }

    #[test]
    fn failures_are_listed_not_fatal() {
        let mut trials = toy(2);
        trials[0].trajectory.object = Some(trials[0].trajectory.roles["index"][0]);
        let r = evaluate_loso(
            &trials,
            &FeatureParams::default(),
            &TrainParams::default(),
            &ClassifyParams::default(),
        )
        .expect("eval");
        assert_eq!(r.failures.len(), 1);
        assert_eq!(r.trials, 11);
        assert!(evaluate_loso(
            &trials[..3],
            &FeatureParams::default(),
            &TrainParams::default(),
            &ClassifyParams::default()
        )
        .is_err());
    }
}
