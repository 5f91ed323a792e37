//! Training and evaluation of posture and skin models from labelled images: the inputs
//! (`ImageSource`: a class-per-folder image set, or the hand-silhouette PBM records) turned
//! into labelled masks, a posture model trained into its stored format, a stored model
//! evaluated on a labelled set, skin pixels from image + mask pairs. `graspdb train|eval
//! posture|skin` keep the arguments, the catalog rows they name and the output.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::model::{InputMode, StoredPostureModel};
use crate::public_data::images::{self, Foreground};
use crate::public_data::{silhouettes, DatasetError};
use crate::recognition::posture::classify::TrainingSummary;
use crate::recognition::posture::eval::{classification_report, ClassificationReport};
use crate::recognition::posture::skin::{pixels_from_images, segment_hand, GaussianSkinModel, LabelledPixel};
use crate::recognition::posture::{Mask, PostureError, PostureModel, PostureParams};

/// Errors of training and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    /// The inputs are not usable (the caller's to fix).
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Data(#[from] DatasetError),
    #[error(transparent)]
    Posture(#[from] PostureError),
}

fn input(message: String) -> TrainingError {
    TrainingError::Input(message)
}

/// Which part of the silhouette data set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    Train,
    Test,
}

/// Where labelled images come from.
#[derive(Debug, Clone)]
pub enum SourceKind {
    /// One sub-folder per class (PNG, JPEG, BMP, GIF, PBM/PGM/PPM).
    Folder(PathBuf),
    /// The hand-silhouette data set folder as it ships (`derived/*_64x64.pbm` + label files).
    SilhouettesPbm { dir: PathBuf, split: Split },
}

/// Labelled images and how they become masks.
#[derive(Debug, Clone)]
pub struct ImageSource {
    pub kind: SourceKind,
    /// At most this many images per class (the first ones in file order).
    pub per_class: Option<usize>,
    /// Folder images are masks already (else colour frames through a skin model).
    pub silhouette: bool,
    pub threshold: u8,
    pub foreground: Foreground,
}

impl ImageSource {
    /// Colour frames, which need a skin model.
    pub fn is_colour(&self) -> bool {
        matches!(self.kind, SourceKind::Folder(_)) && !self.silhouette
    }

    pub fn path(&self) -> &Path {
        match &self.kind {
            SourceKind::Folder(dir) | SourceKind::SilhouettesPbm { dir, .. } => dir,
        }
    }
}

/// Labelled masks ready for the classifier (`None` = the image gave no hand).
#[derive(Debug, Clone)]
pub struct LabelledMasks {
    pub classes: Vec<String>,
    pub masks: Vec<Option<Mask>>,
    pub labels: Vec<usize>,
    /// Where each mask came from (a file, or `record N` of the PBM set).
    pub files: Vec<String>,
}

/// Indices of the first `per_class` samples of each label (all when `None`), in order.
pub fn limit_per_class(labels: &[usize], per_class: Option<usize>) -> Vec<usize> {
    let mut count: BTreeMap<usize, usize> = BTreeMap::new();
    (0..labels.len())
        .filter(|&i| {
            let c = count.entry(labels[i]).or_default();
            *c += 1;
            per_class.is_none_or(|n| *c <= n)
        })
        .collect()
}

/// The labelled masks of `src`; colour images go through `skin` with `params.segment`.
pub fn load_inputs(
    src: &ImageSource,
    skin: Option<&GaussianSkinModel>,
    params: &PostureParams,
) -> Result<LabelledMasks, TrainingError> {
    let dir = match &src.kind {
        SourceKind::SilhouettesPbm { dir, split } => return load_silhouettes(dir, *split, src.per_class),
        SourceKind::Folder(dir) => dir,
    };
    if !dir.is_dir() {
        return Err(input(format!("{} is not a folder", dir.display())));
    }
    let set = images::image_folder(dir)?;
    if set.files.is_empty() {
        return Err(input(format!(
            "{}: no images (expected one sub-folder per class holding PNG/JPEG/BMP/GIF/PBM/PGM files)",
            dir.display()
        )));
    }
    let keep = limit_per_class(&set.labels, src.per_class);
    let mut masks = Vec::with_capacity(keep.len());
    for &i in &keep {
        let f = &set.files[i];
        let m = if src.silhouette {
            Some(images::load_mask(f, src.threshold, src.foreground)?)
        } else {
            let skin = skin.ok_or_else(|| input("colour images need a skin model".into()))?;
            let rgb = images::load_rgb(f)?;
            segment_hand(&rgb, skin, &params.segment).ok().map(|r| r.mask)
        };
        masks.push(m);
    }
    Ok(LabelledMasks {
        classes: set.classes.clone(),
        masks,
        labels: keep.iter().map(|&i| set.labels[i]).collect(),
        files: keep.iter().map(|&i| set.files[i].display().to_string()).collect(),
    })
}

