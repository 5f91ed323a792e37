//! Pinhole cameras with plumb-bob distortion, stereo rigs, projection, undistortion and
//! triangulation.
//!
//! Pixel convention: integer coordinates are pixel centres (as in OpenCV), so the image spans
//! `[-0.5, width − 0.5] × [-0.5, height − 0.5]`.
//!
//! Plumb-bob (Brown–Conrady) model on normalised coordinates `(x, y) = (X/Z, Y/Z)`, `r² = x² + y²`:
//! `x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
//! `y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`,
//! `u = fx·x_d + skew·y_d + cx`, `v = fy·y_d + cy`.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x3, Matrix3, Matrix4, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::lm;
use crate::rigid::RigidTransform;

/// Errors from camera-model operations.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CameraError {
    #[error("invalid camera model: {0}")]
    InvalidModel(String),
    #[error("point is not in front of the {camera} camera (z = {z} m)")]
    BehindCamera { camera: &'static str, z: f64 },
    #[error("non-finite input: {0}")]
    NonFinite(String),
    #[error("undistortion of pixel ({u}, {v}) did not converge (residual {residual:e})")]
    UndistortDiverged { u: f64, v: f64, residual: f64 },
    #[error("rays are parallel (point at infinity): left ({lu}, {lv}), right ({ru}, {rv})")]
    RaysParallel { lu: f64, lv: f64, ru: f64, rv: f64 },
}

/// Plumb-bob distortion coefficients (OpenCV order `k1 k2 p1 p2 k3`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    pub fn none() -> Self {
        Distortion::default()
    }

    /// From a coefficient list of length 4, 5, or longer when every extra coefficient is zero.
    pub fn from_slice(d: &[f64]) -> Result<Self, CameraError> {
        if d.len() < 4 && !d.is_empty() {
            return Err(CameraError::InvalidModel(format!(
                "plumb_bob needs 4 or 5 distortion coefficients, got {}",
                d.len()
            )));
        }
        if let Some((i, v)) = d.iter().enumerate().skip(5).find(|(_, v)| **v != 0.0) {
            return Err(CameraError::InvalidModel(format!(
                "distortion coefficient #{i} = {v} is outside the plumb_bob model (k1 k2 p1 p2 k3); \
                 rational/thin-prism models are not supported"
            )));
        }
        let get = |i: usize| d.get(i).copied().unwrap_or(0.0);
        Ok(Distortion { k1: get(0), k2: get(1), p1: get(2), p2: get(3), k3: get(4) })
    }

    /// From the five coefficients `k1 k2 p1 p2 k3`.
    pub fn from_coefficients([k1, k2, p1, p2, k3]: [f64; 5]) -> Self {
        Distortion { k1, k2, p1, p2, k3 }
    }

    pub fn to_vec(&self) -> Vec<f64> {
        vec![self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Distorted normalised coordinates of `(x, y)`: the plumb-bob formula of the module doc,
    /// the one implementation the calibration and the emulated cameras share.
    pub fn distort(&self, [x, y]: [f64; 2]) -> [f64; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        [
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        ]
    }

    pub fn is_zero(&self) -> bool {
        self.to_vec().iter().all(|v| *v == 0.0)
    }

    /// Distorted normalised coordinates and the 2×2 Jacobian `∂(x_d, y_d)/∂(x, y)`.
    pub fn apply_with_jacobian(&self, p: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let [xd, yd] = self.distort([x, y]);
        let dxdx = radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
        let dxdy = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydx = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydy = radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
        (Vector2::new(xd, yd), Matrix2::new(dxdx, dxdy, dydx, dydy))
    }

    pub fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.apply_with_jacobian(p).0
    }
}

/// A pinhole camera with plumb-bob distortion. `rectification` / `projection` are the ROS
/// `R` (3×3) and `P` (3×4) of the rectified stream when known (imported or computed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub skew: f64,
    #[serde(default)]
    pub distortion: Distortion,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectification: Option<[[f64; 3]; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection: Option<[[f64; 4]; 3]>,
}

