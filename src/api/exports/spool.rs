//! Export spools: `<data>/exports/spool-<id>/`, one per BIDS export, locked by it.
//!
//! An export holds an exclusive lock on its spool folder for as long as it runs and removes
//! the folder when done; a killed export leaves it behind, and the next start removes every
//! spool folder nobody holds ([`clean_stale`]). The exports folder's own lock makes
//! "create and lock" one step as the cleaner sees it: an export holds that lock shared
//! while it creates and locks its spool, the cleaner holds it exclusively while it sweeps,
//! so the cleaner never finds a new spool before its lock is taken.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// The name every spool folder starts with.
pub const SPOOL_PREFIX: &str = "spool-";

/// A spool folder, locked while this value lives and removed when it is dropped.
pub struct Spool {
    dir: PathBuf,
    _lock: File,
}

impl Spool {
    /// Creates and locks a new spool folder under `exports`.
    pub fn create(exports: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(exports)?;
        let sweep = File::open(exports)?;
        sweep.lock_shared()?;
        let dir = exports.join(format!("{SPOOL_PREFIX}{}", uuid::Uuid::now_v7()));
        std::fs::create_dir(&dir)?;
        let lock = File::open(&dir)?;
        lock.try_lock().map_err(|e| io::Error::other(format!("locking the spool {}: {e}", dir.display())))?;
        drop(sweep);
        Ok(Self { dir, _lock: lock })
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for Spool {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_dir_all(&self.dir) {
            tracing::warn!("cannot remove the spool {}: {e}", self.dir.display());
        }
    }
}

/// Removes the spool folders under `exports` that no live export holds; returns them.
pub fn clean_stale(exports: &Path) -> io::Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(exports) {
        Ok(entries) => entries,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let sweep = File::open(exports)?;
    sweep.lock()?;
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry?;
        let is_spool = entry.file_name().to_str().is_some_and(|n| n.starts_with(SPOOL_PREFIX));
        if !is_spool || !entry.file_type()?.is_dir() {
            continue;
        }
        let dir = entry.path();
        let lock = File::open(&dir)?;
        match lock.try_lock() {
            Ok(()) => {
                std::fs::remove_dir_all(&dir)
                    .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", dir.display())))?;
                removed.push(dir);
            }
            Err(std::fs::TryLockError::WouldBlock) => {}
            Err(std::fs::TryLockError::Error(e)) => return Err(e),
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_start_removes_left_spools_and_keeps_a_live_one() {
        let dir = tempfile::tempdir().unwrap();
        let exports = dir.path().join("exports");
        // What a killed export leaves: a spool folder with files, no one holding it.
        let left = exports.join(format!("{SPOOL_PREFIX}0190f0f0-dead"));
        std::fs::create_dir_all(left.join("sub-01")).unwrap();
        std::fs::write(left.join("00000001"), b"half a TSV").unwrap();
        std::fs::write(exports.join("spool-note.txt"), b"a file, not a spool").unwrap();
        let live = Spool::create(&exports).unwrap();
        std::fs::write(live.path().join("00000002"), b"being written").unwrap();

        let removed = clean_stale(&exports).unwrap();
        assert_eq!(removed, vec![left.clone()]);
        assert!(!left.exists());
        assert!(live.path().join("00000002").exists());
        assert!(exports.join("spool-note.txt").exists());

        let live_dir = live.path().to_path_buf();
        drop(live);
        assert!(!live_dir.exists());
        assert!(clean_stale(&exports).unwrap().is_empty());
    }
}
