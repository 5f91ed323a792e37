//! Helpers for text that comes from outside (files, request bodies): bounded reading, the
//! UTF-8 byte-order mark, and short excerpts of bad input for error messages.
//!
//! Every parser of outside text reads through these so that no input can make it allocate
//! without bound, and no error message echoes a whole (possibly huge) field back.

use std::io::Read;
use std::path::Path;

/// Longest excerpt of outside input an error message shows, in characters.
pub const EXCERPT_CHARS: usize = 80;

/// At most [`EXCERPT_CHARS`] characters of `s`, with `…` when it was cut.
pub fn excerpt(s: &str) -> String {
    match s.char_indices().nth(EXCERPT_CHARS) {
        None => s.to_string(),
        Some((end, _)) => format!("{}…", &s[..end]),
    }
}

/// A message from a library that may quote outside input (serde, TOML): when longer than
/// three excerpts, its start and its end (where such messages say what was expected and
/// where) are kept with `…` between.
pub fn short_message(msg: &str) -> String {
    let n = msg.chars().count();
    if n <= 3 * EXCERPT_CHARS {
        return msg.to_string();
    }
    let head: String = msg.chars().take(2 * EXCERPT_CHARS).collect();
    let tail: String = msg.chars().skip(n - EXCERPT_CHARS).collect();
    format!("{head}…{tail}")
}

/// `text` without a leading UTF-8 byte-order mark (spreadsheet programs write one).
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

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
    fn excerpt_cuts_long_input_on_a_char_boundary() {
        assert_eq!(excerpt("short"), "short");
        let exact = "x".repeat(EXCERPT_CHARS);
        assert_eq!(excerpt(&exact), exact);
        let long = "é".repeat(10 * 1024 * 1024);
        let e = excerpt(&long);
        assert_eq!(e.chars().count(), EXCERPT_CHARS + 1);
        assert!(e.ends_with('…'));
    }

    #[test]
    fn short_message_keeps_both_ends() {
        assert_eq!(short_message("invalid type: string \"a\""), "invalid type: string \"a\"");
        let msg =
            format!("invalid type: string \"{}\", expected i64 at line 1 column 60012", "A".repeat(60_000));
        let s = short_message(&msg);
        assert_eq!(s.chars().count(), 3 * EXCERPT_CHARS + 1);
        assert!(
            s.starts_with("invalid type: string \"AAA") && s.ends_with("expected i64 at line 1 column 60012")
        );
    }

    #[test]
    fn strip_bom_only_strips_a_leading_mark() {
        assert_eq!(strip_bom("\u{feff}t_s,a"), "t_s,a");
        assert_eq!(strip_bom("t_s,\u{feff}a"), "t_s,\u{feff}a");
    }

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
