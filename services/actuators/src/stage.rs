//! The rudder (Dynamixel RX-28, protocol 1.0) and thruster (auvbus) links as a [`Stage`]: a
//! cycle on every `control/setpoint`; when the setpoint is older than its time-out it commands
//! thrust 0 and rudder 0 by itself. Returns `actuator/state` with the end-to-end latency of
//! each command (written − the setpoint's `origin_ns`). A clean exit leaves thrust 0 and the
//! rudder centred rather than the last command, which the devices would hold.

use crate::{ActuatorsConfig, CommandSource, Commanded, command_for};
use auv_runtime::params::NoParams;
use auv_runtime::stage::{
    BusInbox, NoSideOutput, SideInput, Stage, StageConfig, StageCycle, StageError, Wake,
};
use auv_runtime::{Bus, BusError, Input, OverrideLatch};
use auv_serial::SerialLink;
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ThrusterCommand};
use auv_wire::dynamixel::{self, Instruction, InstructionPacket, Params, StatusDecoder};
use auv_wire::{Decoded, Decoder, DecoderExt};
use ipc_types::topics::{ACTUATORS, SETPOINT, Topic};
use ipc_types::{ActuatorState, Header, ServiceState, Setpoint, source, status};
use tracing::{info, warn};

auv_runtime::counters! {
    /// The actuators' health counters.
    pub enum ActuatorCounter {
        SetpointStale = "setpoint_stale",
        Rejected = "rejected",
        NanRefused = "nan_refused",
        Overridden = "overridden",
        RudderLost = "rudder_lost",
        ThrusterLost = "thruster_lost",
    }
}

/// What the actuators take besides the setpoint: whether the supervisor's override is latched
/// (polled every cycle; the latch holds even if the supervisor dies).
#[derive(Debug, Clone, Copy)]
pub enum ActuatorInput {
    Override(bool),
}

impl SideInput for ActuatorInput {
    const PORTS: usize = 1;

    fn port(&self) -> usize {
        0
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        let mut latch = OverrideLatch::new(bus)?;
        Ok(BusInbox::new().source(move || latch.holds().map(Self::Override)))
    }
}

impl StageConfig for ActuatorsConfig {
    fn parse(text: &str) -> Result<Self, StageError> {
        ActuatorsConfig::parse(text).map_err(Into::into)
    }
}

/// The actuators' own command-line options: the ports, over the config's.
#[derive(Debug, Clone, clap::Args)]
pub struct ActuatorOptions {
    #[arg(long)]
    pub rudder_port: Option<String>,
    #[arg(long)]
    pub thruster_port: Option<String>,
}

/// The rudder's frames of a cycle: its goal position, then a read of its present position.
fn encode_rudder_commands(out: &mut Vec<u8>, id: u8, goal_position: u16) {
    dynamixel::encode_goal_position(out, id, goal_position);
    let _ = dynamixel::encode_instruction(
        out,
        &InstructionPacket {
            id,
            instruction: Instruction::Read {
                address: dynamixel::PRESENT_POSITION,
                length: 2,
            },
        },
    );
}

/// The thruster's frame of a cycle.
fn encode_thrust_command(out: &mut Vec<u8>, thrust_n: f64, seq: u16) {
    auvbus::encode(
        out,
        &Message::ThrusterCommand(ThrusterCommand {
            thrust_n: thrust_n as f32,
            seq,
        }),
    );
}

/// The two links and what they last said.
pub struct ActuatorsStage {
    config: ActuatorsConfig,
    rudder: SerialLink,
    thruster: SerialLink,
    rudder_decoder: StatusDecoder,
    thruster_decoder: AuvbusDecoder,
    buffer: [u8; 512],
    out: Vec<u8>,
    rehearsal_out: Vec<u8>,
    measured_rudder_rad: f64,
    measured_thrust_n: f64,
    rpm: f64,
    seq: u16,
    was_stale: bool,
    refused_logged: u32,
    last_setpoint: Option<Setpoint>,
    overridden: bool,
}

impl ActuatorsStage {
    /// The links of `config` (its ports set and checked), not yet open.
    pub fn new(config: ActuatorsConfig) -> Result<Self, StageError> {
        for (section, port) in [
            ("rudder_port", &config.rudder_port),
            ("thruster_port", &config.thruster_port),
        ] {
            if port.path.is_empty() {
                return Err(format!(
                    "section [{section}], field `path`: no serial port (use --{})",
                    section.replace('_', "-")
                )
                .into());
            }
        }
        config.validate(true)?;
        Ok(Self {
            rudder: SerialLink::new(config.rudder_port.clone()),
            thruster: SerialLink::new(config.thruster_port.clone()),
            config,
            rudder_decoder: StatusDecoder::new(),
            thruster_decoder: AuvbusDecoder::new(),
            buffer: [0; 512],
            out: Vec::with_capacity(64),
            rehearsal_out: Vec::with_capacity(64),
            measured_rudder_rad: f64::NAN,
            measured_thrust_n: f64::NAN,
            rpm: f64::NAN,
            seq: 0,
            was_stale: false,
            refused_logged: 0,
            last_setpoint: None,
            overridden: false,
        })
    }

