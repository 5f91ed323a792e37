//! `trajectory`: the reach-to-grasp recogniser over each session's `/tf`
//! (`workflows::trajectory`, the same as `graspdb recognize trajectory`): per reach the
//! posterior after each of the 8 parts, the decision (when a class passed the threshold) and
//! the final class; per session the counts of decisions and final classes.
//!
//! Parameters: `{"model": ID, "threshold": p (default 0.7, in (0, 1])}`.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Value};

use super::{JobContext, JobKind};
use crate::catalog::{Session, SessionState};
use crate::recognition::trajectory::ClassifyParams;
use crate::workflows::error_chain;
use crate::workflows::trajectory::{classify_reaches, load_model, read_reaches, segment_params};

/// The `trajectory` job kind.
pub struct TrajectoryJob;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    model: i64,
    #[serde(default)]
    threshold: Option<f64>,
}

fn parse(params: &Value) -> Result<Params, String> {
    let p: Params = serde_json::from_value(params.clone()).map_err(|e| {
        format!(
            "trajectory parameters: {} (expected {{\"model\": ID, \"threshold\"?: p}})",
            crate::input::short_message(&e.to_string())
        )
    })?;
    if let Some(t) = p.threshold {
        if !(t.is_finite() && t > 0.0 && t <= 1.0) {
            return Err("trajectory parameters: threshold must be in (0, 1]".into());
        }
    }
    Ok(p)
}

impl JobKind for TrajectoryJob {
    fn name(&self) -> &'static str {
        "trajectory"
    }

    fn description(&self) -> &'static str {
        "recognise the grasp of every reach in each session's /tf with a trajectory model (params: model, threshold?); posterior per part, decision, final class"
    }

    fn check_params(&self, params: &Value) -> Result<(), String> {
        parse(params).map(|_| ())
    }

    fn run(&self, ctx: &JobContext<'_>, session: &Session) -> Result<Value, String> {
        if session.state == SessionState::Recording {
            return Err("the session is still recording".into());
        }
        let p = parse(ctx.params)?;
        let model = load_model(ctx.catalog, p.model).map_err(|e| error_chain(&e))?;
        let mut params = ClassifyParams::default();
        if let Some(t) = p.threshold {
            params.decision_threshold = t;
        }
        let (reaches, damage) =
            read_reaches(ctx.data, session, &segment_params(&model)).map_err(|e| error_chain(&e))?;
        if let Some(d) = damage {
            return Err(format!("the session file is damaged ({d}); recover or verify it first"));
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
