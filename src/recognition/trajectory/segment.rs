//! Movement onset / end detection and cutting recordings into reaches.
//!
//! **Speed.** Tremor (8–12 Hz, up to 0.5 mm) and sensor noise make per-sample speeds useless, so
//! the hand speed is the mean velocity over a window of [`SegmentParams::speed_window_s`]:
//! `v = |p(t) − p(t − w)| / w`, assigned to the sample nearest the middle of the window (a moving
//! average suppresses tremor whose period is near `w`; 0.1 s by default). The detector is causal
//! with a delay of `w/2`: when the sample at `t` arrives, the sample at `t − w/2` is decided.
//!
//! **Hysteresis.** At rest, a sample whose speed exceeds [`SegmentParams::onset_speed_mps`]
//! starts a movement; its *onset* is the last sample before it whose speed was at most
//! [`SegmentParams::rest_speed_mps`] (the hand's last resting sample), or the first sample. A
//! movement *ends* at the first sample whose speed drops below the rest speed (that sample is
//! included). The lower threshold on both sides makes onset and end symmetric and keeps
//! tremor from toggling the state.
//!
//! **Reaches.** A movement is a reach when it lasts at least [`SegmentParams::min_duration_s`],
//! starts at least [`SegmentParams::min_start_distance_m`] from the object and ends within
//! [`SegmentParams::max_end_ratio`] of its initial distance (it went *to* the object: the return
//! movement and grip adjustments are not reaches).

use crate::trajectory::normalize::{hand_samples, HandPoint, HandSample};
use crate::trajectory::v3;
use crate::trajectory::{Trajectory, TrajectoryError};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Segmentation choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentParams {
    /// Hand point for the speed (default: fingertip mean, as for the features).
    pub hand: HandPoint,
    /// Speed window, seconds (default 0.1 s: one tremor period, ≈ 17 % of a 0.6 s half-reach).
    pub speed_window_s: f64,
    /// Speed that starts a movement, m/s (default 0.10; peak reach speeds are 0.4–1 m/s).
    pub onset_speed_mps: f64,
    /// Speed at or below which the hand rests, m/s (default 0.03; windowed tremor stays ≲ 0.01).
    pub rest_speed_mps: f64,
    /// Shortest movement, seconds (default 0.25).
    pub min_duration_s: f64,
    /// Smallest hand–object distance at the onset of a reach, metres (default 0.10).
    pub min_start_distance_m: f64,
    /// Largest ratio of end to start distance for a reach (default 0.5).
    pub max_end_ratio: f64,
    /// How far back an online onset may lie, seconds (default 5 s; bounds the online buffer).
    pub max_lookback_s: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            hand: HandPoint::FingertipMean,
            speed_window_s: 0.1,
            onset_speed_mps: 0.10,
            rest_speed_mps: 0.03,
            min_duration_s: 0.25,
            min_start_distance_m: 0.10,
            max_end_ratio: 0.5,
            max_lookback_s: 5.0,
        }
    }
}

impl SegmentParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let ok = self.speed_window_s.is_finite()
            && self.speed_window_s > 0.0
            && self.rest_speed_mps.is_finite()
            && self.rest_speed_mps >= 0.0
            && self.onset_speed_mps.is_finite()
            && self.onset_speed_mps > self.rest_speed_mps
            && self.min_duration_s.is_finite()
            && self.min_start_distance_m.is_finite()
            && self.max_end_ratio.is_finite()
            && self.max_end_ratio > 0.0
            && self.max_lookback_s.is_finite()
            && self.max_lookback_s >= self.speed_window_s;
        if ok {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidParam(
                "segment params: window > 0, onset speed > rest speed >= 0, look-back >= window, finite values".into(),
            ))
        }
    }
}

/// What the detector says about a decided sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum DetectorEvent {
    /// A movement started; its onset sample (≤ the sample being decided).
    Onset { index: usize },
    /// Samples up to `index` are decided (rest or moving).
    Decided { index: usize },
    /// The movement ended at `index` (included); `truncated` when the stream ended while moving.
    End { index: usize, truncated: bool },
}

#[derive(Clone, Debug, PartialEq)]
enum State {
    Rest { last_quiet: Option<usize> },
    Moving,
}

/// Causal speed-hysteresis detector fed with `(index, t, position)`; indices must increase.
#[derive(Clone, Debug)]
pub struct ReachDetector {
    params: SegmentParams,
    window: VecDeque<(usize, f64, [f64; 3])>,
    decided: Option<usize>,
    first: Option<usize>,
    last: Option<usize>,
    state: State,
    peak: f64,
}

impl ReachDetector {
    /// A detector at rest.
    pub fn new(params: &SegmentParams) -> Self {
        ReachDetector {
            params: params.clone(),
            window: VecDeque::new(),
            decided: None,
            first: None,
            last: None,
            state: State::Rest { last_quiet: None },
            peak: 0.0,
        }
    }

