//! Drawing (pure: returns RGB buffers): a frame with its skin-mask overlay, hand box, contour,
//! orientation axis and a legend bar with the class, probability and orientation, so a user can
//! see why a frame was classified as it was. Text uses a built-in 5×7 bitmap font (upper-case
//! letters, digits, `% . , : - _ = ( ) / \\` and space; lower case is drawn as upper case).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::classify::FrameResult;
use super::image::{Mask, RgbPixels};

/// Colours and sizes of the overlay.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawStyle {
    pub skin_tint: [u8; 3],
    /// Blend weight of the tint on skin pixels, 0–1. Default 0.45.
    pub skin_alpha: f64,
    pub contour: [u8; 3],
    pub axis: [u8; 3],
    pub bbox: [u8; 3],
    pub legend_bg: [u8; 3],
    pub legend_fg: [u8; 3],
    /// Font scale (pixels per font dot). Default 2.
    pub text_scale: usize,
}

impl Default for DrawStyle {
    fn default() -> Self {
        Self {
            skin_tint: [255, 0, 255],
            skin_alpha: 0.45,
            contour: [0, 255, 0],
            axis: [255, 255, 0],
            bbox: [0, 160, 255],
            legend_bg: [20, 20, 20],
            legend_fg: [255, 255, 255],
            text_scale: 2,
        }
    }
}

fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '\\' => [0, 0x10, 0x08, 0x04, 0x02, 0x01, 0],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        _ => [0; 7],
    }
}

/// Draws `text` with its top-left corner at `(x, y)`; returns the x after the text.
pub fn draw_text(
    img: &mut RgbPixels,
    x: usize,
    y: usize,
    text: &str,
    colour: [u8; 3],
    scale: usize,
) -> usize {
    let s = scale.max(1);
    let mut cx = x;
    for ch in text.chars() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    for dy in 0..s {
                        for dx in 0..s {
                            let (px, py) = (cx + col * s + dx, y + row * s + dy);
                            if px < img.width && py < img.height {
                                img.put(px, py, colour);
                            }
                        }
                    }
                }
            }
        }
        cx += 6 * s;
    }
    cx
}

/// Bresenham line (clipped).
pub fn draw_line(img: &mut RgbPixels, a: [f64; 2], b: [f64; 2], colour: [u8; 3]) {
    let (mut x0, mut y0) = (a[0].round() as i64, a[1].round() as i64);
    let (x1, y1) = (b[0].round() as i64, b[1].round() as i64);
    let dx = (x1 - x0).abs();
    let dy = -(y1 - y0).abs();
    let sx = if x0 < x1 { 1 } else { -1 };
    let sy = if y0 < y1 { 1 } else { -1 };
    let mut err = dx + dy;
    let limit = 4 * (img.width + img.height) as i64 + dx - dy;
    for _ in 0..=limit {
        if x0 >= 0 && y0 >= 0 && (x0 as usize) < img.width && (y0 as usize) < img.height {
            img.put(x0 as usize, y0 as usize, colour);
        }
        if x0 == x1 && y0 == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x0 += sx;
        }
        if e2 <= dx {
            err += dx;
            y0 += sy;
        }
    }
}

