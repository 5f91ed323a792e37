//! Colour frame → hand region: the one path of training, evaluation and recognition, by the
//! method stored with the posture model ([`Segmentation`]).
//!
//! * `baseline`: [`segment_hand`] unchanged (UCI skin Gaussians, MAP per pixel, one 3×3
//!   dilation, largest region).
//! * `adaptive`: models of *this* frame. The wall comes from the frame's border ring (samples
//!   trimmed of the worst-fitting share, which is where the arm or fingers cross the border): its
//!   `(r, g)` chromaticity Gaussian, and brightness relative to a quadratic shading surface fitted
//!   by least squares to the ring's luma. The frame's own skin Gaussian (chromaticity and
//!   relative brightness) comes from confident pixels: a high UCI likelihood ratio and far from
//!   the wall model. Each pixel is then skin when the frame's skin explains it better than the
//!   wall (MAP), it is not far from the frame's skin, and the UCI model does not reject it
//!   outright. Closing, largest region, holes filled. This holds when the wall's chromaticity
//!   overlaps skin (beige, grey), where the baseline's largest region swallows the wall.
//! * `adaptive-wrist`: `adaptive`, then the forearm cut off: the palm is the largest inscribed
//!   disc (chamfer distance transform), and on the side where the region leaves the frame
//!   everything beyond [`AdaptiveParams::wrist_radii`] palm radii from the palm centre goes.
//!
//! Speed: the adaptive methods work on a box-averaged image whose longer side is at most
//! [`AdaptiveParams::work_side`] (a 640×480 frame is decided at 320×240) and upsample the
//! masks; the models are fitted on subsampled pixels.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::image::{dilate3x3, fill_holes, flood4, largest_component, Connectivity, Mask, RgbPixels};
use super::skin::{chromaticity, segment_hand, GaussianSkinModel, HandRegion, SegmentParams};
use super::PostureError;

/// How a colour frame becomes a hand region (stored with a posture model; kebab-case names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Segmentation {
    /// UCI skin model per pixel, dilation, largest region ([`segment_hand`]).
    #[default]
    Baseline,
    /// Per-frame wall and skin models (module docs).
    Adaptive,
    /// `Adaptive` plus the forearm cut beyond the palm.
    AdaptiveWrist,
    /// A recorded session's own background with the hand left out (`scene.rs`, the models of
    /// `train hand-state`): it needs the whole session, so one frame alone cannot use it, and
    /// it is not in [`Segmentation::ALL`] (the per-frame methods).
    Scene,
}

impl Segmentation {
    pub const ALL: [Segmentation; 3] = [Self::Baseline, Self::Adaptive, Self::AdaptiveWrist];

    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Adaptive => "adaptive",
            Self::AdaptiveWrist => "adaptive-wrist",
            Self::Scene => "scene",
        }
    }
}

impl fmt::Display for Segmentation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Segmentation {
    type Err = PostureError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            PostureError::InvalidParam(format!(
                "segmentation {s:?}: expected one of baseline, adaptive, adaptive-wrist"
            ))
        })
    }
}

/// Settings of the adaptive methods (the stored model names only the method; these defaults
/// are what it means).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveParams {
    /// Longest side of the working image, px: larger frames are box-averaged by an integer
    /// factor. Default 320.
    pub work_side: usize,
    /// Width of the border ring, as a share of the working image's shorter side. Default 0.06.
    pub ring_fraction: f64,
    /// Share of ring samples kept as wall after each trimming pass. Default 0.7.
    pub ring_keep: f64,
    /// UCI log-likelihood ratio above which a pixel far from the wall seeds the frame's skin
    /// model. Default 2.
    pub confident_llr: f64,
    /// Squared Mahalanobis distance from the wall model beyond which a pixel is far from the
    /// wall. Default 16.
    pub far_from_wall: f64,
    /// UCI log-likelihood ratio below which a pixel is never skin. Default −6.
    pub reject_llr: f64,
    /// Squared Mahalanobis distance from the frame's skin model beyond which a pixel is never
    /// skin. Default 30.
    pub max_skin_distance: f64,
    /// The frame's skin covariance is widened by this factor (its seeds are the core of the
    /// hand's colours). Default 2.
    pub skin_spread: f64,
    /// Forearm cut, in palm radii from the palm centre. Default 1.5.
    pub wrist_radii: f64,
    /// Largest luma step between neighbours the wall flood crosses (0: no flood). Default 3.
    pub flood_luma_step: f64,
    /// Largest chromaticity step (r and g each) the wall flood crosses. Default 0.01.
    pub flood_chroma_step: f64,
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        Self {
            work_side: 320,
            ring_fraction: 0.06,
            ring_keep: 0.7,
            confident_llr: 2.0,
            far_from_wall: 16.0,
            reject_llr: -6.0,
            max_skin_distance: 30.0,
            skin_spread: 2.0,
            wrist_radii: 1.5,
            flood_luma_step: 3.0,
            flood_chroma_step: 0.01,
        }
    }
}

