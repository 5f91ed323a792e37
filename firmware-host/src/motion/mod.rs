//! Seedable synthetic reach-to-grasp model for five fingertips and an object.
//!
//! Units are metres in a right-handed world frame with z up (x forward from the
//! subject, y to the subject's left). The hand repeats trials forever: rest at a
//! start pose, a minimum-jerk reach along a curved path (through a via point) to the
//! object, grasp, hold, and return. Each trial draws its own durations, object
//! position and via point on top of the per-subject [`SubjectParams`].
//!
//! Hand frame: x along the fingers, y towards the thumb, z out of the back of the
//! hand. In a [`Approach::Top`] grasp the palm faces down over the object, so the
//! plane through the index, middle and ring fingertips is near horizontal; in a
//! [`Approach::Side`] grasp the wrist is rolled by roughly 70–90°, so that plane is
//! near vertical and the path stays lower and swings in from the side. Everything is
//! deterministic for a seed.

pub mod geom;

use geom::{
    add, cross, normalize, quat_from_rotvec, quat_from_ypr, quat_mul, quat_normalize, rotate, scale, slerp,
    sub, Quat, Vec3, QUAT_IDENTITY,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

/// Station roles the model produces, in output order.
pub const ROLES: [&str; 6] = ["thumb", "index", "middle", "ring", "little", "object"];

/// Grasp class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Default)]
pub enum Approach {
    /// Over the object from above, palm down.
    #[default]
    Top,
    /// From the side with the wrist rolled, palm facing the object.
    Side,
}

impl Approach {
    /// The other approach.
    pub fn other(self) -> Approach {
        match self {
            Approach::Top => Approach::Side,
            Approach::Side => Approach::Top,
        }
    }

    /// Lower-case name (`"top"` / `"side"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Approach::Top => "top",
            Approach::Side => "side",
        }
    }
}

impl fmt::Display for Approach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Error parsing an [`Approach`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown approach {0:?} (expected \"top\" or \"side\")")]
pub struct ParseApproachError(pub String);

impl FromStr for Approach {
    type Err = ParseApproachError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "top" => Ok(Approach::Top),
            "side" => Ok(Approach::Side),
            _ => Err(ParseApproachError(s.to_string())),
        }
    }
}

/// Per-subject movement style; [`SubjectParams::default`] is the average subject.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubjectParams {
    /// Hand size relative to an average adult hand.
    pub hand_scale: f64,
    /// Multiplies all phase durations (above 1 = slower).
    pub duration_scale: f64,
    /// Multiplies the via-point deviation from the straight path.
    pub curvature_scale: f64,
    /// Sideways offset of the via point, metres.
    pub lateral_bias_m: f64,
    /// Added to the grasp wrist roll, degrees.
    pub roll_bias_deg: f64,
    /// Added to the grasp wrist pitch, degrees.
    pub pitch_bias_deg: f64,
    /// Physiological tremor amplitude, metres.
    pub tremor_amp_m: f64,
    /// Tremor frequency, hertz.
    pub tremor_hz: f64,
    /// Peak grip aperture relative to average.
    pub aperture_scale: f64,
}

impl Default for SubjectParams {
    fn default() -> Self {
        SubjectParams {
            hand_scale: 1.0,
            duration_scale: 1.0,
            curvature_scale: 1.0,
            lateral_bias_m: 0.0,
            roll_bias_deg: 0.0,
            pitch_bias_deg: 0.0,
            tremor_amp_m: 0.0002,
            tremor_hz: 9.0,
            aperture_scale: 1.0,
        }
    }
}

/// Draws from a normal distribution clamped to `[lo, hi]`.
fn normal_clamped(rng: &mut ChaCha8Rng, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    let v = Normal::new(mean, sd).map_or(mean, |n| n.sample(rng));
    v.clamp(lo, hi)
}

