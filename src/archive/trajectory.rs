//! A session's tracker stream as [`Trajectory`] data for the reach-to-grasp recogniser.
//!
//! Reads the `/<device>/tf` channel (`tf2_msgs/msg/TFMessage`, one transform per station and
//! sample, child frames named by role) in one streaming pass. Sample times are the transforms'
//! `header.stamp` (acquisition time), in seconds from the first sample. Roles present in fewer
//! than half the samples are left out; a sample that misses one of the remaining roles, or whose
//! stamp does not increase, is skipped (and counted). A fixed object position from the `session`
//! metadata record (`object`, a JSON `[x, y, z]` in metres, written by `import trajectory`) is
//! used when the stream has no `object` role.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;
use serde::Serialize;

use super::read::{for_each_record, ReadError};
use crate::encoding::TfMessage;
use crate::recognition::trajectory::Trajectory;

/// Schema name of the tracker stream.
pub const TF_SCHEMA: &str = "tf2_msgs/msg/TFMessage";

/// Errors reading a session's trajectory.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryReadError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{path}: no tracker stream (a /<device>/tf channel of {TF_SCHEMA}){}", if .topics.is_empty() { String::new() } else { format!("; channels: {}", .topics.join(", ")) })]
    NoTrackerStream { path: String, topics: Vec<String> },
    #[error("{path}: topic {topic} is not in the file (tracker streams: {})", .found.join(", "))]
    TopicNotFound { path: String, topic: String, found: Vec<String> },
    #[error("{path}: the tracker stream {topic} has no usable sample")]
    NoSamples { path: String, topic: String },
    #[error("{path}: bad `object` in the session metadata: {detail}")]
    BadObject { path: String, detail: String },
}

/// A session's trajectory and what was read with it.
#[derive(Debug, Clone, Serialize)]
pub struct SessionTrajectory {
    /// The topic read.
    pub topic: String,
    /// Stamp of the first sample (ns since the Unix epoch); `t_s` counts from it.
    pub t0_ns: u64,
    pub trajectory: Trajectory,
    /// Labels from the `session` metadata record (`label.<key>`).
    pub labels: BTreeMap<String, String>,
    /// Messages that failed to decode.
    pub decode_errors: usize,
    /// Samples left out (a role missing, a stamp not increasing).
    pub skipped: usize,
    /// Set when the file ended early or was damaged (the samples before are kept).
    pub damage: Option<String>,
}

/// Reads the tracker stream of a session file. `topic`: which `/<device>/tf` to read (the
/// first one in the file when `None`).
pub fn read_trajectory(path: &Path, topic: Option<&str>) -> Result<SessionTrajectory, TrajectoryReadError> {
    let shown = path.display().to_string();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> topic, for TFMessage channels named /<device>/tf
    let mut tf_channels: BTreeMap<u16, String> = BTreeMap::new();
    let mut all_topics: Vec<String> = Vec::new();
    let mut chosen: Option<String> = topic.map(str::to_string);
    let mut samples: Vec<(u64, BTreeMap<String, [f64; 3]>)> = Vec::new();
    let mut session_meta: BTreeMap<String, String> = BTreeMap::new();
    let mut decode_errors = 0usize;
    let damage = for_each_record(path, |record| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
        }
        Record::Channel(c) => {
            all_topics.push(c.topic.clone());
            let is_tf = schemas.get(&c.schema_id).is_some_and(|s| s == TF_SCHEMA)
                && c.topic.ends_with("/tf")
                && c.topic.matches('/').count() == 2;
            if is_tf {
                if chosen.is_none() {
                    chosen = Some(c.topic.clone());
                }
                tf_channels.insert(c.id, c.topic.clone());
            }
        }
        Record::Metadata(m) if m.name == "session" => session_meta = m.metadata,
        Record::Message { header, data } => {
            let Some(t) = tf_channels.get(&header.channel_id) else { return };
            if chosen.as_deref() != Some(t.as_str()) {
                return;
            }
            match TfMessage::decode(&data) {
                Ok(msg) => {
                    let stamp = msg
                        .transforms
                        .first()
                        .map(|x| x.header.stamp.as_nanos())
                        .filter(|&s| s > 0)
                        .unwrap_or(header.publish_time);
                    let roles =
                        msg.transforms.into_iter().map(|x| (x.child_frame_id, x.translation_m)).collect();
                    samples.push((stamp, roles));
                }
                Err(_) => decode_errors += 1,
            }
        }
        _ => {}
    })?;
    let tf_topics: Vec<String> = tf_channels.values().cloned().collect();
    let Some(topic) = chosen else {
        return Err(TrajectoryReadError::NoTrackerStream { path: shown, topics: all_topics });
    };
    if !tf_topics.contains(&topic) {
        return Err(TrajectoryReadError::TopicNotFound { path: shown, topic, found: tf_topics });
    }
    let object = match session_meta.get("object") {
        None => None,
        Some(text) => {
            let o: [f64; 3] = serde_json::from_str(text).map_err(|e| TrajectoryReadError::BadObject {
                path: shown.clone(),
                detail: format!("{text:?}: {e}"),
            })?;
            if !o.iter().all(|v| v.is_finite()) {
                return Err(TrajectoryReadError::BadObject {
                    path: shown,
                    detail: format!("{text:?} is not finite"),
                });
            }
            Some(o)
        }
    };
    let labels = session_meta
        .iter()
        .filter_map(|(k, v)| k.strip_prefix("label.").map(|k| (k.to_string(), v.clone())))
        .collect();
    let (trajectory, t0_ns, skipped) = assemble(samples, object)
        .ok_or_else(|| TrajectoryReadError::NoSamples { path: shown.clone(), topic: topic.clone() })?;
    Ok(SessionTrajectory { topic, t0_ns, trajectory, labels, decode_errors, skipped, damage })
}

/// Samples to a [`Trajectory`]: common roles, increasing finite stamps.
fn assemble(
    samples: Vec<(u64, BTreeMap<String, [f64; 3]>)>,
    object: Option<[f64; 3]>,
) -> Option<(Trajectory, u64, usize)> {
    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
    for (_, roles) in &samples {
        for r in roles.keys() {
            *seen.entry(r.as_str()).or_default() += 1;
        }
    }
    let keep: Vec<String> =
        seen.iter().filter(|(_, &n)| 2 * n >= samples.len()).map(|(r, _)| r.to_string()).collect();
    if keep.is_empty() {
        return None;
    }
    let total = samples.len();
    let mut t0: Option<u64> = None;
    let mut last: Option<u64> = None;
    let mut traj = Trajectory { object, ..Trajectory::default() };
    for r in &keep {
        traj.roles.insert(r.clone(), Vec::with_capacity(total));
    }
    for (stamp, roles) in samples {
        if last.is_some_and(|l| stamp <= l) {
            continue;
        }
        let ok = keep.iter().all(|r| roles.get(r).is_some_and(|p| p.iter().all(|v| v.is_finite())));
        if !ok {
            continue;
        }
        let base = *t0.get_or_insert(stamp);
        last = Some(stamp);
        traj.t_s.push((stamp - base) as f64 / 1e9);
        for (r, v) in traj.roles.iter_mut() {
            if let Some(p) = roles.get(r) {
                v.push(*p);
            }
        }
    }
    let t0 = t0?;
    let skipped = total - traj.t_s.len();
    Some((traj, t0, skipped))
}
