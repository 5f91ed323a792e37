//! Streaming reads of a session file, tolerant of a missing end (for recovery).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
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

/// Every record of a file in order, with chunks opened; stops at the first damaged
/// record and reports it (so an unfinished file yields all its complete records).
pub fn for_each_record(path: &Path, mut f: impl FnMut(Record<'_>)) -> Result<Option<String>, ReadError> {
    let io_err = |source| ReadError::Io { path: path.display().to_string(), source };
    let mut file = File::open(path).map_err(io_err)?;
    let options = LinearReaderOptions::default().with_skip_end_magic(true);
    let mut reader = LinearReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let read = file.read(reader.insert(n)).map_err(io_err)?;
                reader.notify_read(read);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => match mcap::parse_record(opcode, data) {
                Ok(record) => f(record),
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

/// Every message of the topics selected by `want` (all when None), in file order.
pub fn read_messages(
    path: &Path,
    want: Option<&[&str]>,
) -> Result<(Vec<RawMessage>, Option<String>), ReadError> {
    let mut ch = Channels::default();
    let mut out = Vec::new();
    let damage = for_each_record(path, |record| {
        ch.note(&record);
        if let Record::Message { header, data } = record {
            if let Some((topic, schema)) = ch.resolve(header.channel_id) {
                if want.is_none_or(|w| w.contains(&topic)) {
                    out.push(RawMessage {
                        topic: topic.to_string(),
                        schema_name: schema.to_string(),
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: data.into_owned(),
                    });
                }
            }
        }
    })?;
    Ok((out, damage))
}
