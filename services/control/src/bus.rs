//! What the `auv-control` process needs between the bus and the autopilot, as pure functions:
//! bus messages to the library's types and back, and the sonar picture that turns one-beam
//! pings into the set of contacts the avoidance laws look at.

use crate::autopilot::{Command as AutopilotCommand, ControlOutput, ManualCommand, Mode, NavState};
use crate::mission::{Mission, MissionError, SpeedRef, VerticalRef, Waypoint};
use ipc_types::{ControlMode, MissionItemKind, MissionPlan, NavMode, Setpoint, setpoint_flags};

/// The library's mode for a bus mode.
pub fn mode_from_bus(mode: ControlMode) -> Mode {
    match mode {
        ControlMode::Idle => Mode::Idle,
        ControlMode::Manual => Mode::Manual,
        ControlMode::HeadingHold => Mode::HeadingHold,
        ControlMode::DepthHold => Mode::DepthHold,
        ControlMode::Mission => Mode::Mission,
        ControlMode::Surface => Mode::Surface,
        ControlMode::Abort => Mode::Abort,
    }
}

/// The bus mode for a library mode.
pub fn mode_to_bus(mode: Mode) -> ControlMode {
    match mode {
        Mode::Idle => ControlMode::Idle,
        Mode::Manual => ControlMode::Manual,
        Mode::HeadingHold => ControlMode::HeadingHold,
        Mode::DepthHold => ControlMode::DepthHold,
        Mode::Mission => ControlMode::Mission,
        Mode::Surface => ControlMode::Surface,
        Mode::Abort => ControlMode::Abort,
    }
}

/// The autopilot's view of a `nav/state` sample that is `age_s` old.
pub fn nav_from_bus(nav: &ipc_types::NavState, age_s: f64) -> NavState {
    let valid = matches!(nav.mode, NavMode::Navigating | NavMode::DeadReckoning)
        && nav.header.has(ipc_types::status::VALID);
    NavState {
        position_ned_m: nav.position_ned_m,
        euler_rad: nav.euler_rad,
        velocity_body_mps: nav.velocity_body_mps,
        body_rate_radps: nav.body_rate_radps,
        altitude_m: nav.altitude_m,
        valid,
        age_s,
        position_sigma_m: (nav.covariance_diag[0] + nav.covariance_diag[1]).sqrt(),
    }
}

/// The age of navigation stamped `stamp_ns` at `now_ns` (s).
pub fn nav_age_s(stamp_ns: u64, now_ns: u64) -> f64 {
    // A stamp ahead of the clock (beyond the tolerance) is invalid: infinitely old.
    ipc_types::age_ns(stamp_ns, now_ns).map_or(f64::INFINITY, |age_ns| age_ns as f64 * 1e-9)
}

/// A bus mission as the autopilot's; items after a `Surface` item are ignored.
pub fn mission_from_bus(plan: &MissionPlan) -> Result<Mission, MissionError> {
    let mut waypoints = [Waypoint::at_depth(0.0, 0.0, 0.0, 0.0, 1.0); MissionPlan::CAPACITY];
    let mut count = 0;
    for item in plan.items() {
        if item.kind == MissionItemKind::Surface {
            break;
        }
        let vertical = if item.altitude_m.is_finite() && !item.depth_m.is_finite() {
            VerticalRef::Altitude(item.altitude_m)
        } else {
            VerticalRef::Depth(item.depth_m)
        };
        let speed = if item.segment_time_s > 0.0 {
            SpeedRef::Timed(item.segment_time_s)
        } else {
            SpeedRef::Fixed(item.speed_mps)
        };
        waypoints[count] = Waypoint {
            north_m: item.north_m,
            east_m: item.east_m,
            vertical,
            speed,
            acceptance_radius_m: item.acceptance_radius_m,
        };
        count += 1;
    }
    Mission::new(&waypoints[..count])
}

/// The autopilot's command for a bus `SetMode` command, given the current navigation (to hold
/// the current heading or depth when the command leaves them NaN).
pub fn command_from_bus(command: &ipc_types::Command, nav: &NavState) -> AutopilotCommand {
    AutopilotCommand {
        mode: mode_from_bus(command.mode),
        heading_rad: Some(if command.heading_rad.is_finite() {
            command.heading_rad
        } else {
            nav.euler_rad[2]
        }),
        depth_m: Some(if command.depth_m.is_finite() {
            command.depth_m
        } else {
            nav.position_ned_m[2]
        }),
        speed_mps: if command.speed_mps.is_finite() {
            command.speed_mps
        } else {
            0.0
        },
        manual: ManualCommand::default(),
    }
}

/// A joystick input from the bus (`CommandKind::ManualInput`) and when it was sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualInput {
    pub command: ManualCommand,
    pub stamp_ns: u64,
}

impl ManualInput {
    pub fn from_bus(command: &ipc_types::Command) -> Self {
        Self {
            command: ManualCommand {
                rudder_rad: command.rudder_rad,
                thrust_n: command.thrust_n,
                mass_position_m: command.mass_position_m,
            },
            stamp_ns: command.header.stamp_ns,
        }
    }
}

