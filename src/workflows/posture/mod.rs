//! Hand postures over a session file: every N-th `sensor_msgs/msg/CompressedImage` frame of
//! the camera topics through a posture model, per-frame classes and per-topic summaries (counts
//! and runs of the same class over time). Used by `graspdb recognize posture` and the `posture`
//! job kind; the models come from the catalog.

pub mod hand_state;
pub mod model;
pub mod shapes;
pub mod skin;
pub mod training;

pub use model::{InputMode, ModelFormatError, StoredPostureModel};

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::archive::derived::{
    derived_rel_path, write_derived, DerivedChannel, DerivedError, DerivedMessage, WrittenFile,
};
use crate::archive::read::{try_for_each_message, Message, ReadError};
use crate::catalog::NewDerivedFile;
use crate::catalog::{Catalog, CatalogError};
use crate::encoding::Message as _;
use crate::encoding::{CdrWriter, CompressedImage, Header, MessageType, PostureResult};
use crate::paths::DataDir;
use crate::public_data::{images, DatasetError};
use crate::recognition::posture::draw::{draw_frame_result, DrawStyle};
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::skin::GaussianSkinModel;
use crate::recognition::posture::{PostureModel, RgbPixels};

/// Catalog kind of skin models.
pub const SKIN_KIND: &str = crate::catalog::kinds::SKIN_MODEL;
/// Catalog kind of posture models.
pub const POSTURE_KIND: &str = crate::catalog::kinds::POSTURE_MODEL;
/// ROS type of camera frames.
pub const IMAGE_TYPE: &str = "sensor_msgs/msg/CompressedImage";

