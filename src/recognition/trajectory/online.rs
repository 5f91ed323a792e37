//! Online recognition: samples in one at a time, a posterior out after every completed part.
//!
//! The recogniser runs the causal [`ReachDetector`] on the hand point. At a movement onset that
//! starts far enough from the object ([`SegmentParams::min_start_distance_m`]) it starts a
//! [`FeatureExtractor`] at the onset sample (kept in a bounded look-back buffer) and feeds it
//! every sample as soon as the detector has decided it, i.e. with the detector's delay of half a
//! speed window (50 ms by default). Each completed part updates the posterior with
//! [`Model::update`]; at the movement's end the remaining parts are completed and the final
//! [`Classification`] is reported, flagged `accepted` when the movement meets the reach criteria.
//! For the same samples this gives exactly what [`segment_reaches`](crate::trajectory::segment_reaches)
//! followed by [`classify`](crate::trajectory::classify) gives (tested).

use crate::trajectory::features::{FeatureExtractor, PartCounts};
use crate::trajectory::model::{argmax, summarise, Classification, ClassifyParams, Decision, Model};
use crate::trajectory::normalize::{hand_sample, HandSample};
use crate::trajectory::segment::{reach_criteria, DetectorEvent, ReachDetector, SegmentParams};
use crate::trajectory::v3;
use crate::trajectory::TrajectoryError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// What the online recogniser reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum OnlineEvent {
    /// A reach started at sample `start_index` (time `t_s`), initial distance `d0_m`.
    ReachStarted { start_index: usize, t_s: f64, d0_m: f64 },
    /// A movement started that is not treated as a reach (too close to the object, no object,
    /// or a degenerate frame).
    MovementIgnored { start_index: usize, t_s: f64, reason: String },
    /// Part `part` (1-based) completed at the sample at `t_s`; posterior over the model's classes.
    PartCompleted { part: usize, t_s: f64, posterior: Vec<f64>, decision: Option<Decision> },
    /// The reach ended at sample `end_index`; `accepted` when it meets the reach criteria.
    ReachEnded { end_index: usize, t_s: f64, accepted: bool, classification: Classification },
}

#[derive(Clone, Debug)]
struct Active {
    start: usize,
    extractor: FeatureExtractor,
    posterior: Vec<f64>,
    posteriors: Vec<Vec<f64>>,
    orientation: bool,
    decided: bool,
}

/// Live recogniser (see the module docs).
#[derive(Clone, Debug)]
pub struct OnlineRecogniser {
    model: Model,
    segment: SegmentParams,
    classify: ClassifyParams,
    detector: ReachDetector,
    buffer: VecDeque<(usize, HandSample)>,
    next_index: usize,
    fed: Option<usize>,
    active: Option<Active>,
    last_t: Option<f64>,
}

impl OnlineRecogniser {
    /// A recogniser for `model`; the hand point for the speed is the model's
    /// ([`crate::trajectory::FeatureParams::hand`]), whatever `segment.hand` says.
    pub fn new(
        model: Model,
        segment: SegmentParams,
        classify: ClassifyParams,
    ) -> Result<Self, TrajectoryError> {
        segment.validate()?;
        model.features.validate()?;
        if model.classes.is_empty() {
            return Err(TrajectoryError::NoTrainingData("the model has no class".into()));
        }
        let segment = SegmentParams { hand: model.features.hand.clone(), ..segment };
        Ok(OnlineRecogniser {
            detector: ReachDetector::new(&segment),
            model,
            segment,
            classify,
            buffer: VecDeque::new(),
            next_index: 0,
            fed: None,
            active: None,
            last_t: None,
        })
    }

    /// The model's class labels (order of the posteriors).
    pub fn classes(&self) -> &[String] {
        &self.model.classes
    }