impl SubjectParams {
    /// A random subject, deterministic for `subject_seed`.
    pub fn sample(subject_seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(subject_seed ^ 0x5u64.rotate_left(60));
        SubjectParams {
            hand_scale: normal_clamped(&mut rng, 1.0, 0.08, 0.8, 1.2),
            duration_scale: normal_clamped(&mut rng, 1.0, 0.12, 0.75, 1.3),
            curvature_scale: normal_clamped(&mut rng, 1.0, 0.25, 0.4, 1.6),
            lateral_bias_m: normal_clamped(&mut rng, 0.0, 0.02, -0.05, 0.05),
            roll_bias_deg: normal_clamped(&mut rng, 0.0, 10.0, -25.0, 25.0),
            pitch_bias_deg: normal_clamped(&mut rng, 0.0, 8.0, -20.0, 20.0),
            tremor_amp_m: rng.gen_range(0.0001..0.0005),
            tremor_hz: rng.gen_range(8.0..12.0),
            aperture_scale: normal_clamped(&mut rng, 1.0, 0.1, 0.7, 1.3),
        }
    }
}

/// Nominal phase durations of one trial, seconds (before subject and trial scaling).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CycleTiming {
    /// Resting at the start pose.
    pub rest_s: f64,
    /// Reach to the object.
    pub reach_s: f64,
    /// Closing the grip.
    pub grasp_s: f64,
    /// Holding.
    pub hold_s: f64,
    /// Returning to the start pose.
    pub return_s: f64,
}

impl Default for CycleTiming {
    fn default() -> Self {
        CycleTiming { rest_s: 1.0, reach_s: 1.2, grasp_s: 0.3, hold_s: 0.7, return_s: 1.0 }
    }
}

/// Everything the model needs; deterministic for a given value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MotionConfig {
    /// Seed for per-trial variability and sensor noise.
    pub seed: u64,
    /// Grasp class (of every trial, or of the even ones with `alternate_approach`).
    pub approach: Approach,
    /// Odd trials take the other approach, so one session holds both.
    pub alternate_approach: bool,
    /// Subject style.
    pub subject: SubjectParams,
    /// Sensor position noise standard deviation, metres (Liberty: ~0.1 mm).
    pub noise_m: f64,
    /// Sensor orientation noise standard deviation, radians per axis.
    pub orientation_noise_rad: f64,
    /// Nominal phase durations.
    pub timing: CycleTiming,
    /// Nominal object centre, metres.
    pub object_m: [f64; 3],
    /// Hand centre at rest, metres.
    pub rest_m: [f64; 3],
    /// A calibration session instead of reaches: the `object` station is a white-taped
    /// wand moved from one still position to the next while the hand rests.
    pub wand: Option<WandConfig>,
}

/// The calibration wand of a tracker-to-camera calibration session: the `object` station
/// visits `positions` seeded points in a box (holding still at each for `hold_s`, moving
/// between them by a minimum-jerk path in `move_s`), then starts over.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WandConfig {
    /// Still positions per round.
    pub positions: usize,
    /// Time held still at each position, seconds.
    pub hold_s: f64,
    /// Time moving from one position to the next, seconds.
    pub move_s: f64,
    /// Centre of the box the positions are drawn from, metres (tracker frame).
    pub centre_m: [f64; 3],
    /// Half extents of that box, metres.
    pub half_extent_m: [f64; 3],
}

impl Default for WandConfig {
    /// 15 positions (the reference work's largest N), 0.8 s still, 0.5 s moving, in a
    /// 0.3 × 0.3 × 0.2 m box over the table in front of the default camera rig.
    fn default() -> Self {
        WandConfig {
            positions: 15,
            hold_s: 0.8,
            move_s: 0.5,
            centre_m: [0.2, 0.0, 0.15],
            half_extent_m: [0.15, 0.15, 0.10],
        }
    }
}

