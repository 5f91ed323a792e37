//! Posture classification: one RBF SVM (one-against-all) per orientation bin on fixed-length
//! IDSC features, and the pipelines for silhouettes and colour frames.
//!
//! Colour frame: the stored segmentation method ([`super::segment`]) → PCA orientation bin → contour → IDSC →
//! feature → that bin's SVM → class + probabilities. Silhouettes (binary masks, or grey images
//! thresholded by [`silhouette_mask`]) skip the skin step.
//!
//! Training groups the samples by the orientation bin of their own region; a bin with fewer than
//! `min_per_bin` samples borrows the samples of the nearest bins (±1, ±2, … circularly, since
//! 0° ≡ 180°) until it has enough.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use serde::{Deserialize, Serialize};

use super::features::{bag_of_words, canonical_arcs, canonical_start, sqrt_hists, Codebook, FeatureKind};
use super::idsc::{describe, IdscDescriptor, IdscParams};
use super::image::{largest_component, Connectivity, Mask, RgbPixels};
use super::orientation::{orientation, Orientation};
use super::rng::SplitMix64;
use super::segment::{segment_frame, Segmentation};
use super::skin::{GaussianSkinModel, HandRegion, SegmentParams};
use super::svm::{OneVsAllSvm, SvmParams};
use super::PostureError;

/// All parameters of the posture model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostureParams {
    /// IDSC settings. Default: the reference's (n = 100, 8 × 12 bins) with `fill_holes = true`,
    /// because segmented hands have pin-holes that would otherwise cut visibility lines.
    pub idsc: IdscParams,
    /// Orientation bins over 0–180°. Default 10 (18° each).
    pub n_orientation_bins: usize,
    /// A bin with fewer training samples borrows from its neighbours (±1, ±2, …) until it has at
    /// least this many. Default 3000, by measurement on the hand silhouettes (5 131 distinct
    /// training images, 174–964 per own bin): 7-class test accuracy 84.3 % with 150 (bins almost
    /// never borrow), 91.0 % with 1500, 92.2 % with 3000, and 92.65 % with a single bin (`cargo
    /// run --release --example posture_variants`) — the IDSC is rotation-invariant already, so
    /// narrow bins mainly starve the SVMs of data.
    pub min_per_bin: usize,
    pub feature: FeatureKind,
    pub svm: SvmParams,
    /// Point histograms sampled for the k-means codebook. Default 30 000.
    pub codebook_sample: usize,
    /// Lloyd iterations of the codebook. Default 25.
    pub codebook_iterations: usize,
    /// Drop exact duplicate (mask, label) training samples. Default `true` (the silhouette train
    /// split holds 9 724 images of which only 5 131 are distinct).
    pub dedupe_training: bool,
    pub seed: u64,
    /// Skin segmentation settings of the colour-frame pipeline.
    pub segment: SegmentParams,
}

impl Default for PostureParams {
    fn default() -> Self {
        Self {
            idsc: IdscParams { fill_holes: true, ..IdscParams::default() },
            n_orientation_bins: 10,
            min_per_bin: 3000,
            feature: FeatureKind::default(),
            svm: SvmParams::default(),
            codebook_sample: 30_000,
            codebook_iterations: 25,
            dedupe_training: true,
            seed: 1,
            segment: SegmentParams::default(),
        }
    }
}

/// Thresholds a grey image into a silhouette: foreground where `v > threshold` (light shape) or
/// `v <= threshold` (`dark_foreground`, a dark hand on a light background).
pub fn silhouette_mask(
    width: usize,
    height: usize,
    gray: &[u8],
    threshold: u8,
    dark_foreground: bool,
) -> Result<Mask, PostureError> {
    let m = Mask {
        width,
        height,
        data: gray.iter().map(|&v| if dark_foreground { v <= threshold } else { v > threshold }).collect(),
    };
    m.validate()?;
    Ok(m)
}

/// A classified posture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub class: usize,
    pub class_name: String,
    /// Probability-like scores per class (sum 1), see [`super::svm`].
    pub probabilities: Vec<f64>,
    pub orientation_bin: usize,
    pub orientation: Orientation,
}

