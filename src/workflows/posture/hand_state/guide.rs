//! Where each frame's hand is looked for: the tracker's fingertips projected through the
//! session's tracker_camera calibration, the truth's bounding box, or nowhere.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Vector3;

use super::{HandStateError, Result};
use crate::archive::trajectory::read_trajectory;
use crate::catalog::Catalog;
use crate::encoding::HandTruth;
use crate::recognition::posture::scene::{BackgroundParams, PixelBox};
use crate::workflows::projection::{calibration_in_force, CameraGeometry};

/// The truth's box is grown by this many pixels to be sure to cover the hand.
const TRUTH_BOX_MARGIN_PX: usize = 6;
/// From the fingertips back to the knuckles and to the wrist, metres: the middle finger and
/// the palm of an adult hand (9.4 and 8.5 cm), with a centimetre to spare for a large hand.
/// Measured against 24 cm back and a 4 cm pad (`recognize posture` on a 60 s session, a
/// model trained on another, every frame): 99.36 % with these, 98.75 % with those.
const KNUCKLES_M: f64 = 0.10;
const WRIST_M: f64 = 0.19;
/// Half the palm's width (7 cm) and a little.
const PALM_HALF_WIDTH_M: f64 = 0.045;
/// Around the projected outline: the hand's thickness, flexed fingers and the calibration.
const HAND_PAD_M: f64 = 0.03;
/// Fingertip roles of the tracker.
const FINGERTIPS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

/// Where each frame's hand is looked for.
pub(super) enum Guide {
    /// The tracker's fingertips through a calibration, per camera device.
    Tracker { calibration: i64, tracker: Tracker, cameras: HashMap<String, CameraProjection> },
    /// The truth's bounding box (evaluation only: recognition never reads the truth).
    Truth,
    /// Nothing says where the hand is (recognition on a session without a calibration in
    /// force): the background is the plain median of the sampled frames and the hand is the
    /// largest region that differs from it.
    Unguided,
}

pub(super) struct CameraProjection {
    camera: crate::calibration::PinholeCamera,
    from_tracker: crate::calibration::rigid::RigidTransform,
}

/// The tracker's fingertip positions over the session.
pub(super) struct Tracker {
    stamps_ns: Vec<u64>,
    tips: Vec<[[f64; 3]; 5]>,
}

impl Tracker {
    fn at(&self, stamp_ns: u64) -> Option<&[[f64; 3]; 5]> {
        let k = self.stamps_ns.partition_point(|&s| s < stamp_ns);
        let best = match (k.checked_sub(1), self.stamps_ns.get(k)) {
            (Some(a), Some(&b)) if stamp_ns - self.stamps_ns[a] > b - stamp_ns => k,
            (Some(a), _) => a,
            (None, Some(_)) => k,
            (None, None) => return None,
        };
        self.tips.get(best)
    }
}

impl Guide {
    /// How far each sampled frame's hand box is grown before the background leaves it out,
    /// as a share of its larger side. The truth's box is tight around the drawn hand: 0.25
    /// ([`BackgroundParams::keep_out_margin`]'s measurement). The tracker's box is padded by
    /// [`HAND_PAD_M`] already, and grown further it covers the spot where the hand rests in
    /// nearly every frame, so the fallback median keeps the hand there: 0 (measured on a 60 s
    /// session, every 10th frame, trained on another, with an outline 24 cm back and a 4 cm pad
    /// and a background of 48 frames, as they were then: 96.7 % with 0, 90.6 % with 0.1,
    /// 84.8 % with 0.25).
    pub(super) fn keep_out_margin(&self) -> f64 {
        match self {
            Guide::Tracker { .. } => 0.0,
            Guide::Truth | Guide::Unguided => BackgroundParams::default().keep_out_margin,
        }
    }

    pub(super) fn describe(&self) -> String {
        match self {
            Guide::Tracker { calibration, .. } => {
                format!("tracker fingertips through calibration {calibration}")
            }
            Guide::Truth => "truth bounding box (no tracker_camera calibration in force)".into(),
            Guide::Unguided => "none (no tracker_camera calibration in force): the largest region \
                                differing from a plain median background"
                .into(),
        }
    }

    /// The box the hand is in, in a frame of `device` at `stamp_ns`.
    pub(super) fn hand_box(
        &self,
        device: &str,
        stamp_ns: u64,
        truth: Option<&HandTruth>,
        width: usize,
        height: usize,
    ) -> Option<PixelBox> {
        match self {
            Guide::Unguided => None,
            Guide::Truth => truth?.bbox().map(|[x0, y0, x1, y1]| {
                let m = TRUTH_BOX_MARGIN_PX;
                let b = [x0 as usize, y0 as usize, x1 as usize, y1 as usize];
                [
                    b[0].saturating_sub(m),
                    b[1].saturating_sub(m),
                    (b[2] + m).min(width - 1),
                    (b[3] + m).min(height - 1),
                ]
            }),
            Guide::Tracker { tracker, cameras, .. } => {
                let cam = cameras.get(device)?;
                let outline = hand_outline(tracker.at(stamp_ns)?);
                let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
                let mut depth = 0.0;
                for p in &outline {
                    let c = cam.from_tracker.apply(p);
                    let uv = cam.camera.project(&c).ok()?;
                    depth += c.z / outline.len() as f64;
                    b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
                }
                let pad = cam.camera.fx * HAND_PAD_M / depth.max(0.05);
                let (x0, y0) = ((b[0] - pad).floor().max(0.0), (b[1] - pad).floor().max(0.0));
                let (x1, y1) = (
                    (b[2] + pad).ceil().min(width as f64 - 1.0),
                    (b[3] + pad).ceil().min(height as f64 - 1.0),
                );
                (x0 <= x1 && y0 <= y1).then_some([x0 as usize, y0 as usize, x1 as usize, y1 as usize])
            }
        }
    }
}

