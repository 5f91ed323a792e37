//! Helpers for text that comes from outside (files, request bodies): the UTF-8 byte-order
//! mark and short excerpts of bad input for error messages.
//!
//! Pure string functions, shared by this crate's parsers and the root crate's `input`
//! module (which adds the bounded file reading): no error message echoes a whole (possibly
//! huge) field back.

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
}