/// Tints the pixels of `mask` (same size as `img`).
pub fn tint_mask(img: &mut RgbPixels, mask: &Mask, tint: [u8; 3], alpha: f64) {
    if mask.width != img.width || mask.height != img.height {
        return;
    }
    let a = alpha.clamp(0.0, 1.0);
    for (i, &m) in mask.data.iter().enumerate() {
        if m {
            for c in 0..3 {
                let v = img.data[3 * i + c] as f64 * (1.0 - a) + tint[c] as f64 * a;
                img.data[3 * i + c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Draws a closed polyline.
pub fn draw_polygon(img: &mut RgbPixels, pts: &[[f64; 2]], colour: [u8; 3]) {
    for k in 0..pts.len() {
        draw_line(img, pts[k], pts[(k + 1) % pts.len()], colour);
    }
}

/// The explanatory overlay of a classified frame: a copy of `frame` with a legend bar on top.
pub fn draw_frame_result(frame: &RgbPixels, r: &FrameResult, style: &DrawStyle) -> RgbPixels {
    draw_explained(frame, Ok(r), None, style)
}

/// Frames narrower than this are enlarged (by a whole factor) before drawing, so the legend
/// fits and the contour is visible on 100×100 photos.
const MIN_DRAW_WIDTH: usize = 400;

/// The one overlay of a frame, shared by `recognize posture --overlay-dir` and `eval posture
/// --overlay-dir`: the skin mask tinted, the hand box, the chosen region's contour, the
/// orientation axis, and a legend bar with the predicted class, its probability and orientation;
/// with `truth` a second line with the true class (green when right, red when wrong); with
/// `Err(why)` (no hand) the frame and the reason. Narrow frames are enlarged first.
pub fn draw_explained(
    frame: &RgbPixels,
    result: Result<&FrameResult, &str>,
    truth: Option<&str>,
    style: &DrawStyle,
) -> RgbPixels {
    let s = style.text_scale.max(1);
    let k = MIN_DRAW_WIDTH.checked_div(frame.width).unwrap_or(1).max(1);
    let lines = if truth.is_some() { 2 } else { 1 };
    let bar = lines * (10 * s) + 4;
    let (w, h) = (frame.width * k, frame.height * k);
    let mut body = enlarge(frame, k);
    let scale_pt = |p: [f64; 2]| [(p[0] + 0.5) * k as f64 - 0.5, (p[1] + 0.5) * k as f64 - 0.5];
    if let Ok(r) = result {
        tint_mask(&mut body, &enlarge_mask(&r.region.skin, k), style.skin_tint, style.skin_alpha);
        let (x0, y0, x1, y1) = r.region.bbox;
        let (a, b) = (scale_pt([x0 as f64, y0 as f64]), scale_pt([x1 as f64, y1 as f64]));
        draw_polygon(&mut body, &[a, [b[0], a[1]], b, [a[0], b[1]]], style.bbox);
        let contour: Vec<[f64; 2]> = r.contour.iter().map(|&p| scale_pt(p)).collect();
        draw_polygon(&mut body, &contour, style.contour);
        let o = &r.prediction.orientation;
        let len = 2.0 * o.eigenvalues[0].max(0.0).sqrt() + 10.0;
        let (cx, cy) = (o.centroid[0], o.centroid[1]);
        draw_line(
            &mut body,
            scale_pt([cx - o.axis[0] * len, cy - o.axis[1] * len]),
            scale_pt([cx + o.axis[0] * len, cy + o.axis[1] * len]),
            style.axis,
        );
    }
    let mut out = RgbPixels::filled(w, h + bar, style.legend_bg);
    out.data[bar * w * 3..].copy_from_slice(&body.data);
    let first = match result {
        Ok(r) => {
            let p = &r.prediction;
            let prob = p.probabilities.get(p.class).copied().unwrap_or(0.0);
            format!(
                "{}{} {:.0}% ORIENT {:.0} BIN {}",
                if truth.is_some() { "PRED " } else { "" },
                p.class_name,
                100.0 * prob,
                p.orientation.angle_deg,
                p.orientation_bin
            )
        }
        Err(why) => format!("NO HAND: {why}"),
    };
    draw_text(&mut out, 3, 2, &first, style.legend_fg, s);
    if let Some(t) = truth {
        let right = result.is_ok_and(|r| r.prediction.class_name == t);
        let colour = if right { [80, 230, 80] } else { [255, 80, 80] };
        draw_text(&mut out, 3, 2 + 10 * s, &format!("TRUE {t}"), colour, s);
    }
    out
}

/// Nearest-neighbour enlargement by a whole factor.
fn enlarge(img: &RgbPixels, k: usize) -> RgbPixels {
    if k <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width * k, img.height * k);
    let mut out = RgbPixels::filled(w, h, [0, 0, 0]);
    for y in 0..h {
        for x in 0..w {
            out.put(x, y, img.get(x / k, y / k));
        }
    }
    out
}

fn enlarge_mask(m: &Mask, k: usize) -> Mask {
    if k <= 1 {
        return m.clone();
    }
    let mut out = Mask::new(m.width * k, m.height * k);
    for y in 0..out.height {
        for x in 0..out.width {
            out.set(x, y, m.get(x / k, y / k));
        }
    }
    out
}

/// A confusion matrix as an image: `confusion[true][predicted]`, each cell shaded by its share
/// of the row (white → blue), with its count; rows and columns labelled with the class names
/// (their first 6 characters), the diagonal framed in green.
pub fn draw_confusion(class_names: &[String], confusion: &[Vec<usize>], style: &DrawStyle) -> RgbPixels {
    let s = style.text_scale.max(1);
    let n = class_names.len().min(confusion.len()).max(1);
    let max = confusion.iter().flatten().copied().max().unwrap_or(0);
    let digits = max.to_string().len().max(2);
    let cell = (digits * 6 * s + 8).max(10 * s + 8);
    let label_chars = class_names.iter().map(|c| c.chars().count().min(6)).max().unwrap_or(1).max(4);
    let left = label_chars * 6 * s + 8;
    let top = 2 * (10 * s) + 8;
    let (w, h) = (left + n * cell + 4, top + n * cell + 4);
    let mut out = RgbPixels::filled(w, h, [255, 255, 255]);
    let dark = [20, 20, 20];
    draw_text(&mut out, 3, 2, "TRUE \\ PRED", dark, s);
    let short = |c: &String| c.chars().take(6).collect::<String>();
    for (j, c) in class_names.iter().take(n).enumerate() {
        draw_text(&mut out, left + j * cell + 3, 2 + 10 * s + 2, &short(c), dark, s);
    }
    for i in 0..n {
        let y0 = top + i * cell;
        draw_text(&mut out, 3, y0 + (cell - 7 * s) / 2, &short(&class_names[i]), dark, s);
        let row = confusion.get(i).map(|r| &r[..]).unwrap_or(&[]);
        let total = row.iter().sum::<usize>().max(1) as f64;
        for j in 0..n {
            let v = row.get(j).copied().unwrap_or(0);
            let share = v as f64 / total;
            let fill = [(255.0 * (1.0 - 0.85 * share)) as u8, (255.0 * (1.0 - 0.6 * share)) as u8, 255];
            let x0 = left + j * cell;
            for y in y0 + 1..y0 + cell {
                for x in x0 + 1..x0 + cell {
                    out.put(x, y, fill);
                }
            }
            let frame = if i == j { [0, 170, 0] } else { [160, 160, 160] };
            let (a, b) = ([x0 as f64, y0 as f64], [(x0 + cell) as f64, (y0 + cell) as f64]);
            draw_polygon(&mut out, &[a, [b[0], a[1]], b, [a[0], b[1]]], frame);
            let text = v.to_string();
            let tc = if share > 0.55 { [255, 255, 255] } else { dark };
            let tw = text.len() * 6 * s;
            draw_text(&mut out, x0 + (cell - tw) / 2 + 1, y0 + (cell - 7 * s) / 2, &text, tc, s);
        }
    }
    out
}

/// A binary mask as a black/white RGB image with an optional contour drawn in `colour`.
pub fn mask_to_rgb(mask: &Mask, contour: Option<(&[[f64; 2]], [u8; 3])>) -> RgbPixels {
    let mut img = RgbPixels::filled(mask.width, mask.height, [0, 0, 0]);
    for (i, &m) in mask.data.iter().enumerate() {
        if m {
            img.data[3 * i..3 * i + 3].copy_from_slice(&[255, 255, 255]);
        }
    }
    if let Some((pts, c)) = contour {
        draw_polygon(&mut img, pts, c);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_and_lines_stay_inside() {
        let mut img = RgbPixels::filled(20, 10, [0, 0, 0]);
        let end = draw_text(&mut img, 0, 0, "A1%", [255, 255, 255], 1);
        assert_eq!(end, 18);
        assert!(img.data.contains(&255));
        draw_line(&mut img, [-50.0, -50.0], [100.0, 100.0], [1, 2, 3]);
        let m = Mask::new(20, 10);
        tint_mask(&mut img, &m, [9, 9, 9], 0.5);
        assert_eq!(img.data.len(), 600);
    }

    #[test]
    fn failed_frames_are_enlarged_and_say_why() {
        let frame = RgbPixels::filled(100, 50, [10, 10, 10]);
        let out = draw_explained(&frame, Err("no skin"), Some("five"), &DrawStyle::default());
        // enlarged 4× (400 px wide), two legend lines of 20 px + 4
        assert_eq!((out.width, out.height), (400, 200 + 44));
        // the second line says the truth in red (the frame was not classified)
        assert!(out.data.chunks_exact(3).any(|p| p == [255, 80, 80]));
        assert!(!out.data.chunks_exact(3).any(|p| p == [80, 230, 80]));
    }

    #[test]
    fn confusion_cells_follow_the_counts() {
        let names = vec!["zero".to_string(), "five".to_string()];
        let img = draw_confusion(&names, &[vec![9, 1], vec![0, 10]], &DrawStyle::default());
        assert!(img.width > 2 * 10 && img.height > 2 * 10);
        // a full row is the darkest blue, an empty cell stays white inside its frame
        let darkest = [(255.0 * 0.15) as u8, (255.0 * 0.4) as u8, 255];
        assert!(img.data.chunks_exact(3).any(|p| p == darkest));
    }
}
