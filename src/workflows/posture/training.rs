//! Training and evaluation of posture and skin models from labelled images: the inputs
//! (`ImageSource`: a class-per-folder image set, or the hand-silhouette PBM records) turned
//! into labelled masks, a posture model trained into its stored format, a stored model
//! evaluated on a labelled set, skin pixels from image + mask pairs. `graspdb train|eval
//! posture|skin` keep the arguments, the catalog rows they name and the output.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::model::{InputMode, StoredPostureModel};
use crate::public_data::images::{self, Foreground};
use crate::public_data::{silhouettes, DatasetError};

use crate::recognition::posture::classify::{FrameResult, TrainingSummary};
use crate::recognition::posture::draw::{draw_explained, mask_to_rgb, DrawStyle};
use crate::recognition::posture::eval::{classification_report, ClassificationReport};
use crate::recognition::posture::segment::{segment_frame, whole_mask_region, Segmentation};
use crate::recognition::posture::skin::{pixels_from_images, GaussianSkinModel, LabelledPixel};
use crate::recognition::posture::{Mask, PostureError, PostureModel, PostureParams, RgbPixels};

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

/// The labelled masks of `src`; colour images go through `skin` by `method` with
/// `params.segment` (the one colour path of training, evaluation and recognition).
pub fn load_inputs(
    src: &ImageSource,
    skin: Option<&GaussianSkinModel>,
    method: Segmentation,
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
            segment_frame(&rgb, skin, method, &params.segment).ok().map(|r| r.mask)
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

/// Trains a posture model on `src` (colour images through `skin`, its catalog id and model, by
/// `method`, which is stored with the model).
pub fn train_posture(
    src: &ImageSource,
    skin: Option<(i64, &GaussianSkinModel)>,
    method: Segmentation,
    params: &PostureParams,
) -> Result<TrainedPosture, TrainingError> {
    let inputs = load_inputs(src, skin.map(|s| s.1), method, params)?;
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
        segmentation: if src.is_colour() { method } else { Segmentation::Baseline },
        scene: None,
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
    evaluate_posture_drawn(stored, model_id, src, skin, None)
}

/// [`evaluate_posture`], and with `overlay_dir` one PNG per image there: `ok_<name>.png` or
/// `wrong_<name>.png`, the frame with its skin mask, region contour, predicted and true class
/// (the drawing of `recognize posture --overlay-dir`).
pub fn evaluate_posture_drawn(
    stored: &StoredPostureModel,
    model_id: i64,
    src: &ImageSource,
    skin: Option<&GaussianSkinModel>,
    overlay_dir: Option<&Path>,
) -> Result<ClassificationReport, TrainingError> {
    let model = &stored.model;
    let inputs = load_inputs(src, skin, stored.input.segmentation, &model.params)?;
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
    if let Some(dir) = overlay_dir {
        std::fs::create_dir_all(dir).map_err(|e| input(format!("cannot create {}: {e}", dir.display())))?;
        let style = DrawStyle::default();
        for (k, file) in inputs.files.iter().enumerate() {
            let truth = &inputs.classes[inputs.labels[k]];
            let (frame, result) = explain_input(src, stored, skin, file, inputs.masks[k].as_ref())?;
            let img = draw_explained(&frame, result.as_ref().map_err(|e| e.as_str()), Some(truth), &style);
            let right = pairs[k].1 == Some(pairs[k].0);
            let name = overlay_name(src.path(), file);
            let path = dir.join(format!("{}_{name}.png", if right { "ok" } else { "wrong" }));
            images::save_png(&img, &path)?;
        }
    }
    Ok(classification_report(&model.class_names, &pairs))
}

/// One input again as its frame and classified region (or why there is none), for drawing:
/// colour images through the same [`segment_frame`] as [`load_inputs`], silhouettes as they are.
fn explain_input(
    src: &ImageSource,
    stored: &StoredPostureModel,
    skin: Option<&GaussianSkinModel>,
    file: &str,
    mask: Option<&Mask>,
) -> Result<(RgbPixels, Result<FrameResult, String>), TrainingError> {
    let model = &stored.model;
    if src.is_colour() {
        let skin = skin.ok_or_else(|| input("colour images need a skin model".into()))?;
        let rgb = images::load_rgb(Path::new(file))?;
        let result = segment_frame(&rgb, skin, stored.input.segmentation, &model.params.segment)
            .and_then(|region| model.predict_region(region))
            .map_err(|e| e.to_string());
        return Ok((rgb, result));
    }
    let Some(mask) = mask else {
        return Err(input(format!("{file}: no mask")));
    };
    let frame = mask_to_rgb(mask, None);
    let result = whole_mask_region(mask)
        .ok_or(PostureError::EmptyMask)
        .and_then(|region| model.predict_region(region))
        .map_err(|e| e.to_string());
    Ok((frame, result))
}

/// A file's name for its overlay: its path below `root` with separators as `_`.
fn overlay_name(root: &Path, file: &str) -> String {
    let p = Path::new(file);
    let rel = p.strip_prefix(root).unwrap_or(p);
    let stem = rel.with_extension("");
    stem.to_string_lossy().chars().map(|c| if c.is_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// Who is in each image, read from its file name.
#[derive(Debug, Clone)]
pub enum Grouping {
    /// The first capture group of `pattern` over the file name is the person; with `bounds`
    /// (ascending) the group is a number and the person is the run of numbers between two
    /// bounds it falls in (for sets where people are runs of image numbers).
    Pattern { pattern: regex::Regex, bounds: Vec<u64> },
    /// `file,person` rows; `file` is the file name or the path below the image folder.
    Table(BTreeMap<String, String>),
}

impl Grouping {
    pub fn pattern(pattern: &str, mut bounds: Vec<u64>) -> Result<Self, TrainingError> {
        let pattern = regex::Regex::new(pattern).map_err(|e| input(format!("--group-regex: {e}")))?;
        if pattern.captures_len() < 2 {
            return Err(input("--group-regex needs a capture group, e.g. 'IMG_(\\d+)'".into()));
        }
        bounds.sort_unstable();
        bounds.dedup();
        Ok(Self::Pattern { pattern, bounds })
    }

    /// Reads `file,person` rows (a first row `file,person` is a header; blank lines and `#`
    /// comments are skipped).
    pub fn from_csv(path: &Path) -> Result<Self, TrainingError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| input(format!("cannot read {}: {e}", path.display())))?;
        let mut table = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') || (n == 0 && line == "file,person") {
                continue;
            }
            let Some((file, person)) = line.split_once(',') else {
                return Err(input(format!("{}:{}: expected file,person", path.display(), n + 1)));
            };
            let (file, person) = (file.trim(), person.trim());
            if file.is_empty() || person.is_empty() {
                return Err(input(format!("{}:{}: empty file or person", path.display(), n + 1)));
            }
            table.insert(file.to_string(), person.to_string());
        }
        if table.is_empty() {
            return Err(input(format!("{}: no file,person rows", path.display())));
        }
        Ok(Self::Table(table))
    }

    /// The person of `file` (a path below `root`).
    pub fn person(&self, root: &Path, file: &str) -> Result<String, TrainingError> {
        let p = Path::new(file);
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or(file);
        match self {
            Self::Pattern { pattern, bounds } => {
                let g = pattern
                    .captures(name)
                    .and_then(|c| c.get(1))
                    .ok_or_else(|| {
                        input(format!("{name}: --group-regex {:?} does not match", pattern.as_str()))
                    })?
                    .as_str();
                if bounds.is_empty() {
                    return Ok(g.to_string());
                }
                let v: u64 = g.parse().map_err(|_| {
                    input(format!("{name}: the group {g:?} is not a number (needed with --group-bounds)"))
                })?;
                let k = bounds.partition_point(|&b| b <= v);
                Ok(match k {
                    0 => format!("..{}", bounds[0] - 1),
                    k if k == bounds.len() => format!("{}..", bounds[k - 1]),
                    k => format!("{}..{}", bounds[k - 1], bounds[k] - 1),
                })
            }
            Self::Table(t) => {
                let rel = p.strip_prefix(root).ok().and_then(|r| r.to_str());
                rel.and_then(|r| t.get(r))
                    .or_else(|| t.get(name))
                    .cloned()
                    .ok_or_else(|| input(format!("{file}: not in the groups file")))
            }
        }
    }
}

