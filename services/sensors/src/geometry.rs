//! Frames and mounting: the small amount of 3-D geometry the drivers need.
//!
//! The body frame is x forward, y starboard, z down. A sensor's mounting is given as roll,
//! pitch, yaw (degrees, ZYX, the same convention as the vehicle's attitude): the rotation that
//! takes the body axes onto the sensor's axes. A vector measured in sensor axes is turned into
//! body axes by [`Mounting::to_body`] (`v_body = R · v_sensor`, `R = Rz(yaw) Ry(pitch) Rx(roll)`).

/// A 3×3 rotation matrix, row-major.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    m: [[f64; 3]; 3],
}

impl Rotation {
    /// The identity.
    pub const IDENTITY: Rotation = Rotation {
        m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// `Rz(yaw) Ry(pitch) Rx(roll)`, angles in radians.
    pub fn from_roll_pitch_yaw_rad(roll: f64, pitch: f64, yaw: f64) -> Self {
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        Rotation {
            m: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
        }
    }

    /// The same from degrees.
    pub fn from_roll_pitch_yaw_deg(rpy_deg: [f64; 3]) -> Self {
        Self::from_roll_pitch_yaw_rad(
            rpy_deg[0].to_radians(),
            rpy_deg[1].to_radians(),
            rpy_deg[2].to_radians(),
        )
    }

    /// `R · v`.
    pub fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
    }

    /// The matrix.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        self.m
    }
}

/// A sensor's mounting rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    rotation: Rotation,
    identity: bool,
}

impl Mounting {
    /// From roll, pitch, yaw in degrees (see the module documentation).
    pub fn from_rpy_deg(rpy_deg: [f64; 3]) -> Self {
        Self {
            rotation: Rotation::from_roll_pitch_yaw_deg(rpy_deg),
            identity: rpy_deg == [0.0; 3],
        }
    }

    /// Sensor axes → body axes.
    pub fn to_body(&self, v_sensor: [f64; 3]) -> [f64; 3] {
        if self.identity {
            v_sensor
        } else {
            self.rotation.apply(v_sensor)
        }
    }

    /// The rotation.
    pub fn rotation(&self) -> &Rotation {
        &self.rotation
    }
}

/// An f32 triple as f64.
pub fn widen(v: [f32; 3]) -> [f64; 3] {
    v.map(f64::from)
}

/// The Euclidean norm.
pub fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// An angle wrapped into (−π, π].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let tau = core::f64::consts::TAU;
    let a = angle_rad.rem_euclid(tau);
    if a > core::f64::consts::PI {
        a - tau
    } else {
        a
    }
}

/// FNV-1a over the bit patterns of `values`: a cheap fingerprint for "stuck" detection
/// (bit-identical readings).
pub fn fingerprint(values: impl IntoIterator<Item = u64>) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for v in values {
        for byte in v.to_le_bytes() {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn rotations_turn_the_axes_the_documented_way() {
        // Yaw 90°: the sensor's x (its forward) points to the body's starboard.
        let yaw = Mounting::from_rpy_deg([0.0, 0.0, 90.0]);
        assert!(close(yaw.to_body([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert!(close(yaw.to_body([0.0, 1.0, 0.0]), [-1.0, 0.0, 0.0]));
        // Roll 180°: a sensor mounted upside down; its z (down) is the body's up.
        let roll = Mounting::from_rpy_deg([180.0, 0.0, 0.0]);
        assert!(close(roll.to_body([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]));
        assert!(close(roll.to_body([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0]));
        // Pitch 90°: the sensor's x points up (−z in the body).
        let pitch = Mounting::from_rpy_deg([0.0, 90.0, 0.0]);
        assert!(close(pitch.to_body([1.0, 0.0, 0.0]), [0.0, 0.0, -1.0]));
        // The identity is exact.
        let v = [0.1, -0.2, 9.81];
        assert_eq!(Mounting::from_rpy_deg([0.0; 3]).to_body(v), v);
    }

    #[test]
    fn a_rotation_is_orthonormal_and_keeps_lengths() {
        let r = Rotation::from_roll_pitch_yaw_deg([12.0, -33.0, 171.0]);
        let m = r.matrix();
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| m[i][k] * m[j][k]).sum();
                assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let v = [1.0, 2.0, -3.0];
        assert!((norm(r.apply(v)) - norm(v)).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap_into_minus_pi_to_pi() {
        use core::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(PI) - PI).abs() < 1e-12);
        assert!(wrap_pi(0.25).eq(&0.25));
    }

    #[test]
    fn fingerprints_tell_bit_patterns_apart() {
        let a = fingerprint([1.0f64.to_bits(), 2.0f64.to_bits()]);
        assert_eq!(a, fingerprint([1.0f64.to_bits(), 2.0f64.to_bits()]));
        assert_ne!(a, fingerprint([2.0f64.to_bits(), 1.0f64.to_bits()]));
        assert_ne!(
            fingerprint([0.0f64.to_bits()]),
            fingerprint([(-0.0f64).to_bits()])
        );
    }
}
