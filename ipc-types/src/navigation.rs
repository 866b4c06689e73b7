//! The navigation estimator's output.

use crate::header::Header;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// What the estimator is doing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub enum NavMode {
    /// Initial alignment: averaging accelerometer and magnetometer at rest (section 4.1.2).
    #[default]
    Aligning = 0,
    /// Aided inertial navigation.
    Navigating = 1,
    /// Inertial only: no aid accepted within its time-out.
    DeadReckoning = 2,
    /// The filter diverged or its input went stale; the state must not be used.
    Invalid = 3,
}

/// Status of one navigation aid.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct AidStatus {
    /// Selected by config or by command.
    pub enabled: bool,
    /// An update was accepted within the aid's time-out.
    pub valid: bool,
    #[serde(skip)]
    pub reserved: [u8; 2],
    /// Updates accepted since start.
    pub accepted: u32,
    /// Updates rejected by the innovation gate since start.
    pub rejected: u32,
    /// Time since the last accepted update (s); infinity when never.
    pub since_update_s: f32,
}

/// Index of each aid in [`NavState::aids`].
pub mod aid {
    pub const GPS: usize = 0;
    pub const DVL: usize = 1;
    pub const DEPTH: usize = 2;
    pub const COUNT: usize = 3;
}

/// The vehicle's estimated state, 100 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::NavState@1")]
#[repr(C)]
pub struct NavState {
    pub header: Header,
    /// Position of the vehicle origin in NED relative to the navigation origin (m).
    pub position_ned_m: [f64; 3],
    /// Velocity in NED (m/s).
    pub velocity_ned_mps: [f64; 3],
    /// Velocity in body axes u, v, w (m/s).
    pub velocity_body_mps: [f64; 3],
    /// Attitude as a unit quaternion body→NED, scalar first (w, x, y, z).
    pub attitude_q: [f64; 4],
    /// Euler angles roll φ, pitch θ, yaw ψ (rad), ZYX convention as in the dissertation's Eq. 6.
    pub euler_rad: [f64; 3],
    /// Body angular rate p, q, r (rad/s), gyro bias removed.
    pub body_rate_radps: [f64; 3],
    /// Altitude above the seafloor from the DVL (m); NaN when unknown.
    pub altitude_m: f64,
    /// Diagonal of the error covariance: position (3, m²), velocity (3, (m/s)²), attitude
    /// (3, rad²), gyro bias (3, (rad/s)²), accelerometer bias (3, (m/s²)²).
    pub covariance_diag: [f64; 15],
    /// GPS, DVL, depth; indexed by [`aid`].
    pub aids: [AidStatus; aid::COUNT],
    pub mode: NavMode,
    #[serde(skip)]
    pub reserved: u32,
}
