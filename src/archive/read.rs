//! Streaming reads of a session file, tolerant of a missing end (for recovery).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::ops::ControlFlow;
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::Serialize;

/// Errors reading a session file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} is not a readable MCAP file: {source}")]
    Mcap { path: String, source: mcap::McapError },
}

/// One message as stored, with its channel resolved.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub topic: String,
    pub schema_name: String,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// Per-channel figures of a file.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema_name: String,
    pub messages: u64,
    pub bytes: u64,
    pub first_log_ns: Option<u64>,
    pub last_log_ns: Option<u64>,
}

/// What a scan of a file found.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FileSummary {
    pub channels: Vec<ChannelSummary>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Set when the file ended early or was damaged: what stopped the scan.
    pub damage: Option<String>,
}

/// The longest record the reader will buffer. Every length in a file is untrusted: a
/// damaged chunk can claim a record of 2^56 bytes, and without a limit the reader asks
/// for that much memory and the process aborts. graspdb writes 1 MiB chunks and its
/// largest message is one camera frame (well under 8 MiB even for an uncompressed
/// 1920×1080 YUYV frame), so 64 MiB leaves room for other writers' files and still
/// turns any absurd length into a "damaged" report.
pub const RECORD_LENGTH_LIMIT: usize = 64 << 20;

/// Every record of a file in order, with chunks opened; stops at the first damaged
/// record and reports it (so an unfinished file yields all its complete records).
pub fn for_each_record(path: &Path, mut f: impl FnMut(Record<'_>)) -> Result<Option<String>, ReadError> {
    try_for_each_record(path, |r| {
        f(r);
        ControlFlow::Continue(())
    })
}

/// [`for_each_record`] whose callback can end the read early (`ControlFlow::Break`).
pub fn try_for_each_record(
    path: &Path,
    f: impl FnMut(Record<'_>) -> ControlFlow<()>,
) -> Result<Option<String>, ReadError> {
    let io_err = |source| ReadError::Io { path: path.display().to_string(), source };
    let file = File::open(path).map_err(io_err)?;
    for_each_record_in(file, f).map_err(io_err)
}

/// [`try_for_each_record`] over any byte source.
fn for_each_record_in(
    mut file: impl Read,
    mut f: impl FnMut(Record<'_>) -> ControlFlow<()>,
) -> Result<Option<String>, std::io::Error> {
    let options = LinearReaderOptions::default()
        .with_skip_end_magic(true)
        .with_record_length_limit(RECORD_LENGTH_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => match mcap::parse_record(opcode, data) {
                Ok(record) => {
                    if f(record).is_break() {
                        return Ok(None);
                    }
                }
                Err(e) => return Ok(Some(format!("bad record (opcode {opcode:#04x}): {e}"))),
            },
            Err(mcap::McapError::UnexpectedEof) => return Ok(Some("file ends inside a record".into())),
            Err(e) => return Ok(Some(e.to_string())),
        }
    }
    Ok(None)
}

/// Channel bookkeeping while scanning.
#[derive(Default)]
struct Channels {
    schemas: BTreeMap<u16, String>,
    channels: BTreeMap<u16, (String, u16)>,
}

impl Channels {
    fn note(&mut self, record: &Record<'_>) {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, (c.topic.clone(), c.schema_id));
            }
            _ => {}
        }
    }

    fn resolve(&self, channel_id: u16) -> Option<(&str, &str)> {
        let (topic, schema_id) = self.channels.get(&channel_id)?;
        let schema = self.schemas.get(schema_id).map_or("", String::as_str);
        Some((topic, schema))
    }
}

