//! Detection of the taped tracker sensor as the brightest compact round blob in a grayscale image.
//!
//! Steps: background = image median; threshold = background + `relative_threshold`·(max −
//! background); 8-connected components of the pixels at or above it; each component is checked for
//! area and roundness (`√(λmin/λmax)` of its second moments); the candidate with the most brightness
//! above threshold wins unless a second candidate comes within `ambiguity_ratio` of it. The position
//! is the centroid weighted by `intensity − background`, in pixel-centre coordinates (pixel (0, 0)
//! covers [-0.5, 0.5]²). When no blob qualifies the error says why instead of guessing.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A borrowed 8-bit grayscale image, row-major with `stride` bytes per row.
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a [u8],
}

impl<'a> GrayImage<'a> {
    /// Tightly packed image (`data.len() == width · height`).
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, MarkerError> {
        Self::with_stride(width, height, width, data)
    }

    /// Image whose rows start every `stride` bytes.
    pub fn with_stride(
        width: usize,
        height: usize,
        stride: usize,
        data: &'a [u8],
    ) -> Result<Self, MarkerError> {
        if width == 0 || height == 0 {
            return Err(MarkerError::InvalidImage(format!("empty image {width}x{height}")));
        }
        if stride < width {
            return Err(MarkerError::InvalidImage(format!("stride {stride} < width {width}")));
        }
        let needed = stride * (height - 1) + width;
        if data.len() < needed {
            return Err(MarkerError::InvalidImage(format!(
                "{width}x{height} (stride {stride}) needs {needed} bytes, got {}",
                data.len()
            )));
        }
        Ok(GrayImage { width, height, stride, data })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.stride + x]
    }
}

/// Detection settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerParams {
    /// Threshold as a fraction of the way from the background (median) to the image maximum.
    pub relative_threshold: f64,
    /// Minimum `max − background` grey levels for anything to count as a marker.
    pub min_contrast: u8,
    /// Blob area limits in pixels (inclusive).
    pub min_area: usize,
    pub max_area: usize,
    /// Minimum `√(λmin/λmax)` of the blob's second moments (1 = round, 0 = a line).
    pub min_roundness: f64,
    /// A second candidate whose brightness is at least this fraction of the best one's makes the
    /// detection ambiguous.
    pub ambiguity_ratio: f64,
}

impl Default for MarkerParams {
    fn default() -> Self {
        MarkerParams {
            relative_threshold: 0.5,
            min_contrast: 40,
            min_area: 4,
            max_area: 4000,
            min_roundness: 0.5,
            ambiguity_ratio: 0.5,
        }
    }
}

/// A found marker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerDetection {
    /// Sub-pixel centroid (pixel-centre convention).
    pub u: f64,
    pub v: f64,
    pub area: usize,
    pub roundness: f64,
    pub peak: u8,
    pub background: u8,
    pub threshold: f64,
}

/// Why no marker was reported.
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum NotFound {
    #[error("nothing above threshold (max {max}, background {background}, need contrast ≥ {min_contrast})")]
    NothingAboveThreshold { max: u8, background: u8, min_contrast: u8 },
    #[error("brightest blob too small (area {area} px < {min_area} px)")]
    TooSmall { area: usize, min_area: usize },
    #[error("brightest blob too large (area {area} px > {max_area} px)")]
    TooLarge { area: usize, max_area: usize },
    #[error("brightest blob not round enough (roundness {roundness:.3} < {min_roundness}, area {area} px)")]
    NotRound { roundness: f64, min_roundness: f64, area: usize },
    #[error("ambiguous: two blobs at ({:.1}, {:.1}) and ({:.1}, {:.1}), brightness ratio {ratio:.2}", first[0], first[1], second[0], second[1])]
    Ambiguous { first: [f64; 2], second: [f64; 2], ratio: f64 },
}

/// Errors of marker detection.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MarkerError {
    #[error("invalid image: {0}")]
    InvalidImage(String),
    #[error("invalid marker parameters: {0}")]
    InvalidParams(String),
    #[error("marker not found in {image} image: {reason}")]
    NotFound { image: &'static str, reason: NotFound },
}