/// The hand region of a colour frame by `method` (default adaptive settings).
pub fn segment_frame(
    img: &RgbPixels,
    skin: &GaussianSkinModel,
    method: Segmentation,
    p: &SegmentParams,
) -> Result<HandRegion, PostureError> {
    match method {
        Segmentation::Baseline => segment_hand(img, skin, p),
        Segmentation::Adaptive => segment_adaptive(img, skin, false, p, &AdaptiveParams::default()),
        Segmentation::AdaptiveWrist => segment_adaptive(img, skin, true, p, &AdaptiveParams::default()),
        Segmentation::Scene => Err(PostureError::InvalidParam(
            "this model segments by a session's background (`scene`): one frame alone cannot; \
             use `graspdb eval hand-state --session ID --model M`"
                .into(),
        )),
    }
}

/// A 2-D Gaussian on chromaticity with its squared Mahalanobis distance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gauss2 {
    mean: [f64; 2],
    /// Inverse covariance `[xx, xy, yy]`.
    inv: [f64; 3],
    log_norm: f64,
}

impl Gauss2 {
    /// From mean and covariance `[xx, xy, yy]`, each variance at least `floor`.
    fn new(mean: [f64; 2], cov: [f64; 3], floor: f64) -> Self {
        let (xx, yy) = (cov[0].max(floor), cov[2].max(floor));
        // keep the correlation below 0.98 so the covariance stays invertible
        let lim = 0.98 * (xx * yy).sqrt();
        let xy = cov[1].clamp(-lim, lim);
        let det = xx * yy - xy * xy;
        Self {
            mean,
            inv: [yy / det, -xy / det, xx / det],
            log_norm: -(std::f64::consts::TAU).ln() - 0.5 * det.ln(),
        }
    }

    fn fit(points: impl Iterator<Item = [f64; 2]> + Clone, floor: f64, spread: f64) -> Option<Self> {
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for p in points.clone() {
            n += 1.0;
            sx += p[0];
            sy += p[1];
        }
        if n < 3.0 {
            return None;
        }
        let (mx, my) = (sx / n, sy / n);
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for p in points {
            let (dx, dy) = (p[0] - mx, p[1] - my);
            xx += dx * dx;
            xy += dx * dy;
            yy += dy * dy;
        }
        let k = spread / (n - 1.0);
        Some(Self::new([mx, my], [xx * k, xy * k, yy * k], floor))
    }

    #[inline]
    fn maha2(&self, c: [f64; 2]) -> f64 {
        let (dx, dy) = (c[0] - self.mean[0], c[1] - self.mean[1]);
        self.inv[0] * dx * dx + 2.0 * self.inv[1] * dx * dy + self.inv[2] * dy * dy
    }
}

/// A 1-D Gaussian (relative brightness).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gauss1 {
    mean: f64,
    var: f64,
}

impl Gauss1 {
    fn fit(values: impl Iterator<Item = f64> + Clone, floor: f64, spread: f64) -> Option<Self> {
        let (mut n, mut s) = (0.0, 0.0);
        for v in values.clone() {
            n += 1.0;
            s += v;
        }
        if n < 3.0 {
            return None;
        }
        let mean = s / n;
        let var = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
        Some(Self { mean, var: (var * spread).max(floor) })
    }

    #[inline]
    fn z2(&self, v: f64) -> f64 {
        (v - self.mean) * (v - self.mean) / self.var
    }
}

/// A colour model of chromaticity and relative brightness (independent).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ColourModel {
    chroma: Gauss2,
    brightness: Gauss1,
}

impl ColourModel {
    /// Squared Mahalanobis distance and log density of a pixel.
    #[inline]
    fn score(&self, c: [f64; 2], rel: f64) -> (f64, f64) {
        let d2 = self.chroma.maha2(c) + self.brightness.z2(rel);
        let log_pdf =
            self.chroma.log_norm - 0.5 * (std::f64::consts::TAU * self.brightness.var).ln() - 0.5 * d2;
        (d2, log_pdf)
    }
}

/// Least-squares quadratic surface `z ≈ a·[1, u, v, u², uv, v²]` in normalised coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shading {
    coeffs: [f64; 6],
    scale: [f64; 2],
}

impl Shading {
    #[inline]
    fn basis(&self, x: f64, y: f64) -> [f64; 6] {
        let (u, v) = (x * self.scale[0] - 0.5, y * self.scale[1] - 0.5);
        [1.0, u, v, u * u, u * v, v * v]
    }

