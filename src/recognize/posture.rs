//! Hand postures over a session file: every N-th `sensor_msgs/msg/CompressedImage` frame of
//! the camera topics through a posture model, per-frame classes and per-topic summaries (counts
//! and runs of the same class over time). Used by `graspdb recognize posture` and the `posture`
//! job kind; the models come from the catalog.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::archive::read_messages;
use crate::catalog::Catalog;
use crate::datasets::images;
use crate::encoding::CompressedImage;
use crate::recognition::posture::draw::{draw_frame_result, DrawStyle};
use crate::recognition::posture::skin::GaussianSkinModel;
use crate::recognition::posture::{PostureModel, RgbImage};

/// Catalog kind of skin models.
pub const SKIN_KIND: &str = "skin";
/// Catalog kind of posture models.
pub const POSTURE_KIND: &str = "posture";
/// ROS type of camera frames.
pub const IMAGE_TYPE: &str = "sensor_msgs/msg/CompressedImage";

/// A skin model from the catalog: `id`, or the newest one.
pub fn load_skin(catalog: &Catalog, id: Option<i64>) -> anyhow::Result<(i64, GaussianSkinModel)> {
    let id = match id {
        Some(id) => id,
        None => catalog
            .list_models(Some(SKIN_KIND))?
            .first()
            .map(|m| m.id)
            .context("no skin model in the catalog: train one with `graspdb train skin`")?,
    };
    let row = catalog.model_of_kind(id, SKIN_KIND)?;
    let m = serde_json::from_value(row.data).with_context(|| format!("skin model {id} does not parse"))?;
    Ok((id, m))
}

/// The parts of a stored posture model recognition needs (the catalog row holds more: how the
/// training images were turned into masks).
#[derive(Debug, Clone, Deserialize)]
struct StoredView {
    input: InputView,
    model: PostureModel,
}

#[derive(Debug, Clone, Deserialize)]
struct InputView {
    skin_model: Option<i64>,
}

/// A posture model from the catalog and the skin model it was trained with (if any).
pub fn load_posture(catalog: &Catalog, id: i64) -> anyhow::Result<(PostureModel, Option<i64>)> {
    let row = catalog.model_of_kind(id, POSTURE_KIND)?;
    let v: StoredView =
        serde_json::from_value(row.data).with_context(|| format!("posture model {id} does not parse"))?;
    Ok((v.model, v.input.skin_model))
}

/// The camera topics (`sensor_msgs/msg/CompressedImage` streams) of a session in the catalog.
pub fn camera_topics(catalog: &Catalog, session_id: &str) -> anyhow::Result<Vec<String>> {
    Ok(catalog
        .session_streams(session_id)?
        .into_iter()
        .filter(|s| s.message_type == IMAGE_TYPE)
        .map(|s| s.topic)
        .collect())
}

/// Fails when `r` holds no camera frame at all (wrong topics, or a session without cameras).
pub fn require_frames(r: &SessionRecognition, topics: &[String]) -> anyhow::Result<()> {
    if r.topics.iter().all(|t| t.frames_in_file == 0) {
        if topics.is_empty() {
            bail!("no camera frames ({IMAGE_TYPE}) in {}", r.file);
        }
        bail!("no camera frames ({IMAGE_TYPE}) on {} in {}", topics.join(", "), r.file);
    }
    Ok(())
}

/// Options of [`recognize_session`].
#[derive(Debug, Clone)]
pub struct RecognizeOptions {
    /// Classify every N-th frame per topic (≥ 1).
    pub every: usize,
    /// Overlay PNGs of the classified frames go here.
    pub overlay_dir: Option<PathBuf>,
}

/// One classified (or failed) frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameRecognition {
    pub topic: String,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub class: Option<String>,
    pub probability: Option<f64>,
    pub orientation_deg: Option<f64>,
    /// Why no class (no hand, undecodable image).
    pub error: Option<String>,
    pub overlay: Option<String>,
}

/// A run of consecutive frames with the same class.
#[derive(Debug, Clone, Serialize)]
pub struct ClassSegment {
    pub class: Option<String>,
    pub start_ns: u64,
    pub end_ns: u64,
    pub frames: usize,
    pub mean_probability: f64,
}

/// Per-topic summary.
#[derive(Debug, Clone, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub frames_in_file: usize,
    pub frames_classified: usize,
    pub frames_failed: usize,
    pub class_counts: BTreeMap<String, usize>,
    pub segments: Vec<ClassSegment>,
}

