//! Health, commands and supervision: what the launcher and the tools see.

use crate::control::ControlMode;
use crate::header::Header;
use crate::text::{Name16, Name32, Text96};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The state a service reports about itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum ServiceState {
    /// Up, not yet able to do its job (opening ports, aligning).
    #[default]
    Starting = 0,
    /// Doing its job.
    Ready = 1,
    /// Doing its job with reduced quality (error rate, silent input).
    Degraded = 2,
    /// Cannot do its job; about to exit.
    Failed = 3,
    /// Shutting down on request.
    Stopping = 4,
}

/// Whether each real-time request was granted (`true`) or refused/not asked (`false`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct RtStatus {
    /// SCHED_FIFO was asked for.
    pub fifo_requested: bool,
    pub fifo_granted: bool,
    /// A CPU was asked for.
    pub affinity_requested: bool,
    pub affinity_granted: bool,
    /// mlockall was asked for.
    pub mlock_requested: bool,
    pub mlock_granted: bool,
    #[serde(skip)]
    pub reserved: [u8; 2],
}

impl core::fmt::Display for RtStatus {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let part = |requested: bool, granted: bool| match (requested, granted) {
            (false, _) => "not asked",
            (true, true) => "granted",
            (true, false) => "REFUSED",
        };
        write!(
            f,
            "fifo {}, affinity {}, mlock {}",
            part(self.fifo_requested, self.fifo_granted),
            part(self.affinity_requested, self.affinity_granted),
            part(self.mlock_requested, self.mlock_granted)
        )
    }
}

impl RtStatus {
    /// True when something asked for was refused.
    pub const fn degraded(&self) -> bool {
        (self.fifo_requested && !self.fifo_granted)
            || (self.affinity_requested && !self.affinity_granted)
            || (self.mlock_requested && !self.mlock_granted)
    }
}

/// One named error or event counter of a service.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct Counter {
    pub name: Name16,
    pub value: u64,
}

/// Loop figures of one service.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct LoopFigures {
    /// Cycles since start.
    pub cycles: u64,
    /// Cycles that finished after their deadline, or deadlines that passed with no input.
    pub deadline_misses: u64,
    /// Cycle rate over the last report interval (Hz).
    pub rate_hz: f32,
    /// Wake-up latency, actual − intended wake, since start (µs).
    pub wake_p50_us: f32,
    pub wake_p99_us: f32,
    pub wake_max_us: f32,
    /// Execution time of a cycle since start (µs).
    pub exec_p50_us: f32,
    pub exec_p99_us: f32,
    pub exec_max_us: f32,
    #[serde(skip)]
    pub reserved: u32,
}

/// A service's heartbeat, 10 Hz, on the `health` topic (one publisher per process).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("auv::Health@3")]
#[repr(C)]
pub struct Health {
    pub header: Header,
    /// The service's name as the launcher knows it (its `--name`).
    pub service: Name32,
    pub pid: u32,
    pub state: ServiceState,
    pub rt: RtStatus,
    /// Number of valid entries in `counters`.
    pub counter_count: u32,
    pub figures: LoopFigures,
    pub counters: [Counter; Health::MAX_COUNTERS],
    /// Why the service is not simply ready (the reason it is degraded or failed), or a standing
    /// warning (a ground link running unsigned); empty when there is nothing to say.
    pub note: Text96,
}

impl Health {
    pub const MAX_COUNTERS: usize = 16;

    /// The valid counters.
    pub fn counters(&self) -> &[Counter] {
        &self.counters[..(self.counter_count as usize).min(Self::MAX_COUNTERS)]
    }

    /// The value of the counter called `name`.
    pub fn counter(&self, name: &str) -> Option<u64> {
        self.counters()
            .iter()
            .find(|c| c.name.as_str() == name)
            .map(|c| c.value)
    }

