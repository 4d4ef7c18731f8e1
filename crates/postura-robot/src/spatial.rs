//! Small rigid-body helpers on nalgebra fixed-size types.
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// The skew-symmetric matrix [v]× with [v]× u = v × u.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation of angle `q` about the unit axis `a` (Rodrigues' formula).
#[inline]
pub fn axis_angle(a: &Vector3<f64>, q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (a.x, a.y, a.z);
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// exp([w]×) for a rotation vector w.
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let n = w.norm();
    if n < 1e-300 {
        Matrix3::identity()
    } else {
        axis_angle(&(w / n), n)
    }
}

/// URDF roll-pitch-yaw (fixed axes X, then Y, then Z): R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn rpy_to_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    axis_angle(&Vector3::z(), rpy[2])
        * axis_angle(&Vector3::y(), rpy[1])
        * axis_angle(&Vector3::x(), rpy[0])
}

/// Inverse of [`rpy_to_matrix`] (roll, pitch, yaw), for URDF export.
pub fn matrix_to_rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    if r[(2, 0)].abs() < 1.0 - 1e-12 {
        let roll = r[(2, 1)].atan2(r[(2, 2)]);
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        [roll, pitch, yaw]
    } else {
        // Gimbal lock: put everything in yaw.
        let yaw = (-r[(0, 1)]).atan2(r[(1, 1)]);
        [0.0, pitch, yaw]
    }
}

/// The rotation angle of `a` (a rotation matrix), in [0, π], accurate near 0 and near π.
pub fn rotation_angle(a: &Matrix3<f64>) -> f64 {
    let s = 0.5
        * Vector3::new(
            a[(2, 1)] - a[(1, 2)],
            a[(0, 2)] - a[(2, 0)],
            a[(1, 0)] - a[(0, 1)],
        )
        .norm();
    let c = 0.5 * (a.trace() - 1.0);
    s.atan2(c)
}

/// Rotation matrix of a quaternion (w, x, y, z), normalized first.
pub fn quat_wxyz_to_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let uq = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    uq.to_rotation_matrix().into_inner()
}