/// Errors of posture recognition over sessions and of the stored models. A catalog error
/// stays itself ([`PostureWorkflowError::Catalog`]: `NotFound` is a 404 or exit code 3).
#[derive(Debug, thiserror::Error)]
pub enum PostureWorkflowError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error("no skin model in the catalog: train one with `graspdb train skin`")]
    NoSkinModel,
    #[error("posture models are files beside the catalog, and this catalog is not on disk")]
    NoDataRoot,
    #[error(
        "this model segments by a session's own background (`scene`, from `train hand-state`), \
         which is read from the session first: give the recognition a `SessionScene`"
    )]
    SceneModel,
    #[error("the session's background for `scene` segmentation")]
    Scene(#[source] Box<hand_state::HandStateError>),
    #[error("skin model {id} does not parse")]
    SkinModel {
        id: i64,
        #[source]
        source: serde_json::Error,
    },
    #[error("posture model {id}")]
    PostureModel {
        id: i64,
        #[source]
        source: ModelFormatError,
    },
    /// A model that does not encode for storing.
    #[error(transparent)]
    Format(#[from] ModelFormatError),
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    #[error("no camera frames ({IMAGE_TYPE}) in {file}")]
    NoFrames { file: String },
    #[error("no camera frames ({IMAGE_TYPE}) on {topics} in {file}")]
    NoFramesOn { topics: String, file: String },
    #[error("cannot create {}", path.display())]
    CreateDir {
        #[source]
        source: std::io::Error,
        path: PathBuf,
    },
    #[error("cannot read {}", path.display())]
    Read {
        #[source]
        source: ReadError,
        path: PathBuf,
    },
    /// An overlay PNG that cannot be written.
    #[error(transparent)]
    Overlay(#[from] DatasetError),
    #[error(transparent)]
    Derived(#[from] DerivedError),
}

type Result<T, E = PostureWorkflowError> = std::result::Result<T, E>;

/// The skin model a recognition with `stored` uses: `id`, else the one it was trained with,
/// else the newest; `None` for a `scene` model, which needs none.
pub fn skin_for(
    catalog: &Catalog,
    stored: &StoredPostureModel,
    id: Option<i64>,
) -> Result<Option<(i64, GaussianSkinModel)>> {
    if stored.input.segmentation == Segmentation::Scene && id.is_none() {
        return Ok(None);
    }
    load_skin(catalog, id.or(stored.input.skin_model)).map(Some)
}

/// A skin model from the catalog: `id`, or the newest one.
pub fn load_skin(catalog: &Catalog, id: Option<i64>) -> Result<(i64, GaussianSkinModel)> {
    let id = match id {
        Some(id) => id,
        None => catalog
            .list_models(Some(SKIN_KIND))?
            .first()
            .map(|m| m.id)
            .ok_or(PostureWorkflowError::NoSkinModel)?,
    };
    let row = catalog.model_of_kind(id, SKIN_KIND)?;
    let m =
        serde_json::from_value(row.data).map_err(|source| PostureWorkflowError::SkinModel { id, source })?;
    Ok((id, m))
}

/// A posture model from the catalog (kind `posture`): its model file (checked against the
/// row's size and checksum), or, for rows of older builds, the JSON in the row.
pub fn load_posture(catalog: &Catalog, id: i64) -> Result<StoredPostureModel> {
    let row = catalog.model_of_kind(id, POSTURE_KIND)?;
    let loaded = match &row.file {
        Some(file) => {
            let root = catalog.data_root().ok_or(PostureWorkflowError::NoDataRoot)?;
            StoredPostureModel::load_file(&root, file)
        }
        None => StoredPostureModel::load(row.data),
    };
    loaded.map_err(|source| PostureWorkflowError::PostureModel { id, source })
}

/// Stores a posture model (kind `posture`): the model file under the catalog's data
/// directory first, then the row naming it; returns the row's id.
pub fn save_posture(
    catalog: &Catalog,
    name: &str,
    params: &crate::recognition::posture::PostureParams,
    stored: &StoredPostureModel,
    training: &serde_json::Value,
) -> Result<i64> {
    let root = catalog.data_root().ok_or(PostureWorkflowError::NoDataRoot)?;
    let file = stored.save_file(&root)?;
    Ok(catalog.add_model_file(
        POSTURE_KIND,
        name,
        &serde_json::to_value(params)?,
        &stored.summary(),
        training,
        &file,
    )?)
}

/// The camera topics (`sensor_msgs/msg/CompressedImage` streams) of a session in the catalog.
pub fn camera_topics(catalog: &Catalog, session_id: &str) -> Result<Vec<String>> {
    Ok(catalog
        .session_streams(session_id)?
        .into_iter()
        .filter(|s| s.message_type == IMAGE_TYPE)
        .map(|s| s.topic)
        .collect())
}

/// Fails when `r` holds no camera frame at all (wrong topics, or a session without cameras).
pub fn require_frames(r: &SessionRecognition, topics: &[String]) -> Result<()> {
    if r.topics.iter().all(|t| t.frames_in_file == 0) {
        if topics.is_empty() {
            return Err(PostureWorkflowError::NoFrames { file: r.file.clone() });
        }
        return Err(PostureWorkflowError::NoFramesOn { topics: topics.join(", "), file: r.file.clone() });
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
    /// How frames become hand regions: the method stored with the model.
    pub segmentation: Segmentation,
    /// For `scene`: the session's backgrounds and guide ([`session_scene`]).
    pub scene: Option<std::sync::Arc<hand_state::SessionScene>>,
}

/// The session-level part of a model's segmentation (`input`, stored with it) for the
/// session `session_id` (file `path`): for `scene`, each camera's background and where the
/// hand is (passes over the file), with the settings the model was trained with; `None` for
/// the per-frame methods.
pub fn session_scene(
    catalog: &Catalog,
    session_id: &str,
    path: &Path,
    topics: &[String],
    input: &InputMode,
) -> Result<Option<std::sync::Arc<hand_state::SessionScene>>> {
    if input.segmentation != Segmentation::Scene {
        return Ok(None);
    }
    let defaults = hand_state::HandStateOptions::default();
    let opts = input.scene.as_ref().map_or_else(|| defaults.clone(), |s| s.apply(&defaults));
    hand_state::SessionScene::prepare(catalog, session_id, path, topics, &opts)
        .map(|s| Some(std::sync::Arc::new(s)))
        .map_err(|e| PostureWorkflowError::Scene(Box::new(e)))
}

/// One classified (or failed) frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameRecognition {
    pub topic: String,
    pub sequence: u32,
    pub log_time_ns: u64,
    /// The frame's own stamp (acquisition time) and frame id; 0 and "" when it did not decode.
    pub stamp_ns: u64,
    pub frame_id: String,
    pub class: Option<String>,
    pub probability: Option<f64>,
    pub orientation_deg: Option<f64>,
    /// Per class, in the model's class order (empty without a class).
    #[serde(skip)]
    pub probabilities: Vec<f64>,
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
    /// With `scene` segmentation: what located the hand and the backgrounds.
    pub scene: Option<hand_state::SceneSummary>,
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
    skin: Option<&GaussianSkinModel>,
    opts: &RecognizeOptions,
) -> Result<SessionRecognition> {
    if opts.segmentation == Segmentation::Scene && opts.scene.is_none() {
        return Err(PostureWorkflowError::SceneModel);
    }
    if opts.segmentation != Segmentation::Scene && skin.is_none() {
        return Err(PostureWorkflowError::NoSkinModel);
    }
    if let Some(dir) = &opts.overlay_dir {
        std::fs::create_dir_all(dir)
            .map_err(|source| PostureWorkflowError::CreateDir { source, path: dir.clone() })?;
    }
    let every = opts.every.max(1);
    let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
    let mut frames = Vec::new();
    let style = DrawStyle::default();
    let mut failure: Option<PostureWorkflowError> = None;
    // one frame at a time: memory stays bounded whatever the session's length
    let damage = try_for_each_message(
        path,
        |topic, schema| schema == IMAGE_TYPE && (topics.is_empty() || topics.iter().any(|t| t == topic)),
        |m| {
            if !per_topic.contains_key(m.topic) {
                per_topic.insert(m.topic.to_string(), 0);
            }
            let Some(k) = per_topic.get_mut(m.topic) else { return ControlFlow::Continue(()) };
            *k += 1;
            if !(*k - 1).is_multiple_of(every) {
                return ControlFlow::Continue(());
            }
            match recognize_frame(m, model, skin, opts, &style) {
                Ok(fr) => {
                    frames.push(fr);
                    ControlFlow::Continue(())
                }
                Err(e) => {
                    failure = Some(e);
                    ControlFlow::Break(())
                }
            }
        },
    )
    .map_err(|source| PostureWorkflowError::Read { source, path: path.to_path_buf() })?;
    if let Some(e) = failure {
        return Err(e);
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
    Ok(SessionRecognition {
        file: path.display().to_string(),
        scene: opts.scene.as_ref().map(|s| s.summary()),
        damage,
        topics: summaries,
        frames,
    })
}

/// One camera frame through the models; `Err` only when its overlay cannot be written.
fn recognize_frame(
    m: &Message<'_>,
    model: &PostureModel,
    skin: Option<&GaussianSkinModel>,
    opts: &RecognizeOptions,
    style: &DrawStyle,
) -> Result<FrameRecognition> {
    let mut fr = FrameRecognition {
        topic: m.topic.to_string(),
        sequence: m.sequence,
        log_time_ns: m.log_time_ns,
        stamp_ns: 0,
        frame_id: String::new(),
        class: None,
        probability: None,
        orientation_deg: None,
        probabilities: Vec::new(),
        error: None,
        overlay: None,
    };
    let decoded = decode_frame_parts(m.data).and_then(|(h, rgb)| {
        // kept even when the image itself does not decode, so the result lines up
        (fr.stamp_ns, fr.frame_id) = (h.stamp.as_nanos(), h.frame_id);
        rgb
    });
    match decoded {
        Err(e) => fr.error = Some(e),
        Ok(rgb) => match predict(model, skin, opts, m.topic, fr.stamp_ns, &rgb) {
            Err(e) => fr.error = Some(e.to_string()),
            Ok(r) => {
                fr.class = Some(r.prediction.class_name.clone());
                fr.probability = r.prediction.probabilities.get(r.prediction.class).copied();
                fr.orientation_deg = Some(r.prediction.orientation.angle_deg);
                fr.probabilities = r.prediction.probabilities.clone();
                if let Some(dir) = &opts.overlay_dir {
                    let img = draw_frame_result(&rgb, &r, style);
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
    Ok(fr)
}

/// A frame through its segmentation (per frame, or the session's `scene`) and the model.
fn predict(
    model: &PostureModel,
    skin: Option<&GaussianSkinModel>,
    opts: &RecognizeOptions,
    topic: &str,
    stamp_ns: u64,
    rgb: &RgbPixels,
) -> Result<crate::recognition::posture::classify::FrameResult, crate::recognition::posture::PostureError> {
    match (&opts.scene, opts.segmentation, skin) {
        (Some(scene), Segmentation::Scene, _) => model.predict_region(scene.region(topic, stamp_ns, rgb)?),
        (_, _, Some(skin)) => model.predict_frame(rgb, skin, opts.segmentation),
        // refused before the first frame by `recognize_session`
        (_, _, None) => Err(crate::recognition::posture::PostureError::InvalidParam("no skin model".into())),
    }
}

pub fn decode_frame(cdr: &[u8]) -> Result<RgbPixels, String> {
    decode_frame_parts(cdr).and_then(|(_, rgb)| rgb)
}

/// A `CompressedImage` message: its header, and the decoded image or why the image (not the
/// message) does not decode. `Err` when the message itself does not decode.
pub fn decode_frame_parts(cdr: &[u8]) -> Result<(Header, Result<RgbPixels, String>), String> {
    let msg = CompressedImage::decode(cdr).map_err(|e| format!("CompressedImage does not decode: {e}"))?;
    let rgb = image::load_from_memory(&msg.data)
        .map_err(|e| format!("{} image does not decode: {e}", msg.format))
        .map(|img| {
            let im = img.to_rgb8();
            RgbPixels { width: im.width() as usize, height: im.height() as usize, data: im.into_raw() }
        });
    Ok((msg.header, rgb))
}

/// Topic of the derived posture channel of a camera topic: `/posture` + the camera topic.
pub fn posture_topic(camera_topic: &str) -> String {
    format!("/posture/{}", camera_topic.trim_start_matches('/'))
}

/// A written derived posture file as the job's result and `recognize posture --json` show it:
/// path (relative to the data directory), derived topics, messages, bytes, SHA-256.
pub fn derived_json(w: &WrittenFile, r: &SessionRecognition) -> serde_json::Value {
    serde_json::json!({
        "path": w.path,
        "topics": r.topics.iter().map(|t| posture_topic(&t.topic)).collect::<Vec<_>>(),
        "messages": w.messages,
        "bytes": w.bytes,
        "sha256": w.sha256,
    })
}

/// Who wrote a derived posture file.
#[derive(Debug, Clone, Copy)]
pub struct DerivedBy {
    pub job_id: Option<i64>,
    pub model_id: i64,
    /// `None` for `scene` models, which use no skin model.
    pub skin_model_id: Option<i64>,
}

/// Writes every classified (or failed) frame of `r` as `graspdb_msgs/msg/PostureResult` on
/// one derived channel per camera topic into `derived/<session>/<name>.mcap` and registers
/// the file in the catalog. Log and publish times are the frame's.
pub fn write_posture_channel(
    data: &DataDir,
    catalog: &Catalog,
    session_id: &str,
    name: &str,
    by: DerivedBy,
    classes: &[String],
    r: &SessionRecognition,
) -> Result<WrittenFile> {
    let rel = derived_rel_path(session_id, name)?;
    let topics: Vec<String> = r.topics.iter().map(|t| t.topic.clone()).collect();
    let channels: Vec<DerivedChannel> = topics
        .iter()
        .map(|t| DerivedChannel {
            topic: posture_topic(t),
            message_type: MessageType::PostureResult,
            metadata: BTreeMap::from([
                ("source_topic".to_string(), t.clone()),
                ("model".to_string(), by.model_id.to_string()),
            ]),
        })
        .collect();
    let mut seq: Vec<u32> = vec![0; topics.len()];
    let mut messages = Vec::with_capacity(r.frames.len());
    let mut cdr = CdrWriter::with_capacity(512);
    for f in &r.frames {
        let Some(ch) = topics.iter().position(|t| t == &f.topic) else { continue };
        let ok = f.class.is_some();
        let m = PostureResult {
            header: Header::new(f.stamp_ns, &f.frame_id),
            source_topic: f.topic.clone(),
            source_sequence: f.sequence,
            ok,
            class_name: f.class.clone().unwrap_or_default(),
            probability: f.probability.unwrap_or(0.0),
            orientation_deg: f.orientation_deg.unwrap_or(f64::NAN),
            classes: classes.to_vec(),
            probabilities: f.probabilities.clone(),
            error: f.error.clone().unwrap_or_default(),
        };
        cdr.reset();
        m.encode(&mut cdr);
        seq[ch] += 1;
        messages.push(DerivedMessage {
            channel: ch,
            sequence: seq[ch],
            log_time_ns: f.log_time_ns,
            publish_time_ns: if f.stamp_ns > 0 { f.stamp_ns } else { f.log_time_ns },
            data: cdr.as_bytes().to_vec(),
        });
    }
    let meta = vec![(
        "derived".to_string(),
        BTreeMap::from([
            ("kind".to_string(), POSTURE_KIND.to_string()),
            ("session".to_string(), session_id.to_string()),
            ("source_file".to_string(), r.file.clone()),
            ("model".to_string(), by.model_id.to_string()),
            ("skin_model".to_string(), by.skin_model_id.map_or_else(String::new, |s| s.to_string())),
            ("job".to_string(), by.job_id.map_or_else(String::new, |j| j.to_string())),
            ("classes".to_string(), classes.join(",")),
        ]),
    )];
    let written = write_derived(data, &rel, &channels, &messages, &meta)?;
    let derived_topics: Vec<String> = channels.iter().map(|c| c.topic.clone()).collect();
    catalog.add_derived_file(&NewDerivedFile {
        session_id,
        kind: POSTURE_KIND,
        job_id: by.job_id,
        model_id: Some(by.model_id),
        path: &written.path,
        topics: &derived_topics,
        messages: written.messages,
        bytes: written.bytes,
        sha256: &written.sha256,
    })?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::Time;

    #[test]
    fn a_frame_whose_image_does_not_decode_keeps_its_header() {
        let msg = CompressedImage {
            header: Header { stamp: Time::from_nanos(1_234_567_890), frame_id: "cam_left".into() },
            format: "jpeg".into(),
            data: vec![0xFF, 0xD8, 0x00, 0x13, 0x37],
        };
        let mut w = CdrWriter::new();
        msg.encode(&mut w);
        let bytes = w.into_bytes();
        let (h, img) = decode_frame_parts(&bytes).expect("the message itself decodes");
        assert_eq!((h.stamp.as_nanos(), h.frame_id.as_str()), (1_234_567_890, "cam_left"));
        let e = img.expect_err("the image is not a JPEG");
        assert!(e.contains("jpeg image does not decode"), "{e}");
        assert!(decode_frame(&bytes).is_err());
        let e = decode_frame_parts(&[1, 2, 3]).expect_err("not CDR");
        assert!(e.contains("CompressedImage does not decode"), "{e}");
    }
}
