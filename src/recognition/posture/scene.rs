//! Hand segmentation in a fixed camera's own sessions: a background model of the session
//! that leaves the hand out, and a hand region chosen where the tracker says the hand is.
//!
//! Skin colour alone does not separate a hand from a wooden table (their chromaticities
//! differ by about 0.02), so on the box's own sessions the hand is what *differs from the
//! session's background and is skin-like*:
//!
//! * [`BackgroundBuilder`]: the per-pixel median of sampled frames, each pixel over only the
//!   frames whose hand box (from the tracker's fingertips projected into the camera, or the
//!   emulator's truth), grown by [`BackgroundParams::keep_out_margin`] for the forearm, does
//!   not cover it. A plain median fails where every reach passes the same spot: there the
//!   hand is in most samples and becomes background. Where fewer than
//!   [`BackgroundParams::min_clear`] samples are clear, the median of the quarter of the
//!   frames whose hand was farthest from the pixel (relative to the box's size) is used
//!   (counted in [`Background::uncovered`]).
//! * [`hand_mask`]: differs from the background by more than `min_difference` (sum of the
//!   absolute channel differences) and passes [`SkinRule`];
//! * [`guided_region`]: inside the hand box grown by a margin (the crop), the connected
//!   region with most pixels inside the box itself, cropped to its bounds; not merely the
//!   largest region of the frame.
//!
//! Pure functions over plain images; the session reading is in `workflows::posture::hand_state`.

use serde::{Deserialize, Serialize};

use super::image::{dilate3x3, label_components, Connectivity, Mask, RgbPixels};
use super::skin::{HandRegion, SegmentParams, SkinClassifier};
use super::PostureError;

/// A pixel box `[x0, y0, x1, y1]`, inclusive.
pub type PixelBox = [usize; 4];

/// A skin-likeness rule on chromaticity and order of the channels, for lit skin of light to
/// medium tone: `R > G > B`, `R ≥ min_red`, and `r = R/(R+G+B)`, `g = G/(R+G+B)` inside the
/// box. It accepts wood too; the background model is what tells them apart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkinRule {
    pub r_range: [f64; 2],
    pub g_range: [f64; 2],
    pub min_red: u8,
}

impl Default for SkinRule {
    /// r 0.36–0.52, g 0.27–0.37, R ≥ 60: around the rendered skin (r 0.43, g 0.32) with room
    /// for shading, JPEG and sensor noise; grey walls (r ≈ 0.31) and blue cloth fall outside.
    fn default() -> Self {
        SkinRule { r_range: [0.36, 0.52], g_range: [0.27, 0.37], min_red: 60 }
    }
}

impl SkinClassifier for SkinRule {
    fn is_skin(&self, rgb: [u8; 3]) -> bool {
        let [r, g, b] = rgb;
        if !(r > g && g > b && r >= self.min_red) {
            return false;
        }
        let sum = f64::from(r) + f64::from(g) + f64::from(b);
        let (cr, cg) = (f64::from(r) / sum, f64::from(g) / sum);
        (self.r_range[0]..=self.r_range[1]).contains(&cr) && (self.g_range[0]..=self.g_range[1]).contains(&cg)
    }
}

/// Settings of the background model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackgroundParams {
    /// Frames kept for the median at most. Default 96 (a 640×480 frame is 0.9 MB, so 88 MB
    /// per camera while it is built). More frames give the spot where the hand rests between
    /// reaches a few clear samples: `recognize posture` on a 30 s session, hand located by the
    /// tracker, 89.4 % with 48 frames and at least 3 clear, 91.5 % with at least 1 clear,
    /// 93.7 % with 96 frames and 1 (the same model, every 3rd frame, 2026-12-21).
    pub max_frames: usize,
    /// Fewest clear samples a pixel's median takes; with fewer, the frames whose hand was
    /// farthest from it are used. Default 1 (see `max_frames`).
    pub min_clear: usize,
    /// A frame's hand box is grown by this share of its larger side before it is left out.
    /// Default 0.25, by measurement (`eval hand-state --keep-out-margin`, model trained with
    /// 1.0, a 60 s session, every 6th frame): open/closed 98.8 % with 0.25, 91.5 % with 0.5,
    /// 92.1 % with 1.0 (every frame). A wide margin keeps the forearm out, but then the
    /// spots the hand rests and grasps at have almost no clear frame and the fallback median
    /// keeps fingertips there, which read as hand where the table shows later.
    pub keep_out_margin: f64,
}