/// One fold of a by-person evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct PersonFold {
    pub fold: usize,
    /// The held-out people.
    pub people: Vec<String>,
    pub n: usize,
    pub accuracy: f64,
    /// Held-out images without a usable hand (counted as errors).
    pub failed: usize,
    pub train_images: usize,
}

/// Result of [`evaluate_by_person`].
#[derive(Debug, Clone, Serialize)]
pub struct PersonReport {
    pub people: usize,
    /// `leave-one-person-out` or `K folds of whole people`.
    pub scheme: String,
    pub folds: Vec<PersonFold>,
    /// Mean of the folds' accuracies.
    pub mean_accuracy: f64,
    /// Standard deviation of the folds' accuracies.
    pub std_accuracy: f64,
    /// Every held-out image of every fold together.
    pub pooled: ClassificationReport,
}

/// Folds of whole people: every person its own fold (`folds: None`), or `k` folds with the
/// people (sorted by name) dealt out in turn. Returns each image's fold.
pub fn person_folds(
    people: &[String],
    folds: Option<usize>,
) -> Result<(Vec<usize>, Vec<Vec<String>>), TrainingError> {
    let distinct: Vec<String> =
        people.iter().cloned().collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    if distinct.len() < 2 {
        return Err(input(format!("{} person(s) found: need at least 2 to hold people out", distinct.len())));
    }
    let k = match folds {
        None => distinct.len(),
        Some(k) if (2..=distinct.len()).contains(&k) => k,
        Some(k) => {
            return Err(input(format!("--folds {k}: needs 2..={} (the number of people)", distinct.len())))
        }
    };
    let mut members = vec![Vec::new(); k];
    for (i, p) in distinct.iter().enumerate() {
        members[i % k].push(p.clone());
    }
    let of = people.iter().map(|p| distinct.binary_search(p).map(|i| i % k).unwrap_or(0)).collect();
    Ok((of, members))
}