    /// Fits the surface to `(x, y, z)` samples of a `width`×`height` image (a tiny ridge keeps
    /// it solvable; `None` with fewer than 6 samples).
    pub fn fit(samples: &[[f64; 3]], width: usize, height: usize) -> Option<Self> {
        if samples.len() < 6 {
            return None;
        }
        let mut s = Self { coeffs: [0.0; 6], scale: [1.0 / width.max(1) as f64, 1.0 / height.max(1) as f64] };
        let mut a = [[0.0f64; 7]; 6];
        for p in samples {
            let b = s.basis(p[0], p[1]);
            for i in 0..6 {
                for j in 0..6 {
                    a[i][j] += b[i] * b[j];
                }
                a[i][6] += b[i] * p[2];
            }
        }
        for i in 0..6 {
            a[i][i] += 1e-6 * samples.len() as f64;
        }
        s.coeffs = solve6(a)?;
        Some(s)
    }

    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let b = self.basis(x, y);
        (0..6).map(|i| self.coeffs[i] * b[i]).sum()
    }
}

/// Gaussian elimination with partial pivoting on an augmented 6×7 system.
fn solve6(mut a: [[f64; 7]; 6]) -> Option<[f64; 6]> {
    for col in 0..6 {
        let piv = (col..6).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, piv);
        for r in 0..6 {
            if r != col {
                let f = a[r][col] / a[col][col];
                for k in col..7 {
                    a[r][k] -= f * a[col][k];
                }
            }
        }
    }
    let mut x = [0.0; 6];
    for i in 0..6 {
        x[i] = a[i][6] / a[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The frame box-averaged by an integer factor, with per-pixel features.
struct Work {
    w: usize,
    h: usize,
    factor: usize,
    chroma: Vec<[f64; 2]>,
    luma: Vec<f64>,
    /// UCI `ln p(c|skin) − ln p(c|non-skin)`.
    llr: Vec<f64>,
}

impl Work {
    fn new(img: &RgbPixels, skin: &GaussianSkinModel, work_side: usize) -> Self {
        let factor = img.width.max(img.height).div_ceil(work_side.max(16)).max(1);
        let (w, h) = ((img.width / factor).max(1), (img.height / factor).max(1));
        let n = w * h;
        let (mut chroma, mut luma, mut llr) =
            (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        let area = (factor * factor) as u32;
        for y in 0..h {
            for x in 0..w {
                let mut s = [0u32; 3];
                for dy in 0..factor {
                    let yy = (y * factor + dy).min(img.height - 1);
                    let row = yy * img.width;
                    for dx in 0..factor {
                        let xx = (x * factor + dx).min(img.width - 1);
                        let i = 3 * (row + xx);
                        s[0] += img.data[i] as u32;
                        s[1] += img.data[i + 1] as u32;
                        s[2] += img.data[i + 2] as u32;
                    }
                }
                let rgb = [(s[0] / area) as u8, (s[1] / area) as u8, (s[2] / area) as u8];
                chroma.push(chromaticity(rgb));
                luma.push(0.299 * rgb[0] as f64 + 0.587 * rgb[1] as f64 + 0.114 * rgb[2] as f64);
                llr.push(skin.log_likelihood_ratio(rgb));
            }
        }
        Self { w, h, factor, chroma, luma, llr }
    }
}

/// What the adaptive methods fitted to a frame (for tests and drawing).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameModels {
    pub shading: Shading,
    pub wall_chroma_mean: [f64; 2],
    pub skin_chroma_mean: [f64; 2],
    /// The frame's skin model came from its own pixels (else from the UCI skin Gaussian).
    pub own_skin: bool,
}

const CHROMA_FLOOR: f64 = 0.004 * 0.004;
const BRIGHTNESS_FLOOR: f64 = 0.03 * 0.03;

fn relative(luma: f64, shade: f64) -> f64 {
    luma / shade.max(8.0)
}

/// The wall model from the border ring.
fn fit_wall(wk: &Work, ap: &AdaptiveParams) -> Result<(Shading, ColourModel), PostureError> {
    let ring = ((wk.w.min(wk.h) as f64 * ap.ring_fraction).round() as usize).max(1);
    let in_ring = |x: usize, y: usize| x < ring || y < ring || x + ring >= wk.w || y + ring >= wk.h;
    let total = (0..wk.h).map(|y| (0..wk.w).filter(|&x| in_ring(x, y)).count()).sum::<usize>();
    let step = (total / 2000).max(1);
    let mut idx = Vec::with_capacity(total / step + 1);
    let mut k = 0usize;
    for y in 0..wk.h {
        for x in 0..wk.w {
            if in_ring(x, y) {
                if k.is_multiple_of(step) {
                    idx.push(y * wk.w + x);
                }
                k += 1;
            }
        }
    }
    let too_small =
        || PostureError::InvalidParam(format!("frame {}x{} too small for a border model", wk.w, wk.h));
    let mut inliers = idx.clone();
    let mut model = None;
    for _ in 0..3 {
        let pts: Vec<[f64; 3]> =
            inliers.iter().map(|&i| [(i % wk.w) as f64, (i / wk.w) as f64, wk.luma[i]]).collect();
        let shading = Shading::fit(&pts, wk.w, wk.h).ok_or_else(too_small)?;
        let rel = |i: usize| relative(wk.luma[i], shading.at((i % wk.w) as f64, (i / wk.w) as f64));
        let chroma =
            Gauss2::fit(inliers.iter().map(|&i| wk.chroma[i]), CHROMA_FLOOR, 1.0).ok_or_else(too_small)?;
        let brightness =
            Gauss1::fit(inliers.iter().map(|&i| rel(i)), BRIGHTNESS_FLOOR, 1.0).ok_or_else(too_small)?;
        let wall = ColourModel { chroma, brightness };
        let mut scored: Vec<(f64, usize)> =
            idx.iter().map(|&i| (wall.score(wk.chroma[i], rel(i)).0, i)).collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep =
            ((scored.len() as f64 * ap.ring_keep).round() as usize).clamp(6.min(scored.len()), scored.len());
        inliers = scored[..keep].iter().map(|s| s.1).collect();
        model = Some((shading, wall));
    }
    model.ok_or_else(too_small)
}

/// Per-pixel skin decisions of the working image, and the models behind them.
fn decide(
    wk: &Work,
    skin: &GaussianSkinModel,
    ap: &AdaptiveParams,
) -> Result<(Vec<bool>, FrameModels), PostureError> {
    let (shading, wall) = fit_wall(wk, ap)?;
    let n = wk.w * wk.h;
    let mut rel = Vec::with_capacity(n);
    let mut wall_score = Vec::with_capacity(n);
    for i in 0..n {
        let r = relative(wk.luma[i], shading.at((i % wk.w) as f64, (i / wk.w) as f64));
        rel.push(r);
        wall_score.push(wall.score(wk.chroma[i], r));
    }
    let reached = wall_flood(wk, &wall_score, ap);
    let step = (n / 8000).max(1);
    let seeds: Vec<usize> = (0..n)
        .step_by(step)
        .filter(|&i| !reached[i] && wk.llr[i] > ap.confident_llr && wall_score[i].0 > ap.far_from_wall)
        .collect();
    let own = if seeds.len() >= 30 {
        let chroma = Gauss2::fit(seeds.iter().map(|&i| wk.chroma[i]), CHROMA_FLOOR, ap.skin_spread);
        let brightness = Gauss1::fit(seeds.iter().map(|&i| rel[i]), BRIGHTNESS_FLOOR, ap.skin_spread);
        chroma.zip(brightness).map(|(chroma, brightness)| ColourModel { chroma, brightness })
    } else {
        None
    };
    let own_skin = own.is_some();
    let frame_skin = match own {
        Some(m) => m,
        None => {
            let c = &skin.skin.cov;
            ColourModel {
                chroma: Gauss2::new(skin.skin.mean, [c[0][0], c[0][1], c[1][1]], CHROMA_FLOOR),
                brightness: Gauss1 { mean: 1.0, var: 0.25 },
            }
        }
    };
    let mut out = vec![false; n];
    for i in 0..n {
        if reached[i] || wk.llr[i] <= ap.reject_llr {
            continue;
        }
        let (d2, ll) = frame_skin.score(wk.chroma[i], rel[i]);
        out[i] = d2 < ap.max_skin_distance && ll > wall_score[i].1;
    }
    let models = FrameModels {
        shading,
        wall_chroma_mean: wall.chroma.mean,
        skin_chroma_mean: frame_skin.chroma.mean,
        own_skin,
    };
    Ok((out, models))
}

/// The wall as far as it continues smoothly from the border: a 4-connected flood from the ring
/// pixels the wall model fits (squared distance below 9) across neighbours whose luma and
/// chromaticity differ by at most the flood steps. The hand's outline is an edge the flood
/// does not cross, so wall that the border model does not explain (a bright spot, clipped
/// colours) still counts as wall. Off when `flood_luma_step` is 0.
fn wall_flood(wk: &Work, wall_score: &[(f64, f64)], ap: &AdaptiveParams) -> Vec<bool> {
    let (w, h) = (wk.w, wk.h);
    let mut reached = vec![false; w * h];
    if ap.flood_luma_step <= 0.0 {
        return reached;
    }
    let ring = ((w.min(h) as f64 * ap.ring_fraction).round() as usize).max(1);
    let mut stack = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if (x < ring || y < ring || x + ring >= w || y + ring >= h) && wall_score[i].0 < 9.0 {
                reached[i] = true;
                stack.push(i);
            }
        }
    }
    let similar = |a: usize, b: usize| {
        (wk.luma[a] - wk.luma[b]).abs() <= ap.flood_luma_step
            && (wk.chroma[a][0] - wk.chroma[b][0]).abs() <= ap.flood_chroma_step
            && (wk.chroma[a][1] - wk.chroma[b][1]).abs() <= ap.flood_chroma_step
    };
    flood4(w, h, &mut stack, |i, j| {
        let admit = !reached[j] && similar(i, j);
        reached[j] |= admit;
        admit
    });
    reached
}

