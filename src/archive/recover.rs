//! Recovery of sessions left in `recording` (a killed process, a power cut, a full disk).
//!
//! Every complete record of the unfinished file is rewritten into a finalised, indexed
//! MCAP next to it; the copy is read back and compared before it replaces the original.
//!
//! A session's data go by three names while it is recovered: `<id>.mcap` (the original,
//! later the copy), `<id>.mcap.recovering` (the copy being written) and `<id>.mcap.partial`
//! (the original moved aside). Any of them present means the session has data, and a
//! recovery killed at any step is finished by the next one (see [`SessionFiles::settle`]).
//! One process recovers at a time per data directory ([`RECOVERY_LOCK_FILE`]).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

use mcap::records::{MessageHeader, Record};
use serde::Serialize;

use super::read::{for_each_record, scan, ReadError};
use crate::catalog::{Catalog, CatalogError, SessionQuery, SessionState, StreamStats};
use crate::paths::DataDir;

/// The lock file, in the data directory, held while a session is recovered.
pub const RECOVERY_LOCK_FILE: &str = "recovery.lock";

/// Fault injection for tests and `tests/faults/`: `GRASPDB_RECOVERY_FAULT=<step>` ends the
/// process at that step of recovery, as a kill would (nothing after it runs).
pub const FAULT_ENV: &str = "GRASPDB_RECOVERY_FAULT";
/// `GRASPDB_RECOVERY_PAUSE=<step>:<ms>` sleeps at that step (to make recoverers overlap).
pub const PAUSE_ENV: &str = "GRASPDB_RECOVERY_PAUSE";
/// The exit status of a process ended by [`FAULT_ENV`].
pub const FAULT_EXIT_CODE: i32 = 86;
/// The steps of a recovery, in order: after the first message is handed to the copy, after
/// the copy is written and verified, after the original is moved to `.partial`, after the
/// copy is renamed to `<id>.mcap`, after `.partial` is removed (before the catalog row).
pub const RECOVERY_STEPS: [&str; 5] =
    ["copying", "copied", "original-moved", "copy-in-place", "original-removed"];

/// A point between two steps of recovery, where the test hooks act.
fn fault_point(step: &str) {
    if let Some(ms) = std::env::var(PAUSE_ENV)
        .ok()
        .and_then(|v| v.split_once(':').filter(|(s, _)| *s == step).and_then(|(_, ms)| ms.parse().ok()))
    {
        eprintln!("{PAUSE_ENV}: pausing {ms} ms at recovery step {step}");
        std::thread::sleep(Duration::from_millis(ms));
    }
    if std::env::var(FAULT_ENV).is_ok_and(|v| v == step) {
        eprintln!("{FAULT_ENV}: ending the process at recovery step {step}");
        std::process::exit(FAULT_EXIT_CODE);
    }
}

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
    /// Why the original stopped being readable (None: it ended at a record boundary).
    pub damage: Option<String>,
    /// How the original ended, in words (also the session's note).
    pub ending: Option<String>,
    pub skipped: Option<String>,
}

/// Counts of a rewrite.
#[derive(Debug, Clone, Default)]
pub struct RewriteStats {
    pub messages: u64,
    pub damage: Option<String>,
    /// The original had its footer: the recorder finished the file.
    pub footer: bool,
}

impl RewriteStats {
    /// How the original ended, in words.
    pub fn ending(&self) -> String {
        match (&self.damage, self.footer) {
            (Some(d), _) => format!("the file was cut off: {d}"),
            (None, true) => "the file was complete, with its footer; the catalog row was not".into(),
            (None, false) => "the file ends after its last whole record, without summary or footer".into(),
        }
    }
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
                    let written =
                        writer.write_to_known_channel(&MessageHeader { channel_id, ..header }, &data);
                    if stats.messages == 1 {
                        fault_point("copying");
                    }
                    written
                }
                None => Ok(()),
            },
            // The note of an earlier recovery is not carried over: this copy gets its own.
            Record::Metadata(m) if m.name == "recovery" => Ok(()),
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
    stats.damage = damage;
    // The end magic follows the footer: only a finished file ends with it.
    stats.footer = stats.damage.is_none()
        && ends_with_magic(src).map_err(|source| RecoveryError::Io { path: src.to_path_buf(), source })?;
    let note = BTreeMap::from([
        ("recovered_messages".to_string(), stats.messages.to_string()),
        ("damage".to_string(), stats.damage.clone().unwrap_or_default()),
        ("ending".to_string(), stats.ending()),
    ]);
    writer
        .write_metadata(&mcap::records::Metadata { name: "recovery".into(), metadata: note })
        .map_err(write_err)?;
    writer.finish().map_err(write_err)?;
    drop(writer);
    sync.sync_all().map_err(io_err)?;
    Ok(stats)
}