impl MarkerError {
    /// The reason, when this is a not-found error.
    pub fn not_found(&self) -> Option<&NotFound> {
        match self {
            MarkerError::NotFound { reason, .. } => Some(reason),
            _ => None,
        }
    }
}

struct Blob {
    area: usize,
    score: f64,
    sw: f64,
    swx: f64,
    swy: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    peak: u8,
}

impl Blob {
    fn roundness(&self) -> f64 {
        let n = self.area as f64;
        let mx = self.sx / n;
        let my = self.sy / n;
        // Each pixel is a unit square: add its own variance 1/12 on both axes.
        let a = self.sxx / n - mx * mx + 1.0 / 12.0;
        let c = self.syy / n - my * my + 1.0 / 12.0;
        let b = self.sxy / n - mx * my;
        let half_tr = (a + c) / 2.0;
        let disc = (((a - c) / 2.0).powi(2) + b * b).sqrt();
        let (l1, l2) = (half_tr + disc, (half_tr - disc).max(0.0));
        if l1 <= 0.0 {
            1.0
        } else {
            (l2 / l1).sqrt()
        }
    }

    fn centroid(&self) -> [f64; 2] {
        if self.sw > 0.0 {
            [self.swx / self.sw, self.swy / self.sw]
        } else {
            [self.sx / self.area as f64, self.sy / self.area as f64]
        }
    }
}

fn check_params(p: &MarkerParams) -> Result<(), MarkerError> {
    if !(p.relative_threshold > 0.0 && p.relative_threshold < 1.0) {
        return Err(MarkerError::InvalidParams(format!(
            "relative_threshold = {} must be in (0, 1)",
            p.relative_threshold
        )));
    }
    if p.min_area == 0 || p.min_area > p.max_area {
        return Err(MarkerError::InvalidParams(format!(
            "area limits {}..={} must be non-empty and ≥ 1",
            p.min_area, p.max_area
        )));
    }
    if !(0.0..=1.0).contains(&p.min_roundness) {
        return Err(MarkerError::InvalidParams(format!(
            "min_roundness = {} must be in [0, 1]",
            p.min_roundness
        )));
    }
    if !(p.ambiguity_ratio > 0.0 && p.ambiguity_ratio <= 1.0) {
        return Err(MarkerError::InvalidParams(format!(
            "ambiguity_ratio = {} must be in (0, 1]",
            p.ambiguity_ratio
        )));
    }
    Ok(())
}