/// 3×3 erosion; outside the image counts as foreground (a region touching the border keeps it).
pub fn erode3x3(mask: &Mask) -> Mask {
    let inv = Mask { width: mask.width, height: mask.height, data: mask.data.iter().map(|&b| !b).collect() };
    let d = dilate3x3(&inv, 1);
    Mask { width: mask.width, height: mask.height, data: d.data.iter().map(|&b| !b).collect() }
}

/// Chamfer (3-4) distance to the background, in pixels (outside the image counts as foreground,
/// so a region cut by the frame is not thinned there).
pub fn distance_transform(mask: &Mask) -> Vec<f64> {
    let (w, h) = (mask.width, mask.height);
    let big = u32::MAX / 4;
    let mut d: Vec<u32> = mask.data.iter().map(|&b| if b { big } else { 0 }).collect();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if d[i] == 0 {
                continue;
            }
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + 3);
            }
            if y > 0 {
                v = v.min(d[i - w] + 3);
                if x > 0 {
                    v = v.min(d[i - w - 1] + 4);
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1] + 4);
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            if d[i] == 0 {
                continue;
            }
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1] + 3);
            }
            if y + 1 < h {
                v = v.min(d[i + w] + 3);
                if x + 1 < w {
                    v = v.min(d[i + w + 1] + 4);
                }
                if x > 0 {
                    v = v.min(d[i + w - 1] + 4);
                }
            }
            d[i] = v;
        }
    }
    d.iter().map(|&v| if v >= big { f64::INFINITY } else { v as f64 / 3.0 }).collect()
}

