//! Loaders for the evaluation data sets in `shared/data` (the I/O side of
//! [`crate::recognition::posture`] and [`crate::recognition::keypoints`]), plus PNG output of
//! the drawings.
//!
//! * [`skin_uci`] — UCI Skin Segmentation rows `B G R label`;
//! * [`silhouettes`] — the binary hand silhouettes (concatenated PBM records + label files);
//! * [`images`] — single images as masks / RGB, class-per-folder image sets, flat MPEG-7-style
//!   folders (`<class>-<n>.<ext>`), Kimia-99;
//! * [`idsc_reference`] — the authors' IDSC outputs and a number-by-number comparison.

pub mod idsc_reference;
pub mod images;
pub mod silhouettes;
pub mod skin_uci;

use std::path::PathBuf;

/// Errors of the data-set loaders.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot decode image: {message}")]
    Image { path: PathBuf, message: String },
    #[error("{path}:{line}: {message}")]
    Parse { path: PathBuf, line: usize, message: String },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path} is not a folder")]
    NotAFolder { path: PathBuf },
    #[error("cannot read {path}")]
    ReadDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Posture(#[from] crate::recognition::posture::PostureError),
}

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
}

/// Environment variable naming the folder that holds the data sets (one sub-folder each, named
/// as in [`DataSet::folder`]); without it, `<crate>/../shared/data` is used.
pub const DATA_SETS_ENV: &str = "GRASPDB_DATA_SETS";

/// Environment variable that makes a missing data set a test failure instead of a skip (CI sets
/// it, so nothing CI checks can silently stop being checked).
pub const REQUIRE_DATA_SETS_ENV: &str = "GRASPDB_REQUIRE_DATA_SETS";

/// One public data set the evaluations and some tests use: where it lives under the data-set
/// folder, the file that shows it is there, and where it comes from upstream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataSet {
    /// Sub-folder of the data-set folder.
    pub folder: &'static str,
    /// A file (relative to the sub-folder) whose presence means the set is there.
    pub marker: &'static str,
    /// Where to get it and how to cite it (one line).
    pub source: &'static str,
}

/// UCI Skin Segmentation (`Skin_NonSkin.txt`).
pub const SKIN_UCI: DataSet = DataSet {
    folder: "skin-uci",
    marker: "Skin_NonSkin.txt",
    source: "UCI ML Repository id 229, DOI 10.24432/C5T30C (Bhatt & Dhall, CC BY 4.0): Skin_NonSkin.txt",
};

/// Kimia-99 silhouettes (`trainimage<c>_<i>.png`).
pub const KIMIA99: DataSet = DataSet {
    folder: "shapes-kimia99",
    marker: "trainimage1_1.png",
    source: "Kimia-99, Sebastian, Klein & Kimia (PAMI 2004), Brown LEMS: 99 PNGs trainimage<1-9>_<1-11>.png",
};

/// The IDSC authors' outputs for three MPEG-7 shapes.
pub const IDSC_REFERENCE: DataSet = DataSet {
    folder: "idsc-reference",
    marker: "pair_costs.tsv",
    source: "outputs of Ling & Jacobs' idsc_distribute (PAMI 2007) on MPEG-7 apple-1, bat-1, bat-2 (README.md there)",
};

/// The binary hand silhouettes (derived PBM records and label files).
pub const HAND_SILHOUETTES: DataSet = DataSet {
    folder: "hand-silhouettes-stes",
    marker: "derived/test_labels.txt",
    source: "S. Schneider, Binary Hand Gesture Dataset (2018, CC BY 4.0), github.com/stes/gestures data/gestures_64px.hdf5, \
             converted to derived/*.pbm + *_labels.txt",
};

/// Sign Language Digits (colour photos, one folder per digit).
pub const SIGN_DIGITS: DataSet = DataSet {
    folder: "sign-digits-ardamavi",
    marker: "Dataset/0",
    source: "A. Mavi, Sign Language Digits Dataset (Apache-2.0, arXiv:2011.08927), github.com/ardamavi/Sign-Language-Digits-Dataset Dataset/",
};

/// Every data set the project knows, for listings and the README.
pub const ALL_DATA_SETS: [DataSet; 5] = [SKIN_UCI, KIMIA99, IDSC_REFERENCE, HAND_SILHOUETTES, SIGN_DIGITS];

/// The folder that holds the data sets: `$GRASPDB_DATA_SETS` when set, else `shared/data` beside
/// the source tree (`<crate>/../shared/data`).
pub fn data_sets_dir() -> PathBuf {
    match std::env::var_os(DATA_SETS_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")),
    }
}

impl DataSet {
    /// Where this set would be.
    pub fn path(&self) -> PathBuf {
        data_sets_dir().join(self.folder)
    }

    /// This set's folder when its marker file is there.
    pub fn find(&self) -> Option<PathBuf> {
        let dir = self.path();
        dir.join(self.marker).exists().then_some(dir)
    }

    /// What to tell someone who lacks the set.
    pub fn how_to_get(&self) -> String {
        format!(
            "{} not found at {} (it is {}; put it there, or set {DATA_SETS_ENV} to a folder that holds \
             {}/; see the README's \"Data sets\")",
            self.folder,
            self.path().display(),
            self.source,
            self.folder
        )
    }

    /// For tests and benchmarks: the set's folder, or `None` after printing
    /// `skipped: <test>: <set> not found (...)` on stderr (past the test harness's capture, so it
    /// shows in `cargo test` output). With `GRASPDB_REQUIRE_DATA_SETS` set to anything but `0` or
    /// empty, a missing set panics instead.
    pub fn or_skip(&self) -> Option<PathBuf> {
        if let Some(dir) = self.find() {
            return Some(dir);
        }
        let required = std::env::var(REQUIRE_DATA_SETS_ENV).is_ok_and(|v| !v.is_empty() && v != "0");
        let thread = std::thread::current();
        let test = thread.name().filter(|n| *n != "main").unwrap_or("this test");
        assert!(!required, "{test}: {} ({REQUIRE_DATA_SETS_ENV} is set)", self.how_to_get());
        use std::io::Write as _;
        // written to the stream itself, not through eprintln!, which the test harness captures
        let _ = writeln!(std::io::stderr(), "skipped: {test}: {}", self.how_to_get());
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_sets_have_distinct_folders_and_sources() {
        let folders: std::collections::BTreeSet<_> = ALL_DATA_SETS.iter().map(|d| d.folder).collect();
        assert_eq!(folders.len(), ALL_DATA_SETS.len());
        for d in ALL_DATA_SETS {
            let msg = d.how_to_get();
            assert!(msg.contains(d.folder) && msg.contains(DATA_SETS_ENV), "{msg}");
        }
    }

    #[test]
    fn a_missing_set_is_found_nowhere() {
        let absent = DataSet { folder: "no-such-set", marker: "x", source: "nowhere" };
        assert_eq!(absent.find(), None);
    }
}
