//! `auv-mass-shifter`: the mass-shifter servo. A 500 Hz loop over the motor-board link
//! (auvbus): encoder position in, motor force out; publishes `actuator/mass`. The target is the
//! latest `control/setpoint`; when that is older than its time-out the servo drives the mass to
//! the aft safe position (nose up, the vehicle surfaces) by itself, with no help from anyone.

use anyhow::Context;
use auv_control::mass_shifter::{MassShifterConfig, MassShifterServo};
use auv_mass_shifter::{Phase, Servo};
use auv_runtime::{CommonArgs, Service};
use auv_sensors::serial::{PortSettings, ReadOutcome, SerialLink};
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ShifterCommand, ShifterStatus};
use auv_wire::{Decoded, Decoder, DecoderExt};
use clap::Parser;
use ipc_types::topics::{MASS_SHIFTER, NAV_STATE, SETPOINT};
use ipc_types::{Header, MassController, MassShifterState, ServiceState, source, status};
use serde::Deserialize;
use std::path::PathBuf;
use tracing::{info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "Mass-shifter servo of the AUV")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The motor board's serial port (overrides the config).
    #[arg(long)]
    port: Option<String>,
    #[arg(long)]
    baud: Option<u32>,
    #[arg(long, default_value = "configs/mass-shifter.toml")]
    config: PathBuf,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Config {
    port: PortSettings,
    servo: MassShifterConfig,
    /// A setpoint older than this is stale: drive to the safe position (ms).
    setpoint_timeout_ms: u64,
    /// A navigation sample older than this is not used for the gravity term (ms).
    nav_timeout_ms: u64,
    /// No status from the board for this long: stop the motor and poll (ms).
    status_timeout_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            port: PortSettings::default(),
            servo: MassShifterConfig::default(),
            setpoint_timeout_ms: 300,
            nav_timeout_ms: 200,
            status_timeout_ms: 50,
        }
    }
}

