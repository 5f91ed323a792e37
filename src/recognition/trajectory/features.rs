//! Per-part curvature and hand-orientation features of one reach, computed incrementally.
//!
//! The same [`FeatureExtractor`] serves the batch path ([`extract_features`]) and the online
//! recogniser, so both give identical tables for the same samples.
//!
//! **Resampling.** Per-sample differences at 240 Hz are dominated by sensor noise and tremor, so
//! the normalised path is resampled into equal chords of length [`FeatureParams::step`]: a new
//! path point is placed on the segment from the last path point towards the current sample as
//! soon as that sample is at least one step away (several points if it is several steps away).
//! For a smooth path with curvature radius ≫ `step` this is arc-length resampling; jitter smaller
//! than a step never creates a point, and pauses create none.
//!
//! **Progress and parts.** For a path point `q` (normalised frame, object at `(1, 0, 0)`) the raw
//! progress is `(1 − |q − (1,0,0)|) / (1 − ρ)` with `ρ = contact_distance_m / d0` (capped at 0.9):
//! the fingertips cannot reach the object's centre, so the reach counts as complete (progress 1)
//! once the hand point is within [`FeatureParams::contact_distance_m`]. Progress is clamped to
//! `[0, 1]` and *monotonised* by a running maximum, which is computable online and makes parts
//! contiguous: a step belongs to part `⌊progress · parts⌋` (the last part for progress 1). Steps
//! after progress reaches 1 are not counted. A part is *completed* when a step of a later part
//! arrives, when progress reaches 1 (last part), or at the end of the reach.
//!
//! **Curvature feature of a step** `a → b` (path points): with the transverse offsets
//! `(l, v) = (r sin θ, r cos θ)` of the cylindrical coordinates about the start→object axis (see
//! [`crate::trajectory::normalize`]), the step's transverse displacement is
//! `(Δl, Δv)`. If `|(Δl, Δv)| < |b − a| · sin(dead_zone_deg)` — the step runs within
//! `dead_zone_deg` of the axis direction — it is [`CurvatureFeature::NonMovement`] (no bending);
//! otherwise the direction `atan2(Δv, Δl)` falls into one of eight 45° sectors centred on left
//! (0°), up-left (45°), up (90°), up-right (135°), right (180°), down-right, down, down-left.
//! Left/right are as seen by the subject looking at the object.
//!
//! **Hand orientation of a step.** At every sample with index, middle and ring fingertips, the
//! plane normal `n = (m − i) × (r − i)` is taken; if `|n| / (|m − i| |r − i|)` (the sine of the
//! angle at the index tip) is below [`FeatureParams::min_plane_sine`] the tips are near collinear
//! and the last valid orientation is held. The angle between `n` and the world vertical (sign of
//! `n` ignored) below [`FeatureParams::top_max_angle_deg`] is [`HandOrientation::Top`] (palm
//! down), otherwise [`HandOrientation::Side`]. The world vertical is used, not the frame's `e3`,
//! because orientation is a physical property of the hand. Each step records the orientation held
//! at the sample that produced it; steps before any valid plane have none.

use crate::trajectory::normalize::{hand_samples, Cylindrical, Frame, HandPoint, HandSample};
use crate::trajectory::v3;
use crate::trajectory::{Trajectory, TrajectoryError};
use serde::{Deserialize, Serialize};

/// Number of curvature features.
pub const N_CURVATURE: usize = 9;
/// Number of orientation classes.
pub const N_ORIENTATION: usize = 2;
/// A sample farther than this many steps from the last path point is ignored as a glitch
/// (counted in [`TrajectoryFeatures::outliers`]); 1000 steps of 0.02 are 20 × `d0`.
pub const MAX_STEPS_PER_SAMPLE: usize = 1000;

/// Direction of one resampled step, transverse to the start→object axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CurvatureFeature {
    Up,
    Down,
    Left,
    Right,
    UpLeft,
    UpRight,
    DownLeft,
    DownRight,
    /// The step runs (within the dead zone) along the axis: no bending.
    NonMovement,
}