/// The copy must be a complete MCAP holding exactly the messages written.
fn verify(dst: &Path, expected: u64) -> Result<super::FileSummary, RecoveryError> {
    let (summary, found) = verify_whole(dst)?;
    if found != expected {
        return Err(RecoveryError::Verify {
            path: dst.to_path_buf(),
            detail: format!("{found} messages read back, {expected} written"),
        });
    }
    Ok(summary)
}

/// A complete MCAP: read to its end without damage, with a summary that counts the
/// messages read. Returns the scan and the message count.
fn verify_whole(path: &Path) -> Result<(super::FileSummary, u64), RecoveryError> {
    // Cheap first: a finished file ends with the magic (an unfinished one is not read whole).
    if !ends_with_magic(path).map_err(io_error(path))? {
        return Err(RecoveryError::Verify { path: path.to_path_buf(), detail: "no end magic".into() });
    }
    let summary = scan(path)?;
    let found: u64 = summary.channels.iter().map(|c| c.messages).sum();
    let indexed = read_summary(path)?;
    let indexed_count = indexed.and_then(|s| s.stats.map(|st| st.message_count)).ok_or_else(|| {
        RecoveryError::Verify { path: path.to_path_buf(), detail: "no summary statistics".into() }
    })?;
    if summary.damage.is_some() || found != indexed_count {
        return Err(RecoveryError::Verify {
            path: path.to_path_buf(),
            detail: format!(
                "{found} messages read back, {indexed_count} in the summary ({:?})",
                summary.damage
            ),
        });
    }
    Ok((summary, found))
}

/// The summary section of a finished file, read from its end (footer, then the summary
/// records): memory in the size of the summary, not of the file.
fn read_summary(path: &Path) -> Result<Option<mcap::Summary>, RecoveryError> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let mut file = File::open(path).map_err(io_error(path))?;
    let options = SummaryReaderOptions::default().with_record_length_limit(super::read::RECORD_LENGTH_LIMIT);
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        let event =
            event.map_err(|e| RecoveryError::Verify { path: path.to_path_buf(), detail: e.to_string() })?;
        match event {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(io_error(path))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(io_error(path))?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish())
}

fn ends_with_magic(path: &Path) -> std::io::Result<bool> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = File::open(path)?;
    let len = file.metadata()?.len();
    let magic = mcap::MAGIC;
    if len < 2 * magic.len() as u64 {
        return Ok(false);
    }
    file.seek(SeekFrom::Start(len - magic.len() as u64))?;
    let mut end = vec![0u8; magic.len()];
    file.read_exact(&mut end)?;
    Ok(end == magic)
}

/// A recovered copy, verified.
struct Recovered {
    summary: super::FileSummary,
    messages: u64,
    damage: Option<String>,
    ending: String,
}

/// The copy recovery wrote and finished at `path`, if that is what the file is: complete
/// and carrying recovery's note. Anything else (absent, cut off, a recorder's file) is None.
fn finished_copy(path: &Path) -> Option<Recovered> {
    if !path.exists() {
        return None;
    }
    let (summary, messages) = match verify_whole(path) {
        Ok(v) => v,
        Err(e) => {
            tracing::debug!("{} is not a finished copy: {e}", path.display());
            return None;
        }
    };
    let note = summary.metadata.iter().rev().find(|(name, _)| name == "recovery")?.1.clone();
    let damage = note.get("damage").filter(|d| !d.is_empty()).cloned();
    let ending = note
        .get("ending")
        .cloned()
        .unwrap_or_else(|| RewriteStats { messages, damage: damage.clone(), footer: false }.ending());
    Some(Recovered { summary, messages, damage, ending })
}

