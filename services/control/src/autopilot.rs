//! The top-level autopilot: modes, mission bookkeeping, guidance and the three control laws,
//! one call per navigation sample.

use crate::angle::{angle_diff, wrap_pi};
use crate::avoidance::{
    AvoidanceRule, HorizontalAvoidanceConfig, ObstacleTerm, SonarContact, SpeedConfig,
    obstacle_heading_term_by_object, obstacle_heading_term_edges, timed_arrival_speed,
};
use crate::error::{ConfigError, ControlError};
use crate::gains::{ControlGains, GainPreset, LinearModel, VerticalModel, design_heave_integral};
use crate::guidance::{LosConfig, LosGuidance, LosOutput};
use crate::laws::{
    DepthController, DepthLaw, DivingConfig, HeadingController, SpeedController, SteeringConfig,
    SurgeConfig,
};
use crate::mission::{Mission, SpeedRef, VerticalRef};
use crate::progress::MissionProgress;
use crate::smc::design_smc;
use crate::vertical::{VerticalAvoidance, VerticalAvoidanceConfig, VerticalInput};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Control mode (the names of `ipc_types::control::ControlMode`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// No thrust, rudder centred, mass at the safe (aft) position.
    #[default]
    Idle,
    /// Actuator commands passed through ([`Command::manual`]), saturated. Runs without
    /// navigation (the operator drives).
    Manual,
    /// Hold a heading (and a depth and speed).
    HeadingHold,
    /// Hold a depth (and a heading and speed).
    DepthHold,
    /// Fly the loaded mission: LOS, avoidance, timed legs.
    Mission,
    /// Go to the surface: thrust 0, rudder 0, mass aft (the vehicle is buoyant, nose up).
    Surface,
    /// Latched surface: ignores every other mode until [`Autopilot::clear_abort`].
    Abort,
}

/// The navigation solution the autopilot needs (map `ipc_types::navigation::NavState` to it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct NavState {
    /// NED position (m): north, east, down (depth).
    pub position_ned_m: [f64; 3],
    /// Roll φ, pitch θ (nose up positive), yaw ψ (from north, clockwise) (rad).
    pub euler_rad: [f64; 3],
    /// Body velocity u, v, w (m/s).
    pub velocity_body_mps: [f64; 3],
    /// Body rates p, q, r (rad/s).
    pub body_rate_radps: [f64; 3],
    /// Altitude above the seafloor (m); NaN when unknown.
    pub altitude_m: f64,
    /// The estimator vouches for this solution (e.g. `NavMode::Navigating | DeadReckoning`).
    pub valid: bool,
    /// How old the solution is (s): now − its sample time, measured by the caller.
    pub age_s: f64,
    /// Horizontal position uncertainty, 1σ (m): √(σ_N² + σ_E²) from the estimator's covariance;
    /// it grows while the vehicle dead-reckons. 0 when unknown to the caller (tests).
    pub position_sigma_m: f64,
}

impl NavState {
    fn usable(&self, timeout_s: f64) -> bool {
        self.valid
            && self.age_s.is_finite()
            && self.age_s >= 0.0
            && self.age_s <= timeout_s
            && self
                .position_ned_m
                .iter()
                .chain(&self.euler_rad)
                .chain(&self.velocity_body_mps)
                .chain(&self.body_rate_radps)
                .all(|v| v.is_finite())
    }
}

/// Actuator commands for [`Mode::Manual`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManualCommand {
    pub rudder_rad: f64,
    pub thrust_n: f64,
    pub mass_position_m: f64,
}

/// What the operator (or mission file) asks for this step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Command {
    pub mode: Mode,
    /// Heading for the hold modes (rad); `None` holds the heading at mode entry.
    pub heading_rad: Option<f64>,
    /// Depth for the hold modes (m); `None` holds the depth at mode entry.
    pub depth_m: Option<f64>,
    /// Surge speed for the hold modes (m/s).
    pub speed_mps: f64,
    pub manual: ManualCommand,
}

/// Autopilot configuration; `Default` is the dissertation's values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Published (Eq. 45/48) or designed steering/diving gains.
    pub gains: GainPreset,
    pub steering: SteeringConfig,
    pub diving: DivingConfig,
    pub surge: SurgeConfig,
    pub los: LosConfig,
    pub horizontal_avoidance: HorizontalAvoidanceConfig,
    pub vertical_avoidance: VerticalAvoidanceConfig,
    pub speed: SpeedConfig,
    /// Navigation older than this is stale (s): 0.5.
    pub nav_timeout_s: f64,
    /// A navigation fault in an active mode stays until [`Autopilot::clear_nav_fault`]: false
    /// (surface while it lasts, resume when it clears).
    pub latch_nav_fault: bool,
    /// Mass position commanded in idle, surface and abort (m): −0.1, fully aft (nose up: the
    /// buoyant vehicle climbs).
    pub safe_mass_position_m: f64,
    /// … except in surface and abort once the vehicle is at the surface (no deeper than
    /// `surface_depth_m` by a fresh, valid navigation sample): then this (m): 0*, level. With
    /// the plant's 0.5 % of reserve buoyancy (160 cm³) the mass aft tips the floating hull 17°
    /// tail-down with its centre of buoyancy 0.3 m deep, and the GPS antenna on its 5 cm mast
    /// goes under water: a mission surfaced for a fix got none. Level, it floats with the
    /// antenna 5 cm out. Idle keeps the mass aft. (The time-outs of the actuators and the mass
    /// shifter drive it aft too: DESIGN.md's safety chain.)
    pub surface_mass_position_m: f64,
    /// The depth (m) at or above which `surface_mass_position_m` applies: 0.5*.
    pub surface_depth_m: f64,
    /// The dead-reckoning budget: in mission mode, a horizontal position uncertainty (1σ)
    /// beyond this is a navigation fault, and the vehicle surfaces (where the GPS can fix its
    /// position) until the estimate is back within it (m): 15.
    pub max_position_sigma_m: f64,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            gains: GainPreset::default(),
            steering: SteeringConfig::default(),
            diving: DivingConfig::default(),
            surge: SurgeConfig::default(),
            los: LosConfig::default(),
            horizontal_avoidance: HorizontalAvoidanceConfig::default(),
            vertical_avoidance: VerticalAvoidanceConfig::default(),
            speed: SpeedConfig::default(),
            nav_timeout_s: 0.5,
            latch_nav_fault: false,
            safe_mass_position_m: -0.1,
            surface_mass_position_m: 0.0,
            surface_depth_m: 0.5,
            max_position_sigma_m: 15.0,
        }
    }
}

impl AutopilotConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.steering.validate()?;
        self.diving.validate()?;
        self.surge.validate()?;
        self.los.validate()?;
        self.horizontal_avoidance.validate()?;
        self.vertical_avoidance.validate()?;
        self.speed.validate()?;
        if !(self.max_position_sigma_m.is_finite() && self.max_position_sigma_m > 0.0) {
            return Err(ConfigError::Invalid {
                field: "max_position_sigma_m",
                why: "must be > 0",
            });
        }
        if !(self.nav_timeout_s.is_finite() && self.nav_timeout_s > 0.0) {
            return Err(ConfigError::Invalid {
                field: "nav_timeout_s",
                why: "must be > 0",
            });
        }
        let safe_ok = self.safe_mass_position_m.is_finite()
            && self.safe_mass_position_m.abs() <= self.diving.mass_limit_m;
        if !safe_ok {
            return Err(ConfigError::Invalid {
                field: "safe_mass_position_m",
                why: "must be within ±diving.mass_limit_m",
            });
        }
        if !(self.surface_mass_position_m.is_finite()
            && self.surface_mass_position_m.abs() <= self.diving.mass_limit_m)
        {
            return Err(ConfigError::Invalid {
                field: "surface_mass_position_m",
                why: "must be within ±diving.mass_limit_m",
            });
        }
        if !(self.surface_depth_m.is_finite() && self.surface_depth_m >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "surface_depth_m",
                why: "must be ≥ 0",
            });
        }
        Ok(())
    }
}

/// One autopilot output: the setpoint plus what produced it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ControlOutput {
    /// Rudder δr (rad), within ± the rudder limit; positive turns the bow to starboard (unless
    /// `steering.rudder_convention = "bow_to_port"`).
    pub rudder_rad: f64,
    /// Propeller thrust X_prop (N), within the thruster limits.
    pub thrust_n: f64,
    /// Desired mass position (m, positive forward), within ± the stroke.
    pub mass_position_m: f64,
    /// Heading the vehicle is steered to: ψ + ψ̃ (rad), including cross-track and obstacle terms.
    pub heading_ref_rad: f64,
    pub depth_ref_m: f64,
    pub speed_ref_mps: f64,
    /// Always 0: the pitch reference is held at zero (section 5.4.3).
    pub pitch_ref_rad: f64,
    /// The mode in effect (may differ from the one asked for).
    pub mode: Mode,
    pub requested_mode: Mode,
    /// Waypoint being tracked (0-based).
    pub waypoint_index: u32,
    pub waypoints_reached: u32,
    /// Of the reached, passed along the leg outside the acceptance circle.
    pub waypoints_passed: u32,
    pub waypoints_total: u32,
    pub mission_complete: bool,
    /// ε (m), positive right of the track.
    pub cross_track_m: f64,
    /// The cross-track term was left out (obstacle counted or within the hold-off).
    pub cross_track_suspended: bool,
    /// ψ̃ of Eq. 55 (rad).
    pub heading_error_rad: f64,
    /// ψ̄_oa of Eq. 54 (rad).
    pub obstacle_heading_rad: f64,
    pub obstacles_counted: u32,
    /// Σ w1 w2 / n (Eq. 62).
    pub obstacle_weight: f64,
    pub vertical_avoidance_active: bool,
    pub obstacles_tracked: u32,
    /// Tracked points not echoed this step (dead-reckoned through the blind spot).
    pub obstacles_dead_reckoned: u32,
    /// Time on the current leg (s).
    pub segment_time_s: f64,
    /// Navigation invalid, stale or non-finite (or latched).
    pub nav_fault: bool,
    pub abort_latched: bool,
    /// Sliding surfaces, for logs.
    pub heading_surface: f64,
    pub depth_surface: f64,
}