impl CurvatureFeature {
    /// All features in table order.
    pub const ALL: [CurvatureFeature; N_CURVATURE] = [
        CurvatureFeature::Up,
        CurvatureFeature::Down,
        CurvatureFeature::Left,
        CurvatureFeature::Right,
        CurvatureFeature::UpLeft,
        CurvatureFeature::UpRight,
        CurvatureFeature::DownLeft,
        CurvatureFeature::DownRight,
        CurvatureFeature::NonMovement,
    ];

    /// Column in the tables.
    pub fn index(self) -> usize {
        match self {
            CurvatureFeature::Up => 0,
            CurvatureFeature::Down => 1,
            CurvatureFeature::Left => 2,
            CurvatureFeature::Right => 3,
            CurvatureFeature::UpLeft => 4,
            CurvatureFeature::UpRight => 5,
            CurvatureFeature::DownLeft => 6,
            CurvatureFeature::DownRight => 7,
            CurvatureFeature::NonMovement => 8,
        }
    }

    /// Short label.
    pub fn label(self) -> &'static str {
        match self {
            CurvatureFeature::Up => "up",
            CurvatureFeature::Down => "down",
            CurvatureFeature::Left => "left",
            CurvatureFeature::Right => "right",
            CurvatureFeature::UpLeft => "up-left",
            CurvatureFeature::UpRight => "up-right",
            CurvatureFeature::DownLeft => "down-left",
            CurvatureFeature::DownRight => "down-right",
            CurvatureFeature::NonMovement => "none",
        }
    }

    /// Feature of a step with transverse displacement `(dl, dv)` (left, up) and length `len`.
    pub fn of_step(dl: f64, dv: f64, len: f64, dead_zone_deg: f64) -> CurvatureFeature {
        if dl.hypot(dv) < len * dead_zone_deg.to_radians().sin() || (dl == 0.0 && dv == 0.0) {
            return CurvatureFeature::NonMovement;
        }
        let deg = dv.atan2(dl).to_degrees(); // 0 = left, 90 = up, ±180 = right, -90 = down
        let sector = (((deg + 22.5).rem_euclid(360.0)) / 45.0).floor() as usize % 8;
        [
            CurvatureFeature::Left,
            CurvatureFeature::UpLeft,
            CurvatureFeature::Up,
            CurvatureFeature::UpRight,
            CurvatureFeature::Right,
            CurvatureFeature::DownRight,
            CurvatureFeature::Down,
            CurvatureFeature::DownLeft,
        ][sector]
    }
}

/// Hand orientation class from the fingertip plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum HandOrientation {
    /// Plane near horizontal (palm down).
    Top,
    /// Plane tilted by more than the threshold.
    Side,
}

impl HandOrientation {
    /// Both classes in table order.
    pub const ALL: [HandOrientation; N_ORIENTATION] = [HandOrientation::Top, HandOrientation::Side];

    /// Column in the tables.
    pub fn index(self) -> usize {
        match self {
            HandOrientation::Top => 0,
            HandOrientation::Side => 1,
        }
    }

    /// Short label.
    pub fn label(self) -> &'static str {
        match self {
            HandOrientation::Top => "top",
            HandOrientation::Side => "side",
        }
    }
}

/// Every open choice of the feature extraction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureParams {
    /// Hand point (default: fingertip mean).
    pub hand: HandPoint,
    /// Number of parts of the movement (default 8, as in the reference work).
    pub parts: usize,
    /// Hand–object distance at which the reach counts as complete, metres (default 0.05: the
    /// fingertip mean stops 3–5 cm from the object centre in the motion model, about an object
    /// radius plus half a grip).
    pub contact_distance_m: f64,
    /// Resampling chord in normalised units (default 0.02, i.e. 2 % of `d0` ≈ 6 mm for a 30 cm
    /// reach: ≈ 50–60 steps per reach, several per part, and well above noise and tremor).
    pub step: f64,
    /// Half-angle of the "no bending" cone around the axis direction, degrees (default 10°).
    pub dead_zone_deg: f64,
    /// Largest angle between the fingertip-plane normal and the vertical for a *top* hand, degrees
    /// (default 45°, halfway between palm down and palm vertical).
    pub top_max_angle_deg: f64,
    /// Smallest sine of the angle at the index tip for a usable plane (default 0.05 ≈ 3°; the
    /// three tips of an average hand span ≈ 20° there).
    pub min_plane_sine: f64,
    /// Smallest initial hand–object distance, metres (default 0.05).
    pub min_d0_m: f64,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            hand: HandPoint::FingertipMean,
            parts: 8,
            contact_distance_m: 0.05,
            step: 0.02,
            dead_zone_deg: 10.0,
            top_max_angle_deg: 45.0,
            min_plane_sine: 0.05,
            min_d0_m: 0.05,
        }
    }
}