/// ROS `sensor_msgs/CameraInfo` calibration fields (row-major arrays as in the message).
pub use crate::pinhole::CameraInfo;

impl PinholeCamera {
    /// The camera of a ROS `CameraInfo` (`K`, `D` plumb-bob, and its `R`, `P`).
    pub fn from_camera_info(info: &CameraInfo) -> Result<Self, CameraError> {
        let k = &info.k;
        let cam = PinholeCamera {
            width: info.width,
            height: info.height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            skew: k[1],
            distortion: Distortion::from_slice(&info.d)?,
            rectification: Some([
                [info.r[0], info.r[1], info.r[2]],
                [info.r[3], info.r[4], info.r[5]],
                [info.r[6], info.r[7], info.r[8]],
            ]),
            projection: Some([
                [info.p[0], info.p[1], info.p[2], info.p[3]],
                [info.p[4], info.p[5], info.p[6], info.p[7]],
                [info.p[8], info.p[9], info.p[10], info.p[11]],
            ]),
        };
        cam.validate()?;
        Ok(cam)
    }

    /// Distortion-free camera with zero skew.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        PinholeCamera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            skew: 0.0,
            distortion: Distortion::none(),
            rectification: None,
            projection: None,
        }
    }

    /// Checks that the model is usable: positive size and focal lengths, finite numbers.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::InvalidModel(format!(
                "image size {}x{} must be positive",
                self.width, self.height
            )));
        }
        let all = [self.fx, self.fy, self.cx, self.cy, self.skew];
        if all.iter().chain(self.distortion.to_vec().iter()).any(|v| !v.is_finite()) {
            return Err(CameraError::InvalidModel("non-finite intrinsic or distortion value".into()));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CameraError::InvalidModel(format!(
                "focal lengths must be positive (fx = {}, fy = {})",
                self.fx, self.fy
            )));
        }
        Ok(())
    }

    /// The 3×3 camera matrix K.
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Whether a pixel lies inside the image (pixel-centre convention).
    pub fn contains(&self, uv: &Vector2<f64>) -> bool {
        uv.x >= -0.5 && uv.y >= -0.5 && uv.x <= self.width as f64 - 0.5 && uv.y <= self.height as f64 - 0.5
    }

    /// Pixel of a point given in this camera's frame (metres).
    pub fn project(&self, p: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        self.project_with_jacobian(p).map(|(uv, _)| uv)
    }

    /// Pixel of a point in this camera's frame and the 2×3 Jacobian `∂(u, v)/∂(X, Y, Z)`.
    pub fn project_with_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, Matrix2x3<f64>), CameraError> {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(CameraError::NonFinite(format!("3D point {p:?}")));
        }
        if p.z <= 1e-9 {
            return Err(CameraError::BehindCamera { camera: "", z: p.z });
        }
        let iz = 1.0 / p.z;
        let n = Vector2::new(p.x * iz, p.y * iz);
        let (d, jd) = self.distortion.apply_with_jacobian(&n);
        let uv = Vector2::new(self.fx * d.x + self.skew * d.y + self.cx, self.fy * d.y + self.cy);
        let jk = Matrix2::new(self.fx, self.skew, 0.0, self.fy);
        let jn = Matrix2x3::new(iz, 0.0, -p.x * iz * iz, 0.0, iz, -p.y * iz * iz);
        Ok((uv, jk * jd * jn))
    }

    /// Pixel → distorted normalised coordinates (inverse of K only).
    pub fn pixel_to_distorted_normalised(&self, uv: &Vector2<f64>) -> Vector2<f64> {
        let yd = (uv.y - self.cy) / self.fy;
        let xd = (uv.x - self.cx - self.skew * yd) / self.fx;
        Vector2::new(xd, yd)
    }

    /// Pixel → undistorted normalised coordinates `(X/Z, Y/Z)`, by Newton iterations on the
    /// distortion model (with step halving), to a residual below 1e-12.
    pub fn undistort_to_normalised(&self, uv: &Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        if !(uv.x.is_finite() && uv.y.is_finite()) {
            return Err(CameraError::NonFinite(format!("pixel ({}, {})", uv.x, uv.y)));
        }
        let target = self.pixel_to_distorted_normalised(uv);
        if self.distortion.is_zero() {
            return Ok(target);
        }
        let mut x = target;
        let (f0, _) = self.distortion.apply_with_jacobian(&x);
        let mut err = (f0 - target).norm();
        for _ in 0..50 {
            if err < 1e-13 {
                break;
            }
            let (f, j) = self.distortion.apply_with_jacobian(&x);
            let Some(jinv) = j.try_inverse() else { break };
            let step = jinv * (f - target);
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..20 {
                let cand = x - step * alpha;
                let e = (self.distortion.apply(&cand) - target).norm();
                if e < err {
                    x = cand;
                    err = e;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                break;
            }
        }
        // Residual measured in pixels of the distorted image.
        let residual = err * self.fx.max(self.fy);
        if !residual.is_finite() || residual > 1e-6 {
            return Err(CameraError::UndistortDiverged { u: uv.x, v: uv.y, residual });
        }
        Ok(x)
    }

    /// ROS CameraInfo fields. Uses the stored rectification / projection when present, else
    /// `R = I` and `P = [K | 0]` (the monocular convention).
    pub fn camera_info(&self) -> CameraInfo {
        let k = self.k_matrix();
        let r = self.rectification.unwrap_or([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let p = self.projection.unwrap_or([
            [k[(0, 0)], k[(0, 1)], k[(0, 2)], 0.0],
            [k[(1, 0)], k[(1, 1)], k[(1, 2)], 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]);
        let mut kk = [0.0; 9];
        let mut rr = [0.0; 9];
        let mut pp = [0.0; 12];
        for row in 0..3 {
            for col in 0..3 {
                kk[row * 3 + col] = k[(row, col)];
                rr[row * 3 + col] = r[row][col];
            }
            for col in 0..4 {
                pp[row * 4 + col] = p[row][col];
            }
        }
        CameraInfo {
            width: self.width,
            height: self.height,
            distortion_model: "plumb_bob".to_string(),
            d: self.distortion.to_vec(),
            k: kk,
            r: rr,
            p: pp,
        }
    }
}

/// How to triangulate a stereo observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TriangulationMethod {
    /// Linear DLT on undistorted normalised coordinates.
    Dlt,
    /// DLT, then Levenberg–Marquardt on the 3D point minimising the pixel reprojection error in
    /// both images (the maximum-likelihood point under isotropic Gaussian pixel noise).
    #[default]
    Refined,
}

/// A triangulated point in the left-camera frame with its reprojection errors (pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangulation {
    pub point: Vector3<f64>,
    pub left_error_px: f64,
    pub right_error_px: f64,
    pub iterations: usize,
}

/// Stereo rectification (ROS `R`/`P` of both cameras), see [`StereoRig::rectify`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rectification {
    pub left_r: [[f64; 3]; 3],
    pub right_r: [[f64; 3]; 3],
    pub left_p: [[f64; 4]; 3],
    pub right_p: [[f64; 4]; 3],
}

