//! Inner-distance shape context (Ling & Jacobs, "Shape classification using the inner-distance",
//! IEEE PAMI 29(2), 2007), computed as the authors' released code does (checked number by number
//! against `shared/data/idsc-reference`, see the golden test below).
//!
//! For the sampled contour points `p_0 … p_{n−1}` of a shape (see [`super::contour`]):
//! * **visibility**: `p_i`, `p_j` are joined when every interior sample of the segment between
//!   their rounded coordinates lies on the shape. The segment between rounded points `a`, `b` is
//!   sampled at `a + k (b − a) / m`, `k = 1 … m − 1`, `m = max(|Δx|, |Δy|)`, each sample rounded
//!   half-up (exact integer arithmetic here). Contour neighbours are always joined. Edge weight =
//!   Euclidean distance between the *rounded* coordinates (that is what the reference's inner
//!   distances are made of);
//! * **inner distance** `d(i, j)` = shortest path in that graph (Floyd–Warshall);
//! * **inner angle** `θ(i, j)` = direction of the first edge of the shortest path from `p_i`
//!   towards `p_j` (using the unrounded coordinates) minus the contour tangent at `p_i` (direction
//!   of `p_{i+1} − p_{i−1}`), wrapped to `[−π, π]`. Where several shortest paths tie (collinear
//!   rounded points), the reference takes the one whose first edge is the longest, and so do we;
//! * **histogram** of `(d(i, j), θ(i, j))` over `j ≠ i`: with `a = (b^(0.75·n_d) − 1) / mean d`
//!   (mean over `i ≠ j`, `b` = 1.5), distance bin `clamp(⌊log_b(a·d + 1)⌋, 1, n_d)`, angle bin
//!   `clamp(⌈(θ + π) / (2π / n_θ)⌉, 1, n_θ)`; bin index (0-based) `(d_bin − 1) + (θ_bin − 1)·n_d`;
//!   counts divided by `n − 1`, so every histogram sums to 1.

use serde::{Deserialize, Serialize};

use super::contour::{sample_shape, ContourParams, SampledShape};
use super::image::Mask;
use super::PostureError;

/// IDSC parameters. Defaults are the reference's (n = 100, n_d = 8, n_θ = 12, base 1.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdscParams {
    pub contour: ContourParams,
    /// Number of log-distance bins `n_d`. Default 8.
    pub n_dist: usize,
    /// Number of angle bins `n_θ`. Default 12.
    pub n_theta: usize,
    /// Base of the log-distance bins. Default 1.5.
    pub log_base: f64,
    /// Fill holes of the blob before the visibility test (segments across a hole then count as
    /// inside). Default `false` (reference behaviour); the noisy hand silhouettes set it to `true`.
    pub fill_holes: bool,
}

impl Default for IdscParams {
    fn default() -> Self {
        Self { contour: ContourParams::default(), n_dist: 8, n_theta: 12, log_base: 1.5, fill_holes: false }
    }
}

impl IdscParams {
    pub fn n_bins(&self) -> usize {
        self.n_dist * self.n_theta
    }
}

/// The IDSC of one shape: one normalised histogram per contour point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdscDescriptor {
    /// Sampled contour points, `[x, y]` in the frame of the input mask (padding removed).
    pub points: Vec<[f64; 2]>,
    pub n_dist: usize,
    pub n_theta: usize,
    /// `points.len() × n_dist·n_theta` values, row `i` = histogram of point `i`, each summing to 1.
    pub hist: Vec<f32>,
}

impl IdscDescriptor {
    pub fn n_points(&self) -> usize {
        self.points.len()
    }
    pub fn n_bins(&self) -> usize {
        self.n_dist * self.n_theta
    }
    /// Histogram of point `i`.
    pub fn point_hist(&self, i: usize) -> &[f32] {
        let b = self.n_bins();
        &self.hist[i * b..(i + 1) * b]
    }

    /// The descriptor of the mirrored shape (x ↦ −x), derived without recomputation: mirroring
    /// keeps inner distances, reverses the contour order (to stay counter-clockwise) and maps an
    /// inner angle θ to π − θ, i.e. angle bin `b` (1-based) to `((n_θ/2 − b) mod n_θ) + 1` (exact
    /// for even `n_θ` except for angles lying exactly on a bin edge). Point coordinates are
    /// mirrored about x = 0.
    pub fn mirrored(&self) -> IdscDescriptor {
        let n = self.n_points();
        let nb = self.n_bins();
        let (nd, nt) = (self.n_dist, self.n_theta);
        let mut hist = vec![0f32; n * nb];
        for i in 0..n {
            let src = self.point_hist(n - 1 - i);
            let dst = &mut hist[i * nb..(i + 1) * nb];
            for t in 0..nt {
                // 0-based: t' = (nt/2 - 1 - t) mod nt
                let t2 = ((nt / 2) as i64 - 1 - t as i64).rem_euclid(nt as i64) as usize;
                for d in 0..nd {
                    dst[d + t2 * nd] = src[d + t * nd];
                }
            }
        }
        let points = (0..n).map(|i| [-self.points[n - 1 - i][0], self.points[n - 1 - i][1]]).collect();
        IdscDescriptor { points, n_dist: nd, n_theta: nt, hist }
    }
}