/// Shape analysis of one silhouette: everything the classifier and the drawing need.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeAnalysis {
    pub orientation: Orientation,
    pub descriptor: IdscDescriptor,
}

/// Orientation and IDSC of the largest blob of a mask.
pub fn analyse(mask: &Mask, idsc: &IdscParams) -> Result<ShapeAnalysis, PostureError> {
    mask.validate()?;
    let blob = largest_component(mask, Connectivity::Four).ok_or(PostureError::EmptyMask)?;
    let orientation = orientation(&blob)?;
    let descriptor = describe(&blob, idsc)?;
    Ok(ShapeAnalysis { orientation, descriptor })
}

/// The trained model (serialisable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostureModel {
    pub params: PostureParams,
    pub class_names: Vec<String>,
    pub codebook: Option<Codebook>,
    /// One SVM per orientation bin.
    pub bins: Vec<OneVsAllSvm>,
    /// Training samples per bin (own bin only, before borrowing).
    pub samples_per_bin: Vec<usize>,
}

/// Summary of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub input_samples: usize,
    pub duplicates_dropped: usize,
    pub failed_samples: usize,
    pub used_samples: usize,
    pub samples_per_bin: Vec<usize>,
    pub samples_per_bin_after_borrowing: Vec<usize>,
}

fn feature_of(
    params: &PostureParams,
    codebook: Option<&Codebook>,
    a: &ShapeAnalysis,
) -> Result<Vec<f32>, PostureError> {
    match params.feature {
        FeatureKind::BagOfWords { .. } => {
            let cb =
                codebook.ok_or_else(|| PostureError::InvalidParam("bag of words without codebook".into()))?;
            bag_of_words(&a.descriptor, cb)
        }
        FeatureKind::CanonicalArcs { arcs } => {
            let s = canonical_start(&a.descriptor.points, a.orientation.centroid, a.orientation.axis);
            canonical_arcs(&a.descriptor, s, arcs)
        }
    }
}

impl PostureModel {
    /// Trains on silhouettes with labels `0..class_names.len()`.
    pub fn train(
        masks: &[Mask],
        labels: &[usize],
        class_names: Vec<String>,
        params: PostureParams,
    ) -> Result<(Self, TrainingSummary), PostureError> {
        let analyses: Vec<Result<ShapeAnalysis, PostureError>> =
            masks.iter().map(|m| analyse(m, &params.idsc)).collect();
        Self::train_from_analyses(masks, &analyses, labels, class_names, params)
    }

