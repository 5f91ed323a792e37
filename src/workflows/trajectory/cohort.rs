//! A synthetic evaluation cohort from the project's motion model (`firmware_host::motion`).
//!
//! It lives in the trajectory workflow, not in the pure recognition crate, because it drives the
//! device emulators' motion model. Subject `s` gets `SubjectParams::sample(seed ^ s)` with its
//! deviations from the average subject scaled by [`CohortParams::spread`] (1 = the model's own between-subject variability); each subject
//! performs [`CohortParams::trials_per_class`] trials of every class, generated with
//! `firmware_host::motion::trial` at [`CohortParams::rate_hz`]. Each trial (rest, reach, grasp,
//! hold, return) becomes a [`Trajectory`]; [`cut_reaches`] cuts the reach with the recogniser's own
//! onset/end detection and compares it with the generator's `onset_s` / `contact_s`.

use crate::recognition::trajectory::eval::EvalTrial;
use crate::recognition::trajectory::segment::{segment_reaches, SegmentParams};
use crate::recognition::trajectory::{Trajectory, TrajectoryError};
use firmware_host::motion::{trial, Approach, MotionConfig, SubjectParams, Trial};
use serde::Serialize;
use std::collections::BTreeMap;

/// Cohort choices.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CohortParams {
    /// Number of subjects (default 10).
    pub subjects: usize,
    /// Trials per subject and class (default 20).
    pub trials_per_class: usize,
    /// Classes (default top and side).
    pub classes: Vec<Approach>,
    /// Base seed (default 2024).
    pub seed: u64,
    /// Sampling rate, Hz (default 240, the Liberty's).
    pub rate_hz: f64,
    /// Multiplies each subject's deviation from the average subject in curvature, lateral bias,
    /// wrist roll and pitch bias, hand size and tremor (default 1: the model as it is).
    pub spread: f64,
    /// Sensor noise, metres (default 0.0001, the model's default).
    pub noise_m: f64,
}

impl Default for CohortParams {
    fn default() -> Self {
        CohortParams {
            subjects: 10,
            trials_per_class: 20,
            classes: vec![Approach::Top, Approach::Side],
            seed: 2024,
            rate_hz: 240.0,
            spread: 1.0,
            noise_m: 0.0001,
        }
    }
}

/// One generated trial.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CohortTrial {
    /// Subject number.
    pub subject: usize,
    /// Class label (`"top"` / `"side"`).
    pub label: String,
    /// Trial index within the subject's class sequence.
    pub index: u64,
    /// The whole trial (rest, reach, grasp, hold, return) with all six roles.
    pub recording: Trajectory,
    /// Generator's reach onset, seconds.
    pub onset_s: f64,
    /// Generator's contact time (end of the reach), seconds.
    pub contact_s: f64,
}

/// Subject `s`'s parameters with the spread applied.
pub fn subject_params(params: &CohortParams, s: usize) -> SubjectParams {
    let base = SubjectParams::default();
    let x = SubjectParams::sample(params.seed ^ (s as u64).wrapping_mul(0x9E37_79B9));
    let k = params.spread.max(0.0);
    let scaled = |b: f64, v: f64| b + k * (v - b);
    SubjectParams {
        hand_scale: scaled(base.hand_scale, x.hand_scale).clamp(0.6, 1.4),
        curvature_scale: scaled(base.curvature_scale, x.curvature_scale).clamp(0.1, 3.0),
        lateral_bias_m: scaled(base.lateral_bias_m, x.lateral_bias_m).clamp(-0.15, 0.15),
        roll_bias_deg: scaled(base.roll_bias_deg, x.roll_bias_deg).clamp(-80.0, 80.0),
        pitch_bias_deg: scaled(base.pitch_bias_deg, x.pitch_bias_deg).clamp(-60.0, 60.0),
        tremor_amp_m: scaled(base.tremor_amp_m, x.tremor_amp_m).clamp(0.0, 0.003),
        ..x
    }
}

/// The role → positions form of a generated trial.
pub fn trial_to_trajectory(tr: &Trial) -> Trajectory {
    let mut roles: BTreeMap<String, Vec<[f64; 3]>> = BTreeMap::new();
    let mut t_s = Vec::with_capacity(tr.samples.len());
    for (t, poses) in &tr.samples {
        t_s.push(*t);
        for p in poses {
            roles.entry(p.role.clone()).or_default().push(p.position_m);
        }
    }
    Trajectory { t_s, roles, object: None }
}

