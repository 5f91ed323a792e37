//! `graspdb train posture|skin`, `eval posture|skin|idsc|keypoints`, `recognize posture`.
//!
//! Models live in the catalog: kind `skin` (a [`GaussianSkinModel`]) and kind `posture`
//! (a [`PostureModel`] plus how its images were turned into masks).
//!
//! Image inputs of `train posture` / `eval posture`:
//! * `--images DIR`: one sub-folder per class (PNG, JPEG, BMP, GIF, PBM/PGM/PPM). Colour images
//!   go through a skin model (`--skin-model ID`, or the newest `skin` model); with `--silhouette`
//!   the images are masks already (or a dark hand on a light background: `--foreground dark`),
//!   thresholded at `--threshold`;
//! * `--silhouettes-pbm DIR`: the hand-silhouette data set folder as it ships
//!   (`derived/{train_9724,test_667}_images_64x64.pbm` + label files), split `--split train|test`
//!   (default: train for `train`, test for `eval`), optionally `--per-class N` first images of
//!   each class.
//!
//! `train posture --segmentation baseline|adaptive|adaptive-wrist` picks how colour images
//! become hand regions; the method is stored with the model and `eval posture`, `recognize
//! posture` and the `posture` job use it. `eval posture --overlay-dir DIR` draws every image
//! (`ok_`/`wrong_<name>.png`, `confusion.png`), `--confusion FILE.png` the matrix alone;
//! `--group-regex R [--group-bounds B,..]` or `--groups F.csv` evaluate by person instead
//! (leave one person out, or `--folds K` folds of whole people, retrained per fold).

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use serde::Serialize;

use super::errors::workflow_error;
use super::Output;
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::public_data::images::{self, Foreground};
use crate::public_data::skin_uci;
use crate::recognition::keypoints::{self, KeypointParams};
use crate::recognition::posture::classify::TrainingSummary;
use crate::recognition::posture::draw::{draw_confusion, DrawStyle};
use crate::recognition::posture::eval::evaluate_skin;
use crate::recognition::posture::segment::Segmentation;
use crate::recognition::posture::skin::GaussianSkinModel;
use crate::recognition::posture::PostureParams;

use crate::workflows::posture::shapes::{self, IdscRetrievalRequest, KeypointEvalRequest};
use crate::workflows::posture::skin::{self, SkinPixels};
use crate::workflows::posture::training;
use crate::workflows::posture::SKIN_KIND;
use crate::workflows::posture::{
    load_posture, recognize_session, save_posture, write_posture_channel, DerivedBy, RecognizeOptions,
    SessionRecognition,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FgArg {
    /// Bright shape on a dark background (masks, Kimia, MPEG-7).
    Light,
    /// Dark shape on a light background.
    Dark,
}

impl From<FgArg> for Foreground {
    fn from(f: FgArg) -> Self {
        match f {
            FgArg::Light => Foreground::Light,
            FgArg::Dark => Foreground::Dark,
        }
    }
}

/// How colour images become hand regions (stored with the model).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SegmentationArg {
    /// UCI skin model per pixel, dilation, largest region.
    Baseline,
    /// The frame's own wall (border ring) and skin models.
    Adaptive,
    /// Adaptive, with the forearm cut beyond the palm.
    AdaptiveWrist,
}