/// The autopilot. Fixed-size state; [`Autopilot::step`] does not allocate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Autopilot {
    config: AutopilotConfig,
    gains: ControlGains,
    heading: HeadingController,
    depth: DepthController,
    speed: SpeedController,
    mission: Mission,
    los: LosGuidance,
    vertical: VerticalAvoidance,
    abort_latched: bool,
    nav_fault_latched: bool,
    mission_complete: bool,
    last_mode: Mode,
    hold_heading_rad: f64,
    hold_depth_m: f64,
    segment_elapsed_s: Option<f64>,
    altitude_base_m: Option<f64>,
    /// Time since an obstacle was last counted (s); `None` when none since the mission start.
    since_obstacle_s: Option<f64>,
    /// Where (north, east) the nearest echo of the last picture with a counted obstacle was;
    /// forgotten at a new leg (see `HorizontalAvoidanceConfig::cross_track_holdoff_s`).
    obstacle_seen_ne_m: Option<[f64; 2]>,
    /// ψ̄_oa through `horizontal_avoidance.filter_s` (rad).
    obstacle_heading_filtered_rad: f64,
}

/// The pitch rate and heave velocity the depth law feeds back, in the vertical plane of the
/// linearised model (Eq. 13, about level flight), whatever the roll `φ`: `θ̇ = q cos φ − r sin φ`
/// (the Euler-angle kinematics) and the body velocity's component along the body z axis turned
/// back by the roll, `w cos φ + v sin φ`. At zero roll these are `q` and `w`. Banked in a turn
/// they are not: at 10° of heel and 30 °/s of yaw rate the body `q` carries 5 °/s of yaw, which
/// the law would take for pitching and answer with the mass on its aft stop, climbing the
/// vehicle in the turns. A non-finite roll gives `(q, w)`.
pub fn pitch_plane_rates(
    roll_rad: f64,
    v_mps: f64,
    w_mps: f64,
    q_radps: f64,
    r_radps: f64,
) -> (f64, f64) {
    if !roll_rad.is_finite() {
        return (q_radps, w_mps);
    }
    let (s, c) = roll_rad.sin_cos();
    (q_radps * c - r_radps * s, w_mps * c + v_mps * s)
}

/// What one control step is given.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// The navigation sample.
    pub nav: &'a NavState,
    /// The horizontal sonar's picture: both avoidances take it.
    pub contacts: &'a [SonarContact],
    /// The picture of the sonar scanning the vertical plane ahead (measured elevations): the
    /// vertical avoidance takes the echoes of both, the horizontal avoidance only `contacts`.
    pub vertical_contacts: &'a [SonarContact],
    /// The operator's command.
    pub command: &'a Command,
    /// The time since the previous step (s; non-finite or negative counts as 0).
    pub dt_s: f64,
}

/// What an autopilot's laws are designed on besides its config.
#[derive(Debug, Clone, Copy, Default)]
pub struct AutopilotDesign<'a> {
    /// Gains given outright; `None`: those `config.gains` chooses, the published preset or
    /// designed on `models` with `config.steering.poles` / `config.diving.poles`.
    pub gains: Option<ControlGains>,
    /// The plant's linearised `(steering, diving)` models, for designed gains.
    pub models: Option<(&'a LinearModel, &'a LinearModel)>,
    /// The vertical model the heave-integral depth law (when `config.diving.law` asks for it)
    /// is designed on with `config.diving.heave_poles`; `None`: the shipped plant's at 1.5 m/s,
    /// [`VerticalModel::PLANT_1P5`].
    pub vertical: Option<&'a VerticalModel>,
}

impl AutopilotDesign<'_> {
    /// These gains, outright.
    pub fn gains(gains: ControlGains) -> Self {
        Self {
            gains: Some(gains),
            ..Self::default()
        }
    }
}

impl Autopilot {
    /// The autopilot of `config`, its laws designed as `design` says.
    pub fn new(config: AutopilotConfig, design: AutopilotDesign<'_>) -> Result<Self, ControlError> {
        let gains = match (design.gains, config.gains) {
            (Some(gains), _) => gains,
            (None, GainPreset::Published) => ControlGains::published(),
            (None, GainPreset::Designed) => {
                let (s, d) = design.models.ok_or(ControlError::MissingModel)?;
                // Each design alone first, so a failure names the poles it was given.
                let named = |field| move |source| ControlError::DesignOf { field, source };
                design_smc(&s.a, &s.b, config.steering.poles).map_err(named("steering.poles"))?;
                design_smc(&d.a, &d.b, config.diving.poles).map_err(named("diving.poles"))?;
                ControlGains::designed(s, config.steering.poles, d, config.diving.poles)?
            }
        };
        let vertical = design.vertical.unwrap_or(&VerticalModel::PLANT_1P5);
        config.validate()?;
        if !(gains.steering.is_valid() && gains.diving.is_valid()) {
            return Err(ConfigError::Invalid {
                field: "gains",
                why: "non-finite gain or zero (S B)⁻¹",
            }
            .into());
        }
        let depth = match config.diving.law {
            DepthLaw::Eq48 => DepthController::new(gains.diving, config.diving),
            DepthLaw::HeaveIntegral => {
                let heave = design_heave_integral(vertical, config.diving.heave_poles).map_err(
                    |source| ControlError::DesignOf {
                        field: "diving.heave_poles",
                        source,
                    },
                )?;
                DepthController::with_heave(gains.diving, heave, config.diving)
            }
        };
        Ok(Self {
            config,
            gains,
            heading: HeadingController::new(gains.steering, config.steering),
            depth,
            speed: SpeedController::new(config.surge),
            mission: Mission::empty(),
            los: LosGuidance::new(),
            vertical: VerticalAvoidance::new(),
            abort_latched: false,
            nav_fault_latched: false,
            mission_complete: false,
            last_mode: Mode::Idle,
            hold_heading_rad: 0.0,
            hold_depth_m: 0.0,
            segment_elapsed_s: None,
            altitude_base_m: None,
            since_obstacle_s: None,
            obstacle_seen_ne_m: None,
            obstacle_heading_filtered_rad: 0.0,
        })
    }

    /// Takes new settings while running (a parameter change from the ground): η, φ, limits,
    /// speeds, guidance radii. The laws' gains and every state (integrals, mission progress,
    /// remembered obstacles) stay. What is designed at start cannot change here: the gain
    /// preset, the poles and the depth law.
    pub fn retune(&mut self, config: AutopilotConfig) -> Result<(), ControlError> {
        config.validate()?;
        let designed = |c: &AutopilotConfig| {
            (
                c.gains,
                c.steering.poles,
                c.diving.poles,
                c.diving.heave_poles,
                c.diving.law,
            )
        };
        if designed(&config) != designed(&self.config) {
            return Err(ConfigError::Invalid {
                field: "gains",
                why: "the gain preset, poles and depth law are fixed at start",
            }
            .into());
        }
        self.config = config;
        self.heading.config = config.steering;
        self.depth.config = config.diving;
        self.speed.config = config.surge;
        Ok(())
    }

    /// The depth law in use.
    pub fn depth_controller(&self) -> &DepthController {
        &self.depth
    }

    pub fn config(&self) -> &AutopilotConfig {
        &self.config
    }

    pub fn gains(&self) -> &ControlGains {
        &self.gains
    }

    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// Loads a mission and starts it from its first waypoint.
    pub fn set_mission(&mut self, mission: Mission) {
        self.mission = mission;
        self.restart_mission();
    }

    /// Back to the first waypoint; forgets remembered obstacles.
    pub fn restart_mission(&mut self) {
        self.los.reset();
        self.vertical.reset();
        self.mission_complete = false;
        self.segment_elapsed_s = None;
        self.altitude_base_m = None;
        self.since_obstacle_s = None;
        self.obstacle_seen_ne_m = None;
        self.obstacle_heading_filtered_rad = 0.0;
    }

    /// Goes on with the mission from waypoint `index` (0-based); the way there starts where
    /// the vehicle is. Obstacles stay remembered. False (and nothing changes) when the mission
    /// has no such waypoint.
    pub fn set_current_waypoint(&mut self, index: usize) -> bool {
        if index >= self.mission.len() {
            return false;
        }
        self.los.jump_to(index);
        self.mission_complete = false;
        self.segment_elapsed_s = None;
        self.altitude_base_m = None;
        true
    }

    /// Where the mission stands, for a successor process ([`crate::progress`]).
    pub fn progress(&self, mission_id: u32) -> MissionProgress {
        MissionProgress {
            mission_id,
            waypoint_index: self.los.index().min(self.mission.len().saturating_sub(1)) as u32,
            waypoints_reached: self.los.reached() as u32,
            waypoints_passed: self.los.passed() as u32,
            complete: u32::from(self.mission_complete),
        }
    }

    /// Goes on from a predecessor's `saved` progress when it is of the loaded mission
    /// (`mission_id`) and fits it: the same waypoint, counts and completion; the way there
    /// starts where the vehicle is. False (and nothing changes) otherwise.
    pub fn resume_progress(&mut self, saved: &MissionProgress, mission_id: u32) -> bool {
        let index = saved.waypoint_index as usize;
        if saved.mission_id != mission_id
            || index >= self.mission.len()
            || saved.waypoints_reached as usize > self.mission.len()
        {
            return false;
        }
        self.restart_mission();
        self.los.restore(
            index,
            saved.waypoints_reached as usize,
            saved.waypoints_passed as usize,
        );
        self.mission_complete = saved.complete != 0;
        true
    }

    /// Latches [`Mode::Abort`].
    pub fn abort(&mut self) {
        self.abort_latched = true;
    }

    pub fn clear_abort(&mut self) {
        self.abort_latched = false;
    }

    pub fn clear_nav_fault(&mut self) {
        self.nav_fault_latched = false;
    }