    /// Like [`Self::train`] with precomputed [`analyse`] results (lets evaluations reuse the IDSC
    /// of the same images for several feature kinds).
    pub fn train_from_analyses(
        masks: &[Mask],
        analyses: &[Result<ShapeAnalysis, PostureError>],
        labels: &[usize],
        class_names: Vec<String>,
        params: PostureParams,
    ) -> Result<(Self, TrainingSummary), PostureError> {
        let nc = class_names.len();
        if masks.len() != labels.len() || analyses.len() != labels.len() || masks.is_empty() {
            return Err(PostureError::Training(
                "masks, analyses and labels differ in length or are empty".into(),
            ));
        }
        if nc == 0 || labels.iter().any(|&l| l >= nc) {
            return Err(PostureError::Training("labels out of range of class_names".into()));
        }
        let nb = params.n_orientation_bins.max(1);
        // dedupe
        let mut keep = Vec::new();
        let mut dropped = 0;
        if params.dedupe_training {
            let mut seen = std::collections::HashSet::new();
            for (i, m) in masks.iter().enumerate() {
                if seen.insert((m.width, m.height, m.data.clone(), labels[i])) {
                    keep.push(i);
                } else {
                    dropped += 1;
                }
            }
        } else {
            keep = (0..masks.len()).collect();
        }
        let mut items: Vec<(usize, &ShapeAnalysis)> = Vec::new();
        let mut failed = 0;
        for &i in &keep {
            match &analyses[i] {
                Ok(a) => items.push((i, a)),
                Err(_) => failed += 1,
            }
        }
        if items.is_empty() {
            return Err(PostureError::Training("no usable training sample".into()));
        }
        // codebook
        let codebook = match params.feature {
            FeatureKind::BagOfWords { k } => {
                let total: usize = items.iter().map(|(_, a)| a.descriptor.n_points()).sum();
                let dim = items[0].1.descriptor.n_bins();
                let mut idx: Vec<(usize, usize)> = Vec::with_capacity(total);
                for (t, (_, a)) in items.iter().enumerate() {
                    for p in 0..a.descriptor.n_points() {
                        idx.push((t, p));
                    }
                }
                let mut rng = SplitMix64::new(params.seed);
                rng.shuffle(&mut idx);
                idx.truncate(params.codebook_sample.max(k));
                let mut data = Vec::with_capacity(idx.len() * dim);
                for &(t, p) in &idx {
                    let d = &items[t].1.descriptor;
                    data.extend(d.point_hist(p).iter().map(|v| v.max(0.0).sqrt()));
                }
                let _ = sqrt_hists; // (same transform as `sqrt_hists`)
                Some(Codebook::train(&data, dim, k, params.codebook_iterations, params.seed)?)
            }
            FeatureKind::CanonicalArcs { .. } => None,
        };
        let mut feats = Vec::with_capacity(items.len());
        let mut bin_of = Vec::with_capacity(items.len());
        for (_, a) in &items {
            feats.push(feature_of(&params, codebook.as_ref(), a)?);
            bin_of.push(a.orientation.bin(nb));
        }
        let mut samples_per_bin = vec![0usize; nb];
        for &b in &bin_of {
            samples_per_bin[b] += 1;
        }
        let mut after = vec![0usize; nb];
        let mut bins = Vec::with_capacity(nb);
        for b in 0..nb {
            let mut chosen: Vec<usize> = (0..items.len()).filter(|&t| bin_of[t] == b).collect();
            let mut dist = 1;
            while chosen.len() < params.min_per_bin && dist <= nb / 2 {
                let l = (b + nb - dist % nb) % nb;
                let r = (b + dist) % nb;
                for t in 0..items.len() {
                    if bin_of[t] == l || (r != l && bin_of[t] == r) {
                        chosen.push(t);
                    }
                }
                dist += 1;
            }
            after[b] = chosen.len();
            let xs: Vec<Vec<f32>> = chosen.iter().map(|&t| feats[t].clone()).collect();
            let ys: Vec<usize> = chosen.iter().map(|&t| labels[items[t].0]).collect();
            bins.push(OneVsAllSvm::train(&xs, &ys, nc, &params.svm)?);
        }
        let summary = TrainingSummary {
            input_samples: masks.len(),
            duplicates_dropped: dropped,
            failed_samples: failed,
            used_samples: items.len(),
            samples_per_bin: samples_per_bin.clone(),
            samples_per_bin_after_borrowing: after,
        };
        Ok((Self { params, class_names, codebook, bins, samples_per_bin }, summary))
    }

    /// Classifies an analysed shape.
    pub fn predict_analysis(&self, a: &ShapeAnalysis) -> Result<Prediction, PostureError> {
        let feat = feature_of(&self.params, self.codebook.as_ref(), a)?;
        let b = a.orientation.bin(self.bins.len().max(1));
        let svm = self.bins.get(b).ok_or_else(|| PostureError::InvalidParam("model has no bins".into()))?;
        let (class, probabilities) = svm.predict(&feat)?;
        Ok(Prediction {
            class,
            class_name: self.class_names.get(class).cloned().unwrap_or_default(),
            probabilities,
            orientation_bin: b,
            orientation: a.orientation,
        })
    }

    /// Classifies a silhouette (foreground = hand).
    pub fn predict_mask(&self, mask: &Mask) -> Result<Prediction, PostureError> {
        self.predict_analysis(&analyse(mask, &self.params.idsc)?)
    }

    /// The full colour-frame pipeline: `method` (the one stored with the model) segments the
    /// hand, then [`Self::predict_region`].
    pub fn predict_frame(
        &self,
        frame: &RgbPixels,
        skin: &GaussianSkinModel,
        method: Segmentation,
    ) -> Result<FrameResult, PostureError> {
        self.predict_region(segment_frame(frame, skin, method, &self.params.segment)?)
    }