/// The names a session's data have during its recovery.
struct SessionFiles {
    /// `<id>.mcap`: the recorder's file, and the finished copy once it is in place.
    original: PathBuf,
    /// `<id>.mcap.recovering`: the copy being written.
    recovering: PathBuf,
    /// `<id>.mcap.partial`: the original, moved aside while the copy takes its name.
    partial: PathBuf,
}

impl SessionFiles {
    fn of(original: &Path) -> Self {
        Self {
            original: original.to_path_buf(),
            recovering: original.with_extension("mcap.recovering"),
            partial: original.with_extension("mcap.partial"),
        }
    }

    fn any_exists(&self) -> bool {
        [&self.original, &self.recovering, &self.partial].iter().any(|p| p.exists())
    }

    /// The size of the data as recorded (the original, wherever it is now).
    fn recorded_bytes(&self) -> u64 {
        if self.partial.exists() {
            file_len(&self.partial)
        } else if self.original.exists() {
            file_len(&self.original)
        } else {
            file_len(&self.recovering)
        }
    }

    /// Leaves exactly one file, the verified copy at `<id>.mcap`, from whatever state an
    /// earlier recovery was killed in:
    /// - only `.recovering`: if finished it is the copy, else it is all there is of the
    ///   original, so it is treated as one (moved to `.partial`);
    /// - `.partial` present: it is the original; the copy is a finished `.recovering`
    ///   (killed between the renames), else a finished `<id>.mcap` (killed before
    ///   `.partial` was removed), else it is made again from `.partial`;
    /// - only `<id>.mcap`: a finished copy whose catalog row was not written is kept;
    ///   otherwise it is the original and is copied (a finished `.recovering` beside it is
    ///   used as the copy), moved aside, replaced, removed.
    fn settle(&self) -> Result<Recovered, RecoveryError> {
        if !self.original.exists() && !self.partial.exists() {
            if let Some(done) = finished_copy(&self.recovering) {
                rename(&self.recovering, &self.original)?;
                sync_parent(&self.original)?;
                return Ok(done);
            }
            rename(&self.recovering, &self.partial)?;
        }
        if self.partial.exists() {
            let done = if let Some(done) = finished_copy(&self.recovering) {
                rename(&self.recovering, &self.original)?;
                done
            } else if let Some(done) = finished_copy(&self.original) {
                done
            } else {
                let done = self.copy_of(&self.partial)?;
                rename(&self.recovering, &self.original)?;
                done
            };
            sync_parent(&self.original)?;
            remove(&self.partial)?;
            remove_if_present(&self.recovering)?;
            sync_parent(&self.original)?;
            return Ok(done);
        }
        if let Some(done) = finished_copy(&self.original) {
            remove_if_present(&self.recovering)?;
            return Ok(done);
        }
        let done = match finished_copy(&self.recovering) {
            Some(done) => done,
            None => self.copy_of(&self.original)?,
        };
        fault_point("copied");
        // Swap: the original is kept under another name until the copy is in place.
        rename(&self.original, &self.partial)?;
        fault_point("original-moved");
        rename(&self.recovering, &self.original)?;
        sync_parent(&self.original)?;
        fault_point("copy-in-place");
        remove(&self.partial)?;
        sync_parent(&self.original)?;
        fault_point("original-removed");
        Ok(done)
    }

    /// Writes `.recovering` from `src` and verifies it.
    fn copy_of(&self, src: &Path) -> Result<Recovered, RecoveryError> {
        let stats = recover_file(src, &self.recovering)?;
        let summary = verify(&self.recovering, stats.messages)?;
        Ok(Recovered { summary, messages: stats.messages, ending: stats.ending(), damage: stats.damage })
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecoveryError {
    let path = path.to_path_buf();
    move |source| RecoveryError::Io { path, source }
}

fn rename(from: &Path, to: &Path) -> Result<(), RecoveryError> {
    std::fs::rename(from, to).map_err(io_error(from))
}

fn remove(path: &Path) -> Result<(), RecoveryError> {
    std::fs::remove_file(path).map_err(io_error(path))
}

fn remove_if_present(path: &Path) -> Result<(), RecoveryError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_error(path)(e)),
        _ => Ok(()),
    }
}