    fn safe_output(&self, mode: Mode, requested: Mode, nav: &NavState) -> ControlOutput {
        let at_surface = nav.usable(self.config.nav_timeout_s)
            && nav.position_ned_m[2] <= self.config.surface_depth_m;
        ControlOutput {
            rudder_rad: 0.0,
            thrust_n: 0.0,
            mass_position_m: if mode != Mode::Idle && at_surface {
                self.config.surface_mass_position_m
            } else {
                self.config.safe_mass_position_m
            },
            heading_ref_rad: if nav.euler_rad[2].is_finite() {
                wrap_pi(nav.euler_rad[2])
            } else {
                0.0
            },
            depth_ref_m: 0.0,
            speed_ref_mps: 0.0,
            mode,
            requested_mode: requested,
            ..ControlOutput::default()
        }
    }

    /// One control step ([`StepInput`]).
    pub fn step(&mut self, input: &StepInput<'_>) -> ControlOutput {
        let StepInput {
            nav,
            contacts,
            vertical_contacts,
            command,
            dt_s,
        } = *input;
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.0
        };
        let requested = command.mode;
        if requested == Mode::Abort {
            self.abort_latched = true;
        }
        // Past the dead-reckoning budget a mission cannot be flown on the estimate (NaN fails).
        let within_budget =
            requested != Mode::Mission || nav.position_sigma_m <= self.config.max_position_sigma_m;
        let nav_ok = nav.usable(self.config.nav_timeout_s) && within_budget;
        let needs_nav = matches!(
            requested,
            Mode::HeadingHold | Mode::DepthHold | Mode::Mission
        );
        if !nav_ok && needs_nav && self.config.latch_nav_fault {
            self.nav_fault_latched = true;
        }
        let nav_fault = !nav_ok || self.nav_fault_latched;
        let mut mode = if self.abort_latched {
            Mode::Abort
        } else if needs_nav && nav_fault {
            Mode::Surface
        } else {
            requested
        };
        if mode == Mode::Mission && (self.mission.is_empty() || self.mission_complete) {
            mode = Mode::Surface;
        }

        if mode != self.last_mode {
            self.depth.reset();
        }
        let mut out = match mode {
            Mode::Idle | Mode::Surface | Mode::Abort => self.safe_output(mode, requested, nav),
            Mode::Manual => self.manual(command, nav),
            Mode::HeadingHold | Mode::DepthHold => self.hold(mode, command, nav, dt),
            Mode::Mission => self.fly_mission(nav, contacts, vertical_contacts, dt),
        };
        out.requested_mode = requested;
        out.nav_fault = nav_fault;
        out.abort_latched = self.abort_latched;
        out.waypoints_total = self.mission.len() as u32;
        if out.mode != Mode::Mission {
            out.waypoint_index = self.los.index().min(self.mission.len().saturating_sub(1)) as u32;
            out.waypoints_reached = self.los.reached() as u32;
            out.waypoints_passed = self.los.passed() as u32;
            out.mission_complete = self.mission_complete;
        }
        self.last_mode = out.mode;
        out
    }

    fn manual(&self, command: &Command, nav: &NavState) -> ControlOutput {
        let m = &command.manual;
        let r = self.config.steering.rudder_limit_rad;
        let s = &self.config.surge;
        let x = self.config.diving.mass_limit_m;
        let sat = |v: f64, lo: f64, hi: f64| if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
        ControlOutput {
            rudder_rad: sat(m.rudder_rad, -r, r),
            thrust_n: sat(m.thrust_n, s.thrust_min_n, s.thrust_max_n),
            mass_position_m: sat(m.mass_position_m, -x, x),
            heading_ref_rad: sat(wrap_pi(nav.euler_rad[2]), -PI, PI),
            mode: Mode::Manual,
            ..ControlOutput::default()
        }
    }

    fn hold(&mut self, mode: Mode, command: &Command, nav: &NavState, dt: f64) -> ControlOutput {
        if self.last_mode != mode {
            self.hold_heading_rad = wrap_pi(nav.euler_rad[2]);
            self.hold_depth_m = nav.position_ned_m[2];
        }
        let psi_ref = wrap_pi(
            command
                .heading_rad
                .filter(|v| v.is_finite())
                .unwrap_or(self.hold_heading_rad),
        );
        let z_ref = command
            .depth_m
            .filter(|v| v.is_finite())
            .unwrap_or(self.hold_depth_m)
            .max(0.0);
        let u_ref = if command.speed_mps.is_finite() {
            command.speed_mps.clamp(0.0, self.config.speed.max_free_mps)
        } else {
            0.0
        };
        let err = angle_diff(psi_ref, nav.euler_rad[2]);
        let u_ref = u_ref * self.config.speed.turn_factor(err);
        self.laws(nav, mode, err, z_ref, 0.0, u_ref, dt)
    }

    /// The three laws for the given heading error, depth reference and speed reference.
    #[allow(clippy::too_many_arguments)]
    fn laws(
        &mut self,
        nav: &NavState,
        mode: Mode,
        heading_error_rad: f64,
        depth_ref_m: f64,
        depth_ref_rate_mps: f64,
        speed_ref_mps: f64,
        dt: f64,
    ) -> ControlOutput {
        let [phi, theta, psi] = nav.euler_rad;
        let [u, v, w] = nav.velocity_body_mps;
        let [_, q, r] = nav.body_rate_radps;
        let rud = self.heading.rudder(v, r, heading_error_rad);
        let (pitch_rate_radps, heave_mps) = pitch_plane_rates(phi, v, w, q, r);
        let mass = self.depth.update(
            u,
            heave_mps,
            pitch_rate_radps,
            theta,
            nav.position_ned_m[2],
            depth_ref_m,
            depth_ref_rate_mps,
            dt,
        );
        let thrust = self.speed.thrust(u, speed_ref_mps);
        ControlOutput {
            rudder_rad: rud.rudder_rad,
            thrust_n: thrust.thrust_n,
            mass_position_m: mass.mass_position_m,
            heading_ref_rad: wrap_pi(psi + heading_error_rad),
            depth_ref_m,
            speed_ref_mps,
            mode,
            heading_error_rad,
            heading_surface: rud.surface,
            depth_surface: mass.surface,
            ..ControlOutput::default()
        }
    }

    /// The hybrid block's rule (`HorizontalAvoidanceConfig::suspend_cross_track`): the
    /// cross-track term stays out within the hold-off after the last counted obstacle, and while
    /// the remembered echo is not yet passed (`obstacle_ahead`).
    fn cross_track_held(&self, hz: &HorizontalAvoidanceConfig, obstacle_ahead: bool) -> bool {
        hz.suspend_cross_track
            && (obstacle_ahead
                || self
                    .since_obstacle_s
                    .is_some_and(|t| t <= hz.cross_track_holdoff_s))
    }

    fn fly_mission(
        &mut self,
        nav: &NavState,
        contacts: &[SonarContact],
        vertical_contacts: &[SonarContact],
        dt: f64,
    ) -> ControlOutput {
        let [north, east, depth] = nav.position_ned_m;
        let [_, theta, psi] = nav.euler_rad;
        let los: LosOutput = self
            .los
            .update(&self.mission, north, east, &self.config.los);
        if los.complete {
            self.mission_complete = true;
            let mut out = self.safe_output(Mode::Surface, Mode::Mission, nav);
            out.waypoint_index = los.index as u32;
            out.waypoints_reached = los.reached as u32;
            out.waypoints_passed = los.passed as u32;
            out.mission_complete = true;
            return out;
        }
        // Time on the leg: Σ dt since the sample at which the leg began.
        let elapsed = match self.segment_elapsed_s {
            Some(t) if !los.switched => t + dt,
            _ => 0.0,
        };
        self.segment_elapsed_s = Some(elapsed);
        let Some(wp) = self.mission.get(los.index).copied() else {
            return self.safe_output(Mode::Surface, Mode::Mission, nav);
        };
        let hz = self.config.horizontal_avoidance;
        if los.switched {
            self.obstacle_seen_ne_m = None;
        }
        // The remembered echo not yet passed by the clearance the path keeps (the echo is the
        // obstacle's near face: the rest of it lies beyond) on the way to the waypoint.
        let obstacle_ahead = self.obstacle_seen_ne_m.is_some_and(|[n, e]| {
            let (dn, de) = (n - north, e - east);
            let along = dn * los.heading_wp_rad.cos() + de * los.heading_wp_rad.sin();
            along > -hz.clearance_m && dn.hypot(de) < hz.range_b_m
        });
        let obstacle: ObstacleTerm = match hz.rule {
            AvoidanceRule::Eq54 => obstacle_heading_term_by_object(
                contacts,
                theta,
                &hz,
                self.obstacle_heading_filtered_rad,
            ),
            AvoidanceRule::Edges => {
                // The direction flown without obstacles: LOS, with the cross-track term unless
                // it is being held off.
                let ct = if self.cross_track_held(&hz, obstacle_ahead) {
                    0.0
                } else {
                    los.cross_track_term_rad
                };
                obstacle_heading_term_edges(
                    contacts,
                    theta,
                    &hz,
                    angle_diff(los.heading_wp_rad, psi) + ct,
                    self.obstacle_heading_filtered_rad,
                )
            }
        };
        self.since_obstacle_s = if obstacle.detected() {
            Some(0.0)
        } else {
            self.since_obstacle_s.map(|t| t + dt)
        };
        if obstacle.detected()
            && let Some(seen) = nearest_echo_ne_m(contacts, &hz, north, east, theta, psi)
        {
            self.obstacle_seen_ne_m = Some(seen);
        }
        let cross_track_suspended = self.cross_track_held(&hz, obstacle_ahead);
        let cross_track_term = if cross_track_suspended {
            0.0
        } else {
            los.cross_track_term_rad
        };
        // ψ̄_oa through its filter (a scanning sonar's picture changes one bearing at a time).
        let oa = if hz.filter_s > 0.0 && dt > 0.0 {
            let a = 1.0 - (-dt / hz.filter_s).exp();
            self.obstacle_heading_filtered_rad +=
                a * (obstacle.heading_rad - self.obstacle_heading_filtered_rad);
            self.obstacle_heading_filtered_rad
        } else {
            self.obstacle_heading_filtered_rad = obstacle.heading_rad;
            obstacle.heading_rad
        };
        // Eq. 55: ψ̃ = (ψ_WP − ψ) − atan(ε/ρ) + ψ̄_oa (the cross-track term left out around
        // obstacles when `suspend_cross_track`).
        let heading_error = angle_diff(los.heading_wp_rad, psi) + cross_track_term + oa;
        let base_depth = match wp.vertical {
            VerticalRef::Depth(d) => d,
            VerticalRef::Altitude(a) => {
                if nav.altitude_m.is_finite() {
                    let b = depth + nav.altitude_m - a;
                    self.altitude_base_m = Some(b);
                    b
                } else {
                    *self.altitude_base_m.get_or_insert(depth)
                }
            }
        }
        .max(0.0);
        let speed_ref = match wp.speed {
            SpeedRef::Fixed(s) => self.config.speed.fixed_speed(s, &obstacle),
            SpeedRef::Timed(t) => {
                timed_arrival_speed(los.distance_m, t - elapsed, &obstacle, &self.config.speed)
            }
        } * self.config.speed.turn_factor(heading_error);
        let vin = VerticalInput {
            north_m: north,
            east_m: east,
            depth_m: depth,
            heading_rad: psi,
            pitch_rad: theta,
            speed_mps: nav.velocity_body_mps[0] * theta.cos(),
            altitude_m: nav.altitude_m,
            base_depth_ref_m: base_depth,
            base_follows_altitude: matches!(wp.vertical, VerticalRef::Altitude(_)),
            base_speed_ref_mps: speed_ref,
            horizontal_avoidance_on: self.config.horizontal_avoidance.enabled,
            dt_s: dt,
        };
        let vert = self.vertical.update(
            contacts,
            vertical_contacts,
            &vin,
            &self.config.vertical_avoidance,
        );
        let speed_ref = vert
            .speed_limit_mps
            .map_or(speed_ref, |limit| speed_ref.min(limit));
        let mut out = self.laws(
            nav,
            Mode::Mission,
            heading_error,
            vert.depth_ref_m,
            vert.depth_ref_rate_mps,
            speed_ref,
            dt,
        );
        out.waypoint_index = los.index as u32;
        out.waypoints_reached = los.reached as u32;
        out.waypoints_passed = los.passed as u32;
        out.cross_track_m = los.cross_track_m;
        out.cross_track_suspended = cross_track_suspended;
        out.obstacle_heading_rad = oa;
        out.obstacles_counted = obstacle.count as u32;
        out.obstacle_weight = obstacle.mean_weight;
        out.vertical_avoidance_active = vert.active;
        out.obstacles_tracked = vert.tracked as u32;
        out.obstacles_dead_reckoned = (vert.tracked - vert.in_view) as u32;
        out.segment_time_s = elapsed;
        out
    }
}

