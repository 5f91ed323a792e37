//! Outer contour of a binary shape, sampled the way the authors' IDSC code does it.
//!
//! Steps (each one observed in the reference, see `shared/data/idsc-reference/README.md`):
//! 1. keep the largest 4-connected blob (the iso-line below separates diagonal neighbours, so
//!    4-connectivity is the consistent choice) and pad it with `padding` background pixels;
//! 2. trace the iso-line at `iso_level` by marching squares with linear interpolation (a crossing
//!    between a background and a foreground pixel lies `iso_level` of the way towards the
//!    foreground pixel; saddle cells are split, as the cell centre 0.5 is below 0.8);
//! 3. keep the loop with the most vertices, orient it counter-clockwise in (column, row) terms
//!    (positive shoelace area with x = column, y = row — clockwise as seen on screen);
//! 4. start at the vertex with the smallest row (ties: smallest column);
//! 5. resample `n_points` at equal arc length along the open polyline (the closing segment from
//!    the last vertex back to the first is not part of the length `L`, as in the reference):
//!    sample `k` lies at arc length `k · L / n`, `k = 0 … n − 1` (so the last vertex itself is
//!    not a sample).
//!
//! Coordinates are 0-based `[x, y]` = `[column, row]` in the padded image (the reference's CSVs
//! are 1-based: subtract 1 to compare).

use serde::{Deserialize, Serialize};

use super::image::{largest_component, Connectivity, Mask};
use super::PostureError;

/// Parameters of contour extraction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContourParams {
    /// Iso-level of the traced line between background (0) and foreground (1). Default 0.8, the
    /// reference's value: rounded contour coordinates then fall on foreground pixels on straight edges.
    pub iso_level: f64,
    /// Background padding added on every side before tracing, so shapes touching the border get
    /// a closed contour. Default 5 px (reference).
    pub padding: usize,
    /// Number of resampled contour points. Default 100 (reference).
    pub n_points: usize,
    /// Minimum number of foreground pixels of the kept blob. Default 4: smaller blobs give a
    /// degenerate contour.
    pub min_pixels: usize,
}

impl Default for ContourParams {
    fn default() -> Self {
        Self { iso_level: 0.8, padding: 5, n_points: 100, min_pixels: 4 }
    }
}

/// A shape ready for IDSC: its padded single-blob mask and its sampled contour in that frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampledShape {
    /// Largest blob of the input, padded by `padding` on every side.
    pub mask: Mask,
    /// Sampled contour, `[x, y]` 0-based in `mask`'s frame.
    pub points: Vec<[f64; 2]>,
    /// Offset to add to a point to get coordinates of the input mask (`-padding`).
    pub offset: [f64; 2],
}

/// Traces all closed iso-lines of a mask (already padded so that nothing touches the border).
/// Each loop is returned without the repeated closing vertex.
pub fn iso_loops(mask: &Mask, level: f64) -> Vec<Vec<[f64; 2]>> {
    let (w, h) = (mask.width, mask.height);
    if w < 2 || h < 2 {
        return Vec::new();
    }
    let v = |x: usize, y: usize| if mask.data[y * w + x] { 1.0 } else { 0.0 };
    let n_h = h * (w - 1); // horizontal edges (x,y)-(x+1,y)
    let n_edges = n_h + (h - 1) * w; // + vertical edges (x,y)-(x,y+1)
    let h_edge = |x: usize, y: usize| y * (w - 1) + x;
    let v_edge = |x: usize, y: usize| n_h + y * w + x;
    const NONE: u32 = u32::MAX;
    let mut nb = vec![[NONE, NONE]; n_edges];
    let mut link = |a: usize, b: usize| {
        for (p, q) in [(a, b), (b, a)] {
            let slot = &mut nb[p];
            if slot[0] == NONE {
                slot[0] = q as u32;
            } else {
                slot[1] = q as u32;
            }
        }
    };
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let tl = mask.data[y * w + x];
            let tr = mask.data[y * w + x + 1];
            let br = mask.data[(y + 1) * w + x + 1];
            let bl = mask.data[(y + 1) * w + x];
            let code = u8::from(tl) | u8::from(tr) << 1 | u8::from(br) << 2 | u8::from(bl) << 3;
            let top = h_edge(x, y);
            let bottom = h_edge(x, y + 1);
            let left = v_edge(x, y);
            let right = v_edge(x + 1, y);
            match code {
                0 | 15 => {}
                1 | 14 => link(top, left),
                2 | 13 => link(top, right),
                4 | 11 => link(right, bottom),
                8 | 7 => link(bottom, left),
                3 | 12 => link(left, right),
                6 | 9 => link(top, bottom),
                5 => {
                    link(top, left);
                    link(right, bottom);
                }
                _ => {
                    // 10: TR and BL foreground, centre below the level: cut each corner off.
                    link(top, right);
                    link(bottom, left);
                }
            }
        }
    }
    let point = |e: usize| -> [f64; 2] {
        let (x0, y0, x1, y1) = if e < n_h {
            let (x, y) = (e % (w - 1), e / (w - 1));
            (x, y, x + 1, y)
        } else {
            let e = e - n_h;
            let (x, y) = (e % w, e / w);
            (x, y, x, y + 1)
        };
        let (a, b) = (v(x0, y0), v(x1, y1));
        let t = (level - a) / (b - a);
        [x0 as f64 + t * (x1 as f64 - x0 as f64), y0 as f64 + t * (y1 as f64 - y0 as f64)]
    };
    let mut seen = vec![false; n_edges];
    let mut loops = Vec::new();
    for start in 0..n_edges {
        if seen[start] || nb[start][0] == NONE {
            continue;
        }
        let mut lp = Vec::new();
        let mut prev = NONE as usize;
        let mut cur = start;
        loop {
            seen[cur] = true;
            lp.push(point(cur));
            let [a, b] = nb[cur];
            let next = if a as usize != prev { a as usize } else { b as usize };
            // an open chain cannot occur on a padded mask; stop safely if it does
            if next == NONE as usize || next >= n_edges {
                break;
            }
            prev = cur;
            cur = next;
            if cur == start || seen[cur] {
                break;
            }
        }
        loops.push(lp);
    }
    loops
}

