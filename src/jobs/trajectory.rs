//! `trajectory`: the reach-to-grasp recogniser over each session's `/tf`
//! (`workflows::trajectory`, the same as `graspdb recognize trajectory`): per reach the
//! posterior after each of the 8 parts, the decision (when a class passed the threshold) and
//! the final class; per session the counts of decisions and final classes.
//!
//! Parameters: `{"model": ID, "threshold": p (default 0.7, in (0, 1])}`.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Value};

use super::{damaged, JobContext, ParamsKind};
use crate::catalog::Session;
use crate::error_chain;
use crate::recognition::trajectory::ClassifyParams;
use crate::workflows::trajectory::{classify_reaches, load_model, read_reaches, segment_params};

/// The `trajectory` job kind.
pub struct TrajectoryJob;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    model: i64,
    #[serde(default)]
    threshold: Option<f64>,
}

impl ParamsKind for TrajectoryJob {
    type Params = Params;
    const NAME: &'static str = "trajectory";
    const DESCRIPTION: &'static str = "recognise the grasp of every reach in each session's /tf with a trajectory model (params: model, threshold?); posterior per part, decision, final class";
    const EXPECTED: &'static str = "{\"model\": ID, \"threshold\"?: p}";

    fn check(p: &Params) -> Result<(), String> {
        match p.threshold {
            Some(t) if !(t.is_finite() && t > 0.0 && t <= 1.0) => {
                Err("trajectory parameters: threshold must be in (0, 1]".into())
            }
            _ => Ok(()),
        }
    }

    fn run_finished(&self, ctx: &JobContext<'_>, session: &Session, p: Params) -> Result<Value, String> {
        let model = load_model(ctx.catalog, p.model).map_err(|e| error_chain(&e))?;
        let mut params = ClassifyParams::default();
        if let Some(t) = p.threshold {
            params.decision_threshold = t;
        }
        let (reaches, damage) =
            read_reaches(ctx.data, session, &segment_params(&model)).map_err(|e| error_chain(&e))?;
        if let Some(d) = damage {
            return Err(damaged(&d));
        }
        let results =
            classify_reaches(&session.id, &reaches, &model, &params).map_err(|e| error_chain(&e))?;
        let mut decisions: BTreeMap<String, usize> = BTreeMap::new();
        let mut finals: BTreeMap<String, usize> = BTreeMap::new();
        for r in &results {
            *decisions.entry(r.decision.clone().unwrap_or_else(|| "none".into())).or_default() += 1;
            *finals.entry(r.final_class.clone()).or_default() += 1;
        }
        Ok(json!({
            "session": session.id,
            "ok": true,
            "model": p.model,
            "threshold": params.decision_threshold,
            "classes": model.classes,
            "reaches": results.len(),
            "decisions": decisions,
            "final_classes": finals,
            "results": results,
        }))
    }
}