fn load_silhouettes(
    dir: &Path,
    split: Split,
    per_class: Option<usize>,
) -> Result<LabelledMasks, TrainingError> {
    let d = dir.join("derived");
    let set = match split {
        Split::Train => {
            silhouettes::load_split(&d.join("train_9724_images_64x64.pbm"), &d.join("train_labels.txt"))?
        }
        Split::Test => {
            silhouettes::load_split(&d.join("test_667_images_64x64.pbm"), &d.join("test_labels.txt"))?
        }
    };
    let keep = limit_per_class(&set.labels, per_class);
    let classes: Vec<String> = silhouettes::CLASS_NAMES.iter().map(|s| s.to_string()).collect();
    if set.labels.iter().any(|&l| l >= classes.len()) {
        return Err(input(format!("{}: labels outside 0..{}", dir.display(), classes.len())));
    }
    Ok(LabelledMasks {
        classes,
        masks: keep.iter().map(|&i| Some(set.masks[i].clone())).collect(),
        labels: keep.iter().map(|&i| set.labels[i]).collect(),
        files: keep.iter().map(|&i| format!("record {i}")).collect(),
    })
}

/// A trained posture model in its stored format, with what went into it.
#[derive(Debug, Clone)]
pub struct TrainedPosture {
    pub stored: StoredPostureModel,
    /// Images read, and how many of them gave no hand.
    pub images: usize,
    pub no_hand: usize,
    pub summary: TrainingSummary,
}

impl TrainedPosture {
    /// What the catalog row keeps about the training (`source`, `images`, `no_hand`, `summary`).
    pub fn training_json(&self, source: &ImageSource) -> serde_json::Value {
        serde_json::json!({
            "source": source.path().display().to_string(),
            "images": self.images,
            "no_hand": self.no_hand,
            "summary": self.summary,
        })
    }
}

/// Trains a posture model on `src` (colour images through `skin`: its catalog id and model).
pub fn train_posture(
    src: &ImageSource,
    skin: Option<(i64, &GaussianSkinModel)>,
    params: &PostureParams,
) -> Result<TrainedPosture, TrainingError> {
    let inputs = load_inputs(src, skin.map(|s| s.1), params)?;
    if inputs.classes.len() < 2 {
        return Err(input(format!("need at least 2 classes, found {}", inputs.classes.len())));
    }
    let mut masks = Vec::new();
    let mut labels = Vec::new();
    for (m, &l) in inputs.masks.iter().zip(&inputs.labels) {
        if let Some(m) = m {
            masks.push(m.clone());
            labels.push(l);
        }
    }
    let no_hand = inputs.masks.len() - masks.len();
    if masks.is_empty() {
        return Err(input(format!("no hand found in any of the {} images", inputs.masks.len())));
    }
    let (model, summary) = PostureModel::train(&masks, &labels, inputs.classes, params.clone())?;
    let mode = InputMode {
        silhouette: !src.is_colour(),
        threshold: src.threshold,
        foreground: src.foreground,
        skin_model: skin.map(|s| s.0),
    };
    Ok(TrainedPosture {
        stored: StoredPostureModel::new(mode, model),
        images: inputs.masks.len(),
        no_hand,
        summary,
    })
}

/// A stored posture model on the labelled images of `src` (its classes are matched to the
/// model's by name; an image without a usable hand counts as an error).
pub fn evaluate_posture(
    stored: &StoredPostureModel,
    model_id: i64,
    src: &ImageSource,
    skin: Option<&GaussianSkinModel>,
) -> Result<ClassificationReport, TrainingError> {
    let model = &stored.model;
    let inputs = load_inputs(src, skin, &model.params)?;
    let mut to_model = Vec::with_capacity(inputs.classes.len());
    for c in &inputs.classes {
        let Some(k) = model.class_names.iter().position(|n| n == c) else {
            return Err(input(format!(
                "class {c:?} of the images is not a class of model {model_id} ({:?})",
                model.class_names
            )));
        };
        to_model.push(k);
    }
    let pairs: Vec<(usize, Option<usize>)> = inputs
        .masks
        .iter()
        .zip(&inputs.labels)
        .map(|(m, &l)| (to_model[l], m.as_ref().and_then(|m| model.predict_mask(m).ok()).map(|p| p.class)))
        .collect();
    if pairs.is_empty() {
        return Err(input("no images to evaluate".into()));
    }
    Ok(classification_report(&model.class_names, &pairs))
}

/// Labelled skin pixels of a folder of image + mask pairs (`<name>.<ext>`, `<name>_mask.<ext>`,
/// white = skin).
pub fn skin_pixels_from_masks(dir: &Path) -> Result<Vec<LabelledPixel>, TrainingError> {
    let pairs = images::mask_pairs(dir)?;
    if pairs.is_empty() {
        return Err(input(format!("{}: no <name>.<ext> + <name>_mask.<ext> pairs", dir.display())));
    }
    let mut loaded = Vec::with_capacity(pairs.len());
    for (img, mask) in &pairs {
        let rgb = images::load_rgb(img)?;
        let m = images::load_mask(mask, 127, Foreground::Light)?;
        if (m.width, m.height) != (rgb.width, rgb.height) {
            return Err(input(format!("{}: mask size differs from {}", mask.display(), img.display())));
        }
        loaded.push((rgb, m));
    }
    Ok(pixels_from_images(&loaded)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_class_keeps_the_first_of_each_label_in_order() {
        let labels = [0, 1, 0, 0, 1, 2, 1];
        assert_eq!(limit_per_class(&labels, Some(2)), vec![0, 1, 2, 4, 5]);
        assert_eq!(limit_per_class(&labels, None), (0..7).collect::<Vec<_>>());
        assert!(limit_per_class(&labels, Some(0)).is_empty());
    }
}
