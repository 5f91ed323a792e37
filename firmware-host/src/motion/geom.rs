//! Small vector and quaternion helpers (f64, quaternions as `[w, x, y, z]`).

// The vector helpers are calibration's (the camera model's), written once.
pub use calibration::vec3::{add, cross, dot, norm, normalize, scale, sub, Vec3};

/// A unit quaternion `[w, x, y, z]`.
pub type Quat = [f64; 4];

/// Identity rotation.
pub const QUAT_IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// Hamilton product `a * b` (apply `b` first, then `a`).
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Unit quaternion (identity if degenerate).
pub fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        QUAT_IDENTITY
    }
}

/// Rotation of `angle` radians about `axis`.
pub fn quat_axis_angle(axis: Vec3, angle: f64) -> Quat {
    let a = normalize(axis);
    let (s, c) = (angle / 2.0).sin_cos();
    [c, a[0] * s, a[1] * s, a[2] * s]
}

/// Rotation from a rotation vector (axis × angle).
pub fn quat_from_rotvec(v: Vec3) -> Quat {
    let angle = norm(v);
    if angle < 1e-12 {
        return quat_normalize([1.0, v[0] / 2.0, v[1] / 2.0, v[2] / 2.0]);
    }
    quat_axis_angle(v, angle)
}

/// Intrinsic Z-Y-X rotation (yaw about z, then pitch about y, then roll about x), radians.
pub fn quat_from_ypr(yaw: f64, pitch: f64, roll: f64) -> Quat {
    let qz = quat_axis_angle([0.0, 0.0, 1.0], yaw);
    let qy = quat_axis_angle([0.0, 1.0, 0.0], pitch);
    let qx = quat_axis_angle([1.0, 0.0, 0.0], roll);
    quat_mul(quat_mul(qz, qy), qx)
}

/// Spherical interpolation from `a` (t = 0) to `b` (t = 1) along the short arc.
pub fn slerp(a: Quat, b: Quat, t: f64) -> Quat {
    let mut d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let b = if d < 0.0 {
        d = -d;
        [-b[0], -b[1], -b[2], -b[3]]
    } else {
        b
    };
    if d > 0.9995 {
        let lerp = |i: usize| a[i] + (b[i] - a[i]) * t;
        return quat_normalize([lerp(0), lerp(1), lerp(2), lerp(3)]);
    }
    let theta = d.clamp(-1.0, 1.0).acos();
    let (sa, sb) = (((1.0 - t) * theta).sin(), (t * theta).sin());
    let s = theta.sin();
    quat_normalize([
        (a[0] * sa + b[0] * sb) / s,
        (a[1] * sa + b[1] * sb) / s,
        (a[2] * sa + b[2] * sb) / s,
        (a[3] * sa + b[3] * sb) / s,
    ])
}

/// Rotation matrix (row-major) of a unit quaternion.
pub fn quat_to_matrix(q: Quat) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// `q` applied to `v`.
pub fn rotate(q: Quat, v: Vec3) -> Vec3 {
    let m = quat_to_matrix(q);
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Azimuth, elevation, roll in degrees (Z-Y-X Euler angles, as the Liberty reports them).
pub fn quat_to_euler_deg(q: Quat) -> Vec3 {
    let [w, x, y, z] = quat_normalize(q);
    let az = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    let el = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    [az.to_degrees(), el.to_degrees(), roll.to_degrees()]
}

/// Direction-cosine matrix, row-major, flattened.
pub fn quat_to_dcm(q: Quat) -> [f64; 9] {
    let m = quat_to_matrix(q);
    [m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        let q = quat_from_ypr(0.3, -0.2, 1.1);
        let e = quat_to_euler_deg(q);
        assert!((e[0] - 0.3f64.to_degrees()).abs() < 1e-9);
        assert!((e[1] + 0.2f64.to_degrees()).abs() < 1e-9);
        assert!((e[2] - 1.1f64.to_degrees()).abs() < 1e-9);
    }

    #[test]
    fn slerp_endpoints() {
        let a = quat_from_ypr(0.1, 0.2, 0.3);
        let b = quat_from_ypr(1.0, -0.5, 1.5);
        let s0 = slerp(a, b, 0.0);
        let s1 = slerp(a, b, 1.0);
        for i in 0..4 {
            assert!((s0[i] - a[i]).abs() < 1e-9);
            assert!((s1[i] - b[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn rotate_matches_axis() {
        let q = quat_axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
        let v = rotate(q, [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12);
    }
}
