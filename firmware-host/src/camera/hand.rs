//! The emulated camera's hand: an articulated, skin-coloured hand drawn in 3-D and
//! projected through the camera, instead of a blob around the fingertips.
//!
//! The hand is posed from the motion model's stations: every fingertip station carries
//! the hand frame (x along the fingers, y towards the thumb, z out of the back of the
//! hand), and the hand frame's origin, the knuckle line, follows from the middle and thumb
//! fingertips and the subject's hand size (see [`HandPose::from_stations`]). Fingers flex
//! by the emulated grip ([`crate::emu::grip::Grip::finger_flexion`], the one source the
//! glove emulator's flexures also come from), so a camera sees the hand close on the
//! object when the glove reads it closing. The fingertip stations sit on the extended
//! fingers' tips; a flexed finger's tip moves away from its station, as a glove sensor's
//! would not, which the model does not represent.
//!
//! Parts: a palm (the convex hull of a box, rounded), four fingers of three segments and
//! an opposed thumb of three (metacarpal, proximal, distal), tapered capsules; a bare
//! wrist and, optionally, a sleeve. Every part is drawn anti-aliased by pixel coverage
//! (as [`super::render`] does), far parts first, so a fist's curled fingers disappear
//! under the back of the hand seen from the top and show in front of the palm seen from
//! the side. The camera does not move: a top approach shows the back of the hand, a side
//! approach (wrist rolled 70–90°) shows its edge.
//!
//! Distances are metres in the hand frame of an average hand, scaled by the subject's
//! `hand_scale`; they follow adult hand anthropometry roughly (middle finger 9.4 cm,
//! palm 8.5 cm long and 7 cm wide), which is all a silhouette needs.

use super::pinhole::{Isometry, Pinhole};
use crate::motion::geom::{add, cross, normalize, quat_axis_angle, rotate, scale, sub, Quat, Vec3};
use crate::motion::{StationPose, FINGERTIPS};

/// A finger counts as flexed (and the hand as closed, by mean flexion) above this.
pub const FLEXED_ABOVE: f64 = 0.5;
/// Skin of the hand (a light skin tone), before shading.
pub const SKIN_RGB: [u8; 3] = [204, 152, 122];
/// Sleeve cloth (dark blue-grey).
pub const SLEEVE_RGB: [u8; 3] = [52, 60, 84];

/// Knuckle (MCP) positions of index … little in the hand frame, metres.
const KNUCKLES: [Vec3; 4] =
    [[0.0, 0.026, 0.0], [0.003, 0.004, 0.0], [0.0, -0.016, 0.0], [-0.010, -0.034, 0.0]];
/// Segment lengths (proximal, middle, distal) of index … little, metres.
const SEGMENTS: [[f64; 3]; 4] =
    [[0.040, 0.024, 0.019], [0.045, 0.028, 0.021], [0.042, 0.026, 0.020], [0.033, 0.019, 0.018]];
/// Radius at the knuckle of index … little, metres (segments taper to 85 % at the tip).
const FINGER_RADIUS: [f64; 4] = [0.0085, 0.0088, 0.0082, 0.0072];
/// Sideways spread of index … little when straight, degrees about the back-of-hand normal.
const SPREAD_DEG: [f64; 4] = [9.0, 2.0, -5.0, -12.0];
/// Joint angles at full flexion (MCP, PIP, DIP), degrees: a 5DT flexure of 1 is a finger
/// flexed as far as it goes, so a closed hand is nearly a fist.
const FLEX_DEG: [f64; 3] = [80.0, 95.0, 60.0];
/// The thumb: carpometacarpal joint, segment lengths and radii.
const THUMB_BASE: Vec3 = [-0.068, 0.024, -0.014];
const THUMB_SEGMENTS: [f64; 3] = [0.046, 0.032, 0.027];
const THUMB_RADIUS: [f64; 3] = [0.0115, 0.0098, 0.0090];
/// Thumb joint angles at full flexion, degrees (it folds across the palm).
const THUMB_FLEX_DEG: [f64; 3] = [30.0, 40.0, 50.0];
/// Palm: from the knuckle line back to the wrist, its half-width there and its half thickness.
const PALM_FRONT: [f64; 2] = [0.034, -0.041];
const PALM_BACK_X: f64 = -0.085;
const PALM_BACK: [f64; 2] = [0.029, -0.027];
const PALM_HALF_THICKNESS: f64 = 0.009;
/// Rounding of the palm's box, metres.
const PALM_ROUND: f64 = 0.006;
/// Bare wrist: from the palm's heel this far back, this thick.
const WRIST_LENGTH: f64 = 0.055;
const WRIST_RADIUS: f64 = 0.024;
/// Sleeve: starts where the bare wrist ends, this long and thick.
const SLEEVE_LENGTH: f64 = 0.22;
const SLEEVE_RADIUS: f64 = 0.036;
/// Nothing nearer the camera than this is drawn, metres.
const NEAR_M: f64 = 0.05;

