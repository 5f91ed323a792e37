//! Drawn silhouettes: star-like polar shapes and schematic hands (a palm and capsule fingers).
//! Tests of the shape algorithms and of the posture pipeline build their inputs from these, so
//! they need no data set; they say nothing about accuracy on real hands.

use super::Mask;

/// A shape whose boundary in polar form about the image centre is
/// `r(θ) = radius · (1 + amplitude · cos(lobes · θ + phase))`.
pub fn polar(size: usize, radius: f64, amplitude: f64, lobes: u32, phase: f64) -> Mask {
    let c = (size as f64 - 1.0) / 2.0;
    let mut m = Mask::new(size, size);
    for y in 0..size {
        for x in 0..size {
            let (dx, dy) = (x as f64 - c, y as f64 - c);
            let r = radius * (1.0 + amplitude * (f64::from(lobes) * dy.atan2(dx) + phase).cos());
            m.data[y * size + x] = dx.hypot(dy) <= r;
        }
    }
    m
}

/// One finger of [`hand`]: its direction from the palm centre (degrees, 0 = +x, 90 = up the
/// image) and its length beyond the palm's edge, in palm radii (0 = folded in).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finger {
    pub angle_deg: f64,
    pub length: f64,
}

/// A schematic hand: a disc palm of `palm_radius` pixels centred in a `size`×`size` image, and
/// one capsule per finger, a third of the palm radius thick.
pub fn hand(size: usize, palm_radius: f64, fingers: &[Finger]) -> Mask {
    let c = (size as f64 - 1.0) / 2.0;
    let half_width = palm_radius / 3.0;
    let segments: Vec<([f64; 2], [f64; 2])> = fingers
        .iter()
        .filter(|f| f.length > 0.0)
        .map(|f| {
            let (s, co) = f.angle_deg.to_radians().sin_cos();
            let reach = palm_radius * (1.0 + f.length);
            ([c + co * palm_radius * 0.5, c - s * palm_radius * 0.5], [c + co * reach, c - s * reach])
        })
        .collect();
    let mut m = Mask::new(size, size);
    for y in 0..size {
        for x in 0..size {
            let p = [x as f64, y as f64];
            let inside = (p[0] - c).hypot(p[1] - c) <= palm_radius
                || segments.iter().any(|&(a, b)| distance_to_segment(p, a, b) <= half_width);
            m.data[y * size + x] = inside;
        }
    }
    m
}

/// An open hand (five fingers spread over `spread_deg` around `up_deg`, the thumb first and
/// shorter) or a fist (a larger palm with only the thumb's stub, where the thumb would be).
pub fn open_or_fist(size: usize, open: bool, up_deg: f64, spread_deg: f64) -> Mask {
    let palm = size as f64 / 7.0;
    if !open {
        return hand(size, palm * 1.25, &[Finger { angle_deg: up_deg - spread_deg / 2.0, length: 0.3 }]);
    }
    let fingers: Vec<Finger> = (0..5)
        .map(|k| Finger {
            angle_deg: up_deg - spread_deg / 2.0 + spread_deg * f64::from(k) / 4.0,
            length: if k == 0 { 0.9 } else { 1.4 },
        })
        .collect();
    hand(size, palm, &fingers)
}

/// Eleven shapes of different structure (smooth, lobed, convex, with long thin parts) for tests
/// that need "some shapes".
pub fn assorted(size: usize) -> Vec<Mask> {
    let r = size as f64 * 0.3;
    let mut out = vec![
        polar(size, r, 0.0, 1, 0.0),
        polar(size, r, 0.25, 3, 0.3),
        polar(size, r, 0.35, 5, 1.1),
        polar(size, r * 0.9, 0.15, 8, 0.0),
        polar(size, r, 0.45, 2, 0.7),
    ];
    for (open, up, spread) in [(true, 90.0, 100.0), (true, 30.0, 70.0), (false, 0.0, 0.0)] {
        out.push(open_or_fist(size, open, up, spread));
    }
    let pistol = [Finger { angle_deg: 90.0, length: 1.5 }, Finger { angle_deg: 170.0, length: 1.0 }];
    out.push(hand(size, size as f64 / 7.0, &pistol));
    let peace = [Finger { angle_deg: 80.0, length: 1.5 }, Finger { angle_deg: 105.0, length: 1.5 }];
    out.push(hand(size, size as f64 / 7.0, &peace));
    out.push(hand(size, size as f64 / 8.0, &[Finger { angle_deg: 200.0, length: 2.2 }]));
    out
}

fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::posture::image::{largest_component, Connectivity};

    #[test]
    fn shapes_are_single_regions_inside_the_image() {
        for (i, m) in assorted(96).iter().enumerate() {
            let n = m.count();
            assert!(n > 500, "shape {i}: {n} pixels");
            let (x0, y0, x1, y1) = m.bbox().unwrap_or_else(|| panic!("shape {i} empty"));
            assert!(x0 > 0 && y0 > 0 && x1 < 95 && y1 < 95, "shape {i} touches the border");
            let largest = largest_component(m, Connectivity::Eight).unwrap_or_else(|| panic!("shape {i}"));
            assert_eq!(largest.count(), n, "shape {i} is not one region");
        }
    }

    #[test]
    fn an_open_hand_covers_more_than_its_palm_and_differs_from_a_fist() {
        let open = open_or_fist(96, true, 90.0, 100.0);
        let fist = open_or_fist(96, false, 0.0, 0.0);
        let palm = hand(96, 96.0 / 7.0, &[]);
        assert!(open.count() > palm.count() * 2, "{} vs {}", open.count(), palm.count());
        assert_ne!(open, fist);
        // fingers reach up: the top of the open hand is well above the fist's
        assert!(open.bbox().map(|b| b.1) < fist.bbox().map(|b| b.1));
    }
}