/// Makes the renames and removals in the file's directory durable.
fn sync_parent(path: &Path) -> Result<(), RecoveryError> {
    match path.parent() {
        Some(dir) => File::open(dir).and_then(|d| d.sync_all()).map_err(io_error(dir)),
        None => Ok(()),
    }
}

/// The data directory's recovery lock, held while one session is recovered.
struct RecoveryLock {
    _held: File,
}

impl RecoveryLock {
    /// Takes the lock, waiting (with a message) while another process holds it.
    fn acquire(data_dir: &DataDir) -> Result<Self, RecoveryError> {
        let path = data_dir.root().join(RECOVERY_LOCK_FILE);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_error(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                tracing::warn!(
                    "another process is recovering a session in {}; waiting for it",
                    data_dir.root().display()
                );
                file.lock().map_err(io_error(&path))?;
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_error(&path)(e)),
        }
        Ok(Self { _held: file })
    }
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
///
/// Takes the data directory's recovery lock (waiting for another recoverer), then
/// re-reads the session: one another process ended meanwhile is left as it is.
pub fn recover_session(
    data_dir: &DataDir,
    catalog: &mut Catalog,
    id: &str,
    note: Option<&str>,
) -> Result<RecoveryReport, RecoveryError> {
    let _lock = RecoveryLock::acquire(data_dir)?;
    let session = catalog.session(id)?;
    let path = data_dir.resolve(&session.mcap_path);
    let files = SessionFiles::of(&path);
    let mut report = RecoveryReport {
        session: id.to_string(),
        file: path.clone(),
        messages: 0,
        original_bytes: files.recorded_bytes(),
        recovered_bytes: 0,
        damage: None,
        ending: None,
        skipped: None,
    };
    if session.state != SessionState::Recording {
        report.skipped =
            Some(format!("already {} (another process ended or recovered it)", session.state.as_str()));
        return Ok(report);
    }
    if !files.any_exists() {
        let why = "session file missing: nothing was recorded";
        catalog.fail_session(id, session.checkpoint_ns.unwrap_or(session.started_ns), why)?;
        report.skipped = Some(why.into());
        return Ok(report);
    }
    let recovered = files.settle()?;
    let summary = &recovered.summary;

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
    let stopped_ns = last_ns.unwrap_or(session.started_ns);
    let sha = super::sha256_file(&path).map_err(io_error(&path))?;
    let recovered_bytes = file_len(&path);
    let error = note
        .map(str::to_string)
        .unwrap_or_else(|| format!("recovered after an unfinished recording ({})", recovered.ending));
    catalog.finish_session(
        id,
        SessionState::Interrupted,
        stopped_ns,
        recovered_bytes,
        &sha,
        &streams,
        Some(&error),
    )?;
    tracing::warn!(session = id, messages = recovered.messages, "recovered an unfinished session");
    report.messages = recovered.messages;
    report.recovered_bytes = recovered_bytes;
    report.damage = recovered.damage;
    report.ending = Some(recovered.ending);
    Ok(report)
}

/// `/tracker/clock` -> `tracker`; a session-wide topic (`/tf`, `/tf_static`, `/events`) -> ``.
fn device_of(topic: &str) -> String {
    match topic.trim_start_matches('/').split_once('/') {
        Some((device, _)) => device.to_string(),
        None => String::new(),
    }
}

/// Recovers every session left in `recording` whose file no live recorder holds.
pub fn recover_all(data_dir: &DataDir, catalog: &mut Catalog) -> Result<Vec<RecoveryReport>, RecoveryError> {
    let recording = SessionQuery { state: Some(SessionState::Recording), ..Default::default() };
    let mut reports = Vec::new();
    for session in catalog.query_sessions(&recording)?.into_iter().map(|s| s.session) {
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
                    ending: None,
                    skipped: Some(e.to_string()),
                });
            }
        }
    }
    Ok(reports)
}

