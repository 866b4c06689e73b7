//! The actuators' logic, apart from their I/O: the rudder linkage (bus angle ↔ servo position)
//! the thruster's limits, and what to command for a setpoint (or for none).

use auv_wire::dynamixel;
use serde::Deserialize;

pub mod config;
pub mod stage;
pub use config::{ActuatorsConfig, ConfigError};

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

/// Why the actuators command what they do this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandSource {
    /// A fresh setpoint, clamped to the stops and limits.
    Setpoint,
    /// No setpoint within the time-out: thrust 0, rudder 0.
    Stale,
    /// A setpoint with a non-finite command: refused whole, thrust 0, rudder 0.
    Refused,
    /// The supervisor's override is latched: thrust 0, rudder 0, whatever the setpoint says.
    Overridden,
}

/// What goes to the rudder servo and the thruster this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commanded {
    pub rudder_rad: f64,
    pub thrust_n: f64,
    /// The setpoint's `origin_ns` (0 when none was used).
    pub origin_ns: u64,
    pub source: CommandSource,
}

impl Commanded {
    /// Thrust 0, rudder 0.
    pub const fn safe(source: CommandSource) -> Self {
        Self {
            rudder_rad: 0.0,
            thrust_n: 0.0,
            origin_ns: 0,
            source,
        }
    }
}

/// The command for `setpoint` (`None`: none arrived) at `now_ns`: a setpoint older than
/// `timeout_ns`, or stamped ahead of now beyond [`ipc_types::FUTURE_TOLERANCE_NS`], is stale and one with a NaN or infinite rudder or thrust is refused, both
/// giving thrust 0 and rudder 0; otherwise the rudder is clamped to its stops and the thrust
/// to its limits.
pub fn command_for(
    setpoint: Option<&ipc_types::Setpoint>,
    now_ns: u64,
    timeout_ns: u64,
    rudder: &RudderLinkage,
    thrust: &ThrustLimits,
) -> Commanded {
    // A stamp further ahead of now than the clocks' tolerance is wrong, not fresh: stale.
    let Some(s) = setpoint.filter(|s| ipc_types::is_fresh(s.header.stamp_ns, now_ns, timeout_ns))
    else {
        return Commanded::safe(CommandSource::Stale);
    };
    if !(s.rudder_rad.is_finite() && s.thrust_n.is_finite()) {
        return Commanded::safe(CommandSource::Refused);
    }
    Commanded {
        rudder_rad: s.rudder_rad.clamp(-rudder.limit_rad, rudder.limit_rad),
        thrust_n: thrust.clamp(s.thrust_n),
        origin_ns: s.header.origin_ns,
        source: CommandSource::Setpoint,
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

    fn setpoint(stamp_ns: u64, rudder_rad: f64, thrust_n: f64) -> ipc_types::Setpoint {
        ipc_types::Setpoint {
            header: ipc_types::Header {
                stamp_ns,
                origin_ns: stamp_ns - 5,
                ..Default::default()
            },
            rudder_rad,
            thrust_n,
            ..Default::default()
        }
    }

    #[test]
    fn a_fresh_setpoint_is_clamped_and_a_stale_or_missing_one_is_safe() {
        let (r, t) = (RudderLinkage::default(), ThrustLimits::default());
        let ms = 1_000_000;
        let fresh = command_for(
            Some(&setpoint(100 * ms, 1.0, 99.0)),
            150 * ms,
            200 * ms,
            &r,
            &t,
        );
        assert_eq!(fresh.source, CommandSource::Setpoint);
        assert!((fresh.rudder_rad - 30f64.to_radians()).abs() < 1e-12);
        assert_eq!(fresh.thrust_n, 36.3);
        assert_eq!(fresh.origin_ns, 100 * ms - 5);
        let old = command_for(
            Some(&setpoint(100 * ms, 0.1, 10.0)),
            301 * ms,
            200 * ms,
            &r,
            &t,
        );
        assert_eq!(old, Commanded::safe(CommandSource::Stale));
        assert_eq!(
            command_for(None, 0, 200 * ms, &r, &t),
            Commanded::safe(CommandSource::Stale)
        );
    }

    /// A setpoint stamped ahead of the clock (a publisher with a bad clock, or one frozen after
    /// stamping into the future) is no setpoint: stale until its stamp is no longer ahead.
    #[test]
    fn a_setpoint_stamped_in_the_future_is_stale_until_its_stamp_is_reached() {
        let (r, t) = (RudderLinkage::default(), ThrustLimits::default());
        let ms = 1_000_000;
        let now = 100_000 * ms;
        let ahead = setpoint(now + 10_000 * ms, 0.1, 10.0);
        for at in [now, now + 5_000 * ms, now + 9_900 * ms] {
            assert_eq!(
                command_for(Some(&ahead), at, 200 * ms, &r, &t),
                Commanded::safe(CommandSource::Stale),
                "{} ms before the stamp",
                (now + 10_000 * ms - at) / ms
            );
        }
        let at_stamp = command_for(Some(&ahead), now + 10_000 * ms, 200 * ms, &r, &t);
        assert_eq!(at_stamp.source, CommandSource::Setpoint);
        assert_eq!((at_stamp.rudder_rad, at_stamp.thrust_n), (0.1, 10.0));
        // Within the clocks' tolerance of each other: fresh.
        let just_ahead = setpoint(now + ipc_types::FUTURE_TOLERANCE_NS, 0.1, 10.0);
        assert_eq!(
            command_for(Some(&just_ahead), now, 200 * ms, &r, &t).source,
            CommandSource::Setpoint
        );
    }

    #[test]
    fn a_setpoint_with_a_nan_or_infinite_command_is_refused_whole() {
        let (r, t) = (RudderLinkage::default(), ThrustLimits::default());
        for (rudder, thrust) in [
            (f64::NAN, 10.0),
            (-f64::NAN, 10.0),
            (0.1, f64::NAN),
            (f64::INFINITY, 10.0),
            (0.1, f64::NEG_INFINITY),
        ] {
            let c = command_for(Some(&setpoint(10, rudder, thrust)), 10, 200, &r, &t);
            assert_eq!(
                c,
                Commanded::safe(CommandSource::Refused),
                "{rudder} {thrust}"
            );
        }
    }
}
