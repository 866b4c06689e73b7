//! `auv-mass-shifter`: the mass-shifter servo. A 500 Hz loop over the motor-board link
//! (auvbus): encoder position in, motor force out; publishes `actuator/mass`. The target is the
//! latest `control/setpoint`; when that is older than its time-out the servo drives the mass to
//! the aft safe position (nose up, the vehicle surfaces) by itself, with no help from anyone.

use anyhow::Context;
use auv_mass_shifter::law::MassShifterServo;
use auv_mass_shifter::{
    Config, MassTarget, Phase, Servo, gravity_pitch_rad, ms_to_ns, setpoint_target,
};
use auv_runtime::{CommonArgs, Service};
use auv_serial::{ReadOutcome, SerialLink};
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ShifterCommand, ShifterStatus};
use auv_wire::{Decoded, Decoder, DecoderExt};
use clap::Parser;
use ipc_types::topics::{MASS_SHIFTER, NAV_STATE, SETPOINT};
use ipc_types::{Header, MassController, MassShifterState, ServiceState, source, status};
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

/// The file (absent: the defaults), checked, with the command line's port over it.
fn load(args: &Args) -> anyhow::Result<Config> {
    let mut config = match std::fs::read_to_string(&args.config) {
        Ok(text) => Config::parse(&text).with_context(|| format!("{}", args.config.display()))?,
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
        .validate(true)
        .with_context(|| format!("{}", args.config.display()))?;
    Ok(config)
}

auv_runtime::counters! {
    /// The servo's health counters.
    enum ServoCounter {
        Reopened = "reopened",
        Rejected = "rejected",
        SetpointStale = "setpoint_stale",
        MassSetpointRefused = "mass_setpoint_refused",
        BoardSilent = "board_silent",
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    Service::start("auv-mass-shifter", &args.common)?.run_main(|service| run(service, &args))
}

fn run(service: &mut Service, args: &Args) -> anyhow::Result<()> {
    let config = load(args)?;
    service.status_mut().manual_readiness();
    let controller = match config.servo.controller {
        auv_mass_shifter::law::MassControllerKind::SlidingMode => MassController::SlidingMode,
        auv_mass_shifter::law::MassControllerKind::Pid => MassController::Pid,
    };
    let mut servo = Servo::new(
        MassShifterServo::new(config.servo).context("servo config")?,
        ms_to_ns(config.status_timeout_ms),
    );
    let bus = service.bus();
    let setpoints = bus.subscriber(SETPOINT)?;
    let navs = bus.subscriber(NAV_STATE)?;
    let mut states = bus.publisher(MASS_SHIFTER)?;
    let counters = service.counters::<ServoCounter>();
    let reopened = counters[ServoCounter::Reopened];
    let rejected = counters[ServoCounter::Rejected];
    let stale_setpoint = counters[ServoCounter::SetpointStale];
    let refused_setpoint = counters[ServoCounter::MassSetpointRefused];
    let mut refused_logged = 0u32;
    let silent_board = counters[ServoCounter::BoardSilent];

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
    let setpoint_timeout_ns = ms_to_ns(config.setpoint_timeout_ms);
    let nav_timeout_ns = ms_to_ns(config.nav_timeout_ms);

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
        pitch_rad = gravity_pitch_rad(pitch_rad, nav_stamp_ns, now, nav_timeout_ns);
        let decided = setpoint_target(
            setpoint.as_ref(),
            now,
            setpoint_timeout_ns,
            servo.servo(),
        );
        if decided == MassTarget::Refused {
            cycle.status.count(refused_setpoint);
            if refused_logged < 5 {
                refused_logged += 1;
                warn!(
                    mass_position_m = setpoint.map_or(f64::NAN, |s| s.mass_position_m),
                    stroke_limit_m = servo.servo().config().stroke_limit_m,
                    "mass setpoint NaN, infinite or beyond the stroke: refused, mass to the safe (aft) position"
                );
            }
        }
        let target = decided.position_m();
        let stale = decided == MassTarget::Stale;
        let refused = decided == MassTarget::Refused;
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
            Phase::Running if stale || refused => ServiceState::Degraded,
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
