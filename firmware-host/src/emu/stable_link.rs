//! A symlink with a stable name in a private temporary directory.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static NEXT_DIR: AtomicU64 = AtomicU64::new(0);

/// `<tmp>/graspdb-emu-<pid>-<n>/<name>`, a symlink to the current device node.
///
/// The directory and the link are removed on drop.
#[derive(Debug)]
pub struct StableLink {
    dir: PathBuf,
    link: PathBuf,
    name: String,
}

impl StableLink {
    /// Creates the directory and the link `name` pointing at `target`.
    ///
    /// `name` must be a single, non-empty path component.
    pub fn create(name: &str, target: &Path) -> io::Result<StableLink> {
        if name.is_empty() || name.contains('/') || name == "." || name == ".." {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("link name {name:?} is not a single path component"),
            ));
        }
        let n = NEXT_DIR.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("graspdb-emu-{}-{n}", std::process::id()));
        // A directory left behind by an earlier process that had the same pid.
        if dir.exists() {
            std::fs::remove_dir_all(&dir)?;
        }
        std::fs::create_dir_all(&dir)?;
        let link = StableLink { link: dir.join(name), dir, name: name.to_string() };
        link.point_to(target)?;
        Ok(link)
    }

    /// The link's path (stable for the lifetime of this value).
    pub fn path(&self) -> &Path {
        &self.link
    }

    /// Where the link points now, if it exists.
    pub fn target(&self) -> Option<PathBuf> {
        std::fs::read_link(&self.link).ok()
    }

    /// Points the link at `target`, replacing any previous link atomically.
    pub fn point_to(&self, target: &Path) -> io::Result<()> {
        let tmp = self.dir.join(format!(".{}.new", self.name));
        match std::fs::remove_file(&tmp) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        std::os::unix::fs::symlink(target, &tmp)?;
        std::fs::rename(&tmp, &self.link)
    }

    /// Removes the link (the directory stays); a missing link is not an error.
    pub fn remove(&self) -> io::Result<()> {
        match std::fs::remove_file(&self.link) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        }
    }
}

impl Drop for StableLink {
    fn drop(&mut self) {
        let _ = self.remove();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_lifecycle() {
        let link = StableLink::create("dev", Path::new("/dev/null")).expect("create");
        assert!(link.path().ends_with("dev"));
        assert_eq!(link.target().as_deref(), Some(Path::new("/dev/null")));
        link.point_to(Path::new("/dev/zero")).expect("repoint");
        assert_eq!(link.target().as_deref(), Some(Path::new("/dev/zero")));
        link.remove().expect("remove");
        link.remove().expect("remove twice");
        assert!(link.target().is_none());
        let dir = link.path().parent().map(Path::to_path_buf).expect("dir");
        assert!(dir.is_dir());
        drop(link);
        assert!(!dir.exists());
        assert!(StableLink::create("a/b", Path::new("/dev/null")).is_err());
    }
}
