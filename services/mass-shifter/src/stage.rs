//! The mass-shifter servo as a periodic [`Stage`]: a 500 Hz cycle over the motor board,
//! encoder position in, motor force out; returns `actuator/mass`. The target is the latest
//! `control/setpoint`; when that is older than its time-out the servo drives the mass to the
//! aft safe position (nose up, the vehicle surfaces) by itself, with no help from anyone.
//!
//! The board is a [`Board`]: the process talks to it over its serial link ([`SerialBoard`],
//! auvbus); the scenario runner gives the same stage the simulated plant's mass.

use crate::law::{MassControllerKind, MassShifterServo};
use crate::{Config, MassTarget, Phase, Servo, gravity_pitch_rad, ms_to_ns, setpoint_target};
use auv_runtime::params::NoParams;
use auv_runtime::stage::{
    BusInbox, NoSideOutput, SideInput, Stage, StageConfig, StageCycle, StageError, Wake,
};
use auv_runtime::{Bus, BusError, Input, OverrideLatch};
use auv_serial::SerialLink;
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ShifterCommand, ShifterStatus};
use auv_wire::{Decoded, Decoder, DecoderExt};
use ipc_types::topics::{MASS_SHIFTER, NAV_STATE, SETPOINT, Topic};
use ipc_types::{Header, MassController, MassShifterState, ServiceState, Tick, source, status};
use tracing::{info, warn};

auv_runtime::counters! {
    /// The servo's health counters.
    pub enum ServoCounter {
        Reopened = "reopened",
        Rejected = "rejected",
        SetpointStale = "setpoint_stale",
        MassSetpointRefused = "mass_setpoint_refused",
        BoardSilent = "board_silent",
        Overridden = "overridden",
    }
}

/// What the servo reads each cycle: the newest setpoint and navigation state. Taken by value,
/// never boxed: no allocation in the loop.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum ServoInput {
    Setpoint(ipc_types::Setpoint),
    Nav(ipc_types::NavState),
    /// Whether the supervisor's `safety/override` is latched.
    Override(bool),
}

impl ServoInput {
    pub const SETPOINT: usize = 0;
    pub const NAV: usize = 1;
    pub const OVERRIDE: usize = 2;
}

impl SideInput for ServoInput {
    const PORTS: usize = 3;

    fn port(&self) -> usize {
        match self {
            Self::Setpoint(_) => Self::SETPOINT,
            Self::Nav(_) => Self::NAV,
            Self::Override(_) => Self::OVERRIDE,
        }
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        let setpoints = bus.subscriber(SETPOINT)?;
        let navs = bus.subscriber(NAV_STATE)?;
        let mut latch = OverrideLatch::new(bus)?;
        Ok(BusInbox::new()
            .source(move || setpoints.latest().ok().flatten().map(Self::Setpoint))
            .source(move || navs.latest().ok().flatten().map(Self::Nav))
            .source(move || latch.holds().map(Self::Override)))
    }
}

impl StageConfig for Config {
    fn parse(text: &str) -> Result<Self, StageError> {
        Config::parse(text).map_err(Into::into)
    }
}

/// The servo's own command-line options: the motor board's port, over the config's.
#[derive(Debug, Clone, clap::Args)]
pub struct ServoOptions {
    /// The motor board's serial port (overrides the config).
    #[arg(long)]
    pub port: Option<String>,
    #[arg(long)]
    pub baud: Option<u32>,
}

/// The motor board the servo drives: its statuses in, its commands out.
pub trait Board: Sized + 'static {
    /// Whether the config must name a serial port.
    const NEEDS_PORT: bool;
    /// The board of `config` (its port set), not yet open.
    fn from_config(config: &Config) -> Result<Self, StageError>;
    /// Opens the link if it is closed: `Some(reopened)` when it opened in this call (`true`
    /// when it had been open before).
    fn open(&mut self, now_ns: u64) -> Option<bool>;
    /// What the board said since the last cycle: each status, and each frame refused.
    fn read(
        &mut self,
        now_ns: u64,
        on_status: impl FnMut(ShifterStatus),
        on_rejected: impl FnMut(),
    );
    fn send(&mut self, command: &ShifterCommand, now_ns: u64);
}

/// The motor board on its serial link, speaking auvbus.
pub struct SerialBoard {
    link: SerialLink,
    decoder: AuvbusDecoder,
    buffer: [u8; 512],
    out: Vec<u8>,
}

impl Board for SerialBoard {
    const NEEDS_PORT: bool = true;

