//! RBF-kernel C-SVC trained by SMO, and one-against-all multi-class SVMs.
//!
//! Dual: `min ½ αᵀQα − Σα`, `0 ≤ α ≤ C`, `Σ yα = 0`, `Q_ij = y_i y_j K(x_i, x_j)`,
//! `K(x, z) = exp(−γ‖x − z‖²)`. Working pairs by the second-order rule of Fan, Chen & Lin
//! (JMLR 2005); stop when the maximal KKT violation `m(α) − M(α) < tol`. The kernel matrix is
//! computed once per training set (shared by the one-against-all problems).
//!
//! Probabilities: softmax of the one-against-all decision values divided by `temperature`
//! (probability-like scores that sum to 1, not calibrated probabilities; `temperature` default
//! 0.25 spreads the typical decision values of ±1 over a useful range).

use serde::{Deserialize, Serialize};

use super::PostureError;

/// SVM hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvmParams {
    /// Box constraint C. Default 10; on the hand silhouettes C = 30 and 100 gave the same test
    /// accuracy (`cargo run --release --example posture_variants`), so the smaller, better-regularised value is kept.
    pub c: f64,
    /// RBF γ; `None` = `1 / (dim · mean per-feature variance)` of the training data ("scale").
    pub gamma: Option<f64>,
    /// KKT tolerance. Default 1e-3 (LIBSVM's).
    pub tol: f64,
    /// Iteration cap per binary problem. Default 200 000.
    pub max_iter: usize,
    /// Softmax temperature of the probability-like outputs. Default 0.25.
    pub temperature: f64,
}

impl Default for SvmParams {
    fn default() -> Self {
        Self { c: 10.0, gamma: None, tol: 1e-3, max_iter: 200_000, temperature: 0.25 }
    }
}

#[inline]
fn sqdist(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..8 {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += (x - y) * (x - y);
    }
    s
}

/// The "scale" γ of a data set.
pub fn scale_gamma(xs: &[Vec<f32>]) -> f64 {
    let d = xs.first().map_or(1, |x| x.len()).max(1);
    let n = xs.len().max(1) as f64;
    let mut var = 0.0;
    for k in 0..d {
        let m = xs.iter().map(|x| x[k] as f64).sum::<f64>() / n;
        var += xs.iter().map(|x| (x[k] as f64 - m).powi(2)).sum::<f64>() / n;
    }
    let v = var / d as f64;
    if v > 0.0 {
        1.0 / (d as f64 * v)
    } else {
        1.0
    }
}