    /// The counter `name`'s increase per loop cycle since `before` (an earlier report of the
    /// same service); `None` where either lacks the counter or no cycle passed.
    pub fn counter_per_cycle_since(&self, before: &Health, name: &str) -> Option<f64> {
        let count = self.counter(name)?.checked_sub(before.counter(name)?)?;
        let cycles = self.figures.cycles.checked_sub(before.figures.cycles)?;
        (cycles > 0).then(|| count as f64 / cycles as f64)
    }
}

impl Default for Health {
    fn default() -> Self {
        Self {
            header: Header::default(),
            service: Name32::empty(),
            pid: 0,
            state: ServiceState::Starting,
            rt: RtStatus::default(),
            counter_count: 0,
            figures: LoopFigures::default(),
            counters: [Counter::default(); Self::MAX_COUNTERS],
            note: Text96::empty(),
        }
    }
}

impl Serialize for Health {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            header: &'a Header,
            service: &'a Name32,
            pid: u32,
            state: ServiceState,
            rt: &'a RtStatus,
            figures: &'a LoopFigures,
            counters: &'a [Counter],
            note: &'a Text96,
        }
        View {
            header: &self.header,
            service: &self.service,
            pid: self.pid,
            state: self.state,
            rt: &self.rt,
            figures: &self.figures,
            counters: self.counters(),
            note: &self.note,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Health {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Owned {
            header: Header,
            service: Name32,
            pid: u32,
            state: ServiceState,
            rt: RtStatus,
            figures: LoopFigures,
            counters: Vec<Counter>,
            #[serde(default)]
            note: Text96,
        }
        let owned = Owned::deserialize(deserializer)?;
        let mut health = Self {
            header: owned.header,
            service: owned.service,
            pid: owned.pid,
            state: owned.state,
            rt: owned.rt,
            figures: owned.figures,
            note: owned.note,
            ..Self::default()
        };
        health.counter_count =
            crate::json::fill("counters", &mut health.counters, &owned.counters)?;
        Ok(health)
    }
}

/// What a [`Command`] asks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum CommandKind {
    #[default]
    Noop = 0,
    /// Change the control mode to `Command::mode`.
    SetMode = 1,
    /// Start or resume the loaded mission.
    ResumeMission = 2,
    /// Hold position and depth; the mission stays loaded.
    PauseMission = 3,
    /// Enable the navigation aid `Command::arg` (see `navigation::aid`).
    EnableAid = 4,
    /// Disable the navigation aid `Command::arg`.
    DisableAid = 5,
    /// Arm the actuators.
    Arm = 6,
    /// Disarm the actuators.
    Disarm = 7,
    /// Joystick input for the manual mode: `rudder_rad`, `thrust_n`, `mass_position_m`. Control
    /// obeys it only while it is fresh (`manual_input_timeout_s`).
    ManualInput = 8,
    /// Go on with the loaded mission from waypoint `Command::arg` (0-based), the way there
    /// starting where the vehicle is (MAVLink MISSION_SET_CURRENT).
    SetWaypoint = 9,
    /// Clear the failsafe supervisor's latched action and override (an operator's word that
    /// the vehicle is safe); rows still tripped trip again.
    ClearSafety = 10,
}

/// An operator or tool command on the `command` topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::Command@4")]
#[repr(C)]
pub struct Command {
    pub header: Header,
    pub kind: CommandKind,
    pub mode: ControlMode,
    /// The aid of `EnableAid`/`DisableAid`; the waypoint of `SetWaypoint`.
    pub arg: u32,
    #[serde(skip)]
    pub reserved: u32,
    /// `SetMode` references: heading to hold (rad; NaN: keep the current heading), depth to
    /// hold (m; NaN: keep the current depth), surge speed (m/s).
    pub heading_rad: f64,
    pub depth_m: f64,
    pub speed_mps: f64,
    /// `ManualInput`: rudder deflection (rad, positive turns to starboard), propeller thrust
    /// (N), mass-shifter position (m, positive forward: nose down).
    pub rudder_rad: f64,
    pub thrust_n: f64,
    pub mass_position_m: f64,
    /// Who sent it.
    pub issuer: Name32,
}

