//! Angle helpers.

use std::f64::consts::{PI, TAU};

/// Knots to metres per second (1 kn = 1852 m / 3600 s).
pub const KNOT_MPS: f64 = 1852.0 / 3600.0;

/// Wraps an angle to (−π, π]. Non-finite input is returned unchanged.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(TAU);
    if a > PI {
        a -= TAU;
    }
    a
}

/// The signed smallest rotation from `from_rad` to `to_rad`, in (−π, π]: positive turns
/// clockwise seen from above (towards starboard for a heading).
pub fn angle_diff(to_rad: f64, from_rad: f64) -> f64 {
    wrap_pi(to_rad - from_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_range_and_identity() {
        assert_eq!(wrap_pi(0.0), 0.0);
        assert!((wrap_pi(PI) - PI).abs() < 1e-15);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-15, "−π maps to +π");
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(10.0 * TAU + 0.3) - 0.3).abs() < 1e-9);
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    #[test]
    fn difference_across_the_cut() {
        // From 170° to −170° is +20°, not −340°.
        let d = angle_diff((-170f64).to_radians(), 170f64.to_radians());
        assert!((d - 20f64.to_radians()).abs() < 1e-12);
        let d = angle_diff(170f64.to_radians(), (-170f64).to_radians());
        assert!((d + 20f64.to_radians()).abs() < 1e-12);
    }
}
