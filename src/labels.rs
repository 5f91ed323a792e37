//! What a session label may be, checked the same way wherever labels enter (`record
//! --label`, `import trajectory --label`, `POST /api/v1/sessions`, the list filters, and
//! `capture::start` and the import behind them).
//!
//! Keys are identifiers (they become MCAP metadata names and JSON paths in catalog
//! queries); values are one line of text, as they end up in CSV and TSV files, tables in
//! the terminal and the dashboard. Annotation labels follow the value rule.
//!
//! One key has a meaning of its own: `grasp` names the approach of the emulated reach
//! ([`grasp`]); the API refuses a session with another value, and the recorder reads it.

use std::collections::BTreeMap;

use firmware_host::motion::Approach;

/// The most labels a session carries.
pub const MAX_LABELS: usize = 32;
/// The longest key, in characters.
pub const MAX_KEY_CHARS: usize = 64;
/// The longest value (or annotation label), in characters.
pub const MAX_VALUE_CHARS: usize = 200;

/// Why a label is refused; the message names the label.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LabelError {
    #[error("label {0:?} is not KEY=VALUE")]
    NotPair(String),
    #[error(
        "label key {0:?}: 1 to {MAX_KEY_CHARS} letters, digits or _ . : -, starting with a letter or digit"
    )]
    Key(String),
    #[error("label {key}: the value is empty")]
    EmptyValue { key: String },
    #[error("label {key}: the value has {chars} characters; at most {MAX_VALUE_CHARS}")]
    LongValue { key: String, chars: usize },
    #[error("label {key}: the value holds {found}, at character {at}; labels are one line without control characters")]
    Control { key: String, found: String, at: usize },
    #[error("{count} labels; at most {MAX_LABELS} labels")]
    TooMany { count: usize },
    #[error("label key {0:?} is given twice")]
    Duplicate(String),
    #[error("label {GRASP}={value}: {reason}")]
    Grasp { value: String, reason: String },
}

/// The label that names the approach of a reach.
pub const GRASP: &str = "grasp";

/// The approach the `grasp` label names (`top` or `side`); None without the label.
pub fn grasp(labels: &BTreeMap<String, String>) -> Result<Option<Approach>, LabelError> {
    labels
        .get(GRASP)
        .map(|value| {
            value
                .parse::<Approach>()
                .map_err(|e| LabelError::Grasp { value: value.clone(), reason: e.to_string() })
        })
        .transpose()
}

/// A label key: ASCII letters, digits and `_ . : -`, starting with a letter or digit.
pub fn check_key(key: &str) -> Result<(), LabelError> {
    let mut chars = key.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_alphanumeric());
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || "_.:-".contains(c));
    if first_ok && rest_ok && key.len() <= MAX_KEY_CHARS {
        Ok(())
    } else {
        Err(LabelError::Key(crate::input::excerpt(key)))
    }
}

/// A label value (`key` only names it in the error): 1 to 200 characters, none of them
/// breaking the line or controlling the terminal (see [`is_refused_char`]).
pub fn check_value(key: &str, value: &str) -> Result<(), LabelError> {
    if value.is_empty() {
        return Err(LabelError::EmptyValue { key: key.to_string() });
    }
    if let Some((at, c)) = value.chars().enumerate().find(|(_, c)| is_refused_char(*c)) {
        return Err(LabelError::Control {
            key: key.to_string(),
            found: format!("U+{:04X}", u32::from(c)),
            at,
        });
    }
    let chars = value.chars().count();
    if chars > MAX_VALUE_CHARS {
        return Err(LabelError::LongValue { key: key.to_string(), chars });
    }
    Ok(())
}

/// Control characters (C0, DEL, C1: `\r`, `\n`, `\t`, ESC, NEL, ...), the Unicode line and
/// paragraph separators, and the bidirectional embedding, override and isolate controls
/// (which reorder what a terminal or a page shows after them).
pub fn is_refused_char(c: char) -> bool {
    c.is_control() || matches!(c, '\u{2028}' | '\u{2029}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}')
}

