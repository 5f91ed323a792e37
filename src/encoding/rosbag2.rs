//! What `ros2 bag` reads beside the messages: each channel's offered QoS profiles and the
//! `rosbag2` metadata record (the bag's `metadata.yaml`, as `rosbag2_storage_mcap` stores it).
//!
//! Both are YAML text. The QoS policies are written as rmw's integer enums (rosbag2's
//! metadata version 8 form): the Humble reader accepts only those, and the Jazzy reader (and
//! `rosbags`) tell integers from the names of version 9 themselves.

use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The channel metadata key of the offered QoS profiles.
pub const QOS_KEY: &str = "offered_qos_profiles";
/// The name of the MCAP metadata record `rosbag2_storage_mcap` reads.
pub const METADATA_RECORD: &str = "rosbag2";
/// The key of the bag metadata in that record.
pub const SERIALIZED_METADATA_KEY: &str = "serialized_metadata";
/// The key older `rosbag2_storage_mcap` readers take the distro from.
pub const ROS_DISTRO_KEY: &str = "ROS_DISTRO";
/// The ROS 2 distribution the schemas are written against (the standard messages graspdb
/// uses are the same in Humble and Jazzy).
pub const ROS_DISTRO: &str = "jazzy";
/// The bag metadata version written: 8 (QoS as a YAML string of integer enums; `ros_distro`).
pub const METADATA_VERSION: u32 = 8;

/// rmw's `RMW_QOS_POLICY_HISTORY_KEEP_LAST`.
const HISTORY_KEEP_LAST: u8 = 1;
/// rmw's `RMW_QOS_POLICY_RELIABILITY_RELIABLE`.
const RELIABILITY_RELIABLE: u8 = 1;
/// rmw's `RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL`.
const DURABILITY_TRANSIENT_LOCAL: u8 = 1;
/// rmw's `RMW_QOS_POLICY_DURABILITY_VOLATILE`.
const DURABILITY_VOLATILE: u8 = 2;
/// rmw's `RMW_QOS_POLICY_LIVELINESS_AUTOMATIC`.
const LIVELINESS_AUTOMATIC: u8 = 1;

/// The depth of the recorded publishers' history (rclcpp's `SystemDefaultsQoS` and most
/// sensor drivers keep 10).
pub const STREAM_DEPTH: u32 = 10;
/// The depth tf2's `StaticTransformBroadcaster` offers `/tf_static` with
/// (`tf2_ros::StaticBroadcasterQoS`: keep last 1, reliable, transient local).
pub const TF_STATIC_DEPTH: u32 = 1;
/// The depth tf2's `TransformBroadcaster` offers `/tf` with (`tf2_ros::DynamicBroadcasterQoS`:
/// keep last 100, reliable, volatile).
pub const TF_DEPTH: u32 = 100;

/// The QoS a channel's publisher offered, as far as `ros2 bag play` uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub depth: u32,
    /// Transient local: late subscribers get the last `depth` messages (latched).
    pub transient_local: bool,
}

impl Qos {
    /// A sensor stream: reliable, volatile, keep last [`STREAM_DEPTH`].
    pub const STREAM: Qos = Qos { depth: STREAM_DEPTH, transient_local: false };
    /// `/tf_static`: reliable, transient local, keep last [`TF_STATIC_DEPTH`], as tf2 offers it.
    pub const TF_STATIC: Qos = Qos { depth: TF_STATIC_DEPTH, transient_local: true };
    /// `/tf`: reliable, volatile, keep last [`TF_DEPTH`], as tf2 offers it.
    pub const TF: Qos = Qos { depth: TF_DEPTH, transient_local: false };

    /// The QoS graspdb offers on `topic`.
    pub fn for_topic(topic: &str) -> Qos {
        match topic {
            TF_STATIC_TOPIC => Qos::TF_STATIC,
            TF_TOPIC => Qos::TF,
            _ => Qos::STREAM,
        }
    }

    /// The channel's `offered_qos_profiles` value: a YAML list with this one profile, the
    /// fields in rosbag2's order; deadline, lifespan and lease duration 0 (rmw's default:
    /// none).
    pub fn profiles_yaml(self) -> String {
        let durability = if self.transient_local { DURABILITY_TRANSIENT_LOCAL } else { DURABILITY_VOLATILE };
        let zero = "\n    sec: 0\n    nsec: 0";
        format!(
            "- history: {HISTORY_KEEP_LAST}\n  depth: {}\n  reliability: {RELIABILITY_RELIABLE}\n  \
             durability: {durability}\n  deadline:{zero}\n  lifespan:{zero}\n  \
             liveliness: {LIVELINESS_AUTOMATIC}\n  liveliness_lease_duration:{zero}\n  \
             avoid_ros_namespace_conventions: false\n",
            self.depth
        )
    }
}

