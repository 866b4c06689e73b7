//! `auv-actuators`: the rudder (Dynamixel RX-28, protocol 1.0) and thruster (auvbus) links.
//! Wakes on every `control/setpoint`; when the setpoint is older than its time-out it commands
//! thrust 0 and rudder 0 by itself. Publishes `actuator/state` with the end-to-end latency of
//! each command (written − the setpoint's `origin_ns`), also recorded in its loop statistics.

use anyhow::Context;
use auv_actuators::{ActuatorsConfig, CommandSource, command_for};
use auv_runtime::{CommonArgs, Input, Service, monotonic_ns};
use auv_serial::{ReadOutcome, SerialLink};
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ThrusterCommand};
use auv_wire::dynamixel::{self, Instruction, InstructionPacket, Params, StatusDecoder};
use auv_wire::{Decoded, Decoder, DecoderExt};
use clap::Parser;
use ipc_types::topics::{ACTUATORS, SETPOINT};
use ipc_types::{ActuatorState, Header, ServiceState, source, status};
use std::cell::Cell;
use std::path::PathBuf;
use tracing::{info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "Rudder and thruster links of the AUV")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[arg(long)]
    rudder_port: Option<String>,
    #[arg(long)]
    thruster_port: Option<String>,
    #[arg(long, default_value = "configs/actuators.toml")]
    config: PathBuf,
}

