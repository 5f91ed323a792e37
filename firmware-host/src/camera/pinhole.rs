//! The emulated cameras' pinhole + plumb-bob camera, and the emulator's default pose.
//!
//! The camera itself is the calibration crate's ([`calibration::pinhole`]): the emulated
//! cameras render through the same model the calibration fits. Re-exported here under the
//! names this crate's users know (`StereoRig` is `calibration::pinhole::PinholeRig`). The
//! pose of the default camera relative to the tracker is the emulator's own choice and
//! stays here.

pub use calibration::pinhole::{
    camera_info, stereo_camera_info, CameraInfo, Isometry, Pinhole, PinholeRig as StereoRig,
    DEFAULT_BASELINE_M, DEFAULT_FOCAL_PX, DEFAULT_HEIGHT, DEFAULT_WIDTH, MIN_DEPTH_M,
};

/// The emulator's default camera pose: `camera_from_tracker` of the (left) camera.
///
/// The camera stands across the table from the subject, 0.90 m forward along the
/// tracker x axis, 0.15 m to the subject's right and 0.45 m above the tracker origin,
/// looking down (~28°) at `(0.175, 0, 0.06)`, halfway between the motion model's
/// default rest position `(0, 0, 0.04)` and object `(0.35, 0, 0.05)`. The reach then
/// runs towards the camera: the object is 0.69 m and the rest position 1.00 m deep,
/// and every station of the default workspace (fingertips at rest and in the grasp, via
/// points, both approaches) stays 0.55–1.05 m in front of the camera and inside a
/// 640×480 f = 700 px image for both cameras of the default rig (the right camera sits
/// 9 cm further along the camera's x axis).
pub fn default_camera_from_tracker() -> Isometry {
    Isometry::look_at(DEFAULT_CAMERA_EYE, DEFAULT_CAMERA_TARGET, [0.0, 0.0, 1.0])
        .unwrap_or(Isometry::IDENTITY)
}

/// Position of the default (left) camera in the tracker frame, metres.
pub const DEFAULT_CAMERA_EYE: [f64; 3] = [0.90, -0.15, 0.45];
/// Point the default camera looks at, tracker frame, metres.
pub const DEFAULT_CAMERA_TARGET: [f64; 3] = [0.175, 0.0, 0.06];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_wand_position_is_seen_by_both_cameras() {
        use crate::motion::WandConfig;
        let rig = StereoRig::default();
        let left_from_tracker = default_camera_from_tracker();
        for seed in 0..20 {
            for p in WandConfig::default().positions(seed) {
                let c = left_from_tracker.transform_point(p);
                let (l, r) = rig.project(c);
                for uv in [l, r] {
                    let uv = uv.expect("in front of the camera");
                    assert!(
                        uv[0] > 30.0 && uv[0] < 610.0 && uv[1] > 30.0 && uv[1] < 450.0,
                        "{p:?} -> {uv:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn default_pose_sees_the_workspace_at_the_documented_depths() {
        use crate::motion::{trial, Approach, MotionConfig, SubjectParams};
        let cam_from_tracker = default_camera_from_tracker();
        let rig = StereoRig::default();
        let object = cam_from_tracker.transform_point([0.35, 0.0, 0.05]);
        let rest = cam_from_tracker.transform_point([0.0, 0.0, 0.04]);
        assert!((object[2] - 0.69).abs() < 0.01, "object depth {}", object[2]);
        assert!((rest[2] - 1.00).abs() < 0.01, "rest depth {}", rest[2]);
        let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for approach in [Approach::Top, Approach::Side] {
            for subject in 0..4 {
                let cfg = MotionConfig {
                    approach,
                    subject: SubjectParams::sample(subject),
                    ..MotionConfig::default()
                };
                for index in 0..4 {
                    for (_, poses) in trial(&cfg, index, 20.0).samples {
                        for p in poses {
                            let c = cam_from_tracker.transform_point(p.position_m);
                            zmin = zmin.min(c[2]);
                            zmax = zmax.max(c[2]);
                            let (l, r) = rig.project(c);
                            for uv in [l.unwrap(), r.unwrap()] {
                                assert!(
                                    uv[0] > 10.0 && uv[0] < 630.0 && uv[1] > 10.0 && uv[1] < 470.0,
                                    "{} at {uv:?}",
                                    p.role
                                );
                            }
                        }
                    }
                }
            }
        }
        assert!(zmin > 0.55 && zmax < 1.05, "depths {zmin}..{zmax}");
    }
}