/// Shoelace area with x = column, y = row (positive = counter-clockwise in those terms).
pub fn signed_area(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len();
    let mut s = 0.0;
    for i in 0..n {
        let [x0, y0] = pts[i];
        let [x1, y1] = pts[(i + 1) % n];
        s += x0 * y1 - x1 * y0;
    }
    0.5 * s
}

/// Resamples an open polyline of length `L` to `n` points at arc lengths `k·L/n`, `k = 0…n−1`.
pub fn resample_open(poly: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    if poly.is_empty() || n == 0 {
        return Vec::new();
    }
    let mut cum = Vec::with_capacity(poly.len());
    cum.push(0.0);
    for i in 1..poly.len() {
        let d = ((poly[i][0] - poly[i - 1][0]).powi(2) + (poly[i][1] - poly[i - 1][1]).powi(2)).sqrt();
        cum.push(cum[i - 1] + d);
    }
    let total = cum[cum.len() - 1];
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for k in 0..n {
        let s = total * k as f64 / n as f64;
        while seg + 2 < cum.len() && cum[seg + 1] < s {
            seg += 1;
        }
        if poly.len() == 1 {
            out.push(poly[0]);
            continue;
        }
        let len = cum[seg + 1] - cum[seg];
        let t = if len > 0.0 { ((s - cum[seg]) / len).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (poly[seg], poly[seg + 1]);
        out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    out
}

/// The longest outer iso-contour of the largest blob, oriented and started as the reference does
/// (not yet resampled). Coordinates are in the padded frame of the returned mask.
pub fn outer_contour(mask: &Mask, p: &ContourParams) -> Result<(Mask, Vec<[f64; 2]>), PostureError> {
    mask.validate()?;
    if !(p.iso_level > 0.0 && p.iso_level < 1.0) {
        return Err(PostureError::InvalidParam(format!("iso_level {} not in (0, 1)", p.iso_level)));
    }
    let blob = largest_component(mask, Connectivity::Four).ok_or(PostureError::EmptyMask)?;
    let count = blob.count();
    if count < p.min_pixels.max(1) {
        return Err(PostureError::TooSmall { pixels: count, min: p.min_pixels.max(1) });
    }
    let padded = blob.padded(p.padding.max(1));
    let loops = iso_loops(&padded, p.iso_level);
    let mut best = loops.into_iter().max_by_key(|l| l.len()).ok_or(PostureError::EmptyMask)?;
    // drop consecutive duplicates (cannot happen for 0 < level < 1, kept for safety)
    best.dedup_by(|a, b| a == b);
    if best.len() < 3 {
        return Err(PostureError::TooSmall { pixels: count, min: p.min_pixels.max(1) });
    }
    if signed_area(&best) < 0.0 {
        best.reverse();
    }
    let mut start = 0;
    for (i, q) in best.iter().enumerate() {
        let s = best[start];
        if q[1] < s[1] || (q[1] == s[1] && q[0] < s[0]) {
            start = i;
        }
    }
    best.rotate_left(start);
    Ok((padded, best))
}

/// Extracts and samples the contour of the largest blob of `mask`.
pub fn sample_shape(mask: &Mask, p: &ContourParams) -> Result<SampledShape, PostureError> {
    if p.n_points < 3 {
        return Err(PostureError::InvalidParam(format!("n_points {} < 3", p.n_points)));
    }
    let (padded, poly) = outer_contour(mask, p)?;
    let points = resample_open(&poly, p.n_points);
    let pad = p.padding.max(1) as f64;
    Ok(SampledShape { mask: padded, points, offset: [-pad, -pad] })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n: usize, x0: usize, y0: usize, s: usize) -> Mask {
        let mut m = Mask::new(n, n);
        for y in y0..y0 + s {
            for x in x0..x0 + s {
                m.set(x, y, true);
            }
        }
        m
    }

    #[test]
    fn square_contour_is_ccw_and_starts_top_left() {
        let m = square(20, 0, 0, 10); // touches the border: padding must close it
        let p = ContourParams { n_points: 40, ..Default::default() };
        let s = sample_shape(&m, &p).unwrap();
        assert_eq!(s.points.len(), 40);
        assert!(signed_area(&s.points) > 0.0);
        // start: smallest row, smallest column: (pad + 0, pad - 1 + 0.8)
        assert!((s.points[0][0] - 5.0).abs() < 1e-12 && (s.points[0][1] - 4.8).abs() < 1e-12);
        // all points within the padded square's iso-line box
        for q in &s.points {
            assert!(q[0] > 4.0 && q[0] < 15.0 && q[1] > 4.0 && q[1] < 15.0);
        }
    }

    #[test]
    fn degenerate_inputs_error() {
        let p = ContourParams::default();
        assert_eq!(sample_shape(&Mask::new(5, 5), &p), Err(PostureError::EmptyMask));
        let one = square(5, 2, 2, 1);
        assert!(matches!(sample_shape(&one, &p), Err(PostureError::TooSmall { .. })));
        let bad = Mask { width: 3, height: 3, data: vec![true; 4] };
        assert!(matches!(sample_shape(&bad, &p), Err(PostureError::BadDimensions { .. })));
        // full mask: padding gives it a contour
        assert!(sample_shape(&Mask { width: 6, height: 6, data: vec![true; 36] }, &p).is_ok());
    }
}
