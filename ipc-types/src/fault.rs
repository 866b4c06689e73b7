//! Fault injections: what `auv inject` did, when, and to which target, on `fault/injected`.
//!
//! Process faults (kill, stop, crash-loop, slow) are carried out by the tool and the launcher;
//! sensor faults go to the simulator's device knobs as a [`crate::SimFault`] as well. Every
//! injection is recorded here so a run's summary can line faults up with their effects.

use crate::header::Header;
use crate::sim::SimFaultKind;
use crate::text::Name32;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The kinds of fault `auv inject` knows.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(C)]
pub enum FaultKind {
    /// End the target's lasting faults (crash-loop, sensor faults).
    #[default]
    Clear = 0,
    /// SIGKILL to the service's process.
    Kill = 1,
    /// SIGSTOP, then SIGCONT after `duration_s`: a hang the OS still calls alive.
    Stop = 2,
    /// The service fails at every start until cleared (the launcher starts it with
    /// `AUV_INJECT_FAIL_AT_START=1`).
    CrashLoop = 3,
    /// A competing busy process on the target's CPU for `duration_s`, busy `value` of the time,
    /// at SCHED_FIFO priority `priority` (0: normal scheduling).
    Slow = 4,
    /// The simulated device sends nothing.
    Dropout = 5,
    /// The device's bytes are flipped with probability `value`.
    Corrupt = 6,
    /// The device's frames are cut short.
    Truncate = 7,
    /// The device repeats its last measurement.
    Stuck = 8,
    /// GPS position jumps by `value` metres.
    Glitch = 9,
    /// DVL loses bottom lock.
    BottomLockLoss = 10,
    /// The device's measurements carry NaN.
    Nan = 11,
    /// The hull takes in water at `value` ml/s.
    Leak = 12,
    /// The battery's charge drops to `value` (a fraction of its capacity).
    Battery = 13,
    /// The air inside the hull is `value` °C warmer.
    Overheat = 14,
    /// The drop weight's release does not fire.
    DropWeightStuck = 15,
}

impl FaultKind {
    pub const ALL: [Self; 16] = [
        Self::Clear,
        Self::Kill,
        Self::Stop,
        Self::CrashLoop,
        Self::Slow,
        Self::Dropout,
        Self::Corrupt,
        Self::Truncate,
        Self::Stuck,
        Self::Glitch,
        Self::BottomLockLoss,
        Self::Nan,
        Self::Leak,
        Self::Battery,
        Self::Overheat,
        Self::DropWeightStuck,
    ];

    /// The name `auv inject` takes.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Clear => "clear",
            Self::Kill => "kill",
            Self::Stop => "stop",
            Self::CrashLoop => "crash-loop",
            Self::Slow => "slow",
            Self::Dropout => "dropout",
            Self::Corrupt => "corrupt",
            Self::Truncate => "truncate",
            Self::Stuck => "stuck",
            Self::Glitch => "glitch",
            Self::BottomLockLoss => "bottom-lock-loss",
            Self::Nan => "nan",
            Self::Leak => "leak",
            Self::Battery => "battery",
            Self::Overheat => "overheat",
            Self::DropWeightStuck => "drop-weight-stuck",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The simulator's device fault this kind maps to, for the sensor faults.
    pub const fn sim_kind(self) -> Option<SimFaultKind> {
        Some(match self {
            Self::Dropout => SimFaultKind::Dropout,
            Self::Corrupt => SimFaultKind::Corrupt,
            Self::Truncate => SimFaultKind::Truncate,
            Self::Stuck => SimFaultKind::Stuck,
            Self::Glitch => SimFaultKind::Glitch,
            Self::BottomLockLoss => SimFaultKind::BottomLockLoss,
            Self::Nan => SimFaultKind::Nan,
            Self::Leak => SimFaultKind::Leak,
            Self::Battery => SimFaultKind::Battery,
            Self::Overheat => SimFaultKind::Overheat,
            Self::DropWeightStuck => SimFaultKind::DropWeightStuck,
            Self::Clear | Self::Kill | Self::Stop | Self::CrashLoop | Self::Slow => return None,
        })
    }

    /// True for the faults aimed at a service's process (the others at a simulated device).
    pub const fn is_process_fault(self) -> bool {
        matches!(self, Self::Kill | Self::Stop | Self::CrashLoop | Self::Slow)
    }
}

/// One injection, on `fault/injected`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::FaultInjection@1")]
#[repr(C)]
pub struct FaultInjection {
    /// `stamp_ns`: when the fault was applied.
    pub header: Header,
    pub kind: FaultKind,
    /// The service's pid at the injection (0 for device faults and `clear`).
    pub target_pid: u32,
    /// A service (`estimator`) or a simulated device (`gps`); `clear` takes either.
    pub target: Name32,
    /// How long it lasts (s); 0: until cleared (or, for kill, not applicable).
    pub duration_s: f64,
    /// The kind's parameter: corruption probability, glitch metres, slow's busy fraction.
    pub value: f64,
    /// `slow`: the competing process's SCHED_FIFO priority (0: normal scheduling).
    pub priority: i32,
    /// The injecting tool's pid.
    pub injector_pid: u32,
}