    fn from_config(config: &Config) -> Result<Self, StageError> {
        if config.port.path.is_empty() {
            return Err("section [port], field `path`: no serial port (use --port PATH)".into());
        }
        Ok(Self {
            link: SerialLink::new(config.port.clone()),
            decoder: AuvbusDecoder::new(),
            buffer: [0; 512],
            out: Vec::with_capacity(64),
        })
    }

    fn open(&mut self, now_ns: u64) -> Option<bool> {
        if self.link.is_open() || !self.link.try_open(now_ns) {
            return None;
        }
        self.decoder.reset();
        Some(self.link.opens > 1)
    }

    fn read(
        &mut self,
        now_ns: u64,
        mut on_status: impl FnMut(ShifterStatus),
        mut on_rejected: impl FnMut(),
    ) {
        let decoder = &mut self.decoder;
        self.link.read_available(&mut self.buffer, now_ns, |bytes| {
            decoder.feed(bytes, |decoded| match decoded {
                Decoded::Frame(Message::ShifterStatus(s)) => on_status(s),
                Decoded::Frame(_) => {}
                Decoded::Rejected(_) => on_rejected(),
            })
        });
    }

    fn send(&mut self, command: &ShifterCommand, now_ns: u64) {
        self.out.clear();
        auvbus::encode(&mut self.out, &Message::ShifterCommand(*command));
        self.link.write(&self.out, now_ns);
    }
}

/// The servo and its board.
pub struct MassShifterStage<B: Board = SerialBoard> {
    servo: Servo,
    controller: MassController,
    stroke_limit_m: f64,
    board: B,
    last_status: Option<ShifterStatus>,
    setpoint: Option<ipc_types::Setpoint>,
    pitch_rad: f64,
    nav_stamp_ns: u64,
    seq: u16,
    was_stale: bool,
    was_phase: Phase,
    refused_logged: u32,
    setpoint_timeout_ns: u64,
    nav_timeout_ns: u64,
    overridden: bool,
}

impl<B: Board> MassShifterStage<B> {
    /// The servo of `config` (its port set and checked), the board not yet open.
    pub fn new(config: Config) -> Result<Self, StageError> {
        let board = B::from_config(&config)?;
        config.validate(B::NEEDS_PORT)?;
        let controller = match config.servo.controller {
            MassControllerKind::SlidingMode => MassController::SlidingMode,
            MassControllerKind::Pid => MassController::Pid,
        };
        let law = MassShifterServo::new(config.servo).map_err(|e| format!("servo config: {e}"))?;
        Ok(Self {
            stroke_limit_m: law.config().stroke_limit_m,
            servo: Servo::new(law, ms_to_ns(config.status_timeout_ms)),
            controller,
            board,
            last_status: None,
            setpoint: None,
            pitch_rad: 0.0,
            nav_stamp_ns: 0,
            seq: 0,
            was_stale: false,
            was_phase: Phase::WaitingForBoard,
            refused_logged: 0,
            setpoint_timeout_ns: ms_to_ns(config.setpoint_timeout_ms),
            nav_timeout_ns: ms_to_ns(config.nav_timeout_ms),
            overridden: false,
        })
    }

    /// The board, for the scenario runner's plant.
    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }

    /// What the board said since the last cycle.
    fn read_board(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        let (servo, last_status) = (&mut self.servo, &mut self.last_status);
        let mut rejected = 0;
        self.board.read(
            now,
            |s| {
                servo.on_status(&s, now);
                *last_status = Some(s);
            },
            || rejected += 1,
        );
        for _ in 0..rejected {
            cx.count(ServoCounter::Rejected);
        }
    }
}

impl<B: Board> Stage for MassShifterStage<B> {
    const NAME: &'static str = "auv-mass-shifter";
    const ABOUT: &'static str = "Mass-shifter servo of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/mass-shifter.toml";
    const PARAMS_OWNER: &'static str = "mass-shifter";
    const SOURCE: u16 = source::MASS_SHIFTER;
    const MANUAL_READINESS: bool = true;
    const WAKE: Wake<Tick> = Wake::Periodic;
    const OUTPUT: Topic<MassShifterState> = MASS_SHIFTER;

    type Config = Config;
    type Params = NoParams;
    type Counters = ServoCounter;
    type Trigger = Tick;
    type Side = ServoInput;
    type SideOut = NoSideOutput;
    type Output = MassShifterState;
    type Checkpoint = ();
    type Options = ServoOptions;

    fn params(_config: &Config) -> NoParams {
        NoParams
    }

    fn deadline_ns(_config: &Config) -> u64 {
        2_000_000
    }

    fn period_ns(_config: &Config) -> u64 {
        2_000_000
    }

