//! Guidance and control as a [`Stage`]: a cycle on every `nav/state`; takes the two sonars
//! (`sensor/sonar`, horizontal, for both avoidances; `sensor/sonar-vertical`, the head scanning
//! the vertical plane, for the vertical avoidance), the mission, operator commands and the
//! latched abort; returns `control/setpoint` carrying the navigation sample's `origin_ns`.
//! Navigation stale or invalid → surface; an abort → surface, latched (even if its publisher
//! dies). Mission progress is the checkpoint (`crate::progress`): a successor goes on from the
//! same waypoint of the same mission once resumed.

use crate::autopilot::AutopilotConfig;
use crate::autopilot::{Autopilot, Command, ControlOutput, Mode, NavState, StepInput};
use crate::avoidance::SonarContact;
use crate::bus::{
    ManualInput, command_from_bus, manual_command, mission_from_bus, nav_age_s, nav_from_bus,
    setpoint_to_bus,
};
use crate::file::ControlFile;
use crate::perception::SonarPicture;
use crate::plan_intake::{PlanDecision, PlanIntake};
use crate::progress::MissionProgress;
use crate::safety::SafetyOrders;
use auv_runtime::stage::{
    BusInbox, NoSideOutput, SideInput, Stage, StageConfig, StageCycle, StageError, Wake,
};
use auv_runtime::{AbortLatch, Bus, BusError, Input};
use ipc_types::limits::OperatingLimits;
use ipc_types::topics::{
    COMMAND, MISSION_PLAN, NAV_STATE, SAFETY, SETPOINT, SONAR, SONAR_VERTICAL, Topic,
};
use ipc_types::{CommandKind, Header, Setpoint, source, status};
use std::path::PathBuf;
use tracing::{info, warn};

auv_runtime::counters! {
    /// Control's health counters.
    pub enum ControlCounter {
        Resumed = "resumed",
        NavStale = "nav_stale",
        BadMission = "bad_mission",
        Commands = "commands",
        Aborts = "aborts",
        SafetyActions = "safety_actions",
        BadCommand = "bad_command",
        ManualTimeout = "manual_timeout",
    }
}

/// What control takes besides navigation. Taken by value, never boxed (no allocation in the
/// loop): a plan's 4 KB is copied once per upload.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum ControlInput {
    Sonar(ipc_types::SonarContacts),
    VerticalSonar(ipc_types::SonarContacts),
    Mission(ipc_types::MissionPlan),
    Command(ipc_types::Command),
    /// The latched abort, while it holds.
    Abort(ipc_types::Abort),
    /// The failsafe supervisor's newest status.
    Safety(ipc_types::SafetyStatus),
}

impl ControlInput {
    pub const SONAR: usize = 0;
    pub const VERTICAL_SONAR: usize = 1;
    pub const MISSION: usize = 2;
    pub const COMMAND: usize = 3;
    pub const ABORT: usize = 4;
    pub const SAFETY: usize = 5;
}

impl SideInput for ControlInput {
    const PORTS: usize = 6;

    fn port(&self) -> usize {
        match self {
            Self::Sonar(_) => Self::SONAR,
            Self::VerticalSonar(_) => Self::VERTICAL_SONAR,
            Self::Mission(_) => Self::MISSION,
            Self::Command(_) => Self::COMMAND,
            Self::Abort(_) => Self::ABORT,
            Self::Safety(_) => Self::SAFETY,
        }
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        let mut abort = AbortLatch::new(bus)?;
        let safety = bus.subscriber(SAFETY)?;
        Ok(BusInbox::new()
            .topic(bus.subscriber(SONAR)?, Self::Sonar)
            .topic(bus.subscriber(SONAR_VERTICAL)?, Self::VerticalSonar)
            .topic(bus.subscriber(MISSION_PLAN)?, Self::Mission)
            .topic(bus.subscriber(COMMAND)?, Self::Command)
            .source(move || abort.poll().ok().flatten().copied().map(Self::Abort))
            .source(move || safety.latest().ok().flatten().map(Self::Safety)))
    }
}

impl StageConfig for ControlFile {
    fn parse(text: &str) -> Result<Self, StageError> {
        ControlFile::parse(text).map_err(Into::into)
    }
}

/// Control's own command-line options.
#[derive(Debug, Clone, clap::Args)]
pub struct ControlOptions {
    /// The operating limits: a plan or a command outside them is refused and counted.
    #[arg(long, default_value = auv_runtime::limits::DEFAULT_LIMITS_FILE)]
    pub limits: PathBuf,
}

