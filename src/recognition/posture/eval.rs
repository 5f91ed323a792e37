//! Evaluation functions (pure: data in, serialisable reports out).

use serde::{Deserialize, Serialize};

use super::classify::{analyse, PostureModel, PostureParams, ShapeAnalysis, TrainingSummary};
use super::features::FeatureKind;
use super::image::Mask;
use super::rng::SplitMix64;
use super::skin::{GaussianSkinModel, HistogramSkinModel, LabelledPixel, SkinClassifier};
use super::PostureError;

/// Binary detection figures (positive = skin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinaryMetrics {
    pub accuracy: f64,
    /// True-positive rate (skin recall).
    pub tpr: f64,
    /// False-positive rate (non-skin called skin).
    pub fpr: f64,
    pub tp: usize,
    pub fp: usize,
    pub tn: usize,
    pub fn_: usize,
}

impl BinaryMetrics {
    pub fn from_pairs(it: impl Iterator<Item = (bool, bool)>) -> Self {
        let (mut tp, mut fp, mut tn, mut fn_) = (0, 0, 0, 0);
        for (truth, pred) in it {
            match (truth, pred) {
                (true, true) => tp += 1,
                (false, true) => fp += 1,
                (false, false) => tn += 1,
                (true, false) => fn_ += 1,
            }
        }
        let n = (tp + fp + tn + fn_).max(1) as f64;
        Self {
            accuracy: (tp + tn) as f64 / n,
            tpr: tp as f64 / (tp + fn_).max(1) as f64,
            fpr: fp as f64 / (fp + tn).max(1) as f64,
            tp,
            fp,
            tn,
            fn_,
        }
    }
}

/// Gaussian vs histogram skin models on one seeded held-out split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkinReport {
    pub seed: u64,
    pub train_fraction: f64,
    pub prior_skin: f64,
    pub histogram_bins: usize,
    pub n_train: usize,
    pub n_test: usize,
    pub gaussian: BinaryMetrics,
    pub histogram: BinaryMetrics,
    pub gaussian_model: GaussianSkinModel,
}

/// Shuffles `pixels` with `seed`, trains both models on the first `train_fraction`, tests on the rest.
pub fn evaluate_skin(
    pixels: &[LabelledPixel],
    train_fraction: f64,
    seed: u64,
    prior_skin: f64,
    histogram_bins: usize,
) -> Result<SkinReport, PostureError> {
    if !(train_fraction > 0.0 && train_fraction < 1.0) {
        return Err(PostureError::InvalidParam(format!("train_fraction {train_fraction}")));
    }
    let mut idx: Vec<usize> = (0..pixels.len()).collect();
    SplitMix64::new(seed).shuffle(&mut idx);
    let n_train = (pixels.len() as f64 * train_fraction).round() as usize;
    let train: Vec<LabelledPixel> = idx[..n_train].iter().map(|&i| pixels[i]).collect();
    let test: Vec<LabelledPixel> = idx[n_train..].iter().map(|&i| pixels[i]).collect();
    if test.is_empty() {
        return Err(PostureError::InvalidParam("empty test split".into()));
    }
    let g = GaussianSkinModel::train(&train, prior_skin)?;
    let h = HistogramSkinModel::train(&train, histogram_bins, prior_skin)?;
    Ok(SkinReport {
        seed,
        train_fraction,
        prior_skin,
        histogram_bins,
        n_train,
        n_test: test.len(),
        gaussian: BinaryMetrics::from_pairs(test.iter().map(|p| (p.skin, g.is_skin(p.rgb)))),
        histogram: BinaryMetrics::from_pairs(test.iter().map(|p| (p.skin, h.is_skin(p.rgb)))),
        gaussian_model: g,
    })
}

/// Multi-class figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassificationReport {
    pub class_names: Vec<String>,
    pub n: usize,
    pub accuracy: f64,
    /// `confusion[truth][predicted]`; samples whose analysis failed are counted in `failed` and as errors.
    pub confusion: Vec<Vec<usize>>,
    pub recall: Vec<f64>,
    pub failed: usize,
}

