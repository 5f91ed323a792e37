//! Derived files: channels computed from a session (per-frame hand postures, …) written as
//! an MCAP file of their own under `<data>/derived/<session-id>/`, so the session's file (and
//! its SHA-256, the download's `ETag`) never changes. The same conventions as a recording
//! (`ros2` profile, `ros2msg` schemas, CDR, zstd chunks, summary and indexes), so the same
//! readers open it; log and publish times are those of the source messages, so a viewer that
//! opens both files shows the results in step with the frames.
//!
//! The file is written as `<name>.mcap.partial`, synced, then renamed: a crash leaves either
//! the previous file or none, never a half-written one under the final name.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::encoding::{mcap_write_options, schema_id, MessageType, MESSAGE_ENCODING};
use crate::paths::DataDir;

/// Errors writing a derived file.
#[derive(Debug, thiserror::Error)]
pub enum DerivedError {
    #[error("cannot write {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("cannot write MCAP {path}: {source}")]
    Mcap { path: String, source: mcap::McapError },
    #[error("invalid derived file name {0:?} (letters, digits, '-', '_', '.')")]
    Name(String),
    #[error("message for channel {0}, but only {1} channels")]
    Channel(usize, usize),
}

/// One channel of a derived file.
#[derive(Debug, Clone)]
pub struct DerivedChannel {
    pub topic: String,
    pub message_type: MessageType,
    /// Channel metadata (e.g. the source topic).
    pub metadata: BTreeMap<String, String>,
}

/// One encoded message (CDR) for channel index `channel`.
#[derive(Debug, Clone)]
pub struct DerivedMessage {
    pub channel: usize,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// A written derived file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WrittenFile {
    /// Relative to the data directory.
    pub path: String,
    pub messages: u64,
    pub bytes: u64,
    pub sha256: String,
}

/// `derived/<session-id>/<name>.mcap`, relative to the data directory.
pub fn derived_rel_path(session_id: &str, name: &str) -> Result<String, DerivedError> {
    let ok = |s: &str| {
        !s.is_empty()
            && !s.starts_with('.')
            && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    };
    if !ok(name) || !ok(session_id) {
        return Err(DerivedError::Name(format!("{session_id}/{name}")));
    }
    Ok(format!("derived/{session_id}/{name}.mcap"))
}

/// The folder of a session's derived files.
pub fn derived_dir(data: &DataDir, session_id: &str) -> PathBuf {
    data.root().join("derived").join(session_id)
}