/// Sessions kept as written: indexed once there is room.
/// Where the cause ends in the error of a session kept as written.
pub const NOT_INDEXED: &str = "; not indexed (";

/// Indexes the files of sessions kept as written after a writer failure (see
/// `capture::ActiveSession::stop`) now that there is room: each becomes `interrupted`, its error
/// keeping the cause. Sessions still without room are reported as skipped.
pub fn index_kept_files(data_dir: &DataDir, catalog: &mut Catalog) -> Vec<RecoveryReport> {
    let kept = match catalog.sessions_kept_as_written() {
        Ok(k) => k,
        Err(e) => {
            tracing::error!("cannot list the sessions kept as written: {e}");
            return Vec::new();
        }
    };
    let mut reports = Vec::new();
    for (id, error) in kept {
        let path = match catalog.session(&id) {
            Ok(s) => data_dir.resolve(&s.mcap_path),
            Err(e) => {
                tracing::error!(session = %id, "{e}");
                continue;
            }
        };
        let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        let dir = path.parent().unwrap_or(data_dir.root());
        let cause = error.as_deref().and_then(|e| e.split(NOT_INDEXED).next()).unwrap_or("the writer failed");
        let note = format!("{cause}; indexed at a later start");
        let result = room_for_copy(dir, len)
            .and_then(|()| recover_session(data_dir, catalog, &id, Some(&note)).map_err(|e| e.to_string()));
        match result {
            Ok(r) => reports.push(r),
            Err(why) => reports.push(RecoveryReport {
                session: id.clone(),
                file: path.clone(),
                messages: 0,
                original_bytes: len,
                recovered_bytes: 0,
                damage: None,
                ending: None,
                skipped: Some(format!("kept as written, not indexed yet: {why}")),
            }),
        }
    }
    reports
}

/// Per stream, what the file holds (scanned) with the recorder's drops, errors and gaps.
pub fn readable_streams(scanned: &super::FileSummary, recorded: Vec<StreamStats>) -> Vec<StreamStats> {
    recorded
        .into_iter()
        .map(|s| match scanned.channels.iter().find(|c| c.topic == s.topic) {
            Some(c) => StreamStats {
                messages: c.messages,
                bytes: c.bytes,
                first_log_ns: c.first_log_ns,
                last_log_ns: c.last_log_ns,
                ..s
            },
            None => StreamStats { messages: 0, bytes: 0, first_log_ns: None, last_log_ns: None, ..s },
        })
        .collect()
}

/// Bytes an unprivileged process may still write on the file system holding `path`.
// fsblkcnt_t and c_ulong are u64 on 64-bit Linux, narrower elsewhere.
#[allow(clippy::useless_conversion)]
pub fn free_bytes(path: &Path) -> Option<u64> {
    let st = nix::sys::statvfs::statvfs(path).ok()?;
    Some(u64::from(st.blocks_available()).saturating_mul(u64::from(st.fragment_size())))
}

/// The largest file this process may write (RLIMIT_FSIZE), when limited.
pub fn file_size_limit() -> Option<u64> {
    use nix::sys::resource::{getrlimit, Resource, RLIM_INFINITY};
    let (soft, _hard) = getrlimit(Resource::RLIMIT_FSIZE).ok()?;
    (soft != RLIM_INFINITY).then_some(soft)
}

