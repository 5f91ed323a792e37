//! Recovery of sessions left in `recording` (a killed process, a power cut, a full disk).
//!
//! Every complete record of the unfinished file is rewritten into a finalised, indexed
//! MCAP next to it; the copy is read back and compared before it replaces the original.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use serde::Serialize;

use super::read::{for_each_record, scan, ReadError};
use crate::catalog::{Catalog, CatalogError, SessionFilter, SessionState, StreamStats};
use crate::paths::DataDir;

/// Errors of recovery.
#[derive(Debug, thiserror::Error)]
pub enum RecoveryError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("writing the recovered copy {path}: {source}")]
    Write { path: PathBuf, source: mcap::McapError },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("the recovered copy {path} does not verify: {detail}")]
    Verify { path: PathBuf, detail: String },
    #[error(transparent)]
    Catalog(#[from] CatalogError),
}

/// What recovery did to one session.
#[derive(Debug, Clone, Serialize)]
pub struct RecoveryReport {
    pub session: String,
    pub file: PathBuf,
    pub messages: u64,
    pub original_bytes: u64,
    pub recovered_bytes: u64,
    /// Why the original stopped being readable (None: it was complete after all).
    pub damage: Option<String>,
    pub skipped: Option<String>,
}

/// Counts of a rewrite.
#[derive(Debug, Clone, Default)]
pub struct RewriteStats {
    pub messages: u64,
    pub damage: Option<String>,
}

/// Rewrites every complete record of `src` into a finished MCAP at `dst`.
pub fn recover_file(src: &Path, dst: &Path) -> Result<RewriteStats, RecoveryError> {
    let io_err = |source| RecoveryError::Io { path: dst.to_path_buf(), source };
    let write_err = |source| RecoveryError::Write { path: dst.to_path_buf(), source };
    let file = OpenOptions::new().write(true).create(true).truncate(true).open(dst).map_err(io_err)?;
    let sync = file.try_clone().map_err(io_err)?;
    let options = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("graspdb ", env!("CARGO_PKG_VERSION"), " (recovered)"))
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20));
    let mut writer = options.create(BufWriter::new(file)).map_err(write_err)?;
    let mut schema_map: BTreeMap<u16, u16> = BTreeMap::new();
    let mut channel_map: BTreeMap<u16, u16> = BTreeMap::new();
    let mut stats = RewriteStats::default();
    let mut failure: Option<mcap::McapError> = None;
    let damage = for_each_record(src, |record| {
        if failure.is_some() {
            return;
        }
        let result = match record {
            Record::Schema { header, data } => {
                writer.add_schema(&header.name, &header.encoding, &data).map(|id| {
                    schema_map.insert(header.id, id);
                })
            }
            Record::Channel(c) => {
                let schema_id =
                    if c.schema_id == 0 { 0 } else { schema_map.get(&c.schema_id).copied().unwrap_or(0) };
                writer.add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata).map(|id| {
                    channel_map.insert(c.id, id);
                })
            }
            Record::Message { header, data } => match channel_map.get(&header.channel_id) {
                Some(&channel_id) => {
                    stats.messages += 1;
                    writer.write_to_known_channel(&MessageHeader { channel_id, ..header }, &data)
                }
                None => Ok(()),
            },
            Record::Metadata(m) => writer.write_metadata(&m),
            _ => Ok(()),
        };
        if let Err(e) = result {
            failure = Some(e);
        }
    })?;
    if let Some(e) = failure {
        return Err(write_err(e));
    }
    let note = BTreeMap::from([
        ("recovered_messages".to_string(), stats.messages.to_string()),
        ("damage".to_string(), damage.clone().unwrap_or_default()),
    ]);
    writer
        .write_metadata(&mcap::records::Metadata { name: "recovery".into(), metadata: note })
        .map_err(write_err)?;
    writer.finish().map_err(write_err)?;
    drop(writer);
    sync.sync_all().map_err(io_err)?;
    stats.damage = damage;
    Ok(stats)
}

/// The copy must be a complete MCAP holding exactly the messages written.
fn verify(dst: &Path, expected: u64) -> Result<super::FileSummary, RecoveryError> {
    let summary = scan(dst)?;
    let found: u64 = summary.channels.iter().map(|c| c.messages).sum();
    let bytes = std::fs::read(dst).map_err(|source| RecoveryError::Io { path: dst.to_path_buf(), source })?;
    let indexed = mcap::Summary::read(&bytes)
        .map_err(|e| RecoveryError::Verify { path: dst.to_path_buf(), detail: e.to_string() })?;
    let indexed_count = indexed.and_then(|s| s.stats.map(|st| st.message_count)).ok_or_else(|| {
        RecoveryError::Verify { path: dst.to_path_buf(), detail: "no summary statistics".into() }
    })?;
    if summary.damage.is_some() || found != expected || indexed_count != expected {
        return Err(RecoveryError::Verify {
            path: dst.to_path_buf(),
            detail: format!(
                "{found} messages read back, {indexed_count} in the summary, {expected} written ({:?})",
                summary.damage
            ),
        });
    }
    Ok(summary)
}