    /// Feeds one sample (time, role → position). A non-finite value or a time not after the
    /// previous sample is an error and leaves the state unchanged.
    pub fn push(
        &mut self,
        t_s: f64,
        positions: &BTreeMap<String, [f64; 3]>,
    ) -> Result<Vec<OnlineEvent>, TrajectoryError> {
        let s = hand_sample(t_s, positions, &self.model.features.hand, None)?;
        if self.last_t.is_some_and(|l| t_s <= l) {
            return Err(TrajectoryError::TimeNotIncreasing { index: self.next_index });
        }
        self.last_t = Some(t_s);
        let index = self.next_index;
        self.next_index += 1;
        self.buffer.push_back((index, s.clone()));
        let det = self.detector.push(index, t_s, s.hand);
        let mut out = Vec::new();
        self.handle(det, &mut out);
        self.prune(t_s);
        Ok(out)
    }

    /// Ends the stream: closes an open reach at the last sample.
    pub fn finish(&mut self) -> Vec<OnlineEvent> {
        let det = self.detector.finish();
        let mut out = Vec::new();
        self.handle(det, &mut out);
        out
    }

    fn sample(&self, index: usize) -> Option<&HandSample> {
        let first = self.buffer.front()?.0;
        self.buffer.get(index.checked_sub(first)?).map(|(_, s)| s)
    }

    /// Drops samples older than the look-back that the current reach does not need (undecided
    /// samples are younger than half a speed window, which the look-back exceeds).
    fn prune(&mut self, now: f64) {
        let keep_from = self.active.as_ref().map(|a| a.start);
        while let Some((i, s)) = self.buffer.front() {
            if keep_from.is_some_and(|k| *i >= k) || now - s.t_s <= self.segment.max_lookback_s {
                break;
            }
            self.buffer.pop_front();
        }
    }

    fn handle(&mut self, events: Vec<DetectorEvent>, out: &mut Vec<OnlineEvent>) {
        for e in events {
            match e {
                DetectorEvent::Onset { index } => self.start(index, out),
                DetectorEvent::Decided { index } => self.feed_to(index, out),
                DetectorEvent::End { index, .. } => {
                    self.feed_to(index, out);
                    self.end(index, out);
                }
            }
        }
    }

    fn start(&mut self, index: usize, out: &mut Vec<OnlineEvent>) {
        self.active = None;
        let first_buffered = self.buffer.front().map_or(index, |b| b.0);
        let index = index.max(first_buffered);
        let Some(s) = self.sample(index).cloned() else { return };
        let ignore = |reason: &str| OnlineEvent::MovementIgnored {
            start_index: index,
            t_s: s.t_s,
            reason: reason.to_string(),
        };
        let Some(object) = s.object else {
            out.push(ignore("no object position"));
            return;
        };
        let d0 = v3::dist(s.hand, object);
        if d0 < self.segment.min_start_distance_m {
            out.push(ignore("starts too close to the object"));
            return;
        }
        match FeatureExtractor::new(&s, &self.model.features) {
            Ok(extractor) => {
                let orientation = self.classify.use_orientation && self.model.orientation_trained;
                self.active = Some(Active {
                    start: index,
                    extractor,
                    posterior: self.model.uniform_prior(),
                    posteriors: Vec::new(),
                    orientation,
                    decided: false,
                });
                self.fed = Some(index);
                out.push(OnlineEvent::ReachStarted { start_index: index, t_s: s.t_s, d0_m: d0 });
            }
            Err(e) => {
                out.push(ignore(&e.to_string()));
            }
        }
    }

    fn feed_to(&mut self, index: usize, out: &mut Vec<OnlineEvent>) {
        let Some(mut active) = self.active.take() else {
            self.fed = Some(index);
            return;
        };
        let from = self.fed.map_or(active.start + 1, |f| f + 1);
        for i in from..=index {
            let Some(s) = self.sample(i).cloned() else { continue };
            let done = active.extractor.push(&s);
            self.complete(&mut active, &done, s.t_s, out);
        }
        self.fed = Some(index.max(self.fed.unwrap_or(0)));
        self.active = Some(active);
    }