/// Builds a report from `(truth, Some(predicted) | None = failed)`.
pub fn classification_report(
    class_names: &[String],
    pairs: &[(usize, Option<usize>)],
) -> ClassificationReport {
    let nc = class_names.len();
    let mut confusion = vec![vec![0usize; nc]; nc];
    let mut correct = 0;
    let mut failed = 0;
    for &(t, p) in pairs {
        match p {
            Some(p) if t < nc && p < nc => {
                confusion[t][p] += 1;
                correct += usize::from(t == p);
            }
            _ => failed += 1,
        }
    }
    let recall = (0..nc)
        .map(|c| {
            let tot = pairs.iter().filter(|(t, _)| *t == c).count();
            confusion[c][c] as f64 / tot.max(1) as f64
        })
        .collect();
    ClassificationReport {
        class_names: class_names.to_vec(),
        n: pairs.len(),
        accuracy: correct as f64 / pairs.len().max(1) as f64,
        confusion,
        recall,
        failed,
    }
}

/// Results of one feature representation on the silhouettes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SilhouetteReport {
    pub feature: FeatureKind,
    pub training: TrainingSummary,
    /// Distinct training images (exact duplicates removed before training).
    pub distinct_training_images: usize,
    /// Test images that also occur verbatim in the training split (they stay in the test figures).
    pub test_images_also_in_train: usize,
    pub seven_class: ClassificationReport,
    /// A two-class model trained on fist + five only, tested on the fist + five test images.
    pub open_closed_binary_model: ClassificationReport,
    /// The 7-class model on the fist + five test images, deciding between those two classes only.
    pub open_closed_from_seven_class: ClassificationReport,
    /// Accuracy of the 7-class model on the 17-or-so test images not in train (`None` if all are).
    pub seven_class_accuracy_on_unseen_only: f64,
    pub train_seconds_hint: Option<f64>,
}