impl Default for BackgroundParams {
    fn default() -> Self {
        BackgroundParams { max_frames: 96, min_clear: 1, keep_out_margin: 0.25 }
    }
}

/// Collects sampled frames with their hand boxes.
#[derive(Debug, Clone)]
pub struct BackgroundBuilder {
    width: usize,
    height: usize,
    params: BackgroundParams,
    frames: Vec<(Vec<u8>, Option<PixelBox>)>,
}

/// A session's background.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    pub image: RgbPixels,
    /// Frames it was made of.
    pub frames: usize,
    /// Pixels with fewer than `min_clear` samples free of the hand (the median of the frames
    /// whose hand was farthest there).
    pub uncovered: usize,
}

impl BackgroundBuilder {
    pub fn new(width: usize, height: usize, params: BackgroundParams) -> Self {
        BackgroundBuilder { width, height, params, frames: Vec::new() }
    }

    /// Frames taken so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Room for more frames.
    pub fn wants_more(&self) -> bool {
        self.frames.len() < self.params.max_frames.max(1)
    }

    /// Takes a frame and the box its hand may cover (`None`: no hand in it), which is grown by
    /// `keep_out_margin`; a frame beyond `max_frames` is ignored.
    pub fn add(&mut self, frame: &RgbPixels, hand: Option<PixelBox>) -> Result<(), PostureError> {
        frame.validate()?;
        if frame.width != self.width || frame.height != self.height {
            return Err(PostureError::InvalidParam(format!(
                "background frame {}x{}, expected {}x{}",
                frame.width, frame.height, self.width, self.height
            )));
        }
        if self.wants_more() {
            self.frames.push((frame.data.clone(), hand));
        }
        Ok(())
    }

    /// The per-pixel median over the frames clear of the hand there.
    pub fn build(&self) -> Result<Background, PostureError> {
        if self.frames.is_empty() {
            return Err(PostureError::InvalidParam("no frames for the background".into()));
        }
        let (w, h) = (self.width, self.height);
        let mut out = vec![0u8; w * h * 3];
        let mut uncovered = 0;
        let n = self.frames.len();
        let margin = self.params.keep_out_margin.max(0.0);
        let fallback = self.params.min_clear.max(1).max(n.div_ceil(4)).min(n);
        let mut distance: Vec<(f64, usize)> = Vec::with_capacity(n);
        let mut chosen: Vec<usize> = Vec::with_capacity(n);
        let mut values: Vec<u8> = Vec::with_capacity(n);
        for y in 0..h {
            for x in 0..w {
                distance.clear();
                distance.extend(
                    self.frames.iter().enumerate().map(|(k, (_, b))| (relative_distance(x, y, *b), k)),
                );
                chosen.clear();
                chosen.extend(distance.iter().filter(|(d, _)| *d > margin).map(|(_, k)| *k));
                if chosen.len() < self.params.min_clear.max(1) {
                    uncovered += 1;
                    distance.sort_by(|a, b| b.0.total_cmp(&a.0));
                    chosen.clear();
                    chosen.extend(distance.iter().take(fallback).map(|(_, k)| *k));
                }
                let i = (y * w + x) * 3;
                for c in 0..3 {
                    values.clear();
                    values.extend(chosen.iter().map(|&k| self.frames[k].0[i + c]));
                    let mid = values.len() / 2;
                    let (_, m, _) = values.select_nth_unstable(mid);
                    out[i + c] = *m;
                }
            }
        }
        Ok(Background { image: RgbPixels { width: w, height: h, data: out }, frames: n, uncovered })
    }
}

/// How far pixel `(x, y)` lies outside `b`, in units of the box's larger side (0 inside;
/// infinite without a box).
fn relative_distance(x: usize, y: usize, b: Option<PixelBox>) -> f64 {
    let Some([x0, y0, x1, y1]) = b else { return f64::INFINITY };
    let dx = x0.saturating_sub(x).max(x.saturating_sub(x1)) as f64;
    let dy = y0.saturating_sub(y).max(y.saturating_sub(y1)) as f64;
    let side = (x1.saturating_sub(x0)).max(y1.saturating_sub(y0)).max(1) as f64;
    (dx * dx + dy * dy).sqrt() / side
}