/// A calibrated stereo pair. `right_from_left` maps left-camera coordinates to right-camera
/// coordinates (`p_right = R · p_left + T`, OpenCV's `R`, `T` of stereoCalibrate). The camera frame
/// {C} of the procedure is the left camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StereoRig {
    pub left: PinholeCamera,
    pub right: PinholeCamera,
    pub right_from_left: RigidTransform,
}

impl StereoRig {
    pub fn new(
        left: PinholeCamera,
        right: PinholeCamera,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Self {
        StereoRig { left, right, right_from_left: RigidTransform::new(rotation, translation) }
    }

    /// An ideal rectified pair: identical distortion-free cameras, the right one `baseline`
    /// metres along +x of the left (so `T = (−baseline, 0, 0)`).
    pub fn ideal_rectified(width: u32, height: u32, focal_px: f64, baseline_m: f64) -> Self {
        let cam =
            PinholeCamera::new(width, height, focal_px, focal_px, width as f64 / 2.0, height as f64 / 2.0);
        StereoRig::new(cam.clone(), cam, Matrix3::identity(), Vector3::new(-baseline_m, 0.0, 0.0))
    }

    /// Checks both cameras and that R is a rotation and T non-zero.
    pub fn validate(&self) -> Result<(), CameraError> {
        self.left.validate()?;
        self.right.validate()?;
        let r = &self.right_from_left.rotation;
        let t = &self.right_from_left.translation;
        if r.iter().chain(t.iter()).any(|v| !v.is_finite()) {
            return Err(CameraError::InvalidModel("non-finite stereo extrinsics".into()));
        }
        let orth = (r.transpose() * r - Matrix3::identity()).amax();
        if orth > 1e-6 || r.determinant() < 0.0 {
            return Err(CameraError::InvalidModel(format!(
                "stereo R is not a rotation (|RᵀR − I|max = {orth:e}, det = {})",
                r.determinant()
            )));
        }
        if t.norm() < 1e-9 {
            return Err(CameraError::InvalidModel("stereo baseline T is zero".into()));
        }
        Ok(())
    }

    /// Distance between the camera centres (in the unit of T, metres here).
    pub fn baseline(&self) -> f64 {
        self.right_from_left.translation.norm()
    }

    /// Pixel in the left image of a point in {C}.
    pub fn project_left(&self, p: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        self.left.project(p).map_err(|e| name_camera(e, "left"))
    }

    /// Pixel in the right image of a point in {C}.
    pub fn project_right(&self, p: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        self.right.project(&self.right_from_left.apply(p)).map_err(|e| name_camera(e, "right"))
    }

    /// Linear (DLT) triangulation on undistorted normalised coordinates; the point is in {C}.
    pub fn triangulate_dlt(
        &self,
        left: &Vector2<f64>,
        right: &Vector2<f64>,
    ) -> Result<Vector3<f64>, CameraError> {
        let nl = self.left.undistort_to_normalised(left)?;
        let nr = self.right.undistort_to_normalised(right)?;
        let r = &self.right_from_left.rotation;
        let t = &self.right_from_left.translation;
        let mut a = Matrix4::zeros();
        a.set_row(0, &nalgebra::RowVector4::new(-1.0, 0.0, nl.x, 0.0));
        a.set_row(1, &nalgebra::RowVector4::new(0.0, -1.0, nl.y, 0.0));
        for (k, (coord, row)) in [(nr.x, 0usize), (nr.y, 1usize)].into_iter().enumerate() {
            let v = nalgebra::RowVector4::new(
                coord * r[(2, 0)] - r[(row, 0)],
                coord * r[(2, 1)] - r[(row, 1)],
                coord * r[(2, 2)] - r[(row, 2)],
                coord * t.z - t[row],
            );
            a.set_row(2 + k, &v);
        }
        for k in 0..4 {
            let n = a.row(k).norm();
            if n > 0.0 {
                a.set_row(k, &(a.row(k) / n));
            }
        }
        let svd = a.svd(false, true);
        let parallel = || CameraError::RaysParallel { lu: left.x, lv: left.y, ru: right.x, rv: right.y };
        let v_t = svd.v_t.ok_or_else(parallel)?;
        let (imin, _) = svd.singular_values.argmin();
        let h = v_t.row(imin);
        if h[3].abs() < 1e-12 * h.norm() {
            return Err(parallel());
        }
        let p = Vector3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
        if p.z <= 0.0 {
            return Err(CameraError::BehindCamera { camera: "left", z: p.z });
        }
        let pr = self.right_from_left.apply(&p);
        if pr.z <= 0.0 {
            return Err(CameraError::BehindCamera { camera: "right", z: pr.z });
        }
        Ok(p)
    }

    /// Levenberg–Marquardt refinement of a point in {C} minimising the squared pixel reprojection
    /// error in both images. Returns the point and the number of iterations.
    pub fn refine_point(
        &self,
        start: &Vector3<f64>,
        left: &Vector2<f64>,
        right: &Vector2<f64>,
    ) -> Result<(Vector3<f64>, usize), CameraError> {
        let r = self.right_from_left.rotation;
        let eval = |p: &Vector3<f64>| -> Option<(DVector<f64>, DMatrix<f64>)> {
            let (ul, jl) = self.left.project_with_jacobian(p).ok()?;
            let (ur, jr) = self.right.project_with_jacobian(&self.right_from_left.apply(p)).ok()?;
            let jr = jr * r;
            let res =
                DVector::from_column_slice(&[ul.x - left.x, ul.y - left.y, ur.x - right.x, ur.y - right.y]);
            let mut j = DMatrix::zeros(4, 3);
            j.view_mut((0, 0), (2, 3)).copy_from(&jl);
            j.view_mut((2, 0), (2, 3)).copy_from(&jr);
            Some((res, j))
        };
        let retract = |p: &Vector3<f64>, d: &DVector<f64>| Vector3::new(p.x + d[0], p.y + d[1], p.z + d[2]);
        match lm::minimise(*start, 50, eval, retract) {
            Some(out) => Ok((out.state, out.iterations)),
            None => Err(CameraError::BehindCamera { camera: "left", z: start.z }),
        }
    }

    /// Triangulates a stereo observation (raw, distorted pixels) into {C}.
    pub fn triangulate(
        &self,
        left: &Vector2<f64>,
        right: &Vector2<f64>,
        method: TriangulationMethod,
    ) -> Result<Triangulation, CameraError> {
        let dlt = self.triangulate_dlt(left, right)?;
        let (point, iterations) = match method {
            TriangulationMethod::Dlt => (dlt, 0),
            TriangulationMethod::Refined => self.refine_point(&dlt, left, right)?,
        };
        let left_error_px = (self.project_left(&point)? - left).norm();
        let right_error_px = (self.project_right(&point)? - right).norm();
        Ok(Triangulation { point, left_error_px, right_error_px, iterations })
    }

    /// A simple rectification (after Fusiello et al.): both cameras are rotated to a common
    /// orientation whose x axis is the baseline and whose z axis is as close as possible to the mean
    /// optical axis; both share one distortion-free K (mean focal length and principal point).
    /// Not identical to OpenCV's `stereoRectify` (no cropping/alpha), but a valid rectification:
    /// the right `P` carries `Tx = −f·baseline`.
    pub fn rectify(&self) -> Result<Rectification, CameraError> {
        self.validate()?;
        let r = &self.right_from_left.rotation;
        let centre_right = -(r.transpose() * self.right_from_left.translation);
        let e1 = centre_right.normalize();
        let mean_z = (Vector3::z() + r.transpose() * Vector3::z()).normalize();
        let e2 = mean_z.cross(&e1);
        if e2.norm() < 1e-6 {
            return Err(CameraError::InvalidModel("baseline is parallel to the optical axis".into()));
        }
        let e2 = e2.normalize();
        let e3 = e1.cross(&e2);
        let rect_from_left = Matrix3::from_rows(&[e1.transpose(), e2.transpose(), e3.transpose()]);
        let rect_from_right = rect_from_left * r.transpose();
        let f = (self.left.fx + self.left.fy + self.right.fx + self.right.fy) / 4.0;
        let cx = (self.left.cx + self.right.cx) / 2.0;
        let cy = (self.left.cy + self.right.cy) / 2.0;
        let base = centre_right.norm();
        let rows = |m: &Matrix3<f64>| crate::serde_mat::mat3_to_rows(m);
        Ok(Rectification {
            left_r: rows(&rect_from_left),
            right_r: rows(&rect_from_right),
            left_p: [[f, 0.0, cx, 0.0], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]],
            right_p: [[f, 0.0, cx, -f * base], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]],
        })
    }

    /// CameraInfo of both cameras. Uses the cameras' stored rectification/projection when both
    /// have them (e.g. imported from ROS), otherwise computes [`StereoRig::rectify`].
    pub fn camera_infos(&self) -> Result<(CameraInfo, CameraInfo), CameraError> {
        let stored =
            [&self.left, &self.right].iter().all(|c| c.rectification.is_some() && c.projection.is_some());
        if stored {
            return Ok((self.left.camera_info(), self.right.camera_info()));
        }
        let rect = self.rectify()?;
        let mut left = self.left.clone();
        let mut right = self.right.clone();
        left.rectification = Some(rect.left_r);
        left.projection = Some(rect.left_p);
        right.rectification = Some(rect.right_r);
        right.projection = Some(rect.right_p);
        Ok((left.camera_info(), right.camera_info()))
    }

    /// Same rig with T multiplied by `factor` (e.g. 0.001 for a calibration done in millimetres).
    pub fn with_translation_scale(mut self, factor: f64) -> Self {
        self.right_from_left.translation *= factor;
        self
    }
}

