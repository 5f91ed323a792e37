//! Hand point, object position and the normalised reach frame.
//!
//! **Frame.** For a reach starting with the hand at `p0` towards an object at `o`, with
//! `d0 = |o − p0|`:
//!
//! * `e1 = (o − p0) / d0` — the start→object axis (*forward*);
//! * `e3` — the world vertical `z` with its component along `e1` removed, normalised (*up*; it is
//!   exactly world up when the object is at the height of the start, and the direction closest to
//!   world up that is orthogonal to the axis otherwise);
//! * `e2 = e3 × e1` — *left* as seen by the subject looking at the object.
//!
//! A world point `p` maps to `q = R (p − p0) / d0` with the rows of `R` being `e1, e2, e3`: the
//! start is the origin and the object is `(1, 0, 0)`. If the axis is (within 1e-6) vertical,
//! world `x` takes the place of `z` when building `e3`.
//!
//! **Cylindrical coordinates** about the axis: `h = q₁` (along the axis), `r = √(q₂² + q₃²)`
//! (distance from the axis) and `θ = atan2(q₂, q₃)` (angle around the axis, `0` = up, `+π/2` =
//! left), so `q₂ = r sin θ` (lateral) and `q₃ = r cos θ` (vertical).

use crate::trajectory::v3::{self, Vec3 as V};
use crate::trajectory::{Trajectory, TrajectoryError, FINGERTIP_ROLES, OBJECT_ROLE, PLANE_ROLES, WRIST_ROLE};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which point of the hand is tracked as "the hand".
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum HandPoint {
    /// Mean of the fingertip roles present (thumb, index, middle, ring, little), falling back to the
    /// wrist when no fingertip is present. Default: averaging five sensors reduces noise by √5
    /// and the mean follows the grip centre, which is what approaches the object.
    #[default]
    FingertipMean,
    /// One named role (e.g. `"index"` or `"wrist"`).
    Role(String),
}

/// One preprocessed sample: the hand point, the object and the orientation fingertips.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandSample {
    /// Time, seconds.
    pub t_s: f64,
    /// Hand point, metres.
    pub hand: [f64; 3],
    /// Object position if known at this sample, metres.
    pub object: Option<[f64; 3]>,
    /// Index, middle and ring fingertip positions, when all three are present.
    pub plane: Option<[[f64; 3]; 3]>,
}

fn finite(p: &[f64; 3]) -> bool {
    p.iter().all(|c| c.is_finite())
}

/// Preprocesses one sample given as role → position (missing roles are simply absent).
pub fn hand_sample(
    t_s: f64,
    positions: &BTreeMap<String, [f64; 3]>,
    hand: &HandPoint,
    fixed_object: Option<[f64; 3]>,
) -> Result<HandSample, TrajectoryError> {
    if !t_s.is_finite() {
        return Err(TrajectoryError::NonFinite { role: "t_s".into(), index: 0 });
    }
    if let Some((role, _)) = positions.iter().find(|(_, p)| !finite(p)) {
        return Err(TrajectoryError::NonFinite { role: role.clone(), index: 0 });
    }
    let point = match hand {
        HandPoint::FingertipMean => {
            let tips: Vec<V> = FINGERTIP_ROLES.iter().filter_map(|r| positions.get(*r).copied()).collect();
            if tips.is_empty() {
                positions.get(WRIST_ROLE).copied()
            } else {
                let s = tips.iter().fold([0.0; 3], |acc, p| v3::add(acc, *p));
                Some(v3::scale(s, 1.0 / tips.len() as f64))
            }
        }
        HandPoint::Role(r) => positions.get(r).copied(),
    };
    let Some(point) = point else {
        let wanted = match hand {
            HandPoint::FingertipMean => {
                FINGERTIP_ROLES.iter().chain([WRIST_ROLE].iter()).map(|s| s.to_string()).collect()
            }
            HandPoint::Role(r) => vec![r.clone()],
        };
        return Err(TrajectoryError::MissingHand { wanted });
    };
    let plane =
        match (positions.get(PLANE_ROLES[0]), positions.get(PLANE_ROLES[1]), positions.get(PLANE_ROLES[2])) {
            (Some(a), Some(b), Some(c)) => Some([*a, *b, *c]),
            _ => None,
        };
    Ok(HandSample { t_s, hand: point, object: positions.get(OBJECT_ROLE).copied().or(fixed_object), plane })
}

