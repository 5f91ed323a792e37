//! Drawing (pure: returns RGB buffers): a frame with its skin-mask overlay, hand box, contour,
//! orientation axis and a legend bar with the class, probability and orientation, so a user can
//! see why a frame was classified as it was. Text uses a built-in 5×7 bitmap font (upper-case
//! letters, digits, `% . : - _ ( ) /` and space; lower case is drawn as upper case).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::classify::FrameResult;
use super::image::{Mask, RgbImage};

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
        _ => [0; 7],
    }
}

/// Draws `text` with its top-left corner at `(x, y)`; returns the x after the text.
pub fn draw_text(img: &mut RgbImage, x: usize, y: usize, text: &str, colour: [u8; 3], scale: usize) -> usize {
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
pub fn draw_line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], colour: [u8; 3]) {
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
pub fn tint_mask(img: &mut RgbImage, mask: &Mask, tint: [u8; 3], alpha: f64) {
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
pub fn draw_polygon(img: &mut RgbImage, pts: &[[f64; 2]], colour: [u8; 3]) {
    for k in 0..pts.len() {
        draw_line(img, pts[k], pts[(k + 1) % pts.len()], colour);
    }
}

/// The explanatory overlay of a classified frame: a copy of `frame` with a legend bar on top.
pub fn draw_frame_result(frame: &RgbImage, r: &FrameResult, style: &DrawStyle) -> RgbImage {
    let s = style.text_scale.max(1);
    let bar = 10 * s + 4;
    let mut out = RgbImage::filled(frame.width, frame.height + bar, style.legend_bg);
    out.data[bar * frame.width * 3..].copy_from_slice(&frame.data);
    let mut body = RgbImage { width: frame.width, height: frame.height, data: frame.data.clone() };
    tint_mask(&mut body, &r.region.skin, style.skin_tint, style.skin_alpha);
    let (x0, y0, x1, y1) = r.region.bbox;
    let (fx0, fy0, fx1, fy1) = (x0 as f64, y0 as f64, x1 as f64, y1 as f64);
    draw_polygon(&mut body, &[[fx0, fy0], [fx1, fy0], [fx1, fy1], [fx0, fy1]], style.bbox);
    draw_polygon(&mut body, &r.contour, style.contour);
    let o = &r.prediction.orientation;
    let len = 2.0 * o.eigenvalues[0].max(0.0).sqrt() + 10.0;
    let (cx, cy) = (o.centroid[0], o.centroid[1]);
    draw_line(
        &mut body,
        [cx - o.axis[0] * len, cy - o.axis[1] * len],
        [cx + o.axis[0] * len, cy + o.axis[1] * len],
        style.axis,
    );
    out.data[bar * frame.width * 3..].copy_from_slice(&body.data);
    let p = &r.prediction;
    let prob = p.probabilities.get(p.class).copied().unwrap_or(0.0);
    let text = format!(
        "{} {:.0}% ORIENT {:.0} BIN {}",
        p.class_name,
        100.0 * prob,
        p.orientation.angle_deg,
        p.orientation_bin
    );
    draw_text(&mut out, 3, 2, &text, style.legend_fg, s);
    out
}

/// A binary mask as a black/white RGB image with an optional contour drawn in `colour`.
pub fn mask_to_rgb(mask: &Mask, contour: Option<(&[[f64; 2]], [u8; 3])>) -> RgbImage {
    let mut img = RgbImage::filled(mask.width, mask.height, [0, 0, 0]);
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
        let mut img = RgbImage::filled(20, 10, [0, 0, 0]);
        let end = draw_text(&mut img, 0, 0, "A1%", [255, 255, 255], 1);
        assert_eq!(end, 18);
        assert!(img.data.contains(&255));
        draw_line(&mut img, [-50.0, -50.0], [100.0, 100.0], [1, 2, 3]);
        let m = Mask::new(20, 10);
        tint_mask(&mut img, &m, [9, 9, 9], 0.5);
        assert_eq!(img.data.len(), 600);
    }
}
