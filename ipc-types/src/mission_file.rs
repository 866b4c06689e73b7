//! The mission file format (TOML, `missions/*.toml`), as `auv run` reads it and the scenario
//! runner flies it: one definition for both (`launcher/src/mission.rs` turns it into the bus's
//! [`crate::mission::MissionPlan`], `auv-sim`'s scenario configs into the autopilot's mission).
//!
//! ```toml
//! name = "square at depth"
//! acceptance_radius_m = 2.0     # default for every waypoint
//! speed_mps = 1.5               # default for every waypoint
//! time_limit_s = 240            # `auv run` aborts the mission after this long
//!
//! [[waypoint]]
//! north_m = 0.0
//! east_m = 40.0
//! depth_m = 2.0                 # or altitude_m = 3.0
//! # speed_mps, segment_time_s (timed arrival), acceptance_radius_m override the defaults
//! ```

use serde::Deserialize;

/// One `[[waypoint]]` of a mission file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: Option<f64>,
    pub altitude_m: Option<f64>,
    pub speed_mps: Option<f64>,
    pub segment_time_s: Option<f64>,
    pub acceptance_radius_m: Option<f64>,
}

/// A mission file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    #[serde(default)]
    pub name: String,
    #[serde(default = "default_acceptance")]
    pub acceptance_radius_m: f64,
    #[serde(default = "default_speed")]
    pub speed_mps: f64,
    #[serde(default = "default_time_limit")]
    pub time_limit_s: f64,
    /// Surface at the end (default) or stop where the last waypoint is.
    #[serde(default = "default_true")]
    pub surface_at_end: bool,
    #[serde(rename = "waypoint", default)]
    pub waypoints: Vec<WaypointFile>,
}

fn default_acceptance() -> f64 {
    2.0
}
fn default_speed() -> f64 {
    1.5
}
fn default_time_limit() -> f64 {
    600.0
}
fn default_true() -> bool {
    true
}
