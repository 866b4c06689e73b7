//! The topic table: every topic's name, payload type and QoS, in one place.
//!
//! Every process opens a topic through this table, so all openers ask iceoryx2 for the same
//! service settings (a mismatch would make the later opener fail).

use crate::Message;
use crate::control::{ActuatorState, MassShifterState, Setpoint};
use crate::fault::FaultInjection;
use crate::mission::MissionPlan;
use crate::navigation::NavState;
use crate::param::{ParamSet, ParamTable};
use crate::safety::{SafetyOverride, SafetyStatus};
use crate::sensors::{DepthSample, DvlSample, GpsFix, HullState, ImuSample, SonarContacts};
use crate::sim::{SimFault, SimTruth};
use crate::system::{Abort, Command, Health, StackStatus, Tick};
use core::marker::PhantomData;

const MS: u64 = 1_000_000;

/// Per-topic quality of service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a subscriber can hold before the oldest is overwritten (per publisher).
    pub subscriber_buffer: usize,
    /// Samples a new subscriber receives from before it connected (0: none; 1: latched).
    pub history: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Processes that may have the topic open at once.
    pub max_nodes: usize,
    /// A consumer treats a sample older than this (by `header.stamp_ns`) as stale.
    pub max_age_ns: u64,
    /// The buffer of the flight recorder's subscriber (at least `subscriber_buffer`): about a
    /// quarter of a second of samples, so a recorder on normal scheduling, preempted by the
    /// flight processes, loses none. The topic's maximum buffer is the larger of the two.
    pub record_buffer: usize,
}

impl Qos {
    /// A stream of samples with the given buffer and max age; no history.
    pub const fn stream(subscriber_buffer: usize, max_age_ns: u64) -> Self {
        Self {
            subscriber_buffer,
            history: 0,
            max_publishers: 2,
            max_subscribers: 16,
            max_nodes: 32,
            max_age_ns,
            record_buffer: subscriber_buffer,
        }
    }

    /// The recorder's buffer for a fast topic (see [`Qos::record_buffer`]).
    pub const fn recorded(mut self, record_buffer: usize) -> Self {
        if record_buffer > self.subscriber_buffer {
            self.record_buffer = record_buffer;
        }
        self
    }

    /// The most samples any subscriber may buffer: what the iceoryx2 service is created with.
    pub const fn max_buffer(&self) -> usize {
        if self.record_buffer > self.subscriber_buffer {
            self.record_buffer
        } else {
            self.subscriber_buffer
        }
    }

    /// A state topic: a late subscriber gets the latest sample at once.
    pub const fn latched(subscriber_buffer: usize, max_age_ns: u64) -> Self {
        let mut qos = Self::stream(subscriber_buffer, max_age_ns);
        qos.history = 1;
        qos
    }

    pub const fn publishers(mut self, max_publishers: usize) -> Self {
        self.max_publishers = max_publishers;
        self
    }
}

/// A topic: its name and QoS, typed by its payload so a publisher and a subscriber of the same
/// topic cannot disagree on the type in one build.
pub struct Topic<T> {
    pub name: &'static str,
    pub qos: Qos,
    payload: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            payload: PhantomData,
        }
    }
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> core::fmt::Debug for Topic<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Topic")
            .field("name", &self.name)
            .field("qos", &self.qos)
            .finish()
    }
}

/// A row of the topic table, without the type.
#[derive(Debug, Clone, Copy)]
pub struct TopicInfo {
    pub name: &'static str,
    /// The Rust payload type.
    pub payload: &'static str,
    /// Payload size in bytes.
    pub size: usize,
    pub qos: Qos,
}

/// Does something with a topic of any payload type; see [`visit`].
pub trait TopicVisitor {
    type Output;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Output;
}

