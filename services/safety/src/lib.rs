//! The failsafe supervisor (`auv-safety`): a process of its own at the top of the flight
//! priorities that owns the vehicle's failsafe matrix (docs/safety.md). Each row watches one
//! condition (a leak, the hull's air, the battery, the depth, the altitude, the operating
//! region, the mission's time, a vehicle stuck below the surface, navigation, the launcher),
//! debounced and with hysteresis, and trips an action on the escalation ladder: warn → hold →
//! return → surface → override → drop weight. Control obeys hold, return and surface from
//! `safety/status`; the actuators and the servo obey the override directly, so the vehicle
//! floats up even when control is running but wrong.
//!
//! - [`config`]: `configs/safety.toml`, every row's action, escalation and thresholds.
//! - [`matrix`]: the rows and the ladder, pure logic.
//! - [`energy`]: the battery's charge counted from voltage and current.
//! - [`region`]: the operating region's geometry.
//! - [`stage`]: the process's cycle on the bus.

pub mod config;
pub mod energy;
pub mod matrix;
pub mod region;
pub mod stage;

pub use config::SafetyConfig;
pub use matrix::Matrix;
