//! What several resources share: path parameters, scenario/subject references, the session
//! filters of list / export / job queries, and the one check that a path from the catalog stays inside the data directory.

use std::path::{Component, Path, PathBuf};

use serde::Deserialize;
use utoipa::IntoParams;

use super::{validate, ApiError};
use crate::catalog::SessionQuery;
use crate::paths::DataDir;

/// The session of a path.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Path)]
pub struct SessionPath {
    /// Session id (a UUID).
    #[param(pattern = "^[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{12}$")]
    pub id: String,
}

/// A derived file of a session.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Path)]
pub struct DerivedPath {
    /// Session id (a UUID).
    #[param(pattern = "^[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{12}$")]
    pub id: String,
    /// The derived file's id (`derived[].id` of the session).
    #[param(minimum = 1)]
    pub file_id: i64,
}

/// A scenario or subject, by id (a number) or by name / code (a string).
#[derive(Debug, Clone)]
pub enum EntityRef {
    Id(i64),
    Name(String),
}

impl<'de> Deserialize<'de> for EntityRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::String(s) => Ok(Self::Name(s)),
            serde_json::Value::Number(n) => integral(&n)
                .map(Self::Id)
                .ok_or_else(|| serde::de::Error::custom(format!("{n} is not an integer id"))),
            other => Err(serde::de::Error::custom(format!(
                "expected an id (integer) or a name (string), got {other}"
            ))),
        }
    }
}

/// A JSON number that is an integer (JSON Schema counts 5.0 as one).
pub fn integral(n: &serde_json::Number) -> Option<i64> {
    n.as_i64().or_else(|| n.as_f64().filter(|f| f.fract() == 0.0 && f.abs() < 9.2e18).map(|f| f as i64))
}

/// Builds the catalog query of the common session filters (list, exports, jobs).
pub fn session_query(
    scenario: Option<&String>,
    subject: Option<&String>,
    label: Option<&String>,
) -> Result<SessionQuery, ApiError> {
    let check = |what: &str, v: Option<&String>| -> Result<Option<String>, ApiError> {
        v.map(|v| validate::name(what, v).map(|()| v.clone()).map_err(|e| ApiError::bad_request(e.message)))
            .transpose()
    };
    Ok(SessionQuery {
        scenario: check("scenario", scenario)?,
        subject: check("subject", subject)?,
        label: label.map(|l| validate::label_filter(l)).transpose()?,
        ..Default::default()
    })
}

/// A catalog-relative session path resolved under the data directory; refuses anything
/// that could leave it (absolute paths, `..`).
pub fn session_file(data: &DataDir, rel: &str) -> Result<PathBuf, ApiError> {
    let p = Path::new(rel);
    let plain = p.components().all(|c| matches!(c, Component::Normal(_)));
    if !plain || rel.is_empty() {
        return Err(ApiError::internal(format!("catalog path {rel:?} is not inside the data directory")));
    }
    Ok(data.resolve(rel))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_inside() {
        let d = DataDir::create(std::env::temp_dir().join("graspdb-common-test")).unwrap();
        assert!(session_file(&d, "sessions/2026/01/x.mcap").is_ok());
        for bad in ["/etc/passwd", "../x.mcap", "sessions/../../x", ""] {
            assert!(session_file(&d, bad).is_err(), "{bad}");
        }
    }
}
