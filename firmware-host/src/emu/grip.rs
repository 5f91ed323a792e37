//! Grasp state read off the motion model's poses, for the emulators of sensors that
//! the model does not produce directly (glove flexion, grip forces, gaze).
//!
//! The model exposes poses only, so the state is derived from geometry and kinematics
//! of the fingertips, sample by sample ([`GripTracker::update`]):
//!
//! * *openness* (0..1): the thumb–index fingertip distance beyond its value at zero
//!   aperture, relative to the subject's nominal peak aperture;
//! * *settled* (0..1): the fingertip centroid has come to rest (its low-pass filtered
//!   speed is below a few cm/s; physiological tremor stays below that);
//! * *near* (0..1): the centroid is within about 10 cm of the object (the rest pose is
//!   25–30 cm away, the grasp pose 3–6 cm depending on approach and hand);
//! * *closure* (0..1): relaxed (0.35) at rest, opening towards 0 as the aperture grows
//!   during the reach, closing to 1 as the hand decelerates onto the object, 1 while
//!   holding, and back to relaxed on the return;
//! * *load* (0..1): how firmly the object is held: like closure's grasp term, with a
//!   stricter speed threshold, so it rises only once the hand has stopped at the object.

use crate::motion::geom::{norm, sub, Vec3};
use crate::motion::{StationPose, SubjectParams};

/// Closure of a relaxed hand.
pub(crate) const RELAXED: f64 = 0.35;
/// Thumb–index distance of an average hand at zero aperture, metres.
const TIP_GAP_AT_REST_M: f64 = 0.050_54;
/// Nominal peak aperture, metres (the model's 0.045 · aperture scale).
const PEAK_APERTURE_M: f64 = 0.045;
/// Time constant of the low-pass filter on the centroid position (damps 8–12 Hz tremor), seconds.
const POSITION_TAU_S: f64 = 0.08;
/// Relative flexion of each finger (thumb … little) for the same grasp closure (the thumb
/// moves less).
pub(crate) const FINGER_GAIN: [f64; 5] = [0.8, 1.0, 1.0, 0.95, 0.9];

/// The derived grasp state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Grip {
    pub(crate) openness: f64,
    pub(crate) settled: f64,
    pub(crate) near: f64,
    pub(crate) closure: f64,
    pub(crate) load: f64,
    /// Fingertip centroid, metres (the hand's position for gaze).
    pub(crate) hand_m: Vec3,
    /// Object position, metres.
    pub(crate) object_m: Vec3,
}

impl Grip {
    /// Flexion of each finger, thumb … little, 0 (straight) to 1 (fully flexed): the one
    /// source of finger flexion for every emulator (the glove's flexures, the cameras' hand).
    pub(crate) fn finger_flexion(&self) -> [f64; 5] {
        FINGER_GAIN.map(|gain| (self.closure * gain).clamp(0.0, 1.0))
    }
}

fn smoothstep(edge0: f64, edge1: f64, x: f64) -> f64 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn find(poses: &[StationPose], role: &str) -> Option<Vec3> {
    poses.iter().find(|p| p.role == role).map(|p| p.position_m)
}

/// Follows the grasp state over successive samples (times should increase).
#[derive(Clone, Debug, Default)]
pub(crate) struct GripTracker {
    /// Time and low-passed centroid of the last sample.
    last: Option<(f64, Vec3)>,
    speed: f64,
}

impl GripTracker {
    /// Forgets the history (after a power cycle).
    pub(crate) fn reset(&mut self) {
        *self = GripTracker::default();
    }