/// Generates the cohort (deterministic for the parameters).
pub fn generate_cohort(params: &CohortParams) -> Vec<CohortTrial> {
    let mut out = Vec::new();
    for s in 0..params.subjects {
        let subject = subject_params(params, s);
        for (ci, approach) in params.classes.iter().enumerate() {
            let config = MotionConfig {
                seed: params.seed.wrapping_mul(1_000_003).wrapping_add((s * 16 + ci) as u64),
                approach: *approach,
                subject: subject.clone(),
                noise_m: params.noise_m,
                ..MotionConfig::default()
            };
            for i in 0..params.trials_per_class as u64 {
                let tr = trial(&config, i, params.rate_hz);
                out.push(CohortTrial {
                    subject: s,
                    label: approach.as_str().to_string(),
                    index: i,
                    recording: trial_to_trajectory(&tr),
                    onset_s: tr.onset_s,
                    contact_s: tr.contact_s,
                });
            }
        }
    }
    out
}

/// Summary statistics of detection errors, milliseconds (detected − generator).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Mean signed error.
    pub mean_ms: f64,
    /// Mean absolute error.
    pub mean_abs_ms: f64,
    /// Largest absolute error.
    pub max_abs_ms: f64,
}

fn stats(v: &[f64]) -> ErrorStats {
    if v.is_empty() {
        return ErrorStats::default();
    }
    let n = v.len() as f64;
    ErrorStats {
        mean_ms: 1000.0 * v.iter().sum::<f64>() / n,
        mean_abs_ms: 1000.0 * v.iter().map(|x| x.abs()).sum::<f64>() / n,
        max_abs_ms: 1000.0 * v.iter().map(|x| x.abs()).fold(0.0, f64::max),
    }
}

/// How well reach detection matched the generator.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DetectionReport {
    /// Trials.
    pub trials: usize,
    /// Trials with exactly one detected reach.
    pub exactly_one_reach: usize,
    /// Trials with no detected reach (left out of the evaluation).
    pub missed: usize,
    /// Trials with more than one reach (the first is used).
    pub several: usize,
    /// Movements detected that were not reaches (returns, adjustments), over all trials.
    pub other_movements: usize,
    /// Onset error against the generator's `onset_s`.
    pub onset_error: ErrorStats,
    /// End error against the generator's `contact_s`.
    pub end_error: ErrorStats,
}

/// Cuts each trial to its first detected reach; returns the evaluation trials and the report.
pub fn cut_reaches(
    cohort: &[CohortTrial],
    params: &SegmentParams,
) -> Result<(Vec<EvalTrial>, DetectionReport), TrajectoryError> {
    let mut out = Vec::new();
    let mut rep = DetectionReport { trials: cohort.len(), ..DetectionReport::default() };
    let (mut onset_err, mut end_err) = (Vec::new(), Vec::new());
    for c in cohort {
        let moves = segment_reaches(&c.recording, params)?;
        let reaches: Vec<_> = moves.iter().filter(|m| m.is_reach).collect();
        rep.other_movements += moves.len() - reaches.len();
        match reaches.len() {
            0 => {
                rep.missed += 1;
                continue;
            }
            1 => rep.exactly_one_reach += 1,
            _ => rep.several += 1,
        }
        let m = reaches[0];
        onset_err.push(m.t_start_s - c.onset_s);
        end_err.push(m.t_end_s - c.contact_s);
        out.push(EvalTrial {
            id: format!("s{:02}-{}-{:02}", c.subject, c.label, c.index),
            subject: format!("s{:02}", c.subject),
            label: c.label.clone(),
            trajectory: c.recording.slice(m.start, m.end),
        });
    }
    rep.onset_error = stats(&onset_err);
    rep.end_error = stats(&end_err);
    Ok((out, rep))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_cohort_is_deterministic_and_detected() {
        let p = CohortParams { subjects: 2, trials_per_class: 2, ..CohortParams::default() };
        let a = generate_cohort(&p);
        assert_eq!(a.len(), 8);
        assert_eq!(a, generate_cohort(&p));
        assert_eq!(a[0].recording.roles.len(), 6);
        let (trials, rep) = cut_reaches(&a, &SegmentParams::default()).expect("cut");
        assert_eq!(rep.exactly_one_reach, 8, "{rep:?}");
        assert_eq!(trials.len(), 8);
        assert!(rep.onset_error.max_abs_ms < 150.0 && rep.end_error.max_abs_ms < 150.0, "{rep:?}");
        assert_eq!(subject_params(&CohortParams { spread: 0.0, ..p.clone() }, 3).roll_bias_deg, 0.0);
    }
}
