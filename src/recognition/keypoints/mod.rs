//! Body keypoints on silhouettes by IDSC lookup.
//!
//! A [`Gallery`] holds, for each keypoint (head, shoulders, elbows, hands), the IDSC point
//! histograms of that keypoint on training silhouettes. On a new silhouette every keypoint is the
//! contour sample whose histogram has the smallest L1 distance to any gallery histogram of that
//! keypoint.
//!
//! **Truth on the contour.** Joints such as elbows and shoulders often lie inside the silhouette
//! (an arm along the torso hides its elbow; a shoulder is always inside). The truth of a keypoint
//! is therefore its *projection*: the nearest point of the outer contour (the dense, unresampled
//! iso-line) to the true joint position. A detection is correct when it lies within `radius`
//! pixels of that projection. The evaluation also reports how far the joints are from the contour
//! (mean projection distance) so the projection's effect is visible.
//!
//! No public data set fits, so [`body`] renders silhouettes of an articulated capsule model with
//! seeded random poses and exact joint positions, in two clearly different pose families.

pub mod body;

use serde::{Deserialize, Serialize};

use crate::recognition::posture::contour::{outer_contour, sample_shape};
use crate::recognition::posture::idsc::{describe_sampled, IdscParams};
use crate::recognition::posture::{Mask, PostureError};

/// The keypoints, in the order of all `[_; N_KEYPOINTS]` arrays. Left / right are as seen in the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Keypoint {
    Head,
    LeftShoulder,
    RightShoulder,
    LeftElbow,
    RightElbow,
    LeftHand,
    RightHand,
}

pub const N_KEYPOINTS: usize = 7;
pub const ALL_KEYPOINTS: [Keypoint; N_KEYPOINTS] = [
    Keypoint::Head,
    Keypoint::LeftShoulder,
    Keypoint::RightShoulder,
    Keypoint::LeftElbow,
    Keypoint::RightElbow,
    Keypoint::LeftHand,
    Keypoint::RightHand,
];

impl Keypoint {
    pub fn name(self) -> &'static str {
        match self {
            Keypoint::Head => "head",
            Keypoint::LeftShoulder => "left_shoulder",
            Keypoint::RightShoulder => "right_shoulder",
            Keypoint::LeftElbow => "left_elbow",
            Keypoint::RightElbow => "right_elbow",
            Keypoint::LeftHand => "left_hand",
            Keypoint::RightHand => "right_hand",
        }
    }
}

/// Errors of the keypoint module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeypointError {
    #[error(transparent)]
    Shape(#[from] PostureError),
    #[error("the gallery has no entry for {0}")]
    EmptyGallery(&'static str),
    #[error("{0} training samples but {1} keypoint sets")]
    Mismatch(usize, usize),
}

/// Parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeypointParams {
    /// IDSC settings. Default: reference bins, but 200 contour points (a body contour is ~5× longer
    /// than a hand's; 100 points would space samples ~9 px apart on these 200×240 renderings).
    pub idsc: IdscParams,
    /// Also store the histograms of the `gallery_neighbours` samples on each side of the keypoint's
    /// sample (tolerates the sampling phase). Default 1.
    pub gallery_neighbours: usize,
}

impl Default for KeypointParams {
    fn default() -> Self {
        let mut idsc = IdscParams::default();
        idsc.contour.n_points = 200;
        Self { idsc, gallery_neighbours: 1 }
    }
}

/// Nearest point of the dense outer contour of `mask` to `p`, and its distance.
pub fn project_to_contour(
    mask: &Mask,
    p: [f64; 2],
    params: &IdscParams,
) -> Result<([f64; 2], f64), PostureError> {
    let (_, poly) = outer_contour(mask, &params.contour)?;
    let pad = params.contour.padding.max(1) as f64;
    let mut best = ([0.0, 0.0], f64::INFINITY);
    for q in poly {
        let q = [q[0] - pad, q[1] - pad];
        let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
        if d < best.1 {
            best = (q, d);
        }
    }
    Ok(best)
}

struct Analysed {
    points: Vec<[f64; 2]>,
    hists: Vec<Vec<f32>>,
}

fn analyse(mask: &Mask, p: &KeypointParams) -> Result<Analysed, PostureError> {
    let s = sample_shape(mask, &p.idsc.contour)?;
    let d = describe_sampled(&s, &p.idsc)?;
    let hists = (0..d.n_points()).map(|i| d.point_hist(i).to_vec()).collect();
    Ok(Analysed { points: d.points, hists })
}

fn nearest_index(points: &[[f64; 2]], q: [f64; 2]) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, p) in points.iter().enumerate() {
        let d = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

/// Keypoint gallery (serialisable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gallery {
    pub params: KeypointParams,
    /// Per keypoint, the stored histograms.
    pub entries: Vec<Vec<Vec<f32>>>,
}

/// Detected keypoints with their L1 costs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub points: [[f64; 2]; N_KEYPOINTS],
    pub costs: [f64; N_KEYPOINTS],
}

#[inline]
fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

impl Gallery {
    /// Builds the gallery from silhouettes and their true joint positions (image coordinates).
    pub fn build(
        masks: &[Mask],
        truths: &[[[f64; 2]; N_KEYPOINTS]],
        params: KeypointParams,
    ) -> Result<Self, KeypointError> {
        if masks.len() != truths.len() {
            return Err(KeypointError::Mismatch(masks.len(), truths.len()));
        }
        let mut entries = vec![Vec::new(); N_KEYPOINTS];
        for (m, t) in masks.iter().zip(truths) {
            let a = analyse(m, &params)?;
            let n = a.points.len();
            for k in 0..N_KEYPOINTS {
                let (proj, _) = project_to_contour(m, t[k], &params.idsc)?;
                let i = nearest_index(&a.points, proj);
                let g = params.gallery_neighbours.min(n / 2) as i64;
                for off in -g..=g {
                    let j = (i as i64 + off).rem_euclid(n as i64) as usize;
                    entries[k].push(a.hists[j].clone());
                }
            }
        }
        Ok(Self { params, entries })
    }