    /// The grasp state at `t_s` for one sample of the model's roles (missing roles read as open).
    pub(crate) fn update(&mut self, t_s: f64, poses: &[StationPose], subject: &SubjectParams) -> Grip {
        let tips: Vec<Vec3> =
            ["thumb", "index", "middle", "ring", "little"].iter().filter_map(|r| find(poses, r)).collect();
        let (Some(thumb), Some(index), Some(object)) =
            (find(poses, "thumb"), find(poses, "index"), find(poses, "object"))
        else {
            return Grip {
                openness: 0.0,
                settled: 1.0,
                near: 0.0,
                closure: RELAXED,
                load: 0.0,
                hand_m: [0.0; 3],
                object_m: [0.0; 3],
            };
        };
        let gap = norm(sub(index, thumb)) - TIP_GAP_AT_REST_M * subject.hand_scale;
        let openness = (gap / (0.9 * PEAK_APERTURE_M * subject.aperture_scale.max(0.1))).clamp(0.0, 1.0);
        let n = tips.len() as f64;
        let sum = tips.iter().fold([0.0; 3], |acc, t| [acc[0] + t[0], acc[1] + t[1], acc[2] + t[2]]);
        let centroid = [sum[0] / n, sum[1] / n, sum[2] / n];
        match self.last {
            Some((t0, c0)) if t_s > t0 => {
                let dt = t_s - t0;
                let k = 1.0 - (-dt / POSITION_TAU_S).exp();
                let c1 = [
                    c0[0] + k * (centroid[0] - c0[0]),
                    c0[1] + k * (centroid[1] - c0[1]),
                    c0[2] + k * (centroid[2] - c0[2]),
                ];
                self.speed = norm(sub(c1, c0)) / dt;
                self.last = Some((t_s, c1));
            }
            Some((t0, _)) if t_s == t0 => {}
            _ => {
                self.speed = 0.0;
                self.last = Some((t_s, centroid));
            }
        }
        let d = norm(sub(centroid, object));
        let near = 1.0 - smoothstep(0.07, 0.12, d);
        let settled = 1.0 - smoothstep(0.04, 0.15, self.speed);
        let grasp = near * settled;
        let away = RELAXED * (1.0 - openness);
        let closure = (grasp + (1.0 - grasp) * away).clamp(0.0, 1.0);
        let load = near * (1.0 - smoothstep(0.02, 0.06, self.speed));
        Grip { openness, settled, near, closure, load, hand_m: centroid, object_m: object }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{trial, Approach, MotionConfig};

    #[test]
    fn phases_follow_the_trial() {
        for approach in [Approach::Top, Approach::Side] {
            for seed in 1..8 {
                let subject = SubjectParams::sample(seed);
                let cfg =
                    MotionConfig { approach, seed, subject: subject.clone(), ..MotionConfig::default() };
                let rate = [50.0, 75.0, 100.0, 240.0][seed as usize % 4];
                let tr = trial(&cfg, 0, rate);
                let mut tracker = GripTracker::default();
                let grips: Vec<Grip> =
                    tr.samples.iter().map(|(t, p)| tracker.update(*t, p, &subject)).collect();
                let at = |t: f64| {
                    let k = tr.samples.iter().position(|(s, _)| *s >= t).unwrap_or(tr.samples.len() - 1);
                    grips[k]
                };
                let reach_s = tr.contact_s - tr.onset_s;
                let rest = at(tr.onset_s * 0.5);
                assert!((rest.closure - RELAXED).abs() < 0.1, "{approach} {seed} rest {rest:?}");
                assert!(rest.load < 0.01);
                let reach = at(tr.onset_s + 0.6 * reach_s);
                assert!(reach.closure < 0.2 && reach.load < 0.01, "{approach} {seed} reach {reach:?}");
                let early = at(tr.onset_s + 0.8 * reach_s);
                assert!(early.load < 0.2, "{approach} {seed} late reach {early:?}");
                for dt in [0.2, 0.4, 0.6] {
                    let hold = at(tr.contact_s + dt);
                    assert!(hold.closure > 0.95 && hold.load > 0.9, "{approach} {seed} hold {dt} {hold:?}");
                }
                let back = at(tr.end_s - 0.05);
                assert!(
                    (back.closure - RELAXED).abs() < 0.1 && back.load < 0.01,
                    "{approach} {seed} {back:?}"
                );
            }
        }
    }
}