    fn build(
        mut config: Config,
        _params: &NoParams,
        options: &ServoOptions,
        _resume: Option<(u64, ())>,
    ) -> Result<Self, StageError> {
        if let Some(port) = &options.port {
            config.port.path = port.clone();
        }
        if let Some(baud) = options.baud {
            config.port.baud = baud;
        }
        Self::new(config)
    }

    fn retune(&mut self, _params: &NoParams) -> Result<(), String> {
        Ok(())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        _input: Input<'_, Tick>,
    ) -> Option<MassShifterState> {
        let now = cx.now_ns;
        if let Some(reopened) = self.board.open(now) {
            if reopened {
                cx.count(ServoCounter::Reopened);
            }
            self.servo.link_opened();
            self.last_status = None;
        }
        self.read_board(cx);
        if let Some(ServoInput::Setpoint(latest)) = cx.take(ServoInput::SETPOINT) {
            self.setpoint = Some(latest);
        }
        if let Some(ServoInput::Nav(nav)) = cx.take(ServoInput::NAV)
            && nav.header.has(status::VALID)
        {
            self.pitch_rad = nav.euler_rad[1];
            self.nav_stamp_ns = nav.header.stamp_ns;
        }
        self.pitch_rad =
            gravity_pitch_rad(self.pitch_rad, self.nav_stamp_ns, now, self.nav_timeout_ns);
        if let Some(ServoInput::Override(latched)) = cx.take(ServoInput::OVERRIDE)
            && latched != self.overridden
        {
            if latched {
                cx.count(ServoCounter::Overridden);
                warn!(
                    "the supervisor's override: mass to the safe (aft) position whatever control asks"
                );
            } else {
                info!("override cleared");
            }
            self.overridden = latched;
        }
        let decided = if self.overridden {
            MassTarget::Overridden
        } else {
            setpoint_target(
                self.setpoint.as_ref(),
                now,
                self.setpoint_timeout_ns,
                self.servo.servo(),
            )
        };
        if decided == MassTarget::Refused {
            cx.count(ServoCounter::MassSetpointRefused);
            if self.refused_logged < 5 {
                self.refused_logged += 1;
                warn!(
                    mass_position_m = self.setpoint.map_or(f64::NAN, |s| s.mass_position_m),
                    stroke_limit_m = self.stroke_limit_m,
                    "mass setpoint NaN, infinite or beyond the stroke: refused, mass to the safe (aft) position"
                );
            }
        }
        let target = decided.position_m();
        let stale = decided == MassTarget::Stale;
        let refused = decided == MassTarget::Refused;
        if stale && !self.was_stale {
            cx.count(ServoCounter::SetpointStale);
            warn!("setpoint stale: driving the mass to the safe position");
        } else if !stale && self.was_stale {
            info!("setpoint back");
        }
        self.was_stale = stale;

        let order = self.servo.order(
            now,
            self.last_status.as_ref(),
            target,
            self.pitch_rad,
            cx.period_ns as f64 * 1e-9,
        );
        if self.servo.phase() != self.was_phase {
            info!(from = ?self.was_phase, to = ?self.servo.phase(), "board");
            if self.servo.phase() == Phase::WaitingForBoard {
                cx.count(ServoCounter::BoardSilent);
            }
            self.was_phase = self.servo.phase();
        }
        self.seq = self.seq.wrapping_add(1);
        let command = ShifterCommand {
            mode: order.mode,
            force_n: order.force_n as f32,
            seq: self.seq,
        };
        self.board.send(&command, now);

        let state = match self.servo.phase() {
            Phase::Running if stale || refused || self.overridden => ServiceState::Degraded,
            Phase::Running => ServiceState::Ready,
            _ if cx.status.state() == ServiceState::Starting => ServiceState::Starting,
            _ => ServiceState::Degraded,
        };
        cx.status.set_state(state);
        let measured = self.last_status.unwrap_or(ShifterStatus {
            position_m: f32::NAN,
            velocity_mps: f32::NAN,
            current_a: 0.0,
            flags: 0,
            seq: 0,
        });
        Some(MassShifterState {
            header: Header {
                stamp_ns: now,
                origin_ns: self.setpoint.map_or(now, |s| s.header.origin_ns),
                source: source::MASS_SHIFTER,
                status: if self.servo.phase() == Phase::Running {
                    status::VALID
                } else {
                    0
                },
                ..Header::default()
            },
            position_m: measured.position_m as f64,
            velocity_mps: measured.velocity_mps as f64,
            target_m: order.servo.map_or(f64::NAN, |c| c.target_m),
            motor_command: order.force_n,
            controller: self.controller,
            setpoint_timed_out: stale,
            homed: measured.flags & auvbus::shifter_flag::HOMED != 0,
            at_limit: order.servo.is_some_and(|c| c.at_limit),
            overridden: self.overridden,
        })
    }
}
