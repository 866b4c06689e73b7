//! Bus state → MAVLink telemetry: HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED,
//! GLOBAL_POSITION_INT, VFR_HUD, NAMED_VALUE_FLOAT, MISSION_CURRENT and STATUSTEXT.

use ipc_types::geo::Origin;
use ipc_types::{
    ActuatorState, ControlMode, MassShifterState, NavMode, NavState, ServiceState, Setpoint,
    StackStatus, setpoint_flags,
};
use mavlink::dialects::common::*;

/// What the ground station is told about, as last seen on the bus.
#[derive(Debug, Default, Clone)]
pub struct VehicleView {
    pub nav: Option<NavState>,
    pub setpoint: Option<Setpoint>,
    pub actuators: Option<ActuatorState>,
    pub mass: Option<MassShifterState>,
    pub status: Option<StackStatus>,
    pub abort_latched: bool,
}

/// The stack has no separate arming: the vehicle drives its actuators in every mode but idle,
/// surface and abort, and that is what HEARTBEAT reports as armed.
pub fn armed(mode: ControlMode) -> bool {
    !matches!(
        mode,
        ControlMode::Idle | ControlMode::Surface | ControlMode::Abort
    )
}

/// ControlMode ↔ HEARTBEAT.custom_mode: the enum's number.
pub fn custom_mode(mode: ControlMode) -> u32 {
    mode as u32
}

/// HEARTBEAT.custom_mode → ControlMode (abort is not a mode one can ask for).
pub fn control_mode(custom_mode: u32) -> Option<ControlMode> {
    Some(match custom_mode {
        0 => ControlMode::Idle,
        1 => ControlMode::Manual,
        2 => ControlMode::HeadingHold,
        3 => ControlMode::DepthHold,
        4 => ControlMode::Mission,
        5 => ControlMode::Surface,
        _ => return None,
    })
}

fn ms(stamp_ns: u64) -> u32 {
    // CLOCK_MONOTONIC counts from boot: time_boot_ms as MAVLink means it.
    (stamp_ns / 1_000_000) as u32
}

impl VehicleView {
    fn mode(&self) -> ControlMode {
        if self.abort_latched {
            return ControlMode::Abort;
        }
        self.setpoint.map_or(ControlMode::Idle, |s| s.mode)
    }

    pub fn heartbeat(&self) -> MavMessage {
        let mode = self.mode();
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed(mode) {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        base |= match mode {
            ControlMode::Mission => MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED,
            ControlMode::Manual => MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
            ControlMode::HeadingHold | ControlMode::DepthHold => {
                MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            }
            _ => MavModeFlag::empty(),
        };
        let nav_fault = self
            .setpoint
            .is_some_and(|s| s.flags & setpoint_flags::NAV_FAULT != 0);
        let system_status = if mode == ControlMode::Abort {
            MavState::MAV_STATE_EMERGENCY
        } else if self.nav.is_none() || self.setpoint.is_none() {
            MavState::MAV_STATE_BOOT
        } else if nav_fault {
            MavState::MAV_STATE_CRITICAL
        } else if armed(mode) {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: custom_mode(mode),
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: base,
            system_status,
            mavlink_version: 3,
        })
    }