fn name_camera(e: CameraError, camera: &'static str) -> CameraError {
    match e {
        CameraError::BehindCamera { z, .. } => CameraError::BehindCamera { camera, z },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigid::exp_so3 as small_rotation;

    fn distorted_camera() -> PinholeCamera {
        let mut c = PinholeCamera::new(640, 480, 690.0, 695.0, 318.0, 242.0);
        c.skew = 0.3;
        c.distortion = Distortion { k1: -0.28, k2: 0.09, p1: 0.0012, p2: -0.0008, k3: -0.01 };
        c
    }

    fn distorted_rig() -> StereoRig {
        let mut right = distorted_camera();
        right.fx = 702.0;
        right.cx = 325.0;
        right.distortion.k1 = -0.25;
        StereoRig::new(
            distorted_camera(),
            right,
            small_rotation(&Vector3::new(0.01, -0.03, 0.005)),
            Vector3::new(-0.09, 0.001, 0.002),
        )
    }

    #[test]
    fn projection_jacobian_matches_finite_differences() {
        let cam = distorted_camera();
        let p = Vector3::new(0.21, -0.13, 0.8);
        let (_, j) = cam.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut a = p;
            let mut b = p;
            a[k] += h;
            b[k] -= h;
            let num = (cam.project(&a).unwrap() - cam.project(&b).unwrap()) / (2.0 * h);
            assert!((num - j.column(k)).norm() < 1e-4, "column {k}: {num:?} vs {:?}", j.column(k));
        }
    }

    #[test]
    fn undistort_inverts_projection() {
        let cam = distorted_camera();
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.42, 0.31), (0.45, 0.33)] {
            let uv = cam.project(&Vector3::new(x, y, 1.0)).unwrap();
            let n = cam.undistort_to_normalised(&uv).unwrap();
            assert!((n - Vector2::new(x, y)).norm() < 1e-10, "{x},{y} -> {n:?}");
        }
        assert!(matches!(
            cam.undistort_to_normalised(&Vector2::new(f64::NAN, 1.0)),
            Err(CameraError::NonFinite(_))
        ));
    }

    #[test]
    fn triangulation_exact_without_noise() {
        let rig = distorted_rig();
        let p = Vector3::new(0.12, -0.07, 0.85);
        let l = rig.project_left(&p).unwrap();
        let r = rig.project_right(&p).unwrap();
        let dlt = rig.triangulate_dlt(&l, &r).unwrap();
        assert!((dlt - p).norm() < 1e-9);
        let t = rig.triangulate(&l, &r, TriangulationMethod::Refined).unwrap();
        assert!((t.point - p).norm() < 1e-9);
        assert!(t.left_error_px < 1e-6 && t.right_error_px < 1e-6);
    }

    #[test]
    fn refinement_reduces_reprojection_error() {
        let rig = distorted_rig();
        let p = Vector3::new(-0.1, 0.05, 0.7);
        let l = rig.project_left(&p).unwrap() + Vector2::new(0.6, -0.4);
        let r = rig.project_right(&p).unwrap() + Vector2::new(-0.5, 0.7);
        let d = rig.triangulate(&l, &r, TriangulationMethod::Dlt).unwrap();
        let f = rig.triangulate(&l, &r, TriangulationMethod::Refined).unwrap();
        let cost = |t: &Triangulation| t.left_error_px.powi(2) + t.right_error_px.powi(2);
        assert!(cost(&f) <= cost(&d) + 1e-12, "{} > {}", cost(&f), cost(&d));
        // Optimality: the gradient of the cost vanishes at the refined point.
        let c = |q: &Vector3<f64>| {
            (rig.project_left(q).unwrap() - l).norm_squared()
                + (rig.project_right(q).unwrap() - r).norm_squared()
        };
        for k in 0..3 {
            let mut q = f.point;
            q[k] += 1e-5;
            assert!(c(&q) >= c(&f.point) - 1e-9);
        }
    }

    #[test]
    fn parallel_rays_and_behind_camera_are_errors() {
        let rig = StereoRig::ideal_rectified(640, 480, 700.0, 0.09);
        // Zero disparity: point at infinity.
        let e = rig.triangulate_dlt(&Vector2::new(300.0, 200.0), &Vector2::new(300.0, 200.0)).unwrap_err();
        assert!(matches!(e, CameraError::RaysParallel { .. }), "{e}");
        // Negative disparity: behind.
        let e = rig.triangulate_dlt(&Vector2::new(300.0, 200.0), &Vector2::new(320.0, 200.0)).unwrap_err();
        assert!(matches!(e, CameraError::BehindCamera { .. }), "{e}");
        assert!(rig.project_left(&Vector3::new(0.0, 0.0, -1.0)).unwrap_err().to_string().contains("left"));
    }

    #[test]
    fn rectification_of_ideal_rig_and_camera_info() {
        let rig = StereoRig::ideal_rectified(640, 480, 700.0, 0.09);
        let (l, r) = rig.camera_infos().unwrap();
        assert_eq!(l.distortion_model, "plumb_bob");
        assert_eq!(l.d.len(), 5);
        assert_eq!(l.k, [700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0]);
        for (a, b) in l.r.iter().zip([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!((r.p[3] + 700.0 * 0.09).abs() < 1e-9);
        let json = serde_json::to_value(&l).unwrap();
        assert!(json.get("distortion_model").is_some() && json.get("p").is_some());
    }

    #[test]
    fn rectification_makes_rows_agree() {
        let rig = distorted_rig();
        let rect = rig.rectify().unwrap();
        let r1 = crate::serde_mat::mat3_from_rows(&rect.left_r);
        let r2 = crate::serde_mat::mat3_from_rows(&rect.right_r);
        let p = Vector3::new(0.1, 0.05, 0.9);
        let ql = r1 * p;
        let qr = r2 * rig.right_from_left.apply(&p);
        let f = rect.left_p[0][0];
        let vl = f * ql.y / ql.z;
        let vr = f * qr.y / qr.z;
        assert!((vl - vr).abs() < 1e-9);
        let ul = f * ql.x / ql.z;
        let ur = f * qr.x / qr.z;
        // The right P applied to the point in the rectified left frame gives the same column.
        let ur_p = (f * ql.x + rect.right_p[0][3]) / ql.z;
        assert!((ur - ur_p).abs() < 1e-9, "{ur} vs {ur_p}");
        assert!((ul - ur - f * rig.baseline() / ql.z).abs() < 1e-9);
    }

    #[test]
    fn camera_serialises() {
        let cam = distorted_camera();
        let s = serde_json::to_string(&cam).unwrap();
        let back: PinholeCamera = serde_json::from_str(&s).unwrap();
        assert_eq!(back, cam);
        let rig = distorted_rig();
        let back: StereoRig = serde_json::from_str(&serde_json::to_string(&rig).unwrap()).unwrap();
        assert!((back.right_from_left.rotation - rig.right_from_left.rotation).norm() < 1e-15);
    }

    #[test]
    fn distortion_coefficient_lists() {
        assert!(Distortion::from_slice(&[0.1, 0.2, 0.0, 0.0]).is_ok());
        assert!(Distortion::from_slice(&[0.1, 0.2, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]).is_ok());
        let e = Distortion::from_slice(&[0.1, 0.2, 0.0, 0.0, 0.1, 0.5, 0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("#5 = 0.5"), "{e}");
        assert!(Distortion::from_slice(&[0.1]).is_err());
    }
}
