//! The pinhole + plumb-bob camera as plain data (`[f64; N]` arrays): what the emulated
//! cameras render through and the drivers describe, a rigid transform, a stereo pair and the
//! ROS `CameraInfo` fields.
//!
//! The calibration math ([`crate::camera`]) works on `nalgebra` types with Jacobians; both
//! distort through the one plumb-bob implementation ([`Distortion::distort`]) and a
//! [`Pinhole`] converts to a [`PinholeCamera`] (`From`), so values are handed across
//! unchanged. Conventions:
//!
//! * Camera frame as in OpenCV/ROS optical frames: x right, y down, z forward, metres.
//! * Pixel centres sit at integer coordinates; the image spans `-0.5 ..= width - 0.5`.
//! * `right_from_left` maps left-camera coordinates to right-camera coordinates
//!   (`p_right = R · p_left + t`, OpenCV's `R`, `T`), so a rectified pair with the right
//!   camera `B` metres to the right of the left one has `t = (−B, 0, 0)`.
//!
//! Defaults (the emulated rig, see [`PinholeRig::default`]): 640×480, f = 700 px (a ~49°
//! horizontal field of view, typical of a USB webcam at VGA), principal point `(320, 240)`,
//! no distortion, a rectified pair with a 9 cm baseline. At the workspace depth of 0.6–1.0 m
//! that gives disparities of 63–105 px.

use crate::camera::{Distortion, PinholeCamera};
use crate::vec3::{cross, flat3, mat_mul, mat_vec, norm, normalize, sub, transpose, Mat3, MAT3_IDENTITY};
use serde::{Deserialize, Serialize};

/// Default image width of the emulated cameras, pixels.
pub const DEFAULT_WIDTH: u32 = 640;
/// Default image height of the emulated cameras, pixels.
pub const DEFAULT_HEIGHT: u32 = 480;
/// Default focal length of the emulated cameras, pixels.
pub const DEFAULT_FOCAL_PX: f64 = 700.0;
/// Default stereo baseline of the emulated rig, metres.
pub const DEFAULT_BASELINE_M: f64 = 0.09;
/// Points closer to the camera plane than this (metres) do not project.
pub const MIN_DEPTH_M: f64 = 1e-6;

/// A pinhole camera with plumb-bob (Brown–Conrady) distortion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// `k1 k2 p1 p2 k3`, in the order of ROS `D` and OpenCV.
    pub distortion: [f64; 5],
}

impl Default for Pinhole {
    /// 640×480, f = 700 px, principal point at the centre, no distortion.
    fn default() -> Self {
        Pinhole::ideal(DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FOCAL_PX)
    }
}

impl Pinhole {
    /// A distortion-free camera with square pixels and the principal point at
    /// `(width / 2, height / 2)` (the calibration module's convention).
    pub fn ideal(width: u32, height: u32, focal_px: f64) -> Pinhole {
        Pinhole {
            width,
            height,
            fx: focal_px,
            fy: focal_px,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            distortion: [0.0; 5],
        }
    }

    /// The camera matrix `K`, row-major.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// Applies the plumb-bob model to normalised coordinates `(x/z, y/z)` (the one
    /// implementation, [`Distortion::distort`]).
    pub fn distort(&self, xy: [f64; 2]) -> [f64; 2] {
        Distortion::from_coefficients(self.distortion).distort(xy)
    }

    /// Pixel of a point given in this camera's frame (metres), with distortion.
    ///
    /// `None` for points on or behind the camera plane (`z ≤` [`MIN_DEPTH_M`]) or with
    /// non-finite coordinates. Points outside the field of view still project; check
    /// [`Pinhole::contains`] when that matters.
    pub fn project(&self, point_in_camera: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = point_in_camera;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) || z <= MIN_DEPTH_M {
            return None;
        }
        let [xd, yd] = self.distort([x / z, y / z]);
        let uv = [self.fx * xd + self.cx, self.fy * yd + self.cy];
        uv.iter().all(|v| v.is_finite()).then_some(uv)
    }

    /// Whether a pixel position lies inside the image (pixel-centre convention).
    pub fn contains(&self, uv: [f64; 2]) -> bool {
        uv[0] >= -0.5
            && uv[1] >= -0.5
            && uv[0] <= f64::from(self.width) - 0.5
            && uv[1] <= f64::from(self.height) - 0.5
    }
}

/// A rigid transform `p_to = rotation · p_from + translation` (metres).
///
/// Named `to_from_from` at use sites, e.g. `camera_from_tracker` maps tracker-frame
/// points into the camera frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Isometry {
    /// Rotation matrix, rows.
    pub rotation: Mat3,
    /// Translation, metres.
    pub translation: [f64; 3],
}