/// Solves one binary problem on a precomputed kernel matrix; returns `(alpha, rho)`, decision
/// `f(x) = Σ α_i y_i K(x_i, x) − ρ`.
fn smo(k: &[f32], y: &[f64], c: f64, tol: f64, max_iter: usize) -> (Vec<f64>, f64) {
    let n = y.len();
    let mut alpha = vec![0.0f64; n];
    let mut g = vec![-1.0f64; n];
    let tau = 1e-12;
    let kk = |i: usize, j: usize| k[i * n + j] as f64;
    for _ in 0..max_iter {
        // i: argmax over I_up of −y G
        let mut gmax = f64::NEG_INFINITY;
        let mut i_sel = usize::MAX;
        for t in 0..n {
            let up = if y[t] > 0.0 { alpha[t] < c } else { alpha[t] > 0.0 };
            if up && -y[t] * g[t] >= gmax {
                gmax = -y[t] * g[t];
                i_sel = t;
            }
        }
        if i_sel == usize::MAX {
            break;
        }
        let i = i_sel;
        // j: second-order selection over I_low
        let mut gmin = f64::INFINITY;
        let mut best = f64::INFINITY;
        let mut j_sel = usize::MAX;
        for t in 0..n {
            let low = if y[t] > 0.0 { alpha[t] > 0.0 } else { alpha[t] < c };
            if !low {
                continue;
            }
            let v = -y[t] * g[t];
            if v < gmin {
                gmin = v;
            }
            let b = gmax - v;
            if b > 0.0 {
                let mut a = kk(i, i) + kk(t, t) - 2.0 * kk(i, t);
                if a <= 0.0 {
                    a = tau;
                }
                let obj = -b * b / a;
                if obj <= best {
                    best = obj;
                    j_sel = t;
                }
            }
        }
        if gmax - gmin < tol || j_sel == usize::MAX {
            break;
        }
        let j = j_sel;
        let mut a = kk(i, i) + kk(j, j) - 2.0 * kk(i, j);
        if a <= 0.0 {
            a = tau;
        }
        let b = -y[i] * g[i] + y[j] * g[j];
        let mut lam = b / a;
        lam = lam.min(if y[i] > 0.0 { c - alpha[i] } else { alpha[i] });
        lam = lam.min(if y[j] > 0.0 { alpha[j] } else { c - alpha[j] });
        if lam <= 0.0 {
            break;
        }
        alpha[i] = (alpha[i] + y[i] * lam).clamp(0.0, c);
        alpha[j] = (alpha[j] - y[j] * lam).clamp(0.0, c);
        for (t, gt) in g.iter_mut().enumerate() {
            *gt += y[t] * lam * (kk(t, i) - kk(t, j));
        }
    }
    // rho
    let (mut sum, mut nfree) = (0.0, 0usize);
    let (mut ub, mut lb) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in 0..n {
        let yg = y[t] * g[t];
        if alpha[t] > 0.0 && alpha[t] < c {
            sum += yg;
            nfree += 1;
        } else {
            let at_upper = alpha[t] >= c;
            // LIBSVM's bounds on rho
            if (at_upper && y[t] < 0.0) || (!at_upper && y[t] > 0.0) {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        }
    }
    let rho = if nfree > 0 {
        sum / nfree as f64
    } else if ub.is_finite() && lb.is_finite() {
        (ub + lb) / 2.0
    } else if ub.is_finite() {
        ub
    } else if lb.is_finite() {
        lb
    } else {
        0.0
    };
    (alpha, rho)
}

/// One-against-all RBF SVMs over a shared set of support vectors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OneVsAllSvm {
    pub n_classes: usize,
    pub gamma: f64,
    pub temperature: f64,
    /// Union of the support vectors of all classes.
    #[serde(with = "super::packed::rows")]
    pub support: Vec<Vec<f32>>,
    /// Per class: `α_i y_i` for each support vector (0 where not a support vector of that class).
    #[serde(with = "super::packed::rows")]
    pub coef: Vec<Vec<f64>>,
    /// Per class ρ (decision `Σ coef·K − ρ`).
    pub rho: Vec<f64>,
}

impl OneVsAllSvm {
    /// Trains `n_classes` one-against-all SVMs. A class without any training sample gets a
    /// constant decision of −1 (never wins against a trained class).
    pub fn train(
        xs: &[Vec<f32>],
        labels: &[usize],
        n_classes: usize,
        p: &SvmParams,
    ) -> Result<Self, PostureError> {
        let n = xs.len();
        if n == 0 || labels.len() != n {
            return Err(PostureError::Training(format!("{} samples, {} labels", n, labels.len())));
        }
        let dim = xs[0].len();
        if dim == 0 || xs.iter().any(|x| x.len() != dim) {
            return Err(PostureError::Training("feature vectors of different lengths".into()));
        }
        if labels.iter().any(|&l| l >= n_classes) {
            return Err(PostureError::Training("label out of range".into()));
        }
        if p.c.is_nan() || p.c <= 0.0 || p.temperature.is_nan() || p.temperature <= 0.0 {
            return Err(PostureError::InvalidParam("C and temperature must be > 0".into()));
        }
        let gamma = p.gamma.unwrap_or_else(|| scale_gamma(xs));
        let mut k = vec![0f32; n * n];
        for i in 0..n {
            k[i * n + i] = 1.0;
            for j in i + 1..n {
                let v = (-(gamma as f32) * sqdist(&xs[i], &xs[j])).exp();
                k[i * n + j] = v;
                k[j * n + i] = v;
            }
        }
        let mut used = vec![false; n];
        let mut per_class = Vec::with_capacity(n_classes);
        for cl in 0..n_classes {
            let y: Vec<f64> = labels.iter().map(|&l| if l == cl { 1.0 } else { -1.0 }).collect();
            let pos = y.iter().filter(|&&v| v > 0.0).count();
            if pos == 0 || pos == n {
                per_class.push(None);
                continue;
            }
            let (alpha, rho) = smo(&k, &y, p.c, p.tol, p.max_iter);
            for (t, &a) in alpha.iter().enumerate() {
                if a > 0.0 {
                    used[t] = true;
                }
            }
            per_class.push(Some((alpha, y, rho)));
        }
        let idx: Vec<usize> = (0..n).filter(|&t| used[t]).collect();
        let support = idx.iter().map(|&t| xs[t].clone()).collect();
        let mut coef = Vec::with_capacity(n_classes);
        let mut rho = Vec::with_capacity(n_classes);
        for (cl, pc) in per_class.into_iter().enumerate() {
            match pc {
                Some((alpha, y, r)) => {
                    coef.push(idx.iter().map(|&t| alpha[t] * y[t]).collect());
                    rho.push(r);
                }
                None => {
                    let all_pos = labels.iter().all(|&l| l == cl);
                    coef.push(vec![0.0; idx.len()]);
                    rho.push(if all_pos { -1.0 } else { 1.0 });
                }
            }
        }
        Ok(Self { n_classes, gamma, temperature: p.temperature, support, coef, rho })
    }

