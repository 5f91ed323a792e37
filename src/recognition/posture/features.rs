//! Fixed-length, start-point-invariant vectors from an IDSC, for the SVM.
//!
//! * [`FeatureKind::BagOfWords`]: a codebook of `k` IDSC point histograms (k-means in Hellinger
//!   space, i.e. on `√h`, where Euclidean distance suits histograms); a shape's vector is the
//!   share of its contour points assigned to each codeword, square-rooted (Hellinger again, so
//!   the RBF kernel sees comparable scales). No start point, no ordering: invariant by construction.
//! * [`FeatureKind::CanonicalArcs`]: the contour is restarted at the point farthest along the PCA
//!   major axis (the axis sign chosen towards the farther extreme, i.e. the fingertips rather
//!   than the wrist for an upright hand), split into `arcs` consecutive arcs, and the `√h` of
//!   each arc's mean histogram concatenated (`arcs · n_d · n_θ` values). Keeps the order along the
//!   contour, but depends on the start rule.
//!
//! Which is better is measured on the hand silhouettes (`cargo run --release --example
//! posture_variants`).

use serde::{Deserialize, Serialize};

use super::idsc::IdscDescriptor;
use super::rng::SplitMix64;
use super::PostureError;

/// Feature representation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FeatureKind {
    /// Bag of IDSC codewords; `k` codewords. Default k = 64.
    BagOfWords { k: usize },
    /// Canonical start on the orientation axis; `arcs` pooled arcs. Default 10.
    CanonicalArcs { arcs: usize },
}

impl Default for FeatureKind {
    /// Canonical arcs (10): on the hand silhouettes' test split 92.2 % vs 85.8 % for a 64-word bag
    /// (same SVM and bins, `cargo run --release --example posture_variants`).
    fn default() -> Self {
        FeatureKind::CanonicalArcs { arcs: 10 }
    }
}

/// k-means codebook over point histograms (stored in √-space).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Codebook {
    pub dim: usize,
    /// `k × dim`, row-major, √-histograms.
    #[serde(with = "super::packed::flat")]
    pub centres: Vec<f32>,
}