/// What the last autopilot step was given, kept for the rehearsal of the next one.
#[derive(Clone, Copy)]
struct StepInputs {
    nav: NavState,
    command: Command,
    contacts: usize,
    vertical_contacts: usize,
    dt_s: f64,
}

/// The autopilot between the bus and its own types.
pub struct ControlStage {
    autopilot: Autopilot,
    limits: OperatingLimits,
    picture: SonarPicture,
    vertical_picture: SonarPicture,
    contacts: [SonarContact; 64],
    vertical_contacts: [SonarContact; 64],
    command: Command,
    intake: PlanIntake,
    /// The predecessor's progress, taken up when its mission is loaded.
    saved_progress: Option<MissionProgress>,
    last_nav: Option<ipc_types::NavState>,
    last_step_ns: u64,
    abort_seen: bool,
    manual_input: Option<ManualInput>,
    manual_fresh: bool,
    manual_timeout_ns: u64,
    last_step: Option<StepInputs>,
    last_output: ControlOutput,
    /// The supervisor's newest status, obeyed until the next (even if the supervisor dies).
    safety: Option<ipc_types::SafetyStatus>,
    safety_orders: SafetyOrders,
    safety_in_force: bool,
}

impl ControlStage {
    /// Control from its file (the parameters in force already in it) and the limits.
    pub fn new(
        file: &ControlFile,
        limits: OperatingLimits,
        saved_progress: Option<MissionProgress>,
    ) -> Result<Self, StageError> {
        let autopilot = file
            .autopilot()
            .map_err(|e| format!("cannot build the autopilot from the config: {e}"))?;
        info!(gains = ?file.autopilot.gains, "autopilot ready");
        Ok(Self {
            autopilot,
            limits,
            picture: file.process.sonar_picture(),
            vertical_picture: file.process.vertical_sonar_picture(),
            contacts: [SonarContact::default(); 64],
            vertical_contacts: [SonarContact::default(); 64],
            command: Command::default(), // Idle: no thrust until told.
            intake: PlanIntake::default(),
            saved_progress,
            last_nav: None,
            last_step_ns: 0,
            abort_seen: false,
            manual_input: None,
            manual_fresh: false,
            manual_timeout_ns: file.process.manual_input_timeout_ns(),
            last_step: None,
            last_output: ControlOutput::default(),
            safety: None,
            safety_orders: SafetyOrders::default(),
            safety_in_force: false,
        })
    }

