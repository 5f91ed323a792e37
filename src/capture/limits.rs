//! What the file system lets the recorder write: the file-size limit signal (so `ulimit -f`
//! ends a session with a message) and the catalog's reserve (so a full disk still lets the
//! session's final rows in). Free space for recovery's copy is `archive::recover::room_for_copy`.
//!
//! This is the one capture module with `unsafe` (a signal disposition; see the note).

use std::path::Path;

/// Makes a file-size limit (`ulimit -f`, RLIMIT_FSIZE) an error instead of a kill: with
/// SIGXFSZ ignored, a write past the limit fails with EFBIG, the writer stops like on a
/// full disk, and the session ends with that message instead of a silent exit 153.
pub fn ignore_file_size_signal() {
    use nix::sys::signal::{signal, SigHandler, Signal};
    // SAFETY: SIG_IGN installs no handler code, so nothing runs in signal context; the call
    // only changes the process's disposition of SIGXFSZ, which nothing else in graspdb uses.
    #[allow(unsafe_code)]
    let result = unsafe { signal(Signal::SIGXFSZ, SigHandler::SigIgn) };
    if let Err(e) = result {
        tracing::warn!("cannot ignore SIGXFSZ (a file-size limit would end the process): {e}");
    }
}

/// The file in a data directory that holds [`RESERVE_BYTES`] of the disk for the catalog.
pub const RESERVE_FILE: &str = ".catalog-reserve";
/// Room for a session's last rows (its final state, streams and gap events, written to
/// SQLite's WAL) when the session file has filled the disk: a transaction of a few dozen
/// 4 KiB pages, with margin.
pub const RESERVE_BYTES: u64 = 256 << 10;

/// Keeps [`RESERVE_BYTES`] of the disk under `root` for the catalog (written, not sparse, so
/// the space is really taken), called at every session start; one already there is kept. A
/// writer that fails for want of space frees it ([`release_catalog_reserve`]) before the
/// session's final rows are written, so a full disk still ends the session with its state
/// and its cause in the catalog. Best effort: a disk too full for it is said in the log.
pub fn keep_catalog_reserve(root: &Path) {
    let path = root.join(RESERVE_FILE);
    if std::fs::metadata(&path).is_ok_and(|m| m.len() == RESERVE_BYTES) {
        return;
    }
    let written = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&path)?;
        let block = [0u8; 64 * 1024];
        for _ in 0..RESERVE_BYTES / block.len() as u64 {
            std::io::Write::write_all(&mut f, &block)?;
        }
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&path);
        tracing::warn!("cannot keep {RESERVE_BYTES} bytes for the catalog in {}: {e}", path.display());
    }
}

/// Frees the catalog's reserve under `root`; true when there was one.
pub fn release_catalog_reserve(root: &Path) -> bool {
    std::fs::remove_file(root.join(RESERVE_FILE)).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_catalog_reserve_is_kept_once_and_released() {
        let dir = tempfile::tempdir().unwrap();
        keep_catalog_reserve(dir.path());
        let path = dir.path().join(RESERVE_FILE);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), RESERVE_BYTES);
        let modified = std::fs::metadata(&path).unwrap().modified().unwrap();
        keep_catalog_reserve(dir.path());
        assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), modified, "rewritten");
        assert!(release_catalog_reserve(dir.path()));
        assert!(!path.exists());
        assert!(!release_catalog_reserve(dir.path()));
    }
}
