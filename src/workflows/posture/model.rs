//! The stored posture model: the one format `train posture` writes and `eval posture`,
//! `recognize posture` and the `posture` job read (catalog kind `posture`). Every reader and
//! writer goes through [`StoredPostureModel::load`] / [`StoredPostureModel::save`], so a
//! change of the layout is one change here, checked by the format version.

use serde::{Deserialize, Serialize};

use crate::public_data::images::Foreground;
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::PostureModel;

/// The format version this build writes and reads.
pub const FORMAT_VERSION: u64 = 1;

/// Rows written before the version field existed have exactly the layout of version 1.
fn unversioned() -> u64 {
    1
}

/// How a posture model turns images into masks (stored with the model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputMode {
    /// The training images were masks already (else colour frames through a skin model).
    pub silhouette: bool,
    /// Luma threshold of silhouettes.
    pub threshold: u8,
    /// Which side of the threshold is the hand.
    pub foreground: Foreground,
    /// The skin model colour images went through.
    pub skin_model: Option<i64>,
    /// How colour images became hand regions (models stored before it: the baseline).
    #[serde(default)]
    pub segmentation: Segmentation,
}

/// The stored posture model.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredPostureModel {
    #[serde(default = "unversioned")]
    pub format_version: u64,
    pub input: InputMode,
    pub model: PostureModel,
}

/// Why a stored posture model does not load.
#[derive(Debug, thiserror::Error)]
pub enum ModelFormatError {
    #[error("posture model format version {found} found, this build reads version {expected}")]
    Version { found: String, expected: u64 },
    #[error("posture model does not parse: {0}")]
    Malformed(String),
}

impl StoredPostureModel {
    /// A model in the current format.
    pub fn new(input: InputMode, model: PostureModel) -> Self {
        Self { format_version: FORMAT_VERSION, input, model }
    }

    /// The stored form (a catalog row's `data`).
    pub fn save(&self) -> Result<serde_json::Value, ModelFormatError> {
        serde_json::to_value(self).map_err(|e| ModelFormatError::Malformed(e.to_string()))
    }

    /// Reads the stored form; the version is checked before anything else is parsed.
    pub fn load(stored: serde_json::Value) -> Result<Self, ModelFormatError> {
        let found = match stored.get("format_version") {
            None => unversioned(),
            Some(v) => v.as_u64().ok_or_else(|| ModelFormatError::Version {
                found: crate::input::excerpt(&v.to_string()),
                expected: FORMAT_VERSION,
            })?,
        };
        if found != FORMAT_VERSION {
            return Err(ModelFormatError::Version { found: found.to_string(), expected: FORMAT_VERSION });
        }
        serde_json::from_value(stored)
            .map_err(|e| ModelFormatError::Malformed(crate::input::short_message(&e.to_string())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recognition::posture::shapes::open_or_fist;
    use crate::recognition::posture::PostureParams;

    fn stored() -> StoredPostureModel {
        let mut masks = Vec::new();
        let mut labels = Vec::new();
        for k in 0..12 {
            let v = k as f64;
            for (label, open) in [(0, true), (1, false)] {
                masks.push(open_or_fist(64, open, 90.0 + 40.0 * (v * 0.77).sin(), 80.0));
                labels.push(label);
            }
        }
        let params = PostureParams { n_orientation_bins: 1, ..PostureParams::default() };
        let (model, _) =
            PostureModel::train(&masks, &labels, vec!["open".into(), "fist".into()], params).unwrap();
        let input = InputMode {
            silhouette: true,
            threshold: 127,
            foreground: Foreground::Dark,
            skin_model: None,
            segmentation: Segmentation::Baseline,
        };
        StoredPostureModel::new(input, model)
    }

    #[test]
    fn a_model_round_trips_and_a_foreign_version_is_named() {
        let s = stored();
        let v = s.save().unwrap();
        assert_eq!(v["format_version"], FORMAT_VERSION);
        assert_eq!(v["input"]["foreground"], "dark");
        let back = StoredPostureModel::load(v.clone()).unwrap();
        assert_eq!(back.input, s.input);
        assert_eq!(back.model.class_names, s.model.class_names);
        assert_eq!(serde_json::to_value(&back.model).unwrap(), serde_json::to_value(&s.model).unwrap());

        // rows written before the version field are version 1
        let mut old = v.clone();
        old.as_object_mut().unwrap().remove("format_version");
        assert_eq!(StoredPostureModel::load(old).unwrap().format_version, 1);

        let mut newer = v.clone();
        newer["format_version"] = 2.into();
        newer["model"] = serde_json::json!("a later layout");
        let e = StoredPostureModel::load(newer).unwrap_err().to_string();
        assert!(e.contains("version 2 found") && e.contains("reads version 1"), "{e}");
        let mut odd = v.clone();
        odd["format_version"] = "one".into();
        assert!(matches!(StoredPostureModel::load(odd), Err(ModelFormatError::Version { .. })));

        // a field change is an error, not a silent partial read
        let mut changed = v;
        changed["input"]["skin"] = 3.into();
        let e = StoredPostureModel::load(changed).unwrap_err().to_string();
        assert!(e.contains("does not parse"), "{e}");
    }
}