/// Preprocesses a whole trajectory (validated first); same result as [`hand_sample`] per sample,
/// without building a map per sample.
pub fn hand_samples(traj: &Trajectory, hand: &HandPoint) -> Result<Vec<HandSample>, TrajectoryError> {
    traj.validate()?;
    let get = |r: &str| traj.roles.get(r).map(Vec::as_slice);
    let point_roles: Vec<&[[f64; 3]]> = match hand {
        HandPoint::FingertipMean => {
            let tips: Vec<&[[f64; 3]]> = FINGERTIP_ROLES.iter().filter_map(|r| get(r)).collect();
            if tips.is_empty() {
                get(WRIST_ROLE).into_iter().collect()
            } else {
                tips
            }
        }
        HandPoint::Role(r) => get(r).into_iter().collect(),
    };
    if point_roles.is_empty() {
        // reuse the per-sample path for the error message
        return hand_sample(traj.t_s[0], &traj.sample(0), hand, traj.object).map(|s| vec![s]);
    }
    let plane = match (get(PLANE_ROLES[0]), get(PLANE_ROLES[1]), get(PLANE_ROLES[2])) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let object = get(OBJECT_ROLE);
    let k = 1.0 / point_roles.len() as f64;
    Ok((0..traj.len())
        .map(|i| {
            let sum = point_roles.iter().fold([0.0; 3], |acc, v| v3::add(acc, v[i]));
            HandSample {
                t_s: traj.t_s[i],
                hand: if point_roles.len() == 1 { point_roles[0][i] } else { v3::scale(sum, k) },
                object: object.map(|o| o[i]).or(traj.object),
                plane: plane.map(|[a, b, c]| [a[i], b[i], c[i]]),
            }
        })
        .collect())
}

/// Cylindrical coordinates about the start→object axis (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cylindrical {
    /// Distance from the axis (normalised units).
    pub r: f64,
    /// Angle around the axis, radians; 0 = up, +π/2 = left.
    pub theta: f64,
    /// Coordinate along the axis (0 at the start, 1 at the object).
    pub h: f64,
}

impl Cylindrical {
    /// Of a point in the normalised frame.
    pub fn of(q: [f64; 3]) -> Self {
        Cylindrical { r: q[1].hypot(q[2]), theta: q[1].atan2(q[2]), h: q[0] }
    }

    /// Lateral (`r sin θ`, positive left) and vertical (`r cos θ`, positive up) offsets.
    pub fn transverse(&self) -> (f64, f64) {
        (self.r * self.theta.sin(), self.r * self.theta.cos())
    }
}

/// The normalised reach frame (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Hand at the start of the reach, metres.
    pub origin: [f64; 3],
    /// Object position, metres.
    pub object: [f64; 3],
    /// Rows `e1` (forward), `e2` (left), `e3` (up) in world coordinates.
    pub axes: [[f64; 3]; 3],
    /// Initial hand–object distance, metres.
    pub d0_m: f64,
}

impl Frame {
    /// Frame for a reach from `start` to `object`; errors when `d0 < min_d0_m` or on non-finite input.
    pub fn new(start: [f64; 3], object: [f64; 3], min_d0_m: f64) -> Result<Frame, TrajectoryError> {
        if !finite(&start) || !finite(&object) {
            return Err(TrajectoryError::NonFinite { role: "frame".into(), index: 0 });
        }
        let d = v3::sub(object, start);
        let d0 = v3::norm(d);
        if d0 < min_d0_m.max(f64::MIN_POSITIVE) || d0 < 1e-9 {
            return Err(TrajectoryError::DegenerateStart { d0_m: d0, min_m: min_d0_m });
        }
        let e1 = v3::scale(d, 1.0 / d0);
        let mut up = [0.0, 0.0, 1.0];
        let mut e3 = v3::sub(up, v3::scale(e1, v3::dot(up, e1)));
        if v3::norm(e3) < 1e-6 {
            up = [1.0, 0.0, 0.0];
            e3 = v3::sub(up, v3::scale(e1, v3::dot(up, e1)));
        }
        let e3 = v3::scale(e3, 1.0 / v3::norm(e3));
        let e2 = v3::cross(e3, e1);
        Ok(Frame { origin: start, object, axes: [e1, e2, e3], d0_m: d0 })
    }

    /// World point → normalised frame.
    pub fn to_normalised(&self, p: [f64; 3]) -> [f64; 3] {
        let d = v3::scale(v3::sub(p, self.origin), 1.0 / self.d0_m);
        [v3::dot(self.axes[0], d), v3::dot(self.axes[1], d), v3::dot(self.axes[2], d)]
    }

