//! Software rasterisation for the emulated camera: a vignetted background, sensor
//! noise, anti-aliased discs and rounded convex blobs, all on packed RGB.
//!
//! Shapes are anti-aliased by pixel coverage (`clamp(r + ½ − d, 0, 1)` for distance `d`
//! from the pixel centre to the shape), which keeps a disc's intensity-weighted centroid
//! on its true sub-pixel centre; the marker tests rely on that. Pixel centres are at
//! integer coordinates, as in the pinhole model.

/// A tiny xorshift64* generator for sensor noise: deterministic, fast, not cryptographic.
#[derive(Clone, Debug)]
pub(crate) struct NoiseRng(u64);

impl NoiseRng {
    pub(crate) fn new(seed: u64) -> Self {
        // SplitMix64 step so that small seeds still give a well-mixed non-zero state.
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        NoiseRng((z ^ (z >> 31)) | 1)
    }

    #[inline]
    pub(crate) fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A lab scene without the subject: a grey wall above a wooden table edge at 42 % of
/// the height, a faint grain on the table, and lens vignetting (−35 % in the corners).
/// Channel values stay below ~150 so a white marker is always the brightest thing.
pub(crate) fn synthetic_background(width: usize, height: usize) -> Vec<u8> {
    let mut img = vec![0u8; width * height * 3];
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let r_max2 = (cx * cx + cy * cy).max(1.0);
    let horizon = 0.42 * height as f64;
    let wall = [112.0, 118.0, 128.0];
    let table = [138.0, 112.0, 88.0];
    for (y, row) in img.chunks_exact_mut(width * 3).enumerate() {
        let yf = y as f64;
        let t = smoothstep(horizon - 6.0, horizon + 6.0, yf);
        let wall_shade = 1.0 - 0.12 * (yf / horizon.max(1.0));
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let xf = x as f64;
            let grain = 1.0 + 0.05 * (0.045 * xf + 2.5 * (0.013 * yf).sin() + 0.7 * (0.11 * yf).sin()).sin();
            let r2 = ((xf - cx).powi(2) + (yf - cy).powi(2)) / r_max2;
            let vignette = 1.0 - 0.35 * r2;
            for c in 0..3 {
                let v = wall[c] * wall_shade * (1.0 - t) + table[c] * grain * t;
                px[c] = (v * vignette).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    img
}

/// `dst = src + noise`, the same zero-mean uniform noise of ±`amplitude` on all three
/// channels of a pixel (luma noise, as in a real sensor after demosaicing).
pub(crate) fn copy_with_noise(dst: &mut [u8], src: &[u8], amplitude: u8, rng: &mut NoiseRng) {
    if amplitude == 0 || dst.len() != src.len() {
        let n = dst.len().min(src.len());
        dst[..n].copy_from_slice(&src[..n]);
        return;
    }
    let span = 2 * u32::from(amplitude) + 1;
    let amp = i32::from(amplitude);
    let mut bits = 0u64;
    let mut left = 0u32;
    for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(3)) {
        if left == 0 {
            bits = rng.next_u64();
            left = 8;
        }
        let byte = (bits & 0xFF) as u32;
        bits >>= 8;
        left -= 1;
        let n = ((byte * span) >> 8) as i32 - amp;
        for c in 0..3 {
            d[c] = (i32::from(s[c]) + n).clamp(0, 255) as u8;
        }
    }
}

/// Inclusive pixel range covering `[lo, hi]`, clipped to `0..n`; `None` if empty.
fn span(lo: f64, hi: f64, n: usize) -> Option<(usize, usize)> {
    if n == 0 || !lo.is_finite() || !hi.is_finite() {
        return None;
    }
    let a = lo.floor().max(0.0);
    let b = hi.ceil().min(n as f64 - 1.0);
    (a <= b).then_some((a as usize, b as usize))
}

#[inline]
fn blend(px: &mut [u8], colour: [u8; 3], coverage: f64) {
    for c in 0..3 {
        let v = f64::from(px[c]) + (f64::from(colour[c]) - f64::from(px[c])) * coverage;
        px[c] = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Fills an anti-aliased disc.
pub(crate) fn fill_disc(
    img: &mut [u8],
    width: usize,
    height: usize,
    centre: [f64; 2],
    radius: f64,
    colour: [u8; 3],
) {
    if radius.is_nan() || radius <= 0.0 || img.len() != width * height * 3 {
        return;
    }
    let reach = radius + 1.0;
    let (Some((x0, x1)), Some((y0, y1))) = (
        span(centre[0] - reach, centre[0] + reach, width),
        span(centre[1] - reach, centre[1] + reach, height),
    ) else {
        return;
    };
    for y in y0..=y1 {
        let dy = y as f64 - centre[1];
        let row = &mut img[y * width * 3..(y + 1) * width * 3];
        for x in x0..=x1 {
            let dx = x as f64 - centre[0];
            let cov = (radius + 0.5 - (dx * dx + dy * dy).sqrt()).clamp(0.0, 1.0);
            if cov > 0.0 {
                blend(&mut row[x * 3..x * 3 + 3], colour, cov);
            }
        }
    }
}

fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull (Andrew's monotone chain), counter-clockwise in a y-up sense.
pub(crate) fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> =
        points.iter().copied().filter(|p| p[0].is_finite() && p[1].is_finite()).collect();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    fn push(chain: &mut Vec<[f64; 2]>, p: [f64; 2]) {
        while chain.len() >= 2 && cross2(chain[chain.len() - 2], chain[chain.len() - 1], p) <= 0.0 {
            chain.pop();
        }
        chain.push(p);
    }
    let mut lower = Vec::with_capacity(pts.len());
    for &p in &pts {
        push(&mut lower, p);
    }
    let mut upper = Vec::with_capacity(pts.len());
    for &p in pts.iter().rev() {
        push(&mut upper, p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

/// Fills the convex hull of `points` grown by `radius` pixels (a rounded blob),
/// anti-aliased. One or two points give a disc or a capsule.
pub(crate) fn fill_rounded_hull(
    img: &mut [u8],
    width: usize,
    height: usize,
    points: &[[f64; 2]],
    radius: f64,
    colour: [u8; 3],
) {
    let hull = convex_hull(points);
    if hull.is_empty() || radius.is_nan() || radius < 0.0 || img.len() != width * height * 3 {
        return;
    }
    let reach = radius + 1.0;
    let min_x = hull.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) - reach;
    let max_x = hull.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) + reach;
    let min_y = hull.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min) - reach;
    let max_y = hull.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max) + reach;
    let (Some((x0, x1)), Some((y0, y1))) = (span(min_x, max_x, width), span(min_y, max_y, height)) else {
        return;
    };
    let n = hull.len();
    for y in y0..=y1 {
        let row = &mut img[y * width * 3..(y + 1) * width * 3];
        for x in x0..=x1 {
            let p = [x as f64, y as f64];
            let inside = n >= 3 && (0..n).all(|i| cross2(hull[i], hull[(i + 1) % n], p) >= 0.0);
            let d = if inside {
                0.0
            } else if n == 1 {
                segment_distance(p, hull[0], hull[0])
            } else {
                (0..n).map(|i| segment_distance(p, hull[i], hull[(i + 1) % n])).fold(f64::INFINITY, f64::min)
            };
            let cov = (radius + 0.5 - d).clamp(0.0, 1.0);
            if cov > 0.0 {
                blend(&mut row[x * 3..x * 3 + 3], colour, cov);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn centroid(img: &[u8], width: usize, threshold: u8) -> Option<[f64; 2]> {
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for (i, px) in img.chunks_exact(3).enumerate() {
            if px[0] > threshold {
                let w = f64::from(px[0] - threshold);
                sx += w * (i % width) as f64;
                sy += w * (i / width) as f64;
                sw += w;
            }
        }
        (sw > 0.0).then(|| [sx / sw, sy / sw])
    }

    #[test]
    fn disc_centroid_is_subpixel_exact() {
        let (w, h) = (64, 48);
        for centre in [[20.3, 17.8], [31.5, 24.25], [40.9, 30.1]] {
            let mut img = vec![100u8; w * h * 3];
            fill_disc(&mut img, w, h, centre, 6.0, [250, 250, 250]);
            let c = centroid(&img, w, 100).unwrap();
            assert!(
                (c[0] - centre[0]).abs() < 0.02 && (c[1] - centre[1]).abs() < 0.02,
                "{c:?} vs {centre:?}"
            );
        }
        // Off-image and degenerate shapes draw nothing and do not panic.
        let mut img = vec![0u8; w * h * 3];
        fill_disc(&mut img, w, h, [-50.0, 10.0], 5.0, [255; 3]);
        fill_disc(&mut img, w, h, [f64::NAN, 10.0], 5.0, [255; 3]);
        fill_rounded_hull(&mut img, w, h, &[], 3.0, [255; 3]);
        assert!(img.iter().all(|&v| v == 0));
    }

    #[test]
    fn hull_and_blob() {
        let pts = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [5.0, 5.0], [5.0, 5.0]];
        let hull = convex_hull(&pts);
        assert_eq!(hull.len(), 4);
        let (w, h) = (40, 40);
        let mut img = vec![0u8; w * h * 3];
        let shifted: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] + 10.0, p[1] + 10.0]).collect();
        fill_rounded_hull(&mut img, w, h, &shifted, 3.0, [200, 150, 120]);
        let at = |x: usize, y: usize| img[(y * w + x) * 3];
        assert_eq!(at(15, 15), 200, "inside");
        assert_eq!(at(8, 15), 200, "within the rounded margin");
        assert_eq!(at(3, 3), 0, "outside");
        // Two points make a capsule.
        let mut img2 = vec![0u8; w * h * 3];
        fill_rounded_hull(&mut img2, w, h, &[[5.0, 20.0], [35.0, 20.0]], 2.0, [255; 3]);
        assert_eq!(img2[(20 * w + 20) * 3], 255);
        assert_eq!(img2[(10 * w + 20) * 3], 0);
    }

    #[test]
    fn noise_is_bounded_and_background_darker_than_marker() {
        let (w, h) = (64, 48);
        let bg = synthetic_background(w, h);
        assert!(bg.iter().all(|&v| v < 160), "max {:?}", bg.iter().max());
        let mut out = vec![0u8; bg.len()];
        let mut rng = NoiseRng::new(3);
        copy_with_noise(&mut out, &bg, 4, &mut rng);
        let diffs: Vec<i32> = out.iter().zip(&bg).map(|(a, b)| i32::from(*a) - i32::from(*b)).collect();
        assert!(diffs.iter().all(|d| d.abs() <= 4));
        let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
        assert!(mean.abs() < 0.5, "mean {mean}");
        assert!(diffs.iter().any(|&d| d != 0));
    }
}