/// Per-channel counts and the metadata of a file (complete or not).
pub fn scan(path: &Path) -> Result<FileSummary, ReadError> {
    let mut ch = Channels::default();
    let mut by_topic: BTreeMap<String, ChannelSummary> = BTreeMap::new();
    let mut metadata = Vec::new();
    let damage = for_each_record(path, |record| {
        ch.note(&record);
        match record {
            Record::Message { header, data } => {
                if let Some((topic, schema)) = ch.resolve(header.channel_id) {
                    let s = by_topic.entry(topic.to_string()).or_insert_with(|| ChannelSummary {
                        topic: topic.to_string(),
                        schema_name: schema.to_string(),
                        ..Default::default()
                    });
                    s.messages += 1;
                    s.bytes += data.len() as u64;
                    s.first_log_ns = Some(s.first_log_ns.map_or(header.log_time, |t| t.min(header.log_time)));
                    s.last_log_ns = Some(s.last_log_ns.map_or(header.log_time, |t| t.max(header.log_time)));
                }
            }
            Record::Metadata(m) => metadata.push((m.name, m.metadata)),
            _ => {}
        }
    })?;
    Ok(FileSummary { channels: by_topic.into_values().collect(), metadata, damage })
}

/// One message as a streaming read hands it over, borrowed from the reader's buffer.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    pub topic: &'a str,
    pub schema: &'a str,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: &'a [u8],
}

/// Calls `f` for every message whose channel `want(topic, schema)` accepts, in file order, one
/// at a time: memory stays bounded by the largest record, whatever the file's length. Returns
/// the damage that ended the read early, if any (an unfinished file is read up to there).
pub fn for_each_message(
    path: &Path,
    want: impl Fn(&str, &str) -> bool,
    mut f: impl FnMut(&Message<'_>),
) -> Result<Option<String>, ReadError> {
    try_for_each_message(path, want, |m| {
        f(m);
        ControlFlow::Continue(())
    })
}

/// [`for_each_message`] whose callback can end the read early (`ControlFlow::Break`), e.g. on
/// an error of its own, which it keeps.
pub fn try_for_each_message(
    path: &Path,
    want: impl Fn(&str, &str) -> bool,
    mut f: impl FnMut(&Message<'_>) -> ControlFlow<()>,
) -> Result<Option<String>, ReadError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> (topic, schema name, wanted)
    let mut channels: BTreeMap<u16, (String, String, bool)> = BTreeMap::new();
    try_for_each_record(path, |record| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
            ControlFlow::Continue(())
        }
        Record::Channel(c) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            let wanted = want(&c.topic, &schema);
            channels.insert(c.id, (c.topic.clone(), schema, wanted));
            ControlFlow::Continue(())
        }
        Record::Message { header, data } => match channels.get(&header.channel_id) {
            Some((topic, schema, true)) => f(&Message {
                topic,
                schema,
                sequence: header.sequence,
                log_time_ns: header.log_time,
                publish_time_ns: header.publish_time,
                data: &data,
            }),
            _ => ControlFlow::Continue(()),
        },
        _ => ControlFlow::Continue(()),
    })
}

/// Every message of the topics selected by `want` (all when None), in file order, collected in
/// memory: for tests and small files; whole sessions are read with [`for_each_message`].
pub fn read_messages(
    path: &Path,
    want: Option<&[&str]>,
) -> Result<(Vec<RawMessage>, Option<String>), ReadError> {
    let mut out = Vec::new();
    let damage = for_each_message(
        path,
        |topic, _| want.is_none_or(|w| w.contains(&topic)),
        |m| {
            out.push(RawMessage {
                topic: m.topic.to_string(),
                schema_name: m.schema.to_string(),
                sequence: m.sequence,
                log_time_ns: m.log_time_ns,
                publish_time_ns: m.publish_time_ns,
                data: m.data.to_vec(),
            })
        },
    )?;
    Ok((out, damage))
}

/// The MCAP schema name of tracker (and any) transforms.
pub const TF_SCHEMA: &str = "tf2_msgs/msg/TFMessage";
/// The MCAP schema name of glove joints.
pub const JOINT_STATE_SCHEMA: &str = "sensor_msgs/msg/JointState";

/// The trackers' transforms: tf2's `/tf`, or the `/<device>/tf` of files recorded before
/// the trackers moved to it (never `/tf_static`).
pub fn is_device_tf(topic: &str, schema: &str) -> bool {
    schema == TF_SCHEMA
        && (topic == crate::encoding::rosbag2::TF_TOPIC
            || (topic.ends_with("/tf") && topic.matches('/').count() == 2))
}

