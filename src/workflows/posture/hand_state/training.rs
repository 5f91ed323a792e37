//! `graspdb train hand-state`: an open/closed posture model from sessions labelled by their
//! hand truth.

use std::collections::BTreeMap;

use serde::Serialize;

use super::session::{for_each_segmented, prepare};
use super::{HandStateError, HandStateOptions, Result, SceneSettings, CLASSES};
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::public_data::images::Foreground;
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::{Mask, PostureModel, PostureParams};
use crate::workflows::posture::{save_posture, InputMode, StoredPostureModel};

/// What a training run used.
#[derive(Debug, Clone, Serialize)]
pub struct HandStateTraining {
    /// The model's id (`model`, as `train posture --json` says it).
    #[serde(rename = "model")]
    pub model_id: i64,
    pub name: String,
    pub sessions: Vec<TrainingSession>,
    pub samples: BTreeMap<String, usize>,
    pub failed_segmentations: usize,
    pub summary: crate::recognition::posture::classify::TrainingSummary,
}

/// One training session's share.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingSession {
    pub session: String,
    pub guide: String,
    pub frames_in_view: usize,
    pub samples: usize,
}

/// Trains an open/closed posture model on `sessions` labelled by their hand truth and stores it
/// (kind `posture`, classes `open`, `closed`).
pub fn train(
    data: &DataDir,
    catalog: &Catalog,
    sessions: &[String],
    name: &str,
    params: PostureParams,
    opts: &HandStateOptions,
) -> Result<HandStateTraining> {
    let mut masks: Vec<Mask> = Vec::new();
    let mut labels: Vec<usize> = Vec::new();
    let mut failed = 0;
    let mut per_session = Vec::new();
    for session in sessions {
        let p = prepare(data, catalog, session, opts)?;
        let (mut in_view, mut samples) = (0, 0);
        for_each_segmented(&p, opts, |s| {
            if !s.truth.in_view {
                return Ok(());
            }
            in_view += 1;
            match s.region {
                Ok(r) => {
                    masks.push(r.mask);
                    labels.push(usize::from(!s.truth.open));
                    samples += 1;
                }
                Err(_) => failed += 1,
            }
            Ok(())
        })?;
        per_session.push(TrainingSession {
            session: session.clone(),
            guide: p.guide.describe(),
            frames_in_view: in_view,
            samples,
        });
    }
    if masks.is_empty() {
        return Err(HandStateError::NoSamples { sessions: sessions.len() });
    }
    let names: Vec<String> = CLASSES.iter().map(|c| c.to_string()).collect();
    let (model, summary) =
        PostureModel::train(&masks, &labels, names, params.clone()).map_err(HandStateError::Training)?;
    let mut counts = BTreeMap::new();
    for &l in &labels {
        *counts.entry(CLASSES[l].to_string()).or_insert(0) += 1;
    }
    let input = InputMode {
        silhouette: false,
        threshold: 0,
        foreground: Foreground::Light,
        skin_model: None,
        segmentation: Segmentation::Scene,
        scene: Some(SceneSettings::of(opts)),
    };
    let training = serde_json::json!({
        "input": "hand_state",
        "sessions": sessions,
        "samples": counts,
        "options": opts,
        "summary": summary,
    });
    let model_id = save_posture(catalog, name, &params, &StoredPostureModel::new(input, model), &training)?;
    Ok(HandStateTraining {
        model_id,
        name: name.to_string(),
        sessions: per_session,
        samples: counts,
        failed_segmentations: failed,
        summary,
    })
}