    /// Classifies a segmented hand region, keeping what explains the result in frame coordinates.
    pub fn predict_region(&self, region: HandRegion) -> Result<FrameResult, PostureError> {
        let a = analyse(&region.mask, &self.params.idsc)?;
        let prediction = self.predict_analysis(&a)?;
        let (ox, oy) = (region.bbox.0 as f64, region.bbox.1 as f64);
        let contour = a.descriptor.points.iter().map(|p| [p[0] + ox, p[1] + oy]).collect();
        let mut orient = a.orientation;
        orient.centroid = [orient.centroid[0] + ox, orient.centroid[1] + oy];
        Ok(FrameResult { prediction: Prediction { orientation: orient, ..prediction }, region, contour })
    }
}

/// Result of [`PostureModel::predict_frame`]: the prediction and the intermediate results (frame
/// coordinates) that explain it.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    pub prediction: Prediction,
    pub region: HandRegion,
    pub contour: Vec<[f64; 2]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A "hand": palm disk with `fingers` rectangles, rotated by `angle` (radians), on 64×64.
    pub(crate) fn toy_hand(fingers: usize, angle: f64, jitter: f64) -> Mask {
        let mut m = Mask::new(64, 64);
        let (c, s) = (angle.cos(), angle.sin());
        for y in 0..64 {
            for x in 0..64 {
                let (dx, dy) = (x as f64 - 32.0, y as f64 - 36.0);
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                let palm = u * u + v * v <= (11.0 + jitter).powi(2);
                let mut fin = false;
                for f in 0..fingers {
                    let fu = -9.0 + 18.0 * f as f64 / (fingers.max(2) - 1) as f64;
                    if (u - fu).abs() <= 2.2 && v < 0.0 && v > -26.0 {
                        fin = true;
                    }
                }
                if palm || fin {
                    m.set(x, y, true);
                }
            }
        }
        m
    }

    #[test]
    fn learns_toy_postures_and_round_trips() {
        let mut masks = Vec::new();
        let mut labels = Vec::new();
        let mut rng = SplitMix64::new(5);
        for k in 0..24 {
            for (cl, f) in [0usize, 2, 5].iter().enumerate() {
                masks.push(toy_hand(*f, rng.range(-0.3, 0.3) + (k % 2) as f64 * 0.2, rng.range(-1.0, 1.0)));
                labels.push(cl);
            }
        }
        let names = vec!["fist".to_string(), "peace".to_string(), "five".to_string()];
        for feature in [FeatureKind::BagOfWords { k: 16 }, FeatureKind::CanonicalArcs { arcs: 5 }] {
            let params = PostureParams {
                feature,
                min_per_bin: 30,
                codebook_sample: 2000,
                idsc: IdscParams {
                    contour: super::super::contour::ContourParams { n_points: 40, ..Default::default() },
                    fill_holes: true,
                    ..IdscParams::default()
                },
                ..PostureParams::default()
            };
            let (model, summary) = PostureModel::train(&masks, &labels, names.clone(), params).unwrap();
            assert_eq!(summary.used_samples + summary.duplicates_dropped + summary.failed_samples, 72);
            let p = model.predict_mask(&toy_hand(5, 0.1, 0.0)).unwrap();
            assert_eq!(p.class_name, "five");
            assert!((p.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            let p = model.predict_mask(&toy_hand(0, -0.1, 0.5)).unwrap();
            assert_eq!(p.class_name, "fist");
            let js = serde_json::to_string(&model).unwrap();
            let back: PostureModel = serde_json::from_str(&js).unwrap();
            let (x, y) = (
                back.predict_mask(&toy_hand(2, 0.0, 0.0)).unwrap(),
                model.predict_mask(&toy_hand(2, 0.0, 0.0)).unwrap(),
            );
            assert_eq!(x.class, y.class);
            assert!(x.probabilities.iter().zip(&y.probabilities).all(|(a, b)| (a - b).abs() < 1e-6));
            assert!(matches!(model.predict_mask(&Mask::new(10, 10)), Err(PostureError::EmptyMask)));
        }
        assert!(PostureModel::train(&masks, &labels[..3], names, PostureParams::default()).is_err());
    }
}