impl FeatureParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let bad = |m: &str| Err(TrajectoryError::InvalidParam(m.to_string()));
        if self.parts == 0 || self.parts > 1000 {
            return bad("parts must be in 1..=1000");
        }
        if !(self.step.is_finite() && self.step > 1e-6 && self.step <= 0.5) {
            return bad("step must be in (1e-6, 0.5]");
        }
        if !(self.contact_distance_m.is_finite() && self.contact_distance_m >= 0.0) {
            return bad("contact_distance_m must be finite and >= 0");
        }
        if !(0.0..90.0).contains(&self.dead_zone_deg) || !(0.0..=90.0).contains(&self.top_max_angle_deg) {
            return bad("angles must be within [0, 90) degrees");
        }
        if !((0.0..1.0).contains(&self.min_plane_sine) && self.min_d0_m.is_finite() && self.min_d0_m >= 0.0) {
            return bad("min_plane_sine must be in [0, 1) and min_d0_m >= 0");
        }
        Ok(())
    }
}

/// Feature counts of one part.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartCounts {
    /// Steps per curvature feature (order of [`CurvatureFeature::ALL`]).
    pub curvature: [u32; N_CURVATURE],
    /// Steps per orientation (top, side); steps without a valid plane are not counted.
    pub orientation: [u32; N_ORIENTATION],
}

impl PartCounts {
    /// Number of curvature steps.
    pub fn steps(&self) -> u32 {
        self.curvature.iter().sum()
    }

    /// Number of steps with an orientation.
    pub fn oriented(&self) -> u32 {
        self.orientation.iter().sum()
    }
}

/// One resampled path point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    /// Position in the normalised frame.
    pub q: [f64; 3],
    /// Cylindrical coordinates about the axis.
    pub cyl: Cylindrical,
    /// Monotonised progress in `[0, 1]`.
    pub progress: f64,
    /// Part (0-based) of the step ending here; the first point has part 0.
    pub part: usize,
    /// Time of the sample that produced the point, seconds.
    pub t_s: f64,
    /// Curvature feature of the step ending here (`None` for the first point).
    pub feature: Option<CurvatureFeature>,
    /// Orientation held when the point was produced.
    pub orientation: Option<HandOrientation>,
    /// Angle of the fingertip-plane normal to the vertical, degrees, when known.
    pub normal_angle_deg: Option<f64>,
}

/// Everything extracted from one reach.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryFeatures {
    /// Per-part counts (length [`FeatureParams::parts`]).
    pub parts: Vec<PartCounts>,
    /// True when at least one usable fingertip plane was seen.
    pub orientation_available: bool,
    /// The reach frame.
    pub frame: Frame,
    /// The resampled path.
    pub path: Vec<PathPoint>,
    /// Progress at the end.
    pub final_progress: f64,
    /// Number of samples consumed.
    pub samples: usize,
    /// Samples ignored as glitches (see [`MAX_STEPS_PER_SAMPLE`]).
    pub outliers: usize,
}

impl TrajectoryFeatures {
    /// Normalised per-part curvature table of this trajectory (`None` for an empty part).
    pub fn curvature_table(&self, part: usize) -> Option<[f64; N_CURVATURE]> {
        normalised(&self.parts.get(part)?.curvature)
    }

    /// Normalised per-part orientation table (`None` when no step of the part has an orientation).
    pub fn orientation_table(&self, part: usize) -> Option<[f64; N_ORIENTATION]> {
        normalised(&self.parts.get(part)?.orientation)
    }
}