impl WandConfig {
    /// The still positions of a round, drawn from `seed` (noise-free).
    pub fn positions(&self, seed: u64) -> Vec<Vec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, 4, 0));
        (0..self.positions.max(1))
            .map(|_| {
                let mut p = self.centre_m;
                for (c, h) in p.iter_mut().zip(self.half_extent_m) {
                    *c += h * (2.0 * rng.gen::<f64>() - 1.0);
                }
                p
            })
            .collect()
    }

    /// Length of one still-then-move step, seconds.
    pub fn period_s(&self) -> f64 {
        (self.hold_s + self.move_s).max(1e-3)
    }

    /// Noise-free wand position at `t` (seconds from the scene start) given the round's
    /// positions, and whether the wand is still then.
    pub fn position_at(&self, positions: &[Vec3], t: f64) -> (Vec3, bool) {
        let Some(first) = positions.first() else { return (self.centre_m, true) };
        let period = self.period_s();
        let step = (t.max(0.0) / period).floor();
        let k = (step as usize) % positions.len();
        let into = t.max(0.0) - step * period;
        let here = positions[k];
        if into < self.hold_s {
            return (here, true);
        }
        let next = positions.get(k + 1).unwrap_or(first);
        let tau = minimum_jerk(((into - self.hold_s) / self.move_s.max(1e-6)).min(1.0));
        (add(here, scale(sub(*next, here), tau)), false)
    }
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            seed: 1,
            approach: Approach::Top,
            alternate_approach: false,
            subject: SubjectParams::default(),
            noise_m: 0.0001,
            orientation_noise_rad: 0.0005,
            timing: CycleTiming::default(),
            object_m: [0.35, 0.0, 0.05],
            rest_m: [0.0, 0.0, 0.04],
            wand: None,
        }
    }
}

impl MotionConfig {
    /// The approach of trial `index`.
    pub fn approach_of(&self, index: u64) -> Approach {
        if self.alternate_approach && index % 2 == 1 {
            self.approach.other()
        } else {
            self.approach
        }
    }
}

/// One station's pose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StationPose {
    /// Role name (see [`ROLES`]).
    pub role: String,
    /// Position, metres.
    pub position_m: [f64; 3],
    /// Orientation `[w, x, y, z]`.
    pub quaternion_wxyz: [f64; 4],
}

/// The minimum-jerk time profile `10τ³ − 15τ⁴ + 6τ⁵` for `τ` in `[0, 1]`.
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Minimum-jerk point-to-point path from `x0` to `x1` bent by `via_dev` at the midpoint.
///
/// The bend is `4s(1−s)` of the same profile `s`, so velocity and acceleration are
/// still zero at both ends and the path passes through `(x0+x1)/2 + via_dev`.
pub fn minimum_jerk_via(x0: Vec3, x1: Vec3, via_dev: Vec3, tau: f64) -> Vec3 {
    let s = minimum_jerk(tau);
    let straight = add(x0, scale(sub(x1, x0), s));
    add(straight, scale(via_dev, 4.0 * s * (1.0 - s)))
}

/// Fingertip offsets in the hand frame for an average hand, metres.
pub(crate) const FINGERTIPS: [Vec3; 5] = [
    [0.045, 0.055, -0.025],
    [0.085, 0.028, -0.010],
    [0.095, 0.005, -0.010],
    [0.088, -0.017, -0.010],
    [0.072, -0.036, -0.008],
];

/// Everything drawn for one trial; times are relative to the trial start.
#[derive(Clone, Debug, PartialEq)]
struct TrialPlan {
    rest_s: f64,
    reach_s: f64,
    grasp_s: f64,
    hold_s: f64,
    return_s: f64,
    object: Vec3,
    hand_rest: Vec3,
    hand_grasp: Vec3,
    via_reach: Vec3,
    via_return: Vec3,
    q_rest: Quat,
    q_grasp: Quat,
    peak_aperture: f64,
    grasp_aperture: f64,
}