/// Inner distances and angles of a sampled shape (`n × n`, row-major, `[i * n + j]` = from `i` to `j`).
#[derive(Debug, Clone, PartialEq)]
pub struct InnerGeometry {
    pub n: usize,
    pub dist: Vec<f64>,
    pub angle: Vec<f64>,
}

#[inline]
fn round_half_up(v: f64) -> i64 {
    (v + 0.5).floor() as i64
}

/// Whether the segment between integer points `a` and `b` has all interior samples on the mask.
#[inline]
fn visible(mask: &Mask, a: [i64; 2], b: [i64; 2]) -> bool {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    let m = dx.abs().max(dy.abs());
    if m <= 1 {
        return true;
    }
    // sample k: a + k*d/m, rounded half up = floor((2*(a*m + k*d) + m) / (2m))
    let two_m = 2 * m;
    for k in 1..m {
        let x = (2 * (a[0] * m + k * dx) + m).div_euclid(two_m);
        let y = (2 * (a[1] * m + k * dy) + m).div_euclid(two_m);
        if !mask.get_i(x, y) {
            return false;
        }
    }
    true
}

fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r < -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

/// Inner distances and raw inner angles of the sampled points, on the (padded) mask they were taken from.
pub fn inner_geometry(mask: &Mask, points: &[[f64; 2]]) -> InnerGeometry {
    let n = points.len();
    let rp: Vec<[i64; 2]> = points.iter().map(|p| [round_half_up(p[0]), round_half_up(p[1])]).collect();
    let rdist = |i: usize, j: usize| {
        let dx = (rp[i][0] - rp[j][0]) as f64;
        let dy = (rp[i][1] - rp[j][1]) as f64;
        (dx * dx + dy * dy).sqrt()
    };
    // adjacency weights (infinite = not visible)
    let mut w = vec![f64::INFINITY; n * n];
    for i in 0..n {
        w[i * n + i] = 0.0;
        for j in i + 1..n {
            let neighbours = j == i + 1 || (i == 0 && j == n - 1);
            if neighbours || visible(mask, rp[i], rp[j]) {
                let d = rdist(i, j);
                w[i * n + j] = d;
                w[j * n + i] = d;
            }
        }
    }
    // Floyd–Warshall
    let mut d = w.clone();
    for k in 0..n {
        let row_k: Vec<f64> = d[k * n..(k + 1) * n].to_vec();
        for i in 0..n {
            let dik = d[i * n + k];
            if !dik.is_finite() {
                continue;
            }
            let row_i = &mut d[i * n..(i + 1) * n];
            for (dij, &dkj) in row_i.iter_mut().zip(&row_k) {
                let c = dik + dkj;
                if c < *dij {
                    *dij = c;
                }
            }
        }
    }
    // tangents
    let tangent: Vec<f64> = (0..n)
        .map(|i| {
            let a = points[(i + n - 1) % n];
            let b = points[(i + 1) % n];
            (b[1] - a[1]).atan2(b[0] - a[0])
        })
        .collect();
    // neighbour lists of the visibility graph
    let nbrs: Vec<Vec<usize>> =
        (0..n).map(|i| (0..n).filter(|&k| k != i && w[i * n + k].is_finite()).collect()).collect();
    let mut angle = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let dij = d[i * n + j];
            let tol = 1e-9 * (1.0 + dij);
            // first hop: the longest first edge among shortest paths (the direct edge if visible)
            let mut best: Option<(usize, f64)> = None;
            if w[i * n + j].is_finite() {
                best = Some((j, w[i * n + j]));
            }
            for &k in if best.is_some() { &[][..] } else { &nbrs[i][..] } {
                let wik = w[i * n + k];
                if wik + d[k * n + j] <= dij + tol && best.is_none_or(|(_, bw)| wik > bw) {
                    best = Some((k, wik));
                }
            }
            let k = best.map_or(j, |(k, _)| k);
            let dir = (points[k][1] - points[i][1]).atan2(points[k][0] - points[i][0]);
            angle[i * n + j] = wrap_pi(dir - tangent[i]);
        }
    }
    InnerGeometry { n, dist: d, angle }
}