/// The latched abort, on `command/abort` (history 1, so a late subscriber sees it at once).
/// Every consumer that has seen `active` keeps obeying it even if its publisher dies.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::Abort@1")]
#[repr(C)]
pub struct Abort {
    pub header: Header,
    /// True: abort and surface. False: the abort was cleared by an operator.
    pub active: bool,
    #[serde(skip)]
    pub reserved: [u8; 7],
    /// The service whose failure caused it, or the tool that sent it.
    pub issuer: Name32,
    pub reason: Text96,
}

/// Supervision state of a service, as the launcher reports it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum SupervisedState {
    #[default]
    Starting = 0,
    Ready = 1,
    Degraded = 2,
    /// Exited or was killed; waiting out its backoff before the next start.
    Restarting = 3,
    /// Gave up: restart intensity exceeded, or `never` restart policy.
    Failed = 4,
    Stopped = 5,
}

/// One row of [`StackStatus`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct ServiceRow {
    pub name: Name32,
    /// 0 when not running.
    pub pid: u32,
    pub state: SupervisedState,
    pub restarts: u32,
    /// Every real-time request granted.
    pub rt_granted: bool,
    #[serde(skip)]
    pub reserved: [u8; 3],
    pub rate_hz: f32,
    pub wake_p99_us: f32,
    pub wake_max_us: f32,
    pub exec_p99_us: f32,
    pub deadline_misses: u64,
    /// When the last health report arrived (CLOCK_MONOTONIC ns); 0 when none yet.
    pub last_health_ns: u64,
    /// When the launcher last saw the service's process end, or killed it as hung
    /// (CLOCK_MONOTONIC ns); 0 when it never ended. Fault tests time detection by it.
    pub last_end_ns: u64,
    /// The service's own note from its last health report ([`Health::note`]): why it is
    /// degraded or failed, or a standing warning.
    #[serde(default)]
    pub note: Text96,
}

/// The launcher's view of its stack, on `launcher/status` at 5 Hz (history 1).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("auv::StackStatus@3")]
#[repr(C)]
pub struct StackStatus {
    pub header: Header,
    pub launcher_pid: u32,
    /// Number of valid entries in `services`.
    pub count: u32,
    /// An abort is latched.
    pub abort_latched: bool,
    #[doc(hidden)]
    pub reserved: [u8; 7],
    pub services: [ServiceRow; StackStatus::CAPACITY],
}

impl StackStatus {
    pub const CAPACITY: usize = 32;

    /// The valid rows.
    pub fn services(&self) -> &[ServiceRow] {
        &self.services[..(self.count as usize).min(Self::CAPACITY)]
    }
}

impl Default for StackStatus {
    fn default() -> Self {
        Self {
            header: Header::default(),
            launcher_pid: 0,
            count: 0,
            abort_latched: false,
            reserved: [0; 7],
            services: [ServiceRow::default(); Self::CAPACITY],
        }
    }
}

impl Serialize for StackStatus {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            header: &'a Header,
            launcher_pid: u32,
            abort_latched: bool,
            services: &'a [ServiceRow],
        }
        View {
            header: &self.header,
            launcher_pid: self.launcher_pid,
            abort_latched: self.abort_latched,
            services: self.services(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for StackStatus {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Owned {
            header: Header,
            launcher_pid: u32,
            abort_latched: bool,
            services: Vec<ServiceRow>,
        }
        let owned = Owned::deserialize(deserializer)?;
        let mut status = Self {
            header: owned.header,
            launcher_pid: owned.launcher_pid,
            abort_latched: owned.abort_latched,
            ..Self::default()
        };
        status.count = crate::json::fill("services", &mut status.services, &owned.services)?;
        Ok(status)
    }
}

/// A diagnostic tick on `diag/tick`: what the fixture services and the IPC benchmarks pass
/// around.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::Tick@1")]
#[repr(C)]
pub struct Tick {
    pub header: Header,
    pub counter: u64,
    /// Who published it.
    pub publisher: Name16,
}