fn find(img: &GrayImage<'_>, params: &MarkerParams) -> Result<MarkerDetection, NotFound> {
    let (w, h) = (img.width, img.height);
    let mut hist = [0usize; 256];
    for y in 0..h {
        for x in 0..w {
            hist[img.at(x, y) as usize] += 1;
        }
    }
    let total = w * h;
    let mut acc = 0;
    let mut background = 0u8;
    for (level, count) in hist.iter().enumerate() {
        acc += count;
        if acc * 2 >= total {
            background = level as u8;
            break;
        }
    }
    let max = hist.iter().rposition(|c| *c > 0).unwrap_or(0) as u8;
    if max.saturating_sub(background) < params.min_contrast {
        return Err(NotFound::NothingAboveThreshold { max, background, min_contrast: params.min_contrast });
    }
    let bg = background as f64;
    let threshold = bg + params.relative_threshold * (max as f64 - bg);
    let thr = threshold.ceil().max(bg + 1.0) as u8;

    let mut label = vec![false; total];
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut blobs: Vec<Blob> = Vec::new();
    for y0 in 0..h {
        for x0 in 0..w {
            if label[y0 * w + x0] || img.at(x0, y0) < thr {
                continue;
            }
            let mut b = Blob {
                area: 0,
                score: 0.0,
                sw: 0.0,
                swx: 0.0,
                swy: 0.0,
                sx: 0.0,
                sy: 0.0,
                sxx: 0.0,
                syy: 0.0,
                sxy: 0.0,
                peak: 0,
            };
            label[y0 * w + x0] = true;
            stack.push((x0, y0));
            while let Some((x, y)) = stack.pop() {
                let i = img.at(x, y);
                let (fx, fy) = (x as f64, y as f64);
                let wgt = i as f64 - bg;
                b.area += 1;
                b.score += i as f64 - threshold + 1.0;
                b.sw += wgt;
                b.swx += wgt * fx;
                b.swy += wgt * fy;
                b.sx += fx;
                b.sy += fy;
                b.sxx += fx * fx;
                b.syy += fy * fy;
                b.sxy += fx * fy;
                b.peak = b.peak.max(i);
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let nx = x as i64 + dx;
                        let ny = y as i64 + dy;
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            continue;
                        }
                        let (nx, ny) = (nx as usize, ny as usize);
                        if !label[ny * w + nx] && img.at(nx, ny) >= thr {
                            label[ny * w + nx] = true;
                            stack.push((nx, ny));
                        }
                    }
                }
            }
            blobs.push(b);
        }
    }
    blobs.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut candidates = Vec::new();
    let mut first_reason = None;
    for b in &blobs {
        let roundness = b.roundness();
        let reason = if b.area < params.min_area {
            Some(NotFound::TooSmall { area: b.area, min_area: params.min_area })
        } else if b.area > params.max_area {
            Some(NotFound::TooLarge { area: b.area, max_area: params.max_area })
        } else if roundness < params.min_roundness {
            Some(NotFound::NotRound { roundness, min_roundness: params.min_roundness, area: b.area })
        } else {
            None
        };
        match reason {
            None => candidates.push((b, roundness)),
            Some(r) => {
                if first_reason.is_none() {
                    first_reason = Some(r);
                }
            }
        }
    }
    let Some(&(best, roundness)) = candidates.first() else {
        return Err(first_reason.unwrap_or(NotFound::NothingAboveThreshold {
            max,
            background,
            min_contrast: params.min_contrast,
        }));
    };
    if let Some(&(second, _)) = candidates.get(1) {
        let ratio = second.score / best.score;
        if ratio >= params.ambiguity_ratio {
            let r = |b: &Blob| (b.area as f64 / std::f64::consts::PI).sqrt() + 2.0;
            return Err(NotFound::Ambiguous {
                first: refine_centroid(img, best.centroid(), r(best), threshold),
                second: refine_centroid(img, second.centroid(), r(second), threshold),
                ratio,
            });
        }
    }
    let radius = (best.area as f64 / std::f64::consts::PI).sqrt() + 2.0;
    let [u, v] = refine_centroid(img, best.centroid(), radius, threshold);
    Ok(MarkerDetection { u, v, area: best.area, roundness, peak: best.peak, background, threshold })
}

/// Intensity-weighted centroid (weights `max(I − floor, 0)`, `floor` = the detection threshold)
/// over a disc of the blob's radius + 2 px around the current estimate, re-centred a few times.
/// Unlike the centroid of the thresholded pixels alone, this weighs the partly covered pixels
/// of the blob's edge by how bright they are, so the estimate does not jump with where the
/// threshold cuts the pixel grid. The floor is the threshold, not the image background:
/// anything dimmer than the marker next to it (the skin of the hand holding the wand, a
/// bright table) would otherwise pull the centroid towards itself — by 7 px on the emulated
/// rig with the earlier background floor and a window twice the blob's radius.
fn refine_centroid(img: &GrayImage<'_>, start: [f64; 2], radius: f64, bg: f64) -> [f64; 2] {
    let mut c = start;
    let r2 = radius * radius;
    for _ in 0..4 {
        let x0 = (c[0] - radius).floor().max(0.0) as usize;
        let y0 = (c[1] - radius).floor().max(0.0) as usize;
        let x1 = ((c[0] + radius).ceil().max(0.0) as usize).min(img.width - 1);
        let y1 = ((c[1] + radius).ceil().max(0.0) as usize).min(img.height - 1);
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (fx, fy) = (x as f64, y as f64);
                if (fx - c[0]).powi(2) + (fy - c[1]).powi(2) > r2 {
                    continue;
                }
                let w = (img.at(x, y) as f64 - bg).max(0.0);
                sw += w;
                sx += w * fx;
                sy += w * fy;
            }
        }
        if sw <= 0.0 {
            break;
        }
        let next = [sx / sw, sy / sw];
        let moved = (next[0] - c[0]).hypot(next[1] - c[1]);
        c = next;
        if moved < 1e-4 {
            break;
        }
    }
    c
}