/// Whether a copy of `len` bytes (recovery's indexed rewrite of a session file) fits: in the
/// free space of `dir` and under the file-size limit, with room to spare for the catalog.
pub fn room_for_copy(dir: &Path, len: u64) -> Result<(), String> {
    let needed = len.saturating_add(len / 8).saturating_add(4 << 20);
    if let Some(limit) = file_size_limit() {
        if needed > limit {
            return Err(format!("a copy of {len} bytes would pass the file-size limit of {limit} bytes"));
        }
    }
    match free_bytes(dir) {
        Some(free) if free < needed => {
            Err(format!("{free} bytes free on the disk, a copy of {len} bytes needs about {needed}"))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::NewSession;

    /// An MCAP writer of `n` small messages on one channel, written to `path`.
    fn write_messages(path: &Path, n: u32) -> mcap::Writer<BufWriter<File>> {
        let file = File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new().chunk_size(Some(2048)).create(BufWriter::new(file)).unwrap();
        let schema = w.add_schema("graspdb_msgs/msg/RawBytes", "ros2msg", b"uint8[] data").unwrap();
        let channel = w.add_channel(schema, "/tracker/tf", "cdr", &BTreeMap::new()).unwrap();
        for i in 0..n {
            let header = MessageHeader {
                channel_id: channel,
                sequence: i,
                log_time: 1_000 + u64::from(i),
                publish_time: 0,
            };
            w.write_to_known_channel(&header, &[i as u8; 64]).unwrap();
        }
        w
    }

    fn new_session(data: &DataDir, catalog: &Catalog, id: &str) -> PathBuf {
        let sc = catalog.ensure_scenario("demo").unwrap();
        let su = catalog.ensure_subject("s01").unwrap();
        let rel = format!("sessions/{id}.mcap");
        catalog
            .create_session(&NewSession {
                id,
                scenario_id: sc.id,
                subject_id: su.id,
                labels: &BTreeMap::new(),
                started_ns: 10,
                mcap_path: &rel,
            })
            .unwrap();
        data.resolve(&rel)
    }

    /// Issue 12, item 6: a file without its footer got the note "file was complete". The
    /// note now says how the original ended: finished with a footer, ending at a record
    /// boundary without summary or footer, or cut off inside a record.
    #[test]
    fn the_note_says_how_the_original_ended() {
        let dir = tempfile::tempdir().unwrap();
        let data = DataDir::create(dir.path()).unwrap();
        let mut catalog = Catalog::open(&data.catalog()).unwrap();

        let finished = new_session(&data, &catalog, "finished");
        write_messages(&finished, 300).finish().unwrap();

        // Flushed (chunks closed, as the recorder does) but never finished: a file that ends
        // at a record boundary with no summary or footer.
        let unfooted = new_session(&data, &catalog, "unfooted");
        let mut w = write_messages(&unfooted, 300);
        w.flush().unwrap();
        let flushed = std::fs::read(&unfooted).unwrap();
        drop(w);
        std::fs::write(&unfooted, &flushed).unwrap();

        // The same cut two thirds of the way in (inside a chunk or its index).
        let cut = new_session(&data, &catalog, "cut");
        std::fs::write(&cut, &flushed[..flushed.len() * 2 / 3]).unwrap();

        let reports = recover_all(&data, &mut catalog).unwrap();
        assert_eq!(reports.len(), 3);
        assert!(reports.iter().all(|r| r.skipped.is_none()), "{reports:?}");
        let note = |id: &str| catalog.session(id).unwrap().error.unwrap();
        assert!(note("finished").contains("complete, with its footer"), "{}", note("finished"));
        let unfooted_note = note("unfooted");
        assert!(unfooted_note.contains("without summary or footer"), "{unfooted_note}");
        assert!(!unfooted_note.contains("complete"), "{unfooted_note}");
        assert!(note("cut").contains("cut off"), "{}", note("cut"));
        let count = |id: &str| -> u64 {
            assert_eq!(catalog.session(id).unwrap().state, SessionState::Interrupted);
            catalog.session_streams(id).unwrap().iter().map(|s| s.messages).sum()
        };
        assert_eq!(count("finished"), 300);
        assert_eq!(count("unfooted"), 300);
        assert!((100..300).contains(&count("cut")), "{}", count("cut"));
    }

    #[test]
    fn free_space_of_a_real_directory_is_known_and_a_huge_copy_does_not_fit() {
        let dir = tempfile::tempdir().unwrap();
        assert!(free_bytes(dir.path()).is_some());
        let err = room_for_copy(dir.path(), u64::MAX / 2).unwrap_err();
        assert!(err.contains("bytes"), "{err}");
        assert!(room_for_copy(dir.path(), 0).is_ok() || free_bytes(dir.path()).unwrap() < (4 << 20));
    }
}