/// Seeds for independent random streams derived from one config seed.
fn stream_seed(seed: u64, stream: u64, index: u64) -> u64 {
    let mut x = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    x ^= x >> 31;
    x.wrapping_mul(0xBF58_476D_1CE4_E5B9)
}

impl TrialPlan {
    fn new(cfg: &MotionConfig, index: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, 1, index));
        let s = &cfg.subject;
        let tm = &cfg.timing;
        let mut jit = |sd: f64| normal_clamped(&mut rng, 0.0, sd, -3.0 * sd, 3.0 * sd);
        let dur = s.duration_scale;
        let rest_s = tm.rest_s * (1.0 + jit(0.1));
        let reach_s = (tm.reach_s * dur * (1.0 + jit(0.06))).clamp(0.8, 1.6);
        let grasp_s = tm.grasp_s * (1.0 + jit(0.1));
        let hold_s = tm.hold_s * (1.0 + jit(0.1));
        let return_s = tm.return_s * dur * (1.0 + jit(0.08));
        let object = add(cfg.object_m, [jit(0.01), jit(0.01), 0.0]);
        let (via_h, via_side, roll, pitch, lift, side_off) = match cfg.approach_of(index) {
            Approach::Top => (0.11, 0.0, 0.0, 25.0, 0.035, 0.0),
            Approach::Side => (0.05, -0.07, 75.0, 8.0, 0.0, -0.02),
        };
        let roll = (roll + s.roll_bias_deg + jit(8.0)).to_radians();
        let pitch = (pitch + s.pitch_bias_deg + jit(6.0)).to_radians();
        let yaw = jit(5.0).to_radians();
        let q_grasp = quat_from_ypr(yaw, pitch, roll);
        let grip_point = scale([0.085, 0.0, -0.03], s.hand_scale);
        let hand_grasp = add(sub(object, rotate(q_grasp, grip_point)), [0.0, side_off, lift]);
        let hand_rest = add(cfg.rest_m, [jit(0.005), jit(0.005), 0.0]);
        let via_reach =
            [0.0, via_side + s.lateral_bias_m + jit(0.012), via_h * s.curvature_scale + jit(0.012)];
        let via_return = scale(via_reach, 0.5);
        TrialPlan {
            rest_s,
            reach_s,
            grasp_s,
            hold_s,
            return_s,
            object,
            hand_rest,
            hand_grasp,
            via_reach,
            via_return,
            q_rest: quat_from_ypr(0.0, 10f64.to_radians(), 0.0),
            q_grasp,
            peak_aperture: 0.045 * s.aperture_scale * (1.0 + jit(0.08)),
            grasp_aperture: 0.025 * s.aperture_scale,
        }
    }

    fn onset_s(&self) -> f64 {
        self.rest_s
    }

    fn contact_s(&self) -> f64 {
        self.rest_s + self.reach_s
    }

    fn duration_s(&self) -> f64 {
        self.rest_s + self.reach_s + self.grasp_s + self.hold_s + self.return_s
    }

    /// Noise-free hand centre, orientation and grip aperture at trial time `t`.
    fn hand_at(&self, t: f64) -> (Vec3, Quat, f64) {
        let reach_end = self.contact_s();
        let hold_end = reach_end + self.grasp_s + self.hold_s;
        if t < self.rest_s {
            return (self.hand_rest, self.q_rest, 0.0);
        }
        if t < reach_end {
            let tau = (t - self.rest_s) / self.reach_s;
            let p = minimum_jerk_via(self.hand_rest, self.hand_grasp, self.via_reach, tau);
            let q = slerp(self.q_rest, self.q_grasp, minimum_jerk(tau));
            return (p, q, self.reach_aperture(tau));
        }
        if t < hold_end {
            let tau = ((t - reach_end) / self.grasp_s).min(1.0);
            let a = self.grasp_aperture * (1.0 - 0.4 * minimum_jerk(tau));
            return (self.hand_grasp, self.q_grasp, a);
        }
        let tau = ((t - hold_end) / self.return_s).min(1.0);
        let p = minimum_jerk_via(self.hand_grasp, self.hand_rest, self.via_return, tau);
        let q = slerp(self.q_grasp, self.q_rest, minimum_jerk(tau));
        (p, q, 0.6 * self.grasp_aperture * (1.0 - minimum_jerk(tau)))
    }

    /// Grip opens to its peak at 70 % of the reach, then closes towards the object size.
    fn reach_aperture(&self, tau: f64) -> f64 {
        if tau < 0.7 {
            self.peak_aperture * (0.5 * PI * tau / 0.7).sin()
        } else {
            let k = minimum_jerk((tau - 0.7) / 0.3);
            self.peak_aperture + (self.grasp_aperture - self.peak_aperture) * k
        }
    }
}