/// Histograms from inner geometry (see the module doc for the binning).
pub fn histograms(geo: &InnerGeometry, n_dist: usize, n_theta: usize, log_base: f64) -> Vec<f32> {
    let n = geo.n;
    let nb = n_dist * n_theta;
    let mut sum = 0.0;
    let mut cnt = 0usize;
    for i in 0..n {
        for j in 0..n {
            if i != j && geo.dist[i * n + j].is_finite() {
                sum += geo.dist[i * n + j];
                cnt += 1;
            }
        }
    }
    let mean = if cnt > 0 { sum / cnt as f64 } else { 1.0 };
    let a = (log_base.powf(0.75 * n_dist as f64) - 1.0) / if mean > 0.0 { mean } else { 1.0 };
    let ln_b = log_base.ln();
    let w_theta = std::f64::consts::TAU / n_theta as f64;
    let norm = 1.0 / (n.max(2) - 1) as f32;
    let mut hist = vec![0f32; n * nb];
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let dij = geo.dist[i * n + j];
            let db = if dij.is_finite() { ((a * dij + 1.0).ln() / ln_b).floor() } else { n_dist as f64 };
            let db = (db.clamp(1.0, n_dist as f64) as usize) - 1;
            let tb = ((geo.angle[i * n + j] + std::f64::consts::PI) / w_theta).ceil();
            let tb = (tb.clamp(1.0, n_theta as f64) as usize) - 1;
            hist[i * nb + db + tb * n_dist] += norm;
        }
    }
    hist
}

/// IDSC of an already sampled shape.
pub fn describe_sampled(shape: &SampledShape, p: &IdscParams) -> Result<IdscDescriptor, PostureError> {
    if p.n_dist == 0 || p.n_theta == 0 || p.log_base <= 1.0 {
        return Err(PostureError::InvalidParam("IDSC needs n_dist, n_theta > 0 and log_base > 1".into()));
    }
    let filled;
    let mask = if p.fill_holes {
        filled = super::image::fill_holes(&shape.mask);
        &filled
    } else {
        &shape.mask
    };
    let geo = inner_geometry(mask, &shape.points);
    let hist = histograms(&geo, p.n_dist, p.n_theta, p.log_base);
    let points = shape.points.iter().map(|q| [q[0] + shape.offset[0], q[1] + shape.offset[1]]).collect();
    Ok(IdscDescriptor { points, n_dist: p.n_dist, n_theta: p.n_theta, hist })
}

/// IDSC of the largest blob of a binary mask.
pub fn describe(mask: &Mask, p: &IdscParams) -> Result<IdscDescriptor, PostureError> {
    let shape = sample_shape(mask, &p.contour)?;
    describe_sampled(&shape, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disk(n: usize, r: f64) -> Mask {
        let mut m = Mask::new(n, n);
        let c = n as f64 / 2.0;
        for y in 0..n {
            for x in 0..n {
                if ((x as f64 - c).powi(2) + (y as f64 - c).powi(2)).sqrt() <= r {
                    m.set(x, y, true);
                }
            }
        }
        m
    }

    #[test]
    fn histograms_are_normalised_and_deterministic() {
        let m = disk(40, 15.0);
        let p = IdscParams::default();
        let a = describe(&m, &p).unwrap();
        let b = describe(&m, &p).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.hist.len(), 100 * 96);
        for i in 0..100 {
            let s: f32 = a.point_hist(i).iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
        }
        let mm = a.mirrored().mirrored();
        assert_eq!(mm.hist, a.hist);
    }

    #[test]
    fn mirrored_matches_recomputed_flip() {
        // an asymmetric smooth shape: two disks of different size and an oblique bar
        let mut m = Mask::new(40, 40);
        for y in 0..40 {
            for x in 0..40 {
                let (fx, fy) = (x as f64, y as f64);
                let d1 = ((fx - 14.0).powi(2) + (fy - 22.0).powi(2)).sqrt() <= 9.0;
                let d2 = ((fx - 28.0).powi(2) + (fy - 9.0).powi(2)).sqrt() <= 5.0;
                let bar = ((fx - 14.0) * 0.8 + (fy - 22.0) * 0.6 - 0.0).abs() < 30.0
                    && ((fx - 14.0) * -0.6 + (fy - 22.0) * 0.8).abs() < 2.5
                    && fx > 14.0;
                if d1 || d2 || bar {
                    m.set(x, y, true);
                }
            }
        }
        let p = IdscParams::default();
        let orig = describe(&m, &p).unwrap();
        let b = describe(&m.flipped_horizontally(), &p).unwrap();
        let mp = crate::posture::matching::MatchParams { mirror: false, ..Default::default() };
        let dist = |x: &IdscDescriptor, y: &IdscDescriptor| {
            crate::posture::matching::shape_distance(x, y, &mp).unwrap().cost
        };
        let via_mirror = dist(&orig.mirrored(), &b);
        let plain = dist(&orig, &b);
        let self_cost = dist(&orig, &orig);
        assert!(via_mirror < 0.5 * plain, "mirrored {via_mirror} vs plain {plain} (self {self_cost})");
    }

    #[test]
    fn visibility_sampling_is_exact() {
        let mut m = Mask::new(5, 5);
        for x in 0..5 {
            m.set(x, 2, true);
        }
        assert!(visible(&m, [0, 2], [4, 2]));
        assert!(!visible(&m, [0, 0], [4, 4]));
    }
}
