//! What the `auv-control` process needs between the bus and the autopilot, as pure functions:
//! bus messages to the library's types and back, and the sonar picture that turns one-beam
//! pings into the set of contacts the avoidance laws look at.

use crate::autopilot::{Command as AutopilotCommand, ControlOutput, ManualCommand, Mode, NavState};
use crate::avoidance::SonarContact;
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

/// A contact remembered in the navigation frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Remembered {
    north_m: f64,
    east_m: f64,
    down_m: f64,
    strength: f64,
    seen_ns: u64,
}

/// The sonar picture: a scanning sonar sees one bearing per ping, so the contacts of recent
/// pings are kept, fixed in the NED frame where they were seen, and each step re-expressed
/// relative to the vehicle (range, bearing, elevation) as the avoidance laws expect. Contacts
/// older than `memory_ns` are forgotten; a new ping along a bearing replaces what was remembered
/// along that bearing.
#[derive(Debug, Clone)]
pub struct SonarPicture {
    contacts: [Remembered; 64],
    len: usize,
    memory_ns: u64,
    level_beam: bool,
    vertical_scan: bool,
}

impl SonarPicture {
    pub fn new(memory_ns: u64) -> Self {
        Self {
            contacts: [Remembered::default(); 64],
            len: 0,
            memory_ns,
            level_beam: false,
            vertical_scan: false,
        }
    }

    /// For a head scanning the vehicle's vertical plane (its pings step in elevation, each
    /// with its `beam_elevation_rad`): a new ping replaces what was remembered along its
    /// elevation instead of its bearing. Such a head measures elevation, so this also turns
    /// the level beam off.
    pub fn with_vertical_scan(mut self, vertical: bool) -> Self {
        self.vertical_scan = vertical;
        if vertical {
            self.level_beam = false;
        }
        self
    }