impl Default for Isometry {
    fn default() -> Self {
        Isometry::IDENTITY
    }
}

impl Isometry {
    /// The identity transform.
    pub const IDENTITY: Isometry = Isometry { rotation: MAT3_IDENTITY, translation: [0.0; 3] };

    /// A pure translation.
    pub fn from_translation(translation: [f64; 3]) -> Isometry {
        Isometry { rotation: MAT3_IDENTITY, translation }
    }

    /// `camera_from_world` of a camera at `eye` looking at `target` with `up` roughly
    /// up in the image (world coordinates). Camera axes follow the optical-frame
    /// convention: x right, y down, z towards `target`.
    ///
    /// `None` if `eye == target` or `up` is parallel to the viewing direction.
    pub fn look_at(eye: [f64; 3], target: [f64; 3], up: [f64; 3]) -> Option<Isometry> {
        let forward = sub(target, eye);
        if norm(forward) < 1e-12 {
            return None;
        }
        let forward = normalize(forward);
        let right = cross(forward, up);
        if norm(right) < 1e-9 {
            return None;
        }
        let right = normalize(right);
        let down = cross(forward, right);
        let rotation = [right, down, forward];
        let t = mat_vec(&rotation, eye);
        Some(Isometry { rotation, translation: [-t[0], -t[1], -t[2]] })
    }

    /// Maps a point: `rotation · p + translation`.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = mat_vec(&self.rotation, p);
        [r[0] + self.translation[0], r[1] + self.translation[1], r[2] + self.translation[2]]
    }

    /// Rotates a direction (no translation).
    pub fn transform_vector(&self, v: [f64; 3]) -> [f64; 3] {
        mat_vec(&self.rotation, v)
    }

    /// `self ∘ other`: applies `other` first. `a_from_b.compose(&b_from_c)` is `a_from_c`.
    pub fn compose(&self, other: &Isometry) -> Isometry {
        Isometry {
            rotation: mat_mul(&self.rotation, &other.rotation),
            translation: self.transform_point(other.translation),
        }
    }

    /// The inverse transform (assumes `rotation` is orthonormal).
    pub fn inverse(&self) -> Isometry {
        let rt = transpose(&self.rotation);
        let t = mat_vec(&rt, self.translation);
        Isometry { rotation: rt, translation: [-t[0], -t[1], -t[2]] }
    }

    /// Largest deviation of `RᵀR` from the identity (0 for an exact rotation).
    pub fn orthonormality_error(&self) -> f64 {
        let rtr = mat_mul(&transpose(&self.rotation), &self.rotation);
        let mut worst = 0.0f64;
        for (r, row) in rtr.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let id = if r == c { 1.0 } else { 0.0 };
                worst = worst.max((v - id).abs());
            }
        }
        worst
    }
}

/// Two cameras with known relative pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinholeRig {
    /// Left (reference) camera.
    pub left: Pinhole,
    /// Right camera.
    pub right: Pinhole,
    /// Maps left-camera coordinates to right-camera coordinates.
    pub right_from_left: Isometry,
}

impl Default for PinholeRig {
    /// Two [`Pinhole::default`] cameras, rectified, 9 cm baseline.
    fn default() -> Self {
        PinholeRig::rectified(Pinhole::default(), DEFAULT_BASELINE_M)
    }
}

impl PinholeRig {
    /// An already rectified pair: identical cameras, the right one `baseline_m` metres
    /// along +x of the left (`right_from_left = (I, (−B, 0, 0))`).
    pub fn rectified(camera: Pinhole, baseline_m: f64) -> PinholeRig {
        PinholeRig {
            left: camera.clone(),
            right: camera,
            right_from_left: Isometry::from_translation([-baseline_m, 0.0, 0.0]),
        }
    }

    /// Distance between the camera centres, metres.
    pub fn baseline_m(&self) -> f64 {
        norm(self.right_from_left.translation)
    }

    /// Pixels of a left-camera-frame point in both images.
    pub fn project(&self, point_in_left: [f64; 3]) -> (Option<[f64; 2]>, Option<[f64; 2]>) {
        let right = self.right_from_left.transform_point(point_in_left);
        (self.left.project(point_in_left), self.right.project(right))
    }
}

