//! Baseline: dynamic time warping, 1-nearest neighbour, on the normalised resampled paths.
//!
//! Each reach's normalised path (the equal-chord points of
//! [`TrajectoryFeatures::path`](crate::trajectory::TrajectoryFeatures)) is resampled
//! to [`DtwParams::points`] points equally spaced in arc length, optionally extended by a fourth
//! coordinate `orientation_weight · angle/90°` (fingertip-plane angle to the vertical; 0 when
//! unknown). The local cost is the Euclidean distance between points; the DTW distance is the
//! minimal sum of local costs over monotone, continuous warping paths from `(0, 0)` to
//! `(n−1, m−1)` (steps (1,0), (0,1), (1,1)), divided by `n + m`, optionally restricted to a
//! Sakoe–Chiba band. A query takes the label of the training path at the smallest distance (the
//! first one on ties).

use crate::trajectory::features::TrajectoryFeatures;
use crate::trajectory::TrajectoryError;
use serde::{Deserialize, Serialize};

/// Baseline choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DtwParams {
    /// Points per resampled path (default 48: ≈ 2.5 % of the path apart, finer than the features'
    /// parts and cheap: 48² cells per comparison).
    pub points: usize,
    /// Sakoe–Chiba band as a fraction of the length (`None`, the default: unconstrained).
    pub band: Option<f64>,
    /// Weight of the orientation coordinate (default 0: the path alone, as specified).
    pub orientation_weight: f64,
}

impl Default for DtwParams {
    fn default() -> Self {
        DtwParams { points: 48, band: None, orientation_weight: 0.0 }
    }
}

/// Training paths.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DtwModel {
    /// Parameters.
    pub params: DtwParams,
    /// `(label, resampled path)` per training reach.
    pub templates: Vec<(String, Vec<[f64; 4]>)>,
}

/// Result of a 1-NN query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DtwResult {
    /// Label of the nearest training path.
    pub label: String,
    /// Its index among the templates.
    pub nearest: usize,
    /// The DTW distance.
    pub distance: f64,
}

/// Resamples a reach's path to `n` points equally spaced in arc length (see the module docs).
pub fn resample_path(f: &TrajectoryFeatures, n: usize, orientation_weight: f64) -> Vec<[f64; 4]> {
    let pts: Vec<[f64; 4]> = f
        .path
        .iter()
        .map(|p| [p.q[0], p.q[1], p.q[2], orientation_weight * p.normal_angle_deg.unwrap_or(0.0) / 90.0])
        .collect();
    let n = n.max(1);
    if pts.len() < 2 {
        return vec![pts.first().copied().unwrap_or([0.0; 4]); n];
    }
    let mut cum = vec![0.0];
    for w in pts.windows(2) {
        let d = ((0..3).map(|k| (w[1][k] - w[0][k]).powi(2)).sum::<f64>()).sqrt();
        cum.push(cum[cum.len() - 1] + d);
    }
    let total = cum[cum.len() - 1];
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for i in 0..n {
        let s = if n == 1 { 0.0 } else { total * i as f64 / (n - 1) as f64 };
        while seg + 2 < cum.len() && cum[seg + 1] < s {
            seg += 1;
        }
        let len = cum[seg + 1] - cum[seg];
        let u = if len > 0.0 { ((s - cum[seg]) / len).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (pts[seg], pts[seg + 1]);
        out.push([
            a[0] + u * (b[0] - a[0]),
            a[1] + u * (b[1] - a[1]),
            a[2] + u * (b[2] - a[2]),
            a[3] + u * (b[3] - a[3]),
        ]);
    }
    out
}

fn cost(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// DTW distance (see the module docs); `f64::INFINITY` for an empty series.
pub fn dtw_distance(a: &[[f64; 4]], b: &[[f64; 4]], band: Option<f64>) -> f64 {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return f64::INFINITY;
    }
    let w = band.map_or(usize::MAX, |f| ((f.max(0.0) * n.max(m) as f64).ceil() as usize).max(n.abs_diff(m)));
    let mut prev = vec![f64::INFINITY; m];
    let mut cur = vec![f64::INFINITY; m];
    for (i, ai) in a.iter().enumerate() {
        cur.iter_mut().for_each(|c| *c = f64::INFINITY);
        let lo = i.saturating_sub(w);
        let hi = i.saturating_add(w).min(m - 1);
        for j in lo..=hi {
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let up = if i > 0 { prev[j] } else { f64::INFINITY };
                let left = if j > 0 { cur[j - 1] } else { f64::INFINITY };
                let diag = if i > 0 && j > 0 { prev[j - 1] } else { f64::INFINITY };
                up.min(left).min(diag)
            };
            cur[j] = best + cost(ai, &b[j]);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m - 1] / (n + m) as f64
}

impl DtwModel {
    /// Stores the resampled training paths.
    pub fn train(
        examples: &[(&str, &TrajectoryFeatures)],
        params: &DtwParams,
    ) -> Result<Self, TrajectoryError> {
        if examples.is_empty() {
            return Err(TrajectoryError::NoTrainingData("no example".into()));
        }
        if params.points < 2 || !params.orientation_weight.is_finite() {
            return Err(TrajectoryError::InvalidParam("DTW needs points >= 2 and a finite weight".into()));
        }
        let templates = examples
            .iter()
            .map(|(l, f)| (l.to_string(), resample_path(f, params.points, params.orientation_weight)))
            .collect();
        Ok(DtwModel { params: params.clone(), templates })
    }

    /// Label of the nearest training path.
    pub fn classify(&self, f: &TrajectoryFeatures) -> Result<DtwResult, TrajectoryError> {
        let q = resample_path(f, self.params.points, self.params.orientation_weight);
        let mut best: Option<DtwResult> = None;
        for (i, (label, t)) in self.templates.iter().enumerate() {
            let d = dtw_distance(&q, t, self.params.band);
            if best.as_ref().is_none_or(|b| d < b.distance) {
                best = Some(DtwResult { label: label.clone(), nearest: i, distance: d });
            }
        }
        best.ok_or_else(|| TrajectoryError::NoTrainingData("no template".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(f: impl Fn(f64) -> [f64; 3], n: usize) -> Vec<[f64; 4]> {
        (0..n)
            .map(|i| {
                let p = f(i as f64 / (n - 1) as f64);
                [p[0], p[1], p[2], 0.0]
            })
            .collect()
    }

    #[test]
    fn identical_is_zero_and_symmetric() {
        let a = series(|u| [u, 0.0, 0.3 * u * (1.0 - u)], 30);
        let b = series(|u| [u, 0.1 * u, 0.0], 25);
        assert_eq!(dtw_distance(&a, &a, None), 0.0);
        let (ab, ba) = (dtw_distance(&a, &b, None), dtw_distance(&b, &a, None));
        assert!((ab - ba).abs() < 1e-12 && ab > 0.0);
        assert!(dtw_distance(&a, &b, Some(0.1)) >= ab - 1e-12);
        assert_eq!(dtw_distance(&a, &[], None), f64::INFINITY);
    }

    #[test]
    fn time_warp_is_cheap() {
        let a = series(|u| [u, 0.0, (3.0 * u).sin()], 40);
        let warped = series(|u| [u * u, 0.0, (3.0 * u * u).sin()], 40);
        let other = series(|u| [u, 0.0, -(3.0 * u).sin()], 40);
        assert!(dtw_distance(&a, &warped, None) < 0.2 * dtw_distance(&a, &other, None));
    }
}