/// By-person evaluation on `src`: the images are segmented once (the stored model's method and
/// skin model), then per fold a model is trained with the stored model's parameters on the
/// other people and tested on the held-out ones.
pub fn evaluate_by_person(
    stored: &StoredPostureModel,
    src: &ImageSource,
    skin: Option<&GaussianSkinModel>,
    grouping: &Grouping,
    folds: Option<usize>,
) -> Result<PersonReport, TrainingError> {
    let params = &stored.model.params;
    let inputs = load_inputs(src, skin, stored.input.segmentation, params)?;
    let people: Vec<String> =
        inputs.files.iter().map(|f| grouping.person(src.path(), f)).collect::<Result<_, _>>()?;
    let (fold_of, members) = person_folds(&people, folds)?;
    let mut reports = Vec::with_capacity(members.len());
    let mut pooled = Vec::new();
    for (f, held_out) in members.iter().enumerate() {
        let (mut masks, mut labels) = (Vec::new(), Vec::new());
        for k in (0..inputs.files.len()).filter(|&k| fold_of[k] != f) {
            if let Some(m) = &inputs.masks[k] {
                masks.push(m.clone());
                labels.push(inputs.labels[k]);
            }
        }
        if masks.is_empty() {
            return Err(input(format!("fold {}: no training image with a hand", f + 1)));
        }
        let (model, _) = PostureModel::train(&masks, &labels, inputs.classes.clone(), params.clone())?;
        let pairs: Vec<(usize, Option<usize>)> = (0..inputs.files.len())
            .filter(|&k| fold_of[k] == f)
            .map(|k| {
                let p = inputs.masks[k].as_ref().and_then(|m| model.predict_mask(m).ok()).map(|p| p.class);
                (inputs.labels[k], p)
            })
            .collect();
        let r = classification_report(&inputs.classes, &pairs);
        reports.push(PersonFold {
            fold: f + 1,
            people: held_out.clone(),
            n: r.n,
            accuracy: r.accuracy,
            failed: r.failed,
            train_images: masks.len(),
        });
        pooled.extend(pairs);
    }
    let accs: Vec<f64> = reports.iter().map(|r| r.accuracy).collect();
    let mean = accs.iter().sum::<f64>() / accs.len().max(1) as f64;
    let var = accs.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (accs.len().max(2) - 1) as f64;
    let distinct = members.iter().map(|m| m.len()).sum();
    Ok(PersonReport {
        people: distinct,
        scheme: match folds {
            None => "leave-one-person-out".into(),
            Some(k) => format!("{k} folds of whole people"),
        },
        folds: reports,
        mean_accuracy: mean,
        std_accuracy: var.sqrt(),
        pooled: classification_report(&inputs.classes, &pooled),
    })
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

    #[test]
    fn people_from_names_bounds_and_tables() {
        let root = Path::new("/d");
        let g = Grouping::pattern(r"IMG_(\d+)", vec![5350, 2000]).unwrap();
        assert_eq!(g.person(root, "/d/3/IMG_1118.JPG").unwrap(), "..1999");
        assert_eq!(g.person(root, "/d/3/IMG_2000.JPG").unwrap(), "2000..5349");
        assert_eq!(g.person(root, "/d/0/IMG_5999.JPG").unwrap(), "5350..");
        assert!(g.person(root, "/d/0/other.png").is_err());
        let plain = Grouping::pattern(r"^(\w+?)_", vec![]).unwrap();
        assert_eq!(plain.person(root, "/d/five/ann_3.png").unwrap(), "ann");
        assert!(Grouping::pattern(r"IMG_\d+", vec![]).is_err());
        assert!(Grouping::pattern(r"(", vec![]).is_err());

        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("g.csv");
        std::fs::write(&csv, "file,person\n# comment\nfive/a.png,ann\nb.png,bob\n").unwrap();
        let t = Grouping::from_csv(&csv).unwrap();
        assert_eq!(t.person(root, "/d/five/a.png").unwrap(), "ann");
        assert_eq!(t.person(root, "/d/zero/b.png").unwrap(), "bob");
        assert!(t.person(root, "/d/zero/c.png").is_err());
        std::fs::write(&csv, "a.png;ann\n").unwrap();
        assert!(Grouping::from_csv(&csv).is_err());
    }

    #[test]
    fn folds_hold_whole_people_out() {
        let people: Vec<String> = ["c", "a", "b", "a", "c", "d"].iter().map(|s| s.to_string()).collect();
        let (of, members) = person_folds(&people, None).unwrap();
        assert_eq!(members.len(), 4);
        assert_eq!(of, vec![2, 0, 1, 0, 2, 3]);
        let (of, members) = person_folds(&people, Some(2)).unwrap();
        assert_eq!(
            members,
            vec![vec!["a".to_string(), "c".to_string()], vec!["b".to_string(), "d".to_string()]]
        );
        // the two images of a person are always in the same fold
        assert_eq!(of[1], of[3]);
        assert_eq!(of[0], of[4]);
        assert!(person_folds(&people, Some(5)).is_err());
        assert!(person_folds(&people[1..2], None).is_err());
    }

    #[test]
    fn overlay_names_keep_the_class_folder() {
        assert_eq!(overlay_name(Path::new("/d"), "/d/5/IMG_12.JPG"), "5_IMG_12");
        assert_eq!(overlay_name(Path::new("/x"), "record 3"), "record_3");
    }
}