/// Finds the marker in one image.
pub fn detect_marker(img: &GrayImage<'_>, params: &MarkerParams) -> Result<MarkerDetection, MarkerError> {
    check_params(params)?;
    find(img, params).map_err(|reason| MarkerError::NotFound { image: "the", reason })
}

/// Finds the marker in both images of a stereo pair; the error names the image that failed.
pub fn detect_stereo_marker(
    left: &GrayImage<'_>,
    right: &GrayImage<'_>,
    params: &MarkerParams,
) -> Result<(MarkerDetection, MarkerDetection), MarkerError> {
    check_params(params)?;
    let l = find(left, params).map_err(|reason| MarkerError::NotFound { image: "left", reason })?;
    let r = find(right, params).map_err(|reason| MarkerError::NotFound { image: "right", reason })?;
    Ok((l, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 160;
    const H: usize = 120;

    /// Background 30 with ±4 deterministic noise.
    fn background() -> Vec<f64> {
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        (0..W * H)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                30.0 + ((s >> 33) % 9) as f64 - 4.0
            })
            .collect()
    }

    fn add_gaussian(img: &mut [f64], cx: f64, cy: f64, sigma: f64, amp: f64) {
        for y in 0..H {
            for x in 0..W {
                let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                img[y * W + x] += amp * (-d2 / (2.0 * sigma * sigma)).exp();
            }
        }
    }

    fn to_u8(img: &[f64]) -> Vec<u8> {
        img.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect()
    }

    fn detect(data: &[u8]) -> Result<MarkerDetection, MarkerError> {
        detect_marker(&GrayImage::new(W, H, data).unwrap(), &MarkerParams::default())
    }

    #[test]
    fn subpixel_centroid_of_gaussian_blob() {
        for &(cx, cy) in &[(70.3, 50.7), (100.55, 33.25), (20.0, 99.9)] {
            let mut img = background();
            add_gaussian(&mut img, cx, cy, 2.5, 180.0);
            let d = detect(&to_u8(&img)).unwrap();
            assert!((d.u - cx).abs() < 0.05 && (d.v - cy).abs() < 0.05, "({cx}, {cy}) -> ({}, {})", d.u, d.v);
            assert!(d.roundness > 0.8, "roundness {}", d.roundness);
        }
    }

    #[test]
    fn saturated_blob_and_a_dim_distractor() {
        let mut img = background();
        add_gaussian(&mut img, 40.2, 60.6, 3.0, 600.0); // saturates at 255
        add_gaussian(&mut img, 120.0, 30.0, 1.2, 140.0); // small, dimmer reflection
        let d = detect(&to_u8(&img)).unwrap();
        assert!((d.u - 40.2).abs() < 0.1 && (d.v - 60.6).abs() < 0.1);
        assert_eq!(d.peak, 255);
    }

    /// A white disc (anti-aliased by 4×4 supersampling) touching a large, dimmer region —
    /// the hand holding the taped sensor. The dim region must not pull the centroid.
    #[test]
    fn a_disc_on_the_edge_of_a_dim_region_keeps_its_centre() {
        let (cx, cy, r) = (80.3, 52.6, 9.0);
        let mut img = background();
        for y in 0..H {
            for x in 0..W {
                if y as f64 > cy + 4.0 && (x as f64 - cx).abs() < 30.0 {
                    img[y * W + x] = 150.0; // skin-like, above the image's median
                }
                let mut cover = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (px, py) =
                            (x as f64 - 0.375 + sx as f64 * 0.25, y as f64 - 0.375 + sy as f64 * 0.25);
                        if (px - cx).powi(2) + (py - cy).powi(2) <= r * r {
                            cover += 1.0 / 16.0;
                        }
                    }
                }
                img[y * W + x] = img[y * W + x] * (1.0 - cover) + 255.0 * cover;
            }
        }
        // The threshold of calibration sessions (three quarters of the way to the peak)
        // keeps the dim region out of the blob; the centroid must then ignore it too.
        let params = MarkerParams { relative_threshold: 0.75, ..MarkerParams::default() };
        // Edge pixels next to the brighter region stay above the floor where those next to
        // the dark background do not, which leaves a bias of about a tenth of a pixel (it
        // was 9 px with the background as the floor).
        let d = detect_marker(&GrayImage::new(W, H, &to_u8(&img)).unwrap(), &params).unwrap();
        assert!((d.u - cx).abs() < 0.2 && (d.v - cy).abs() < 0.2, "({cx}, {cy}) -> ({}, {})", d.u, d.v);
    }

    #[test]
    fn not_found_reasons() {
        let flat = to_u8(&background());
        let e = detect(&flat).unwrap_err();
        assert!(matches!(e.not_found(), Some(NotFound::NothingAboveThreshold { .. })), "{e}");
        assert!(e.to_string().starts_with("marker not found in the image: nothing above threshold"));

        let mut hot = flat.clone();
        hot[50 * W + 50] = 250;
        let e = detect(&hot).unwrap_err();
        assert_eq!(e.not_found(), Some(&NotFound::TooSmall { area: 1, min_area: 4 }), "{e}");

        let mut big = flat.clone();
        for y in 10..100 {
            for x in 10..150 {
                big[y * W + x] = 220;
            }
        }
        let e = detect(&big).unwrap_err();
        // A blob larger than half the image makes the median bright: use a frame-filling check too.
        assert!(
            matches!(
                e.not_found(),
                Some(NotFound::TooLarge { .. }) | Some(NotFound::NothingAboveThreshold { .. })
            ),
            "{e}"
        );
        let mut large = flat.clone();
        for y in 20..90 {
            for x in 20..90 {
                large[y * W + x] = 220;
            }
        }
        let e = detect(&large).unwrap_err();
        assert_eq!(e.not_found(), Some(&NotFound::TooLarge { area: 4900, max_area: 4000 }), "{e}");

        let mut line = flat.clone();
        for y in 60..63 {
            for x in 30..90 {
                line[y * W + x] = 230;
            }
        }
        let e = detect(&line).unwrap_err();
        assert!(matches!(e.not_found(), Some(NotFound::NotRound { .. })), "{e}");

        let mut two = background();
        add_gaussian(&mut two, 40.0, 40.0, 2.5, 180.0);
        add_gaussian(&mut two, 110.0, 80.0, 2.5, 175.0);
        let e = detect(&to_u8(&two)).unwrap_err();
        assert!(matches!(e.not_found(), Some(NotFound::Ambiguous { .. })), "{e}");
        assert!(e.to_string().contains("(40.0, 40.0)"), "{e}");
    }

    #[test]
    fn stereo_error_names_the_image_and_bad_inputs() {
        let mut img = background();
        add_gaussian(&mut img, 70.0, 50.0, 2.5, 180.0);
        let good = to_u8(&img);
        let flat = to_u8(&background());
        let l = GrayImage::new(W, H, &good).unwrap();
        let r = GrayImage::new(W, H, &flat).unwrap();
        let e = detect_stereo_marker(&l, &r, &MarkerParams::default()).unwrap_err();
        assert!(e.to_string().starts_with("marker not found in right image"), "{e}");
        assert!(detect_stereo_marker(&l, &l, &MarkerParams::default()).is_ok());
        assert!(matches!(GrayImage::new(W, H, &good[1..]), Err(MarkerError::InvalidImage(_))));
        let padded: Vec<u8> = good.chunks(W).flat_map(|row| row.iter().copied().chain([0u8; 8])).collect();
        let s = GrayImage::with_stride(W, H, W + 8, &padded).unwrap();
        let d = detect_marker(&s, &MarkerParams::default()).unwrap();
        assert!((d.u - 70.0).abs() < 0.05);
        let bad = MarkerParams { relative_threshold: 1.5, ..Default::default() };
        assert!(matches!(detect_marker(&l, &bad), Err(MarkerError::InvalidParams(_))));
    }
}
