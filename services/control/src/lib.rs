//! Guidance and control of the AUV (dissertation chapter 5), as a pure library: no I/O, no
//! clock (every step takes `dt`), deterministic, fixed-size state, no allocation per step.
//!
//! - [`smc`]: the multivariable sliding-mode design of Eq. 34-44 (Ackermann pole placement,
//!   the sliding surface as the zero-eigenvalue left eigenvector, the law of Eq. 40).
//! - [`gains`]: the published steering (Eq. 45) and diving (Eq. 48) laws and designed ones.
//! - [`laws`]: heading → rudder (Eq. 45), depth → desired mass position (Eq. 48), surge speed →
//!   propeller thrust (Eq. 57-60).
//! - [`guidance`]: LOS waypoint guidance (Eq. 46-47) with the cross-track term (Eq. 50-51).
//! - [`avoidance`]: horizontal obstacle avoidance (Eq. 52-55) and the speed commands (Eq. 61-62).
//! - [`vertical`]: vertical obstacle avoidance (section 5.4.3).
//! - [`mission`]: waypoint missions and their file form.
//! - [`file`]: `configs/control.toml` as the process reads it (also for the scenario runner).
//! - [`autopilot`]: modes and the per-sample step that ties it together.
//! - [`progress`]: mission progress kept for a restarted control process.
//!
//! Conventions: NED positions (m), depth positive down; Euler angles in radians, pitch
//! positive nose up, heading from north clockwise in (−π, π]; rudder positive turns the bow to
//! starboard; mass position positive forward (nose down). See `docs/control.md`.

pub mod angle;
pub mod autopilot;
pub mod avoidance;
pub mod bus;
pub mod error;
pub mod file;
pub mod gains;
pub mod guidance;
pub mod laws;
pub mod mission;
pub mod params;
pub mod perception;
pub mod plan_intake;
pub mod progress;
pub mod safety;
pub mod smc;
pub mod stage;
pub mod vertical;

pub use angle::{KNOT_MPS, angle_diff, wrap_pi};
pub use autopilot::{
    Autopilot, AutopilotConfig, AutopilotDesign, Command, ControlOutput, ManualCommand, Mode,
    NavState,
};
pub use avoidance::{
    AvoidanceRule, CONTACT_CAPACITY, HorizontalAvoidanceConfig, ObstacleTerm, SonarContact,
    SonarContacts, SpeedConfig, gaussmf, obstacle_heading_term, obstacle_heading_term_by_object,
    obstacle_heading_term_edges, timed_arrival_speed, zmf,
};
pub use error::{ConfigError, ControlError};
pub use gains::{
    ControlGains, DIVING_POLES, GainPreset, HEAVE_POLES, LinearModel, PUBLISHED_DIVING_EQ48,
    PUBLISHED_STEERING_EQ45, STEERING_POLES, VerticalModel, design_heave_integral,
};
pub use guidance::{LosConfig, LosGuidance, LosOutput, cross_track_error, los_heading};
pub use laws::{
    DepthController, DepthLaw, DivingConfig, HeadingController, MassPositionCommand, RudderCommand,
    RudderConvention, SpeedController, SteeringConfig, SurgeConfig, ThrustCommand,
};
pub use mission::{
    MISSION_CAPACITY, Mission, MissionError, MissionSpec, SpeedRef, VerticalRef, Waypoint,
    WaypointSpec,
};
pub use smc::{
    DesignError, SmcDesign, SmcLaw, SmcLawN, ackermann, design_smc, design_smc_n,
    zero_left_eigenvector,
};
pub use vertical::{
    OBSTACLE_MEMORY, VerticalAvoidance, VerticalAvoidanceConfig, VerticalInput, VerticalOutput,
};