/// The role of a station's frame of tracker frame `parent`: `tracker2/object` -> `object`
/// (several trackers share `/tf`), `object` as it is.
pub fn station_role<'a>(parent: &str, child: &'a str) -> &'a str {
    child.strip_prefix(parent).and_then(|r| r.strip_prefix('/')).filter(|r| !r.is_empty()).unwrap_or(child)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracker_topics_old_and_new() {
        assert!(is_device_tf("/tf", TF_SCHEMA));
        assert!(is_device_tf("/tracker/tf", TF_SCHEMA), "files before /tf");
        assert!(!is_device_tf("/tf_static", TF_SCHEMA));
        assert!(!is_device_tf("/tf", JOINT_STATE_SCHEMA));
        assert!(!is_device_tf("/a/b/tf", TF_SCHEMA));
        assert_eq!(station_role("tracker2", "tracker2/object"), "object");
        assert_eq!(station_role("tracker", "object"), "object");
        assert_eq!(station_role("tracker", "trackerx/object"), "trackerx/object");
        assert_eq!(station_role("tracker", "tracker/"), "tracker/");
    }

    /// A small session-like file: two channels, `n` messages, the given compression.
    fn sample_file(compression: Option<mcap::Compression>, n: u32) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .compression(compression)
                .chunk_size(Some(4096))
                .create(&mut out)
                .unwrap();
            let schema = w.add_schema("graspdb_msgs/msg/RawBytes", "ros2msg", b"uint8[] data").unwrap();
            let a = w.add_channel(schema, "/a", "cdr", &BTreeMap::new()).unwrap();
            let b = w.add_channel(schema, "/b", "cdr", &BTreeMap::new()).unwrap();
            for i in 0..n {
                let header = mcap::records::MessageHeader {
                    channel_id: if i % 3 == 0 { b } else { a },
                    sequence: i,
                    log_time: u64::from(i) * 1000,
                    publish_time: u64::from(i) * 1000,
                };
                let payload: Vec<u8> = (0..40u32).map(|k| (k * 7 + i) as u8).collect();
                w.write_to_known_channel(&header, &payload).unwrap();
            }
            w.finish().unwrap();
        }
        out.into_inner()
    }

    fn count(bytes: &[u8]) -> (u64, Option<String>) {
        let mut messages = 0;
        let damage = for_each_record_in(bytes, |r| {
            if matches!(r, Record::Message { .. }) {
                messages += 1;
            }
            ControlFlow::Continue(())
        })
        .unwrap();
        (messages, damage)
    }

    #[test]
    fn an_intact_file_reads_whole() {
        for c in [None, Some(mcap::Compression::Zstd)] {
            assert_eq!(count(&sample_file(c, 200)), (200, None));
        }
    }

    /// The failure CI found: a damaged length inside a chunk claimed ~2^56 bytes and the
    /// reader tried to allocate them. Now it is a damage report, and the records before it
    /// are still delivered.
    #[test]
    fn an_absurd_record_length_is_damage_not_an_allocation() {
        let mut bytes = sample_file(None, 200);
        // The first message record inside the first (uncompressed) chunk: opcode 0x05
        // followed by its u64 length, which is 2+4+8+8 + 40 = 62.
        let needle = [0x05u8, 62, 0, 0, 0, 0, 0, 0, 0];
        let at = bytes.windows(needle.len()).position(|w| w == needle).expect("a message record");
        // Damage the third message, not the first, so some arrive before the damage.
        let third = at + 2 * (9 + 62);
        assert_eq!(bytes[third..third + 9], needle);
        bytes[third + 1..third + 9].copy_from_slice(&0x00ff_0000_0000_0000u64.to_le_bytes());
        let (messages, damage) = count(&bytes);
        assert_eq!(messages, 2);
        assert!(damage.is_some());
    }

    /// Every single-byte flip of a compressed file gives a result or a damage report —
    /// never a panic or an abort — and never more messages than were written.
    #[test]
    fn no_single_byte_flip_crashes_the_reader() {
        let clean = sample_file(Some(mcap::Compression::Zstd), 120);
        for i in 0..clean.len() {
            for flip in [0xffu8, 0x80] {
                let mut bytes = clean.clone();
                bytes[i] ^= flip;
                let (messages, _) = count(&bytes);
                assert!(messages <= 120, "flip at {i}: {messages} messages");
            }
        }
    }
}