/// The palm: centre and radius of the largest inscribed disc.
pub fn palm(mask: &Mask) -> Option<([f64; 2], f64)> {
    let d = distance_transform(mask);
    let (i, r) =
        d.iter().copied().enumerate().filter(|(_, v)| v.is_finite()).max_by(|a, b| a.1.total_cmp(&b.1))?;
    (r > 0.0).then(|| ([(i % mask.width) as f64, (i / mask.width) as f64], r))
}

/// Cuts the forearm: on the border side the region touches most, everything farther than
/// `radii` palm radii from the palm centre towards that side. The region is unchanged when it
/// does not touch the border.
pub fn cut_forearm(region: &Mask, radii: f64) -> Mask {
    let (w, h) = (region.width, region.height);
    let Some((c, r)) = palm(region) else { return region.clone() };
    // border pixels per side: left, right, top, bottom
    let sides: [Vec<[f64; 2]>; 4] = [
        (0..h).filter(|&y| region.get(0, y)).map(|y| [0.0, y as f64]).collect(),
        (0..h).filter(|&y| region.get(w - 1, y)).map(|y| [(w - 1) as f64, y as f64]).collect(),
        (0..w).filter(|&x| region.get(x, 0)).map(|x| [x as f64, 0.0]).collect(),
        (0..w).filter(|&x| region.get(x, h - 1)).map(|x| [x as f64, (h - 1) as f64]).collect(),
    ];
    let Some(side) = sides.iter().filter(|s| !s.is_empty()).max_by_key(|s| s.len()) else {
        return region.clone();
    };
    let n = side.len() as f64;
    let exit = [side.iter().map(|p| p[0]).sum::<f64>() / n, side.iter().map(|p| p[1]).sum::<f64>() / n];
    let (dx, dy) = (exit[0] - c[0], exit[1] - c[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if len <= radii * r {
        return region.clone();
    }
    let (ux, uy) = (dx / len, dy / len);
    let mut out = region.clone();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if out.data[i] && (x as f64 - c[0]) * ux + (y as f64 - c[1]) * uy > radii * r {
                out.data[i] = false;
            }
        }
    }
    largest_component(&out, Connectivity::Eight).unwrap_or(out)
}

/// Nearest-neighbour upsampling of a working-resolution mask to `width`×`height`.
fn upsample(m: &Mask, factor: usize, width: usize, height: usize) -> Mask {
    if factor == 1 && m.width == width && m.height == height {
        return m.clone();
    }
    let mut out = Mask::new(width, height);
    for y in 0..height {
        let sy = (y / factor).min(m.height - 1);
        for x in 0..width {
            out.data[y * width + x] = m.data[sy * m.width + (x / factor).min(m.width - 1)];
        }
    }
    out
}