fn normalised<const N: usize>(c: &[u32; N]) -> Option<[f64; N]> {
    let total: u32 = c.iter().sum();
    if total == 0 {
        return None;
    }
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(c) {
        *o = f64::from(*v) / f64::from(total);
    }
    Some(out)
}

/// Orientation of the fingertip plane: `(class, angle to vertical in degrees)`, `None` if degenerate.
pub fn plane_orientation(tips: &[[f64; 3]; 3], params: &FeatureParams) -> Option<(HandOrientation, f64)> {
    let a = v3::sub(tips[1], tips[0]);
    let b = v3::sub(tips[2], tips[0]);
    let n = v3::cross(a, b);
    let (la, lb, ln) = (v3::norm(a), v3::norm(b), v3::norm(n));
    if !(la > 0.0 && lb > 0.0) || ln / (la * lb) < params.min_plane_sine || ln == 0.0 {
        return None;
    }
    let angle = (n[2].abs() / ln).clamp(0.0, 1.0).acos().to_degrees();
    let class = if angle < params.top_max_angle_deg { HandOrientation::Top } else { HandOrientation::Side };
    Some((class, angle))
}

/// Incremental feature extraction for one reach (see the module docs).
#[derive(Clone, Debug)]
pub struct FeatureExtractor {
    params: FeatureParams,
    rho: f64,
    last: [f64; 3],
    progress: f64,
    part: usize,
    done: bool,
    orientation: Option<(HandOrientation, f64)>,
    features: TrajectoryFeatures,
}

impl FeatureExtractor {
    /// Starts a reach at `first` (its hand point is the origin; it must carry the object).
    pub fn new(first: &HandSample, params: &FeatureParams) -> Result<Self, TrajectoryError> {
        params.validate()?;
        let object = first.object.ok_or(TrajectoryError::MissingObject)?;
        let frame = Frame::new(first.hand, object, params.min_d0_m)?;
        let rho = (params.contact_distance_m / frame.d0_m).min(0.9);
        let mut ex = FeatureExtractor {
            params: params.clone(),
            rho,
            last: [0.0; 3],
            progress: 0.0,
            part: 0,
            done: false,
            orientation: None,
            features: TrajectoryFeatures {
                parts: vec![PartCounts::default(); params.parts],
                orientation_available: false,
                frame,
                path: Vec::new(),
                final_progress: 0.0,
                samples: 0,
                outliers: 0,
            },
        };
        ex.update_orientation(first);
        ex.features.path.push(PathPoint {
            q: [0.0; 3],
            cyl: Cylindrical::of([0.0; 3]),
            progress: 0.0,
            part: 0,
            t_s: first.t_s,
            feature: None,
            orientation: ex.orientation.map(|o| o.0),
            normal_angle_deg: ex.orientation.map(|o| o.1),
        });
        ex.features.samples = 1;
        Ok(ex)
    }

    fn update_orientation(&mut self, s: &HandSample) {
        if let Some(tips) = &s.plane {
            if let Some(o) = plane_orientation(tips, &self.params) {
                self.orientation = Some(o);
                self.features.orientation_available = true;
            }
        }
    }

    fn raw_progress(&self, q: [f64; 3]) -> f64 {
        let d = v3::dist(q, [1.0, 0.0, 0.0]);
        ((1.0 - d) / (1.0 - self.rho)).clamp(0.0, 1.0)
    }