/// Points that outline a hand, in the tracker frame, from its five fingertips (thumb first):
/// the tips, and where the knuckles and the wrist lie. The tracker gives positions only; the
/// way back to the wrist is the thumb's side of the line through the index and little tips,
/// away from the fingers (the thumb's tip sits about 4 cm behind the others, along the hand),
/// and the knuckles and the wrist are [`KNUCKLES_M`] and [`WRIST_M`] back, each
/// [`PALM_HALF_WIDTH_M`] to either side. When the tips are degenerate (all on one line),
/// every point within [`WRIST_M`] of them is the hand's (a cube around them).
fn hand_outline(tips: &[[f64; 3]; 5]) -> Vec<Vector3<f64>> {
    let tips: Vec<Vector3<f64>> = tips.iter().map(|p| Vector3::from(*p)).collect();
    let fingers = (tips[1] + tips[2] + tips[3] + tips[4]) / 4.0;
    let across = tips[4] - tips[1];
    let back =
        (tips[0] - fingers) - across * ((tips[0] - fingers).dot(&across) / across.norm_squared().max(1e-12));
    let mut out = tips.clone();
    if across.norm() < 1e-3 || back.norm() < 1e-3 || !back.iter().chain(across.iter()).all(|v| v.is_finite())
    {
        for k in 0..8 {
            let corner = Vector3::new(
                if k & 1 == 0 { -WRIST_M } else { WRIST_M },
                if k & 2 == 0 { -WRIST_M } else { WRIST_M },
                if k & 4 == 0 { -WRIST_M } else { WRIST_M },
            );
            out.push(fingers + corner);
        }
        return out;
    }
    let (back, side) = (back.normalize(), across.normalize());
    for along in [KNUCKLES_M, WRIST_M] {
        for s in [-PALM_HALF_WIDTH_M, PALM_HALF_WIDTH_M] {
            out.push(fingers + back * along + side * s);
        }
    }
    out
}

/// The tracker guide when the session had a tracker_camera calibration in force and its
/// tracker has the five fingertips; otherwise `fallback`.
pub(super) fn guide_for(
    catalog: &Catalog,
    session: &str,
    path: &Path,
    devices: &[String],
    right: &[String],
    fallback: Guide,
) -> Result<Guide> {
    let Some(calibration) = calibration_in_force(catalog, session)? else { return Ok(fallback) };
    let geometry = CameraGeometry::of(&calibration)
        .map_err(|message| HandStateError::Calibration { id: calibration.id, message })?;
    let traj = read_trajectory(path, None)
        .map_err(|e| HandStateError::Tracker { message: e.to_string(), path: path.to_path_buf() })?;
    let roles: Vec<&Vec<[f64; 3]>> =
        FINGERTIPS.iter().filter_map(|r| traj.trajectory.roles.get(*r)).collect();
    if roles.len() != FINGERTIPS.len() {
        return Ok(fallback);
    }
    let n = traj.trajectory.t_s.len();
    let stamps_ns = traj.trajectory.t_s.iter().map(|s| traj.t0_ns + (s * 1e9).round() as u64).collect();
    let tips =
        (0..n).map(|i| std::array::from_fn(|k| roles[k].get(i).copied().unwrap_or_default())).collect();
    let cameras = devices
        .iter()
        .map(|device| {
            let (camera, from_tracker) = geometry.camera(right.contains(device));
            (device.clone(), CameraProjection { camera, from_tracker })
        })
        .collect();
    Ok(Guide::Tracker { calibration: calibration.id, tracker: Tracker { stamps_ns, tips }, cameras })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outline_reaches_back_from_the_tips_to_the_wrist() {
        // The motion model's fingertip layout of an average hand (x along the fingers from
        // the knuckles, y towards the thumb, z out of the back), turned and moved.
        let layout = [
            [0.045, 0.055, -0.025],
            [0.085, 0.028, -0.010],
            [0.095, 0.005, -0.010],
            [0.088, -0.017, -0.010],
            [0.072, -0.036, -0.008],
        ];
        let turn = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 1.1);
        let at = Vector3::new(0.4, -0.1, 0.2);
        let tips: [[f64; 3]; 5] = std::array::from_fn(|k| {
            let p = turn * Vector3::from(layout[k]) + at;
            [p.x, p.y, p.z]
        });
        let outline = hand_outline(&tips);
        assert_eq!(outline.len(), 9);
        // the wrist lies behind the knuckle line (the hand frame's origin), about 10 cm back
        // along -x whatever the pose; positions alone tilt "back" ~10° towards the thumb and
        // ~15° towards the palm (by hand: x -0.095, y 0.030, z -0.059), which the pad absorbs
        let local: Vec<Vector3<f64>> = outline.iter().map(|p| turn.inverse() * (p - at)).collect();
        let wrist = (local[7] + local[8]) / 2.0;
        assert!(wrist.x < -0.07 && wrist.x > -0.13, "wrist at {wrist:?}");
        assert!(wrist.y.abs() < 0.05 && wrist.z.abs() < 0.07, "wrist at {wrist:?}");
        assert!((local[7] - local[8]).norm() > 0.089, "the wrist's two sides {:?}", &local[7..9]);
        // degenerate tips (all at one point) give a cube around them
        let same = [[0.1, 0.2, 0.3]; 5];
        let cube = hand_outline(&same);
        assert_eq!(cube.len(), 13);
        assert!(cube.iter().all(|p| (p - Vector3::new(0.1, 0.2, 0.3)).amax() <= WRIST_M + 1e-12));
    }
}
