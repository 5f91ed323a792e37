//! Reading archived sessions (MCAP), recovery of unfinished files, rosbag2 folders and
//! BIDS-Motion datasets.

pub mod bids;
pub mod calibration;
pub mod derived;
pub mod import;
pub mod read;
pub mod recover;
pub mod rosbag2;
pub mod trajectory;

use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use read::{read_messages, scan, ChannelSummary, FileSummary, RawMessage};
pub use recover::{recover_all, recover_file, recover_session, RecoveryError, RecoveryReport};

/// Errors writing a session as a folder of another format (rosbag2, BIDS).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Read(#[from] read::ReadError),
    #[error("{path}: {detail}")]
    Unusable { path: PathBuf, detail: String },
    #[error("{path} exists and is not an empty folder")]
    NotEmpty { path: PathBuf },
    #[error("cannot write {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// Hex SHA-256 of a file, streamed.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex::encode(hasher.finalize()))
}

/// Makes `folder` ready to be written into (an export's target): creates it when it does
/// not exist; false when it exists with something in it.
fn empty_folder(folder: &Path) -> std::io::Result<bool> {
    match std::fs::read_dir(folder) {
        Ok(mut entries) => Ok(entries.next().is_none()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(folder).map(|()| true),
        Err(e) => Err(e),
    }
}