    /// Detects all keypoints on a silhouette.
    pub fn detect(&self, mask: &Mask) -> Result<Detection, KeypointError> {
        let a = analyse(mask, &self.params)?;
        let mut points = [[0.0; 2]; N_KEYPOINTS];
        let mut costs = [0.0; N_KEYPOINTS];
        for k in 0..N_KEYPOINTS {
            if self.entries[k].is_empty() {
                return Err(KeypointError::EmptyGallery(ALL_KEYPOINTS[k].name()));
            }
            let mut best = (f32::INFINITY, 0usize);
            for (i, h) in a.hists.iter().enumerate() {
                let mut m = f32::INFINITY;
                for g in &self.entries[k] {
                    let d = l1(h, g);
                    if d < m {
                        m = d;
                    }
                }
                if m < best.0 {
                    best = (m, i);
                }
            }
            points[k] = a.points[best.1];
            costs[k] = best.0 as f64;
        }
        Ok(Detection { points, costs })
    }
}

/// Per-keypoint figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeypointRate {
    pub keypoint: Keypoint,
    /// Share of test silhouettes where the detection is within `radius` of the projected truth.
    pub rate: f64,
    /// Mean distance detection ↔ projected truth, pixels.
    pub mean_error_px: f64,
    /// Mean distance true joint ↔ contour (how far the projection moved it), pixels.
    pub mean_projection_px: f64,
    /// Share of test silhouettes whose true joint lies within `radius` of the contour at all.
    pub joint_near_contour: f64,
}

/// Evaluation report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeypointReport {
    pub radius_px: f64,
    pub n_test: usize,
    pub gallery_entries_per_keypoint: usize,
    pub per_keypoint: Vec<KeypointRate>,
    /// Mean of the per-keypoint rates.
    pub overall_rate: f64,
}

/// Detection rate per keypoint within `radius_px` of the projected truth.
pub fn evaluate(
    gallery: &Gallery,
    masks: &[Mask],
    truths: &[[[f64; 2]; N_KEYPOINTS]],
    radius_px: f64,
) -> Result<KeypointReport, KeypointError> {
    if masks.len() != truths.len() || masks.is_empty() {
        return Err(KeypointError::Mismatch(masks.len(), truths.len()));
    }
    let mut hit = [0usize; N_KEYPOINTS];
    let mut err = [0f64; N_KEYPOINTS];
    let mut proj_d = [0f64; N_KEYPOINTS];
    let mut near = [0usize; N_KEYPOINTS];
    for (m, t) in masks.iter().zip(truths) {
        let det = gallery.detect(m)?;
        for k in 0..N_KEYPOINTS {
            let (proj, d) = project_to_contour(m, t[k], &gallery.params.idsc)?;
            let e = ((det.points[k][0] - proj[0]).powi(2) + (det.points[k][1] - proj[1]).powi(2)).sqrt();
            err[k] += e;
            proj_d[k] += d;
            hit[k] += usize::from(e <= radius_px);
            near[k] += usize::from(d <= radius_px);
        }
    }
    let n = masks.len() as f64;
    let per_keypoint: Vec<KeypointRate> = (0..N_KEYPOINTS)
        .map(|k| KeypointRate {
            keypoint: ALL_KEYPOINTS[k],
            rate: hit[k] as f64 / n,
            mean_error_px: err[k] / n,
            mean_projection_px: proj_d[k] / n,
            joint_near_contour: near[k] as f64 / n,
        })
        .collect();
    let overall_rate = per_keypoint.iter().map(|r| r.rate).sum::<f64>() / N_KEYPOINTS as f64;
    Ok(KeypointReport {
        radius_px,
        n_test: masks.len(),
        gallery_entries_per_keypoint: gallery.entries.first().map_or(0, |e| e.len()),
        per_keypoint,
        overall_rate,
    })
}

#[cfg(test)]
mod tests {
    use super::body::{generate, PoseFamily, RenderParams};
    use super::*;

    #[test]
    fn same_family_detection_works_and_is_deterministic() {
        let rp = RenderParams::default();
        let train = generate(PoseFamily::ArmsDown, 12, 1, &rp);
        let test = generate(PoseFamily::ArmsDown, 4, 2, &rp);
        let tm: Vec<Mask> = train.iter().map(|s| s.mask.clone()).collect();
        let tt: Vec<_> = train.iter().map(|s| s.keypoints).collect();
        let mut p = KeypointParams::default();
        p.idsc.contour.n_points = 120;
        let g = Gallery::build(&tm, &tt, p).unwrap();
        let em: Vec<Mask> = test.iter().map(|s| s.mask.clone()).collect();
        let et: Vec<_> = test.iter().map(|s| s.keypoints).collect();
        let r1 = evaluate(&g, &em, &et, 12.0).unwrap();
        let r2 = evaluate(&g, &em, &et, 12.0).unwrap();
        assert_eq!(r1, r2);
        let head = &r1.per_keypoint[0];
        assert!(head.rate >= 0.75, "{r1:?}");
        assert!(matches!(g.detect(&Mask::new(10, 10)), Err(KeypointError::Shape(PostureError::EmptyMask))));
        assert!(Gallery::build(&tm, &tt[..1], KeypointParams::default()).is_err());
    }
}