/// Settings of the hand mask and region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandSegmentParams {
    /// Least sum of absolute channel differences from the background. Default 40: sensor
    /// noise (±3 per channel) and JPEG stay well below, shaded skin over wood well above.
    pub min_difference: u32,
    pub skin: SkinRule,
    /// Dilation, smallest region, largest skin share (as the skin-only pipeline's).
    pub segment: SegmentParams,
    /// The crop: the hand box grown by this share of its larger side on every side.
    /// Default 0.25 (the tracker's box is only as good as its calibration).
    pub crop_margin: f64,
}

impl Default for HandSegmentParams {
    fn default() -> Self {
        HandSegmentParams {
            min_difference: 40,
            skin: SkinRule::default(),
            segment: SegmentParams::default(),
            crop_margin: 0.25,
        }
    }
}

/// Pixels that differ from the background and look like skin.
pub fn hand_mask(
    frame: &RgbPixels,
    background: &Background,
    p: &HandSegmentParams,
) -> Result<Mask, PostureError> {
    frame.validate()?;
    let bg = &background.image;
    if (frame.width, frame.height) != (bg.width, bg.height) {
        return Err(PostureError::InvalidParam(format!(
            "frame {}x{} against a {}x{} background",
            frame.width, frame.height, bg.width, bg.height
        )));
    }
    let data = frame
        .data
        .chunks_exact(3)
        .zip(bg.data.chunks_exact(3))
        .map(|(f, b)| {
            let d: u32 = (0..3).map(|c| u32::from(f[c].abs_diff(b[c]))).sum();
            d >= p.min_difference && p.skin.is_skin([f[0], f[1], f[2]])
        })
        .collect();
    Ok(Mask { width: frame.width, height: frame.height, data })
}

/// `b` grown by `margin` of its larger side on every side, clipped to the image.
pub fn grow_box(b: PixelBox, margin: f64, width: usize, height: usize) -> PixelBox {
    let side = (b[2].saturating_sub(b[0])).max(b[3].saturating_sub(b[1])) as f64;
    let m = (side * margin.max(0.0)).round() as usize;
    [
        b[0].saturating_sub(m),
        b[1].saturating_sub(m),
        (b[2] + m).min(width.saturating_sub(1)),
        (b[3] + m).min(height.saturating_sub(1)),
    ]
}

/// The hand region of `mask` where `guide` says the hand is: everything outside the grown
/// box is dropped (the crop), then of the dilated connected regions the one with most
/// pixels inside `guide` itself is taken. Without a guide: the largest region, as the
/// skin-only pipeline does.
pub fn guided_region(
    mask: &Mask,
    guide: Option<PixelBox>,
    p: &HandSegmentParams,
) -> Result<HandRegion, PostureError> {
    mask.validate()?;
    let Some(g) = guide else {
        return super::skin::region_from_mask(mask.clone(), &p.segment);
    };
    let (w, h) = (mask.width, mask.height);
    if g[0] > g[2] || g[1] > g[3] || g[2] >= w || g[3] >= h {
        return Err(PostureError::InvalidParam(format!("hand box {g:?} outside the {w}x{h} image")));
    }
    let crop = grow_box(g, p.crop_margin, w, h);
    let mut cropped = Mask::new(w, h);
    let mut count = 0;
    for y in crop[1]..=crop[3] {
        for x in crop[0]..=crop[2] {
            let v = mask.data[y * w + x];
            cropped.data[y * w + x] = v;
            count += usize::from(v);
        }
    }
    if count == 0 {
        return Err(PostureError::NoSkin);
    }
    let dilated = dilate3x3(&cropped, p.segment.dilate_iterations);
    let (labels, sizes) = label_components(&dilated, Connectivity::Eight);
    let mut inside = vec![0usize; sizes.len() + 1];
    for y in g[1]..=g[3] {
        for x in g[0]..=g[2] {
            let l = labels[y * w + x] as usize;
            if l > 0 && l < inside.len() {
                inside[l] += 1;
            }
        }
    }
    let best = (1..inside.len()).max_by_key(|&l| (inside[l], sizes.get(l - 1).copied().unwrap_or(0)));
    let Some(best) = best.filter(|&l| inside[l] > 0) else { return Err(PostureError::NoSkin) };
    let region = Mask { width: w, height: h, data: labels.iter().map(|&l| l as usize == best).collect() };
    let pixels = region.count();
    let min = p.segment.min_region_pixels.max(1);
    if pixels < min {
        return Err(PostureError::TooSmall { pixels, min });
    }
    let bbox = region.bbox().ok_or(PostureError::NoSkin)?;
    let cut = region.crop(bbox.0, bbox.1, bbox.2, bbox.3);
    Ok(HandRegion { skin: mask.clone(), mask: cut, bbox, pixels })
}

