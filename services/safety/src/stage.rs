//! The supervisor as a periodic [`Stage`]: every period it takes the newest readings (the
//! depth sensor's own samples, the DVL's altitude, the hull monitor, `nav/state`, control's
//! setpoints, `launcher/status`, the latched abort, operator commands), steps the
//! [`Matrix`], and publishes `safety/status`; at override and above it latches
//! `safety/override`, which the actuators and the servo obey without control. The latched
//! action and the battery's count are the checkpoint: a restarted supervisor keeps an
//! override latched.

use crate::config::SafetyConfig;
use crate::matrix::{HullReading, Matrix, NavReading, Resume};
use auv_runtime::params::NoParams;
use auv_runtime::stage::{
    BusInbox, BusOutbox, NoOptions, SideInput, SideOutput, Stage, StageConfig, StageCycle,
    StageError, Wake,
};
use auv_runtime::state_file::StateRecord;
use auv_runtime::{AbortLatch, Bus, BusError, Input};
use ipc_types::topics::{
    COMMAND, DEPTH, DVL, HULL, NAV_STATE, SAFETY, SAFETY_OVERRIDE, SETPOINT, STACK_STATUS, Topic,
};
use ipc_types::{
    CommandKind, Header, Name32, NavMode, SafetyAction, SafetyOverride, SafetyStatus, ServiceState,
    Tick, source, status,
};
use tracing::{info, warn};

auv_runtime::counters! {
    /// The supervisor's health counters.
    pub enum SafetyCounter {
        Trips = "trips",
        Overrides = "overrides",
        Clears = "clears",
        Resumed = "resumed",
    }
}

/// What the supervisor reads. Taken by value, never boxed: no allocation in the loop.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum SafetyInput {
    Depth(ipc_types::DepthSample),
    Dvl(ipc_types::DvlSample),
    Hull(ipc_types::HullState),
    Nav(ipc_types::NavState),
    Setpoint(ipc_types::Setpoint),
    Stack(ipc_types::StackStatus),
    Abort(bool),
    Command(ipc_types::Command),
}

impl SafetyInput {
    pub const DEPTH: usize = 0;
    pub const DVL: usize = 1;
    pub const HULL: usize = 2;
    pub const NAV: usize = 3;
    pub const SETPOINT: usize = 4;
    pub const STACK: usize = 5;
    pub const ABORT: usize = 6;
    pub const COMMAND: usize = 7;
}

impl SideInput for SafetyInput {
    const PORTS: usize = 8;

    fn port(&self) -> usize {
        match self {
            Self::Depth(_) => Self::DEPTH,
            Self::Dvl(_) => Self::DVL,
            Self::Hull(_) => Self::HULL,
            Self::Nav(_) => Self::NAV,
            Self::Setpoint(_) => Self::SETPOINT,
            Self::Stack(_) => Self::STACK,
            Self::Abort(_) => Self::ABORT,
            Self::Command(_) => Self::COMMAND,
        }
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        let navs = bus.subscriber(NAV_STATE)?;
        let setpoints = bus.subscriber(SETPOINT)?;
        let stacks = bus.subscriber(STACK_STATUS)?;
        let mut abort = AbortLatch::new(bus)?;
        Ok(BusInbox::new()
            .topic(bus.subscriber(DEPTH)?, Self::Depth)
            .topic(bus.subscriber(DVL)?, Self::Dvl)
            .topic(bus.subscriber(HULL)?, Self::Hull)
            .source(move || navs.latest().ok().flatten().map(Self::Nav))
            .source(move || setpoints.latest().ok().flatten().map(Self::Setpoint))
            .source(move || stacks.latest().ok().flatten().map(Self::Stack))
            .source(move || Some(Self::Abort(abort.holds().unwrap_or(false))))
            .topic(bus.subscriber(COMMAND)?, Self::Command))
    }
}

/// What the supervisor publishes besides its status.
#[derive(Debug, Clone, Copy)]
pub enum SafetyOutput {
    Override(SafetyOverride),
}