/// Where the hand is: the hand frame's origin (the knuckle line) and orientation, tracker frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandPose {
    /// Origin of the hand frame, metres.
    pub origin_m: Vec3,
    /// Orientation `[w, x, y, z]` of the hand frame.
    pub quaternion_wxyz: Quat,
    /// Size relative to an average hand.
    pub hand_scale: f64,
}

fn conjugate(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

impl HandPose {
    /// The hand frame from the fingertip stations: the middle fingertip sits at its offset
    /// in the hand frame plus 30 % of the grip aperture along the fingers, the thumb at its
    /// offset plus the aperture towards the thumb (the motion model's layout), so the
    /// aperture and then the origin follow. `None` without the thumb or middle station.
    pub fn from_stations(poses: &[StationPose], hand_scale: f64) -> Option<HandPose> {
        let find = |role: &str| poses.iter().find(|p| p.role == role);
        let (thumb, middle) = (find("thumb")?, find("middle")?);
        let q = middle.quaternion_wxyz;
        let hs = if hand_scale.is_finite() && hand_scale > 0.0 { hand_scale } else { 1.0 };
        let local_gap = rotate(conjugate(q), sub(thumb.position_m, middle.position_m));
        let rest_gap = (FINGERTIPS[0][1] - FINGERTIPS[2][1]) * hs;
        let aperture = (local_gap[1] - rest_gap).max(0.0);
        let middle_local = add(scale(FINGERTIPS[2], hs), [0.3 * aperture, 0.0, 0.0]);
        let origin_m = sub(middle.position_m, rotate(q, middle_local));
        origin_m.iter().all(|v| v.is_finite()).then_some(HandPose {
            origin_m,
            quaternion_wxyz: q,
            hand_scale: hs,
        })
    }

    fn in_tracker(&self, local: Vec3) -> Vec3 {
        add(self.origin_m, rotate(self.quaternion_wxyz, scale(local, self.hand_scale)))
    }
}

/// One part to draw: a tapered capsule or a rounded convex hull, in the hand frame.
#[derive(Clone, Debug)]
enum Part {
    Capsule { a: Vec3, b: Vec3, radius_a: f64, radius_b: f64, colour: [u8; 3], hand: bool },
    Hull { points: Vec<Vec3>, round: f64, colour: [u8; 3] },
}

/// A chain of segments from `base` along `dir`, bending about `axis` by `angles` at each joint.
fn chain(base: Vec3, dir: Vec3, axis: Vec3, lengths: &[f64], angles: &[f64]) -> Vec<Vec3> {
    let mut points = vec![base];
    let mut at = base;
    let mut total = 0.0;
    for (len, angle) in lengths.iter().zip(angles) {
        total += angle;
        let d = rotate(quat_axis_angle(axis, total), dir);
        at = add(at, scale(d, *len));
        points.push(at);
    }
    points
}

fn shade(colour: [u8; 3], k: f64) -> [u8; 3] {
    colour.map(|c| (f64::from(c) * k).round().clamp(0.0, 255.0) as u8)
}

/// The parts of a hand with `flexion` (thumb … little, 0..1), in the hand frame.
fn parts(flexion: [f64; 5], sleeve: bool) -> Vec<Part> {
    let mut out = Vec::with_capacity(20);
    let palm_back = [PALM_BACK_X, 0.0, 0.0];
    let mut palm = Vec::with_capacity(8);
    for z in [-PALM_HALF_THICKNESS, PALM_HALF_THICKNESS] {
        let z = z - 0.004;
        palm.extend([
            [0.004, PALM_FRONT[0], z],
            [-0.004, PALM_FRONT[1], z],
            [PALM_BACK_X, PALM_BACK[0], z],
            [PALM_BACK_X, PALM_BACK[1], z],
        ]);
    }
    out.push(Part::Hull { points: palm, round: PALM_ROUND, colour: SKIN_RGB });
    let wrist_end = add(palm_back, [-WRIST_LENGTH, 0.0, -0.004]);
    out.push(Part::Capsule {
        a: add(palm_back, [0.01, 0.0, -0.004]),
        b: wrist_end,
        radius_a: WRIST_RADIUS,
        radius_b: WRIST_RADIUS * 0.92,
        colour: shade(SKIN_RGB, 0.96),
        hand: true,
    });
    if sleeve {
        out.push(Part::Capsule {
            a: add(wrist_end, [0.004, 0.0, 0.0]),
            b: add(wrist_end, [-SLEEVE_LENGTH, 0.0, 0.0]),
            radius_a: SLEEVE_RADIUS,
            radius_b: SLEEVE_RADIUS * 1.1,
            colour: SLEEVE_RGB,
            hand: false,
        });
    }
    for k in 0..4 {
        let f = flexion[k + 1].clamp(0.0, 1.0);
        let spread = (SPREAD_DEG[k] * (1.0 - f)).to_radians();
        let dir = rotate(quat_axis_angle([0.0, 0.0, 1.0], spread), [1.0, 0.0, 0.0]);
        let angles = FLEX_DEG.map(|d| (d * f).to_radians());
        let pts = chain(KNUCKLES[k], dir, [0.0, 1.0, 0.0], &SEGMENTS[k], &angles);
        let r0 = FINGER_RADIUS[k];
        for (s, w) in pts.windows(2).enumerate() {
            let (ra, rb) = (r0 * (1.0 - 0.05 * s as f64), r0 * (0.95 - 0.05 * s as f64));
            // Alternate the shade a little so neighbouring fingers stay apart where they touch.
            let k_shade = if k % 2 == 0 { 0.97 } else { 0.93 } - 0.02 * s as f64;
            out.push(Part::Capsule {
                a: w[0],
                b: w[1],
                radius_a: ra,
                radius_b: rb,
                colour: shade(SKIN_RGB, k_shade),
                hand: true,
            });
        }
    }
    // The thumb leaves the palm forwards, towards the thumb side and a little palmwards;
    // flexing turns it across the palm (opposition) and curls its joints.
    let f = flexion[0].clamp(0.0, 1.0);
    let open_dir = normalize([0.80, 0.55, -0.22]);
    let opposed_dir = normalize([0.70, -0.10, -0.70]);
    let dir = normalize(add(scale(open_dir, 1.0 - f), scale(opposed_dir, f)));
    let axis = normalize(cross(dir, [0.0, 0.0, 1.0]));
    let angles = THUMB_FLEX_DEG.map(|d| -(d * f).to_radians());
    let pts = chain(THUMB_BASE, dir, axis, &THUMB_SEGMENTS, &angles);
    for (s, w) in pts.windows(2).enumerate() {
        out.push(Part::Capsule {
            a: w[0],
            b: w[1],
            radius_a: THUMB_RADIUS[s],
            radius_b: THUMB_RADIUS[s] * 0.92,
            colour: shade(SKIN_RGB, 0.95 - 0.02 * s as f64),
            hand: true,
        });
    }
    out
}

/// Pixel bounds `[x0, y0, x1, y1]` (inclusive) of what was drawn, as floats before clipping.
#[derive(Clone, Copy, Debug)]
struct Bounds([f64; 4]);

impl Bounds {
    const EMPTY: Bounds = Bounds([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY]);

    fn grow(&mut self, p: [f64; 2], r: f64) {
        let b = &mut self.0;
        b[0] = b[0].min(p[0] - r);
        b[1] = b[1].min(p[1] - r);
        b[2] = b[2].max(p[0] + r);
        b[3] = b[3].max(p[1] + r);
    }

    /// Clipped to a `width × height` image; `None` if nothing of it is inside.
    fn clipped(&self, width: usize, height: usize) -> Option<[u32; 4]> {
        let b = self.0;
        if !(b[0] <= b[2] && b[1] <= b[3]) || width == 0 || height == 0 {
            return None;
        }
        let (x0, y0) = (b[0].ceil().max(0.0), b[1].ceil().max(0.0));
        let (x1, y1) = (b[2].floor().min(width as f64 - 1.0), b[3].floor().min(height as f64 - 1.0));
        (x0 <= x1 && y0 <= y1).then_some([x0 as u32, y0 as u32, x1 as u32, y1 as u32])
    }
}

/// A part projected into the image.
enum Projected {
    Capsule { a: [f64; 2], b: [f64; 2], ra: f64, rb: f64 },
    Hull { hull: Vec<[f64; 2]>, round: f64 },
}

/// Draws the hand at `pose` with `flexion` into a packed RGB image; returns the pixel bounds
/// of the hand (without the sleeve) inside the image, `None` when none of it is visible.
#[allow(clippy::too_many_arguments)]
pub(crate) fn draw_hand(
    img: &mut [u8],
    width: usize,
    height: usize,
    pose: &HandPose,
    flexion: [f64; 5],
    sleeve: bool,
    camera_from_tracker: &Isometry,
    pinhole: &Pinhole,
) -> Option<[u32; 4]> {
    if img.len() != width * height * 3 {
        return None;
    }
    let to_camera = |local: Vec3| camera_from_tracker.transform_point(pose.in_tracker(local));
    let radius_px = |r: f64, depth: f64| pinhole.fx * r * pose.hand_scale / depth;
    let mut drawn: Vec<(f64, Projected, [u8; 3], bool)> = Vec::with_capacity(20);
    for part in parts(flexion, sleeve) {
        match part {
            Part::Capsule { a, b, radius_a, radius_b, colour, hand } => {
                let (ca, cb) = (to_camera(a), to_camera(b));
                if ca[2] < NEAR_M || cb[2] < NEAR_M {
                    continue;
                }
                let (Some(pa), Some(pb)) = (pinhole.project(ca), pinhole.project(cb)) else { continue };
                let p = Projected::Capsule {
                    a: pa,
                    b: pb,
                    ra: radius_px(radius_a, ca[2]),
                    rb: radius_px(radius_b, cb[2]),
                };
                drawn.push((0.5 * (ca[2] + cb[2]), p, colour, hand));
            }
            Part::Hull { points, round, colour } => {
                let mut px = Vec::with_capacity(points.len());
                let mut depth = 0.0;
                for p in &points {
                    let c = to_camera(*p);
                    if c[2] < NEAR_M {
                        break;
                    }
                    depth += c[2];
                    let Some(q) = pinhole.project(c) else { break };
                    px.push(q);
                }
                if px.len() != points.len() {
                    continue;
                }
                let depth = depth / px.len() as f64;
                let p =
                    Projected::Hull { hull: super::render::convex_hull(&px), round: radius_px(round, depth) };
                drawn.push((depth, p, colour, true));
            }
        }
    }
    // Far parts first, so nearer ones cover them.
    drawn.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut bounds = Bounds::EMPTY;
    for (_, p, colour, hand) in &drawn {
        match p {
            Projected::Capsule { a, b, ra, rb } => {
                fill_capsule(img, width, height, *a, *b, *ra, *rb, *colour);
                // Coverage reaches half a pixel beyond the radius.
                if *hand {
                    bounds.grow(*a, *ra + 0.5);
                    bounds.grow(*b, *rb + 0.5);
                }
            }
            Projected::Hull { hull, round } => {
                fill_hull(img, width, height, hull, *round, *colour);
                for q in hull {
                    bounds.grow(*q, *round + 0.5);
                }
            }
        }
    }
    bounds.clipped(width, height)
}

#[inline]
fn put(p: &mut [u8], colour: [u8; 3], coverage: f64) {
    if coverage >= 1.0 {
        p.copy_from_slice(&colour);
        return;
    }
    for c in 0..3 {
        let v = f64::from(p[c]) + (f64::from(colour[c]) - f64::from(p[c])) * coverage;
        p[c] = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Coverage of a pixel at squared distance `d2` from a shape grown by `r`: 1 inside
/// `r − ½`, 0 beyond `r + ½`, linear between (a square root only on the edge).
#[inline]
fn coverage(d2: f64, r: f64) -> f64 {
    let inner = (r - 0.5).max(0.0);
    if d2 <= inner * inner {
        return 1.0;
    }
    if d2 >= (r + 0.5) * (r + 0.5) {
        return 0.0;
    }
    (r + 0.5 - d2.sqrt()).clamp(0.0, 1.0)
}

/// Inclusive pixel box around `[x0, y0]`–`[x1, y1]` clipped to the image; `None` if outside.
fn clip(lo: [f64; 2], hi: [f64; 2], width: usize, height: usize) -> Option<[usize; 4]> {
    if width == 0 || height == 0 || ![lo[0], lo[1], hi[0], hi[1]].iter().all(|v| v.is_finite()) {
        return None;
    }
    let x0 = lo[0].floor().max(0.0);
    let x1 = hi[0].ceil().min(width as f64 - 1.0);
    let y0 = lo[1].floor().max(0.0);
    let y1 = hi[1].ceil().min(height as f64 - 1.0);
    (x0 <= x1 && y0 <= y1).then_some([x0 as usize, y0 as usize, x1 as usize, y1 as usize])
}

/// Fills a tapered capsule (radius `ra` at `a` to `rb` at `b`), anti-aliased by coverage.
/// Each row is scanned only between where the capsule's band enters and leaves it.
#[allow(clippy::too_many_arguments)]
fn fill_capsule(
    img: &mut [u8],
    width: usize,
    height: usize,
    a: [f64; 2],
    b: [f64; 2],
    ra: f64,
    rb: f64,
    colour: [u8; 3],
) {
    if !(ra >= 0.0 && rb >= 0.0 && ra.is_finite() && rb.is_finite()) {
        return;
    }
    let reach = ra.max(rb) + 1.0;
    let lo = [a[0].min(b[0]) - reach, a[1].min(b[1]) - reach];
    let hi = [a[0].max(b[0]) + reach, a[1].max(b[1]) + reach];
    let Some([x0, y0, x1, y1]) = clip(lo, hi, width, height) else { return };
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let inv = if len2 > 0.0 { 1.0 / len2 } else { 0.0 };
    for y in y0..=y1 {
        let row = &mut img[y * width * 3..(y + 1) * width * 3];
        let py = y as f64 - a[1];
        // The row meets the capsule (convex) in one interval: from its first covered pixel
        // on, stop at the first uncovered one.
        let mut entered = false;
        for x in x0..=x1 {
            let px = x as f64 - a[0];
            let t = ((px * ab[0] + py * ab[1]) * inv).clamp(0.0, 1.0);
            let (dx, dy) = (px - t * ab[0], py - t * ab[1]);
            let cov = coverage(dx * dx + dy * dy, ra + (rb - ra) * t);
            if cov > 0.0 {
                entered = true;
                put(&mut row[x * 3..x * 3 + 3], colour, cov);
            } else if entered {
                break;
            }
        }
    }
}

fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Squared distance from `p` to segment `ab`.
fn segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    d[0] * d[0] + d[1] * d[1]
}

/// Fills a convex hull (counter-clockwise, as [`super::render::convex_hull`] gives it) grown
/// by `round` pixels, anti-aliased; rows scanned like [`fill_capsule`]'s.
fn fill_hull(img: &mut [u8], width: usize, height: usize, hull: &[[f64; 2]], round: f64, colour: [u8; 3]) {
    if hull.len() < 3 || !(round >= 0.0 && round.is_finite()) {
        return;
    }
    let reach = round + 1.0;
    let lo = [
        hull.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) - reach,
        hull.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min) - reach,
    ];
    let hi = [
        hull.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) + reach,
        hull.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max) + reach,
    ];
    let Some([x0, y0, x1, y1]) = clip(lo, hi, width, height) else { return };
    let n = hull.len();
    for y in y0..=y1 {
        let row = &mut img[y * width * 3..(y + 1) * width * 3];
        let mut entered = false;
        for x in x0..=x1 {
            let p = [x as f64, y as f64];
            let inside = (0..n).all(|i| cross2(hull[i], hull[(i + 1) % n], p) >= 0.0);
            let cov = if inside {
                1.0
            } else {
                let d2 = (0..n)
                    .map(|i| segment_distance2(p, hull[i], hull[(i + 1) % n]))
                    .fold(f64::INFINITY, f64::min);
                coverage(d2, round)
            };
            if cov > 0.0 {
                entered = true;
                put(&mut row[x * 3..x * 3 + 3], colour, cov);
            } else if entered {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::pinhole::default_camera_from_tracker;
    use crate::motion::geom::norm;
    use crate::motion::{MotionConfig, MotionModel};

    fn pose_at(t: f64) -> (HandPose, Vec<StationPose>) {
        let cfg = MotionConfig { noise_m: 0.0, orientation_noise_rad: 0.0, ..MotionConfig::default() };
        let mut m = MotionModel::new(cfg);
        let poses = m.sample(t);
        (HandPose::from_stations(&poses, 1.0).unwrap(), poses)
    }

    #[test]
    fn the_hand_frame_puts_the_straight_fingertips_on_their_stations() {
        for t in [0.3, 1.6, 2.4, 3.0] {
            let (pose, poses) = pose_at(t);
            // Middle tip: knuckle plus the straight segments, against the station (which the
            // model puts at its offset plus 30 % of the aperture along the fingers).
            let straight: f64 = SEGMENTS[1].iter().sum();
            let tip = pose.in_tracker(add(KNUCKLES[1], [straight, 0.0, 0.0]));
            let station = poses.iter().find(|p| p.role == "middle").unwrap().position_m;
            assert!(norm(sub(tip, station)) < 0.02, "t {t}: {tip:?} vs {station:?}");
        }
    }

    #[test]
    fn an_open_hand_covers_more_than_a_fist_and_stays_in_its_bounds() {
        let (pose, _) = pose_at(0.5);
        let pinhole = Pinhole::default();
        let cam = default_camera_from_tracker();
        let (w, h) = (pinhole.width as usize, pinhole.height as usize);
        let count = |flex: f64, sleeve: bool| {
            let mut img = vec![0u8; w * h * 3];
            let bbox = draw_hand(&mut img, w, h, &pose, [flex; 5], sleeve, &cam, &pinhole).unwrap();
            let mut n = 0;
            let mut outside = 0;
            for (i, px) in img.chunks_exact(3).enumerate() {
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                let skin = px[0] > 100;
                n += usize::from(skin);
                if skin && !(bbox[0] <= x && x <= bbox[2] && bbox[1] <= y && y <= bbox[3]) {
                    outside += 1;
                }
            }
            (n, outside)
        };
        let (open, out_open) = count(0.0, false);
        let (fist, out_fist) = count(1.0, false);
        assert!(open as f64 > 1.15 * fist as f64, "open {open} px, fist {fist} px");
        assert!(fist > 1500, "fist {fist} px");
        assert_eq!((out_open, out_fist), (0, 0), "skin outside the bounds");
        // The sleeve is not skin (it may cover a little of the wrist) and adds nothing
        // outside the hand's bounds.
        let (with_sleeve, out_sleeve) = count(0.0, true);
        assert!(with_sleeve.abs_diff(open) < open / 20, "{with_sleeve} vs {open}");
        assert_eq!(out_sleeve, 0);
    }

    #[test]
    fn off_image_and_behind_draw_nothing() {
        let (mut pose, _) = pose_at(0.5);
        pose.origin_m = add(pose.origin_m, [0.0, 5.0, 0.0]);
        let pinhole = Pinhole::default();
        let (w, h) = (pinhole.width as usize, pinhole.height as usize);
        let mut img = vec![0u8; w * h * 3];
        let cam = default_camera_from_tracker();
        assert_eq!(draw_hand(&mut img, w, h, &pose, [0.3; 5], true, &cam, &pinhole), None);
        assert!(img.iter().all(|&v| v == 0));
        assert_eq!(draw_hand(&mut img[..10], w, h, &pose, [0.3; 5], true, &cam, &pinhole), None);
    }
}