/// The adaptive segmentation (`wrist`: with the forearm cut), and the models it fitted.
pub fn segment_adaptive_explained(
    img: &RgbPixels,
    skin: &GaussianSkinModel,
    wrist: bool,
    p: &SegmentParams,
    ap: &AdaptiveParams,
) -> Result<(HandRegion, FrameModels), PostureError> {
    img.validate()?;
    let wk = Work::new(img, skin, ap.work_side);
    let (decisions, models) = decide(&wk, skin, ap)?;
    let raw = Mask { width: wk.w, height: wk.h, data: decisions };
    let count = raw.count();
    if count == 0 {
        return Err(PostureError::NoSkin);
    }
    if count as f64 > p.max_skin_fraction * (wk.w * wk.h) as f64 {
        return Err(PostureError::AllSkin);
    }
    let closed = erode3x3(&dilate3x3(&raw, 1));
    let mut region = largest_component(&closed, Connectivity::Eight).ok_or(PostureError::NoSkin)?;
    region = fill_holes(&region);
    if wrist {
        region = cut_forearm(&region, ap.wrist_radii);
    }
    let full = upsample(&region, wk.factor, img.width, img.height);
    let pixels = full.count();
    let min = p.min_region_pixels.max(1);
    if pixels < min {
        return Err(PostureError::TooSmall { pixels, min });
    }
    let bbox = full.bbox().ok_or(PostureError::NoSkin)?;
    let mask = full.crop(bbox.0, bbox.1, bbox.2, bbox.3);
    let skin_full = upsample(&raw, wk.factor, img.width, img.height);
    Ok((HandRegion { skin: skin_full, mask, bbox, pixels }, models))
}

/// [`segment_adaptive_explained`] without the models.
pub fn segment_adaptive(
    img: &RgbPixels,
    skin: &GaussianSkinModel,
    wrist: bool,
    p: &SegmentParams,
    ap: &AdaptiveParams,
) -> Result<HandRegion, PostureError> {
    segment_adaptive_explained(img, skin, wrist, p, ap).map(|r| r.0)
}