fn load(args: &Args) -> anyhow::Result<Config> {
    let mut config: Config = match std::fs::read_to_string(&args.config) {
        Ok(text) => toml::from_str(&text).with_context(|| format!("{}", args.config.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Config::default(),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", args.config.display())),
    };
    if let Some(port) = &args.port {
        config.port.path = port.clone();
    }
    if let Some(baud) = args.baud {
        config.port.baud = baud;
    }
    if config.port.path.is_empty() {
        anyhow::bail!(
            "{}: section [port], field `path`: no serial port (use --port PATH)",
            args.config.display()
        );
    }
    config
        .servo
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: section [servo]: {e}", args.config.display()))?;
    Ok(config)
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut service = Service::start("auv-mass-shifter", &args.common)?;
    let config = match load(&args) {
        Ok(config) => config,
        Err(e) => {
            service.fail(&format!("{e:#}"));
            return Err(e);
        }
    };
    service.status_mut().manual_readiness();
    let controller = match config.servo.controller {
        auv_control::mass_shifter::MassControllerKind::SlidingMode => MassController::SlidingMode,
        auv_control::mass_shifter::MassControllerKind::Pid => MassController::Pid,
    };
    let mut servo = Servo::new(
        MassShifterServo::new(config.servo).context("servo config")?,
        config.status_timeout_ms * 1_000_000,
    );
    let bus = service.bus();
    let setpoints = bus.subscriber(SETPOINT)?;
    let navs = bus.subscriber(NAV_STATE)?;
    let mut states = bus.publisher(MASS_SHIFTER)?;
    let reopened = service.counter("reopened");
    let rejected = service.counter("rejected");
    let stale_setpoint = service.counter("setpoint_stale");
    let silent_board = service.counter("board_silent");

    let mut link = SerialLink::new(config.port.clone());
    let mut decoder = AuvbusDecoder::new();
    let mut buffer = [0u8; 512];
    let mut out = Vec::with_capacity(64);
    let mut last_status: Option<ShifterStatus> = None;
    let mut setpoint: Option<ipc_types::Setpoint> = None;
    let mut pitch_rad = 0.0;
    let mut nav_stamp_ns = 0;
    let mut seq: u16 = 0;
    let mut was_stale = false;
    let mut was_phase = Phase::WaitingForBoard;
    let period_ns = service.period_ns(2_000_000);
    let deadline_ns = service.deadline_ns(period_ns);
    let setpoint_timeout_ns = config.setpoint_timeout_ms * 1_000_000;
    let nav_timeout_ns = config.nav_timeout_ms * 1_000_000;

    service.run_periodic(period_ns, deadline_ns, |cycle| {
        let now = cycle.now_ns;
        if !link.is_open() && link.try_open(now) {
            if link.opens > 1 {
                cycle.status.count(reopened);
            }
            decoder.reset();
            servo.link_opened();
            last_status = None;
        }
        // What the board said since the last cycle.
        while let ReadOutcome::Data(n) = link.read(&mut buffer, now) {
            for &byte in &buffer[..n] {
                let mut take = |decoded: Decoded<Message>| match decoded {
                    Decoded::Frame(Message::ShifterStatus(s)) => {
                        servo.on_status(&s, now);
                        last_status = Some(s);
                    }
                    Decoded::Frame(_) => {}
                    Decoded::Rejected(_) => cycle.status.count(rejected),
                };
                if let Some(d) = decoder.push(byte) {
                    take(d);
                }
                while let Some(d) = decoder.poll() {
                    take(d);
                }
            }
            if n < buffer.len() {
                break;
            }
        }
        if let Ok(Some(latest)) = setpoints.latest() {
            setpoint = Some(latest);
        }
        if let Ok(Some(nav)) = navs.latest()
            && nav.header.has(status::VALID)
        {
            pitch_rad = nav.euler_rad[1];
            nav_stamp_ns = nav.header.stamp_ns;
        }
        if now.saturating_sub(nav_stamp_ns) > nav_timeout_ns {
            pitch_rad = 0.0;
        }
        let target = setpoint
            .filter(|s| now.saturating_sub(s.header.stamp_ns) <= setpoint_timeout_ns)
            .map(|s| s.mass_position_m);
        let stale = target.is_none();
        if stale && !was_stale {
            cycle.status.count(stale_setpoint);
            warn!("setpoint stale: driving the mass to the safe position");
        } else if !stale && was_stale {
            info!("setpoint back");
        }
        was_stale = stale;

        let order = servo.order(
            now,
            last_status.as_ref(),
            target,
            pitch_rad,
            period_ns as f64 * 1e-9,
        );
        if servo.phase() != was_phase {
            info!(from = ?was_phase, to = ?servo.phase(), "board");
            if servo.phase() == Phase::WaitingForBoard {
                cycle.status.count(silent_board);
            }
            was_phase = servo.phase();
        }
        seq = seq.wrapping_add(1);
        out.clear();
        auvbus::encode(
            &mut out,
            &Message::ShifterCommand(ShifterCommand {
                mode: order.mode,
                force_n: order.force_n as f32,
                seq,
            }),
        );
        link.write(&out, now);

        cycle.status.set_state(match servo.phase() {
            Phase::Running if stale => ServiceState::Degraded,
            Phase::Running => ServiceState::Ready,
            _ if cycle.status.state() == ServiceState::Starting => ServiceState::Starting,
            _ => ServiceState::Degraded,
        });
        let measured = last_status.unwrap_or(ShifterStatus {
            position_m: f32::NAN,
            velocity_mps: f32::NAN,
            current_a: 0.0,
            flags: 0,
            seq: 0,
        });
        let state = MassShifterState {
            header: Header {
                stamp_ns: now,
                origin_ns: setpoint.map_or(now, |s| s.header.origin_ns),
                source: source::MASS_SHIFTER,
                status: if servo.phase() == Phase::Running {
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
            controller,
            setpoint_timed_out: stale,
            homed: measured.flags & auvbus::shifter_flag::HOMED != 0,
            at_limit: order.servo.is_some_and(|c| c.at_limit),
            reserved: 0,
        };
        let _ = states.publish(&state);
    })?;
    Ok(())
}