#[cfg(test)]
mod tests {
    use super::*;

    const WOOD: [u8; 3] = [138, 112, 88];
    const SKIN: [u8; 3] = [204, 152, 122];

    fn scene(hand_at: Option<(usize, usize)>) -> RgbPixels {
        let mut img = RgbPixels::filled(80, 60, WOOD);
        for y in 0..20 {
            for x in 0..80 {
                img.put(x, y, [112, 118, 128]);
            }
        }
        if let Some((hx, hy)) = hand_at {
            for y in hy..hy + 12 {
                for x in hx..hx + 16 {
                    img.put(x, y, SKIN);
                }
            }
        }
        img
    }

    #[test]
    fn the_rule_takes_skin_and_wood_but_not_wall_or_cloth() {
        let rule = SkinRule::default();
        assert!(rule.is_skin(SKIN) && rule.is_skin([167, 125, 100]));
        assert!(rule.is_skin(WOOD), "wood looks like skin: why the background is needed");
        assert!(!rule.is_skin([112, 118, 128]) && !rule.is_skin([52, 60, 84]) && !rule.is_skin([250; 3]));
    }

    #[test]
    fn the_background_leaves_out_the_hand_even_where_it_mostly_is() {
        // The hand sits at one spot in 7 of 10 frames: a plain median takes it for background.
        let exact = BackgroundParams { keep_out_margin: 0.0, ..BackgroundParams::default() };
        let mut b = BackgroundBuilder::new(80, 60, exact);
        for k in 0..10 {
            let at = if k < 7 { Some((30, 30)) } else { None };
            let hand = at.map(|(x, y)| [x - 2, y - 2, x + 18, y + 14]);
            b.add(&scene(at), hand).unwrap();
        }
        let bg = b.build().unwrap();
        assert_eq!(bg.uncovered, 0);
        assert_eq!(bg.image, scene(None));
        let frame = scene(Some((30, 30)));
        let mask = hand_mask(&frame, &bg, &HandSegmentParams::default()).unwrap();
        assert_eq!(mask.count(), 16 * 12);
        let r = guided_region(&mask, Some([28, 28, 48, 44]), &HandSegmentParams::default()).unwrap();
        assert_eq!(r.bbox, (29, 29, 46, 42));
        // Without the keep-out boxes the median is the hand and the mask is empty.
        let mut plain = BackgroundBuilder::new(80, 60, BackgroundParams::default());
        for k in 0..10 {
            plain.add(&scene((k < 7).then_some((30, 30))), None).unwrap();
        }
        let bad = plain.build().unwrap();
        assert_eq!(hand_mask(&frame, &bad, &HandSegmentParams::default()).unwrap().count(), 0);
        assert!(b.add(&RgbPixels::filled(4, 4, WOOD), None).is_err());
    }

    #[test]
    fn the_guide_picks_the_region_where_the_hand_is() {
        let mut mask = Mask::new(80, 60);
        // A large skin-like patch (a table edge) and the smaller hand.
        for y in 40..60 {
            for x in 0..40 {
                mask.set(x, y, true);
            }
        }
        for y in 10..22 {
            for x in 55..70 {
                mask.set(x, y, true);
            }
        }
        let p = HandSegmentParams::default();
        let largest = guided_region(&mask, None, &p).unwrap();
        assert_eq!(largest.bbox.0, 0);
        let guided = guided_region(&mask, Some([54, 9, 71, 23]), &p).unwrap();
        assert_eq!(guided.bbox, (54, 9, 70, 22));
        assert!(matches!(guided_region(&mask, Some([75, 0, 79, 3]), &p), Err(PostureError::NoSkin)));
        assert!(guided_region(&mask, Some([70, 0, 90, 3]), &p).is_err());
    }
}
