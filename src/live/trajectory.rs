//! The reach-to-grasp posterior, live: a stage that reads every tracker's `/tf` as it is
//! written and publishes `/<tracker>/grasp_posterior` (`GraspPosterior`) after each part of
//! a reach, with the model attached to the session's scenario.
//!
//! One online recogniser per tracker (a tracker's transforms are told apart by their parent
//! frame), fed the frame stamps in seconds since the tracker's first frame, with the
//! segmentation `recognize trajectory` uses for the model: so the live posteriors of a
//! session are those `recognize trajectory` finds on its file.

use std::collections::BTreeMap;

use super::stage::{self, Decisions, Select, Stage, StageSpec};
use crate::capture::liberty::TrackerFrames;
use crate::capture::streams::StreamSpec;
use crate::capture::streams::{Payload, WriterGone};
use crate::capture::tap::{Tap, TapOutput, TapPlan, TapSession, TapSource};
use crate::encoding::rosbag2::TF_TOPIC;
use crate::encoding::{GraspPosterior, Header, MessageType, TransformStamped};
use crate::recognition::trajectory::{ClassifyParams, Model, OnlineEvent, OnlineRecogniser};

/// The topic suffix of a tracker's live posterior: `/<tracker>/grasp_posterior`.
pub const POSTERIOR_SUFFIX: &str = "grasp_posterior";
/// Tracker frames queued for the stage before it skips (4 s at 240 Hz).
const QUEUE: usize = 1024;

/// Runs a trajectory model on every session it taps.
pub struct TrajectoryStageSource {
    model: Model,
    /// The model's catalog id, for the log.
    model_id: i64,
}

impl TrajectoryStageSource {
    pub fn new(model: Model, model_id: i64) -> Self {
        Self { model, model_id }
    }
}

/// The session's trackers, in config order.
fn trackers(devices: &[crate::capture::tap::PlannedDevice]) -> Vec<String> {
    devices.iter().filter(|d| d.kind == "liberty").map(|d| d.name.clone()).collect()
}

impl TapSource for TrajectoryStageSource {
    fn outputs(&self, plan: &TapPlan<'_>) -> Vec<StreamSpec> {
        trackers(plan.devices)
            .into_iter()
            .map(|name| StreamSpec {
                topic: format!("/{name}/{POSTERIOR_SUFFIX}"),
                device: name,
                message_type: MessageType::GraspPosterior,
            })
            .collect()
    }

    fn open(&self, session: &TapSession<'_>, output: TapOutput) -> Option<Box<dyn Tap>> {
        let names = trackers(session.devices);
        let tf = session
            .streams
            .iter()
            .position(|s| s.topic == TF_TOPIC && s.message_type == MessageType::TfMessage)?;
        let segment = crate::workflows::trajectory::segment_params(&self.model);
        let mut recognisers = Vec::new();
        for name in &names {
            match OnlineRecogniser::new(self.model.clone(), segment.clone(), ClassifyParams::default()) {
                Ok(recogniser) => recognisers.push(TrackerRecognition {
                    device: name.clone(),
                    frames: TrackerFrames::of(name, &names),
                    recogniser,
                    t0_ns: None,
                    last_ns: None,
                    reaches: 0,
                }),
                Err(e) => {
                    tracing::error!(device = %name, model = self.model_id, "trajectory model unusable live: {e}");
                    return None;
                }
            }
        }
        tracing::info!(session = session.id, model = self.model_id, trackers = ?names, "live trajectory recognition");
        let select: Select<(u64, Vec<TransformStamped>)> = Box::new(move |m| match m.payload {
            Payload::Tf(t) if m.stream == tf => Some((m.publish_time_ns, t.transforms.clone())),
            _ => None,
        });
        let spec = StageSpec { name: "trajectory".into(), queue: QUEUE };
        stage::spawn(spec, select, TrajectoryStage { trackers: recognisers }, output, session.clock)
    }
}

struct TrajectoryStage {
    /// In the order of the declared streams.
    trackers: Vec<TrackerRecognition>,
}

