//! A session's tracker stream as [`Trajectory`] data for the reach-to-grasp recogniser.
//!
//! Reads the tracker's transforms (`tf2_msgs/msg/TFMessage` on tf2's `/tf`, or on the
//! `/<device>/tf` of older files; one transform per station and sample, child frames named by
//! role) in one streaming pass. Several trackers share `/tf` with their own parent frames
//! (`liberty::TrackerFrames`): the first tracker seen is read, its stations' frames stripped
//! back to their roles. Sample times are the transforms'
//! `header.stamp` (acquisition time), in seconds from the first sample. Roles present in fewer
//! than half the samples are left out; a sample that misses one of the remaining roles, or whose
//! stamp does not increase, is skipped (and counted). A fixed object position from the `session`
//! metadata record (`object`, a JSON `[x, y, z]` in metres, written by `import trajectory`) is
//! used when the stream has no `object` role.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mcap::records::Record;
use serde::Serialize;

use super::read::{for_each_record, is_device_tf, station_role, ReadError};
use crate::encoding::{TfMessage, TransformStamped};
use crate::recognition::trajectory::Trajectory;

/// Schema name of the tracker stream.
pub const TF_SCHEMA: &str = "tf2_msgs/msg/TFMessage";

/// Errors reading a session's trajectory.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryReadError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{path}: no tracker stream (a /tf or /<device>/tf channel of {TF_SCHEMA}){}", if .topics.is_empty() { String::new() } else { format!("; channels: {}", .topics.join(", ")) })]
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

