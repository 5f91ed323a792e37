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
    #[error(transparent)]
    Posture(#[from] crate::recognition::posture::PostureError),
}

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
}

/// `shared/data` as seen from the crate root (`<manifest>/../shared/data`), for tests and examples.
pub fn default_data_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"))
}