impl SideOutput for SafetyOutput {
    fn port(&self) -> usize {
        0
    }

    fn advertise(bus: &Bus) -> Result<BusOutbox<Self>, BusError> {
        Ok(
            BusOutbox::new().latched_topic(bus.publisher(SAFETY_OVERRIDE)?, |o| match o {
                Self::Override(v) => Some(v),
            }),
        )
    }
}

impl StageConfig for SafetyConfig {
    fn parse(text: &str) -> Result<Self, StageError> {
        SafetyConfig::parse(text).map_err(Into::into)
    }
}

// SAFETY: u32 and f64 fields only, no padding (4 × 4 + 2 × 8 bytes).
unsafe impl StateRecord for Resume {
    const FORMAT: u64 = u64::from_le_bytes(*b"AUVSAF01");
}

/// The most samples of one port taken in a cycle (a burst after a stall is drained over a few
/// cycles rather than all at once).
const MAX_PER_PORT: usize = 16;

/// The supervisor between the bus and its matrix.
pub struct SafetyStage {
    matrix: Matrix,
    override_sent: Option<(bool, bool)>,
    last_action: SafetyAction,
    last_trips: u32,
    started: bool,
    resumed: bool,
}

impl SafetyStage {
    pub fn new(config: SafetyConfig, resume: Option<Resume>) -> Self {
        Self {
            matrix: Matrix::new(config, 0, resume),
            override_sent: None,
            last_action: SafetyAction::None,
            last_trips: resume.map_or(0, |r| r.trips),
            started: false,
            resumed: resume.is_some(),
        }
    }

    pub fn matrix(&self) -> &Matrix {
        &self.matrix
    }

    fn take_inputs(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        for port in 0..SafetyInput::PORTS {
            for _ in 0..MAX_PER_PORT {
                let Some(input) = cx.take(port) else { break };
                self.take(cx, now, input);
            }
        }
    }

    fn take(&mut self, cx: &mut StageCycle<'_, Self>, now_ns: u64, input: SafetyInput) {
        let m = &mut self.matrix;
        match input {
            SafetyInput::Depth(d) if d.header.has(status::VALID) => {
                m.on_depth(d.header.stamp_ns, d.depth_m)
            }
            SafetyInput::Dvl(d) if d.altitude_valid && d.header.has(status::VALID) => {
                m.on_altitude(d.header.stamp_ns, d.altitude_m)
            }
            SafetyInput::Hull(h) if h.header.has(status::VALID) => m.on_hull(HullReading {
                stamp_ns: h.header.stamp_ns,
                leak_detectors: h.leak_detectors,
                internal_pressure_pa: h.internal_pressure_pa,
                internal_temperature_c: h.internal_temperature_c,
                battery_voltage_v: h.battery_voltage_v,
                battery_current_a: h.battery_current_a,
            }),
            SafetyInput::Nav(n) => {
                let [north_m, east_m, _] = n.position_ned_m;
                m.on_nav(NavReading {
                    stamp_ns: n.header.stamp_ns,
                    valid: matches!(n.mode, NavMode::Navigating | NavMode::DeadReckoning)
                        && n.header.has(status::VALID)
                        && north_m.is_finite()
                        && east_m.is_finite(),
                    north_m,
                    east_m,
                    position_sigma_m: (n.covariance_diag[0] + n.covariance_diag[1]).sqrt(),
                })
            }
            SafetyInput::Setpoint(p) => m.on_setpoint(p.header.stamp_ns, p.mode),
            // The launcher's status as seen now: its own stamp may lag a busy bus.
            SafetyInput::Stack(s) => m.on_launcher(now_ns, s.abort_latched),
            SafetyInput::Abort(active) => m.set_abort(active),
            SafetyInput::Command(c) if c.kind == CommandKind::ClearSafety => {
                info!(issuer = %c.issuer, "cleared by an operator");
                cx.count(SafetyCounter::Clears);
                m.clear();
            }
            _ => {}
        }
    }

