//! Streaming reads of session messages for the API (trajectory plots, BIDS export): one
//! record at a time through `archive::read::for_each_record`, never the whole file.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;

use crate::archive::read::{for_each_record, ReadError};

/// One message as the callback sees it.
pub struct Message<'a> {
    pub topic: &'a str,
    pub schema: &'a str,
    pub publish_time_ns: u64,
    pub data: &'a [u8],
}

/// Calls `f` for every message whose topic `want` accepts, in file order. Returns the
/// damage that ended the read early, if any (an unfinished file is read up to there).
pub fn for_each_message(
    path: &Path,
    want: impl Fn(&str, &str) -> bool,
    mut f: impl FnMut(&Message<'_>),
) -> Result<Option<String>, ReadError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, String, bool)> = BTreeMap::new();
    for_each_record(path, |record| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
        }
        Record::Channel(c) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            let wanted = want(&c.topic, &schema);
            channels.insert(c.id, (c.topic.clone(), schema, wanted));
        }
        Record::Message { header, data } => {
            if let Some((topic, schema, true)) = channels.get(&header.channel_id) {
                f(&Message { topic, schema, publish_time_ns: header.publish_time, data: &data });
            }
        }
        _ => {}
    })
}

/// The MCAP schema name of tracker (and any) transforms.
pub const TF_SCHEMA: &str = "tf2_msgs/msg/TFMessage";
/// The MCAP schema name of glove joints.
pub const JOINT_STATE_SCHEMA: &str = "sensor_msgs/msg/JointState";

/// `/<device>/tf` topics (not `/tf_static`).
pub fn is_device_tf(topic: &str, schema: &str) -> bool {
    schema == TF_SCHEMA && topic.ends_with("/tf") && topic.matches('/').count() == 2
}