/// Noise-free poses of all roles for a hand state.
fn poses_for(
    subject: &SubjectParams,
    plan: &TrialPlan,
    hand: (Vec3, Quat, f64),
    abs_t: f64,
) -> Vec<StationPose> {
    let (centre, q, aperture) = hand;
    let w = 2.0 * PI * subject.tremor_hz * abs_t;
    let tremor = scale([w.sin(), (1.13 * w + 1.0).sin(), (0.91 * w + 2.0).sin()], subject.tremor_amp_m);
    let centre = add(centre, tremor);
    let mut out = Vec::with_capacity(ROLES.len());
    for (k, tip) in FINGERTIPS.iter().enumerate() {
        let mut local = scale(*tip, subject.hand_scale);
        if k == 0 {
            local[1] += aperture;
        } else {
            local[0] += 0.3 * aperture;
        }
        out.push(StationPose {
            role: ROLES[k].to_string(),
            position_m: add(centre, rotate(q, local)),
            quaternion_wxyz: q,
        });
    }
    out.push(StationPose {
        role: ROLES[5].to_string(),
        position_m: plan.object,
        quaternion_wxyz: QUAT_IDENTITY,
    });
    out
}

/// Adds Gaussian sensor noise to every pose.
fn add_noise(poses: &mut [StationPose], rng: &mut ChaCha8Rng, noise_m: f64, noise_rad: f64) {
    let pos = Normal::new(0.0, noise_m.max(0.0)).ok();
    let rot = Normal::new(0.0, noise_rad.max(0.0)).ok();
    for p in poses.iter_mut() {
        if let Some(n) = pos {
            for c in p.position_m.iter_mut() {
                *c += n.sample(rng);
            }
        }
        if let Some(n) = rot {
            let dq = quat_from_rotvec([n.sample(rng), n.sample(rng), n.sample(rng)]);
            p.quaternion_wxyz = quat_normalize(quat_mul(p.quaternion_wxyz, dq));
        }
    }
}

/// Unit normal of the plane through the index, middle and ring fingertips.
///
/// Returns `None` if those roles are missing or the points are collinear.
pub fn fingertip_plane_normal(poses: &[StationPose]) -> Option<[f64; 3]> {
    let find = |role: &str| poses.iter().find(|p| p.role == role).map(|p| p.position_m);
    let (i, m, r) = (find("index")?, find("middle")?, find("ring")?);
    let n = cross(sub(m, i), sub(r, i));
    if geom::norm(n) < 1e-12 {
        return None;
    }
    Some(normalize(n))
}

/// Endless sequence of trials, sampled at arbitrary (preferably increasing) times.
#[derive(Clone, Debug)]
pub struct MotionModel {
    config: MotionConfig,
    /// The wand's still positions when [`MotionConfig::wand`] is set.
    wand_positions: Vec<Vec3>,
    noise: ChaCha8Rng,
    trial_index: u64,
    trial_start_s: f64,
    plan: TrialPlan,
}