    /// Sends the override when it changes (and once at the start, so a restarted supervisor
    /// re-asserts a latched one).
    fn send_override(&mut self, cx: &mut StageCycle<'_, Self>, status: &SafetyStatus) {
        let wanted = (
            status.action.overrides(),
            status.action == SafetyAction::DropWeight,
        );
        if self.override_sent == Some(wanted) {
            return;
        }
        if wanted.0 && !self.override_sent.is_some_and(|(active, _)| active) {
            cx.count(SafetyCounter::Overrides);
            warn!(reason = %status.reason, "override latched: thrust 0, mass aft");
        }
        let message = SafetyOverride {
            header: Header {
                stamp_ns: cx.now_ns,
                origin_ns: cx.now_ns,
                source: source::SAFETY,
                status: status::VALID,
                ..Header::default()
            },
            active: wanted.0,
            drop_weight: wanted.1,
            reserved: [0; 6],
            issuer: Name32::new(Self::NAME),
            reason: status.reason,
        };
        if cx.publish(SafetyOutput::Override(message)) {
            self.override_sent = Some(wanted);
        }
    }
}

impl Stage for SafetyStage {
    const NAME: &'static str = "auv-safety";
    const ABOUT: &'static str = "Failsafe supervisor of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/safety.toml";
    const PARAMS_OWNER: &'static str = "safety";
    const SOURCE: u16 = source::SAFETY;
    const STATE_NAME: Option<&'static str> = Some("safety");
    const WAKE: Wake<Tick> = Wake::Periodic;
    const OUTPUT: Topic<SafetyStatus> = SAFETY;

    type Config = SafetyConfig;
    type Params = NoParams;
    type Counters = SafetyCounter;
    type Trigger = Tick;
    type Side = SafetyInput;
    type Output = SafetyStatus;
    type SideOut = SafetyOutput;
    type Checkpoint = Resume;
    type Options = NoOptions;

    fn params(_config: &SafetyConfig) -> NoParams {
        NoParams
    }

    /// A day: a latched override outlives any restart of the supervisor.
    fn resume_max_age_ns(_config: &SafetyConfig) -> u64 {
        86_400 * 1_000_000_000
    }

    fn deadline_ns(config: &SafetyConfig) -> u64 {
        config.period_ms * 1_000_000
    }

    fn period_ns(config: &SafetyConfig) -> u64 {
        config.period_ms * 1_000_000
    }

    fn build(
        config: SafetyConfig,
        _params: &NoParams,
        _options: &NoOptions,
        resume: Option<(u64, Resume)>,
    ) -> Result<Self, StageError> {
        let resume = resume.map(|(_, r)| r);
        if let Some(r) = &resume {
            info!(
                latched = r.latched,
                trips = r.trips,
                "resumed from the checkpoint"
            );
        }
        Ok(Self::new(config, resume))
    }

    fn retune(&mut self, _params: &NoParams) -> Result<(), String> {
        Ok(())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        _input: Input<'_, Tick>,
    ) -> Option<SafetyStatus> {
        if !self.started {
            // The silence rows count from the first cycle.
            self.matrix.start_at(cx.now_ns);
            if self.resumed {
                cx.count(SafetyCounter::Resumed);
            }
            self.started = true;
        }
        self.take_inputs(cx);
        let status = self.matrix.step(cx.now_ns);
        for _ in self.last_trips..status.trips {
            cx.count(SafetyCounter::Trips);
        }
        self.last_trips = status.trips;
        if status.action != self.last_action {
            warn!(
                from = self.last_action.name(),
                to = status.action.name(),
                reason = %status.reason,
                "action"
            );
            self.last_action = status.action;
            if status.action == SafetyAction::None {
                cx.status.clear_note();
            } else {
                cx.status.set_note(status.reason.as_str());
            }
        }
        self.send_override(cx, &status);
        cx.status.set_state(if status.action == SafetyAction::None {
            ServiceState::Ready
        } else {
            ServiceState::Degraded
        });
        Some(status)
    }

    fn checkpoint(&self, now_ns: u64) -> Option<(u64, Resume)> {
        Some((now_ns, self.matrix.resume_record()))
    }
}
