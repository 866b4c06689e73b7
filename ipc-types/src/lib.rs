//! The bus contract of the AUV stack.
//!
//! Every message that travels between processes is defined here, once, as a fixed-size
//! `#[repr(C)]` type with an explicit iceoryx2 type name that carries its schema version
//! (`auv::ImuSample@1`). iceoryx2 refuses to connect a publisher and a subscriber whose type
//! names, sizes or alignments differ, so two builds with different layouts get a clear error
//! instead of reading garbage. Bump the `@N` of a message whenever its layout changes; the layout
//! tests in `tests/layout.rs` pin every size and offset so such a change cannot go unnoticed.
//!
//! Units are SI and angles radians unless a field's name says otherwise; frames are NED
//! (navigation) and body (x forward, y starboard, z down), as in the dissertation's chapters 3
//! and 4. Times are CLOCK_MONOTONIC nanoseconds.
//!
//! This crate does no I/O.

pub mod control;
pub mod fault;
pub mod geo;
pub mod header;
pub mod json;
pub mod limits;
pub mod mission;
pub mod mission_file;
pub mod navigation;
pub mod param;
pub mod safety;
pub mod sensors;
pub mod sim;
pub mod system;
pub mod text;
pub mod topics;

pub use control::{
    ActuatorState, ControlMode, MassController, MassShifterState, Setpoint, setpoint_flags,
};
pub use fault::{FaultInjection, FaultKind};
pub use header::{FUTURE_TOLERANCE_NS, Header, age_ns, is_fresh, source, status};
pub use iceoryx2::prelude::ZeroCopySend;
pub use mission::{MissionItem, MissionItemKind, MissionPlan};
pub use navigation::{AidStatus, NavMode, NavState, aid};
pub use param::{ParamEntry, ParamKind, ParamSet, ParamSetResult, ParamTable};
pub use safety::{SafetyAction, SafetyOverride, SafetyStatus, condition};
pub use sensors::{
    DepthSample, DvlSample, GpsFix, GpsFixQuality, HullState, ImuSample, SonarContact,
    SonarContacts,
};
pub use sim::{SimDevice, SimFault, SimFaultKind, SimTruth};
pub use system::{
    Abort, Command, CommandKind, Counter, Health, LoopFigures, RtStatus, ServiceRow, ServiceState,
    StackStatus, SupervisedState, Tick,
};
pub use text::{Name16, Name32, Text96};
pub use topics::{Qos, Topic};

/// What every bus message is: a self-contained `#[repr(C)]` value with a [`Header`].
pub trait Message:
    ZeroCopySend
    + Copy
    + Default
    + core::fmt::Debug
    + serde::Serialize
    + serde::de::DeserializeOwned
    + Send
    + 'static
{
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;

    /// The iceoryx2 type name, schema version included.
    fn schema_name() -> &'static str {
        // SAFETY: only reads the name the derive generated from `#[type_name]`.
        unsafe { <Self as ZeroCopySend>::type_name() }
    }

    /// A message whose JSON form shows every field (one entry in each variable-length list);
    /// what [`json::schema`] is inferred from.
    fn schema_example() -> Self {
        Self::default()
    }
}

macro_rules! impl_message {
    ($($ty:ty $({ example: $example:expr })?),* $(,)?) => {
        $(
            impl Message for $ty {
                fn header(&self) -> &Header {
                    &self.header
                }
                fn header_mut(&mut self) -> &mut Header {
                    &mut self.header
                }
                $(
                    fn schema_example() -> Self {
                        let fill: fn(&mut Self) = $example;
                        let mut example = Self::default();
                        fill(&mut example);
                        example
                    }
                )?
            }
        )*
    };
}

impl_message!(
    ImuSample,
    DvlSample,
    GpsFix,
    DepthSample,
    HullState,
    SonarContacts {
        example: |m| m.count = 1
    },
    NavState,
    Setpoint,
    MassShifterState,
    ActuatorState,
    Health {
        example: |m| m.counter_count = 1
    },
    Command,
    Abort,
    SafetyStatus,
    SafetyOverride,
    MissionPlan {
        example: |m| m.count = 1
    },
    StackStatus {
        example: |m| m.count = 1
    },
    Tick,
    SimTruth,
    SimFault,
    FaultInjection,
    ParamTable {
        example: |m| m.count = 1
    },
    ParamSet,
);