/// True when another process still holds the session file (a live recording).
fn held_by_recorder(path: &Path) -> bool {
    match File::open(path) {
        Ok(f) => matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock)),
        Err(_) => false,
    }
}

fn file_len(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

/// Recovers one session in `recording` state; `note` is stored as its error text.
pub fn recover_session(
    data_dir: &DataDir,
    catalog: &mut Catalog,
    id: &str,
    note: Option<&str>,
) -> Result<RecoveryReport, RecoveryError> {
    let session = catalog.session(id)?;
    let path = data_dir.resolve(&session.mcap_path);
    let original_bytes = file_len(&path);
    let mut report = RecoveryReport {
        session: id.to_string(),
        file: path.clone(),
        messages: 0,
        original_bytes,
        recovered_bytes: 0,
        damage: None,
        skipped: None,
    };
    if !path.exists() {
        let why = "session file missing: nothing was recorded";
        catalog.fail_session(id, session.checkpoint_ns.unwrap_or(session.started_ns), why)?;
        report.skipped = Some(why.into());
        return Ok(report);
    }
    let tmp = path.with_extension("mcap.recovering");
    let stats = recover_file(&path, &tmp)?;
    let summary = verify(&tmp, stats.messages)?;
    // Swap: the original is kept under another name until the copy is in place.
    let partial = path.with_extension("mcap.partial");
    let io_err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| RecoveryError::Io { path: p, source }
    };
    std::fs::rename(&path, &partial).map_err(io_err(&path))?;
    std::fs::rename(&tmp, &path).map_err(io_err(&tmp))?;
    if let Some(dir) = path.parent() {
        File::open(dir).and_then(|d| d.sync_all()).map_err(io_err(dir))?;
    }
    std::fs::remove_file(&partial).map_err(io_err(&partial))?;

    let checkpointed = catalog.session_streams(id)?;
    let streams: Vec<StreamStats> = summary
        .channels
        .iter()
        .map(|c| {
            let before = checkpointed.iter().find(|s| s.topic == c.topic);
            StreamStats {
                topic: c.topic.clone(),
                device: before.map_or_else(|| device_of(&c.topic), |b| b.device.clone()),
                message_type: c.schema_name.clone(),
                messages: c.messages,
                bytes: c.bytes,
                drops: before.map_or(0, |b| b.drops),
                decode_errors: before.map_or(0, |b| b.decode_errors),
                gaps: before.map_or(0, |b| b.gaps),
                first_log_ns: c.first_log_ns,
                last_log_ns: c.last_log_ns,
                clock: before.and_then(|b| b.clock.clone()),
            }
        })
        .collect();
    let last_ns = streams.iter().filter_map(|s| s.last_log_ns).max();
    let stopped_ns = last_ns.map_or(session.started_ns, |t| i64::try_from(t).unwrap_or(i64::MAX));
    let sha = super::sha256_file(&path).map_err(io_err(&path))?;
    let recovered_bytes = file_len(&path);
    let error = note.map(str::to_string).unwrap_or_else(|| {
        format!(
            "recovered after an unfinished recording ({})",
            stats.damage.as_deref().unwrap_or("file was complete")
        )
    });
    catalog.finish_session(
        id,
        SessionState::Interrupted,
        stopped_ns,
        recovered_bytes,
        &sha,
        &streams,
        Some(&error),
    )?;
    tracing::warn!(session = id, messages = stats.messages, "recovered an unfinished session");
    report.messages = stats.messages;
    report.recovered_bytes = recovered_bytes;
    report.damage = stats.damage;
    Ok(report)
}

/// `/tracker/tf` -> `tracker`.
fn device_of(topic: &str) -> String {
    topic.trim_start_matches('/').split('/').next().unwrap_or("").to_string()
}

/// Recovers every session left in `recording` whose file no live recorder holds.
pub fn recover_all(data_dir: &DataDir, catalog: &mut Catalog) -> Result<Vec<RecoveryReport>, RecoveryError> {
    let filter = SessionFilter { state: Some(SessionState::Recording), ..Default::default() };
    let mut reports = Vec::new();
    for session in catalog.list_sessions(&filter)? {
        let path = data_dir.resolve(&session.mcap_path);
        if held_by_recorder(&path) {
            continue;
        }
        match recover_session(data_dir, catalog, &session.id, None) {
            Ok(r) => reports.push(r),
            // One bad file must not stop the others; it stays `recording` for the next try.
            Err(e) => {
                tracing::error!(session = %session.id, "recovery failed: {e}");
                reports.push(RecoveryReport {
                    session: session.id.clone(),
                    file: path.clone(),
                    messages: 0,
                    original_bytes: file_len(&path),
                    recovered_bytes: 0,
                    damage: None,
                    skipped: Some(e.to_string()),
                });
            }
        }
    }
    Ok(reports)
}