    /// (Re)opens a closed link; the rudder's torque is switched on at each open.
    fn open_links(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        let id = self.config.rudder_id;
        if !self.rudder.is_open() && self.rudder.try_open(now) {
            if self.rudder.opens > 1 {
                cx.count(ActuatorCounter::RudderLost);
            }
            self.rudder_decoder.reset();
            self.out.clear();
            let torque = Params::new(&[1]).unwrap_or_default();
            let _ = dynamixel::encode_instruction(
                &mut self.out,
                &InstructionPacket {
                    id,
                    instruction: Instruction::Write {
                        address: dynamixel::TORQUE_ENABLE,
                        data: torque,
                    },
                },
            );
            self.rudder.write(&self.out, now);
        }
        if !self.thruster.is_open() && self.thruster.try_open(now) {
            if self.thruster.opens > 1 {
                cx.count(ActuatorCounter::ThrusterLost);
            }
            self.thruster_decoder.reset();
        }
    }

    /// What the devices said since the last cycle.
    fn read_links(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        let id = self.config.rudder_id;
        let (rudder, decoder) = (&mut self.rudder, &mut self.rudder_decoder);
        rudder.read_available(&mut self.buffer, now, |bytes| {
            decoder.feed(bytes, |d| match d {
                Decoded::Frame(p) if p.id == id => {
                    if let Some(position) = p.u16_at(0)
                        && p.params.as_slice().len() == 2
                    {
                        self.measured_rudder_rad = self.config.rudder.rudder_rad(position);
                    }
                }
                Decoded::Frame(_) => {}
                Decoded::Rejected(_) => cx.count(ActuatorCounter::Rejected),
            })
        });
        let (thruster, decoder) = (&mut self.thruster, &mut self.thruster_decoder);
        thruster.read_available(&mut self.buffer, now, |bytes| {
            decoder.feed(bytes, |d| match d {
                Decoded::Frame(Message::ThrusterStatus(s)) => {
                    self.measured_thrust_n = s.thrust_n as f64;
                    self.rpm = s.rpm as f64;
                }
                Decoded::Frame(_) => {}
                Decoded::Rejected(_) => cx.count(ActuatorCounter::Rejected),
            })
        });
    }
}

impl Stage for ActuatorsStage {
    const NAME: &'static str = "auv-actuators";
    const ABOUT: &'static str = "Rudder and thruster links of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/actuators.toml";
    const PARAMS_OWNER: &'static str = "actuators";
    const SOURCE: u16 = source::ACTUATORS;
    const WAKE: Wake<Setpoint> = Wake::Sample(SETPOINT);
    const OUTPUT: Topic<ActuatorState> = ACTUATORS;

    type Config = ActuatorsConfig;
    type Params = NoParams;
    type Counters = ActuatorCounter;
    type Trigger = Setpoint;
    type Side = ActuatorInput;
    type SideOut = NoSideOutput;
    type Output = ActuatorState;
    type Checkpoint = ();
    type Options = ActuatorOptions;

    fn params(_config: &ActuatorsConfig) -> NoParams {
        NoParams
    }

    fn deadline_ns(config: &ActuatorsConfig) -> u64 {
        config.setpoint_timeout_ns()
    }

    fn build(
        mut config: ActuatorsConfig,
        _params: &NoParams,
        options: &ActuatorOptions,
        _resume: Option<(u64, ())>,
    ) -> Result<Self, StageError> {
        if let Some(path) = &options.rudder_port {
            config.rudder_port.path = path.clone();
        }
        if let Some(path) = &options.thruster_port {
            config.thruster_port.path = path.clone();
        }
        Self::new(config)
    }