impl MotionModel {
    /// A model starting with trial 0 at time 0.
    pub fn new(config: MotionConfig) -> Self {
        let plan = TrialPlan::new(&config, 0);
        let wand_positions = config.wand.as_ref().map(|w| w.positions(config.seed)).unwrap_or_default();
        MotionModel {
            wand_positions,
            noise: ChaCha8Rng::seed_from_u64(stream_seed(config.seed, 2, 0)),
            config,
            trial_index: 0,
            trial_start_s: 0.0,
            plan,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }

    /// Index of the trial the last sample fell into.
    pub fn trial_index(&self) -> u64 {
        self.trial_index
    }

    /// Approach of the trial the last sample fell into.
    pub fn approach(&self) -> Approach {
        self.config.approach_of(self.trial_index)
    }

    /// Moves the trial cursor so that `t` falls inside the current trial.
    fn seek(&mut self, t: f64) {
        if t < self.trial_start_s {
            self.trial_index = 0;
            self.trial_start_s = 0.0;
            self.plan = TrialPlan::new(&self.config, 0);
        }
        while t >= self.trial_start_s + self.plan.duration_s() {
            self.trial_start_s += self.plan.duration_s();
            self.trial_index += 1;
            self.plan = TrialPlan::new(&self.config, self.trial_index);
        }
    }

    /// Noisy poses of all six roles at `t_secs` (negative times are clamped to 0).
    pub fn sample(&mut self, t_secs: f64) -> Vec<StationPose> {
        let t = if t_secs.is_finite() { t_secs.max(0.0) } else { 0.0 };
        if let Some(wand) = &self.config.wand {
            // The hand rests (trial 0's rest pose); the object station is the wand.
            let mut plan = self.plan.clone();
            plan.object = wand.position_at(&self.wand_positions, t).0;
            let mut poses = poses_for(&self.config.subject, &plan, (plan.hand_rest, plan.q_rest, 0.0), t);
            let (n, r) = (self.config.noise_m, self.config.orientation_noise_rad);
            add_noise(&mut poses, &mut self.noise, n, r);
            return poses;
        }
        self.seek(t);
        let hand = self.plan.hand_at(t - self.trial_start_s);
        let mut poses = poses_for(&self.config.subject, &self.plan, hand, t);
        let (n, r) = (self.config.noise_m, self.config.orientation_noise_rad);
        add_noise(&mut poses, &mut self.noise, n, r);
        poses
    }
}

/// One trial sampled at a fixed rate; times are relative to the trial start.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// Trial number within the config's endless sequence.
    pub index: u64,
    /// Grasp class.
    pub approach: Approach,
    /// `(t_secs, poses)` pairs at `1/rate_hz` spacing from 0 to `end_s`.
    pub samples: Vec<(f64, Vec<StationPose>)>,
    /// Reach onset (end of rest).
    pub onset_s: f64,
    /// Hand reaches the object (end of the reach).
    pub contact_s: f64,
    /// End of the trial (back at rest).
    pub end_s: f64,
}