    /// Feeds the next sample; returns the (0-based) parts completed by it, in order.
    ///
    /// Non-finite samples are ignored (the batch path rejects them beforehand).
    pub fn push(&mut self, s: &HandSample) -> Vec<usize> {
        let mut completed = Vec::new();
        if self.done || !s.hand.iter().all(|c| c.is_finite()) {
            return completed;
        }
        self.features.samples += 1;
        let q = self.features.frame.to_normalised(s.hand);
        let step = self.params.step;
        if v3::dist(q, self.last) > MAX_STEPS_PER_SAMPLE as f64 * step {
            self.features.outliers += 1;
            return completed; // a jump of more than MAX_STEPS_PER_SAMPLE steps is a glitch, not motion
        }
        self.update_orientation(s);
        loop {
            let d = v3::dist(q, self.last);
            if d < step || self.done {
                break;
            }
            let b = v3::lerp(self.last, q, step / d);
            let (ca, cb) = (Cylindrical::of(self.last), Cylindrical::of(b));
            let ((la, va), (lb, vb)) = (ca.transverse(), cb.transverse());
            let feature = CurvatureFeature::of_step(lb - la, vb - va, step, self.params.dead_zone_deg);
            self.progress = self.progress.max(self.raw_progress(b));
            let parts = self.params.parts;
            let part = ((self.progress * parts as f64).floor() as usize).min(parts - 1);
            while self.part < part {
                completed.push(self.part);
                self.part += 1;
            }
            let counts = &mut self.features.parts[part];
            counts.curvature[feature.index()] += 1;
            if let Some((o, _)) = self.orientation {
                counts.orientation[o.index()] += 1;
            }
            self.features.path.push(PathPoint {
                q: b,
                cyl: cb,
                progress: self.progress,
                part,
                t_s: s.t_s,
                feature: Some(feature),
                orientation: self.orientation.map(|o| o.0),
                normal_angle_deg: self.orientation.map(|o| o.1),
            });
            self.last = b;
            if self.progress >= 1.0 {
                self.done = true;
                completed.push(self.part);
                self.part = parts;
            }
        }
        self.features.final_progress = self.progress;
        completed
    }

    /// Features so far.
    pub fn features(&self) -> &TrajectoryFeatures {
        &self.features
    }

    /// Ends the reach: completes all remaining parts; returns them and the features.
    pub fn finish(mut self) -> (Vec<usize>, TrajectoryFeatures) {
        let remaining: Vec<usize> = (self.part..self.params.parts).collect();
        self.part = self.params.parts;
        self.features.final_progress = self.progress;
        (remaining, self.features)
    }
}