/// North and east (m) of the nearest counted echo (within the depth band, `w1 w2` at the
/// threshold) of a sonar picture, seen from `north_m, east_m` at pitch `theta` and heading `psi`.
fn nearest_echo_ne_m(
    contacts: &[SonarContact],
    config: &HorizontalAvoidanceConfig,
    north_m: f64,
    east_m: f64,
    theta: f64,
    psi: f64,
) -> Option<[f64; 2]> {
    contacts
        .iter()
        .filter(|c| c.usable(config.min_strength))
        .filter_map(|c| {
            let (horizontal, down) = c.horizontal_and_down_m(theta);
            (down.abs() <= config.depth_band_m
                && config.weight(c.range_m, c.bearing_rad) >= config.threshold)
                .then_some((horizontal, c.bearing_rad))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(horizontal, bearing)| {
            let direction = psi + bearing;
            [
                north_m + horizontal * direction.cos(),
                east_m + horizontal * direction.sin(),
            ]
        })
        .filter(|p| p.iter().all(|v| v.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step of `a` (the tests' short form of [`Autopilot::step`]).
    fn one_step(
        a: &mut Autopilot,
        nav: &NavState,
        contacts: &[SonarContact],
        command: &Command,
        dt_s: f64,
    ) -> ControlOutput {
        a.step(&StepInput {
            nav,
            contacts,
            vertical_contacts: &[],
            command,
            dt_s,
        })
    }

    /// One 10 ms step on `nav` with no contacts, asked for `mode`.
    fn step_in(a: &mut Autopilot, nav: &NavState, mode: Mode) -> ControlOutput {
        one_step(a, nav, &[], &cmd(mode), 0.01)
    }

    /// The mode after [`step_in`].
    fn mode_after(a: &mut Autopilot, nav: &NavState, mode: Mode) -> Mode {
        step_in(a, nav, mode).mode
    }

    use crate::gains::test_models::sway_yaw_with_quadratic_damping;
    use crate::gains::test_models::*;
    use crate::mission::Waypoint;
    use nalgebra::Vector3;
    use std::f64::consts::FRAC_PI_6;

    fn ap() -> Autopilot {
        Autopilot::new(
            AutopilotConfig::default(),
            AutopilotDesign::gains(ControlGains::published()),
        )
        .unwrap()
    }

    fn nav_at(north: f64, east: f64, depth: f64, psi: f64) -> NavState {
        NavState {
            position_ned_m: [north, east, depth],
            euler_rad: [0.0, 0.0, psi],
            velocity_body_mps: [1.5, 0.0, 0.0],
            body_rate_radps: [0.0; 3],
            altitude_m: f64::NAN,
            valid: true,
            age_s: 0.01,
            position_sigma_m: 1.0,
        }
    }

    fn cmd(mode: Mode) -> Command {
        Command {
            mode,
            speed_mps: 1.5,
            ..Command::default()
        }
    }

    fn assert_safe(o: &ControlOutput) {
        assert_eq!(o.rudder_rad, 0.0, "{o:?}");
        assert_eq!(o.thrust_n, 0.0, "{o:?}");
        assert_eq!(o.mass_position_m, -0.1, "{o:?}");
    }

    #[test]
    fn at_the_surface_the_safe_modes_level_the_mass_so_the_antenna_is_out() {
        // Surfacing, deeper than `surface_depth_m` the mass goes aft (the buoyant vehicle
        // climbs); at the surface, by a fresh valid sample, it is levelled; by a stale or
        // invalid one it stays aft, as it does when the depth is unknown. Idle keeps it aft
        // wherever the vehicle is.
        let c = AutopilotConfig::default();
        assert_eq!((c.surface_mass_position_m, c.surface_depth_m), (0.0, 0.5));
        for depth in [0.1, 5.0] {
            let o = one_step(
                &mut ap(),
                &nav_at(0.0, 0.0, depth, 0.0),
                &[],
                &cmd(Mode::Idle),
                0.01,
            );
            assert_safe(&o);
        }
        for m in [Mode::Surface, Mode::Abort] {
            let mut a = ap();
            let deep = one_step(&mut a, &nav_at(0.0, 0.0, 0.6, 0.0), &[], &cmd(m), 0.01);
            assert_eq!(deep.mass_position_m, -0.1, "{deep:?}");
            let up = one_step(&mut a, &nav_at(0.0, 0.0, 0.3, 0.0), &[], &cmd(m), 0.01);
            assert_eq!(
                (up.mass_position_m, up.thrust_n, up.rudder_rad),
                (0.0, 0.0, 0.0)
            );
            let mut stale = nav_at(0.0, 0.0, 0.3, 0.0);
            stale.age_s = 2.0 * c.nav_timeout_s;
            let o = one_step(&mut a, &stale, &[], &cmd(m), 0.01);
            assert_eq!(o.mass_position_m, -0.1, "{o:?}");
            let mut invalid = nav_at(0.0, 0.0, 0.3, 0.0);
            invalid.valid = false;
            let o = one_step(&mut a, &invalid, &[], &cmd(m), 0.01);
            assert_eq!(o.mass_position_m, -0.1, "{o:?}");
        }
    }

    #[test]
    fn idle_surface_and_latched_abort() {
        let mut a = ap();
        let nav = nav_at(0.0, 0.0, 5.0, 0.3);
        for m in [Mode::Idle, Mode::Surface] {
            let o = one_step(&mut a, &nav, &[], &cmd(m), 0.01);
            assert_safe(&o);
            assert_eq!(o.mode, m);
        }
        let o = step_in(&mut a, &nav, Mode::Abort);
        assert_safe(&o);
        assert!(o.abort_latched && o.mode == Mode::Abort);
        // Latched: asking for heading hold changes nothing.
        let o = step_in(&mut a, &nav, Mode::HeadingHold);
        assert_eq!((o.mode, o.requested_mode), (Mode::Abort, Mode::HeadingHold));
        assert_safe(&o);
        a.clear_abort();
        let o = step_in(&mut a, &nav, Mode::HeadingHold);
        assert_eq!(o.mode, Mode::HeadingHold);
        a.abort();
        assert_eq!(mode_after(&mut a, &nav, Mode::Mission), Mode::Abort);
    }

    #[test]
    fn past_the_dead_reckoning_budget_a_mission_surfaces_until_the_estimate_is_back() {
        let mut a = ap();
        a.set_mission(square_mission(2.0));
        let good = NavState {
            position_sigma_m: 3.0,
            ..nav_at(0.0, 0.0, 2.0, 0.0)
        };
        assert_eq!(mode_after(&mut a, &good, Mode::Mission), Mode::Mission);
        for lost in [16.0, f64::NAN, f64::INFINITY] {
            let drifted = NavState {
                position_sigma_m: lost,
                ..good
            };
            let o = step_in(&mut a, &drifted, Mode::Mission);
            assert_eq!(o.mode, Mode::Surface, "σ {lost} m");
            assert!(o.nav_fault);
            assert_safe(&o);
            // Depth hold needs no position: the budget does not apply.
            let o = step_in(&mut a, &drifted, Mode::DepthHold);
            assert_eq!(o.mode, Mode::DepthHold, "σ {lost} m");
        }
        // A GPS fix at the surface brings the estimate back: the mission resumes.
        assert_eq!(mode_after(&mut a, &good, Mode::Mission), Mode::Mission);
    }

    #[test]
    fn bad_navigation_surfaces() {
        let mut a = ap();
        let good = nav_at(0.0, 0.0, 5.0, 0.0);
        assert_eq!(mode_after(&mut a, &good, Mode::DepthHold), Mode::DepthHold);
        let invalid = NavState {
            valid: false,
            ..good
        };
        let stale = NavState { age_s: 0.6, ..good };
        let mut nan = good;
        nan.euler_rad[2] = f64::NAN;
        for bad in [invalid, stale, nan] {
            let o = step_in(&mut a, &bad, Mode::DepthHold);
            assert_eq!(o.mode, Mode::Surface, "{bad:?}");
            assert!(o.nav_fault);
            assert_safe(&o);
            assert!(o.heading_ref_rad.is_finite());
        }
        // Not latched by default: good navigation resumes the mode.
        assert_eq!(mode_after(&mut a, &good, Mode::DepthHold), Mode::DepthHold);
        // Idle and manual do not need navigation.
        assert_eq!(mode_after(&mut a, &invalid, Mode::Idle), Mode::Idle);
        assert_eq!(mode_after(&mut a, &invalid, Mode::Manual), Mode::Manual);
        // Latched when configured.
        let mut l = Autopilot::new(
            AutopilotConfig {
                latch_nav_fault: true,
                ..AutopilotConfig::default()
            },
            AutopilotDesign::gains(ControlGains::published()),
        )
        .unwrap();
        step_in(&mut l, &invalid, Mode::Mission);
        assert_eq!(mode_after(&mut l, &good, Mode::HeadingHold), Mode::Surface);
        l.clear_nav_fault();
        assert_eq!(
            mode_after(&mut l, &good, Mode::HeadingHold),
            Mode::HeadingHold
        );
    }

    #[test]
    fn retune_takes_new_limits_at_once_and_keeps_the_mission_progress() {
        let mut a = ap();
        a.set_mission(square_mission(2.0));
        // Fly to the first waypoint's acceptance circle so the mission moves on.
        // At the first waypoint (0, 0) heading north: the next one, (0, 12), is 90° to
        // starboard, which asks for full rudder: π/6 before the change, 0.2 rad after.
        let far_off = nav_at(0.0, 0.0, 2.0, 0.0);
        let before = step_in(&mut a, &far_off, Mode::Mission);
        assert!(before.waypoints_reached >= 1, "{before:?}");
        let full = step_in(&mut a, &far_off, Mode::Mission);
        assert!((full.rudder_rad.abs() - FRAC_PI_6).abs() < 1e-9, "{full:?}");
        let mut config = *a.config();
        config.steering.rudder_limit_rad = 0.2;
        a.retune(config).unwrap();
        let limited = step_in(&mut a, &far_off, Mode::Mission);
        assert!((limited.rudder_rad.abs() - 0.2).abs() < 1e-9, "{limited:?}");
        assert_eq!(limited.waypoints_reached, before.waypoints_reached);
        // What is designed at start is refused, and changes nothing.
        let mut redesign = *a.config();
        redesign.gains = GainPreset::Designed;
        assert!(a.retune(redesign).is_err());
        let mut unsafe_mass = *a.config();
        unsafe_mass.diving.mass_limit_m = 0.05; // the safe position −0.1 is now outside it
        assert!(a.retune(unsafe_mass).is_err());
        assert_eq!(a.config().steering.rudder_limit_rad, 0.2);
        assert_eq!(a.config().diving.mass_limit_m, 0.1);
    }

    #[test]
    fn the_current_waypoint_can_be_set_and_a_missing_one_is_refused() {
        let mut a = ap();
        a.set_mission(square_mission(2.0));
        let start = nav_at(0.0, 0.0, 2.0, 0.0);
        let o = step_in(&mut a, &start, Mode::Mission);
        assert_eq!(o.waypoint_index, 1, "{o:?}");
        assert!(a.set_current_waypoint(3));
        // Waypoint 3 is (12, 0), due north: the way there starts here, heading 0.
        let o = one_step(
            &mut a,
            &nav_at(1.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert_eq!(o.waypoint_index, 3, "{o:?}");
        assert!(o.heading_ref_rad.abs() < 1e-9, "{o:?}");
        assert!(!a.set_current_waypoint(4));
        let o = one_step(
            &mut a,
            &nav_at(1.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert_eq!(o.waypoint_index, 3);
        // A completed mission goes on again from a waypoint set after its end.
        let o = one_step(
            &mut a,
            &nav_at(12.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(o.mission_complete, "{o:?}");
        assert!(a.set_current_waypoint(2));
        let o = one_step(
            &mut a,
            &nav_at(12.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(!o.mission_complete && o.waypoint_index == 2, "{o:?}");
        assert!(o.speed_ref_mps > 0.0, "{o:?}");
    }

    #[test]
    fn a_successor_goes_on_from_the_saved_progress_of_the_same_mission_only() {
        let mut first = ap();
        first.set_mission(square_mission(2.0));
        one_step(
            &mut first,
            &nav_at(0.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(first.set_current_waypoint(2));
        let o = one_step(
            &mut first,
            &nav_at(6.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        let saved = first.progress(41);
        assert_eq!(saved.waypoint_index, 2, "{o:?}");
        assert_eq!(saved.waypoints_reached, o.waypoints_reached);
        assert!(saved.waypoints_reached >= 1, "{saved:?}");

        let mut next = ap();
        next.set_mission(square_mission(2.0));
        assert!(!next.resume_progress(&saved, 42), "another mission");
        let beyond = MissionProgress {
            waypoint_index: 9,
            ..saved
        };
        assert!(!next.resume_progress(&beyond, 41), "no such waypoint");
        assert_eq!(
            next.progress(41).waypoint_index,
            0,
            "refusals change nothing"
        );
        assert!(next.resume_progress(&saved, 41));
        // Idle until told: no thrust, but the progress is the predecessor's.
        let idle = one_step(
            &mut next,
            &nav_at(6.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Idle),
            0.01,
        );
        assert_eq!(idle.thrust_n, 0.0, "{idle:?}");
        assert_eq!(idle.waypoint_index, 2, "{idle:?}");
        let o = one_step(
            &mut next,
            &nav_at(6.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert_eq!(
            (o.waypoint_index, o.waypoints_reached),
            (2, saved.waypoints_reached),
            "{o:?}"
        );
        assert!(o.speed_ref_mps > 0.0 && !o.mission_complete, "{o:?}");

        // A completed mission stays complete in the successor.
        one_step(
            &mut next,
            &nav_at(12.0, 12.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        let done = one_step(
            &mut next,
            &nav_at(12.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        let saved = next.progress(41);
        assert_eq!(saved.complete, 1, "{done:?}");
        let mut last = ap();
        last.set_mission(square_mission(2.0));
        assert!(last.resume_progress(&saved, 41));
        let o = one_step(
            &mut last,
            &nav_at(12.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(o.mission_complete && o.thrust_n == 0.0, "{o:?}");
    }

    #[test]
    fn heading_hold_sign_and_wrap() {
        let mut a = ap();
        // ψ = 100°, asked 125°: the target is to starboard → positive rudder.
        let c = Command {
            heading_rad: Some(125f64.to_radians()),
            depth_m: Some(0.0),
            ..cmd(Mode::HeadingHold)
        };
        let o = one_step(
            &mut a,
            &nav_at(0.0, 0.0, 0.0, 100f64.to_radians()),
            &[],
            &c,
            0.01,
        );
        assert!(o.rudder_rad > 0.0 && o.rudder_rad <= FRAC_PI_6, "{o:?}");
        assert!((o.heading_error_rad - 25f64.to_radians()).abs() < 1e-12);
        // ψ = 179°, asked −179°: 2° to starboard, not 358° to port.
        let c = Command {
            heading_rad: Some((-179f64).to_radians()),
            ..c
        };
        let o = one_step(
            &mut a,
            &nav_at(0.0, 0.0, 0.0, 179f64.to_radians()),
            &[],
            &c,
            0.01,
        );
        assert!(o.rudder_rad > 0.0, "{o:?}");
        assert!((o.heading_error_rad - 2f64.to_radians()).abs() < 1e-9);
        // And the other way.
        let c = Command {
            heading_rad: Some(179f64.to_radians()),
            ..c
        };
        let o = one_step(
            &mut a,
            &nav_at(0.0, 0.0, 0.0, (-179f64).to_radians()),
            &[],
            &c,
            0.01,
        );
        assert!(o.rudder_rad < 0.0, "{o:?}");
    }

    #[test]
    fn hold_modes_capture_references_at_entry() {
        let mut a = ap();
        let nav = nav_at(0.0, 0.0, 3.0, 0.7);
        let o = step_in(&mut a, &nav, Mode::DepthHold);
        assert!((o.depth_ref_m - 3.0).abs() < 1e-12 && (o.heading_ref_rad - 0.7).abs() < 1e-12);
        // Later samples keep the captured references.
        let o = one_step(
            &mut a,
            &nav_at(0.0, 0.0, 3.5, 0.9),
            &[],
            &cmd(Mode::DepthHold),
            0.01,
        );
        assert!((o.depth_ref_m - 3.0).abs() < 1e-12);
        assert!((o.heading_ref_rad - 0.7).abs() < 1e-12);
        assert!(
            o.rudder_rad < 0.0,
            "right of the held heading → port rudder"
        );
        assert!(o.mass_position_m < 0.0, "too deep → mass aft");
        // 0.2 rad of heading error slows the turn (speed.turn_slowdown).
        let turn = a.config.speed.turn_factor(o.heading_error_rad);
        assert!(turn < 1.0 && turn > 0.9, "{turn}");
        assert!((o.speed_ref_mps - 1.5 * turn).abs() < 1e-12 && o.thrust_n > 0.0);
    }

    #[test]
    fn manual_is_saturated() {
        let mut a = ap();
        let c = Command {
            manual: ManualCommand {
                rudder_rad: 2.0,
                thrust_n: 100.0,
                mass_position_m: -1.0,
            },
            ..cmd(Mode::Manual)
        };
        let o = one_step(&mut a, &nav_at(0.0, 0.0, 0.0, 0.0), &[], &c, 0.01);
        assert_eq!(o.rudder_rad, FRAC_PI_6);
        assert_eq!(o.thrust_n, 36.3);
        assert_eq!(o.mass_position_m, -0.1);
    }

    /// Sway-yaw: Eq. 15 with the REMUS quadratic damping (the pure linear model is open-loop
    /// unstable and diverges under long rudder saturation); diving: Eq. 13; constant surge
    /// speed, horizontal kinematics, an ideal mass servo.
    struct Sim {
        dive: LinearModel,
        xs: Vector3<f64>,
        xd: Vector3<f64>,
        north: f64,
        east: f64,
        u: f64,
        altitude_floor_depth: f64,
    }

    impl Sim {
        fn new(north: f64, east: f64, psi: f64, depth: f64) -> Self {
            Self {
                dive: diving(INERTIA_SCALED),
                xs: Vector3::new(0.0, 0.0, psi),
                xd: Vector3::new(0.0, 0.0, depth),
                north,
                east,
                u: 1.5,
                altitude_floor_depth: f64::NAN,
            }
        }

        fn nav(&self) -> NavState {
            NavState {
                position_ned_m: [self.north, self.east, self.xd[2]],
                euler_rad: [0.0, self.xd[1], crate::angle::wrap_pi(self.xs[2])],
                velocity_body_mps: [self.u, self.xs[0], 0.0],
                body_rate_radps: [0.0, self.xd[0], self.xs[1]],
                altitude_m: self.altitude_floor_depth - self.xd[2],
                valid: true,
                age_s: 0.0,
                position_sigma_m: 0.5,
            }
        }

        fn advance(&mut self, o: &ControlOutput, dt: f64) {
            let n = 10;
            let h = dt / n as f64;
            for _ in 0..n {
                let (vd, rd) = sway_yaw_with_quadratic_damping(
                    INERTIA_SCALED,
                    self.xs[0],
                    self.xs[1],
                    o.rudder_rad,
                );
                self.xs += Vector3::new(vd, rd, self.xs[1]) * h;
                self.xd += (self.dive.a * self.xd + self.dive.b * o.mass_position_m) * h;
                let (v, psi) = (self.xs[0], self.xs[2]);
                self.north += (self.u * psi.cos() - v * psi.sin()) * h;
                self.east += (self.u * psi.sin() + v * psi.cos()) * h;
            }
        }
    }

    fn square_mission(depth: f64) -> Mission {
        let wps: Vec<Waypoint> = [(0.0, 0.0), (0.0, 12.0), (12.0, 12.0), (12.0, 0.0)]
            .iter()
            .map(|&(n, e)| Waypoint::at_depth(n, e, depth, 1.5, 1.0))
            .collect();
        Mission::new(&wps).unwrap()
    }

    fn fly_square(gains: ControlGains, psi0: f64) -> (ControlOutput, f64, f64, f64, f64) {
        let mut a =
            Autopilot::new(AutopilotConfig::default(), AutopilotDesign::gains(gains)).unwrap();
        a.set_mission(square_mission(2.0));
        let mut sim = Sim::new(0.0, 0.0, psi0, 2.0);
        let dt = 0.01;
        let (mut max_xt, mut max_rudder, mut t) = (0f64, 0f64, 0.0);
        let mut last = ControlOutput::default();
        while t < 200.0 {
            last = one_step(&mut a, &sim.nav(), &[], &cmd(Mode::Mission), dt);
            if last.mission_complete {
                break;
            }
            if last.waypoints_reached >= 1 {
                max_xt = max_xt.max(last.cross_track_m.abs());
            }
            max_rudder = max_rudder.max(last.rudder_rad.abs());
            assert!(last.rudder_rad.is_finite() && last.thrust_n.is_finite());
            sim.advance(&last, dt);
            t += dt;
        }
        (last, t, max_xt, max_rudder, sim.xd[2])
    }

    /// The sea-trial square (0,0), (0,12), (12,12), (12,0), ρ0 = 1 m, started at the first
    /// waypoint, on the sway-yaw model with quadratic damping: every waypoint captured with
    /// the published gains, rudder within ±30°, depth held. The designed gains are flown too
    /// and reported (they orbit on this plant: see docs/control.md).
    #[test]
    fn waypoint_square_closed_loop() {
        let designed = ControlGains::designed(
            &crate::gains::test_models::steering(INERTIA_SCALED),
            crate::gains::STEERING_POLES,
            &diving(INERTIA_SCALED),
            crate::gains::DIVING_POLES,
        )
        .unwrap();
        for psi0 in [0.0, 90f64.to_radians()] {
            for (name, gains) in [
                ("published", ControlGains::published()),
                ("designed", designed),
            ] {
                let (last, t, max_xt, max_rudder, depth) = fly_square(gains, psi0);
                println!(
                    "waypoint square, {name}, ψ0 {:.0}°: {}/{} reached in {t:.1} s, max cross-track {max_xt:.2} m, max rudder {:.1}°, depth {depth:.3} m",
                    psi0.to_degrees(),
                    last.waypoints_reached,
                    last.waypoints_total,
                    max_rudder.to_degrees(),
                );
                assert!(max_rudder <= FRAC_PI_6 + 1e-12);
                assert!((depth - 2.0).abs() < 0.1);
                if name == "published" {
                    assert!(last.mission_complete, "{name}: {last:?}");
                    assert_eq!(last.waypoints_reached, 4);
                    assert_eq!(last.mode, Mode::Surface);
                    assert_safe(&last);
                }
            }
        }
    }

    /// A 16 m² obstacle (modelled as a 2.26 m-radius disc) on or just off a straight 100 m leg:
    /// the avoidance term steers around it with more than 2 m clearance, the rudder within
    /// ±30°. Eq. 55 taken literally (cross-track term kept) is flown too and reported: the
    /// cross-track term pulls the vehicle back into an obstacle on the track.
    #[test]
    fn obstacle_on_the_leg_closed_loop() {
        let radius = (16.0f64 / std::f64::consts::PI).sqrt();
        for (offset, suspend) in [
            (1.0, true),
            (-1.0, true),
            (0.0, true),
            (3.0, true),
            (1.0, false),
        ] {
            let mut a = Autopilot::new(
                AutopilotConfig {
                    horizontal_avoidance: HorizontalAvoidanceConfig {
                        suspend_cross_track: suspend,
                        ..HorizontalAvoidanceConfig::default()
                    },
                    // A full-height column: the horizontal plane's job (as in section 6.5.1).
                    vertical_avoidance: VerticalAvoidanceConfig {
                        enabled: false,
                        ..VerticalAvoidanceConfig::default()
                    },
                    ..AutopilotConfig::default()
                },
                AutopilotDesign::gains(ControlGains::published()),
            )
            .unwrap();
            let wps = [
                Waypoint::at_depth(0.0, 0.0, 2.0, 1.5, 1.0),
                Waypoint::at_depth(100.0, 0.0, 2.0, 1.5, 1.0),
            ];
            a.set_mission(Mission::new(&wps).unwrap());
            let mut sim = Sim::new(-1.0, 0.0, 0.0, 2.0);
            let (on, oe) = (50.0, offset);
            let (mut clearance, mut max_rudder, mut counted_any, mut max_dev, mut suspended) =
                (f64::INFINITY, 0f64, false, 0f64, false);
            let mut t = 0.0;
            let mut last = ControlOutput::default();
            while t < 120.0 && !last.mission_complete {
                let nav = sim.nav();
                let (dn, de) = (on - sim.north, oe - sim.east);
                let dist = dn.hypot(de);
                clearance = clearance.min(dist - radius);
                let bearing = crate::angle::angle_diff(de.atan2(dn), nav.euler_rad[2]);
                let mut contacts = crate::avoidance::SonarContacts::new();
                if bearing.abs() <= 60f64.to_radians() && dist - radius <= 50.0 {
                    // Level echo in NED: body elevation (positive down) equals the pitch.
                    contacts.push(SonarContact {
                        range_m: dist - radius,
                        bearing_rad: bearing,
                        elevation_rad: nav.euler_rad[1],
                        strength: 1.0,
                    });
                }
                last = one_step(&mut a, &nav, contacts.as_slice(), &cmd(Mode::Mission), 0.01);
                counted_any |= last.obstacles_counted > 0;
                suspended |= last.cross_track_suspended;
                max_rudder = max_rudder.max(last.rudder_rad.abs());
                max_dev = max_dev.max(sim.east.abs());
                sim.advance(&last, 0.01);
                t += 0.01;
            }
            println!(
                "obstacle offset {offset:+} m, suspend cross-track {suspend}: min clearance {clearance:.2} m, max lateral deviation {max_dev:.2} m, max rudder {:.1}°, complete {}",
                max_rudder.to_degrees(),
                last.mission_complete
            );
            assert!(counted_any);
            assert_eq!(suspended, suspend);
            if suspend {
                assert!(clearance > 2.0, "offset {offset}: clearance {clearance}");
            }
            assert!(max_rudder <= FRAC_PI_6 + 1e-12);
            assert!(last.mission_complete);
        }
    }

    #[test]
    fn the_cross_track_term_stays_out_until_a_lost_obstacle_is_passed() {
        // A leg north; 3 m east of it, one sonar picture shows an echo 8 m ahead to port, and
        // then the sonar loses it (a scanning head sweeping elsewhere). The fixed hold-off
        // (6 s, 9 m) ends with the echo still beside the bow; the remembered echo keeps the
        // cross-track term out until the vehicle is `clearance_m` past it (along the direction
        // to the waypoint, 2° off north here).
        let mut a = ap();
        let wps = [
            Waypoint::at_depth(0.0, 0.0, 2.0, 1.5, 1.0),
            Waypoint::at_depth(100.0, 0.0, 2.0, 1.5, 1.0),
        ];
        a.set_mission(Mission::new(&wps).unwrap());
        let hz = a.config().horizontal_avoidance;
        let (north0, east) = (20.0, 3.0);
        let mut picture = crate::avoidance::SonarContacts::new();
        picture.push(SonarContact {
            range_m: 8.0,
            bearing_rad: -20f64.to_radians(),
            elevation_rad: 0.0,
            strength: 1.0,
        });
        let echo_north = north0 + 8.0 * 20f64.to_radians().cos();
        one_step(
            &mut a,
            &nav_at(0.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        ); // reaches waypoint 0
        let first = one_step(
            &mut a,
            &nav_at(north0, east, 2.0, 0.0),
            picture.as_slice(),
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(
            first.obstacles_counted > 0 && first.cross_track_suspended,
            "{first:?}"
        );
        let mut t = 0.0;
        let (mut held_past_holdoff, mut resumed_at_north) = (false, None);
        while t < 15.0 {
            t += 0.01;
            let north = north0 + 1.5 * t;
            let o = one_step(
                &mut a,
                &nav_at(north, east, 2.0, 0.0),
                &[],
                &cmd(Mode::Mission),
                0.01,
            );
            if t > hz.cross_track_holdoff_s + 0.5 && o.cross_track_suspended {
                held_past_holdoff = true;
            }
            if !o.cross_track_suspended && resumed_at_north.is_none() {
                resumed_at_north = Some(north);
            }
        }
        assert!(
            held_past_holdoff,
            "the hold-off ended with the echo still ahead"
        );
        let resumed = resumed_at_north.expect("the cross-track term comes back once past");
        assert!(
            (resumed - (echo_north + hz.clearance_m)).abs() < 0.3,
            "resumed at north {resumed:.2} m, echo at {echo_north:.2} m"
        );
        // A restarted mission forgets the echo (a new leg does too).
        let mut b = ap();
        b.set_mission(Mission::new(&wps).unwrap());
        one_step(
            &mut b,
            &nav_at(0.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        one_step(
            &mut b,
            &nav_at(north0, east, 2.0, 0.0),
            picture.as_slice(),
            &cmd(Mode::Mission),
            0.01,
        );
        b.restart_mission();
        one_step(
            &mut b,
            &nav_at(0.0, 0.0, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        let o = one_step(
            &mut b,
            &nav_at(north0 + 15.0, east, 2.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!(!o.cross_track_suspended, "{o:?}");
    }

    #[test]
    fn the_depth_reference_deepens_no_faster_than_the_vehicle_can_glide() {
        // From rest on the surface the shaped reference waits for the vehicle to move; under
        // way it deepens at u sin(glide pitch), at most `max_dive_rate_mps`.
        let c = AutopilotConfig::default().diving;
        assert_eq!(c.law, DepthLaw::HeaveIntegral);
        for (u, expected_rate) in [
            (0.0, 0.0),
            (1.0, c.glide_pitch_rad.sin()),
            (1.5, 1.5 * c.glide_pitch_rad.sin()),
            (5.0, c.max_dive_rate_mps),
        ] {
            // An order far enough down that the approach limit (`ref_decel_mps2`) does not
            // bind within the second.
            let mut a = ap();
            let command = Command {
                depth_m: Some(50.0),
                ..cmd(Mode::DepthHold)
            };
            let mut nav = nav_at(0.0, 0.0, 0.0, 0.0);
            nav.velocity_body_mps = [u, 0.0, 0.0];
            for _ in 0..100 {
                one_step(&mut a, &nav, &[], &command, 0.01);
            }
            let shaped = a.depth_controller().shaped_reference_m().unwrap();
            assert!(
                (shaped - expected_rate).abs() < 1e-6,
                "u {u}: the reference moved {shaped} m in 1 s"
            );
        }
        assert!(1.5 * c.glide_pitch_rad.sin() < c.max_dive_rate_mps);
    }

    #[test]
    fn the_depth_reference_slows_down_as_it_nears_the_order() {
        // Holding 2 m, ordered to 3 m, the vehicle on its shaped reference: the reference
        // moves at most √(2 a d) with d still to go (and at most the glide rate), so it
        // arrives at the order with a rate that has fallen towards 0 instead of stopping dead
        // from 0.39 m/s; it gets there (√(2 d / a) = 10 s from a standing start to 1 m is the
        // fastest such profile; the glide rate never binds here).
        let c = AutopilotConfig::default().diving;
        assert!(c.ref_decel_mps2 > 0.0);
        let mut a = ap();
        let mut command = Command {
            depth_m: Some(2.0),
            ..cmd(Mode::DepthHold)
        };
        let mut nav = nav_at(0.0, 0.0, 2.0, 0.0);
        for _ in 0..100 {
            one_step(&mut a, &nav, &[], &command, 0.01);
        }
        command.depth_m = Some(3.0);
        let mut previous = a.depth_controller().shaped_reference_m().unwrap();
        let mut arrived_after_s = None;
        for k in 1..=2000 {
            one_step(&mut a, &nav, &[], &command, 0.01);
            let shaped = a.depth_controller().shaped_reference_m().unwrap();
            let rate = (shaped - previous) / 0.01;
            let allowed = (2.0 * c.ref_decel_mps2 * (3.0 - previous)).sqrt();
            assert!(
                rate <= allowed + 1e-9,
                "step {k}: {rate} m/s with {previous} m"
            );
            assert!(shaped <= 3.0 + 1e-12, "{shaped}");
            previous = shaped;
            nav.position_ned_m[2] = shaped;
            if arrived_after_s.is_none() && shaped > 3.0 - 1e-3 {
                arrived_after_s = Some(k as f64 * 0.01);
            }
        }
        let t = arrived_after_s.expect("the reference reaches the order");
        assert!((9.0..12.0).contains(&t), "arrived after {t} s");
        // With the approach limit off the reference runs at the glide rate to the order.
        let mut config = AutopilotConfig::default();
        config.diving.ref_decel_mps2 = 0.0;
        let mut b =
            Autopilot::new(config, AutopilotDesign::gains(ControlGains::published())).unwrap();
        let nav = nav_at(0.0, 0.0, 2.0, 0.0);
        one_step(
            &mut b,
            &nav,
            &[],
            &Command {
                depth_m: Some(2.0),
                ..command
            },
            0.01,
        );
        for _ in 0..290 {
            one_step(&mut b, &nav, &[], &command, 0.01);
        }
        let unlimited = b.depth_controller().shaped_reference_m().unwrap();
        assert!((unlimited - 3.0).abs() < 1e-9, "{unlimited}");
    }

    #[test]
    fn a_banked_turn_is_not_read_as_the_nose_pitching() {
        // Heeled 10° to port in a level turn to port (r = −0.5 rad/s) the body pitch rate is
        // q = r tan φ and the body heave velocity carries the sideslip, w = −v tan φ, with the
        // pitch angle and the depth steady. The depth law is to see what it sees in level
        // flight: no pitch rate, no heave, so the same mass command. (Fed the body q and w, 5°/s
        // of apparent pitching here, it put the mass on a stop in the default mission's turns.)
        let phi = -10f64.to_radians();
        let (r, v) = (-0.5, 0.2);
        let command = Command {
            depth_m: Some(2.0),
            heading_rad: Some(0.0),
            ..cmd(Mode::DepthHold)
        };
        let mut level = nav_at(0.0, 0.0, 2.0, 0.0);
        level.velocity_body_mps = [1.5, v, 0.0];
        level.body_rate_radps = [0.0, 0.0, r];
        let mut banked = level;
        banked.euler_rad[0] = phi;
        banked.velocity_body_mps[2] = -v * phi.tan();
        banked.body_rate_radps[1] = r * phi.tan();
        let (mut a, mut b) = (ap(), ap());
        let (mut oa, mut ob) = (ControlOutput::default(), ControlOutput::default());
        for _ in 0..50 {
            oa = one_step(&mut a, &level, &[], &command, 0.01);
            ob = one_step(&mut b, &banked, &[], &command, 0.01);
        }
        assert!(
            (oa.mass_position_m - ob.mass_position_m).abs() < 1e-9,
            "level {} m, banked {} m",
            oa.mass_position_m,
            ob.mass_position_m
        );
        let (theta_dot, heave) = pitch_plane_rates(
            phi,
            v,
            banked.velocity_body_mps[2],
            banked.body_rate_radps[1],
            r,
        );
        assert!(
            theta_dot.abs() < 1e-12 && heave.abs() < 1e-12,
            "{theta_dot} {heave}"
        );
        // The body rate itself is 5°/s.
        assert!(banked.body_rate_radps[1].to_degrees().abs() > 5.0);
        // Unbanked, the rates pass through; a pitch rate at 90° of roll is the yaw rate.
        assert_eq!(pitch_plane_rates(0.0, v, 0.1, 0.2, r), (0.2, 0.1));
        let (q90, _) = pitch_plane_rates(std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.3);
        assert!((q90 + 0.3).abs() < 1e-12, "{q90}");
        assert_eq!(pitch_plane_rates(f64::NAN, v, 0.1, 0.2, r), (0.2, 0.1));
    }

    #[test]
    fn a_vehicle_sunk_below_its_depth_is_given_a_climb_from_where_it_is() {
        // Holding 2 m, the vehicle is found at 3.5 m (a hard turn pitched it down): the shaped
        // reference restarts `climb_error_limit_m` above it and climbs from there at
        // `max_climb_rate_mps`, so the law asks for a climb instead of sitting at a clamped
        // error; a vehicle that rises faster by itself takes the reference up with it.
        let c = AutopilotConfig::default().diving;
        let mut a = ap();
        let command = Command {
            depth_m: Some(2.0),
            ..cmd(Mode::DepthHold)
        };
        let mut nav = nav_at(0.0, 0.0, 2.0, 0.0);
        for _ in 0..100 {
            one_step(&mut a, &nav, &[], &command, 0.01);
        }
        let held = a.depth_controller().shaped_reference_m().unwrap();
        assert!((held - 2.0).abs() < 1e-9, "{held}");
        nav.position_ned_m[2] = 3.5;
        one_step(&mut a, &nav, &[], &command, 0.01);
        let step = c.max_climb_rate_mps * 0.01;
        let shaped = a.depth_controller().shaped_reference_m().unwrap();
        let expected = 3.5 - c.climb_error_limit_m - step;
        assert!(
            (shaped - expected).abs() < 1e-9,
            "at 3.5 m the reference is {shaped} m, expected {expected} m"
        );
        // The vehicle climbing at the climb rate: the reference climbs ahead of it.
        for k in 1..=100 {
            nav.position_ned_m[2] = 3.5 - step * k as f64;
            one_step(&mut a, &nav, &[], &command, 0.01);
        }
        let climbing = a.depth_controller().shaped_reference_m().unwrap();
        assert!(
            (climbing - (expected - 100.0 * step)).abs() < 1e-6,
            "{climbing}"
        );
        // Risen to 2.4 m by itself: the reference is not left below it.
        nav.position_ned_m[2] = 2.4;
        one_step(&mut a, &nav, &[], &command, 0.01);
        let risen = a.depth_controller().shaped_reference_m().unwrap();
        let near = c
            .max_climb_rate_mps
            .min((2.0 * c.ref_decel_mps2 * 0.4).sqrt())
            * 0.01;
        assert!((risen - (2.4 - near)).abs() < 1e-9, "{risen}");
    }

    #[test]
    fn timed_leg_speed_command() {
        let mut a = ap();
        let wps = [
            Waypoint {
                speed: SpeedRef::Timed(100.0),
                ..Waypoint::at_depth(150.0, 0.0, 1.0, 0.0, 1.0)
            },
            Waypoint {
                speed: SpeedRef::Timed(50.0),
                ..Waypoint::at_depth(150.0, 50.0, 1.0, 0.0, 1.0)
            },
        ];
        a.set_mission(Mission::new(&wps).unwrap());
        // t = 0, 100 m to go, 100 s: 1 m/s.
        let o = one_step(
            &mut a,
            &nav_at(50.0, 0.0, 1.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert!((o.speed_ref_mps - 1.0).abs() < 1e-12, "{o:?}");
        assert_eq!(o.segment_time_s, 0.0);
        // 50 s later, 60 m to go in 50 s: 1.2 m/s.
        let mut o = o;
        for _ in 0..5000 {
            o = one_step(
                &mut a,
                &nav_at(90.0, 0.0, 1.0, 0.0),
                &[],
                &cmd(Mode::Mission),
                0.01,
            );
        }
        assert!((o.segment_time_s - 50.0).abs() < 1e-6);
        assert!((o.speed_ref_mps - 60.0 / 50.0).abs() < 1e-6, "{o:?}");
        // An obstacle dead ahead at 10 m (w = 1) in Eq. 62 stops the vehicle; at 32.5 m
        // (w = 0.5) it halves the speed: 0.6 m/s, below the steerage floor
        // (`min_obstacle_mps`, 0.7 m/s), which holds in both.
        let ahead = |r: f64| SonarContact {
            range_m: r,
            bearing_rad: 0.0,
            elevation_rad: 0.0,
            strength: 1.0,
        };
        let o = one_step(
            &mut a,
            &nav_at(90.0, 0.0, 1.0, 0.0),
            &[ahead(32.5)],
            &cmd(Mode::Mission),
            0.0,
        );
        // (scaled by the turn factor of the avoidance heading error it steers).
        let turn = a.config.speed.turn_factor(o.heading_error_rad);
        assert!(turn < 1.0, "{o:?}");
        let floor = a.config.speed.min_obstacle_mps;
        assert!(floor > 0.6);
        assert!(
            (o.speed_ref_mps - (0.5 * 60.0 / 50.0f64).max(floor) * turn).abs() < 1e-6,
            "{o:?}"
        );
        assert!((o.obstacle_weight - 0.5).abs() < 1e-12);
        let o = one_step(
            &mut a,
            &nav_at(90.0, 0.0, 1.0, 0.0),
            &[ahead(10.0)],
            &cmd(Mode::Mission),
            0.0,
        );
        let turn = a.config.speed.turn_factor(o.heading_error_rad);
        assert!((o.speed_ref_mps - floor * turn).abs() < 1e-6, "{o:?}");
        // Switching resets the leg clock.
        let o = one_step(
            &mut a,
            &nav_at(149.5, 0.0, 1.0, 0.0),
            &[],
            &cmd(Mode::Mission),
            0.01,
        );
        assert_eq!((o.waypoint_index, o.segment_time_s), (1, 0.0));
        let turn = a.config.speed.turn_factor(o.heading_error_rad);
        assert!((o.speed_ref_mps - 50.0f64.hypot(0.5) / 50.0 * turn).abs() < 1e-9);
        // ψ_ref = LOS bearing + the avoidance term, still decaying through its filter
        // (ε = +0.5 m: south, right of the eastward track). The obstacle 0.01 s ago suspends
        // the cross-track term (hold-off 6 s).
        assert!(o.cross_track_suspended);
        assert!(
            o.obstacles_counted == 0 && o.obstacle_heading_rad != 0.0,
            "{o:?}"
        );
        assert!(
            (o.heading_ref_rad - 50.0f64.atan2(0.5) - o.obstacle_heading_rad).abs() < 1e-9,
            "{o:?}"
        );
        assert!((o.cross_track_m - 0.5).abs() < 1e-9);
        let mut o = o;
        for _ in 0..601 {
            o = one_step(
                &mut a,
                &nav_at(149.5, 0.0, 1.0, 0.0),
                &[],
                &cmd(Mode::Mission),
                0.01,
            );
        }
        assert!(!o.cross_track_suspended);
        // The avoidance term has all but decayed (filter time constant 1 s).
        assert!(o.obstacle_heading_rad.abs() < 0.01, "{o:?}");
        let want = 50.0f64.atan2(0.5) - (0.5f64 / 6.0).atan() + o.obstacle_heading_rad;
        assert!((o.heading_ref_rad - want).abs() < 1e-9, "{o:?}");
    }

    #[test]
    fn mission_vertical_avoidance_and_altitude_ref() {
        let mut a = ap();
        let wps = [Waypoint {
            vertical: VerticalRef::Altitude(3.0),
            ..Waypoint::at_depth(200.0, 0.0, 0.0, 1.5, 1.0)
        }];
        a.set_mission(Mission::new(&wps).unwrap());
        let mut nav = nav_at(0.0, 0.0, 17.0, 0.0);
        nav.altitude_m = 3.0;
        let o = step_in(&mut a, &nav, Mode::Mission);
        assert!((o.depth_ref_m - 17.0).abs() < 1e-12 && !o.vertical_avoidance_active);
        // A 4 m hump top 30 m ahead (1 m above the vehicle): the reference ramps up.
        let echo = SonarContact {
            range_m: 30.0f64.hypot(1.0),
            bearing_rad: 0.0,
            elevation_rad: (-1.0f64).atan2(30.0),
            strength: 1.0,
        };
        let o = one_step(&mut a, &nav, &[echo], &cmd(Mode::Mission), 0.01);
        assert!(o.vertical_avoidance_active || (o.depth_ref_m - 17.0).abs() < 1e-9);
        nav.position_ned_m[0] = 15.0;
        let o = step_in(&mut a, &nav, Mode::Mission);
        assert!(o.vertical_avoidance_active, "{o:?}");
        assert!((o.depth_ref_m - 15.0).abs() < 1e-9, "{o:?}");
        assert_eq!(o.obstacles_dead_reckoned, 1);
        assert!(o.mass_position_m < 0.0, "climb → mass aft");
        assert_eq!(o.pitch_ref_rad, 0.0);
        // Past the hump, altitude lost: the reference goes back down at the return rate
        // (0.15 m/s) to the last altitude-derived reference, and holds it.
        nav.altitude_m = f64::NAN;
        nav.position_ned_m[0] = 60.0;
        let o = step_in(&mut a, &nav, Mode::Mission);
        assert!((o.depth_ref_m - 15.0015).abs() < 1e-9, "{o:?}");
        let mut o = o;
        for _ in 0..1400 {
            o = step_in(&mut a, &nav, Mode::Mission);
        }
        assert!((o.depth_ref_m - 17.0).abs() < 1e-9, "{o:?}");
    }

    #[test]
    fn config_from_toml_and_designed_gains() {
        let c: AutopilotConfig =
            toml::from_str("gains = \"designed\"\n[steering]\neta = 0.6\n").unwrap();
        assert_eq!(c.gains, GainPreset::Designed);
        assert_eq!(c.steering.eta, 0.6);
        assert_eq!(c.steering.phi, 0.1);
        assert_eq!(c.diving, DivingConfig::default());
        assert!(toml::from_str::<AutopilotConfig>("[steering]\nettta = 0.6\n").is_err());
        assert!(toml::from_str::<AutopilotConfig>("bogus = 1\n").is_err());
        assert_eq!(
            toml::from_str::<AutopilotConfig>("").unwrap(),
            AutopilotConfig::default()
        );
        assert!(matches!(
            Autopilot::new(c, AutopilotDesign::default()),
            Err(ControlError::MissingModel)
        ));
        let s = crate::gains::test_models::steering(INERTIA_SCALED);
        let d = diving(INERTIA_SCALED);
        let a = Autopilot::new(
            c,
            AutopilotDesign {
                models: Some((&s, &d)),
                ..AutopilotDesign::default()
            },
        )
        .unwrap();
        assert_ne!(a.gains(), &ControlGains::published());
        let bad = AutopilotConfig {
            safe_mass_position_m: -0.2,
            ..AutopilotConfig::default()
        };
        assert!(Autopilot::new(bad, AutopilotDesign::gains(ControlGains::published())).is_err());
        // Defaults are the dissertation's numbers.
        let d = AutopilotConfig::default();
        assert_eq!((d.steering.eta, d.steering.phi), (0.5, 0.1));
        assert_eq!(
            (d.diving.eta, d.diving.phi, d.diving.mass_limit_m),
            (0.3, 0.1, 0.1)
        );
        assert_eq!((d.surge.eta, d.surge.phi_mps), (0.4, 0.3));
        assert_eq!((d.los.acceptance_radius_m, d.los.lookahead_m), (1.0, 6.0));
        assert_eq!(d.horizontal_avoidance.threshold, 0.15);
    }
}