    /// Sensor present/enabled/healthy bits from the launcher's table: a sensor is present when
    /// its service is in the stack, and healthy when that service is ready (a bit that two
    /// services share, the proximity bit of the two sonars, when every one present is).
    pub fn sys_status(&self, health_of: impl Fn(&str) -> Option<ServiceState>) -> MavMessage {
        type S = MavSysStatusSensor;
        let map: [(&str, MavSysStatusSensor); 8] = [
            (
                "imu",
                S::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | S::MAV_SYS_STATUS_SENSOR_3D_MAG,
            ),
            ("gps", S::MAV_SYS_STATUS_SENSOR_GPS),
            ("depth", S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE),
            // A DVL has no bit of its own; ArduSub reports its DVL as vision position too.
            ("dvl", S::MAV_SYS_STATUS_SENSOR_VISION_POSITION),
            ("sonar", S::MAV_SYS_STATUS_SENSOR_PROXIMITY),
            ("sonar-vertical", S::MAV_SYS_STATUS_SENSOR_PROXIMITY),
            ("estimator", S::MAV_SYS_STATUS_AHRS),
            ("actuators", S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS),
        ];
        let mut present = S::empty();
        let mut healthy = S::empty();
        let mut unhealthy = S::empty();
        for (service, bits) in map {
            match health_of(service) {
                Some(ServiceState::Ready) => {
                    present |= bits;
                    healthy |= bits;
                }
                Some(_) => {
                    present |= bits;
                    unhealthy |= bits;
                }
                None => {}
            }
        }
        healthy &= !unhealthy;
        if health_of("control").is_some() {
            let control = S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
                | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL;
            present |= control;
            if health_of("control") == Some(ServiceState::Ready) {
                healthy |= control;
            }
        }
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: present,
            onboard_control_sensors_health: healthy,
            load: 0,
            // The vehicle model has no battery: "not sent" as MAVLink spells it.
            voltage_battery: u16::MAX,
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: 0,
            errors_count1: 0,
            errors_count2: 0,
            errors_count3: 0,
            errors_count4: 0,
            battery_remaining: -1,
            ..Default::default()
        })
    }

    /// The navigation state, unless there is none or it must not be used.
    fn valid_nav(&self) -> Option<NavState> {
        self.nav.filter(|n| n.mode != NavMode::Invalid)
    }

    pub fn attitude(&self) -> Option<MavMessage> {
        let nav = self.valid_nav()?;
        Some(MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms(nav.header.stamp_ns),
            roll: nav.euler_rad[0] as f32,
            pitch: nav.euler_rad[1] as f32,
            yaw: nav.euler_rad[2] as f32,
            rollspeed: nav.body_rate_radps[0] as f32,
            pitchspeed: nav.body_rate_radps[1] as f32,
            yawspeed: nav.body_rate_radps[2] as f32,
        }))
    }

    pub fn local_position(&self) -> Option<MavMessage> {
        let nav = self.valid_nav()?;
        Some(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: ms(nav.header.stamp_ns),
            x: nav.position_ned_m[0] as f32,
            y: nav.position_ned_m[1] as f32,
            z: nav.position_ned_m[2] as f32,
            vx: nav.velocity_ned_mps[0] as f32,
            vy: nav.velocity_ned_mps[1] as f32,
            vz: nav.velocity_ned_mps[2] as f32,
        }))
    }

    pub fn global_position(&self, origin: &Origin) -> Option<MavMessage> {
        let nav = self.valid_nav()?;
        let (lat, lon) = origin.to_geodetic(nav.position_ned_m[0], nav.position_ned_m[1]);
        let altitude_m = origin.altitude_m - nav.position_ned_m[2];
        let cm = |v: f64| (v * 100.0).clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        Some(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: ms(nav.header.stamp_ns),
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            alt: (altitude_m * 1000.0).round() as i32,
            relative_alt: (-nav.position_ned_m[2] * 1000.0).round() as i32,
            vx: cm(nav.velocity_ned_mps[0]),
            vy: cm(nav.velocity_ned_mps[1]),
            vz: cm(nav.velocity_ned_mps[2]),
            hdg: (heading_deg(nav.euler_rad[2]) * 100.0).round() as u16 % 36000,
        }))
    }

    /// Speed through the water (DVL-aided body surge), heading, depth as negative altitude.
    pub fn vfr_hud(&self, max_thrust_n: f64) -> Option<MavMessage> {
        let nav = self.valid_nav()?;
        let ground = nav.velocity_ned_mps[0].hypot(nav.velocity_ned_mps[1]);
        let throttle = self
            .actuators
            .map_or(0.0, |a| a.thrust_n / max_thrust_n * 100.0);
        Some(MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: nav.velocity_body_mps[0] as f32,
            groundspeed: ground as f32,
            alt: -nav.position_ned_m[2] as f32,
            climb: -nav.velocity_ned_mps[2] as f32,
            heading: heading_deg(nav.euler_rad[2]).round() as i16 % 360,
            throttle: throttle.clamp(0.0, 100.0) as u16,
        }))
    }

    /// `mass_m` (mass-shifter position, m) and `rudder_deg`, each once its source was heard
    /// (an array, not a `Vec`: the loop sends these at 10 Hz and allocates nothing).
    pub fn named_values(&self) -> [Option<MavMessage>; 2] {
        [
            self.mass
                .map(|mass| named("mass_m", mass.header.stamp_ns, mass.position_m as f32)),
            self.actuators.map(|actuators| {
                named(
                    "rudder_deg",
                    actuators.header.stamp_ns,
                    actuators.rudder_rad.to_degrees() as f32,
                )
            }),
        ]
    }

    pub fn mission_current(&self) -> Option<MavMessage> {
        let setpoint = self.setpoint?;
        (setpoint.waypoints_total > 0).then_some(MavMessage::MISSION_CURRENT(
            MISSION_CURRENT_DATA {
                seq: setpoint.waypoint_index as u16,
                total: setpoint.waypoints_total as u16,
                mission_id: setpoint.mission_id,
                ..Default::default()
            },
        ))
    }
}

