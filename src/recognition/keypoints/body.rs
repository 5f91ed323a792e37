//! Synthetic body silhouettes from an articulated capsule model (frontal view), with exact joints.
//!
//! Model (body units ≈ pixels at scale 1, origin at the pelvis, y up): torso as two capsules
//! (radius 10) from the hips to the shoulders' level, neck, head disk (radius 11), upper arms
//! (28, radius 5), forearms (26, radius 4), hand disks (radius 5.5) at the wrists, thighs
//! (38, radius 7), shins (36, radius 6). Pose angles are abductions measured from straight down
//! (0° hanging, 90° horizontal outwards, 180° straight up) plus elbow / knee flexion. The hand
//! keypoint is the far end of the hand disk, the head keypoint the top of the head; shoulders and
//! elbows are the joint centres (inside the silhouette, hence projected, see the parent module).
//!
//! Families (seeded uniform angles):
//! * [`PoseFamily::ArmsDown`] (standing / walking): arm abduction 12–40°, elbow flexion 0–35°,
//!   leg abduction 0–20°;
//! * [`PoseFamily::ArmsRaised`] (reaching up / sideways): arm abduction 70–165°, elbow flexion
//!   0–45°, leg abduction 5–25°.

use serde::{Deserialize, Serialize};

use super::N_KEYPOINTS;
use crate::posture::rng::SplitMix64;
use crate::posture::Mask;

/// Pose family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PoseFamily {
    ArmsDown,
    ArmsRaised,
}

/// Joint angles (degrees) and placement of one pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyPose {
    pub arm_abduction: [f64; 2],
    pub elbow_flexion: [f64; 2],
    pub leg_abduction: [f64; 2],
    pub knee_flexion: [f64; 2],
    pub scale: f64,
    /// Pelvis position in the image.
    pub pelvis: [f64; 2],
}

/// Rendering parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderParams {
    pub width: usize,
    pub height: usize,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self { width: 200, height: 240 }
    }
}

/// A rendered silhouette and its keypoints (image coordinates, order of [`super::ALL_KEYPOINTS`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BodySample {
    pub pose: BodyPose,
    pub mask: Mask,
    pub keypoints: [[f64; 2]; N_KEYPOINTS],
}

/// A random pose of a family.
pub fn random_pose(family: PoseFamily, rng: &mut SplitMix64, rp: &RenderParams) -> BodyPose {
    let (arm, elbow, leg) = match family {
        PoseFamily::ArmsDown => ((12.0, 40.0), (0.0, 35.0), (0.0, 20.0)),
        PoseFamily::ArmsRaised => ((70.0, 165.0), (0.0, 45.0), (5.0, 25.0)),
    };
    let mut r = |lo: f64, hi: f64| rng.range(lo, hi);
    let arm_abduction = [r(arm.0, arm.1), r(arm.0, arm.1)];
    let elbow_flexion = [r(elbow.0, elbow.1), r(elbow.0, elbow.1)];
    let leg_abduction = [r(leg.0, leg.1), r(leg.0, leg.1)];
    let knee_flexion = [r(0.0, 15.0), r(0.0, 15.0)];
    let scale = r(0.9, 1.1);
    let pelvis = [rp.width as f64 / 2.0 + r(-8.0, 8.0), rp.height as f64 * 0.55 + r(-6.0, 6.0)];
    BodyPose { arm_abduction, elbow_flexion, leg_abduction, knee_flexion, scale, pelvis }
}

struct Capsule {
    a: [f64; 2],
    b: [f64; 2],
    r: f64,
}

