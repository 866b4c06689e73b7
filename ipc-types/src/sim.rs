//! What the simulator publishes about itself: the plant's true state and fault injections.

use crate::header::Header;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The simulated vehicle's true state, on `sim/truth` (100 Hz), to score the estimator and the
/// mission against.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::SimTruth@1")]
#[repr(C)]
pub struct SimTruth {
    pub header: Header,
    /// Simulated time since the simulator started (s).
    pub sim_time_s: f64,
    /// Position of the body origin (centre of buoyancy) in NED (m).
    pub position_ned_m: [f64; 3],
    /// Roll, pitch, yaw (rad).
    pub euler_rad: [f64; 3],
    /// Velocity relative to the water in body axes u, v, w (m/s).
    pub velocity_body_mps: [f64; 3],
    /// Velocity over the ground in NED (m/s): what GPS and the DVL see.
    pub velocity_ned_mps: [f64; 3],
    /// Body rates p, q, r (rad/s).
    pub body_rate_radps: [f64; 3],
    /// What an ideal accelerometer at the body origin reads (m/s²).
    pub specific_force_body_mps2: [f64; 3],
    /// Height above the seafloor (m).
    pub altitude_m: f64,
    pub mass_position_m: f64,
    pub mass_velocity_mps: f64,
    pub rudder_rad: f64,
    pub thrust_n: f64,
    /// Distance to the nearest obstacle surface (m); infinity when there is none.
    pub nearest_obstacle_m: f64,
    /// The GPS antenna is out of the water.
    pub gps_antenna_dry: bool,
    /// The drop weight has been let go: the plant's mass, weight, CG and inertia are the
    /// vehicle's without it.
    #[serde(default)]
    pub drop_weight_released: bool,
    #[serde(skip)]
    pub reserved: [u8; 6],
}

/// A simulated device.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(C)]
pub enum SimDevice {
    #[default]
    Imu = 0,
    Dvl = 1,
    Gps = 2,
    Depth = 3,
    Sonar = 4,
    Rudder = 5,
    Thruster = 6,
    MassShifter = 7,
    /// The second Ping360, its head scanning the vertical plane ahead.
    SonarVertical = 8,
    /// The hull monitor: leak detectors, the hull's air, the battery, the drop weight.
    Hull = 9,
}

impl SimDevice {
    pub const ALL: [SimDevice; 10] = [
        SimDevice::Imu,
        SimDevice::Dvl,
        SimDevice::Gps,
        SimDevice::Depth,
        SimDevice::Sonar,
        SimDevice::Rudder,
        SimDevice::Thruster,
        SimDevice::MassShifter,
        SimDevice::SonarVertical,
        SimDevice::Hull,
    ];

    /// The device's name: its pty's file name and its config key.
    pub const fn name(self) -> &'static str {
        match self {
            SimDevice::Imu => "imu",
            SimDevice::Dvl => "dvl",
            SimDevice::Gps => "gps",
            SimDevice::Depth => "depth",
            SimDevice::Sonar => "sonar",
            SimDevice::Rudder => "rudder",
            SimDevice::Thruster => "thruster",
            SimDevice::MassShifter => "mass-shifter",
            SimDevice::SonarVertical => "sonar-vertical",
            SimDevice::Hull => "hull",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }
}

/// A fault a simulated device can show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(C)]
pub enum SimFaultKind {
    /// End every lasting fault of the device.
    #[default]
    Clear = 0,
    /// The device sends nothing (and answers nothing).
    Dropout = 1,
    /// Each sent byte is flipped with probability `value`.
    Corrupt = 2,
    /// Frames are cut short.
    Truncate = 3,
    /// The device repeats its last measurement.
    Stuck = 4,
    /// GPS: the position jumps by `value` metres.
    Glitch = 5,
    /// DVL: bottom lock is lost.
    BottomLockLoss = 6,
    /// Measurements carry NaN fields.
    Nan = 7,
    /// Hull: water comes in at `value` ml/s while the fault lasts.
    Leak = 8,
    /// Hull: the battery's charge drops to `value` (a fraction of its capacity).
    Battery = 9,
    /// Hull: the air inside is `value` °C warmer while the fault lasts.
    Overheat = 10,
    /// Hull: the drop weight's release does not fire.
    DropWeightStuck = 11,
}

impl SimFaultKind {
    /// Whether this fault means anything for `device`: a glitch is a GPS jump, a bottom-lock loss
    /// a DVL's, a leak, a flat battery, an overheat and a stuck drop weight the hull's; the sonar
    /// and the rudder have no measurement to make NaN, and the hull monitor none to repeat. The simulator
    /// ignores the others and `auv inject` refuses them.
    pub fn applies_to(self, device: SimDevice) -> bool {
        match self {
            Self::Glitch => device == SimDevice::Gps,
            Self::BottomLockLoss => device == SimDevice::Dvl,
            Self::Leak | Self::Battery | Self::Overheat | Self::DropWeightStuck => {
                device == SimDevice::Hull
            }
            Self::Stuck => device != SimDevice::Hull,
            Self::Nan => !matches!(
                device,
                SimDevice::Sonar | SimDevice::SonarVertical | SimDevice::Rudder
            ),
            _ => true,
        }
    }
}

/// A fault injection, on `sim/fault`; the simulator applies it and republishes it as a record.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::SimFault@1")]
#[repr(C)]
pub struct SimFault {
    pub header: Header,
    pub device: SimDevice,
    pub kind: SimFaultKind,
    /// How long it lasts (s); 0 or less: until cleared.
    pub duration_s: f64,
    /// The kind's parameter (corruption probability, glitch metres); 0 for the others.
    pub value: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_faults_apply_where_the_device_has_the_quantity() {
        assert!(SimFaultKind::Glitch.applies_to(SimDevice::Gps));
        assert!(!SimFaultKind::Glitch.applies_to(SimDevice::Imu));
        assert!(SimFaultKind::BottomLockLoss.applies_to(SimDevice::Dvl));
        assert!(!SimFaultKind::BottomLockLoss.applies_to(SimDevice::Gps));
        assert!(!SimFaultKind::Nan.applies_to(SimDevice::Sonar));
        assert!(SimFaultKind::Nan.applies_to(SimDevice::Depth));
        for device in SimDevice::ALL {
            assert!(SimFaultKind::Dropout.applies_to(device));
        }
    }
}