fn heading_deg(yaw_rad: f64) -> f64 {
    yaw_rad.to_degrees().rem_euclid(360.0)
}

fn named(name: &str, stamp_ns: u64, value: f32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms: ms(stamp_ns),
        value,
        name: name.into(),
    })
}

/// A STATUSTEXT (cut at 50 bytes).
pub fn status_text(severity: MavSeverity, text: &str) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        ..Default::default()
    })
}

/// What changed in the launcher's table since `before`, as ground-station texts: restarts,
/// failures, an abort.
pub fn stack_events(before: &StackStatus, now: &StackStatus) -> Vec<MavMessage> {
    let mut out = Vec::new();
    for row in now.services() {
        let old = before
            .services()
            .iter()
            .find(|r| r.name.as_str() == row.name.as_str());
        let name = row.name.as_str();
        if let Some(old) = old {
            if row.restarts > old.restarts {
                out.push(status_text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("{name} restarted ({} restarts)", row.restarts),
                ));
            }
            if row.state != old.state && matches!(row.state, ipc_types::SupervisedState::Failed) {
                out.push(status_text(
                    MavSeverity::MAV_SEVERITY_ERROR,
                    &format!("{name} failed"),
                ));
            }
        }
        // A service's note (why it is degraded: a parameter file moved aside, a full disk, an
        // insecure link) is said once, when it appears or changes.
        let old_note = old.map_or("", |r| r.note.as_str());
        if !row.note.is_empty() && row.note.as_str() != old_note {
            out.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("{name}: {}", row.note.as_str()),
            ));
        }
    }
    if now.abort_latched && !before.abort_latched {
        out.push(status_text(
            MavSeverity::MAV_SEVERITY_EMERGENCY,
            "ABORT latched: surfacing",
        ));
    }
    out
}

