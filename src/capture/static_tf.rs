//! What a session records of its calibrations before any device data: `/tf_static` (the
//! tf2 tree of the tracker->camera calibrations in force) and each calibration as an MCAP
//! metadata record.

use std::collections::BTreeMap;

use crate::calibration;
use crate::catalog::kinds::TRACKER_CAMERA;
use crate::catalog::Calibration;
use crate::config::{self, DeviceConfig, DeviceKind};
use crate::encoding::{Header, TfMessage, TransformStamped};

/// `/tf_static` for the session, a tf2 tree rooted at the tracker frame: for each
/// tracker->camera calibration in force (the newest of each rig), `tracker -> <left camera>`
/// (the inverse of its `camera_from_tracker`: the camera's pose in the tracker frame) and
/// `<left camera> -> <right camera>` from the rig's stereo extrinsics. Camera frames are the
/// camera devices' names (the `frame_id` of their images); a calibrated rig with no camera
/// of that rig in the config keeps the rig's name as its (left camera's) frame.
pub fn static_transforms(
    calibrations: &[Calibration],
    devices: &[DeviceConfig],
    tracker_frame: &str,
    stamp_ns: u64,
) -> Option<TfMessage> {
    let mut newest: BTreeMap<&str, &Calibration> = BTreeMap::new();
    for c in calibrations.iter().filter(|c| c.kind == TRACKER_CAMERA) {
        let entry = newest.entry(c.device.as_str()).or_insert(c);
        if c.id > entry.id {
            *entry = c;
        }
    }
    let camera_of = |rig: &str, side: config::CameraSide| {
        devices.iter().find_map(|d| match &d.kind {
            DeviceKind::Camera(cfg) if cfg.rig.as_deref() == Some(rig) && cfg.side == side => {
                Some(d.name.clone())
            }
            _ => None,
        })
    };
    let transform = |parent: &str, child: String, x: &calibration::rigid::RigidTransform| {
        let [w, i, j, k] = x.quaternion_wxyz();
        TransformStamped {
            header: Header::new(stamp_ns, parent),
            child_frame_id: child,
            translation_m: [x.translation.x, x.translation.y, x.translation.z],
            rotation_xyzw: [i, j, k, w],
        }
    };
    let mut transforms = Vec::new();
    for (rig, c) in newest {
        let Some(camera_from_tracker) = calibration_camera_from_tracker(c) else {
            tracing::error!(
                calibration = c.id,
                "tracker_camera calibration without a usable camera_from_tracker; not in /tf_static"
            );
            continue;
        };
        let left = camera_of(rig, config::CameraSide::Left).unwrap_or_else(|| rig.to_string());
        transforms.push(transform(tracker_frame, left.clone(), &camera_from_tracker.inverse()));
        let Some(right) = camera_of(rig, config::CameraSide::Right) else { continue };
        let stereo = c.params.get("stereo").cloned().map(serde_json::from_value::<calibration::StereoRig>);
        match stereo {
            Some(Ok(s)) => transforms.push(transform(&left, right, &s.right_from_left.inverse())),
            _ => tracing::error!(
                calibration = c.id,
                "no usable stereo extrinsics: {right} is not in /tf_static"
            ),
        }
    }
    (!transforms.is_empty()).then_some(TfMessage { transforms })
}

/// A tracker->camera calibration's `camera_from_tracker` (from its quaternion and translation).
fn calibration_camera_from_tracker(c: &Calibration) -> Option<calibration::rigid::RigidTransform> {
    let x = c.params.get("camera_from_tracker")?;
    let t: [f64; 3] = serde_json::from_value(x.get("translation")?.clone()).ok()?;
    let q: [f64; 4] = serde_json::from_value(x.get("quaternion_wxyz")?.clone()).ok()?;
    if !t.iter().chain(&q).all(|v| v.is_finite()) {
        return None;
    }
    let q = nalgebra::UnitQuaternion::try_new(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]), 1e-9)?;
    Some(calibration::rigid::RigidTransform::new(
        *q.to_rotation_matrix().matrix(),
        nalgebra::Vector3::new(t[0], t[1], t[2]),
    ))
}

/// A calibration as an MCAP metadata record: full parameters and figures as JSON text.
pub fn calibration_metadata(c: &Calibration) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("id".to_string(), c.id.to_string()),
        ("kind".to_string(), c.kind.clone()),
        ("device".to_string(), c.device.clone()),
        ("subject".to_string(), c.subject.clone().unwrap_or_default()),
        ("version".to_string(), c.version.to_string()),
        ("params".to_string(), c.params.to_string()),
        ("quality".to_string(), c.quality.to_string()),
    ])
}
