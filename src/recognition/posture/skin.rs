//! Skin segmentation in normalised chromaticity `(r, g) = (R, G) / (R + G + B)`.
//!
//! * [`GaussianSkinModel`]: one 2-D Gaussian (mean, full 2×2 covariance) for skin and one for
//!   non-skin; a pixel is skin when `p(c | skin)·P(skin) > p(c | non-skin)·(1 − P(skin))` (MAP;
//!   `P(skin)` = `prior_skin`, default 0.5 = equal priors).
//! * [`HistogramSkinModel`]: 2-D chromaticity histograms (`bins × bins` over `[0, 1]²`, Laplace
//!   smoothing α = 1) of the same pixels, same MAP rule — for comparison.
//! * [`segment_hand`]: classify every pixel, 3×3 dilation (fills pin-holes; one iteration only, so
//!   fingers a few pixels apart stay apart), largest 8-connected region, cropped.
//!
//! Black pixels (R + G + B = 0) have no chromaticity; they are given `(1/3, 1/3)` (grey).

use serde::{Deserialize, Serialize};

use super::image::{dilate3x3, largest_component, Connectivity, Mask, RgbPixels};
use super::PostureError;

/// A pixel with its ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelledPixel {
    pub rgb: [u8; 3],
    pub skin: bool,
}

/// Normalised chromaticity `(r, g)`.
#[inline]
pub fn chromaticity(rgb: [u8; 3]) -> [f64; 2] {
    let s = rgb[0] as u32 + rgb[1] as u32 + rgb[2] as u32;
    if s == 0 {
        return [1.0 / 3.0, 1.0 / 3.0];
    }
    let inv = 1.0 / s as f64;
    [rgb[0] as f64 * inv, rgb[1] as f64 * inv]
}

/// A 2-D Gaussian with precomputed inverse covariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaussian2 {
    pub mean: [f64; 2],
    /// `[[σxx, σxy], [σxy, σyy]]`.
    pub cov: [[f64; 2]; 2],
    inv: [f64; 3],
    log_norm: f64,
}

impl Gaussian2 {
    /// Fits mean and covariance (a ridge of 1e-9 keeps it invertible).
    pub fn fit(points: &[[f64; 2]]) -> Result<Self, PostureError> {
        if points.len() < 3 {
            return Err(PostureError::Training(format!(
                "{} samples are too few for a Gaussian",
                points.len()
            )));
        }
        let n = points.len() as f64;
        let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
        let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in points {
            let (dx, dy) = (p[0] - mx, p[1] - my);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        let ridge = 1e-9;
        let (sxx, sxy, syy) = (sxx / (n - 1.0) + ridge, sxy / (n - 1.0), syy / (n - 1.0) + ridge);
        Self::new([mx, my], [[sxx, sxy], [sxy, syy]])
    }

    pub fn new(mean: [f64; 2], cov: [[f64; 2]; 2]) -> Result<Self, PostureError> {
        let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
        if det.is_nan() || det <= 0.0 || !det.is_finite() {
            return Err(PostureError::Training("covariance is not positive definite".into()));
        }
        let inv = [cov[1][1] / det, -cov[0][1] / det, cov[0][0] / det];
        let log_norm = -(std::f64::consts::TAU).ln() - 0.5 * det.ln();
        Ok(Self { mean, cov, inv, log_norm })
    }

    /// Log density.
    #[inline]
    pub fn log_pdf(&self, c: [f64; 2]) -> f64 {
        let (dx, dy) = (c[0] - self.mean[0], c[1] - self.mean[1]);
        self.log_norm - 0.5 * (self.inv[0] * dx * dx + 2.0 * self.inv[1] * dx * dy + self.inv[2] * dy * dy)
    }
}

/// Anything that decides skin / non-skin per pixel.
pub trait SkinClassifier {
    fn is_skin(&self, rgb: [u8; 3]) -> bool;
}

fn split(pixels: &[LabelledPixel]) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let mut s = Vec::new();
    let mut n = Vec::new();
    for p in pixels {
        if p.skin { &mut s } else { &mut n }.push(chromaticity(p.rgb));
    }
    (s, n)
}

fn check_prior(prior: f64) -> Result<f64, PostureError> {
    if prior > 0.0 && prior < 1.0 {
        Ok(((1.0 - prior) / prior).ln())
    } else {
        Err(PostureError::InvalidParam(format!("prior_skin {prior} not in (0, 1)")))
    }
}

/// Pixels of image/mask pairs as labelled pixels (mask `true` = skin).
pub fn pixels_from_images(pairs: &[(RgbPixels, Mask)]) -> Result<Vec<LabelledPixel>, PostureError> {
    let mut out = Vec::new();
    for (img, mask) in pairs {
        img.validate()?;
        mask.validate()?;
        if img.width != mask.width || img.height != mask.height {
            return Err(PostureError::InvalidParam("image and mask sizes differ".into()));
        }
        for (i, &m) in mask.data.iter().enumerate() {
            out.push(LabelledPixel {
                rgb: [img.data[3 * i], img.data[3 * i + 1], img.data[3 * i + 2]],
                skin: m,
            });
        }
    }
    Ok(out)
}