    /// Normalised frame → world point.
    pub fn to_world(&self, q: [f64; 3]) -> [f64; 3] {
        let mut p = self.origin;
        for (k, axis) in self.axes.iter().enumerate() {
            p = v3::add(p, v3::scale(*axis, q[k] * self.d0_m));
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        v3::dist(a, b) < 1e-12
    }

    #[test]
    fn frame_maps_start_and_object() {
        let f = Frame::new([0.1, 0.2, 0.0], [0.4, -0.1, 0.1], 0.01).expect("frame");
        assert!(close(f.to_normalised([0.1, 0.2, 0.0]), [0.0; 3]));
        assert!(close(f.to_normalised([0.4, -0.1, 0.1]), [1.0, 0.0, 0.0]));
        // orthonormal, right-handed, up has a positive world z component
        for i in 0..3 {
            for j in 0..3 {
                let d = v3::dot(f.axes[i], f.axes[j]);
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!(close(v3::cross(f.axes[0], f.axes[1]), f.axes[2]));
        assert!(f.axes[2][2] > 0.9);
        let p = [0.3, 0.05, 0.2];
        assert!(close(f.to_world(f.to_normalised(p)), p));
    }

    #[test]
    fn level_reach_keeps_vertical_and_left() {
        let f = Frame::new([0.0; 3], [0.5, 0.0, 0.0], 0.01).expect("frame");
        assert!(close(f.axes[2], [0.0, 0.0, 1.0]));
        assert!(close(f.axes[1], [0.0, 1.0, 0.0]));
        let q = f.to_normalised([0.25, 0.1, 0.05]);
        assert!(close(q, [0.5, 0.2, 0.1]));
        let c = Cylindrical::of([0.5, 0.0, 0.2]);
        assert!((c.theta).abs() < 1e-12 && (c.r - 0.2).abs() < 1e-12);
        let (l, v) = Cylindrical::of([0.5, 0.3, 0.0]).transverse();
        assert!((l - 0.3).abs() < 1e-12 && v.abs() < 1e-12);
    }

    #[test]
    fn vertical_axis_and_zero_distance() {
        let f = Frame::new([0.0; 3], [0.0, 0.0, 0.3], 0.01).expect("vertical axis still gives a frame");
        assert!(f.axes.iter().flatten().all(|c| c.is_finite()));
        assert!(matches!(Frame::new([0.1; 3], [0.1; 3], 0.01), Err(TrajectoryError::DegenerateStart { .. })));
        assert!(matches!(Frame::new([f64::NAN; 3], [0.1; 3], 0.01), Err(TrajectoryError::NonFinite { .. })));
    }

    #[test]
    fn hand_point_choices() {
        let mut m = BTreeMap::new();
        m.insert("index".to_string(), [1.0, 0.0, 0.0]);
        m.insert("thumb".to_string(), [0.0, 1.0, 0.0]);
        m.insert("wrist".to_string(), [5.0, 5.0, 5.0]);
        let s = hand_sample(0.0, &m, &HandPoint::FingertipMean, Some([1.0; 3])).expect("sample");
        assert!(close(s.hand, [0.5, 0.5, 0.0]));
        assert_eq!(s.object, Some([1.0; 3]));
        assert!(s.plane.is_none());
        let w = hand_sample(0.0, &m, &HandPoint::Role("wrist".into()), None).expect("wrist");
        assert!(close(w.hand, [5.0; 3]));
        assert!(matches!(
            hand_sample(0.0, &BTreeMap::new(), &HandPoint::FingertipMean, None),
            Err(TrajectoryError::MissingHand { .. })
        ));
        // the batch path agrees with the per-sample path
        let mut t = Trajectory { t_s: vec![0.0, 0.1], object: Some([1.0; 3]), ..Default::default() };
        for (role, p) in &m {
            t.roles.insert(role.clone(), vec![*p, v3::scale(*p, 2.0)]);
        }
        for hp in [HandPoint::FingertipMean, HandPoint::Role("wrist".into())] {
            let batch = hand_samples(&t, &hp).expect("batch");
            for (i, b) in batch.iter().enumerate() {
                assert_eq!(b, &hand_sample(t.t_s[i], &t.sample(i), &hp, t.object).expect("one"));
            }
        }
        let mut only_object = Trajectory { t_s: vec![0.0], object: None, ..Default::default() };
        only_object.roles.insert("object".into(), vec![[0.0; 3]]);
        assert!(matches!(
            hand_samples(&only_object, &HandPoint::FingertipMean),
            Err(TrajectoryError::MissingHand { .. })
        ));
    }
}