impl From<SegmentationArg> for Segmentation {
    fn from(s: SegmentationArg) -> Self {
        match s {
            SegmentationArg::Baseline => Segmentation::Baseline,
            SegmentationArg::Adaptive => Segmentation::Adaptive,
            SegmentationArg::AdaptiveWrist => Segmentation::AdaptiveWrist,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitArg {
    Train,
    Test,
}

/// Where the labelled images come from (shared by `train posture` and `eval posture`).
#[derive(Debug, Args)]
pub struct ImageSource {
    /// Folder with one sub-folder per class.
    #[arg(long, conflicts_with = "silhouettes_pbm")]
    pub images: Option<PathBuf>,
    /// The hand-silhouette data set folder (PBM records + label files).
    #[arg(long)]
    pub silhouettes_pbm: Option<PathBuf>,
    /// Split of `--silhouettes-pbm` (default: train for training, test for evaluation).
    #[arg(long, value_enum)]
    pub split: Option<SplitArg>,
    /// Use at most N images per class (the first N in file order).
    #[arg(long)]
    pub per_class: Option<usize>,
    /// The images are silhouettes (masks), not colour frames.
    #[arg(long)]
    pub silhouette: bool,
    /// Luma threshold of silhouettes.
    #[arg(long, default_value_t = 127)]
    pub threshold: u8,
    /// Which side of the threshold is the hand.
    #[arg(long, value_enum, default_value = "light")]
    pub foreground: FgArg,
    /// Skin model for colour images (default: the newest `skin` model in the catalog).
    #[arg(long)]
    pub skin_model: Option<i64>,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub source: ImageSource,
    /// Model name in the catalog.
    #[arg(long, default_value = "posture")]
    pub name: String,
    /// Orientation bins (0–180°).
    #[arg(long)]
    pub orientation_bins: Option<usize>,
    /// Minimum samples per orientation bin (bins borrow from neighbours below this).
    #[arg(long)]
    pub min_per_bin: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How colour images become hand regions; stored with the model, used again by `eval
    /// posture`, `recognize posture` and the `posture` job.
    #[arg(long, value_enum, default_value = "baseline")]
    pub segmentation: SegmentationArg,
}

#[derive(Debug, Args)]
pub struct SkinTrainArgs {
    /// UCI-style pixel file (`B G R label` rows, label 1 skin, 2 non-skin).
    #[arg(long, conflicts_with = "masks", required_unless_present = "masks")]
    pub pixels: Option<PathBuf>,
    /// Folder of image + mask pairs: `<name>.<ext>` and `<name>_mask.<ext>` (mask: white = skin).
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Prior probability of skin in the MAP decision.
    #[arg(long, default_value_t = 0.5)]
    pub prior: f64,
    #[arg(long, default_value = "skin")]
    pub name: String,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Posture model id.
    #[arg(long)]
    pub model: i64,
    #[command(flatten)]
    pub source: ImageSource,
    /// Write `ok_<name>.png` / `wrong_<name>.png` per image (skin mask, region contour,
    /// predicted and true class) and `confusion.png` into this folder.
    #[arg(long)]
    pub overlay_dir: Option<PathBuf>,
    /// Write the confusion matrix as a PNG.
    #[arg(long)]
    pub confusion: Option<PathBuf>,
    /// By person: the first capture group of this regex over each file name is the person
    /// (retrains per fold with the model's parameters, on the images of `--images`).
    #[arg(long, conflicts_with = "groups")]
    pub group_regex: Option<String>,
    /// With `--group-regex`: the group is a number and people are the runs between these
    /// bounds (e.g. `5350,5360,...`).
    #[arg(long, value_delimiter = ',', requires = "group_regex")]
    pub group_bounds: Vec<u64>,
    /// By person: a CSV of `file,person` rows (file name, or path below the image folder).
    #[arg(long)]
    pub groups: Option<PathBuf>,
    /// By person: this many folds of whole people (default: leave one person out).
    #[arg(long)]
    pub folds: Option<usize>,
}

#[derive(Debug, Args)]
pub struct SkinEvalArgs {
    /// UCI-style pixel file (default: `skin-uci/Skin_NonSkin.txt` in the data-set folder, see README).
    #[arg(long)]
    pub pixels: Option<PathBuf>,
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    #[arg(long, default_value_t = 0.7)]
    pub train_fraction: f64,
    #[arg(long, default_value_t = 0.5)]
    pub prior: f64,
    /// Bins per axis of the histogram model.
    #[arg(long, default_value_t = 32)]
    pub bins: usize,
}

#[derive(Debug, Args)]
pub struct IdscEvalArgs {
    /// Shape folder: one sub-folder per class, or flat `<class>-<n>.<ext>` / `<class>_<n>.<ext>` files.
    #[arg(long)]
    pub retrieval: PathBuf,
    /// Also match mirrored shapes.
    #[arg(long)]
    pub mirror: bool,
    #[arg(long, default_value_t = 127)]
    pub threshold: u8,
    #[arg(long, value_enum, default_value = "light")]
    pub foreground: FgArg,
    /// Worker threads of the distance matrix (default: available cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Debug, Args)]
pub struct KeypointsEvalArgs {
    /// Detection radius, pixels.
    #[arg(long, default_value_t = 10.0)]
    pub radius: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Training (gallery) bodies, arms-down family.
    #[arg(long, default_value_t = 150)]
    pub train: usize,
    /// Test bodies per family.
    #[arg(long, default_value_t = 100)]
    pub test: usize,
    /// Resampled contour points per body (IDSC `n`).
    #[arg(long, default_value_t = 300)]
    pub n_points: usize,
    /// IDSC log-distance bins.
    #[arg(long, default_value_t = 8)]
    pub n_dist: usize,
    /// IDSC angle bins.
    #[arg(long, default_value_t = 12)]
    pub n_theta: usize,
    /// Gallery neighbours on each side of a keypoint's contour sample.
    #[arg(long, default_value_t = 1)]
    pub neighbours: usize,
    /// Also put the mirrored training bodies into the gallery.
    #[arg(long)]
    pub mirror_gallery: bool,
}

#[derive(Debug, Args)]
pub struct RecognizeArgs {
    /// Session id.
    pub session: String,
    /// Posture model id.
    #[arg(long)]
    pub model: i64,
    /// Skin model id (default: the one the posture model was trained with, else the newest).
    #[arg(long)]
    pub skin_model: Option<i64>,
    /// Classify every N-th frame of each camera topic.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Camera topics (default: every `sensor_msgs/msg/CompressedImage` stream of the session).
    #[arg(long)]
    pub topic: Vec<String>,
    /// Write an overlay PNG for each classified frame into this folder.
    #[arg(long)]
    pub overlay_dir: Option<PathBuf>,
    /// Do not write the per-frame results as a derived channel (by default they go to
    /// `<data>/derived/<session>/posture-model<M>.mcap`, replaced by a re-run).
    #[arg(long)]
    pub no_derived: bool,
    /// An open/closed model on an emulated session: write the class over time against the
    /// emulator's hand truth and the glove here (SVG). The scores against the truth are
    /// reported whether or not this is given.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Glove threshold of that comparison: closed when the mean flexure is above it.
    #[arg(long, default_value_t = crate::workflows::posture::hand_state::GLOVE_THRESHOLD)]
    pub glove_threshold: f64,
}

// ---------------------------------------------------------------------------------------------
// models in the catalog

fn load_skin(catalog: &Catalog, id: Option<i64>) -> anyhow::Result<(i64, GaussianSkinModel)> {
    if id.is_none() && catalog.list_models(Some(SKIN_KIND))?.is_empty() {
        bail!("no skin model in the catalog: train one with `graspdb train skin` or pass --silhouette");
    }
    crate::workflows::posture::load_skin(catalog, id).map_err(workflow_error)
}

impl ImageSource {
    /// The library's description of these images (`default_split` for `--silhouettes-pbm`).
    fn source(&self, default_split: SplitArg) -> anyhow::Result<training::ImageSource> {
        let kind = match (&self.silhouettes_pbm, &self.images) {
            (Some(dir), _) => training::SourceKind::SilhouettesPbm {
                dir: dir.clone(),
                split: match self.split.unwrap_or(default_split) {
                    SplitArg::Train => training::Split::Train,
                    SplitArg::Test => training::Split::Test,
                },
            },
            (None, Some(dir)) => training::SourceKind::Folder(dir.clone()),
            (None, None) => bail!("give --images DIR or --silhouettes-pbm DIR"),
        };
        Ok(training::ImageSource {
            kind,
            per_class: self.per_class,
            silhouette: self.silhouette,
            threshold: self.threshold,
            foreground: self.foreground.into(),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// train

#[derive(Debug, Serialize)]
struct TrainReport {
    model: i64,
    name: String,
    segmentation: Segmentation,
    classes: Vec<String>,
    images: usize,
    no_hand: usize,
    summary: TrainingSummary,
    seconds: f64,
}

pub fn train(a: &TrainArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let mut params = PostureParams { seed: a.seed, ..PostureParams::default() };
    if let Some(b) = a.orientation_bins {
        params.n_orientation_bins = b;
    }
    if let Some(m) = a.min_per_bin {
        params.min_per_bin = m;
    }
    let source = a.source.source(SplitArg::Train)?;
    let skin = if source.is_colour() { Some(load_skin(&catalog, a.source.skin_model)?) } else { None };
    let t = std::time::Instant::now();
    let trained = training::train_posture(
        &source,
        skin.as_ref().map(|(id, m)| (*id, m)),
        a.segmentation.into(),
        &params,
    )?;
    let id = save_posture(&catalog, &a.name, &params, &trained.stored, &trained.training_json(&source))
        .map_err(workflow_error)?;
    let report = TrainReport {
        model: id,
        name: a.name.clone(),
        segmentation: trained.stored.input.segmentation,
        classes: trained.stored.model.class_names.clone(),
        images: trained.images,
        no_hand: trained.no_hand,
        summary: trained.summary,
        seconds: t.elapsed().as_secs_f64(),
    };
    out.emit(&report, || {
        format!(
            "posture model {id} ({}, segmentation {}): {} classes {:?}, {} images ({} without a hand, {} duplicates dropped), {:.1} s\n",
            report.name,
            report.segmentation,
            report.classes.len(),
            report.classes,
            report.images,
            report.no_hand,
            report.summary.duplicates_dropped,
            report.seconds
        )
    })
}

pub fn train_skin(a: &SkinTrainArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let source = match (&a.pixels, &a.masks) {
        (Some(p), _) => SkinPixels::Uci(p),
        (None, Some(dir)) => SkinPixels::Masks(dir),
        (None, None) => bail!("give --pixels FILE or --masks DIR"),
    };
    let t = skin::train_skin(&catalog, source, &a.name, a.prior).map_err(workflow_error)?;
    let (id, train_fit) = (t.model_id, &t.training_fit);
    let v = serde_json::json!({"model": id, "pixels": t.pixels, "skin_pixels": t.skin_pixels, "training_fit": train_fit});
    out.emit(&v, || {
        format!(
            "skin model {id}: {} pixels ({} skin), training accuracy {:.2} %\n",
            t.pixels,
            t.skin_pixels,
            100.0 * train_fit.accuracy
        )
    })
}

// ---------------------------------------------------------------------------------------------
// eval

#[derive(Debug, Serialize)]
struct PostureEval {
    model: i64,
    segmentation: Segmentation,
    accuracy: f64,
    n: usize,
    /// Images without a usable hand (counted as errors).
    failed: usize,
    classes: Vec<String>,
    recall: Vec<f64>,
    /// `confusion[true][predicted]`, in `classes` order.
    confusion: Vec<Vec<usize>>,
}

fn confusion_text(classes: &[String], recall: &[f64], confusion: &[Vec<usize>]) -> String {
    let mut s = format!("{:>10} {:>7}  confusion (row = true, column = predicted)\n", "class", "recall");
    for (i, c) in classes.iter().enumerate() {
        s.push_str(&format!("{c:>10} {:>6.1}%  {:?}\n", 100.0 * recall[i], confusion[i]));
    }
    s
}

fn write_confusion(
    path: &std::path::Path,
    classes: &[String],
    confusion: &[Vec<usize>],
) -> anyhow::Result<()> {
    let img = draw_confusion(classes, confusion, &DrawStyle::default());
    images::save_png(&img, path).with_context(|| format!("cannot write {}", path.display()))
}

pub fn eval(a: &EvalArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let stored = load_posture(&catalog, a.model).map_err(workflow_error)?;
    let source = a.source.source(SplitArg::Test)?;
    let skin = if source.is_colour() {
        Some(load_skin(&catalog, a.source.skin_model.or(stored.input.skin_model))?.1)
    } else {
        None
    };
    let grouping = match (&a.group_regex, &a.groups) {
        (Some(r), _) => Some(training::Grouping::pattern(r, a.group_bounds.clone())?),
        (None, Some(f)) => Some(training::Grouping::from_csv(f)?),
        (None, None) => None,
    };
    if let Some(g) = grouping {
        if a.overlay_dir.is_some() {
            bail!("--overlay-dir draws one model's results: leave it out of a by-person evaluation");
        }
        return eval_by_person(a, &stored, &source, skin.as_ref(), &g, out);
    }
    if a.folds.is_some() {
        bail!("--folds needs --group-regex or --groups");
    }
    let r =
        training::evaluate_posture_drawn(&stored, a.model, &source, skin.as_ref(), a.overlay_dir.as_deref())?;
    if let Some(dir) = &a.overlay_dir {
        write_confusion(&dir.join("confusion.png"), &r.class_names, &r.confusion)?;
    }
    if let Some(p) = &a.confusion {
        write_confusion(p, &r.class_names, &r.confusion)?;
    }
    let e = PostureEval {
        model: a.model,
        segmentation: stored.input.segmentation,
        accuracy: r.accuracy,
        n: r.n,
        failed: r.failed,
        classes: r.class_names.clone(),
        recall: r.recall.clone(),
        confusion: r.confusion.clone(),
    };
    out.emit(&e, || {
        let mut s = format!(
            "model {} (segmentation {}): accuracy {:.2} % on {} images ({} without a hand)\n",
            e.model,
            e.segmentation,
            100.0 * e.accuracy,
            e.n,
            e.failed
        );
        s.push_str(&confusion_text(&e.classes, &e.recall, &e.confusion));
        s
    })
}

fn eval_by_person(
    a: &EvalArgs,
    stored: &crate::workflows::posture::StoredPostureModel,
    source: &training::ImageSource,
    skin: Option<&GaussianSkinModel>,
    grouping: &training::Grouping,
    out: &Output,
) -> anyhow::Result<()> {
    let t = std::time::Instant::now();
    let r = training::evaluate_by_person(stored, source, skin, grouping, a.folds)?;
    if let Some(p) = &a.confusion {
        write_confusion(p, &r.pooled.class_names, &r.pooled.confusion)?;
    }
    let v = serde_json::json!({
        "model": a.model,
        "segmentation": stored.input.segmentation,
        "by_person": r,
        "seconds": t.elapsed().as_secs_f64(),
    });
    out.emit(&v, || {
        let mut s = format!(
            "model {} parameters (segmentation {}), {} people, {}: retrained per fold\n",
            a.model, stored.input.segmentation, r.people, r.scheme
        );
        for f in &r.folds {
            let who = if f.people.len() <= 3 { f.people.join(", ") } else { format!("{} people", f.people.len()) };
            s.push_str(&format!(
                "  fold {:>3}: {:>6.2} % of {:>4} images ({} without a hand; trained on {}), held out: {who}\n",
                f.fold,
                100.0 * f.accuracy,
                f.n,
                f.failed,
                f.train_images
            ));
        }
        s.push_str(&format!(
            "mean accuracy {:.2} % (sd {:.2} over {} folds); pooled {:.2} % on {} images ({} without a hand)\n",
            100.0 * r.mean_accuracy,
            100.0 * r.std_accuracy,
            r.folds.len(),
            100.0 * r.pooled.accuracy,
            r.pooled.n,
            r.pooled.failed
        ));
        s.push_str(&confusion_text(&r.pooled.class_names, &r.pooled.recall, &r.pooled.confusion));
        s
    })
}

pub fn eval_skin(a: &SkinEvalArgs, _data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let set = crate::public_data::SKIN_UCI;
    let path = match (&a.pixels, set.find()) {
        (Some(p), _) => p.clone(),
        (None, Some(dir)) => dir.join(set.marker),
        (None, None) => anyhow::bail!("no --pixels given, and the default: {}", set.how_to_get()),
    };
    let pixels = skin_uci::load(&path)?;
    let r = evaluate_skin(&pixels, a.train_fraction, a.seed, a.prior, a.bins)?;
    let v = serde_json::json!({
        "pixels": path.display().to_string(),
        "seed": r.seed,
        "train_fraction": r.train_fraction,
        "n_train": r.n_train,
        "n_test": r.n_test,
        "gaussian": r.gaussian,
        "histogram": r.histogram,
        "histogram_bins": r.histogram_bins,
    });
    out.emit(&v, || {
        let mut s = format!("{} train / {} test pixels (seed {})\n", r.n_train, r.n_test, r.seed);
        for (name, m) in
            [("gaussian MAP", &r.gaussian), (&format!("histogram {}²", r.histogram_bins)[..], &r.histogram)]
        {
            s.push_str(&format!(
                "{name:14} accuracy {:.2} %  TPR {:.2} %  FPR {:.2} %\n",
                100.0 * m.accuracy,
                100.0 * m.tpr,
                100.0 * m.fpr
            ));
        }
        s
    })
}

pub fn eval_idsc(a: &IdscEvalArgs, _data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let req = IdscRetrievalRequest {
        folder: &a.retrieval,
        mirror: a.mirror,
        threshold: a.threshold,
        foreground: a.foreground.into(),
        threads: a.threads,
    };
    let res = shapes::idsc_retrieval(&req)?;
    let (r, k_max, threads) = (&res.report, res.k_max, res.threads);
    let (t_desc, t_match) = (res.descriptor_seconds, res.matching_seconds);
    let v = serde_json::json!({
        "shapes": r.n_shapes,
        "classes": res.classes,
        "mirror": a.mirror,
        "bullseye": r.bullseye_percent,
        "top_k": r.top_k,
        "top_k_sum": r.top_k_sum,
        "nn1": r.nn1_percent,
        "descriptor_seconds": t_desc,
        "matching_seconds": t_match,
    });
    out.emit(&v, || {
        format!(
            "{} shapes in {} classes (mirror {}): bullseye {:.2} %, 1-NN {:.2} %\ntop-1..{k_max}: {:?} (sum {})\n\
             descriptors {:.2} s, matching {:.2} s on {threads} thread(s)\n",
            r.n_shapes,
            res.classes,
            a.mirror,
            r.bullseye_percent,
            r.nn1_percent,
            r.top_k,
            r.top_k_sum,
            t_desc,
            t_match
        )
    })
}

pub fn eval_keypoints(a: &KeypointsEvalArgs, _data: &DataDir, out: &Output) -> anyhow::Result<()> {
    if a.train == 0 || a.test == 0 {
        bail!("--train and --test must be positive");
    }
    let mut kp = KeypointParams::default();
    kp.idsc.contour.n_points = a.n_points;
    kp.idsc.n_dist = a.n_dist;
    kp.idsc.n_theta = a.n_theta;
    kp.gallery_neighbours = a.neighbours;
    kp.mirror_gallery = a.mirror_gallery;
    let req =
        KeypointEvalRequest { radius: a.radius, seed: a.seed, train: a.train, test: a.test, params: kp };
    let res = shapes::keypoint_eval(&req)?;
    let v = serde_json::json!({
        "radius_px": a.radius,
        "seed": a.seed,
        "train": a.train,
        "test": a.test,
        "train_family": res.train_family,
        "held_out_family": res.held_out_family,
    });
    out.emit(&v, || {
        let mut s = format!(
            "gallery: {} arms-down bodies, n = {}, {}×{} bins, ±{} neighbours{}; detection within {} px\n",
            a.train,
            a.n_points,
            a.n_dist,
            a.n_theta,
            a.neighbours,
            if a.mirror_gallery { ", mirrored bodies too" } else { "" },
            a.radius
        );
        let row = |name: &str, v: [f64; 4]| {
            format!(
                "{name:16} {:>12.1}% {:>12.1}% {:>12.1}% {:>12.1}%\n",
                100.0 * v[0],
                100.0 * v[1],
                100.0 * v[2],
                100.0 * v[3]
            )
        };
        let (r0, r1) = (&res.train_family, &res.held_out_family);
        for (title, at_joint) in [
            ("within the radius of the projected truth (contour point nearest the joint)", false),
            ("within the radius of the joint itself", true),
        ] {
            s.push_str(&format!("{title}:\n"));
            s.push_str(&format!(
                "{:16} {:>13} {:>13} {:>13} {:>13}\n",
                "", "train family", "", "held-out", ""
            ));
            s.push_str(&format!(
                "{:16} {:>13} {:>13} {:>13} {:>13}\n",
                "keypoint", "plain", "+side step", "plain", "+side step"
            ));
            let pick = |k: &keypoints::KeypointRate| {
                if at_joint {
                    (k.rate_at_joint, k.rate_at_joint_side_step)
                } else {
                    (k.rate, k.rate_side_step)
                }
            };
            for (k0, k1) in r0.per_keypoint.iter().zip(&r1.per_keypoint) {
                let ((a, b), (c, d)) = (pick(k0), pick(k1));
                s.push_str(&row(k0.keypoint.name(), [a, b, c, d]));
            }
            let all = |r: &keypoints::KeypointReport| {
                if at_joint {
                    (r.overall_rate_at_joint, r.overall_rate_at_joint_side_step)
                } else {
                    (r.overall_rate, r.overall_rate_side_step)
                }
            };
            let ((a, b), (c, d)) = (all(r0), all(r1));
            s.push_str(&row("overall", [a, b, c, d]));
        }
        s
    })
}

// ---------------------------------------------------------------------------------------------
// recognize

pub fn recognize(a: &RecognizeArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let stored = load_posture(&catalog, a.model).map_err(workflow_error)?;
    let skin =
        crate::workflows::posture::skin_for(&catalog, &stored, a.skin_model).map_err(workflow_error)?;
    let skin_id = skin.as_ref().map(|s| s.0);
    let session = catalog.session(&a.session)?;
    let topics: Vec<String> = if a.topic.is_empty() {
        crate::workflows::posture::camera_topics(&catalog, &a.session).map_err(workflow_error)?
    } else {
        a.topic.clone()
    };
    let path = data.resolve(&session.mcap_path);
    let scene =
        crate::workflows::posture::session_scene(&catalog, &session.id, &path, &topics, &stored.input)
            .map_err(workflow_error)?;
    let opts = RecognizeOptions {
        every: a.every,
        overlay_dir: a.overlay_dir.clone(),
        segmentation: stored.input.segmentation,
        scene,
    };
    let r = recognize_session(&path, &topics, &stored.model, skin.as_ref().map(|s| &s.1), &opts)
        .map_err(workflow_error)?;
    let derived = if a.no_derived || r.frames.is_empty() {
        None
    } else {
        let by = DerivedBy { job_id: None, model_id: a.model, skin_model_id: skin_id };
        let name = format!("posture-model{}", a.model);
        Some(
            write_posture_channel(data, &catalog, &session.id, &name, by, &stored.model.class_names, &r)
                .map_err(workflow_error)?,
        )
    };
    use crate::workflows::posture::hand_state::{score_recognition, write_timeline};
    let truth = score_recognition(&path, &stored.model.class_names, &r, a.glove_threshold)?;
    if let Some(plot) = &a.plot {
        let Some(t) = &truth else {
            bail!("--plot needs an open/closed model and a session with hand truth (emulated cameras)");
        };
        write_timeline(plot, &t.timeline)?;
    }
    let v = serde_json::json!({
        "session": a.session,
        "model": a.model,
        "skin_model": skin_id,
        "truth": truth,
        "plot": a.plot.as_ref().map(|p| p.display().to_string()),
        "segmentation": opts.segmentation,
        "every": opts.every.max(1),
        "derived": derived.as_ref().map(|d| crate::workflows::posture::derived_json(d, &r)),
        "result": r,
    });
    out.emit(&v, || {
        let mut s = match skin_id {
            Some(k) => format!("session {} with posture model {} (skin model {k})\n", a.session, a.model),
            None => format!("session {} with posture model {} (segmentation scene)\n", a.session, a.model),
        };
        if let Some(sc) = &r.scene {
            s.push_str(&format!("the hand located by: {}\n", sc.guide));
        }
        if r.topics.is_empty() {
            s.push_str("no camera frames (sensor_msgs/msg/CompressedImage) in the session\n");
        }
        for t in &r.topics {
            s.push_str(&format!(
                "{}: {} frames, {} classified, {} without a hand; classes {:?}\n",
                t.topic, t.frames_in_file, t.frames_classified, t.frames_failed, t.class_counts
            ));
            for seg in &t.segments {
                s.push_str(&format!(
                    "  {:>10.3} s – {:>10.3} s  {:<10} {:>5} frames  p̄ {:.2}\n",
                    seg.start_ns.saturating_sub(session_start(&r)) as f64 * 1e-9,
                    seg.end_ns.saturating_sub(session_start(&r)) as f64 * 1e-9,
                    seg.class.as_deref().unwrap_or("-"),
                    seg.frames,
                    seg.mean_probability
                ));
            }
        }
        if let Some(t) = &truth {
            let sc = &t.scores;
            s.push_str(&format!(
                "against the emulator's truth: {:.2} % of {} frames with the hand in view (top {:.2} %, side {:.2} %; {} without a class); class vs glove {:.2} % of {} frames\n",
                100.0 * sc.all.accuracy,
                t.frames_in_view,
                100.0 * sc.top.accuracy,
                100.0 * sc.side.accuracy,
                sc.all.failed,
                100.0 * t.glove.predicted,
                t.glove.frames
            ));
        }
        if let Some(d) = &derived {
            s.push_str(&format!(
                "per-frame results: {} ({} messages, graspdb_msgs/msg/PostureResult on /posture/<camera topic>)\n",
                data.resolve(&d.path).display(),
                d.messages
            ));
        }
        s
    })
}

fn session_start(r: &SessionRecognition) -> u64 {
    r.frames.iter().map(|f| f.log_time_ns).min().unwrap_or(0)
}