/// Writes `messages` (in log-time order, or any order: the MCAP index sorts) on `channels`
/// to `rel` under the data directory, with `metadata` records, atomically.
pub fn write_derived(
    data: &DataDir,
    rel: &str,
    channels: &[DerivedChannel],
    messages: &[DerivedMessage],
    metadata: &[(String, BTreeMap<String, String>)],
) -> Result<WrittenFile, DerivedError> {
    let path = data.resolve(rel);
    let partial = path.with_extension("mcap.partial");
    let result = write_file(&partial, channels, messages, metadata).and_then(|bytes| {
        std::fs::rename(&partial, &path).map_err(|source| io(&path, source))?;
        if let Some(dir) = path.parent() {
            // the rename itself is durable once the folder is synced
            File::open(dir).and_then(|d| d.sync_all()).map_err(|source| io(dir, source))?;
        }
        let sha256 = super::sha256_file(&path).map_err(|source| io(&path, source))?;
        Ok(WrittenFile { path: rel.to_string(), messages: messages.len() as u64, bytes, sha256 })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

fn io(path: &Path, source: std::io::Error) -> DerivedError {
    DerivedError::Io { path: path.display().to_string(), source }
}

fn write_file(
    path: &Path,
    channels: &[DerivedChannel],
    messages: &[DerivedMessage],
    metadata: &[(String, BTreeMap<String, String>)],
) -> Result<u64, DerivedError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| io(dir, source))?;
    }
    let shown = path.display().to_string();
    let mcap_err = |source| DerivedError::Mcap { path: shown.clone(), source };
    let file = File::create(path).map_err(|source| io(path, source))?;
    let mut writer =
        mcap_write_options().create(BufWriter::with_capacity(1 << 16, file)).map_err(mcap_err)?;
    let mut schema_ids = BTreeMap::new();
    let mut ids = Vec::with_capacity(channels.len());
    for c in channels {
        let schema = schema_id(&mut writer, &mut schema_ids, c.message_type).map_err(mcap_err)?;
        ids.push(writer.add_channel(schema, &c.topic, MESSAGE_ENCODING, &c.metadata).map_err(mcap_err)?);
    }
    for (name, entries) in metadata {
        writer
            .write_metadata(&mcap::records::Metadata { name: name.clone(), metadata: entries.clone() })
            .map_err(mcap_err)?;
    }
    for m in messages {
        let &channel_id = ids.get(m.channel).ok_or(DerivedError::Channel(m.channel, ids.len()))?;
        let header = MessageHeader {
            channel_id,
            sequence: m.sequence,
            log_time: m.log_time_ns,
            publish_time: m.publish_time_ns,
        };
        writer.write_to_known_channel(&header, &m.data).map_err(mcap_err)?;
    }
    writer.finish().map_err(mcap_err)?;
    let mut inner = writer.into_inner();
    inner.flush().map_err(|source| io(path, source))?;
    let file = inner.get_ref();
    file.sync_all().map_err(|source| io(path, source))?;
    Ok(file.metadata().map_err(|source| io(path, source))?.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::archive::read_messages;
    use crate::encoding::Message;
    use crate::encoding::{CdrWriter, Header, PostureResult};

    #[test]
    fn derived_file_reads_back_in_order_and_names_are_checked() {
        let tmp = tempfile::tempdir().unwrap();
        let data = DataDir::create(tmp.path()).unwrap();
        let sid = "0190a0a0-0000-7000-8000-000000000001";
        assert!(derived_rel_path(sid, "../x").is_err());
        assert!(derived_rel_path(sid, "").is_err());
        assert!(derived_rel_path("a/b", "x").is_err());
        let rel = derived_rel_path(sid, "posture-job7").unwrap();
        let channels = vec![DerivedChannel {
            topic: "/posture/camera_left/image".into(),
            message_type: MessageType::PostureResult,
            metadata: BTreeMap::from([("source_topic".into(), "/camera_left/image".into())]),
        }];
        let mut messages = Vec::new();
        for k in 0..5u32 {
            let m = PostureResult {
                header: Header::new(1_000 + u64::from(k), "camera_left"),
                source_topic: "/camera_left/image".into(),
                source_sequence: k,
                ok: k % 2 == 0,
                class_name: if k % 2 == 0 { "fist".into() } else { String::new() },
                ..Default::default()
            };
            let mut w = CdrWriter::new();
            m.encode(&mut w);
            messages.push(DerivedMessage {
                channel: 0,
                sequence: k,
                log_time_ns: 2_000 + u64::from(k),
                publish_time_ns: 1_000 + u64::from(k),
                data: w.into_bytes(),
            });
        }
        let meta =
            vec![("derived".to_string(), BTreeMap::from([("kind".to_string(), "posture".to_string())]))];
        let written = write_derived(&data, &rel, &channels, &messages, &meta).unwrap();
        assert_eq!(written.messages, 5);
        assert_eq!(written.sha256.len(), 64);
        let path = data.resolve(&rel);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), written.bytes);
        assert!(!path.with_extension("mcap.partial").exists());
        let (back, damage) = read_messages(&path, None).unwrap();
        assert!(damage.is_none());
        assert_eq!(back.len(), 5);
        for (k, m) in back.iter().enumerate() {
            assert_eq!(m.schema_name, "graspdb_msgs/msg/PostureResult");
            assert_eq!(m.log_time_ns, 2_000 + k as u64);
            let r = PostureResult::decode(&m.data).unwrap();
            assert_eq!(r.source_sequence, k as u32);
            assert_eq!(r.ok, k % 2 == 0);
        }
        // a message for a channel that does not exist fails and leaves the good file alone
        let bad = vec![DerivedMessage { channel: 3, ..messages[0].clone() }];
        assert!(matches!(
            write_derived(&data, &rel, &channels, &bad, &meta),
            Err(DerivedError::Channel(3, 1))
        ));
        assert_eq!(crate::archive::sha256_file(&path).unwrap(), written.sha256);
        assert!(!path.with_extension("mcap.partial").exists());
    }
}
