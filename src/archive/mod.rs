//! Reading archived sessions (MCAP), recovery of unfinished files, rosbag2 folders.

pub mod calibration;
pub mod derived;
pub mod import;
pub mod read;
pub mod recover;
pub mod rosbag2;
pub mod trajectory;

use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

pub use read::{read_messages, scan, ChannelSummary, FileSummary, RawMessage};
pub use recover::{recover_all, recover_file, recover_session, RecoveryError, RecoveryReport};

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