    fn complete(&self, a: &mut Active, parts: &[usize], t_s: f64, out: &mut Vec<OnlineEvent>) {
        for &k in parts {
            let features = a.extractor.features();
            let Some(counts) = features.parts.get(k).cloned() else { continue };
            // orientation is used only once the data have shown a usable plane, as in batch mode
            let orientation = a.orientation && features.orientation_available;
            out.push(self.update_part(a, &counts, k, orientation, t_s));
        }
    }

    /// Part `k` (0-based) completed with `counts`: the posterior updated, kept, and reported, with
    /// the decision when it is the first to reach the threshold.
    fn update_part(
        &self,
        a: &mut Active,
        counts: &PartCounts,
        k: usize,
        orientation: bool,
        t_s: f64,
    ) -> OnlineEvent {
        a.posterior = self.model.update(&a.posterior, counts, k, orientation, &self.classify);
        a.posteriors.push(a.posterior.clone());
        let g = argmax(&a.posterior);
        let decision = (!a.decided && a.posterior[g] >= self.classify.decision_threshold).then(|| {
            a.decided = true;
            Decision {
                class: g,
                label: self.model.classes[g].clone(),
                part: k + 1,
                probability: a.posterior[g],
            }
        });
        OnlineEvent::PartCompleted { part: k + 1, t_s, posterior: a.posterior.clone(), decision }
    }