macro_rules! topic_table {
    ($( $(#[$doc:meta])* $konst:ident: $ty:ty = $name:literal, $qos:expr; )*) => {
        $( $(#[$doc])* pub const $konst: Topic<$ty> = Topic::new($name, $qos); )*

        /// Every topic, in table order.
        pub const ALL: &[TopicInfo] = &[
            $( TopicInfo { name: $name, payload: stringify!($ty), size: core::mem::size_of::<$ty>(), qos: $qos } ),*
        ];

        /// Calls `visitor` with the topic called `name`, typed; `None` when there is none.
        pub fn visit<V: TopicVisitor>(name: &str, visitor: V) -> Option<V::Output> {
            match name {
                $( $name => Some(visitor.visit($konst)), )*
                _ => None,
            }
        }
    };
}

topic_table! {
    /// IMU at 100 Hz; the estimator wakes on each sample.
    IMU: ImuSample = "sensor/imu", Qos::stream(16, 50 * MS).recorded(32);
    DVL: DvlSample = "sensor/dvl", Qos::stream(4, 1000 * MS);
    GPS: GpsFix = "sensor/gps", Qos::stream(4, 1000 * MS);
    DEPTH: DepthSample = "sensor/depth", Qos::stream(8, 250 * MS);
    /// The hull monitor: leaks, the hull's air, the battery.
    HULL: HullState = "sensor/hull", Qos::stream(8, 500 * MS);
    SONAR: SonarContacts = "sensor/sonar", Qos::stream(8, 2000 * MS);
    /// The second sonar, its head scanning the vertical plane ahead (elevations measured).
    SONAR_VERTICAL: SonarContacts = "sensor/sonar-vertical", Qos::stream(8, 2000 * MS);
    /// The navigation solution at 100 Hz; control wakes on each sample.
    NAV_STATE: NavState = "nav/state", Qos::latched(4, 50 * MS).recorded(32);
    SETPOINT: Setpoint = "control/setpoint", Qos::latched(4, 200 * MS).recorded(32);
    /// The servo's state at its 500 Hz loop rate.
    MASS_SHIFTER: MassShifterState = "actuator/mass", Qos::latched(4, 100 * MS).recorded(128);
    ACTUATORS: ActuatorState = "actuator/state", Qos::latched(4, 200 * MS).recorded(32);
    /// Heartbeats of every process: one publisher each.
    HEALTH: Health = "health", Qos::stream(8, 500 * MS).publishers(48);
    COMMAND: Command = "command", Qos::stream(16, 1000 * MS).publishers(8);
    /// The latched abort.
    ABORT: Abort = "command/abort", Qos::latched(2, u64::MAX).publishers(4);
    /// The failsafe supervisor's matrix: the action in force and the rows tripped.
    SAFETY: SafetyStatus = "safety/status", Qos::latched(4, 500 * MS).recorded(32);
    /// The supervisor's latched override of control (thrust 0, mass aft).
    SAFETY_OVERRIDE: SafetyOverride = "safety/override", Qos::latched(2, u64::MAX).publishers(4);
    MISSION_PLAN: MissionPlan = "mission/plan", Qos::latched(2, u64::MAX).publishers(4);
    /// The launcher's table of its services.
    STACK_STATUS: StackStatus = "launcher/status", Qos::latched(2, 1000 * MS);
    /// The simulator's true plant state.
    SIM_TRUTH: SimTruth = "sim/truth", Qos::latched(8, 100 * MS).recorded(32);
    /// Fault injections into the simulated devices (commands and the simulator's records).
    SIM_FAULT: SimFault = "sim/fault", Qos::stream(16, u64::MAX).publishers(8);
    /// Every fault `auv inject` applied (what, when, target); the launcher acts on crash-loop
    /// and clear.
    FAULT_INJECTED: FaultInjection = "fault/injected", Qos::stream(16, u64::MAX).publishers(8);
    /// Every parameter owner's table (latched per publisher: a late subscriber gets each
    /// owner's latest).
    PARAM_TABLE: ParamTable = "param/table", Qos::latched(4, u64::MAX).publishers(4);
    /// Requests to change one parameter (the ground link, `auv param set`).
    PARAM_SET: ParamSet = "param/set", Qos::stream(8, 5000 * MS).publishers(4);
    /// Diagnostic ticks (fixtures, benchmarks).
    TICK: Tick = "diag/tick", Qos::stream(16, 1000 * MS).publishers(8);
}