/// Intersection over union of two same-sized masks (1 for two empty masks, 0 on a size mismatch).
pub fn iou(a: &Mask, b: &Mask) -> f64 {
    if a.width != b.width || a.height != b.height || a.data.len() != b.data.len() {
        return 0.0;
    }
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.data.iter().zip(&b.data) {
        inter += usize::from(x && y);
        union += usize::from(x || y);
    }
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// A silhouette as a hand region (the whole mask, cropped to its foreground), `None` if empty.
pub fn whole_mask_region(mask: &Mask) -> Option<HandRegion> {
    let bbox = mask.bbox()?;
    Some(HandRegion {
        skin: mask.clone(),
        mask: mask.crop(bbox.0, bbox.1, bbox.2, bbox.3),
        bbox,
        pixels: mask.count(),
    })
}

/// The region of a [`HandRegion`] as a full-frame mask.
pub fn region_in_frame(r: &HandRegion) -> Mask {
    let mut out = Mask::new(r.skin.width, r.skin.height);
    let (x0, y0, _, _) = r.bbox;
    for y in 0..r.mask.height {
        for x in 0..r.mask.width {
            if r.mask.get(x, y) && x + x0 < out.width && y + y0 < out.height {
                out.set(x + x0, y + y0, true);
            }
        }
    }
    out
}

/// Repaints the wall of `img` in `colour`, keeping the photo's shading: every pixel outside the
/// `keep` mask whose chromaticity is within 3 standard deviations of the border ring's (the
/// wall's) becomes `colour` scaled by the pixel's luma over the ring's median luma. A stand-in
/// for a frame taken against a wall of that colour; sleeves and shadows of another colour stay.
pub fn repaint_wall(img: &RgbPixels, keep: &Mask, colour: [u8; 3]) -> Result<RgbPixels, PostureError> {
    img.validate()?;
    keep.validate()?;
    if (keep.width, keep.height) != (img.width, img.height) {
        return Err(PostureError::InvalidParam("mask and image sizes differ".into()));
    }
    let (w, h) = (img.width, img.height);
    let ring = ((w.min(h) as f64 * 0.06).round() as usize).max(1);
    let luma = |p: [u8; 3]| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
    let mut ring_px = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if (x < ring || y < ring || x + ring >= w || y + ring >= h) && !keep.get(x, y) {
                ring_px.push(img.get(x, y));
            }
        }
    }
    let g = Gauss2::fit(ring_px.iter().map(|&p| chromaticity(p)), CHROMA_FLOOR, 1.0)
        .ok_or_else(|| PostureError::InvalidParam("no wall on the border".into()))?;
    let mut lumas: Vec<f64> = ring_px.iter().map(|&p| luma(p)).collect();
    lumas.sort_by(|a, b| a.total_cmp(b));
    let median = lumas[lumas.len() / 2].max(1.0);
    let mut out = img.clone();
    for y in 0..h {
        for x in 0..w {
            let p = img.get(x, y);
            if keep.get(x, y) || g.maha2(chromaticity(p)) > 9.0 {
                continue;
            }
            let k = luma(p) / median;
            let c = colour.map(|v| (v as f64 * k).round().clamp(0.0, 255.0) as u8);
            out.put(x, y, c);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::skin::{LabelledPixel, SkinClassifier};
    use super::*;

    const SKIN: [u8; 3] = [205, 140, 115];

    /// UCI-like training pixels: skin tones and a spread of other colours (greys included).
    fn skin_model() -> GaussianSkinModel {
        let mut px = Vec::new();
        let mut rng = super::super::rng::SplitMix64::new(11);
        for _ in 0..3000 {
            let j = |r: &mut super::super::rng::SplitMix64, a: f64| (r.next_f64() * a) as u8;
            let k = j(&mut rng, 80.0);
            let (a, b, c) = (j(&mut rng, 30.0), j(&mut rng, 50.0), j(&mut rng, 60.0));
            let rgb = [130 + k + a, 80 + (k as u16 * 3 / 5) as u8 + b, 55 + k / 2 + c];
            px.push(LabelledPixel { rgb, skin: true });
            px.push(LabelledPixel {
                rgb: [j(&mut rng, 255.0), j(&mut rng, 255.0), j(&mut rng, 255.0)],
                skin: false,
            });
        }
        GaussianSkinModel::train(&px, 0.5).unwrap()
    }

    /// A hand-like blob (palm disc and a forearm to the bottom edge) on a shaded wall.
    fn scene(wall: [u8; 3], w: usize, h: usize) -> (RgbPixels, Mask) {
        let mut img = RgbPixels::filled(w, h, [0, 0, 0]);
        let mut truth = Mask::new(w, h);
        let (cx, cy, r) = (w as f64 * 0.5, h as f64 * 0.4, h as f64 * 0.18);
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64, y as f64);
                let shade = 0.75 + 0.3 * fx / w as f64;
                let hand = (fx - cx).powi(2) + (fy - cy).powi(2) <= r * r
                    || ((fx - cx).abs() < 0.55 * r && fy > cy)
                    || ((fx - cx - 0.3 * r).abs() < 0.12 * r && fy < cy && fy > cy - 2.0 * r);
                let c = if hand { SKIN } else { wall };
                img.put(x, y, c.map(|v| (v as f64 * shade).min(255.0) as u8));
                truth.set(x, y, hand);
            }
        }
        (img, truth)
    }

    #[test]
    fn names_round_trip_and_default_is_baseline() {
        for m in Segmentation::ALL {
            assert_eq!(m.name().parse::<Segmentation>().unwrap(), m);
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
        }
        assert_eq!(Segmentation::default(), Segmentation::Baseline);
        assert!("wrist".parse::<Segmentation>().is_err());
    }

    #[test]
    fn shading_surface_recovers_a_quadratic() {
        let f = |x: f64, y: f64| 100.0 + 0.3 * x - 0.2 * y + 0.001 * x * x + 0.002 * x * y;
        let pts: Vec<[f64; 3]> = (0..20)
            .flat_map(|y| {
                (0..30).map(move |x| [x as f64 * 3.0, y as f64 * 4.0, f(x as f64 * 3.0, y as f64 * 4.0)])
            })
            .collect();
        let s = Shading::fit(&pts, 90, 80).unwrap();
        for (x, y) in [(5.0, 5.0), (45.0, 40.0), (80.0, 70.0)] {
            assert!((s.at(x, y) - f(x, y)).abs() < 1e-3, "{} vs {}", s.at(x, y), f(x, y));
        }
        assert!(Shading::fit(&pts[..5], 90, 80).is_none());
    }

    #[test]
    fn distance_transform_and_palm_of_a_disc() {
        let mut m = Mask::new(41, 41);
        for y in 0..41 {
            for x in 0..41 {
                m.set(x, y, (x as f64 - 20.0).powi(2) + (y as f64 - 20.0).powi(2) <= 100.0);
            }
        }
        let d = distance_transform(&m);
        assert_eq!(d[0], 0.0);
        let (c, r) = palm(&m).unwrap();
        assert!((c[0] - 20.0).abs() <= 1.0 && (c[1] - 20.0).abs() <= 1.0, "{c:?}");
        assert!((r - 10.5).abs() < 1.5, "{r}");
        assert!(palm(&Mask::new(5, 5)).is_none());
        // erosion keeps a border-touching block at the border, closing fills a pin-hole
        let mut b = Mask::new(10, 10);
        for y in 0..5 {
            for x in 0..10 {
                b.set(x, y, true);
            }
        }
        let e = erode3x3(&b);
        assert!(e.get(0, 0) && e.get(9, 3) && !e.get(5, 4));
        b.set(4, 2, false);
        assert!(erode3x3(&dilate3x3(&b, 1)).get(4, 2));
    }

    #[test]
    fn forearm_is_cut_on_the_side_leaving_the_frame() {
        let (_, truth) = scene([200, 200, 200], 100, 100);
        let cut = cut_forearm(&truth, 1.5);
        let (_, _, _, y1) = cut.bbox().unwrap();
        assert!(y1 < 99, "the arm still reaches the bottom edge: {y1}");
        assert!(cut.count() < truth.count() && cut.count() > truth.count() / 2);
        // a region not touching the border stays
        let inner = truth.crop(0, 0, 99, 80).padded(2);
        let inner_cut = cut_forearm(&inner, 1.5);
        assert_eq!(inner_cut.count(), inner.count());
    }

    #[test]
    fn adaptive_holds_on_a_skin_tinted_wall_where_baseline_fails() {
        let skin = skin_model();
        // the beige wall counts as skin for the UCI-like model
        assert!(skin.is_skin([226, 192, 160]));
        let p = SegmentParams::default();
        for (w, h) in [(100, 100), (640, 480)] {
            let (img, truth) = scene([226, 192, 160], w, h);
            let base = segment_frame(&img, &skin, Segmentation::Baseline, &p);
            let base_iou = base.map_or(0.0, |r| iou(&region_in_frame(&r), &truth));
            let (r, models) =
                segment_adaptive_explained(&img, &skin, false, &p, &AdaptiveParams::default()).unwrap();
            let a = iou(&region_in_frame(&r), &truth);
            assert!(models.own_skin);
            assert!(a > 0.9, "{w}x{h}: adaptive IoU {a}");
            assert!(base_iou < 0.5, "{w}x{h}: baseline IoU {base_iou}");
        }
    }

    #[test]
    fn the_wall_flood_stops_at_the_hand_and_takes_a_bright_spot() {
        let skin = skin_model();
        let (mut img, truth) = scene([226, 192, 160], 120, 100);
        // a smooth bright spot in the upper left, clipped towards white at its centre
        for y in 0..100 {
            for x in 0..120 {
                if !truth.get(x, y) {
                    let d2 = (x as f64 - 25.0).powi(2) + (y as f64 - 30.0).powi(2);
                    let gain = 1.0 + 0.5 * (-d2 / 300.0).exp();
                    let c = img.get(x, y).map(|v| (v as f64 * gain).min(255.0) as u8);
                    img.put(x, y, c);
                }
            }
        }
        let ap = AdaptiveParams::default();
        let wk = Work::new(&img, &skin, ap.work_side);
        let (_, wall) = fit_wall(&wk, &ap).unwrap();
        let scores: Vec<(f64, f64)> = (0..wk.w * wk.h).map(|i| wall.score(wk.chroma[i], 1.0)).collect();
        let reached = wall_flood(&wk, &scores, &ap);
        assert!(reached[30 * wk.w + 25], "the spot's centre is wall");
        let hand_reached = (0..wk.w * wk.h).filter(|&i| truth.data[i] && reached[i]).count();
        assert!(hand_reached * 50 < truth.count(), "{hand_reached} hand pixels flooded");
        let off = AdaptiveParams { flood_luma_step: 0.0, ..ap.clone() };
        assert!(!wall_flood(&wk, &scores, &off).iter().any(|&r| r));
        let r = segment_adaptive(&img, &skin, false, &SegmentParams::default(), &ap).unwrap();
        let a = iou(&region_in_frame(&r), &truth);
        assert!(a > 0.9, "IoU {a}");
    }

    #[test]
    fn repainting_keeps_the_hand_and_the_shading() {
        let (img, truth) = scene([200, 200, 200], 60, 50);
        let out = repaint_wall(&img, &truth, [226, 192, 160]).unwrap();
        assert_eq!(out.get(30, 20), img.get(30, 20)); // hand pixel kept
        let (l, r) = (out.get(1, 1), out.get(58, 1));
        assert!(l[0] > l[2] && r[0] > l[0], "beige and brighter to the right: {l:?} {r:?}");
        assert_eq!(iou(&truth, &truth), 1.0);
        assert_eq!(iou(&truth, &Mask::new(60, 50)), 0.0);
    }
}