/// A whole label set.
pub fn check(labels: &BTreeMap<String, String>) -> Result<(), LabelError> {
    if labels.len() > MAX_LABELS {
        return Err(LabelError::TooMany { count: labels.len() });
    }
    for (k, v) in labels {
        check_key(k)?;
        check_value(k, v)?;
    }
    Ok(())
}

/// One `KEY=VALUE` argument (the value may contain `=`).
pub fn parse_pair(text: &str) -> Result<(String, String), LabelError> {
    let (k, v) = text.split_once('=').ok_or_else(|| LabelError::NotPair(crate::input::excerpt(text)))?;
    check_key(k)?;
    check_value(k, v)?;
    Ok((k.to_string(), v.to_string()))
}

/// `KEY=VALUE` arguments as a label set: no key twice, at most [`MAX_LABELS`].
pub fn collect(pairs: &[(String, String)]) -> Result<BTreeMap<String, String>, LabelError> {
    let mut labels = BTreeMap::new();
    for (k, v) in pairs {
        if labels.insert(k.clone(), v.clone()).is_some() {
            return Err(LabelError::Duplicate(k.clone()));
        }
    }
    check(&labels)?;
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_values_and_identifier_keys() {
        assert_eq!(parse_pair("grasp=top"), Ok(("grasp".into(), "top".into())));
        assert_eq!(parse_pair("note=a=b c"), Ok(("note".into(), "a=b c".into())));
        assert!(parse_pair("lab:site.v-2=Zürich").is_ok());
        assert!(parse_pair(&format!("k={}", "é".repeat(MAX_VALUE_CHARS))).is_ok());
        for bad in [
            "grasp",
            "=x",
            "k=",
            "a b=x",
            "-k=x",
            "k/x=y",
            "k=a\rb",
            "k=a\nb",
            "k=a\tb",
            "k=\u{1b}[31m",
            "k=\u{7f}",
            "k=\u{85}",
            "k=\u{2028}",
            "k=\u{2029}",
            "k=\u{202e}x",
            "k=\u{2067}x",
        ] {
            assert!(parse_pair(bad).is_err(), "{bad:?}");
        }
        assert!(parse_pair(&format!("k={}", "v".repeat(MAX_VALUE_CHARS + 1))).is_err());
        assert!(parse_pair(&format!("{}=v", "k".repeat(MAX_KEY_CHARS + 1))).is_err());
        let e = parse_pair("note=ok\rno").unwrap_err();
        assert_eq!(e.to_string(), "label note: the value holds U+000D, at character 2; labels are one line without control characters");
    }

    #[test]
    fn sets_are_bounded_and_keys_unique() {
        let pairs: Vec<(String, String)> = (0..MAX_LABELS).map(|i| (format!("k{i}"), "v".into())).collect();
        assert_eq!(collect(&pairs).map(|l| l.len()), Ok(MAX_LABELS));
        let mut more = pairs.clone();
        more.push(("extra".into(), "v".into()));
        assert_eq!(collect(&more), Err(LabelError::TooMany { count: MAX_LABELS + 1 }));
        let twice = vec![("g".to_string(), "a".to_string()), ("g".to_string(), "b".to_string())];
        assert_eq!(collect(&twice), Err(LabelError::Duplicate("g".into())));
    }

    #[test]
    fn grasp_names_an_approach() {
        let with = |v: &str| BTreeMap::from([(GRASP.to_string(), v.to_string())]);
        assert_eq!(grasp(&BTreeMap::new()), Ok(None));
        assert_eq!(grasp(&with("side")), Ok(Some(Approach::Side)));
        let e = grasp(&with("diagonal")).unwrap_err();
        assert!(e.to_string().starts_with("label grasp=diagonal: "), "{e}");
    }
}