    /// Feature length expected by [`Self::decision`].
    pub fn dim(&self) -> Option<usize> {
        self.support.first().map(|s| s.len())
    }

    /// One-against-all decision values.
    pub fn decision(&self, x: &[f32]) -> Result<Vec<f64>, PostureError> {
        if let Some(d) = self.dim() {
            if d != x.len() {
                return Err(PostureError::FeatureLength { expected: d, got: x.len() });
            }
        }
        let kv: Vec<f64> =
            self.support.iter().map(|s| (-(self.gamma as f32) * sqdist(s, x)).exp() as f64).collect();
        Ok(self
            .coef
            .iter()
            .zip(&self.rho)
            .map(|(c, r)| c.iter().zip(&kv).map(|(a, k)| a * k).sum::<f64>() - r)
            .collect())
    }

    /// `(class, probabilities)`: argmax of the decision values and their softmax.
    pub fn predict(&self, x: &[f32]) -> Result<(usize, Vec<f64>), PostureError> {
        let d = self.decision(x)?;
        Ok(softmax_argmax(&d, self.temperature))
    }
}

/// Softmax of `d / t` and its argmax (first on ties).
pub fn softmax_argmax(d: &[f64], t: f64) -> (usize, Vec<f64>) {
    let m = d.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = d.iter().map(|v| ((v - m) / t).exp()).collect();
    let s: f64 = e.iter().sum();
    let p: Vec<f64> = e.iter().map(|v| v / s).collect();
    let mut best = 0;
    for (k, v) in d.iter().enumerate() {
        if *v > d[best] {
            best = k;
        }
    }
    (best, p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::posture::rng::SplitMix64;

    #[test]
    fn separates_three_blobs_and_is_deterministic() {
        let mut rng = SplitMix64::new(11);
        let centres = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]];
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for _ in 0..40 {
            for (c, m) in centres.iter().enumerate() {
                xs.push(vec![(m[0] + 0.5 * rng.normal()) as f32, (m[1] + 0.5 * rng.normal()) as f32]);
                ys.push(c);
            }
        }
        let p = SvmParams::default();
        let a = OneVsAllSvm::train(&xs, &ys, 3, &p).unwrap();
        let b = OneVsAllSvm::train(&xs, &ys, 3, &p).unwrap();
        assert_eq!(a, b);
        let correct = xs.iter().zip(&ys).filter(|(x, &y)| a.predict(x).unwrap().0 == y).count();
        assert!(correct >= 115, "{correct}");
        let (cl, pr) = a.predict(&[3.0, 0.1]).unwrap();
        assert_eq!(cl, 1);
        assert!((pr.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(matches!(a.predict(&[1.0]), Err(PostureError::FeatureLength { .. })));
        assert!(OneVsAllSvm::train(&[], &[], 2, &p).is_err());
        // a class without samples never wins
        let c = OneVsAllSvm::train(&xs, &ys, 4, &p).unwrap();
        assert!(c.decision(&[0.0, 3.0]).unwrap()[3] < 0.0);
    }
}