/// The supervision state of `service` in `status`, as ServiceState (for SYS_STATUS).
pub fn service_state(status: &StackStatus, service: &str) -> Option<ServiceState> {
    let row = status
        .services()
        .iter()
        .find(|r| r.name.as_str() == service)?;
    Some(match row.state {
        ipc_types::SupervisedState::Ready => ServiceState::Ready,
        ipc_types::SupervisedState::Degraded => ServiceState::Degraded,
        _ => ServiceState::Starting,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(mode: ControlMode) -> VehicleView {
        let mut nav = NavState {
            mode: NavMode::Navigating,
            ..NavState::default()
        };
        nav.position_ned_m = [100.0, -50.0, 2.0];
        nav.velocity_ned_mps = [1.0, 0.0, 0.1];
        nav.velocity_body_mps = [1.2, 0.0, 0.0];
        nav.euler_rad = [0.0, 0.1, -std::f64::consts::FRAC_PI_2];
        VehicleView {
            nav: Some(nav),
            setpoint: Some(Setpoint {
                mode,
                ..Setpoint::default()
            }),
            ..VehicleView::default()
        }
    }

    #[test]
    fn a_sensor_bit_two_services_share_is_healthy_only_when_both_are() {
        type S = MavSysStatusSensor;
        let status = |vertical: Option<ServiceState>| {
            let MavMessage::SYS_STATUS(s) =
                view(ControlMode::Mission).sys_status(|name| match name {
                    "sonar" => Some(ServiceState::Ready),
                    "sonar-vertical" => vertical,
                    _ => None,
                })
            else {
                panic!()
            };
            (
                s.onboard_control_sensors_present
                    .contains(S::MAV_SYS_STATUS_SENSOR_PROXIMITY),
                s.onboard_control_sensors_health
                    .contains(S::MAV_SYS_STATUS_SENSOR_PROXIMITY),
            )
        };
        assert_eq!(status(Some(ServiceState::Ready)), (true, true));
        assert_eq!(status(Some(ServiceState::Degraded)), (true, false));
        assert_eq!(status(None), (true, true), "a stack with one sonar");
    }

    #[test]
    fn a_services_note_is_said_once_when_it_appears_or_changes() {
        use ipc_types::{Name32, ServiceRow, StackStatus, Text96};
        let table = |note: &str| {
            let mut status = StackStatus {
                count: 1,
                ..StackStatus::default()
            };
            status.services[0] = ServiceRow {
                name: Name32::new("control"),
                note: Text96::new(note),
                ..ServiceRow::default()
            };
            status
        };
        let texts = |before: &StackStatus, now: &StackStatus| -> Vec<String> {
            stack_events(before, now)
                .into_iter()
                .map(|m| match m {
                    MavMessage::STATUSTEXT(t) => t.text.to_str().unwrap().to_owned(),
                    other => panic!("{other:?}"),
                })
                .collect()
        };
        let (none, bad) = (table(""), table("parameter file moved aside"));
        assert_eq!(texts(&none, &bad), ["control: parameter file moved aside"]);
        assert!(texts(&bad, &bad).is_empty(), "said again");
        assert!(texts(&bad, &none).is_empty());
        assert_eq!(texts(&StackStatus::default(), &bad).len(), 1);
    }

    #[test]
    fn the_heartbeat_says_submarine_mode_and_armed() {
        let MavMessage::HEARTBEAT(h) = view(ControlMode::Mission).heartbeat() else {
            panic!()
        };
        assert_eq!(h.mavtype, MavType::MAV_TYPE_SUBMARINE);
        assert_eq!(h.custom_mode, 4);
        assert!(
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
        assert!(
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED)
        );
        assert_eq!(h.system_status, MavState::MAV_STATE_ACTIVE);
        let MavMessage::HEARTBEAT(h) = view(ControlMode::Idle).heartbeat() else {
            panic!()
        };
        assert!(
            !h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
        let mut aborted = view(ControlMode::Mission);
        aborted.abort_latched = true;
        let MavMessage::HEARTBEAT(h) = aborted.heartbeat() else {
            panic!()
        };
        assert_eq!(h.custom_mode, 6);
        assert_eq!(h.system_status, MavState::MAV_STATE_EMERGENCY);
        for mode in 0..6 {
            assert_eq!(custom_mode(control_mode(mode).unwrap()), mode);
        }
        assert_eq!(control_mode(6), None);
    }

    #[test]
    fn positions_convert_to_the_ground_stations_units() {
        let origin = Origin {
            latitude_deg: 35.1,
            longitude_deg: 129.1,
            altitude_m: 0.0,
        };
        let v = view(ControlMode::Mission);
        let MavMessage::GLOBAL_POSITION_INT(g) = v.global_position(&origin).unwrap() else {
            panic!()
        };
        let (lat, lon) = origin.to_geodetic(100.0, -50.0);
        assert_eq!(g.lat, (lat * 1e7).round() as i32);
        assert_eq!(g.lon, (lon * 1e7).round() as i32);
        assert_eq!(g.relative_alt, -2000);
        assert_eq!((g.vx, g.vz), (100, 10));
        assert_eq!(g.hdg, 27000);
        let MavMessage::VFR_HUD(hud) = v.vfr_hud(36.3).unwrap() else {
            panic!()
        };
        assert_eq!(hud.heading, 270);
        assert_eq!(hud.alt, -2.0);
        assert!((hud.airspeed - 1.2).abs() < 1e-6);
        // Invalid navigation is not sent at all.
        let mut invalid = v.clone();
        invalid.nav.as_mut().unwrap().mode = NavMode::Invalid;
        assert!(invalid.attitude().is_none() && invalid.global_position(&origin).is_none());
    }
}