/// tf2's topic of transforms that do not change.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// tf2's topic of transforms that do.
pub const TF_TOPIC: &str = "/tf";

/// One topic of the bag metadata.
#[derive(Debug, Clone)]
pub struct BagTopic<'a> {
    pub name: &'a str,
    /// e.g. `tf2_msgs/msg/TFMessage`.
    pub type_name: &'a str,
    pub message_count: u64,
}

/// The bag as a whole, for the `rosbag2` record (and a `metadata.yaml`).
#[derive(Debug, Clone)]
pub struct BagMetadata<'a> {
    /// The MCAP file's name (rosbag2's `relative_file_paths`).
    pub file_name: &'a str,
    /// The earliest `log_time` (ns since the Unix epoch).
    pub starting_time_ns: u64,
    /// The latest `log_time` less the earliest.
    pub duration_ns: u64,
    pub topics: Vec<BagTopic<'a>>,
    /// Free key/value pairs (rosbag2's `custom_data`).
    pub custom_data: BTreeMap<String, String>,
}

/// A YAML double-quoted scalar.
fn quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl BagMetadata<'_> {
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.message_count).sum()
    }

    /// The body of rosbag2's `BagMetadata` in YAML, `indent` spaces in (0 for the
    /// `serialized_metadata` of the MCAP record, 2 under `rosbag2_bagfile_information:` in a
    /// `metadata.yaml`).
    pub fn to_yaml(&self, indent: usize) -> String {
        let mut y = String::new();
        let pad = " ".repeat(indent);
        let count = self.message_count();
        let _ = writeln!(y, "{pad}version: {METADATA_VERSION}");
        let _ = writeln!(y, "{pad}storage_identifier: mcap");
        let _ = writeln!(y, "{pad}duration:\n{pad}  nanoseconds: {}", self.duration_ns);
        let _ = writeln!(y, "{pad}starting_time:\n{pad}  nanoseconds_since_epoch: {}", self.starting_time_ns);
        let _ = writeln!(y, "{pad}message_count: {count}");
        let _ = writeln!(y, "{pad}topics_with_message_count:");
        for t in &self.topics {
            let qos = Qos::for_topic(t.name).profiles_yaml();
            let _ = writeln!(y, "{pad}  - topic_metadata:");
            let _ = writeln!(y, "{pad}      name: {}", quoted(t.name));
            let _ = writeln!(y, "{pad}      type: {}", quoted(t.type_name));
            let _ = writeln!(y, "{pad}      serialization_format: cdr");
            let _ = writeln!(y, "{pad}      offered_qos_profiles: {}", quoted(&qos));
            let _ = writeln!(y, "{pad}      type_description_hash: \"\"");
            let _ = writeln!(y, "{pad}    message_count: {}", t.message_count);
        }
        let _ = writeln!(y, "{pad}compression_format: \"\"");
        let _ = writeln!(y, "{pad}compression_mode: \"\"");
        let _ = writeln!(y, "{pad}relative_file_paths:\n{pad}  - {}", quoted(self.file_name));
        let _ = writeln!(y, "{pad}files:");
        let _ = writeln!(y, "{pad}  - path: {}", quoted(self.file_name));
        let _ = writeln!(
            y,
            "{pad}    starting_time:\n{pad}      nanoseconds_since_epoch: {}",
            self.starting_time_ns
        );
        let _ = writeln!(y, "{pad}    duration:\n{pad}      nanoseconds: {}", self.duration_ns);
        let _ = writeln!(y, "{pad}    message_count: {count}");
        if self.custom_data.is_empty() {
            let _ = writeln!(y, "{pad}custom_data: ~");
        } else {
            let _ = writeln!(y, "{pad}custom_data:");
            for (k, v) in &self.custom_data {
                let _ = writeln!(y, "{pad}  {}: {}", quoted(k), quoted(v));
            }
        }
        let _ = writeln!(y, "{pad}ros_distro: {ROS_DISTRO}");
        y
    }

    /// The `rosbag2` MCAP metadata record's entries.
    pub fn record(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            (SERIALIZED_METADATA_KEY.to_string(), self.to_yaml(0)),
            (ROS_DISTRO_KEY.to_string(), ROS_DISTRO.to_string()),
        ])
    }

    /// A rosbag2 folder's `metadata.yaml`.
    pub fn metadata_yaml(&self) -> String {
        format!("rosbag2_bagfile_information:\n{}", self.to_yaml(2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use yaml_rust2::{Yaml, YamlLoader};

    fn load(text: &str) -> Yaml {
        YamlLoader::load_from_str(text).unwrap().remove(0)
    }

    #[test]
    fn qos_profiles_read_back_as_rosbag2_writes_them() {
        let stat = load(&Qos::TF_STATIC.profiles_yaml());
        let p = &stat[0];
        assert_eq!(stat.as_vec().map(Vec::len), Some(1));
        assert_eq!(p["history"].as_i64(), Some(1));
        assert_eq!(p["depth"].as_i64(), Some(1));
        assert_eq!(p["reliability"].as_i64(), Some(1));
        assert_eq!(p["durability"].as_i64(), Some(1), "transient local");
        assert_eq!(p["deadline"]["sec"].as_i64(), Some(0));
        assert_eq!(p["liveliness_lease_duration"]["nsec"].as_i64(), Some(0));
        assert_eq!(p["avoid_ros_namespace_conventions"].as_bool(), Some(false));
        let stream = load(&Qos::for_topic("/glove/joints").profiles_yaml());
        assert_eq!(stream[0]["durability"].as_i64(), Some(2), "volatile");
        assert_eq!(stream[0]["depth"].as_i64(), Some(i64::from(STREAM_DEPTH)));
        assert_eq!(Qos::for_topic("/tf_static"), Qos::TF_STATIC);
        assert_eq!(Qos::for_topic("/tf"), Qos { depth: 100, transient_local: false });
    }

    #[test]
    fn bag_metadata_has_rosbag2_keys_and_counts() {
        let bag = BagMetadata {
            file_name: "a \"b\".mcap",
            starting_time_ns: 1_700_000_000_000_000_000,
            duration_ns: 2_500_000_000,
            topics: vec![
                BagTopic { name: "/tf", type_name: "tf2_msgs/msg/TFMessage", message_count: 600 },
                BagTopic { name: "/tf_static", type_name: "tf2_msgs/msg/TFMessage", message_count: 1 },
            ],
            custom_data: BTreeMap::from([("session".to_string(), "x".to_string())]),
        };
        let record = bag.record();
        assert_eq!(record.get(ROS_DISTRO_KEY).map(String::as_str), Some(ROS_DISTRO));
        let m = load(&record[SERIALIZED_METADATA_KEY]);
        assert_eq!(m["version"].as_i64(), Some(8));
        assert_eq!(m["storage_identifier"].as_str(), Some("mcap"));
        assert_eq!(m["message_count"].as_i64(), Some(601));
        assert_eq!(m["duration"]["nanoseconds"].as_i64(), Some(2_500_000_000));
        assert_eq!(m["starting_time"]["nanoseconds_since_epoch"].as_i64(), Some(1_700_000_000_000_000_000));
        assert_eq!(m["relative_file_paths"][0].as_str(), Some("a \"b\".mcap"));
        assert_eq!(m["files"][0]["message_count"].as_i64(), Some(601));
        assert_eq!(m["ros_distro"].as_str(), Some(ROS_DISTRO));
        assert_eq!(m["custom_data"]["session"].as_str(), Some("x"));
        let topics = m["topics_with_message_count"].as_vec().unwrap();
        assert_eq!(topics.len(), 2);
        let stat = &topics[1];
        assert_eq!(stat["topic_metadata"]["name"].as_str(), Some("/tf_static"));
        assert_eq!(stat["message_count"].as_i64(), Some(1));
        // The profiles are a YAML string inside (version 8), itself YAML.
        let qos = load(stat["topic_metadata"]["offered_qos_profiles"].as_str().unwrap());
        assert_eq!(qos[0]["durability"].as_i64(), Some(1));
        let folder = load(&bag.metadata_yaml());
        assert_eq!(folder["rosbag2_bagfile_information"]["message_count"].as_i64(), Some(601));
    }
}
