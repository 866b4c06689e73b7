//! The actuators' logic, apart from their I/O: the rudder linkage (bus angle ↔ servo position)
//! and the thruster's limits.

use auv_wire::dynamixel;
use serde::Deserialize;

/// The rudder's linkage to its RX-28.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RudderLinkage {
    /// Servo radians per rudder radian, signed: the bus's positive rudder turns the bow to
    /// starboard; with the simulator's linkage a positive servo angle turns it to port, so −1.
    pub servo_per_rudder: f64,
    /// The servo angle (rad from its centre, 512) at which the rudder is centred.
    pub centre_offset_rad: f64,
    /// The rudder's stop (rad); commands are clamped to ± this.
    pub limit_rad: f64,
}

impl Default for RudderLinkage {
    fn default() -> Self {
        Self {
            servo_per_rudder: -1.0,
            centre_offset_rad: 0.0,
            limit_rad: 30f64.to_radians(),
        }
    }
}

impl RudderLinkage {
    /// The servo's goal position for a rudder angle (clamped to the stop; NaN → centre).
    pub fn goal_position(&self, rudder_rad: f64) -> u16 {
        let rudder = if rudder_rad.is_finite() {
            rudder_rad.clamp(-self.limit_rad, self.limit_rad)
        } else {
            0.0
        };
        dynamixel::rad_to_position(rudder * self.servo_per_rudder + self.centre_offset_rad)
    }

    /// The rudder angle a servo position means.
    pub fn rudder_rad(&self, position: u16) -> f64 {
        (dynamixel::position_to_rad(position) - self.centre_offset_rad) / self.servo_per_rudder
    }
}

/// The thruster's limits.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustLimits {
    /// Forward limit (N); 3.7 kgf.
    pub max_forward_n: f64,
    /// Reverse limit (N, positive number).
    pub max_reverse_n: f64,
}

impl Default for ThrustLimits {
    fn default() -> Self {
        Self {
            max_forward_n: 36.3,
            max_reverse_n: 18.0,
        }
    }
}

impl ThrustLimits {
    /// The thrust to command (clamped; NaN → 0).
    pub fn clamp(&self, thrust_n: f64) -> f64 {
        if thrust_n.is_finite() {
            thrust_n.clamp(-self.max_reverse_n, self.max_forward_n)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rudder_linkage_round_trips_and_clamps() {
        let linkage = RudderLinkage::default();
        let twenty = 20f64.to_radians();
        let position = linkage.goal_position(twenty);
        assert!(position < dynamixel::POSITION_CENTRE, "reversed linkage");
        // One servo unit is 300°/1023 ≈ 0.29°.
        assert!((linkage.rudder_rad(position) - twenty).abs() < 0.3f64.to_radians());
        assert_eq!(
            linkage.goal_position(1.0),
            linkage.goal_position(30f64.to_radians())
        );
        assert_eq!(linkage.goal_position(f64::NAN), dynamixel::POSITION_CENTRE);
    }

    #[test]
    fn thrust_is_clamped_and_nan_is_zero() {
        let limits = ThrustLimits::default();
        assert_eq!(limits.clamp(100.0), 36.3);
        assert_eq!(limits.clamp(-100.0), -18.0);
        assert_eq!(limits.clamp(f64::NAN), 0.0);
        assert_eq!(limits.clamp(10.0), 10.0);
    }
}
