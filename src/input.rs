//! Helpers for text that comes from outside (files, request bodies): bounded reading, the
//! UTF-8 byte-order mark, and short excerpts of bad input for error messages.
//!
//! Every parser of outside text reads through these so that no input can make it allocate
//! without bound, and no error message echoes a whole (possibly huge) field back.

use std::io::Read;
use std::path::Path;

// The pure helpers live in the calibration crate (its parsers use them too).
pub use calibration::text::{excerpt, short_message, strip_bom, EXCERPT_CHARS};

/// Why a text file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadTextError {
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} is larger than {max_bytes} bytes; refusing to read it")]
    TooLarge { path: String, max_bytes: u64 },
    #[error("{path} is not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 { path: String, offset: usize },
}

/// Reads a UTF-8 text file of at most `max_bytes` bytes; a larger file is refused before
/// more than `max_bytes + 1` bytes are read.
pub fn read_text_file(path: &Path, max_bytes: u64) -> Result<String, ReadTextError> {
    let shown = || path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| ReadTextError::Io { path: shown(), source })?;
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|source| ReadTextError::Io { path: shown(), source })?;
    if bytes.len() as u64 > max_bytes {
        return Err(ReadTextError::TooLarge { path: shown(), max_bytes });
    }
    String::from_utf8(bytes)
        .map_err(|e| ReadTextError::NotUtf8 { path: shown(), offset: e.utf8_error().valid_up_to() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_text_file_refuses_large_and_binary_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.txt");
        std::fs::write(&p, "hello").unwrap();
        assert_eq!(read_text_file(&p, 5).unwrap(), "hello");
        let e = read_text_file(&p, 4).unwrap_err();
        assert!(matches!(e, ReadTextError::TooLarge { max_bytes: 4, .. }), "{e}");
        std::fs::write(&p, b"ab\xffcd").unwrap();
        let e = read_text_file(&p, 100).unwrap_err();
        assert!(matches!(e, ReadTextError::NotUtf8 { offset: 2, .. }), "{e}");
    }
}