/// Generates trial `trial_index` of `config` sampled at `rate_hz`.
///
/// The same `(config, trial_index)` gives the same plan as [`MotionModel`], with its
/// own noise stream, so cohorts can be generated trial by trial.
pub fn trial(config: &MotionConfig, trial_index: u64, rate_hz: f64) -> Trial {
    let plan = TrialPlan::new(config, trial_index);
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(config.seed, 3, trial_index));
    let rate = if rate_hz.is_finite() && rate_hz > 0.0 { rate_hz } else { 240.0 };
    let n = (plan.duration_s() * rate).ceil() as usize;
    let samples = (0..n)
        .map(|k| {
            let t = k as f64 / rate;
            let mut poses = poses_for(&config.subject, &plan, plan.hand_at(t), t);
            add_noise(&mut poses, &mut rng, config.noise_m, config.orientation_noise_rad);
            (t, poses)
        })
        .collect();
    Trial {
        index: trial_index,
        approach: config.approach_of(trial_index),
        samples,
        onset_s: plan.onset_s(),
        contact_s: plan.contact_s(),
        end_s: plan.duration_s(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wand_holds_still_then_moves_to_the_next_position() {
        use crate::motion::geom::norm;
        let wand = WandConfig::default();
        let cfg = MotionConfig { wand: Some(wand.clone()), ..quiet(Approach::Top) };
        let positions = wand.positions(cfg.seed);
        assert_eq!(positions.len(), 15);
        let mut model = MotionModel::new(cfg);
        let object = |m: &mut MotionModel, t: f64| {
            m.sample(t).into_iter().find(|p| p.role == "object").map(|p| p.position_m).unwrap_or_default()
        };
        let period = wand.period_s();
        for k in 0..positions.len() {
            let t0 = k as f64 * period;
            for dt in [0.0, 0.3, wand.hold_s - 1e-3] {
                let p = object(&mut model, t0 + dt);
                assert!(norm(sub(p, positions[k])) < 1e-12, "position {k} at +{dt} s");
            }
            let mid = object(&mut model, t0 + wand.hold_s + wand.move_s / 2.0);
            let next = positions[(k + 1) % positions.len()];
            let expected = scale(add(positions[k], next), 0.5);
            assert!(norm(sub(mid, expected)) < 1e-9, "half way at step {k}");
            let (_, still) = wand.position_at(&positions, t0 + wand.hold_s + 0.1);
            assert!(!still);
        }
        // Positions lie in the box and are spread out, not collapsed.
        for p in &positions {
            for ((c, centre), half) in p.iter().zip(wand.centre_m).zip(wand.half_extent_m) {
                assert!((c - centre).abs() <= half);
            }
        }
        let spread = positions.iter().map(|p| norm(sub(*p, positions[0]))).fold(0.0, f64::max);
        assert!(spread > 0.1, "spread {spread}");
        // The hand rests while the wand moves.
        let a = model.sample(1.0);
        let b = model.sample(7.0);
        assert!(norm(sub(a[1].position_m, b[1].position_m)) < 1e-9);
    }

    fn quiet(approach: Approach) -> MotionConfig {
        MotionConfig {
            approach,
            noise_m: 0.0,
            orientation_noise_rad: 0.0,
            subject: SubjectParams { tremor_amp_m: 0.0, ..SubjectParams::default() },
            ..MotionConfig::default()
        }
    }

    #[test]
    fn deterministic_for_seed() {
        let cfg = MotionConfig { seed: 42, subject: SubjectParams::sample(7), ..MotionConfig::default() };
        let mut a = MotionModel::new(cfg.clone());
        let mut b = MotionModel::new(cfg.clone());
        for k in 0..500 {
            let t = k as f64 * 0.02;
            assert_eq!(a.sample(t), b.sample(t));
        }
        assert_eq!(trial(&cfg, 3, 60.0), trial(&cfg, 3, 60.0));
        assert_eq!(SubjectParams::sample(9), SubjectParams::sample(9));
        assert_ne!(SubjectParams::sample(9), SubjectParams::sample(10));
        let other = MotionConfig { seed: 43, ..cfg.clone() };
        assert_ne!(trial(&cfg, 0, 60.0).samples, trial(&other, 0, 60.0).samples);
    }

    #[test]
    fn minimum_jerk_endpoints() {
        assert_eq!(minimum_jerk(0.0), 0.0);
        assert!((minimum_jerk(1.0) - 1.0).abs() < 1e-12);
        assert!((minimum_jerk(0.5) - 0.5).abs() < 1e-12);
        let (x0, x1, via) = ([0.0, 0.0, 0.0], [0.3, 0.1, 0.0], [0.0, 0.0, 0.1]);
        let start = minimum_jerk_via(x0, x1, via, 0.0);
        let end = minimum_jerk_via(x0, x1, via, 1.0);
        let mid = minimum_jerk_via(x0, x1, via, 0.5);
        for i in 0..3 {
            assert!((start[i] - x0[i]).abs() < 1e-12);
            assert!((end[i] - x1[i]).abs() < 1e-12);
        }
        assert!((mid[2] - 0.1).abs() < 1e-12, "passes through the via point");
        // zero velocity at the ends
        let eps = 1e-4;
        let v0 = geom::norm(sub(minimum_jerk_via(x0, x1, via, eps), start)) / eps;
        assert!(v0 < 1e-4);
    }

    #[test]
    fn reach_ends_at_object_and_returns_to_rest() {
        let cfg = quiet(Approach::Top);
        let plan = TrialPlan::new(&cfg, 0);
        let (at_contact, _, _) = plan.hand_at(plan.contact_s());
        let (at_end, _, _) = plan.hand_at(plan.duration_s() - 1e-9);
        assert!(geom::norm(sub(at_contact, plan.hand_grasp)) < 1e-9);
        assert!(geom::norm(sub(at_end, plan.hand_rest)) < 1e-6);
        let d = plan.duration_s();
        assert!((3.5..6.0).contains(&d), "cycle {d}");
    }

    fn normal_z_at_contact(cfg: &MotionConfig, index: u64) -> f64 {
        let tr = trial(cfg, index, 100.0);
        let (_, poses) =
            tr.samples.iter().find(|(t, _)| *t >= tr.contact_s + 0.5).cloned().expect("sample during hold");
        fingertip_plane_normal(&poses).expect("normal")[2].abs()
    }

    #[test]
    fn top_and_side_fingertip_planes_differ() {
        let top: Vec<f64> = (0..10).map(|k| normal_z_at_contact(&quiet(Approach::Top), k)).collect();
        let side: Vec<f64> = (0..10).map(|k| normal_z_at_contact(&quiet(Approach::Side), k)).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(mean(&top) > 0.75, "top normals near vertical: {top:?}");
        assert!(mean(&side) < 0.45, "side normals near horizontal: {side:?}");
    }

    #[test]
    fn object_noise_matches_config() {
        let cfg = MotionConfig::default();
        let mut m = MotionModel::new(cfg);
        let mut xs = Vec::new();
        let mut nominal = None;
        for k in 0..700 {
            let p = m.sample(k as f64 / 240.0)[5].position_m;
            let c = *nominal.get_or_insert(p);
            xs.extend((0..3).map(|i| p[i] - c[i]));
        }
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        let sd = var.sqrt();
        assert!((0.00009..0.00011).contains(&sd), "sd {sd}");
    }

    #[test]
    fn alternating_trials_take_both_approaches() {
        let cfg = MotionConfig { alternate_approach: true, ..quiet(Approach::Top) };
        assert_eq!(trial(&cfg, 0, 50.0).approach, Approach::Top);
        assert_eq!(trial(&cfg, 1, 50.0).approach, Approach::Side);
        let side = MotionConfig { approach: Approach::Side, ..quiet(Approach::Side) };
        // An odd trial of an alternating top session is planned like a side session's.
        assert_eq!(trial(&cfg, 1, 50.0).samples, trial(&side, 1, 50.0).samples);
        let mut model = MotionModel::new(cfg);
        let mut seen = Vec::new();
        for k in 0..400 {
            model.sample(f64::from(k) * 0.05);
            seen.push((model.trial_index(), model.approach()));
        }
        assert!(seen.iter().all(|(i, a)| *a == if i % 2 == 0 { Approach::Top } else { Approach::Side }));
        assert!(seen.iter().any(|(i, _)| *i >= 2));
    }

    #[test]
    fn approach_parses() {
        assert_eq!("top".parse::<Approach>(), Ok(Approach::Top));
        assert_eq!(" Side ".parse::<Approach>(), Ok(Approach::Side));
        assert!("front".parse::<Approach>().is_err());
    }
}