    /// Peak windowed speed of the current (or last) movement, m/s.
    pub fn peak_speed(&self) -> f64 {
        self.peak
    }

    /// True while a movement is open.
    pub fn moving(&self) -> bool {
        self.state == State::Moving
    }

    fn decide(&mut self, c: usize, v: f64, out: &mut Vec<DetectorEvent>) {
        match self.state {
            State::Rest { last_quiet } => {
                if v > self.params.onset_speed_mps {
                    let onset = last_quiet.or(self.first).unwrap_or(c).min(c);
                    self.state = State::Moving;
                    self.peak = v;
                    out.push(DetectorEvent::Onset { index: onset });
                    out.push(DetectorEvent::Decided { index: c });
                } else {
                    let last_quiet = if v <= self.params.rest_speed_mps { Some(c) } else { last_quiet };
                    self.state = State::Rest { last_quiet };
                    out.push(DetectorEvent::Decided { index: c });
                }
            }
            State::Moving => {
                self.peak = self.peak.max(v);
                if v < self.params.rest_speed_mps {
                    self.state = State::Rest { last_quiet: Some(c) };
                    out.push(DetectorEvent::End { index: c, truncated: false });
                } else {
                    out.push(DetectorEvent::Decided { index: c });
                }
            }
        }
    }

    /// Feeds a sample; returns the events for the samples decided by it.
    pub fn push(&mut self, index: usize, t: f64, p: [f64; 3]) -> Vec<DetectorEvent> {
        let mut out = Vec::new();
        if self.last.is_some_and(|l| index <= l) || !t.is_finite() {
            return out;
        }
        self.first.get_or_insert(index);
        self.last = Some(index);
        self.window.push_back((index, t, p));
        let w = self.params.speed_window_s;
        while self.window.len() > 2 && self.window.get(1).is_some_and(|s| s.1 <= t - w) {
            self.window.pop_front();
        }
        let Some(&(_, tb, pb)) = self.window.front() else { return out };
        if t - tb < w * (1.0 - 1e-9) {
            return out; // not a full window yet
        }
        let v = v3::dist(p, pb) / (t - tb);
        let mid = 0.5 * (t + tb);
        let c = self
            .window
            .iter()
            .min_by(|a, b| (a.1 - mid).abs().total_cmp(&(b.1 - mid).abs()))
            .map_or(index, |s| s.0);
        let from = self.decided.map_or(self.first.unwrap_or(c), |d| d + 1);
        for k in from..=c {
            self.decide(k, v, &mut out);
        }
        if from <= c {
            self.decided = Some(c);
        }
        out
    }

    /// Ends the stream: decides the remaining samples as the current state and closes an open
    /// movement at the last sample.
    pub fn finish(&mut self) -> Vec<DetectorEvent> {
        let mut out = Vec::new();
        let Some(last) = self.last else { return out };
        let from = self.decided.map_or(self.first.unwrap_or(last), |d| d + 1);
        if from <= last {
            out.push(DetectorEvent::Decided { index: last });
        }
        if self.state == State::Moving {
            out.push(DetectorEvent::End { index: last, truncated: true });
            self.state = State::Rest { last_quiet: Some(last) };
        }
        self.decided = Some(last);
        out
    }
}

/// One detected movement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Movement {
    /// Onset sample index.
    pub start: usize,
    /// End sample index (included).
    pub end: usize,
    /// Onset time, seconds.
    pub t_start_s: f64,
    /// End time, seconds.
    pub t_end_s: f64,
    /// Hand–object distance at onset, metres (`None` without an object).
    pub d_start_m: Option<f64>,
    /// Hand–object distance at the end, metres.
    pub d_end_m: Option<f64>,
    /// Peak windowed speed, m/s.
    pub peak_speed_mps: f64,
    /// The stream ended while moving.
    pub truncated: bool,
    /// Meets the reach criteria (duration, start distance, end ratio).
    pub is_reach: bool,
}

fn distance(s: &HandSample) -> Option<f64> {
    s.object.map(|o| v3::dist(s.hand, o))
}

/// Whether a movement from `a` to `b` is a reach under `p`.
pub(crate) fn reach_criteria(a: &HandSample, b: &HandSample, p: &SegmentParams) -> bool {
    match (distance(a), distance(b)) {
        (Some(da), Some(db)) => {
            b.t_s - a.t_s >= p.min_duration_s && da >= p.min_start_distance_m && db <= p.max_end_ratio * da
        }
        _ => false,
    }
}

