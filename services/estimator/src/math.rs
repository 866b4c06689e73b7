//! Small rotation helpers: skew matrices, the dissertation's Euler/quaternion conversions
//! (Eq. 17-21) and angle wrapping.
//!
//! Conventions (dissertation section 4.1.1): NED navigation frame, body frame x forward,
//! y starboard, z down. The attitude quaternion rotates body vectors into NED
//! (`v_n = q * v_b`, i.e. it represents `C_b^n` of Eq. 19); Euler angles are the ZYX sequence
//! roll φ, pitch θ, yaw ψ, so `C_b^n = R_z(ψ) R_y(θ) R_x(φ)`.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// π.
pub const PI: f64 = core::f64::consts::PI;
/// Degrees to radians.
pub const DEG: f64 = PI / 180.0;

/// The skew-symmetric matrix `[v×]`, so that `[v×] w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    }
    a
}

/// Quaternion from Euler angles, the dissertation's Eq. 21 (scalar first:
/// `q0 = cφ/2 cθ/2 cψ/2 + sφ/2 sθ/2 sψ/2`, …).
pub fn quaternion_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> UnitQuaternion<f64> {
    let (sr, cr) = (0.5 * roll_rad).sin_cos();
    let (sp, cp) = (0.5 * pitch_rad).sin_cos();
    let (sy, cy) = (0.5 * yaw_rad).sin_cos();
    let q0 = cr * cp * cy + sr * sp * sy;
    let q1 = sr * cp * cy - cr * sp * sy;
    let q2 = cr * sp * cy + sr * cp * sy;
    let q3 = cr * cp * sy - sr * sp * cy;
    UnitQuaternion::new_normalize(Quaternion::new(q0, q1, q2, q3))
}

/// Euler angles (roll φ, pitch θ, yaw ψ) from a quaternion, the dissertation's Eq. 20. The
/// argument of `asin` is clamped to [−1, 1] so rounding at θ = ±90° cannot produce NaN.
pub fn euler_from_quaternion(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (q0, q1, q2, q3) = (q.w, q.i, q.j, q.k);
    let roll = (2.0 * (q0 * q1 + q2 * q3)).atan2(1.0 - 2.0 * (q1 * q1 + q2 * q2));
    let pitch = (2.0 * (q0 * q2 - q3 * q1)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (q0 * q3 + q1 * q2)).atan2(1.0 - 2.0 * (q2 * q2 + q3 * q3));
    Vector3::new(roll, pitch, yaw)
}

/// Rotation frame → body from mounting roll, pitch, yaw (degrees), ZYX as above: a vector `v`
/// in the sensor's frame is `R v` in body axes.
pub fn mounting_rotation(rpy_deg: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(rpy_deg[0] * DEG, rpy_deg[1] * DEG, rpy_deg[2] * DEG)
}

/// The rotation vector `θ` as a unit quaternion (`Exp(θ)`): exact for any angle, and exactly
/// the identity for `θ = 0`.
pub fn exp_rotation(theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*theta)
}

/// True when every component is finite.
pub fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_20_and_21_match_nalgebra_zyx_and_invert_each_other() {
        for &(r, p, y) in &[
            (0.0, 0.0, 0.0),
            (10.0, -20.0, 135.0),
            (-170.0, 80.0, -45.0),
            (33.0, 5.0, -179.0),
        ] {
            let q = quaternion_from_euler(r * DEG, p * DEG, y * DEG);
            let reference = UnitQuaternion::from_euler_angles(r * DEG, p * DEG, y * DEG);
            assert!(q.angle_to(&reference) < 1e-12);
            let e = euler_from_quaternion(&q);
            assert!((e - Vector3::new(r, p, y) * DEG).norm() < 1e-9, "{e:?}");
        }
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vector3::new(1.0, -2.0, 3.0);
        let b = Vector3::new(0.5, 4.0, -1.0);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
    }

    #[test]
    fn wrap_pi_keeps_angles_in_range() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_pi(0.25), 0.25);
        assert!(wrap_pi(-PI) > 0.0);
    }
}
