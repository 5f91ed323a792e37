//! Rigid transforms `y = R·x + t` and small rotation helpers.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// `y = rotation · x + translation`. Serialised with the rotation as row-major nested arrays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigidTransform {
    #[serde(with = "crate::serde_mat::mat3")]
    pub rotation: Matrix3<f64>,
    #[serde(with = "crate::serde_mat::vec3")]
    pub translation: Vector3<f64>,
}

impl RigidTransform {
    pub fn identity() -> Self {
        RigidTransform { rotation: Matrix3::identity(), translation: Vector3::zeros() }
    }

    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        RigidTransform { rotation, translation }
    }

    /// `R·p + t`.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// The transform going the other way: `x = Rᵀ·(y − t)`.
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        RigidTransform { rotation: rt, translation: -(rt * self.translation) }
    }

    /// `self ∘ other`: apply `other` first.
    pub fn compose(&self, other: &RigidTransform) -> Self {
        RigidTransform {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// Unit quaternion `[w, x, y, z]` with `w ≥ 0`.
    pub fn quaternion_wxyz(&self) -> [f64; 4] {
        quaternion_wxyz(&self.rotation)
    }

    /// Angle in radians of the relative rotation `self.R · other.Rᵀ` (accurate at small angles).
    pub fn rotation_angle_to(&self, other: &RigidTransform) -> f64 {
        rotation_angle(&(self.rotation * other.rotation.transpose()))
    }
}

/// Unit quaternion `[w, x, y, z]` (with `w ≥ 0`) of a rotation matrix. The matrix is assumed
/// orthonormal (as produced by the solvers here); it is not re-orthogonalised.
pub fn quaternion_wxyz(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    if w < 0.0 {
        [-w, -x, -y, -z]
    } else {
        [w, x, y, z]
    }
}

/// Rotation angle in radians of a rotation matrix, via the quaternion (`2·atan2(|v|, |w|)`), which
/// stays accurate for tiny angles where `acos((trace − 1)/2)` does not.
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let q = quaternion_wxyz(r);
    let v = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    2.0 * v.atan2(q[0].abs())
}

/// Rotation matrix of an axis-angle vector (Rodrigues).
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::new(*w).into_inner()
}

/// Skew-symmetric matrix `[v]×` with `[v]× · a = v × a`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_and_angle_roundtrip() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let r = exp_so3(&(axis * 0.7));
        let q = quaternion_wxyz(&r);
        assert!((q[0] - (0.35f64).cos()).abs() < 1e-12);
        assert!((q[1] - axis.x * (0.35f64).sin()).abs() < 1e-12);
        assert!((rotation_angle(&r) - 0.7).abs() < 1e-12);
        let tiny = exp_so3(&Vector3::new(1e-9, 0.0, 0.0));
        assert!((rotation_angle(&tiny) - 1e-9).abs() < 1e-15);
    }

    #[test]
    fn inverse_and_compose() {
        let t = RigidTransform::new(exp_so3(&Vector3::new(0.1, 0.2, -0.3)), Vector3::new(0.1, -0.2, 0.3));
        let id = t.compose(&t.inverse());
        assert!((id.rotation - Matrix3::identity()).norm() < 1e-12);
        assert!(id.translation.norm() < 1e-12);
        let json = serde_json::to_string(&t).unwrap();
        let back: RigidTransform = serde_json::from_str(&json).unwrap();
        assert!((back.rotation - t.rotation).norm() < 1e-15);
        assert!(json.starts_with("{\"rotation\":[["));
    }
}