    pub fn autopilot(&self) -> &Autopilot {
        &self.autopilot
    }

    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        &mut self.autopilot
    }

    /// The last step's output, as the autopilot gave it.
    pub fn output(&self) -> &ControlOutput {
        &self.last_output
    }

    /// The horizontal and the vertical sonar's contacts given to the last step.
    pub fn contacts(&self) -> (&[SonarContact], &[SonarContact]) {
        let step = self.last_step.unwrap_or(StepInputs {
            nav: NavState::default(),
            command: Command::default(),
            contacts: 0,
            vertical_contacts: 0,
            dt_s: 0.0,
        });
        (
            &self.contacts[..step.contacts],
            &self.vertical_contacts[..step.vertical_contacts],
        )
    }

    fn take_mission(&mut self, cx: &mut StageCycle<'_, Self>, plan: &ipc_types::MissionPlan) {
        let decision = self.intake.decide(plan);
        if !decision.taken() {
            return;
        }
        if decision == PlanDecision::Rewritten {
            warn!(
                mission = plan.mission_id,
                "a new plan under the id of the one held: taken"
            );
        }
        let checked = self
            .limits
            .check_plan(plan)
            .map_err(|e| e.to_string())
            .and_then(|()| mission_from_bus(plan).map_err(|e| e.to_string()));
        match checked {
            Ok(mission) => {
                self.intake.hold(plan);
                info!(
                    mission = plan.mission_id,
                    waypoints = mission.len(),
                    "mission loaded"
                );
                self.autopilot.set_mission(mission);
                if let Some(saved) = self.saved_progress.take() {
                    if self.autopilot.resume_progress(&saved, plan.mission_id) {
                        info!(waypoint = saved.waypoint_index, "mission progress taken up");
                        cx.count(ControlCounter::Resumed);
                    } else {
                        info!(
                            saved = saved.mission_id,
                            "another mission: starting it at its first waypoint"
                        );
                    }
                }
            }
            Err(e) => {
                warn!(mission = plan.mission_id, error = %e, "mission refused");
                cx.count(ControlCounter::BadMission);
            }
        }
    }

    fn take_command(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        received: &ipc_types::Command,
        nav: &NavState,
    ) {
        cx.count(ControlCounter::Commands);
        match received.kind {
            CommandKind::SetMode => {
                let hold = [
                    (
                        received.depth_m,
                        self.limits.check_depth_m(received.depth_m),
                    ),
                    (
                        received.speed_mps,
                        self.limits.check_speed_mps(received.speed_mps),
                    ),
                ];
                // NaN: keep the current one; anything else must lie within the limits.
                match hold
                    .iter()
                    .find_map(|(v, r)| (!v.is_nan()).then_some(*r)?.err())
                {
                    Some(error) => {
                        warn!(issuer = %received.issuer, %error, "mode command refused");
                        cx.count(ControlCounter::BadCommand);
                    }
                    None => self.command = command_from_bus(received, nav),
                }
            }
            CommandKind::ManualInput => self.manual_input = Some(ManualInput::from_bus(received)),
            CommandKind::ResumeMission => self.command.mode = Mode::Mission,
            CommandKind::SetWaypoint => {
                if self.autopilot.set_current_waypoint(received.arg as usize) {
                    info!(waypoint = received.arg, "current waypoint set");
                } else {
                    warn!(
                        waypoint = received.arg,
                        "no such waypoint in the mission: ignored"
                    );
                    cx.count(ControlCounter::BadMission);
                }
            }
            CommandKind::PauseMission => {
                self.command = Command {
                    mode: Mode::HeadingHold,
                    heading_rad: Some(nav.euler_rad[2]),
                    depth_m: Some(nav.position_ned_m[2]),
                    speed_mps: 0.0,
                    ..Command::default()
                }
            }
            _ => {}
        }
    }
}

impl Stage for ControlStage {
    const NAME: &'static str = "auv-control";
    const ABOUT: &'static str = "Guidance and control of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/control.toml";
    const PARAMS_OWNER: &'static str = "control";
    const SOURCE: u16 = source::CONTROL;
    const STATE_NAME: Option<&'static str> = Some(crate::progress::STATE_NAME);
    const WAKE: Wake<ipc_types::NavState> = Wake::Sample(NAV_STATE);
    const OUTPUT: Topic<Setpoint> = SETPOINT;

    type Config = ControlFile;
    type Params = AutopilotConfig;
    type Counters = ControlCounter;
    type Trigger = ipc_types::NavState;
    type Side = ControlInput;
    type SideOut = NoSideOutput;
    type Output = Setpoint;
    type Checkpoint = MissionProgress;
    type Options = ControlOptions;

    fn params(file: &ControlFile) -> AutopilotConfig {
        file.autopilot
    }

    fn resume_max_age_ns(file: &ControlFile) -> u64 {
        file.process.resume_max_age_ns()
    }

    fn deadline_ns(file: &ControlFile) -> u64 {
        file.process.nav_deadline_ns()
    }

    fn build(
        mut file: ControlFile,
        params: &AutopilotConfig,
        options: &ControlOptions,
        resume: Option<(u64, MissionProgress)>,
    ) -> Result<Self, StageError> {
        let limits = auv_runtime::limits::load(&options.limits)?;
        file.autopilot = *params;
        let saved = resume.map(|(_, saved)| saved);
        if let Some(saved) = &saved {
            info!(
                mission = saved.mission_id,
                waypoint = saved.waypoint_index,
                "the predecessor's mission progress: going on from it once the mission is loaded"
            );
        }
        Self::new(&file, limits, saved)
    }