/// Skin / non-skin Gaussians with a MAP decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaussianSkinModel {
    pub skin: Gaussian2,
    pub non_skin: Gaussian2,
    pub prior_skin: f64,
    threshold: f64,
}

impl GaussianSkinModel {
    /// Trains from labelled pixels (e.g. the UCI rows). `prior_skin` = P(skin), 0.5 for equal priors.
    pub fn train(pixels: &[LabelledPixel], prior_skin: f64) -> Result<Self, PostureError> {
        let threshold = check_prior(prior_skin)?;
        let (s, n) = split(pixels);
        Ok(Self { skin: Gaussian2::fit(&s)?, non_skin: Gaussian2::fit(&n)?, prior_skin, threshold })
    }

    /// `ln p(c|skin) − ln p(c|non-skin)`.
    #[inline]
    pub fn log_likelihood_ratio(&self, rgb: [u8; 3]) -> f64 {
        let c = chromaticity(rgb);
        self.skin.log_pdf(c) - self.non_skin.log_pdf(c)
    }
}

impl SkinClassifier for GaussianSkinModel {
    #[inline]
    fn is_skin(&self, rgb: [u8; 3]) -> bool {
        self.log_likelihood_ratio(rgb) > self.threshold
    }
}

/// 2-D chromaticity histograms with the same MAP rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistogramSkinModel {
    pub bins: usize,
    pub prior_skin: f64,
    /// `ln P(bin | skin) − ln P(bin | non-skin)` per bin (row = r bin, column = g bin).
    pub log_ratio: Vec<f64>,
    threshold: f64,
}

impl HistogramSkinModel {
    /// Trains `bins × bins` histograms (Laplace smoothing 1 per bin). A sensible `bins` is 32:
    /// fine enough for the narrow skin cluster, coarse enough to be filled by ~10⁴ pixels.
    pub fn train(pixels: &[LabelledPixel], bins: usize, prior_skin: f64) -> Result<Self, PostureError> {
        let threshold = check_prior(prior_skin)?;
        if bins == 0 || bins > 4096 {
            return Err(PostureError::InvalidParam(format!("histogram bins {bins}")));
        }
        let mut hs = vec![1.0f64; bins * bins];
        let mut hn = vec![1.0f64; bins * bins];
        let (mut ns, mut nn) = (0usize, 0usize);
        for p in pixels {
            let k = Self::bin_of(bins, p.rgb);
            if p.skin {
                hs[k] += 1.0;
                ns += 1;
            } else {
                hn[k] += 1.0;
                nn += 1;
            }
        }
        if ns == 0 || nn == 0 {
            return Err(PostureError::Training("need both skin and non-skin pixels".into()));
        }
        let (ts, tn) = ((ns + bins * bins) as f64, (nn + bins * bins) as f64);
        let log_ratio = hs.iter().zip(&hn).map(|(s, n)| (s / ts).ln() - (n / tn).ln()).collect();
        Ok(Self { bins, prior_skin, log_ratio, threshold })
    }

    #[inline]
    fn bin_of(bins: usize, rgb: [u8; 3]) -> usize {
        let c = chromaticity(rgb);
        let r = ((c[0] * bins as f64) as usize).min(bins - 1);
        let g = ((c[1] * bins as f64) as usize).min(bins - 1);
        r * bins + g
    }
}

impl SkinClassifier for HistogramSkinModel {
    #[inline]
    fn is_skin(&self, rgb: [u8; 3]) -> bool {
        self.log_ratio[Self::bin_of(self.bins, rgb)] > self.threshold
    }
}

/// Parameters of hand segmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentParams {
    /// 3×3 dilation passes. Default 1: closes 1–2 px holes; more would merge fingers that are
    /// only a few pixels apart in a 640×480 frame.
    pub dilate_iterations: usize,
    /// Smallest accepted hand region, pixels. Default 100 (a 10×10 blob carries no posture).
    pub min_region_pixels: usize,
    /// If more than this share of the frame is skin, there is no separable hand. Default 0.9.
    pub max_skin_fraction: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self { dilate_iterations: 1, min_region_pixels: 100, max_skin_fraction: 0.9 }
    }
}

/// The segmented hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandRegion {
    /// Raw per-pixel skin decisions of the whole frame.
    pub skin: Mask,
    /// The largest region (after dilation), cropped to its bounding box.
    pub mask: Mask,
    /// Bounding box `(x0, y0, x1, y1)` inclusive, in frame coordinates.
    pub bbox: (usize, usize, usize, usize),
    pub pixels: usize,
}