    fn retune(&mut self, _params: &NoParams) -> Result<(), String> {
        Ok(())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        input: Input<'_, Setpoint>,
    ) -> Option<ActuatorState> {
        let now = cx.now_ns;
        let setpoint = match input {
            Input::Sample(s) => {
                self.last_setpoint = Some(*s);
                Some(s)
            }
            _ => None,
        };
        if let Some(ActuatorInput::Override(latched)) = cx.take(0)
            && latched != self.overridden
        {
            if latched {
                cx.count(ActuatorCounter::Overridden);
                warn!("the supervisor's override: thrust 0, rudder 0 whatever control asks");
            } else {
                info!("override cleared");
            }
            self.overridden = latched;
        }
        let deadline_ns = self.config.setpoint_timeout_ns();
        let commanded = if self.overridden {
            Commanded {
                origin_ns: setpoint.map_or(0, |s| s.header.origin_ns),
                ..Commanded::safe(CommandSource::Overridden)
            }
        } else {
            command_for(
                setpoint,
                now,
                deadline_ns,
                &self.config.rudder,
                &self.config.thrust,
            )
        };
        if commanded.source == CommandSource::Refused {
            cx.count(ActuatorCounter::NanRefused);
            if self.refused_logged < 5 {
                self.refused_logged += 1;
                warn!("setpoint with a non-finite command refused: thrust 0, rudder 0");
            }
        }
        let stale = commanded.source == CommandSource::Stale;
        if stale != self.was_stale {
            if stale {
                cx.count(ActuatorCounter::SetpointStale);
                warn!("setpoint stale: thrust 0, rudder 0");
            } else {
                info!("setpoint back");
            }
            self.was_stale = stale;
        }
        self.open_links(cx);
        // Commands: rudder goal, then a read of the present position; thrust.
        let id = self.config.rudder_id;
        self.out.clear();
        encode_rudder_commands(
            &mut self.out,
            id,
            self.config.rudder.goal_position(commanded.rudder_rad),
        );
        self.rudder.write(&self.out, now);
        self.seq = self.seq.wrapping_add(1);
        self.out.clear();
        encode_thrust_command(&mut self.out, commanded.thrust_n, self.seq);
        self.thruster.write(&self.out, now);
        let written = (cx.clock)();
        let origin_ns = commanded.origin_ns;
        let e2e_latency_ns = if origin_ns > 0 {
            written.saturating_sub(origin_ns)
        } else {
            0
        };
        // What the devices said, after the commands are out: the command does not depend on
        // it, and the answer to this cycle's position read comes back after it anyway.
        self.read_links(cx);
        let links_up = self.rudder.is_open() && self.thruster.is_open();
        let state = match (links_up, stale) {
            (true, false) if !self.overridden => ServiceState::Ready,
            (true, true) if cx.status.state() == ServiceState::Starting => ServiceState::Ready,
            _ => ServiceState::Degraded,
        };
        cx.status.set_state(state);
        Some(ActuatorState {
            header: Header {
                stamp_ns: written,
                origin_ns: if origin_ns > 0 { origin_ns } else { written },
                source: source::ACTUATORS,
                status: if links_up {
                    status::VALID
                } else {
                    status::DEGRADED
                },
                ..Header::default()
            },
            rudder_rad: self.measured_rudder_rad,
            rudder_cmd_rad: commanded.rudder_rad,
            thrust_n: self.measured_thrust_n,
            thrust_cmd_n: commanded.thrust_n,
            propeller_rpm: self.rpm,
            setpoint_timed_out: stale,
            overridden: self.overridden,
            reserved: [0; 6],
            e2e_latency_ns,
        })
    }

    /// The last setpoint's commands worked out and encoded again into a scratch buffer;
    /// nothing is written.
    fn rehearse(&mut self) {
        if let Some(setpoint) = self.last_setpoint {
            let commanded = command_for(
                Some(&setpoint),
                setpoint.header.stamp_ns,
                self.config.setpoint_timeout_ns(),
                &self.config.rudder,
                &self.config.thrust,
            );
            self.rehearsal_out.clear();
            encode_rudder_commands(
                &mut self.rehearsal_out,
                self.config.rudder_id,
                self.config.rudder.goal_position(commanded.rudder_rad),
            );
            encode_thrust_command(&mut self.rehearsal_out, commanded.thrust_n, 0);
            std::hint::black_box(&self.rehearsal_out);
        }
    }

    fn finish(&mut self, now_ns: u64) {
        self.out.clear();
        dynamixel::encode_goal_position(
            &mut self.out,
            self.config.rudder_id,
            self.config.rudder.goal_position(0.0),
        );
        self.rudder.write(&self.out, now_ns);
        self.out.clear();
        auvbus::encode(
            &mut self.out,
            &Message::ThrusterCommand(ThrusterCommand {
                thrust_n: 0.0,
                seq: self.seq.wrapping_add(1),
            }),
        );
        self.thruster.write(&self.out, now_ns);
        info!("stopped: thrust 0, rudder centred");
    }
}