/// Reads the tracker stream of a session file. `topic`: which tracker topic to read (`/tf`,
/// or an older file's `/<device>/tf`; the first one in the file when `None`).
pub fn read_trajectory(path: &Path, topic: Option<&str>) -> Result<SessionTrajectory, TrajectoryReadError> {
    let shown = path.display().to_string();
    let mut samples: Vec<RawSample> = Vec::new();
    let mut role_names: Vec<String> = Vec::new();
    let scan = scan_tf(path, topic, |stamp, transforms| {
        let mut roles = Vec::with_capacity(transforms.len());
        for x in transforms {
            let id = match role_names.iter().position(|r| *r == x.child_frame_id) {
                Some(i) => i,
                // a stream that names more stations than an index holds is not a tracker's
                None if role_names.len() > usize::from(u16::MAX) => continue,
                None => {
                    role_names.push(x.child_frame_id);
                    role_names.len() - 1
                }
            };
            if let Ok(id) = u16::try_from(id) {
                roles.push((id, x.translation_m));
            }
        }
        samples.push((stamp, roles));
    })?;
    let object = match scan.session_meta.get("object") {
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
    let labels = scan
        .session_meta
        .iter()
        .filter_map(|(k, v)| k.strip_prefix("label.").map(|k| (k.to_string(), v.clone())))
        .collect();
    let topic = scan.topic;
    let (trajectory, t0_ns, skipped) = assemble(samples, &role_names, object)
        .ok_or_else(|| TrajectoryReadError::NoSamples { path: shown.clone(), topic: topic.clone() })?;
    Ok(SessionTrajectory {
        topic,
        t0_ns,
        trajectory,
        labels,
        decode_errors: scan.decode_errors,
        skipped,
        damage: scan.damage,
    })
}

/// What a streaming read of one station saw ([`for_each_station_sample`]).
#[derive(Debug, Clone)]
pub struct StationRead {
    /// The topic read.
    pub topic: String,
    /// Samples given to the callback.
    pub samples: usize,
    /// Samples of the stream left out: the station missing or not finite, a stamp not increasing.
    pub skipped: usize,
    /// Messages that failed to decode.
    pub decode_errors: usize,
    /// Every station the stream names (for an error that says which there are).
    pub stations: BTreeSet<String>,
    /// Set when the file ended early or was damaged (the samples before were given).
    pub damage: Option<String>,
}

/// The samples of one station (`role`) of a session's tracker stream, one at a time in
/// increasing stamp order, as they stream by: nothing of the track is held, so a calibration
/// over a session of any length needs the same memory. The stamps and rules are those of
/// [`read_trajectory`], for this station alone.
pub fn for_each_station_sample(
    path: &Path,
    topic: Option<&str>,
    role: &str,
    mut f: impl FnMut(u64, [f64; 3]),
) -> Result<StationRead, TrajectoryReadError> {
    let (mut given, mut skipped) = (0usize, 0usize);
    let mut last: Option<u64> = None;
    let mut stations = BTreeSet::new();
    let scan = scan_tf(path, topic, |stamp, transforms| {
        let mut position = None;
        for x in transforms {
            if x.child_frame_id == role {
                position = Some(x.translation_m);
            }
            // bounded: a tracker has a handful of stations; a stream naming thousands is not one
            if stations.len() < 256 && !stations.contains(&x.child_frame_id) {
                stations.insert(x.child_frame_id);
            }
        }
        match position {
            Some(p) if p.iter().all(|v| v.is_finite()) && last.is_none_or(|l| stamp > l) => {
                last = Some(stamp);
                given += 1;
                f(stamp, p);
            }
            _ => skipped += 1,
        }
    })?;
    Ok(StationRead {
        topic: scan.topic,
        samples: given,
        skipped,
        decode_errors: scan.decode_errors,
        stations,
        damage: scan.damage,
    })
}

/// What a streaming read of a whole tracker stream saw ([`for_each_tracker_sample`]).
#[derive(Debug, Clone)]
pub struct TrackerRead {
    /// The topic read.
    pub topic: String,
    /// Messages that failed to decode.
    pub decode_errors: usize,
    /// Set when the file ended early or was damaged (the samples before were given).
    pub damage: Option<String>,
}

/// Every sample of a session's tracker stream (`topic`, or the first tracker topic), all its
/// stations, one at a time in file order: for readers that need a few stations at once and
/// keep a few numbers per sample. Stamps as in [`read_trajectory`].
pub fn for_each_tracker_sample(
    path: &Path,
    topic: Option<&str>,
    f: impl FnMut(u64, Vec<TransformStamped>),
) -> Result<TrackerRead, TrajectoryReadError> {
    let scan = scan_tf(path, topic, f)?;
    Ok(TrackerRead { topic: scan.topic, decode_errors: scan.decode_errors, damage: scan.damage })
}

/// One sample as read: its stamp and each station's position, stations by their index in
/// the interned role names (a session has a handful of stations and many samples).
type RawSample = (u64, Vec<(u16, [f64; 3])>);

/// What [`scan_tf`] found besides the samples.
struct TfScan {
    topic: String,
    session_meta: BTreeMap<String, String>,
    decode_errors: usize,
    damage: Option<String>,
}

/// One streaming pass over a session's tracker stream: `on_sample(stamp, transforms)` for each
/// message of the chosen tracker topic (`topic`, or the first one) from the first tracker
/// frame seen on it, the stamp being the first transform's `header.stamp` (the publish time
/// where that is 0), child frames as roles.
fn scan_tf(
    path: &Path,
    topic: Option<&str>,
    mut on_sample: impl FnMut(u64, Vec<TransformStamped>),
) -> Result<TfScan, TrajectoryReadError> {
    let shown = path.display().to_string();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> topic, for the trackers' TFMessage channels
    let mut tf_channels: BTreeMap<u16, String> = BTreeMap::new();
    // the tracker frame read (the first one seen on the chosen topic)
    let mut parent: Option<String> = None;
    let mut all_topics: Vec<String> = Vec::new();
    let mut chosen: Option<String> = topic.map(str::to_string);
    let mut session_meta: BTreeMap<String, String> = BTreeMap::new();
    let mut decode_errors = 0usize;
    let damage = for_each_record(path, |record| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
        }
        Record::Channel(c) => {
            all_topics.push(c.topic.clone());
            let is_tf = schemas.get(&c.schema_id).is_some_and(|s| is_device_tf(&c.topic, s));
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
                Ok(mut msg) => {
                    let Some(frame) = msg.transforms.first().map(|x| x.header.frame_id.clone()) else {
                        return;
                    };
                    let parent = parent.get_or_insert_with(|| frame.clone());
                    if *parent != frame {
                        return;
                    }
                    for x in &mut msg.transforms {
                        let role = station_role(parent, &x.child_frame_id);
                        if role.len() != x.child_frame_id.len() {
                            x.child_frame_id = role.to_string();
                        }
                    }
                    let stamp = msg
                        .transforms
                        .first()
                        .map(|x| x.header.stamp.as_nanos())
                        .filter(|&s| s > 0)
                        .unwrap_or(header.publish_time);
                    on_sample(stamp, msg.transforms);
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
    Ok(TfScan { topic, session_meta, decode_errors, damage })
}

/// Samples to a [`Trajectory`]: common roles, increasing finite stamps.
fn assemble(
    samples: Vec<RawSample>,
    role_names: &[String],
    object: Option<[f64; 3]>,
) -> Option<(Trajectory, u64, usize)> {
    let mut seen = vec![0usize; role_names.len()];
    for (_, roles) in &samples {
        for &(r, _) in roles {
            seen[usize::from(r)] += 1;
        }
    }
    let keep: Vec<u16> = (0..role_names.len())
        .filter(|&r| 2 * seen[r] >= samples.len())
        .filter_map(|r| u16::try_from(r).ok())
        .collect();
    if keep.is_empty() {
        return None;
    }
    let total = samples.len();
    let mut t0: Option<u64> = None;
    let mut last: Option<u64> = None;
    let mut t_s = Vec::with_capacity(total);
    let mut tracks: Vec<Vec<[f64; 3]>> = keep.iter().map(|_| Vec::with_capacity(total)).collect();
    let mut row: Vec<[f64; 3]> = Vec::with_capacity(keep.len());
    for (stamp, roles) in samples {
        if last.is_some_and(|l| stamp <= l) {
            continue;
        }
        row.clear();
        for &k in &keep {
            match roles.iter().find(|(r, _)| *r == k) {
                Some((_, p)) if p.iter().all(|v| v.is_finite()) => row.push(*p),
                _ => break,
            }
        }
        if row.len() != keep.len() {
            continue;
        }
        let base = *t0.get_or_insert(stamp);
        last = Some(stamp);
        t_s.push((stamp - base) as f64 / 1e9);
        for (track, p) in tracks.iter_mut().zip(&row) {
            track.push(*p);
        }
    }
    let t0 = t0?;
    let skipped = total - t_s.len();
    let roles = keep.iter().zip(tracks).map(|(&k, v)| (role_names[usize::from(k)].clone(), v)).collect();
    Some((Trajectory { t_s, roles, object }, t0, skipped))
}