/// The calibration fields of ROS `sensor_msgs/CameraInfo` (row-major arrays): the one
/// definition the emulated cameras, the calibration math and the recorded message share.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Always `"plumb_bob"`.
    pub distortion_model: String,
    /// `k1 k2 p1 p2 k3` (five entries).
    pub d: Vec<f64>,
    /// Intrinsic matrix `K` of the raw image.
    pub k: [f64; 9],
    /// Rectification rotation `R` (rectified-from-camera).
    pub r: [f64; 9],
    /// Projection matrix `P` of the rectified image; `P[3] = −fx'·B` for the right camera.
    pub p: [f64; 12],
}

/// Monocular `CameraInfo`: `R = I`, `P = [K | 0]`.
pub fn camera_info(camera: &Pinhole) -> CameraInfo {
    PinholeCamera::from(camera).camera_info()
}

impl From<&Pinhole> for PinholeCamera {
    /// The same camera with zero skew and no stored rectification.
    fn from(p: &Pinhole) -> PinholeCamera {
        PinholeCamera {
            distortion: Distortion::from_coefficients(p.distortion),
            ..PinholeCamera::new(p.width, p.height, p.fx, p.fy, p.cx, p.cy)
        }
    }
}

/// `CameraInfo` of both cameras of a stereo pair, rectified.
///
/// The rectified frame has its x axis along the baseline and its z axis as close to the
/// left camera's optical axis as that allows (Fusiello's construction); both rectified
/// images share `fx' = fy' =` the mean of the four focal lengths and the mean principal
/// point. For an already rectified rig (`R = I`, `t = (−B, 0, 0)`) this gives `R = I`
/// for both cameras, the cameras' own `K` in `P` when they are identical, and
/// `P_right[3] = −fx·B`. A zero baseline falls back to the monocular fields.
pub fn stereo_camera_info(rig: &PinholeRig) -> (CameraInfo, CameraInfo) {
    let mut left = camera_info(&rig.left);
    let mut right = camera_info(&rig.right);
    let baseline = rig.baseline_m();
    if baseline.is_nan() || baseline <= 1e-12 {
        return (left, right);
    }
    let rfl = &rig.right_from_left;
    let t = rfl.translation;
    if rfl.rotation == MAT3_IDENTITY && t[1] == 0.0 && t[2] == 0.0 && t[0] < 0.0 {
        // Already rectified: keep R = I exactly rather than a normalised approximation.
        let f = (rig.left.fx + rig.left.fy + rig.right.fx + rig.right.fy) / 4.0;
        let (cx, cy) = ((rig.left.cx + rig.right.cx) / 2.0, (rig.left.cy + rig.right.cy) / 2.0);
        left.p = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        right.p = [f, 0.0, cx, -f * baseline, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        return (left, right);
    }
    // Right camera centre in left coordinates: c = −Rᵀ t.
    let c_right = rig.right_from_left.inverse().translation;
    let x = normalize(c_right);
    let left_z = [0.0, 0.0, 1.0];
    let mut y = cross(left_z, x);
    if norm(y) < 1e-9 {
        // Baseline along the optical axis: no meaningful rectification; keep the left y.
        y = [0.0, 1.0, 0.0];
    }
    let y = normalize(y);
    let z = cross(x, y);
    let rect_from_left: Mat3 = [x, y, z];
    let left_from_right = transpose(&rig.right_from_left.rotation);
    let rect_from_right = mat_mul(&rect_from_left, &left_from_right);
    let f = (rig.left.fx + rig.left.fy + rig.right.fx + rig.right.fy) / 4.0;
    let cx = (rig.left.cx + rig.right.cx) / 2.0;
    let cy = (rig.left.cy + rig.right.cy) / 2.0;
    left.r = flat3(&rect_from_left);
    right.r = flat3(&rect_from_right);
    left.p = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    right.p = [f, 0.0, cx, -f * baseline, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    (left, right)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projects_centre_and_offsets() {
        let cam = Pinhole::default();
        assert_eq!(cam.project([0.0, 0.0, 1.0]), Some([320.0, 240.0]));
        let uv = cam.project([0.1, -0.05, 0.7]).unwrap();
        assert!((uv[0] - (320.0 + 100.0)).abs() < 1e-9);
        assert!((uv[1] - (240.0 - 50.0)).abs() < 1e-9);
        assert_eq!(cam.project([0.0, 0.0, 0.0]), None);
        assert_eq!(cam.project([0.0, 0.0, -1.0]), None);
        assert_eq!(cam.project([f64::NAN, 0.0, 1.0]), None);
        assert!(cam.contains([-0.5, 479.5]));
        assert!(!cam.contains([640.0, 0.0]));
    }

    #[test]
    fn plumb_bob_matches_hand_computation() {
        let cam = Pinhole { distortion: [-0.2, 0.05, 0.001, -0.002, 0.01], ..Pinhole::default() };
        let (x, y) = (0.2, -0.1);
        let r2: f64 = x * x + y * y;
        let radial = 1.0 - 0.2 * r2 + 0.05 * r2 * r2 + 0.01 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * 0.001 * x * y - 0.002 * (r2 + 2.0 * x * x);
        let yd = y * radial + 0.001 * (r2 + 2.0 * y * y) + 2.0 * -0.002 * x * y;
        let uv = cam.project([x, y, 1.0]).unwrap();
        assert!((uv[0] - (700.0 * xd + 320.0)).abs() < 1e-9);
        assert!((uv[1] - (700.0 * yd + 240.0)).abs() < 1e-9);
    }

    #[test]
    fn isometry_algebra() {
        let a = Isometry::look_at([1.0, -0.5, 0.4], [0.0, 0.1, 0.0], [0.0, 0.0, 1.0]).unwrap();
        assert!(a.orthonormality_error() < 1e-12);
        let p = [0.3, -0.2, 0.9];
        let back = a.inverse().transform_point(a.transform_point(p));
        for i in 0..3 {
            assert!((back[i] - p[i]).abs() < 1e-12);
        }
        let id = a.compose(&a.inverse());
        assert!(id.orthonormality_error() < 1e-12);
        assert!(norm(id.translation) < 1e-12);
        // The target lies on the optical axis, in front of the camera.
        let t = a.transform_point([0.0, 0.1, 0.0]);
        assert!(t[0].abs() < 1e-12 && t[1].abs() < 1e-12 && t[2] > 0.0);
        // World up appears as image up (negative camera y).
        assert!(a.transform_vector([0.0, 0.0, 1.0])[1] < 0.0);
        assert!(Isometry::look_at([0.0; 3], [0.0; 3], [0.0, 0.0, 1.0]).is_none());
        assert!(Isometry::look_at([0.0; 3], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn camera_info_of_rectified_rig() {
        let rig = PinholeRig::default();
        let (l, r) = stereo_camera_info(&rig);
        assert_eq!(l.distortion_model, "plumb_bob");
        assert_eq!(l.d.len(), 5);
        assert_eq!(l.k, [700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0]);
        assert_eq!(l.r, flat3(&MAT3_IDENTITY));
        assert_eq!(r.r, flat3(&MAT3_IDENTITY));
        assert_eq!(l.p, [700.0, 0.0, 320.0, 0.0, 0.0, 700.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        assert!((r.p[3] + 700.0 * 0.09).abs() < 1e-9);
        assert_eq!(camera_info(&rig.left).p[3], 0.0);
    }

    #[test]
    fn rectification_aligns_rows_of_a_rotated_rig() {
        // Right camera toed in by 5° about y and offset slightly down.
        let (s, c) = 5f64.to_radians().sin_cos();
        let rot = [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]];
        let rfl = Isometry { rotation: rot, translation: [-0.09, 0.004, 0.002] };
        let rig = PinholeRig { left: Pinhole::default(), right: Pinhole::default(), right_from_left: rfl };
        let (l, r) = stereo_camera_info(&rig);
        let m = |a: &[f64; 9]| [[a[0], a[1], a[2]], [a[3], a[4], a[5]], [a[6], a[7], a[8]]];
        let (rl, rr) = (m(&l.r), m(&r.r));
        for p in [[0.1, 0.05, 0.8], [-0.2, -0.1, 1.2]] {
            let pl = mat_vec(&rl, p);
            let pr = mat_vec(&rr, rfl.transform_point(p));
            let vl = l.p[5] * pl[1] / pl[2] + l.p[6];
            let vr = r.p[5] * pr[1] / pr[2] + r.p[6];
            assert!((vl - vr).abs() < 1e-9, "rows {vl} vs {vr}");
            // Rectified right coordinates are the rectified left ones shifted by the
            // baseline, so P_right (applied to rectified-left points) gives u − f·B/Z.
            for i in 0..3 {
                let expect = pl[i] - if i == 0 { rig.baseline_m() } else { 0.0 };
                assert!((pr[i] - expect).abs() < 1e-9, "{pr:?} vs {pl:?}");
            }
            let ul = l.p[0] * pl[0] / pl[2] + l.p[2];
            let ur = (r.p[0] * pl[0] + r.p[3]) / pl[2] + r.p[2];
            assert!((ul - ur - l.p[0] * rig.baseline_m() / pl[2]).abs() < 1e-9);
        }
    }
}