/// Trains and tests one model per entry of `variants` (all sharing `variants[0].idsc`; the IDSC of
/// every distinct image is computed once). `open` / `closed` are the class indices of "five" and "fist".
#[allow(clippy::too_many_arguments)]
pub fn evaluate_silhouettes(
    train_masks: &[Mask],
    train_labels: &[usize],
    test_masks: &[Mask],
    test_labels: &[usize],
    class_names: &[String],
    variants: &[PostureParams],
    open_class: usize,
    closed_class: usize,
) -> Result<Vec<SilhouetteReport>, PostureError> {
    let first = variants.first().ok_or_else(|| PostureError::InvalidParam("no variant".into()))?;
    if variants.iter().any(|v| v.idsc != first.idsc) {
        return Err(PostureError::InvalidParam("variants must share IDSC parameters".into()));
    }
    if train_masks.len() != train_labels.len() || test_masks.len() != test_labels.len() {
        return Err(PostureError::InvalidParam("masks and labels differ in length".into()));
    }
    // distinct training images
    let mut seen = std::collections::HashSet::new();
    let mut uniq = Vec::new();
    for (i, m) in train_masks.iter().enumerate() {
        if seen.insert((m.data.clone(), train_labels[i])) {
            uniq.push(i);
        }
    }
    let train_set: std::collections::HashSet<&Vec<bool>> = train_masks.iter().map(|m| &m.data).collect();
    let in_train: Vec<bool> = test_masks.iter().map(|m| train_set.contains(&m.data)).collect();
    let u_masks: Vec<Mask> = uniq.iter().map(|&i| train_masks[i].clone()).collect();
    let u_labels: Vec<usize> = uniq.iter().map(|&i| train_labels[i]).collect();
    let u_an: Vec<Result<ShapeAnalysis, PostureError>> =
        u_masks.iter().map(|m| analyse(m, &first.idsc)).collect();
    let t_an: Vec<Result<ShapeAnalysis, PostureError>> =
        test_masks.iter().map(|m| analyse(m, &first.idsc)).collect();
    let oc: Vec<usize> =
        (0..u_labels.len()).filter(|&i| u_labels[i] == open_class || u_labels[i] == closed_class).collect();
    let two_names = vec![
        class_names.get(closed_class).cloned().unwrap_or_default(),
        class_names.get(open_class).cloned().unwrap_or_default(),
    ];
    let to_two = |l: usize| usize::from(l == open_class);
    let mut out = Vec::new();
    for params in variants {
        let (model, training) = PostureModel::train_from_analyses(
            &u_masks,
            &u_an,
            &u_labels,
            class_names.to_vec(),
            params.clone(),
        )?;
        let mut pairs = Vec::new();
        let mut oc_pairs = Vec::new();
        let mut unseen = (0usize, 0usize);
        for (k, a) in t_an.iter().enumerate() {
            let pred = a.as_ref().ok().and_then(|a| model.predict_analysis(a).ok());
            let t = test_labels[k];
            pairs.push((t, pred.as_ref().map(|p| p.class)));
            if !in_train[k] {
                unseen.0 += 1;
                unseen.1 += usize::from(pred.as_ref().is_some_and(|p| p.class == t));
            }
            if t == open_class || t == closed_class {
                let two = pred.map(|p| {
                    let po = p.probabilities.get(open_class).copied().unwrap_or(0.0);
                    let pc = p.probabilities.get(closed_class).copied().unwrap_or(0.0);
                    usize::from(po > pc)
                });
                oc_pairs.push((to_two(t), two));
            }
        }
        // binary model
        let b_masks: Vec<Mask> = oc.iter().map(|&i| u_masks[i].clone()).collect();
        let b_an: Vec<Result<ShapeAnalysis, PostureError>> = oc.iter().map(|&i| u_an[i].clone()).collect();
        let b_labels: Vec<usize> = oc.iter().map(|&i| to_two(u_labels[i])).collect();
        let (bmodel, _) =
            PostureModel::train_from_analyses(&b_masks, &b_an, &b_labels, two_names.clone(), params.clone())?;
        let mut b_pairs = Vec::new();
        for (k, a) in t_an.iter().enumerate() {
            let t = test_labels[k];
            if t == open_class || t == closed_class {
                let pred = a.as_ref().ok().and_then(|a| bmodel.predict_analysis(a).ok()).map(|p| p.class);
                b_pairs.push((to_two(t), pred));
            }
        }
        out.push(SilhouetteReport {
            feature: params.feature.clone(),
            training,
            distinct_training_images: uniq.len(),
            test_images_also_in_train: in_train.iter().filter(|&&b| b).count(),
            seven_class: classification_report(class_names, &pairs),
            open_closed_binary_model: classification_report(&two_names, &b_pairs),
            open_closed_from_seven_class: classification_report(&two_names, &oc_pairs),
            seven_class_accuracy_on_unseen_only: unseen.1 as f64 / unseen.0.max(1) as f64,
            train_seconds_hint: None,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_and_reports() {
        let m = BinaryMetrics::from_pairs(
            [(true, true), (true, false), (false, false), (false, true)].into_iter(),
        );
        assert_eq!((m.tp, m.fn_, m.tn, m.fp), (1, 1, 1, 1));
        assert!((m.accuracy - 0.5).abs() < 1e-12);
        let names = vec!["a".to_string(), "b".to_string()];
        let r = classification_report(&names, &[(0, Some(0)), (1, Some(0)), (1, None)]);
        assert_eq!(r.confusion, vec![vec![1, 0], vec![1, 0]]);
        assert_eq!(r.failed, 1);
        assert!((r.accuracy - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn skin_eval_is_seeded() {
        let mut px = Vec::new();
        let mut rng = SplitMix64::new(2);
        for _ in 0..300 {
            let j = (rng.next_f64() * 20.0) as u8;
            px.push(LabelledPixel { rgb: [200 + j, 140 + j, 110], skin: true });
            px.push(LabelledPixel { rgb: [40 + j, 90, 160 + j], skin: false });
        }
        let a = evaluate_skin(&px, 0.7, 9, 0.5, 32).unwrap();
        let b = evaluate_skin(&px, 0.7, 9, 0.5, 32).unwrap();
        assert_eq!(a.gaussian, b.gaussian);
        assert!(a.gaussian.accuracy > 0.95 && a.histogram.accuracy > 0.95);
        assert!(evaluate_skin(&px, 1.0, 9, 0.5, 32).is_err());
    }
}