    /// For a sonar that measures no elevation (a single-beam scanner such as the Ping360,
    /// whose 25-40° fan beam cannot tell where in it an echo came from; its driver reports
    /// elevation 0): every echo is put at the vehicle's depth, at its range horizontally,
    /// whatever the pitch. Taking elevation 0 along the tilted beam axis instead puts an echo
    /// 30 m ahead 2.6 m above or below the vehicle at 5° of pitch, and the horizontal
    /// avoidance's depth band then dropped obstacles the vehicle was about to hit.
    pub fn with_level_beam(mut self, level: bool) -> Self {
        self.level_beam = level;
        self
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn forget(&mut self, keep: impl Fn(&Remembered) -> bool) {
        let mut write = 0;
        for read in 0..self.len {
            if keep(&self.contacts[read]) {
                self.contacts[write] = self.contacts[read];
                write += 1;
            }
        }
        self.len = write;
    }

    /// Takes one ping's contacts, seen from `nav` at `now_ns`.
    pub fn add_ping(&mut self, ping: &ipc_types::SonarContacts, nav: &NavState, now_ns: u64) {
        let memory = self.memory_ns;
        self.forget(|c| now_ns.saturating_sub(c.seen_ns) <= memory);
        let [_, pitch, yaw] = nav.euler_rad;
        // Replace what was remembered along this ping's bearing, or elevation for a vertical
        // scan (within half a beam width).
        let beam_bearing = ping.beam_bearing_rad as f64;
        let beam_elevation = ping.beam_elevation_rad as f64;
        let here = nav.position_ned_m;
        let half_beam = 1.5_f64.to_radians();
        if self.vertical_scan {
            self.forget(|c| {
                let (dn, de, dd) = (c.north_m - here[0], c.east_m - here[1], c.down_m - here[2]);
                let elevation = dd.atan2(dn.hypot(de)) + pitch;
                (elevation - beam_elevation).abs() > half_beam
            });
        } else {
            self.forget(|c| {
                let bearing = (c.east_m - here[1]).atan2(c.north_m - here[0]) - yaw;
                crate::angle::wrap_pi(bearing - beam_bearing).abs() > half_beam
            });
        }
        for contact in ping.contacts() {
            if self.len == self.contacts.len() || !contact.range_m.is_finite() {
                break;
            }
            let range = contact.range_m as f64;
            let bearing = yaw + contact.bearing_rad as f64;
            // Elevation is in body axes (positive down); below the horizon by elevation − θ.
            let depression = if self.level_beam {
                0.0
            } else {
                contact.elevation_rad as f64 - pitch
            };
            let horizontal = range * depression.cos();
            self.contacts[self.len] = Remembered {
                north_m: here[0] + horizontal * bearing.cos(),
                east_m: here[1] + horizontal * bearing.sin(),
                down_m: here[2] + range * depression.sin(),
                strength: contact.strength as f64,
                seen_ns: now_ns,
            };
            self.len += 1;
        }
    }

    /// The remembered contacts relative to `nav`, written into `out`; returns how many.
    pub fn relative_to(&self, nav: &NavState, out: &mut [SonarContact]) -> usize {
        let here = nav.position_ned_m;
        let [_, pitch, yaw] = nav.euler_rad;
        let mut n = 0;
        for c in &self.contacts[..self.len] {
            if n == out.len() {
                break;
            }
            let (dn, de, dd) = (c.north_m - here[0], c.east_m - here[1], c.down_m - here[2]);
            let horizontal = (dn * dn + de * de).sqrt();
            out[n] = SonarContact {
                range_m: (horizontal * horizontal + dd * dd).sqrt(),
                bearing_rad: crate::angle::wrap_pi(de.atan2(dn) - yaw),
                elevation_rad: dd.atan2(horizontal) + pitch,
                strength: c.strength,
            };
            n += 1;
        }
        n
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
    use ipc_types::{MissionItem, SonarContacts};

    fn nav_at(north: f64, east: f64, yaw: f64) -> NavState {
        NavState {
            position_ned_m: [north, east, 2.0],
            euler_rad: [0.0, 0.0, yaw],
            velocity_body_mps: [1.5, 0.0, 0.0],
            body_rate_radps: [0.0; 3],
            altitude_m: 10.0,
            valid: true,
            age_s: 0.0,
            position_sigma_m: 0.5,
        }
    }

    #[test]
    fn a_contact_stays_put_in_the_world_as_the_vehicle_moves_and_turns() {
        let mut picture = SonarPicture::new(2_000_000_000);
        let mut ping = SonarContacts {
            beam_bearing_rad: 0.3,
            ..SonarContacts::default()
        };
        ping.push(ipc_types::SonarContact {
            range_m: 20.0,
            bearing_rad: 0.3,
            elevation_rad: 0.0,
            strength: 0.9,
        });
        picture.add_ping(&ping, &nav_at(0.0, 0.0, 0.0), 0);
        // Obstacle at (20 cos 0.3, 20 sin 0.3). Move 5 m north and turn 90° to starboard.
        let mut out = [SonarContact::default(); 8];
        let n = picture.relative_to(&nav_at(5.0, 0.0, core::f64::consts::FRAC_PI_2), &mut out);
        assert_eq!(n, 1);
        let (dn, de) = (20.0 * 0.3f64.cos() - 5.0, 20.0 * 0.3f64.sin());
        assert!((out[0].range_m - (dn * dn + de * de).sqrt()).abs() < 1e-4);
        let expected = crate::angle::wrap_pi(de.atan2(dn) - core::f64::consts::FRAC_PI_2);
        assert!(
            (out[0].bearing_rad - expected).abs() < 1e-6,
            "{}",
            out[0].bearing_rad
        );
        // Forgotten after the memory.
        picture.add_ping(
            &SonarContacts::default(),
            &nav_at(5.0, 0.0, 0.0),
            3_000_000_000,
        );
        assert!(picture.is_empty());
    }

    #[test]
    fn a_level_beam_puts_echoes_at_the_vehicle_depth_whatever_the_pitch() {
        let mut ping = SonarContacts::default();
        ping.push(ipc_types::SonarContact {
            range_m: 30.0,
            ..ipc_types::SonarContact::EMPTY
        });
        let mut nav = nav_at(0.0, 0.0, 0.0);
        nav.euler_rad[1] = 5f64.to_radians();
        let mut out = [SonarContact::default(); 4];
        let mut tilted = SonarPicture::new(10_000_000_000);
        tilted.add_ping(&ping, &nav, 0);
        tilted.relative_to(&nav_at(0.0, 0.0, 0.0), &mut out);
        let (_, down) = out[0].horizontal_and_down_m(0.0);
        assert!(
            (down + 30.0 * 5f64.to_radians().sin()).abs() < 1e-3,
            "{down}"
        );
        let mut level = SonarPicture::new(10_000_000_000).with_level_beam(true);
        level.add_ping(&ping, &nav, 0);
        level.relative_to(&nav_at(0.0, 0.0, 0.0), &mut out);
        let (h, down) = out[0].horizontal_and_down_m(0.0);
        assert!(down.abs() < 1e-9 && (h - 30.0).abs() < 1e-6);
    }

    #[test]
    fn a_new_ping_along_a_bearing_replaces_what_was_seen_there() {
        let mut picture = SonarPicture::new(10_000_000_000);
        let mut ping = SonarContacts::default();
        ping.push(ipc_types::SonarContact {
            range_m: 20.0,
            ..ipc_types::SonarContact::EMPTY
        });
        picture.add_ping(&ping, &nav_at(0.0, 0.0, 0.0), 0);
        // The same bearing, now clear: the old contact goes.
        picture.add_ping(&SonarContacts::default(), &nav_at(0.0, 0.0, 0.0), 1);
        assert!(picture.is_empty());
    }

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