/// Per-pixel skin decisions.
pub fn skin_mask(img: &RgbPixels, model: &dyn SkinClassifier) -> Result<Mask, PostureError> {
    img.validate()?;
    let data = img.data.chunks_exact(3).map(|p| model.is_skin([p[0], p[1], p[2]])).collect();
    Ok(Mask { width: img.width, height: img.height, data })
}

/// Skin → dilation → largest region → crop.
pub fn segment_hand(
    img: &RgbPixels,
    model: &dyn SkinClassifier,
    p: &SegmentParams,
) -> Result<HandRegion, PostureError> {
    let skin = skin_mask(img, model)?;
    region_from_mask(skin, p)
}

/// The hand region of an already computed foreground mask (dilation, largest region, crop).
pub fn region_from_mask(skin: Mask, p: &SegmentParams) -> Result<HandRegion, PostureError> {
    skin.validate()?;
    let count = skin.count();
    if count == 0 {
        return Err(PostureError::NoSkin);
    }
    if count as f64 > p.max_skin_fraction * (skin.width * skin.height) as f64 {
        return Err(PostureError::AllSkin);
    }
    let dil = dilate3x3(&skin, p.dilate_iterations);
    let region = largest_component(&dil, Connectivity::Eight).ok_or(PostureError::NoSkin)?;
    let pixels = region.count();
    if pixels < p.min_region_pixels.max(1) {
        return Err(PostureError::TooSmall { pixels, min: p.min_region_pixels.max(1) });
    }
    let bbox = region.bbox().ok_or(PostureError::NoSkin)?;
    let mask = region.crop(bbox.0, bbox.1, bbox.2, bbox.3);
    Ok(HandRegion { skin, mask, bbox, pixels })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy_pixels() -> Vec<LabelledPixel> {
        let mut rng = super::super::rng::SplitMix64::new(3);
        let mut v = Vec::new();
        for _ in 0..500 {
            let j = |r: &mut super::super::rng::SplitMix64| (r.next_f64() * 30.0) as u8;
            v.push(LabelledPixel {
                rgb: [200 + j(&mut rng) / 2, 140 + j(&mut rng), 110 + j(&mut rng)],
                skin: true,
            });
            v.push(LabelledPixel {
                rgb: [40 + j(&mut rng), 90 + j(&mut rng), 160 + j(&mut rng)],
                skin: false,
            });
            v.push(LabelledPixel {
                rgb: [60 + j(&mut rng), 150 + j(&mut rng), 50 + j(&mut rng)],
                skin: false,
            });
        }
        v
    }

    #[test]
    fn models_separate_toy_colours() {
        let px = toy_pixels();
        let g = GaussianSkinModel::train(&px, 0.5).unwrap();
        let h = HistogramSkinModel::train(&px, 32, 0.5).unwrap();
        assert!(g.is_skin([215, 150, 120]) && !g.is_skin([50, 100, 170]));
        assert!(h.is_skin([215, 150, 120]) && !h.is_skin([50, 100, 170]));
        assert!(GaussianSkinModel::train(&px, 1.0).is_err());
        assert!(GaussianSkinModel::train(&px[..2], 0.5).is_err());
        let js = serde_json::to_string(&g).unwrap();
        let g2: GaussianSkinModel = serde_json::from_str(&js).unwrap();
        for p in &px {
            assert_eq!(g.is_skin(p.rgb), g2.is_skin(p.rgb));
        }
    }

    #[test]
    fn segmentation_degenerate_cases() {
        let g = GaussianSkinModel::train(&toy_pixels(), 0.5).unwrap();
        let p = SegmentParams::default();
        let bg = RgbPixels::filled(40, 30, [50, 100, 170]);
        assert_eq!(segment_hand(&bg, &g, &p), Err(PostureError::NoSkin));
        let all = RgbPixels::filled(40, 30, [215, 150, 120]);
        assert_eq!(segment_hand(&all, &g, &p), Err(PostureError::AllSkin));
        let mut one = bg.clone();
        one.put(5, 5, [215, 150, 120]);
        assert!(matches!(segment_hand(&one, &g, &p), Err(PostureError::TooSmall { .. })));
        let bad = RgbPixels { width: 3, height: 3, data: vec![0; 5] };
        assert!(matches!(segment_hand(&bad, &g, &p), Err(PostureError::BadDimensions { .. })));
        let mut blob = bg.clone();
        for y in 5..25 {
            for x in 10..30 {
                blob.put(x, y, [215, 150, 120]);
            }
        }
        let r = segment_hand(&blob, &g, &p).unwrap();
        assert_eq!(r.bbox, (9, 4, 30, 25)); // dilated by one pixel
        assert_eq!(r.mask.width, 22);
    }
}
