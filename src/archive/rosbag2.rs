//! A session as a rosbag2 folder: the MCAP file and a `metadata.yaml`, which is what
//! `ros2 bag play <folder>` and `ros2 bag info <folder>` open on every distro (Humble's
//! reader needs the folder; newer ones also open the `.mcap` alone).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::read::scan;
use super::ExportError;
use crate::encoding::rosbag2::{BagMetadata, BagTopic};

/// What was written.
#[derive(Debug, Clone, Serialize)]
pub struct Rosbag2Folder {
    pub folder: PathBuf,
    /// The MCAP inside (a hard link to the session file, or a copy across file systems).
    pub file: PathBuf,
    pub linked: bool,
    pub messages: u64,
    pub topics: usize,
}

/// Writes `folder` (created; it may exist only as an empty folder) with the session `file`
/// in it and a `metadata.yaml` of the file's channels and counts as read now, so a file
/// without a `rosbag2` record (recovered, or older) gets one too.
pub fn export_folder(file: &Path, folder: &Path) -> Result<Rosbag2Folder, ExportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError::Io { path, source }
    };
    let summary = scan(file)?;
    if let Some(damage) = &summary.damage {
        return Err(ExportError::Unusable {
            path: file.to_path_buf(),
            detail: format!("damaged ({damage}); recover it first"),
        });
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| ExportError::Unusable { path: file.to_path_buf(), detail: "no file name".into() })?;
    if !super::empty_folder(folder).map_err(io(folder))? {
        return Err(ExportError::NotEmpty { path: folder.to_path_buf() });
    }
    let first = summary.channels.iter().filter_map(|c| c.first_log_ns).min().unwrap_or(0);
    let last = summary.channels.iter().filter_map(|c| c.last_log_ns).max().unwrap_or(first);
    let session = summary
        .metadata
        .iter()
        .find(|(n, _)| n == "session")
        .and_then(|(_, m)| m.get("session_id").cloned())
        .unwrap_or_default();
    let bag = BagMetadata {
        file_name: &name,
        starting_time_ns: first,
        duration_ns: last.saturating_sub(first),
        topics: summary
            .channels
            .iter()
            .map(|c| BagTopic { name: &c.topic, type_name: &c.schema_name, message_count: c.messages })
            .collect(),
        custom_data: std::iter::once(("graspdb.session".to_string(), session)).collect(),
    };
    let inside = folder.join(&name);
    let linked = match std::fs::hard_link(file, &inside) {
        Ok(()) => true,
        Err(_) => {
            std::fs::copy(file, &inside).map_err(io(&inside))?;
            false
        }
    };
    let yaml = folder.join("metadata.yaml");
    std::fs::write(&yaml, bag.metadata_yaml()).map_err(io(&yaml))?;
    Ok(Rosbag2Folder {
        folder: folder.to_path_buf(),
        file: inside,
        linked,
        messages: bag.message_count(),
        topics: bag.topics.len(),
    })
}
