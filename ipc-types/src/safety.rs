//! The failsafe supervisor's messages: the matrix's state on `safety/status`, and the latched
//! override on `safety/override` that the actuators and the servo obey without control.

use crate::header::Header;
use crate::text::{Name32, Text96};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// A rung of the escalation ladder, lowest first: a condition that persists past its
/// escalation time goes up one.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    ZeroCopySend,
    Serialize,
    Deserialize,
)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum SafetyAction {
    /// Nothing tripped.
    #[default]
    None = 0,
    /// Report it (STATUSTEXT, health); the vehicle goes on.
    Warn = 1,
    /// Stop the mission and keep (or climb to) a depth.
    Hold = 2,
    /// Go back to the launch point at the depth it tripped at, then surface.
    Return = 3,
    /// Surface through control (thrust 0, mass aft).
    Surface = 4,
    /// Bypass control: the actuators and the servo obey `safety/override` (thrust 0, mass aft).
    Override = 5,
    /// Override, and release the drop weight.
    DropWeight = 6,
}

impl SafetyAction {
    /// Every rung, lowest first.
    pub const ALL: [Self; 7] = [
        Self::None,
        Self::Warn,
        Self::Hold,
        Self::Return,
        Self::Surface,
        Self::Override,
        Self::DropWeight,
    ];

    /// The config's and the tools' name (`surface`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Warn => "warn",
            Self::Hold => "hold",
            Self::Return => "return",
            Self::Surface => "surface",
            Self::Override => "override",
            Self::DropWeight => "drop_weight",
        }
    }

    /// The rung above (the top stays the top).
    pub const fn next(self) -> Self {
        match self {
            Self::None => Self::Warn,
            Self::Warn => Self::Hold,
            Self::Hold => Self::Return,
            Self::Return => Self::Surface,
            Self::Surface => Self::Override,
            Self::Override | Self::DropWeight => Self::DropWeight,
        }
    }

    /// Control is to give up its mode for the supervisor's (hold, return, surface and above).
    pub const fn takes_control(self) -> bool {
        self as u32 >= Self::Hold as u32
    }

    /// The actuators and the servo are to be overridden.
    pub const fn overrides(self) -> bool {
        self as u32 >= Self::Override as u32
    }
}

/// The failsafe matrix's rows: the bit of each in [`SafetyStatus::tripped`], its index the
/// row's place in `NAMES`.
pub mod condition {
    pub const LEAK: u32 = 1 << 0;
    pub const HULL_PRESSURE: u32 = 1 << 1;
    pub const HULL_TEMPERATURE: u32 = 1 << 2;
    pub const BATTERY_LOW: u32 = 1 << 3;
    pub const BATTERY_CRITICAL: u32 = 1 << 4;
    pub const ENERGY: u32 = 1 << 5;
    pub const DEPTH_WARN: u32 = 1 << 6;
    pub const DEPTH_RATED: u32 = 1 << 7;
    pub const ALTITUDE: u32 = 1 << 8;
    pub const REGION: u32 = 1 << 9;
    pub const MISSION_TIME: u32 = 1 << 10;
    pub const STUCK: u32 = 1 << 11;
    pub const NAVIGATION: u32 = 1 << 12;
    pub const CRITICAL_PROCESS: u32 = 1 << 13;
    pub const LAUNCHER_LOST: u32 = 1 << 14;
    pub const HULL_MONITOR_LOST: u32 = 1 << 15;
    pub const DEPTH_SENSOR_LOST: u32 = 1 << 16;

    /// The rows' names, by bit index (`leak` is bit 0).
    pub const NAMES: [&str; 17] = [
        "leak",
        "hull_pressure",
        "hull_temperature",
        "battery_low",
        "battery_critical",
        "energy",
        "depth_warn",
        "depth_rated",
        "altitude",
        "region",
        "mission_time",
        "stuck",
        "navigation",
        "critical_process",
        "launcher_lost",
        "hull_monitor_lost",
        "depth_sensor_lost",
    ];

    /// The names of the bits set in `bits`, in bit order.
    pub fn names(bits: u32) -> impl Iterator<Item = &'static str> {
        NAMES
            .iter()
            .enumerate()
            .filter(move |(i, _)| bits & (1 << i) != 0)
            .map(|(_, name)| *name)
    }
}

/// The supervisor's matrix, on `safety/status` at its loop rate (latched: a restarted control
/// sees the action in force at once).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::SafetyStatus@1")]
#[repr(C)]
pub struct SafetyStatus {
    pub header: Header,
    /// The action in force: the highest of the tripped rows' (escalated) actions, or a latched
    /// one ([`SafetyStatus::latched`]).
    pub action: SafetyAction,
    /// The rows tripped now ([`condition`] bits).
    pub tripped: u32,
    /// The rows that have tripped since the start or the last operator clear.
    pub ever_tripped: u32,
    /// The row behind `action` (its bit index); `u32::MAX` when none.
    pub cause: u32,
    /// How many times a row went from clear to tripped.
    pub trips: u32,
    /// Surface and above hold until an operator clears them, even after their row clears.
    pub latched: bool,
    #[serde(skip)]
    pub reserved: [u8; 3],
    /// When `action` came into force (CLOCK_MONOTONIC ns); 0 with none.
    pub action_since_ns: u64,
    /// With [`SafetyAction::Hold`]: the depth to hold (m), NaN: the depth at the trip.
    pub hold_depth_m: f64,
    /// With [`SafetyAction::Return`]: where to go (north, east, m in the navigation frame).
    pub return_ne_m: [f64; 2],
    /// With hold and return: the speed to fly at (m/s).
    pub speed_mps: f64,
    /// The battery's charge left (A h) by the supervisor's count, and what the way home
    /// needs with the reserve; NaN when unknown.
    pub remaining_ah: f64,
    pub needed_ah: f64,
    /// The cause's own words (`leak: detector 1 wet for 1.0 s`).
    pub reason: Text96,
}

/// The latched override on `safety/override` (history 1). Every consumer that has seen
/// `active` keeps obeying it, even if the supervisor dies, until an `active: false` sample (an
/// operator's clear).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::SafetyOverride@1")]
#[repr(C)]
pub struct SafetyOverride {
    pub header: Header,
    /// True: thrust 0, rudder centred, the mass fully aft, whatever control asks.
    pub active: bool,
    /// The hull monitor is to release the drop weight.
    pub drop_weight: bool,
    #[serde(skip)]
    pub reserved: [u8; 6],
    pub issuer: Name32,
    pub reason: Text96,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ladder_climbs_in_order_and_stops_at_the_top() {
        let mut rung = SafetyAction::None;
        for expected in &SafetyAction::ALL[1..] {
            rung = rung.next();
            assert_eq!(rung, *expected);
        }
        assert_eq!(rung.next(), SafetyAction::DropWeight);
        assert!(SafetyAction::Hold.takes_control() && !SafetyAction::Warn.takes_control());
        assert!(SafetyAction::Override.overrides() && !SafetyAction::Surface.overrides());
    }

    #[test]
    fn every_condition_bit_has_a_name() {
        let all = (0..condition::NAMES.len()).fold(0u32, |bits, i| bits | 1 << i);
        assert_eq!(condition::names(all).count(), condition::NAMES.len());
        assert_eq!(
            condition::names(condition::LEAK | condition::DEPTH_SENSOR_LOST).collect::<Vec<_>>(),
            ["leak", "depth_sensor_lost"]
        );
    }
}