/// The file (absent: the defaults), checked, with the command line's ports over it.
fn load(args: &Args) -> anyhow::Result<ActuatorsConfig> {
    let mut config = match std::fs::read_to_string(&args.config) {
        Ok(text) => {
            ActuatorsConfig::parse(&text).with_context(|| format!("{}", args.config.display()))?
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => ActuatorsConfig::default(),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", args.config.display())),
    };
    if let Some(p) = &args.rudder_port {
        config.rudder_port.path = p.clone();
    }
    if let Some(p) = &args.thruster_port {
        config.thruster_port.path = p.clone();
    }
    for (section, port) in [
        ("rudder_port", &config.rudder_port),
        ("thruster_port", &config.thruster_port),
    ] {
        if port.path.is_empty() {
            anyhow::bail!(
                "{}: section [{section}], field `path`: no serial port (use --{})",
                args.config.display(),
                section.replace('_', "-")
            );
        }
    }
    config
        .validate(true)
        .with_context(|| format!("{}", args.config.display()))?;
    Ok(config)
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

auv_runtime::counters! {
    /// The actuators' health counters.
    enum ActuatorCounter {
        SetpointStale = "setpoint_stale",
        Rejected = "rejected",
        NanRefused = "nan_refused",
        RudderLost = "rudder_lost",
        ThrusterLost = "thruster_lost",
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    Service::start("auv-actuators", &args.common)?.run_main(|service| run(service, &args))
}

fn run(service: &mut Service, args: &Args) -> anyhow::Result<()> {
    let config = load(args)?;
    let bus = service.bus();
    let setpoints = bus.subscriber(SETPOINT)?;
    let mut states = bus.publisher(ACTUATORS)?;
    let counters = service.counters::<ActuatorCounter>();
    let timed_out = counters[ActuatorCounter::SetpointStale];
    let rejected = counters[ActuatorCounter::Rejected];
    let refused = counters[ActuatorCounter::NanRefused];
    let mut refused_logged = 0u32;
    let rudder_lost = counters[ActuatorCounter::RudderLost];
    let thruster_lost = counters[ActuatorCounter::ThrusterLost];

    let mut rudder = SerialLink::new(config.rudder_port.clone());
    let mut thruster = SerialLink::new(config.thruster_port.clone());
    let mut rudder_decoder = StatusDecoder::new();
    let mut thruster_decoder = AuvbusDecoder::new();
    let mut buffer = [0u8; 512];
    let mut out = Vec::with_capacity(64);
    let mut measured_rudder_rad = f64::NAN;
    let mut measured_thrust_n = f64::NAN;
    let mut rpm = f64::NAN;
    let mut seq: u16 = 0;
    let mut was_stale = false;
    let id = config.rudder_id;

    let deadline_ns = config.setpoint_timeout_ns();
    // The rehearsal on an early wake (`--prewake-us`): the last setpoint's commands worked out
    // and encoded again into a scratch buffer; nothing is written.
    let last_setpoint: Cell<Option<ipc_types::Setpoint>> = Cell::new(None);
    let mut rehearsal_out = Vec::with_capacity(64);
    let rehearse = || {
        if let Some(setpoint) = last_setpoint.get() {
            let commanded = command_for(
                Some(&setpoint),
                setpoint.header.stamp_ns,
                deadline_ns,
                &config.rudder,
                &config.thrust,
            );
            rehearsal_out.clear();
            encode_rudder_commands(
                &mut rehearsal_out,
                id,
                config.rudder.goal_position(commanded.rudder_rad),
            );
            encode_thrust_command(&mut rehearsal_out, commanded.thrust_n, 0);
            std::hint::black_box(&rehearsal_out);
        }
    };
    let body = |cycle: &mut auv_runtime::Cycle<'_>, input: Input<'_, ipc_types::Setpoint>| {
        let now = cycle.now_ns;
        let setpoint = match input {
            Input::Sample(s) => {
                last_setpoint.set(Some(*s));
                Some(s)
            }
            _ => None,
        };
        let commanded = command_for(setpoint, now, deadline_ns, &config.rudder, &config.thrust);
        if commanded.source == CommandSource::Refused {
            cycle.status.count(refused);
            if refused_logged < 5 {
                refused_logged += 1;
                warn!("setpoint with a non-finite command refused: thrust 0, rudder 0");
            }
        }
        let (rudder_cmd, thrust_cmd, origin_ns) = (
            commanded.rudder_rad,
            commanded.thrust_n,
            commanded.origin_ns,
        );
        let stale = commanded.source == CommandSource::Stale;
        if stale != was_stale {
            if stale {
                cycle.status.count(timed_out);
                warn!("setpoint stale: thrust 0, rudder 0");
            } else {
                info!("setpoint back");
            }
            was_stale = stale;
        }
        // Links: (re)open.
        if !rudder.is_open() && rudder.try_open(now) {
            if rudder.opens > 1 {
                cycle.status.count(rudder_lost);
            }
            rudder_decoder.reset();
            out.clear();
            let torque = Params::new(&[1]).unwrap_or_default();
            let _ = dynamixel::encode_instruction(
                &mut out,
                &InstructionPacket {
                    id,
                    instruction: Instruction::Write {
                        address: dynamixel::TORQUE_ENABLE,
                        data: torque,
                    },
                },
            );
            rudder.write(&out, now);
        }
        if !thruster.is_open() && thruster.try_open(now) {
            if thruster.opens > 1 {
                cycle.status.count(thruster_lost);
            }
            thruster_decoder.reset();
        }
        // Commands: rudder goal, then a read of the present position; thrust.
        out.clear();
        encode_rudder_commands(&mut out, id, config.rudder.goal_position(rudder_cmd));
        rudder.write(&out, now);
        seq = seq.wrapping_add(1);
        out.clear();
        encode_thrust_command(&mut out, thrust_cmd, seq);
        thruster.write(&out, now);
        let written = monotonic_ns();
        let e2e_latency_ns = if origin_ns > 0 {
            written.saturating_sub(origin_ns)
        } else {
            0
        };

        // What the devices said, after the commands are out: the command does not depend on it,
        // and the answer to this cycle's position read comes back after it anyway.
        while let ReadOutcome::Data(n) = rudder.read(&mut buffer, now) {
            for &byte in &buffer[..n] {
                let mut take = |d: Decoded<dynamixel::StatusPacket>| match d {
                    Decoded::Frame(p) if p.id == id => {
                        if let Some(position) = p.u16_at(0)
                            && p.params.as_slice().len() == 2
                        {
                            measured_rudder_rad = config.rudder.rudder_rad(position);
                        }
                    }
                    Decoded::Frame(_) => {}
                    Decoded::Rejected(_) => cycle.status.count(rejected),
                };
                if let Some(d) = rudder_decoder.push(byte) {
                    take(d);
                }
                while let Some(d) = rudder_decoder.poll() {
                    take(d);
                }
            }
            if n < buffer.len() {
                break;
            }
        }
        while let ReadOutcome::Data(n) = thruster.read(&mut buffer, now) {
            for &byte in &buffer[..n] {
                let mut take = |d: Decoded<Message>| match d {
                    Decoded::Frame(Message::ThrusterStatus(s)) => {
                        measured_thrust_n = s.thrust_n as f64;
                        rpm = s.rpm as f64;
                    }
                    Decoded::Frame(_) => {}
                    Decoded::Rejected(_) => cycle.status.count(rejected),
                };
                if let Some(d) = thruster_decoder.push(byte) {
                    take(d);
                }
                while let Some(d) = thruster_decoder.poll() {
                    take(d);
                }
            }
            if n < buffer.len() {
                break;
            }
        }
        let links_up = rudder.is_open() && thruster.is_open();
        cycle.status.set_state(match (links_up, stale) {
            (true, false) => ServiceState::Ready,
            (true, true) if cycle.status.state() == ServiceState::Starting => ServiceState::Ready,
            _ => ServiceState::Degraded,
        });
        let state = ActuatorState {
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
            rudder_rad: measured_rudder_rad,
            rudder_cmd_rad: rudder_cmd,
            thrust_n: measured_thrust_n,
            thrust_cmd_n: thrust_cmd,
            propeller_rpm: rpm,
            setpoint_timed_out: stale,
            reserved: [0; 7],
            e2e_latency_ns,
        };
        let _ = states.publish(&state);
    };
    service.run_triggered_rehearsing(&setpoints, deadline_ns, body, rehearse)?;
    // Stopping (SIGTERM, or the launcher going away): leave the vehicle with thrust 0 and the
    // rudder centred rather than with the last command, which the devices would hold.
    out.clear();
    dynamixel::encode_goal_position(&mut out, id, config.rudder.goal_position(0.0));
    rudder.write(&out, monotonic_ns());
    out.clear();
    auvbus::encode(
        &mut out,
        &Message::ThrusterCommand(ThrusterCommand {
            thrust_n: 0.0,
            seq: seq.wrapping_add(1),
        }),
    );
    thruster.write(&out, monotonic_ns());
    info!("stopped: thrust 0, rudder centred");
    Ok(())
}
