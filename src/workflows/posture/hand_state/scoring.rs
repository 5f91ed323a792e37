//! Scores of open/closed frames against the truth, the glove's agreement, and a recognition's
//! classes scored against the emulator's hand truth.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::session::{device_of, scan};
use super::{Result, CLASSES};

/// Correct of scored frames; a frame whose segmentation or shape failed counts as wrong.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Score {
    pub frames: usize,
    pub correct: usize,
    pub failed: usize,
    pub accuracy: f64,
}

impl Score {
    pub(super) fn add(&mut self, correct: Option<bool>) {
        self.frames += 1;
        match correct {
            Some(true) => self.correct += 1,
            Some(false) => {}
            None => self.failed += 1,
        }
    }

    pub(super) fn finish(&mut self) {
        self.accuracy = if self.frames == 0 { 0.0 } else { self.correct as f64 / self.frames as f64 };
    }
}

/// Scores of one segmentation, overall and split.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Scores {
    pub all: Score,
    pub top: Score,
    pub side: Score,
    pub per_camera: BTreeMap<String, Score>,
    /// `[truth][predicted]`, open = 0, closed = 1 (failed frames left out).
    pub confusion: [[usize; 2]; 2],
}

impl Scores {
    pub(super) fn add(&mut self, device: &str, approach: &str, truth: usize, predicted: Option<usize>) {
        let correct = predicted.map(|p| p == truth);
        self.all.add(correct);
        match approach {
            "top" => self.top.add(correct),
            "side" => self.side.add(correct),
            _ => {}
        }
        self.per_camera.entry(device.to_string()).or_default().add(correct);
        if let Some(p) = predicted {
            self.confusion[truth][p] += 1;
        }
    }

    pub(super) fn finish(&mut self) {
        for s in
            [&mut self.all, &mut self.top, &mut self.side].into_iter().chain(self.per_camera.values_mut())
        {
            s.finish();
        }
    }
}

/// The predicted class against the glove's.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GloveAgreement {
    pub threshold: f64,
    /// Frames with a glove sample within 50 ms.
    pub frames: usize,
    /// Share of those whose predicted class (a failed frame: no class) is the glove's.
    pub predicted: f64,
    /// Share of those whose true class is the glove's (how far the glove is a reference).
    pub truth: f64,
}

/// One scored frame.
#[derive(Debug, Clone, Serialize)]
pub struct FramePoint {
    pub camera: String,
    pub sequence: u32,
    pub stamp_ns: u64,
    pub approach: String,
    pub truth: String,
    pub predicted: Option<String>,
    pub baseline: Option<String>,
    pub glove: Option<String>,
}

/// The glove's mean flexure nearest `stamp_ns`, within 50 ms.
pub(super) fn glove_at(glove: &[(u64, f64)], stamp_ns: u64) -> Option<f64> {
    let k = glove.partition_point(|g| g.0 < stamp_ns);
    let near = [k.checked_sub(1), Some(k)]
        .into_iter()
        .flatten()
        .filter_map(|i| glove.get(i))
        .min_by_key(|g| g.0.abs_diff(stamp_ns))?;
    (near.0.abs_diff(stamp_ns) <= 50_000_000).then_some(near.1)
}

/// A recognition's open/closed classes against the emulator's hand truth and the glove.
#[derive(Debug, Clone, Serialize)]
pub struct RecognitionTruth {
    /// Recognised frames with a truth, the hand in view.
    pub frames_in_view: usize,
    pub frames_out_of_view: usize,
    /// Recognised frames without a truth (a stamp the truth channel lacks).
    pub frames_without_truth: usize,
    pub scores: Scores,
    pub glove: GloveAgreement,
    #[serde(skip)]
    pub timeline: Vec<FramePoint>,
}

/// Scores recognition `r` of the session file `path` against its hand truth: `None` when the
/// model's classes are not `open`/`closed` or the file has no truth (a real camera).
pub fn score_recognition(
    path: &Path,
    classes: &[String],
    r: &crate::workflows::posture::SessionRecognition,
    glove_threshold: f64,
) -> Result<Option<RecognitionTruth>> {
    if classes.len() != 2 || CLASSES.iter().any(|c| !classes.iter().any(|n| n == c)) {
        return Ok(None);
    }
    let scan = scan(path)?;
    if scan.truth.is_empty() {
        return Ok(None);
    }
    let mut out = RecognitionTruth {
        frames_in_view: 0,
        frames_out_of_view: 0,
        frames_without_truth: 0,
        scores: Scores::default(),
        glove: GloveAgreement { threshold: glove_threshold, ..GloveAgreement::default() },
        timeline: Vec::new(),
    };
    let (mut agree_pred, mut agree_truth) = (0usize, 0usize);
    for f in &r.frames {
        let device = device_of(&f.topic);
        let Some(t) = scan.truth.get(device).and_then(|t| t.get(&f.stamp_ns)) else {
            out.frames_without_truth += 1;
            continue;
        };
        if !t.in_view {
            out.frames_out_of_view += 1;
            continue;
        }
        out.frames_in_view += 1;
        let truth = usize::from(!t.open);
        let predicted = f.class.as_deref().and_then(|c| CLASSES.iter().position(|k| *k == c));
        out.scores.add(device, &t.approach, truth, predicted);
        let glove_class = glove_at(&scan.glove, f.stamp_ns).map(|m| usize::from(m > glove_threshold));
        if let Some(g) = glove_class {
            out.glove.frames += 1;
            agree_pred += usize::from(predicted == Some(g));
            agree_truth += usize::from(truth == g);
        }
        let name = |c: Option<usize>| c.map(|c| CLASSES[c].to_string());
        out.timeline.push(FramePoint {
            camera: device.to_string(),
            sequence: f.sequence,
            stamp_ns: f.stamp_ns,
            approach: t.approach.clone(),
            truth: CLASSES[truth].to_string(),
            predicted: name(predicted),
            baseline: None,
            glove: name(glove_class),
        });
    }
    out.scores.finish();
    if out.glove.frames > 0 {
        out.glove.predicted = agree_pred as f64 / out.glove.frames as f64;
        out.glove.truth = agree_truth as f64 / out.glove.frames as f64;
    }
    Ok(Some(out))
}