fn dist_to_segment(p: [f64; 2], c: &Capsule) -> f64 {
    let (vx, vy) = (c.b[0] - c.a[0], c.b[1] - c.a[1]);
    let (wx, wy) = (p[0] - c.a[0], p[1] - c.a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 { ((wx * vx + wy * vy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    ((wx - t * vx).powi(2) + (wy - t * vy).powi(2)).sqrt()
}

/// Renders a pose.
pub fn render(pose: &BodyPose, rp: &RenderParams) -> BodySample {
    let s = pose.scale;
    // body coordinates (y up) → image
    let img = |p: [f64; 2]| [pose.pelvis[0] + s * p[0], pose.pelvis[1] - s * p[1]];
    let dir = |deg: f64, side: f64| {
        let a = deg.to_radians();
        [side * a.sin(), -a.cos()]
    };
    let add = |p: [f64; 2], d: [f64; 2], l: f64| [p[0] + d[0] * l, p[1] + d[1] * l];
    let mut caps = vec![
        Capsule { a: img([-7.0, 4.0]), b: img([-8.0, 44.0]), r: 10.0 * s },
        Capsule { a: img([7.0, 4.0]), b: img([8.0, 44.0]), r: 10.0 * s },
        Capsule { a: img([0.0, 44.0]), b: img([0.0, 56.0]), r: 5.0 * s },
        Capsule { a: img([0.0, 68.0]), b: img([0.0, 68.0]), r: 11.0 * s },
    ];
    let mut kp = [[0.0; 2]; N_KEYPOINTS];
    kp[0] = img([0.0, 79.0]);
    for (k, side) in [(0usize, -1.0f64), (1, 1.0)] {
        let shoulder = [side * 17.0, 47.0];
        let d1 = dir(pose.arm_abduction[k], side);
        let elbow = add(shoulder, d1, 28.0);
        // flexion bends the forearm further outwards/upwards
        let d2 = dir(pose.arm_abduction[k] + pose.elbow_flexion[k], side);
        let wrist = add(elbow, d2, 26.0);
        let tip = add(wrist, d2, 5.5);
        caps.push(Capsule { a: img(shoulder), b: img(elbow), r: 5.0 * s });
        caps.push(Capsule { a: img(elbow), b: img(wrist), r: 4.0 * s });
        caps.push(Capsule { a: img(wrist), b: img(wrist), r: 5.5 * s });
        kp[1 + k] = img(shoulder);
        kp[3 + k] = img(elbow);
        kp[5 + k] = img(tip);
        let hip = [side * 9.0, 0.0];
        let l1 = dir(pose.leg_abduction[k], side);
        let knee = add(hip, l1, 38.0);
        let l2 = dir(pose.leg_abduction[k] - pose.knee_flexion[k], side);
        let foot = add(knee, l2, 36.0);
        caps.push(Capsule { a: img(hip), b: img(knee), r: 7.0 * s });
        caps.push(Capsule { a: img(knee), b: img(foot), r: 6.0 * s });
    }
    let mut mask = Mask::new(rp.width, rp.height);
    for c in &caps {
        let x0 = (c.a[0].min(c.b[0]) - c.r).floor().max(0.0) as usize;
        let x1 = ((c.a[0].max(c.b[0]) + c.r).ceil().max(0.0) as usize).min(rp.width.saturating_sub(1));
        let y0 = (c.a[1].min(c.b[1]) - c.r).floor().max(0.0) as usize;
        let y1 = ((c.a[1].max(c.b[1]) + c.r).ceil().max(0.0) as usize).min(rp.height.saturating_sub(1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                if dist_to_segment([x as f64, y as f64], c) <= c.r {
                    mask.set(x, y, true);
                }
            }
        }
    }
    BodySample { pose: *pose, mask, keypoints: kp }
}

/// `count` seeded random silhouettes of a family.
pub fn generate(family: PoseFamily, count: usize, seed: u64, rp: &RenderParams) -> Vec<BodySample> {
    let mut rng = SplitMix64::new(seed);
    (0..count).map(|_| render(&random_pose(family, &mut rng, rp), rp)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_inside_the_frame() {
        let rp = RenderParams::default();
        for fam in [PoseFamily::ArmsDown, PoseFamily::ArmsRaised] {
            for s in generate(fam, 5, 3, &rp) {
                assert!(s.mask.count() > 2000);
                for k in s.keypoints {
                    assert!(k[0] > 0.0 && k[1] > 0.0 && k[0] < 200.0 && k[1] < 240.0, "{k:?}");
                }
            }
        }
        assert_eq!(generate(PoseFamily::ArmsDown, 2, 9, &rp), generate(PoseFamily::ArmsDown, 2, 9, &rp));
    }
}