/// Extracts the features of one reach (the whole trajectory; cut it with
/// [`crate::trajectory::segment_reaches`] first if it holds rest or several reaches).
pub fn extract_features(
    traj: &Trajectory,
    params: &FeatureParams,
) -> Result<TrajectoryFeatures, TrajectoryError> {
    params.validate()?;
    let samples = hand_samples(traj, &params.hand)?;
    let first = samples.first().ok_or(TrajectoryError::Empty)?;
    let mut ex = FeatureExtractor::new(first, params)?;
    for s in &samples[1..] {
        ex.push(s);
    }
    Ok(ex.finish().1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reach along +x over `n` samples following `path(s)` for s in [0, 1], object at (0.3, 0, 0).
    pub(crate) fn synthetic(n: usize, path: impl Fn(f64) -> [f64; 3], tilt_deg: f64) -> Trajectory {
        let mut t = Trajectory { object: Some([0.3, 0.0, 0.0]), ..Default::default() };
        let (s, c) = tilt_deg.to_radians().sin_cos();
        for k in 0..n {
            let u = k as f64 / (n - 1) as f64;
            let p = path(u);
            t.t_s.push(k as f64 / 240.0);
            // index, middle, ring on an arc in a plane rolled by tilt about x
            let tips = [[0.0, 0.02, 0.0], [0.01, 0.0, 0.0], [0.0, -0.02, 0.0]];
            for (name, tip) in ["index", "middle", "ring"].iter().zip(tips) {
                let rolled = [tip[0], tip[1] * c, tip[1] * s];
                t.roles.entry(name.to_string()).or_default().push(v3::add(p, rolled));
            }
        }
        t
    }

    #[test]
    fn sectors() {
        let f = |dl: f64, dv: f64| CurvatureFeature::of_step(dl, dv, 1.0, 10.0);
        assert_eq!(f(0.0, 0.5), CurvatureFeature::Up);
        assert_eq!(f(0.0, -0.5), CurvatureFeature::Down);
        assert_eq!(f(0.5, 0.0), CurvatureFeature::Left);
        assert_eq!(f(-0.5, 0.0), CurvatureFeature::Right);
        assert_eq!(f(0.3, 0.3), CurvatureFeature::UpLeft);
        assert_eq!(f(-0.3, 0.3), CurvatureFeature::UpRight);
        assert_eq!(f(0.3, -0.3), CurvatureFeature::DownLeft);
        assert_eq!(f(-0.3, -0.3), CurvatureFeature::DownRight);
        assert_eq!(f(0.05, 0.05), CurvatureFeature::NonMovement);
        for (i, c) in CurvatureFeature::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
        }
    }

    #[test]
    fn arched_reach_goes_up_then_down() {
        let t = synthetic(300, |u| [0.3 * u, 0.0, 0.1 * 4.0 * u * (1.0 - u)], 0.0);
        let f = extract_features(&t, &FeatureParams::default()).expect("features");
        assert_eq!(f.parts.len(), 8);
        assert!(f.orientation_available);
        let up = CurvatureFeature::Up.index();
        let down = CurvatureFeature::Down.index();
        assert!(f.parts[0].curvature[up] > 0 && f.parts[0].curvature[down] == 0, "{:?}", f.parts[0]);
        assert!(f.parts[7].curvature[down] > 0 && f.parts[7].curvature[up] == 0, "{:?}", f.parts[7]);
        // palm down everywhere
        assert!(f.parts.iter().all(|p| p.orientation[1] == 0));
        // progress is monotone and parts are contiguous
        for w in f.path.windows(2) {
            assert!(w[1].progress >= w[0].progress && w[1].part >= w[0].part);
        }
        assert!((f.final_progress - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rolled_hand_is_side_and_collinear_tips_hold() {
        let t = synthetic(200, |u| [0.3 * u, 0.0, 0.0], 70.0);
        let f = extract_features(&t, &FeatureParams::default()).expect("features");
        assert!(f.parts.iter().all(|p| p.orientation[0] == 0 && p.oriented() > 0));
        assert!(f.parts.iter().all(|p| p.curvature[CurvatureFeature::NonMovement.index()] == p.steps()));
        let p = FeatureParams::default();
        assert!(plane_orientation(&[[0.0; 3], [0.01, 0.0, 0.0], [0.02, 0.0, 1e-6]], &p).is_none());
    }

    #[test]
    fn missing_plane_and_degenerate_input() {
        let mut t = synthetic(100, |u| [0.3 * u, 0.0, 0.0], 0.0);
        t.roles.remove("ring");
        t.roles.insert("thumb".into(), t.roles["index"].clone());
        let f = extract_features(&t, &FeatureParams::default()).expect("features");
        assert!(!f.orientation_available);
        let p = FeatureParams::default();
        assert_eq!(extract_features(&Trajectory::default(), &p), Err(TrajectoryError::Empty));
        let mut zero = t.clone();
        zero.object = Some(zero.roles["index"][0]);
        let z = extract_features(&zero, &p);
        assert!(matches!(z, Err(TrajectoryError::DegenerateStart { .. })), "{z:?}");
        let mut nan = t.clone();
        if let Some(v) = nan.roles.get_mut("index") {
            v[5][1] = f64::NAN;
        }
        assert!(matches!(extract_features(&nan, &p), Err(TrajectoryError::NonFinite { index: 5, .. })));
        let mut none = t.clone();
        none.object = None;
        assert_eq!(extract_features(&none, &p), Err(TrajectoryError::MissingObject));
        let bad = FeatureParams { parts: 0, ..FeatureParams::default() };
        assert!(matches!(extract_features(&t, &bad), Err(TrajectoryError::InvalidParam(_))));
        let mut single = t.slice(0, 0);
        single.object = Some([0.3, 0.0, 0.0]);
        let s = extract_features(&single, &p).expect("a single sample is a reach with no steps");
        assert!(s.parts.iter().all(|c| c.steps() == 0));
        let mut glitch = t.clone();
        for name in ["index", "middle", "thumb"] {
            if let Some(v) = glitch.roles.get_mut(name) {
                v[40] = [1e200, 0.0, 0.0];
            }
        }
        let g = extract_features(&glitch, &p).expect("a glitch is skipped, not looped over");
        assert_eq!(g.outliers, 1);
    }

    #[test]
    fn deterministic() {
        let t = synthetic(250, |u| [0.3 * u, 0.05 * (3.0 * u).sin(), 0.02 * u], 20.0);
        let p = FeatureParams::default();
        assert_eq!(extract_features(&t, &p), extract_features(&t, &p));
    }
}
