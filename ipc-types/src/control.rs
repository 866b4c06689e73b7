//! Control output and actuator feedback.

use crate::header::Header;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The control mode of the vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub enum ControlMode {
    /// No thrust, rudder centred, mass at the safe (aft) position.
    #[default]
    Idle = 0,
    /// Surge, yaw and dive from a ground-station joystick.
    Manual = 1,
    HeadingHold = 2,
    DepthHold = 3,
    /// Following the loaded mission.
    Mission = 4,
    /// Going to the surface: no thrust, mass aft.
    Surface = 5,
    /// An abort was latched: behaves as `Surface` and ignores mode changes until cleared.
    Abort = 6,
}

/// What control asks of the actuators, each `nav/state`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::Setpoint@2")]
#[repr(C)]
pub struct Setpoint {
    pub header: Header,
    /// Rudder deflection δr (rad), positive turns the bow to starboard; saturated at ±30°.
    pub rudder_rad: f64,
    /// Propeller thrust X_prop (N).
    pub thrust_n: f64,
    /// Desired mass-shifter position (m, positive forward), saturated at ±0.1 m.
    pub mass_position_m: f64,
    /// The references behind the command, for logs and the ground station.
    pub heading_ref_rad: f64,
    pub depth_ref_m: f64,
    pub speed_ref_mps: f64,
    pub mode: ControlMode,
    /// Index of the waypoint being tracked (mission mode).
    pub waypoint_index: u32,
    /// Waypoints reached so far, and in the loaded mission.
    pub waypoints_reached: u32,
    pub waypoints_total: u32,
    /// Bits of [`setpoint_flags`].
    pub flags: u32,
    /// The loaded mission's id (0: none).
    pub mission_id: u32,
}

/// Bits of [`Setpoint::flags`].
pub mod setpoint_flags {
    /// The loaded mission is complete.
    pub const MISSION_COMPLETE: u32 = 1 << 0;
    /// Navigation is stale or invalid: control is surfacing.
    pub const NAV_FAULT: u32 = 1 << 1;
    /// An abort is latched.
    pub const ABORT_LATCHED: u32 = 1 << 2;
    /// An obstacle is affecting the heading.
    pub const AVOIDING: u32 = 1 << 3;
    /// The failsafe supervisor's action (hold, return, surface) is flown instead of the
    /// operator's mode.
    pub const SAFETY: u32 = 1 << 4;
}

/// Mass-shifter controller kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub enum MassController {
    #[default]
    Pid = 0,
    /// Sliding mode (Eq. 49).
    SlidingMode = 1,
}

/// Mass-shifter feedback, 500 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::MassShifterState@1")]
#[repr(C)]
pub struct MassShifterState {
    pub header: Header,
    /// Measured position (m, positive forward).
    pub position_m: f64,
    /// Measured velocity (m/s).
    pub velocity_mps: f64,
    /// Position the servo is driving to (m).
    pub target_m: f64,
    /// Motor command as a fraction of full voltage, −1 to 1.
    pub motor_command: f64,
    pub controller: MassController,
    /// The setpoint went stale and the servo is driving to the safe position.
    pub setpoint_timed_out: bool,
    /// The position was read back from the motor board since the last start.
    pub homed: bool,
    /// At a stroke limit.
    pub at_limit: bool,
    /// The supervisor's `safety/override` is latched: the mass goes fully aft, whatever
    /// control asks.
    #[serde(default)]
    pub overridden: bool,
}

/// Rudder and thruster feedback, each setpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::ActuatorState@2")]
#[repr(C)]
pub struct ActuatorState {
    pub header: Header,
    /// Measured rudder angle (rad).
    pub rudder_rad: f64,
    /// Commanded rudder angle (rad).
    pub rudder_cmd_rad: f64,
    /// Estimated thrust (N).
    pub thrust_n: f64,
    /// Commanded thrust (N).
    pub thrust_cmd_n: f64,
    /// Propeller speed (rev/min).
    pub propeller_rpm: f64,
    /// The setpoint went stale: thrust 0, rudder 0.
    pub setpoint_timed_out: bool,
    /// The supervisor's `safety/override` is latched: thrust 0, rudder 0, whatever control asks.
    #[serde(default)]
    pub overridden: bool,
    #[serde(skip)]
    pub reserved: [u8; 6],
    /// End-to-end latency of the command just written: write time − the `origin_ns` of the
    /// setpoint (the IMU sample behind it) (ns).
    pub e2e_latency_ns: u64,
}
