//! `graspdb train skin`: the Gaussian skin-colour model from labelled pixels or masks, stored
//! in the catalog (kind [`SKIN_KIND`]).

use std::path::Path;

use serde::Serialize;

use super::training::{skin_pixels_from_masks, TrainingError};
use super::SKIN_KIND;
use crate::catalog::{Catalog, CatalogError};
use crate::public_data::{skin_uci, DatasetError};
use crate::recognition::posture::eval::BinaryMetrics;
use crate::recognition::posture::skin::{GaussianSkinModel, LabelledPixel, SkinClassifier};
use crate::recognition::posture::PostureError;

/// Errors of skin-model training.
#[derive(Debug, thiserror::Error)]
pub enum SkinTrainError {
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    #[error(transparent)]
    Pixels(#[from] DatasetError),
    #[error(transparent)]
    Masks(#[from] TrainingError),
    #[error(transparent)]
    Training(#[from] PostureError),
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

/// Where the labelled pixels come from.
#[derive(Debug, Clone, Copy)]
pub enum SkinPixels<'a> {
    /// A UCI skin-segmentation file (`B G R label` lines).
    Uci(&'a Path),
    /// A folder of `<name>.<ext>` + `<name>_mask.<ext>` pairs.
    Masks(&'a Path),
}

/// What a skin training stored.
#[derive(Debug, Clone, Serialize)]
pub struct SkinTraining {
    #[serde(rename = "model")]
    pub model_id: i64,
    pub pixels: usize,
    pub skin_pixels: usize,
    pub training_fit: BinaryMetrics,
}

/// Trains the skin model on `source` with prior `prior` and stores it as `name`.
pub fn train_skin(
    catalog: &Catalog,
    source: SkinPixels<'_>,
    name: &str,
    prior: f64,
) -> Result<SkinTraining, SkinTrainError> {
    let (pixels, source): (Vec<LabelledPixel>, String) = match source {
        SkinPixels::Uci(p) => (skin_uci::load(p)?, p.display().to_string()),
        SkinPixels::Masks(dir) => (skin_pixels_from_masks(dir)?, dir.display().to_string()),
    };
    let n_skin = pixels.iter().filter(|p| p.skin).count();
    let model = GaussianSkinModel::train(&pixels, prior)?;
    let train_fit = BinaryMetrics::from_pairs(pixels.iter().map(|p| (p.skin, model.is_skin(p.rgb))));
    let id = catalog.add_model(
        SKIN_KIND,
        name,
        &serde_json::json!({"prior_skin": prior}),
        &serde_json::to_value(&model)?,
        &serde_json::json!({"source": source, "pixels": pixels.len(), "skin_pixels": n_skin, "training_fit": train_fit}),
    )?;
    Ok(SkinTraining { model_id: id, pixels: pixels.len(), skin_pixels: n_skin, training_fit: train_fit })
}
