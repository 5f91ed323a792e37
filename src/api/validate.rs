//! Checks on everything a client sends that ends up in a path, a file name, a label or
//! a query: names and codes are plain identifiers (no `/`, no `..`), session ids are UUIDs.

use std::collections::BTreeMap;

use super::ApiError;

pub const MAX_TEXT: usize = 1000;
pub const MAX_LABELS: usize = 32;
pub const MAX_LABEL_VALUE: usize = 200;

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

/// A label key.
pub fn label_key(key: &str) -> Result<(), ApiError> {
    let mut chars = key.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_alphanumeric());
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || "_.:-".contains(c));
    if first_ok && rest_ok && key.len() <= 64 {
        Ok(())
    } else {
        Err(ApiError::unprocessable(format!(
            "label key {:?}: 1 to 64 letters, digits or _ . : -, starting with a letter or digit",
            crate::input::excerpt(key)
        )))
    }
}

/// Session labels.
pub fn labels(labels: &BTreeMap<String, String>) -> Result<(), ApiError> {
    if labels.len() > MAX_LABELS {
        return Err(ApiError::unprocessable(format!("at most {MAX_LABELS} labels")));
    }
    for (k, v) in labels {
        label_key(k)?;
        if v.is_empty() || v.chars().count() > MAX_LABEL_VALUE || v.chars().any(char::is_control) {
            return Err(ApiError::unprocessable(format!(
                "label {k}: the value must be 1 to {MAX_LABEL_VALUE} characters without control characters"
            )));
        }
    }
    if let Some(g) = labels.get("grasp") {
        g.parse::<firmware_host::motion::Approach>()
            .map_err(|e| ApiError::unprocessable(format!("label grasp={g}: {e}")))?;
    }
    Ok(())
}

/// A label filter `key=value`.
pub fn label_filter(text: &str) -> Result<(String, String), ApiError> {
    let (k, v) = text
        .split_once('=')
        .ok_or_else(|| ApiError::bad_request(format!("label filter {text:?} is not key=value")))?;
    label_key(k).map_err(|e| ApiError::bad_request(e.message))?;
    if v.is_empty() || v.chars().count() > MAX_LABEL_VALUE || v.chars().any(char::is_control) {
        return Err(ApiError::bad_request(format!("label filter {text:?}: empty or too long value")));
    }
    Ok((k.to_string(), v.to_string()))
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
        let mut l = BTreeMap::from([("grasp".to_string(), "diagonal".to_string())]);
        assert!(labels(&l).is_err());
        l.insert("grasp".into(), "side".into());
        assert!(labels(&l).is_ok());
    }
}