/// Result of [`recognize_session`].
#[derive(Debug, Clone, Serialize)]
pub struct SessionRecognition {
    pub file: String,
    pub damage: Option<String>,
    pub topics: Vec<TopicSummary>,
    pub frames: Vec<FrameRecognition>,
}

/// Classifies the camera frames of a session file (`topics`: `sensor_msgs/msg/CompressedImage`
/// topics; empty = every such topic in the file).
pub fn recognize_session(
    path: &Path,
    topics: &[String],
    model: &PostureModel,
    skin: &GaussianSkinModel,
    opts: &RecognizeOptions,
) -> anyhow::Result<SessionRecognition> {
    let want: Vec<&str> = topics.iter().map(|s| s.as_str()).collect();
    let (msgs, damage) = read_messages(path, if want.is_empty() { None } else { Some(&want) })
        .with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(dir) = &opts.overlay_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let every = opts.every.max(1);
    let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
    let mut frames = Vec::new();
    let style = DrawStyle::default();
    for m in msgs.iter().filter(|m| m.schema_name == IMAGE_TYPE) {
        let k = per_topic.entry(m.topic.clone()).or_default();
        *k += 1;
        if !(*k - 1).is_multiple_of(every) {
            continue;
        }
        let mut fr = FrameRecognition {
            topic: m.topic.clone(),
            sequence: m.sequence,
            log_time_ns: m.log_time_ns,
            class: None,
            probability: None,
            orientation_deg: None,
            error: None,
            overlay: None,
        };
        match decode_frame(&m.data) {
            Err(e) => fr.error = Some(e),
            Ok(rgb) => match model.predict_frame(&rgb, skin) {
                Err(e) => fr.error = Some(e.to_string()),
                Ok(r) => {
                    fr.class = Some(r.prediction.class_name.clone());
                    fr.probability = r.prediction.probabilities.get(r.prediction.class).copied();
                    fr.orientation_deg = Some(r.prediction.orientation.angle_deg);
                    if let Some(dir) = &opts.overlay_dir {
                        let img = draw_frame_result(&rgb, &r, &style);
                        let name: String = m
                            .topic
                            .trim_matches('/')
                            .chars()
                            .map(|c| if c.is_alphanumeric() { c } else { '_' })
                            .collect();
                        let p = dir.join(format!("{name}_{:08}.png", m.sequence));
                        images::save_png(&img, &p)?;
                        fr.overlay = Some(p.display().to_string());
                    }
                }
            },
        }
        frames.push(fr);
    }
    let mut summaries = Vec::new();
    for (topic, &n) in &per_topic {
        let mine: Vec<&FrameRecognition> = frames.iter().filter(|f| &f.topic == topic).collect();
        let mut class_counts = BTreeMap::new();
        let mut segments: Vec<ClassSegment> = Vec::new();
        for f in &mine {
            if let Some(c) = &f.class {
                *class_counts.entry(c.clone()).or_insert(0) += 1;
            }
            match segments.last_mut() {
                Some(s) if s.class == f.class => {
                    s.end_ns = f.log_time_ns;
                    s.mean_probability += f.probability.unwrap_or(0.0);
                    s.frames += 1;
                }
                _ => segments.push(ClassSegment {
                    class: f.class.clone(),
                    start_ns: f.log_time_ns,
                    end_ns: f.log_time_ns,
                    frames: 1,
                    mean_probability: f.probability.unwrap_or(0.0),
                }),
            }
        }
        for s in &mut segments {
            s.mean_probability /= s.frames as f64;
        }
        let classified = mine.iter().filter(|f| f.class.is_some()).count();
        summaries.push(TopicSummary {
            topic: topic.clone(),
            frames_in_file: n,
            frames_classified: classified,
            frames_failed: mine.len() - classified,
            class_counts,
            segments,
        });
    }
    Ok(SessionRecognition { file: path.display().to_string(), damage, topics: summaries, frames })
}

pub fn decode_frame(cdr: &[u8]) -> Result<RgbImage, String> {
    let msg = CompressedImage::decode(cdr).map_err(|e| format!("CompressedImage does not decode: {e}"))?;
    let img = image::load_from_memory(&msg.data)
        .map_err(|e| format!("{} image does not decode: {e}", msg.format))?;
    let im = img.to_rgb8();
    Ok(RgbImage { width: im.width() as usize, height: im.height() as usize, data: im.into_raw() })
}