impl Stage for TrajectoryStage {
    type Input = (u64, Vec<TransformStamped>);

    fn decide(&mut self, (stamp_ns, transforms): Self::Input, out: &mut Decisions) -> Result<(), WriterGone> {
        let Some(parent) = transforms.first().map(|t| t.header.frame_id.as_str()) else { return Ok(()) };
        let Some(k) = self.trackers.iter().position(|t| t.frames.parent == parent) else { return Ok(()) };
        for m in self.trackers[k].push(&transforms, stamp_ns) {
            out.send(k, stamp_ns, Payload::GraspPosterior(m))?;
        }
        Ok(())
    }

    /// The session ended: a reach still open closes at the last frame.
    fn finish(&mut self, out: &mut Decisions) -> Result<(), WriterGone> {
        for (k, t) in self.trackers.iter_mut().enumerate() {
            let Some(stamp_ns) = t.last_ns else { continue };
            let events = t.recogniser.finish();
            for m in t.posteriors(events, stamp_ns) {
                out.send(k, stamp_ns, Payload::GraspPosterior(m))?;
            }
        }
        Ok(())
    }
}

/// One tracker's online recogniser.
struct TrackerRecognition {
    device: String,
    frames: TrackerFrames,
    recogniser: OnlineRecogniser,
    t0_ns: Option<u64>,
    /// The stamp of the last frame fed.
    last_ns: Option<u64>,
    /// Reaches started so far (the current reach is `reaches - 1`).
    reaches: u32,
}

impl TrackerRecognition {
    /// Feeds one frame (station frames `<prefix><role>`); returns the posterior messages of
    /// the parts it completed.
    fn push(&mut self, transforms: &[TransformStamped], stamp_ns: u64) -> Vec<GraspPosterior> {
        let t0 = *self.t0_ns.get_or_insert(stamp_ns);
        let t_s = stamp_ns.saturating_sub(t0) as f64 / 1e9;
        let prefix = self.frames.station_prefix.as_str();
        let positions: BTreeMap<String, [f64; 3]> = transforms
            .iter()
            .map(|t| {
                let role = t.child_frame_id.strip_prefix(prefix).unwrap_or(&t.child_frame_id);
                (role.to_string(), t.translation_m)
            })
            .collect();
        let events = match self.recogniser.push(t_s, &positions) {
            Ok(ev) => ev,
            Err(e) => {
                tracing::debug!(device = %self.device, "live recognition skipped a frame: {e}");
                return Vec::new();
            }
        };
        self.last_ns = Some(stamp_ns);
        self.posteriors(events, stamp_ns)
    }

    /// The posterior messages of the parts `events` completed (the frame at `stamp_ns`).
    fn posteriors(&mut self, events: Vec<OnlineEvent>, stamp_ns: u64) -> Vec<GraspPosterior> {
        let mut out = Vec::new();
        for ev in events {
            match ev {
                OnlineEvent::ReachStarted { .. } => self.reaches += 1,
                OnlineEvent::PartCompleted { part, posterior, decision, .. } => out.push(GraspPosterior {
                    header: Header::new(stamp_ns, self.device.clone()),
                    trial: self.reaches.saturating_sub(1),
                    part: u32::try_from(part).unwrap_or(u32::MAX),
                    classes: self.recogniser.classes().to_vec(),
                    posterior,
                    decision: decision.as_ref().map(|d| d.label.clone()).unwrap_or_default(),
                    decision_part: decision
                        .as_ref()
                        .map_or(-1, |d| i32::try_from(d.part).unwrap_or(i32::MAX)),
                }),
                OnlineEvent::ReachEnded { accepted, classification, .. } => tracing::info!(
                    device = %self.device,
                    trial = self.reaches.saturating_sub(1),
                    accepted,
                    class = %classification.final_label,
                    "reach recognised"
                ),
                OnlineEvent::MovementIgnored { .. } => {}
            }
        }
        out
    }
}
