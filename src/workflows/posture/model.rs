//! The stored posture model: the one format `train posture` writes and `eval posture`,
//! `recognize posture` and the `posture` job read (catalog kind `posture`). Every reader and
//! writer goes through this module, so a change of the layout is one change here, checked by
//! the format version:
//!
//! - version 2 (written by this build): a model file under `models/`
//!   ([`crate::workflows::model_file`]: zstd CBOR, support vectors as `f32`), the catalog row
//!   holding [`StoredPostureModel::summary`] and the file's size and SHA-256
//!   ([`StoredPostureModel::save_file`] / [`StoredPostureModel::load_file`]);
//! - version 1 (older builds): the whole model as JSON in the row's `data`, still read
//!   ([`StoredPostureModel::load`]); [`StoredPostureModel::save`] writes it, for tests and
//!   exports.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::catalog::ModelFile;
use crate::public_data::images::Foreground;
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::PostureModel;
use crate::workflows::model_file::{self, ModelFileError};

/// The format version this build writes (a model file).
pub const FORMAT_VERSION: u64 = 2;
/// The version of a model kept whole as JSON in its catalog row (older builds).
pub const JSON_ROW_VERSION: u64 = 1;

/// Rows written before the version field existed have exactly the layout of version 1.
fn unversioned() -> u64 {
    JSON_ROW_VERSION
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
    /// `scene` models: the background and hand-mask settings they were trained with, which
    /// recognition uses too (absent in other models, and in `scene` models stored before it:
    /// the defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<crate::workflows::posture::hand_state::SceneSettings>,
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
    #[error("posture model format version {found} found, this build reads version {expected} here")]
    Version { found: String, expected: u64 },
    #[error("posture model does not parse: {0}")]
    Malformed(String),
    #[error(transparent)]
    File(#[from] ModelFileError),
}

impl StoredPostureModel {
    /// A model in the current format.
    pub fn new(input: InputMode, model: PostureModel) -> Self {
        Self { format_version: FORMAT_VERSION, input, model }
    }

    /// The version 1 form: the whole model as JSON (a catalog row's `data` in older builds).
    pub fn save(&self) -> Result<serde_json::Value, ModelFormatError> {
        let v1 = Self { format_version: JSON_ROW_VERSION, ..self.clone() };
        serde_json::to_value(&v1).map_err(|e| ModelFormatError::Malformed(e.to_string()))
    }

    /// Reads the version 1 form; the version is checked before anything else is parsed.
    pub fn load(stored: serde_json::Value) -> Result<Self, ModelFormatError> {
        let found = match stored.get("format_version") {
            None => unversioned(),
            Some(v) => v.as_u64().ok_or_else(|| ModelFormatError::Version {
                found: crate::input::excerpt(&v.to_string()),
                expected: JSON_ROW_VERSION,
            })?,
        };
        if found != JSON_ROW_VERSION {
            return Err(ModelFormatError::Version { found: found.to_string(), expected: JSON_ROW_VERSION });
        }
        serde_json::from_value(stored)
            .map_err(|e| ModelFormatError::Malformed(crate::input::short_message(&e.to_string())))
    }

    /// Writes the model file (version 2) under `<root>/models/`; returns where it is, for
    /// the catalog row, which gets [`Self::summary`] as its `data`.
    pub fn save_file(&self, root: &Path) -> Result<ModelFile, ModelFormatError> {
        let v2 = Self { format_version: FORMAT_VERSION, ..self.clone() };
        Ok(model_file::write(root, "posture", &v2)?)
    }

    /// Reads and checks a model file a catalog row names.
    pub fn load_file(root: &Path, file: &ModelFile) -> Result<Self, ModelFormatError> {
        let m: Self = model_file::read(root, file)?;
        if m.format_version != FORMAT_VERSION {
            return Err(ModelFormatError::Version {
                found: m.format_version.to_string(),
                expected: FORMAT_VERSION,
            });
        }
        Ok(m)
    }

    /// What the catalog row of a model file keeps in `data`: enough to list and choose the
    /// model without opening the file.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "format_version": FORMAT_VERSION,
            "input": self.input,
            "classes": self.model.class_names,
            "orientation_bins": self.model.bins.len(),
            "samples_per_bin": self.model.samples_per_bin,
        })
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
            scene: None,
        };
        StoredPostureModel::new(input, model)
    }

    #[test]
    fn scene_settings_are_stored_with_a_scene_model_and_absent_elsewhere() {
        use crate::workflows::posture::hand_state::{HandStateOptions, SceneSettings};
        let mut s = stored();
        let plain = serde_json::to_value(&s.input).unwrap();
        assert!(plain.get("scene").is_none(), "{plain}");
        let opts = HandStateOptions { keep_out_margin: Some(0.1), ..HandStateOptions::default() };
        s.input.segmentation = Segmentation::Scene;
        s.input.scene = Some(SceneSettings::of(&opts));
        let back: InputMode = serde_json::from_value(serde_json::to_value(&s.input).unwrap()).unwrap();
        assert_eq!(back, s.input);
        assert_eq!(back.scene.unwrap().apply(&HandStateOptions::default()).keep_out_margin, Some(0.1));
        // a scene model stored before the settings were: the defaults
        let mut old = serde_json::to_value(&s.input).unwrap();
        old.as_object_mut().unwrap().remove("scene");
        assert_eq!(serde_json::from_value::<InputMode>(old).unwrap().scene, None);
    }

    #[test]
    fn a_model_round_trips_and_a_foreign_version_is_named() {
        let s = stored();
        let v = s.save().unwrap();
        assert_eq!(v["format_version"], JSON_ROW_VERSION);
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

    #[test]
    fn a_model_file_loads_with_the_same_weights_and_predictions_as_the_json_row() {
        let s = stored();
        let dir = tempfile::tempdir().unwrap();
        let file = s.save_file(dir.path()).unwrap();
        let back = StoredPostureModel::load_file(dir.path(), &file).unwrap();
        assert_eq!(back.format_version, FORMAT_VERSION);
        assert_eq!(back.input, s.input);
        // every weight bit for bit: the JSON of both models is equal
        assert_eq!(serde_json::to_value(&back.model).unwrap(), serde_json::to_value(&s.model).unwrap());
        let row = StoredPostureModel::load(s.save().unwrap()).unwrap();
        for k in 0..6 {
            let m = open_or_fist(64, k % 2 == 0, 70.0 + 15.0 * k as f64, 80.0);
            let (a, b) = (back.model.predict_mask(&m).unwrap(), row.model.predict_mask(&m).unwrap());
            assert_eq!(a.class, b.class);
            assert_eq!(a.probabilities, b.probabilities);
        }
        let summary = s.summary();
        assert_eq!(summary["format_version"], FORMAT_VERSION);
        assert_eq!(summary["classes"], serde_json::json!(["open", "fist"]));
        // a JSON row that claims version 2 is not a row this build wrote
        let mut odd = s.save().unwrap();
        odd["format_version"] = 2.into();
        assert!(matches!(StoredPostureModel::load(odd), Err(ModelFormatError::Version { .. })));
    }
}
