//! `posture`: classifies every N-th camera frame (`sensor_msgs/msg/CompressedImage`) of each
//! session with a stored posture model (`workflows::posture::recognize_session`, the same as
//! `graspdb recognize posture`) and stores, per session, the class and probability of every
//! classified frame and a summary per camera topic (class counts, runs of the same class over
//! time), and writes the per-frame results as a derived channel (`graspdb_msgs/msg/PostureResult`
//! on `/posture/<camera topic>`) into `derived/<session>/posture-job<ID>.mcap`, registered in
//! the catalog's `derived_files` (a re-run of the job rewrites its own file).
//!
//! Parameters: `{"model": ID, "every": N (default 1), "topics": [..] (default: every camera
//! stream of the session), "skin_model": ID (default: the model's, else the newest)}`.

use serde::Deserialize;
use serde_json::{json, Value};

use super::{damaged, JobContext, ParamsKind};
use crate::catalog::Session;
use crate::error_chain;
use crate::workflows::posture::{
    camera_topics, load_posture, recognize_session, require_frames, skin_for, write_posture_channel,
    DerivedBy, RecognizeOptions, IMAGE_TYPE,
};

/// The `posture` job kind.
pub struct Posture;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    model: i64,
    #[serde(default)]
    every: Option<usize>,
    #[serde(default)]
    topics: Option<Vec<String>>,
    #[serde(default)]
    skin_model: Option<i64>,
}

/// Most camera topics one job may name, and the longest name.
const MAX_TOPICS: usize = 64;
const MAX_TOPIC_LEN: usize = 256;

impl ParamsKind for Posture {
    type Params = Params;
    const NAME: &'static str = "posture";
    const DESCRIPTION: &'static str = "classify every N-th camera frame of each session with a posture model (params: model, every?, topics?, skin_model?); class per frame, counts and class over time per topic";
    const EXPECTED: &'static str = "{\"model\": ID, \"every\"?: N, \"topics\"?: [..], \"skin_model\"?: ID}";

    fn check(p: &Params) -> Result<(), String> {
        if p.every == Some(0) {
            return Err("posture parameters: every must be at least 1".into());
        }
        if p.topics.as_ref().is_some_and(|t| t.iter().any(|s| s.is_empty())) {
            return Err("posture parameters: empty topic name".into());
        }
        if p.topics
            .as_ref()
            .is_some_and(|t| t.len() > MAX_TOPICS || t.iter().any(|s| s.len() > MAX_TOPIC_LEN))
        {
            return Err(format!(
                "posture parameters: at most {MAX_TOPICS} topics of at most {MAX_TOPIC_LEN} bytes each"
            ));
        }
        Ok(())
    }

    fn run_finished(&self, ctx: &JobContext<'_>, session: &Session, p: Params) -> Result<Value, String> {
        let stored = load_posture(ctx.catalog, p.model).map_err(|e| error_chain(&e))?;
        let skin = skin_for(ctx.catalog, &stored, p.skin_model).map_err(|e| error_chain(&e))?;
        let skin_id = skin.as_ref().map(|s| s.0);
        let model = stored.model;
        let topics = match &p.topics {
            Some(t) if !t.is_empty() => t.clone(),
            _ => camera_topics(ctx.catalog, &session.id).map_err(|e| error_chain(&e))?,
        };
        if topics.is_empty() {
            return Err(format!("the session has no camera channel ({IMAGE_TYPE})"));
        }
        let path = ctx.data.resolve(&session.mcap_path);
        let every = p.every.unwrap_or(1);
        let segmentation = stored.input.segmentation;
        let scene =
            crate::workflows::posture::session_scene(ctx.catalog, &session.id, &path, &topics, &stored.input)
                .map_err(|e| error_chain(&e))?;
        let opts = RecognizeOptions { every, overlay_dir: None, segmentation, scene };
        let r = recognize_session(&path, &topics, &model, skin.as_ref().map(|s| &s.1), &opts)
            .map_err(|e| error_chain(&e))?;
        if let Some(d) = &r.damage {
            return Err(damaged(d));
        }
        require_frames(&r, &topics).map_err(|e| error_chain(&e))?;
        let by = DerivedBy { job_id: Some(ctx.job.id), model_id: p.model, skin_model_id: skin_id };
        let name = format!("posture-job{}", ctx.job.id);
        let derived =
            write_posture_channel(ctx.data, ctx.catalog, &session.id, &name, by, &model.class_names, &r)
                .map_err(|e| format!("cannot write the derived posture channel: {}", error_chain(&e)))?;
        let classified: usize = r.topics.iter().map(|t| t.frames_classified).sum();
        let failed: usize = r.topics.iter().map(|t| t.frames_failed).sum();
        let in_file: usize = r.topics.iter().map(|t| t.frames_in_file).sum();
        let frames: Vec<Value> = r
            .frames
            .iter()
            .map(|f| {
                json!({
                    "topic": f.topic,
                    "sequence": f.sequence,
                    "log_time_ns": f.log_time_ns,
                    "class": f.class,
                    "probability": f.probability,
                    "error": f.error,
                })
            })
            .collect();
        Ok(json!({
            "session": session.id,
            "ok": true,
            "model": p.model,
            "skin_model": skin_id,
            "segmentation": opts.segmentation,
            "scene": r.scene,
            "every": every,
            "frames_in_file": in_file,
            "frames_classified": classified,
            "frames_failed": failed,
            "topics": r.topics,
            "frames": frames,
            "derived": crate::workflows::posture::derived_json(&derived, &r),
        }))
    }
}