/// What manual mode obeys at `now_ns`: the latest input while it is at most `timeout_ns` old,
/// else the safe command (no thrust, rudder centred, mass aft: the vehicle floats up).
pub fn manual_command(latest: Option<ManualInput>, now_ns: u64, timeout_ns: u64) -> ManualCommand {
    match latest {
        Some(input) if ipc_types::is_fresh(input.stamp_ns, now_ns, timeout_ns) => input.command,
        _ => ManualCommand {
            rudder_rad: 0.0,
            thrust_n: 0.0,
            // Saturated to the aft limit by the autopilot.
            mass_position_m: -1.0,
        },
    }
}

/// The bus setpoint for an autopilot output.
pub fn setpoint_to_bus(output: &ControlOutput) -> Setpoint {
    let mut flags = 0;
    if output.mission_complete {
        flags |= setpoint_flags::MISSION_COMPLETE;
    }
    if output.nav_fault {
        flags |= setpoint_flags::NAV_FAULT;
    }
    if output.abort_latched {
        flags |= setpoint_flags::ABORT_LATCHED;
    }
    if output.obstacles_counted > 0 || output.vertical_avoidance_active {
        flags |= setpoint_flags::AVOIDING;
    }
    Setpoint {
        rudder_rad: output.rudder_rad,
        thrust_n: output.thrust_n,
        mass_position_m: output.mass_position_m,
        heading_ref_rad: output.heading_ref_rad,
        depth_ref_m: output.depth_ref_m,
        speed_ref_mps: output.speed_ref_mps,
        mode: mode_to_bus(output.mode),
        waypoint_index: output.waypoint_index,
        waypoints_reached: output.waypoints_reached,
        waypoints_total: output.waypoints_total,
        flags,
        ..Setpoint::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_input_is_obeyed_while_fresh_then_the_vehicle_is_made_safe() {
        let input = ManualInput {
            command: ManualCommand {
                rudder_rad: 0.2,
                thrust_n: 20.0,
                mass_position_m: 0.05,
            },
            stamp_ns: 1_000_000_000,
        };
        let timeout = 1_000_000_000;
        assert_eq!(
            manual_command(Some(input), 1_500_000_000, timeout),
            input.command
        );
        assert_eq!(
            manual_command(Some(input), 2_000_000_000, timeout),
            input.command
        );
        let safe = manual_command(Some(input), 2_000_000_001, timeout);
        assert_eq!((safe.rudder_rad, safe.thrust_n), (0.0, 0.0));
        assert!(safe.mass_position_m < 0.0);
        assert_eq!(manual_command(None, 0, timeout), safe);
    }
    use ipc_types::MissionItem;

    #[test]
    fn bus_missions_map_depth_altitude_speed_and_timed_legs() {
        let mut plan = MissionPlan {
            count: 3,
            ..MissionPlan::default()
        };
        plan.items[0] = MissionItem {
            north_m: 12.0,
            depth_m: 2.5,
            altitude_m: f64::NAN,
            speed_mps: 1.5,
            acceptance_radius_m: 1.0,
            ..MissionItem::default()
        };
        plan.items[1] = MissionItem {
            east_m: 12.0,
            depth_m: f64::NAN,
            altitude_m: 3.0,
            segment_time_s: 60.0,
            acceptance_radius_m: 2.0,
            ..MissionItem::default()
        };
        plan.items[2] = MissionItem {
            kind: MissionItemKind::Surface,
            ..MissionItem::default()
        };
        let mission = mission_from_bus(&plan).unwrap();
        assert_eq!(mission.len(), 2, "the surface item ends the mission");
        assert_eq!(mission.get(0).unwrap().vertical, VerticalRef::Depth(2.5));
        assert_eq!(mission.get(1).unwrap().vertical, VerticalRef::Altitude(3.0));
        assert_eq!(mission.get(1).unwrap().speed, SpeedRef::Timed(60.0));
    }

    #[test]
    fn stale_flags_make_navigation_invalid() {
        let mut nav = ipc_types::NavState {
            mode: NavMode::Navigating,
            ..ipc_types::NavState::default()
        };
        assert!(!nav_from_bus(&nav, 0.0).valid, "not flagged VALID");
        nav.header.status = ipc_types::status::VALID;
        assert!(nav_from_bus(&nav, 0.0).valid);
        nav.mode = NavMode::Aligning;
        assert!(!nav_from_bus(&nav, 0.0).valid);
    }

    /// A frozen or corrupted estimator stamping ahead of the clock: its navigation is stale,
    /// never fresh (the age saturated to 0 before).
    #[test]
    fn navigation_stamped_in_the_future_is_stale() {
        let now = 50_000_000_000;
        assert_eq!(nav_age_s(now - 20_000_000, now), 0.02);
        assert_eq!(nav_age_s(now + 5_000_000, now), 0.0, "within the tolerance");
        let ahead = nav_age_s(now + 2_000_000_000, now);
        assert!(ahead > 1e6, "2 s ahead of the clock: age {ahead} s");
    }

    #[test]
    fn manual_input_stamped_in_the_future_is_not_obeyed() {
        let input = ManualInput {
            command: ManualCommand {
                rudder_rad: 0.2,
                thrust_n: 20.0,
                mass_position_m: 0.05,
            },
            stamp_ns: 90_000_000_000,
        };
        let held = manual_command(Some(input), 10_000_000_000, 1_000_000_000);
        assert_eq!(
            held.thrust_n, 0.0,
            "obeyed an input stamped 80 s ahead: {held:?}"
        );
    }
}