/// Detects all movements of a recording and flags the reaches (see the module docs).
///
/// Cut a reach with `traj.slice(m.start, m.end)`; the online recogniser processes exactly the same
/// samples.
pub fn segment_reaches(traj: &Trajectory, params: &SegmentParams) -> Result<Vec<Movement>, TrajectoryError> {
    params.validate()?;
    let samples = hand_samples(traj, &params.hand)?;
    let mut det = ReachDetector::new(params);
    let mut out = Vec::new();
    let mut onset = None;
    let mut handle = |events: Vec<DetectorEvent>, det: &ReachDetector, out: &mut Vec<Movement>| {
        for e in events {
            match e {
                DetectorEvent::Onset { index } => onset = Some(index),
                DetectorEvent::End { index, truncated } => {
                    if let Some(start) = onset.take() {
                        let (a, b) = (&samples[start], &samples[index]);
                        out.push(Movement {
                            start,
                            end: index,
                            t_start_s: a.t_s,
                            t_end_s: b.t_s,
                            d_start_m: distance(a),
                            d_end_m: distance(b),
                            peak_speed_mps: det.peak_speed(),
                            truncated,
                            is_reach: reach_criteria(a, b, params),
                        });
                    }
                }
                DetectorEvent::Decided { .. } => {}
            }
        }
    };
    for (i, s) in samples.iter().enumerate() {
        let ev = det.push(i, s.t_s, s.hand);
        handle(ev, &det, &mut out);
    }
    let ev = det.finish();
    handle(ev, &det, &mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Rest, a smooth 0.3 m reach from `t0` lasting `dur`, rest, return, rest; with a 10 Hz tremor.
    fn recording(t0: f64, dur: f64, tremor_m: f64) -> Trajectory {
        let rate = 240.0;
        let mut t = Trajectory { object: Some([0.35, 0.0, 0.0]), roles: BTreeMap::new(), t_s: Vec::new() };
        let mj = |u: f64| {
            let u = u.clamp(0.0, 1.0);
            u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        };
        let back = t0 + dur + 1.0;
        for k in 0..(rate * (back + dur + 1.0)) as usize {
            let time = k as f64 / rate;
            let x = 0.3 * (mj((time - t0) / dur) - mj((time - back) / dur));
            let w = 2.0 * std::f64::consts::PI * 10.0 * time;
            let p = [x + tremor_m * w.sin(), tremor_m * (1.1 * w).cos(), 0.0];
            t.t_s.push(time);
            t.roles.entry("index".into()).or_default().push(p);
        }
        t
    }

    #[test]
    fn finds_the_reach_and_rejects_the_return() {
        let t = recording(1.0, 1.0, 0.0005);
        let m = segment_reaches(&t, &SegmentParams::default()).expect("segments");
        assert_eq!(m.len(), 2, "{m:?}");
        assert!(m[0].is_reach && !m[1].is_reach);
        // min-jerk speed reaches 0.03 m/s at ≈ 4 % of the duration: onset within 80 ms of truth
        assert!((m[0].t_start_s - 1.0).abs() < 0.08, "{:?}", m[0]);
        assert!((m[0].t_end_s - 2.0).abs() < 0.08, "{:?}", m[0]);
        assert!(m[0].peak_speed_mps > 0.4 && !m[0].truncated);
    }

    #[test]
    fn rest_only_and_truncated() {
        let t = recording(100.0, 1.0, 0.0005).slice(0, 2000);
        assert!(segment_reaches(&t, &SegmentParams::default()).expect("ok").is_empty());
        let t = recording(1.0, 1.0, 0.0).slice(0, 359);
        let m = segment_reaches(&t, &SegmentParams::default()).expect("ok");
        assert_eq!(m.len(), 1);
        assert!(m[0].truncated && m[0].end == 359);
    }

    #[test]
    fn short_twitch_is_not_a_reach() {
        let t = recording(1.0, 0.15, 0.0);
        let m = segment_reaches(&t, &SegmentParams::default()).expect("ok");
        assert!(m.iter().all(|x| !x.is_reach || x.t_end_s - x.t_start_s >= 0.25));
    }

    #[test]
    fn degenerate_input_errors() {
        let p = SegmentParams::default();
        assert_eq!(segment_reaches(&Trajectory::default(), &p), Err(TrajectoryError::Empty));
        let mut t = recording(1.0, 1.0, 0.0).slice(0, 10);
        if let Some(v) = t.roles.get_mut("index") {
            v[3][0] = f64::INFINITY;
        }
        assert!(matches!(segment_reaches(&t, &p), Err(TrajectoryError::NonFinite { index: 3, .. })));
        let bad = SegmentParams { onset_speed_mps: 0.01, ..p };
        assert!(matches!(
            segment_reaches(&recording(1.0, 1.0, 0.0), &bad),
            Err(TrajectoryError::InvalidParam(_))
        ));
    }
}
