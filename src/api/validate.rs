//! Checks on everything a client sends that ends up in a path, a file name, a label or
//! a query: names and codes are plain identifiers (no `/`, no `..`), session ids are UUIDs.

use std::collections::BTreeMap;

use super::ApiError;

pub const MAX_TEXT: usize = 1000;

/// A scenario name, subject code or device name.
pub fn name(what: &str, value: &str) -> Result<(), ApiError> {
    let mut chars = value.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_alphanumeric());
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if first_ok && rest_ok && value.len() <= 64 {
        Ok(())
    } else {
        Err(ApiError::unprocessable(format!(
            "{what} {:?}: 1 to 64 letters, digits, _ or -, starting with a letter or digit",
            crate::input::excerpt(value)
        )))
    }
}

/// Free text (task, object, notes): bounded, no control characters but newlines and tabs.
pub fn text(what: &str, value: &str) -> Result<(), ApiError> {
    if value.chars().count() > MAX_TEXT {
        return Err(ApiError::unprocessable(format!("{what}: at most {MAX_TEXT} characters")));
    }
    if value.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
        return Err(ApiError::unprocessable(format!("{what}: control characters are not allowed")));
    }
    Ok(())
}

/// A session id from a path or a body; a 400 for anything but a UUID.
pub fn session_id(value: &str) -> Result<String, ApiError> {
    uuid::Uuid::parse_str(value)
        .ok()
        .filter(|_| value.len() == 36)
        .map(|u| u.hyphenated().to_string())
        .ok_or_else(|| {
            ApiError::bad_request(format!("{:?} is not a session id (a UUID)", crate::input::excerpt(value)))
        })
}

/// Session labels: the rule of [`crate::labels`], and `grasp` must name an approach
/// ([`crate::labels::grasp`]).
pub fn labels(labels: &BTreeMap<String, String>) -> Result<(), ApiError> {
    let refused = |e: crate::labels::LabelError| ApiError::unprocessable(e.to_string());
    crate::labels::check(labels).map_err(refused)?;
    crate::labels::grasp(labels).map_err(refused)?;
    Ok(())
}

/// A label filter `key=value`, under the same rule as the labels themselves.
pub fn label_filter(text: &str) -> Result<(String, String), ApiError> {
    crate::labels::parse_pair(text).map_err(|e| ApiError::bad_request(format!("label filter: {e}")))
}

/// An annotation's label: one line, as a label value.
pub fn annotation_label(label: &str) -> Result<(), ApiError> {
    crate::labels::check_value("annotation", label).map_err(|_| {
        ApiError::unprocessable(format!(
            "label: 1 to {} characters without control characters or line breaks",
            crate::labels::MAX_VALUE_CHARS
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_refuse_paths() {
        assert!(name("x", "s01").is_ok());
        assert!(name("x", "mug-top_2").is_ok());
        for bad in ["", "..", "../etc", "/etc/passwd", "a/b", "a b", "-x", "a.b", &"x".repeat(65)] {
            assert!(name("x", bad).is_err(), "{bad:?}");
        }
        assert!(session_id("01890a5d-ac96-774b-bcce-b302099a8057").is_ok());
        assert!(session_id("../../etc/passwd").is_err());
        assert!(session_id("01890a5dac96774bbcceb302099a8057").is_err());
        assert!(label_filter("grasp=side").is_ok());
        assert!(label_filter("grasp").is_err());
        assert!(label_filter("note=a\u{2028}b").is_err());
        assert!(annotation_label("grasp onset").is_ok());
        assert!(annotation_label("a\rb").is_err());
        let mut l = BTreeMap::from([("grasp".to_string(), "diagonal".to_string())]);
        assert!(labels(&l).is_err());
        l.insert("grasp".into(), "side".into());
        assert!(labels(&l).is_ok());
    }
}
