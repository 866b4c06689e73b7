//! Mission progress kept across a restart of the control process.
//!
//! Control writes its progress every cycle into an [`auv_runtime::state_file`]
//! (`/dev/shm/auv-state-<domain>-control`); a process started after a crash or a hang reads it
//! and, when the latched mission plan is the same mission, goes on from the waypoint its
//! predecessor was flying to instead of the first. It still gives no thrust until the mission
//! is resumed (`ResumeMission`): only where to go on from is kept, not the permission to go.

use auv_runtime::state_file::{self, StateRecord};
use std::path::PathBuf;

/// Where a mission stood: written by control every cycle while a mission is loaded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub struct MissionProgress {
    /// `MissionPlan::mission_id` of the mission.
    pub mission_id: u32,
    /// The waypoint being flown to (0-based).
    pub waypoint_index: u32,
    /// Waypoints reached so far, and of those passed outside their circle.
    pub waypoints_reached: u32,
    pub waypoints_passed: u32,
    /// 1 once every waypoint was reached.
    pub complete: u32,
}

// SAFETY: u32 fields only.
unsafe impl StateRecord for MissionProgress {
    const FORMAT: u64 = u64::from_le_bytes(*b"AUVCTL01");
}

/// The progress file's name among the state files.
pub const STATE_NAME: &str = "control";

/// The progress file of `domain`.
pub fn path_for(domain: &str) -> PathBuf {
    state_file::path_for(domain, STATE_NAME)
}