    fn retune(&mut self, params: &AutopilotConfig) -> Result<(), String> {
        self.autopilot.retune(*params).map_err(|e| e.to_string())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        input: Input<'_, ipc_types::NavState>,
    ) -> Option<Setpoint> {
        let now = cx.now_ns;
        let nav_sample = match input {
            Input::Sample(nav) => {
                self.last_nav = Some(*nav);
                *nav
            }
            Input::Timeout { .. } | Input::Tick => {
                cx.count(ControlCounter::NavStale);
                self.last_nav.unwrap_or_default()
            }
        };
        let age_s = nav_age_s(nav_sample.header.stamp_ns, now);
        let nav: NavState = nav_from_bus(&nav_sample, age_s);

        if let Some(ControlInput::Abort(latched)) = cx.take(ControlInput::ABORT) {
            if !self.abort_seen {
                warn!(issuer = %latched.issuer, reason = %latched.reason, "abort latched: surfacing");
                cx.count(ControlCounter::Aborts);
                self.abort_seen = true;
            }
            self.autopilot.abort();
        }
        while let Some(ControlInput::Mission(plan)) = cx.take(ControlInput::MISSION) {
            self.take_mission(cx, &plan);
        }
        let mission_id = self.intake.held_id();
        while let Some(ControlInput::Command(received)) = cx.take(ControlInput::COMMAND) {
            self.take_command(cx, &received, &nav);
        }
        while let Some(ControlInput::Sonar(ping)) = cx.take(ControlInput::SONAR) {
            self.picture.add_ping(&ping, &nav, now);
        }
        let n = self.picture.relative_to(&nav, &mut self.contacts);
        while let Some(ControlInput::VerticalSonar(ping)) = cx.take(ControlInput::VERTICAL_SONAR) {
            self.vertical_picture.add_ping(&ping, &nav, now);
        }
        let n_vertical = self
            .vertical_picture
            .relative_to(&nav, &mut self.vertical_contacts);

        let dt_s = if self.last_step_ns == 0 {
            0.01
        } else {
            (now - self.last_step_ns) as f64 * 1e-9
        };
        self.last_step_ns = now;
        self.command.manual = manual_command(self.manual_input, now, self.manual_timeout_ns);
        let fresh = self
            .manual_input
            .is_some_and(|i| ipc_types::is_fresh(i.stamp_ns, now, self.manual_timeout_ns));
        if self.command.mode == Mode::Manual && self.manual_fresh && !fresh {
            warn!("manual input timed out: no thrust, rudder centred, mass aft");
            cx.count(ControlCounter::ManualTimeout);
        }
        self.manual_fresh = fresh;
        if let Some(ControlInput::Safety(status)) = cx.take(ControlInput::SAFETY) {
            self.safety = Some(status);
        }
        let safety_command = match self.safety {
            Some(status) => self.safety_orders.command(&status, &nav),
            None => None,
        };
        if safety_command.is_some() != self.safety_in_force {
            self.safety_in_force = safety_command.is_some();
            match self.safety {
                Some(status) if self.safety_in_force => {
                    warn!(action = status.action.name(), reason = %status.reason, "the supervisor takes control");
                    cx.count(ControlCounter::SafetyActions);
                }
                _ => info!("the supervisor gives control back"),
            }
        }
        let step = StepInputs {
            nav,
            command: safety_command.unwrap_or(self.command),
            contacts: n,
            vertical_contacts: n_vertical,
            dt_s: dt_s.min(0.2),
        };
        let output = self.autopilot.step(&StepInput {
            nav: &nav,
            contacts: &self.contacts[..n],
            vertical_contacts: &self.vertical_contacts[..n_vertical],
            command: &step.command,
            dt_s: step.dt_s,
        });
        self.last_step = Some(step);
        self.last_output = output;
        let mut setpoint = setpoint_to_bus(&output);
        setpoint.mission_id = mission_id.unwrap_or(0);
        if self.safety_in_force {
            setpoint.flags |= ipc_types::setpoint_flags::SAFETY;
        }
        setpoint.header = Header {
            stamp_ns: now,
            origin_ns: if nav_sample.header.origin_ns != 0 {
                nav_sample.header.origin_ns
            } else {
                now
            },
            source: source::CONTROL,
            status: if output.nav_fault {
                status::STALE_INPUT
            } else {
                status::VALID
            },
            ..Header::default()
        };
        Some(setpoint)
    }

    /// The last step again on a copy of the autopilot, with the same navigation, contacts and
    /// command.
    fn rehearse(&mut self) {
        if let Some(step) = self.last_step {
            let mut scratch = self.autopilot;
            let output = scratch.step(&StepInput {
                nav: &step.nav,
                contacts: &self.contacts[..step.contacts],
                vertical_contacts: &self.vertical_contacts[..step.vertical_contacts],
                command: &step.command,
                dt_s: step.dt_s,
            });
            std::hint::black_box(setpoint_to_bus(&output));
        }
    }

    fn checkpoint(&self, now_ns: u64) -> Option<(u64, MissionProgress)> {
        let id = self.intake.held_id()?;
        Some((now_ns, self.autopilot.progress(id)))
    }
}