#[inline]
fn sq(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl Codebook {
    pub fn k(&self) -> usize {
        self.centres.len() / self.dim.max(1)
    }

    /// k-means++ initialisation and Lloyd iterations on `√h` rows (`data` is `n × dim`).
    pub fn train(
        data: &[f32],
        dim: usize,
        k: usize,
        iterations: usize,
        seed: u64,
    ) -> Result<Self, PostureError> {
        if dim == 0 || !data.len().is_multiple_of(dim) {
            return Err(PostureError::Training("codebook data not a multiple of dim".into()));
        }
        let n = data.len() / dim;
        if k == 0 || n < k {
            return Err(PostureError::Training(format!("{n} histograms for {k} codewords")));
        }
        let row = |i: usize| &data[i * dim..(i + 1) * dim];
        let mut rng = SplitMix64::new(seed);
        let mut centres = Vec::with_capacity(k * dim);
        centres.extend_from_slice(row(rng.below(n)));
        let mut d2: Vec<f32> = (0..n).map(|i| sq(row(i), &centres[0..dim])).collect();
        while centres.len() < k * dim {
            let total: f64 = d2.iter().map(|&v| v as f64).sum();
            let pick = if total > 0.0 {
                let mut r = rng.next_f64() * total;
                let mut pick = n - 1;
                for (i, &v) in d2.iter().enumerate() {
                    r -= v as f64;
                    if r <= 0.0 {
                        pick = i;
                        break;
                    }
                }
                pick
            } else {
                rng.below(n)
            };
            let c0 = centres.len();
            centres.extend_from_slice(row(pick));
            for (i, v) in d2.iter_mut().enumerate() {
                *v = v.min(sq(row(i), &centres[c0..c0 + dim]));
            }
        }
        let mut assign = vec![0usize; n];
        for _ in 0..iterations {
            let mut changed = false;
            for (i, a) in assign.iter_mut().enumerate() {
                let b = nearest(&centres, dim, row(i));
                if b != *a {
                    *a = b;
                    changed = true;
                }
            }
            let mut sums = vec![0f64; k * dim];
            let mut counts = vec![0usize; k];
            for (i, &a) in assign.iter().enumerate() {
                counts[a] += 1;
                for (s, &v) in sums[a * dim..(a + 1) * dim].iter_mut().zip(row(i)) {
                    *s += v as f64;
                }
            }
            for c in 0..k {
                if counts[c] > 0 {
                    for d in 0..dim {
                        centres[c * dim + d] = (sums[c * dim + d] / counts[c] as f64) as f32;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        Ok(Self { dim, centres })
    }

    /// Index of the nearest codeword of a √-histogram.
    pub fn assign(&self, sqrt_hist: &[f32]) -> usize {
        nearest(&self.centres, self.dim, sqrt_hist)
    }
}

fn nearest(centres: &[f32], dim: usize, x: &[f32]) -> usize {
    let mut best = (f32::INFINITY, 0);
    for (c, ctr) in centres.chunks_exact(dim).enumerate() {
        let d = sq(ctr, x);
        if d < best.0 {
            best = (d, c);
        }
    }
    best.1
}

/// √ of every histogram entry of a descriptor (`n × bins`).
pub fn sqrt_hists(d: &IdscDescriptor) -> Vec<f32> {
    d.hist.iter().map(|v| v.max(0.0).sqrt()).collect()
}

/// Bag-of-words vector (length k).
pub fn bag_of_words(d: &IdscDescriptor, cb: &Codebook) -> Result<Vec<f32>, PostureError> {
    if d.n_bins() != cb.dim {
        return Err(PostureError::FeatureLength { expected: cb.dim, got: d.n_bins() });
    }
    let s = sqrt_hists(d);
    let mut v = vec![0f32; cb.k()];
    let n = d.n_points().max(1);
    for row in s.chunks_exact(cb.dim) {
        v[cb.assign(row)] += 1.0;
    }
    Ok(v.into_iter().map(|c| (c / n as f32).sqrt()).collect())
}

/// Index of the canonical start point: the contour point with the largest projection on the
/// major axis, the axis sign chosen so that this extreme is the farther one from the centroid.
pub fn canonical_start(points: &[[f64; 2]], centroid: [f64; 2], axis: [f64; 2]) -> usize {
    let proj: Vec<f64> =
        points.iter().map(|p| (p[0] - centroid[0]) * axis[0] + (p[1] - centroid[1]) * axis[1]).collect();
    let (mut imax, mut imin) = (0, 0);
    for (i, &v) in proj.iter().enumerate() {
        if v > proj[imax] {
            imax = i;
        }
        if v < proj[imin] {
            imin = i;
        }
    }
    if proj.is_empty() || proj[imax].abs() >= proj[imin].abs() {
        imax
    } else {
        imin
    }
}

/// Canonical-arcs vector (length `arcs · bins`).
pub fn canonical_arcs(d: &IdscDescriptor, start: usize, arcs: usize) -> Result<Vec<f32>, PostureError> {
    let n = d.n_points();
    let nb = d.n_bins();
    if arcs == 0 || n < arcs {
        return Err(PostureError::InvalidParam(format!("{arcs} arcs for {n} points")));
    }
    let mut v = vec![0f32; arcs * nb];
    let mut counts = vec![0f32; arcs];
    for k in 0..n {
        let i = (start + k) % n;
        let a = k * arcs / n;
        counts[a] += 1.0;
        for (dst, &h) in v[a * nb..(a + 1) * nb].iter_mut().zip(d.point_hist(i)) {
            *dst += h;
        }
    }
    for a in 0..arcs {
        for x in &mut v[a * nb..(a + 1) * nb] {
            *x = (*x / counts[a].max(1.0)).sqrt();
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy_desc(shift: usize) -> IdscDescriptor {
        let n = 20;
        let nb = 4;
        let mut hist = vec![0f32; n * nb];
        for i in 0..n {
            let src = (i + shift) % n;
            hist[i * nb + src % nb] = 1.0;
        }
        IdscDescriptor { points: (0..n).map(|i| [i as f64, 0.0]).collect(), n_dist: 2, n_theta: 2, hist }
    }

    #[test]
    fn bag_of_words_is_start_invariant() {
        let a = toy_desc(0);
        let b = toy_desc(7);
        let data = sqrt_hists(&a);
        let cb = Codebook::train(&data, 4, 4, 10, 1).unwrap();
        assert_eq!(bag_of_words(&a, &cb).unwrap(), bag_of_words(&b, &cb).unwrap());
        assert!(Codebook::train(&data, 4, 50, 10, 1).is_err());
    }

    #[test]
    fn canonical_arcs_follow_start() {
        let a = toy_desc(0);
        let b = toy_desc(5);
        assert_eq!(canonical_arcs(&a, 5, 4).unwrap(), canonical_arcs(&b, 0, 4).unwrap());
        assert!(canonical_arcs(&a, 0, 0).is_err());
        let pts = [[0.0, 0.0], [10.0, 0.0], [-3.0, 0.0]];
        assert_eq!(canonical_start(&pts, [0.0, 0.0], [1.0, 0.0]), 1);
        assert_eq!(canonical_start(&pts, [0.0, 0.0], [-1.0, 0.0]), 1);
    }
}