    fn end(&mut self, index: usize, out: &mut Vec<OnlineEvent>) {
        let Some(mut active) = self.active.take() else { return };
        let t_s = self.sample(index).map_or(0.0, |s| s.t_s);
        let accepted = match (self.sample(active.start), self.sample(index)) {
            (Some(a), Some(b)) => reach_criteria(a, b, &self.segment),
            _ => false,
        };
        let extractor = active.extractor.clone();
        let (rest, features) = extractor.finish();
        // complete the remaining parts with the final counts
        for &k in &rest {
            let orientation = active.orientation && features.orientation_available;
            if let Some(counts) = features.parts.get(k) {
                out.push(self.update_part(&mut active, counts, k, orientation, t_s));
            }
        }
        let observed = features.parts.iter().map(|c| c.steps() > 0).collect();
        let orientation = active.orientation && features.orientation_available;
        let classification = summarise(&self.model, active.posteriors, observed, orientation, &self.classify);
        out.push(OnlineEvent::ReachEnded { end_index: index, t_s, accepted, classification });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::features::{extract_features, FeatureParams};
    use crate::trajectory::model::{classify, train, TrainParams};
    use crate::trajectory::segment::segment_reaches;
    use crate::trajectory::Trajectory;

    /// Rest, an arched reach (height `up`, lateral `lat`) to an object at (0.35, 0, 0.02), hold,
    /// return, rest; fingertips rolled by `roll_deg` during the reach; 10 Hz tremor.
    fn recording(up: f64, lat: f64, roll_deg: f64) -> Trajectory {
        let rate = 240.0;
        let mj = |u: f64| {
            let u = u.clamp(0.0, 1.0);
            u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        };
        let mut t = Trajectory::default();
        let (t0, dur, back) = (1.0, 1.1, 3.0);
        for k in 0..(rate * 5.5) as usize {
            let time = k as f64 / rate;
            let s = mj((time - t0) / dur) - mj((time - back) / dur);
            let bend = 4.0 * s * (1.0 - s);
            let w = 2.0 * std::f64::consts::PI * 10.0 * time;
            let c = [0.3 * s + 0.0003 * w.sin(), lat * bend, 0.02 + up * bend + 0.0003 * w.cos()];
            let roll = (roll_deg * s).to_radians();
            t.t_s.push(time);
            for (name, tip) in
                [("index", [0.0, 0.02, 0.0]), ("middle", [0.01, 0.0, 0.0]), ("ring", [0.0, -0.02, 0.0])]
            {
                let p = [c[0] + tip[0], c[1] + tip[1] * roll.cos(), c[2] + tip[1] * roll.sin()];
                t.roles.entry(name.into()).or_default().push(p);
            }
            t.roles.entry("object".into()).or_default().push([0.35, 0.0, 0.02]);
        }
        t
    }

    fn model() -> Model {
        let fp = FeatureParams::default();
        let cut = |t: &Trajectory| {
            let m = segment_reaches(t, &SegmentParams::default()).expect("segments");
            let r = m.iter().find(|m| m.is_reach).expect("a reach");
            extract_features(&t.slice(r.start, r.end), &fp).expect("features")
        };
        let top = [cut(&recording(0.1, 0.0, 0.0)), cut(&recording(0.12, 0.01, 10.0))];
        let side = [cut(&recording(0.04, -0.07, 75.0)), cut(&recording(0.05, -0.06, 80.0))];
        let ex: Vec<(&str, &_)> =
            top.iter().map(|f| ("top", f)).chain(side.iter().map(|f| ("side", f))).collect();
        train(&ex, &fp, &TrainParams::default()).expect("train")
    }

    #[test]
    fn online_matches_batch() {
        let m = model();
        let rec = recording(0.045, -0.065, 70.0);
        let cp = ClassifyParams::default();
        let mut online = OnlineRecogniser::new(m.clone(), SegmentParams::default(), cp.clone()).expect("new");
        let mut events = Vec::new();
        for i in 0..rec.len() {
            events.extend(online.push(rec.t_s[i], &rec.sample(i)).expect("push"));
        }
        events.extend(online.finish());
        let ended: Vec<&OnlineEvent> =
            events.iter().filter(|e| matches!(e, OnlineEvent::ReachEnded { .. })).collect();
        assert_eq!(ended.len(), 1, "{events:?}");
        let ignored = events.iter().filter(|e| matches!(e, OnlineEvent::MovementIgnored { .. })).count();
        assert_eq!(ignored, 1, "the return starts at the object");
        let parts = events.iter().filter(|e| matches!(e, OnlineEvent::PartCompleted { .. })).count();
        assert_eq!(parts, 8);
        let moves = segment_reaches(&rec, &SegmentParams::default()).expect("segments");
        let r = moves.iter().find(|m| m.is_reach).expect("reach");
        let batch = classify(&m, &extract_features(&rec.slice(r.start, r.end), &m.features).expect("f"), &cp)
            .expect("classify");
        let OnlineEvent::ReachEnded { classification, accepted, end_index, .. } = ended[0] else {
            unreachable!()
        };
        assert!(*accepted);
        assert_eq!(*end_index, r.end);
        assert_eq!(classification, &batch);
        assert_eq!(batch.final_label, "side");
        // the posterior after each part equals the batch posterior sequence
        let online_post: Vec<Vec<f64>> = events
            .iter()
            .filter_map(|e| match e {
                OnlineEvent::PartCompleted { posterior, .. } => Some(posterior.clone()),
                _ => None,
            })
            .collect();
        assert_eq!(online_post, batch.posteriors);
    }

    #[test]
    fn online_rejects_bad_samples_without_losing_state() {
        let m = model();
        let mut online =
            OnlineRecogniser::new(m, SegmentParams::default(), ClassifyParams::default()).expect("new");
        let rec = recording(0.1, 0.0, 0.0);
        assert!(online.push(rec.t_s[0], &rec.sample(0)).expect("ok").is_empty());
        let mut bad = rec.sample(1);
        bad.insert("index".into(), [f64::NAN, 0.0, 0.0]);
        assert!(matches!(online.push(rec.t_s[1], &bad), Err(TrajectoryError::NonFinite { .. })));
        assert!(matches!(
            online.push(rec.t_s[0], &rec.sample(1)),
            Err(TrajectoryError::TimeNotIncreasing { .. })
        ));
        assert!(online.push(rec.t_s[1], &rec.sample(1)).is_ok());
        assert_eq!(online.classes(), ["side".to_string(), "top".to_string()]);
    }
}
