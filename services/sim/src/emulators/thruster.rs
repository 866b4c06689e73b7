//! The thruster driver board on `auvbus` (docs/protocols.md), driving the plant's thrust.
//!
//! - A valid thruster command (`0x10`) sets the plant's thrust command (the plant clips it to
//!   its limits and lags it) and is answered with one status (`0x11`) in the same cycle: thrust
//!   now (the plant's delivered thrust, the board's estimate), propeller speed from
//!   `T = kt n |n|` (`rpm_at_max_thrust` at the plant's maximum forward thrust), motor current
//!   `idle_current_a + current_per_n × |T|`, fault bits, and the seq of the last valid command.
//! - A command beyond the limits (|T| > 100 N, NaN) is not acted on: the previous command stands
//!   (its time-out keeps running), a status is sent with fault bit 6 (command rejected).
//! - A frame with a bad CRC sets fault bit 5 (receive error) in the next status; frames with
//!   other ids are ignored. Both bits clear once a status has carried them.
//! - Watchdog: no valid command for `watchdog_ms` (500) → thrust command 0 and fault bit 4
//!   (command timeout) until the next valid command; from power-up until the first command
//!   the board is in that state.
//!
//! Faults: `stuck` holds the thrust command where it is (commands are still answered); `nan`
//! sends NaN floats in well-formed statuses; a `dropout` cuts the line both ways, so the
//! watchdog stops the motor.

use super::{Context, Emulator};
use crate::link::Tx;
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ThrusterStatus, thruster_fault};
use auv_wire::{Decoded, Reject};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[thruster]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrusterConfig {
    /// Command time-out (ms).
    pub watchdog_ms: f64,
    /// Propeller speed at the plant's maximum forward thrust (rpm).
    pub rpm_at_max_thrust: f64,
    pub idle_current_a: f64,
    pub current_per_n: f64,
}

impl Default for ThrusterConfig {
    fn default() -> Self {
        Self {
            watchdog_ms: 500.0,
            rpm_at_max_thrust: 3000.0,
            idle_current_a: 0.2,
            current_per_n: 0.25,
        }
    }
}

/// The emulated thruster board.
pub struct ThrusterEmulator {
    decoder: AuvbusDecoder,
    core: Core,
}

struct Core {
    config: ThrusterConfig,
    command_n: f64,
    last_command_s: Option<f64>,
    seq: u16,
    rx_error: bool,
    rejected_command: bool,
    held_n: Option<f64>,
    /// Frames received with a bad CRC (all time).
    crc_errors: u64,
}

impl ThrusterEmulator {
    pub fn new(config: ThrusterConfig) -> Self {
        Self {
            decoder: AuvbusDecoder::new(),
            core: Core {
                config,
                command_n: 0.0,
                last_command_s: None,
                seq: 0,
                rx_error: false,
                rejected_command: false,
                held_n: None,
                crc_errors: 0,
            },
        }
    }
}

auvbus_board!(ThrusterEmulator, SimDevice::Thruster);

impl Core {
    fn timed_out(&self, now_s: f64) -> bool {
        self.last_command_s
            .is_none_or(|t| now_s - t >= self.config.watchdog_ms * 1e-3)
    }

    fn handle(&mut self, result: Decoded<Message>, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        match result {
            Decoded::Frame(Message::ThrusterCommand(command)) => {
                self.command_n = f64::from(command.thrust_n);
                self.seq = command.seq;
                self.last_command_s = Some(cx.time_s);
                self.drive(cx);
                self.status(cx, tx);
            }
            Decoded::Rejected(Reject::Range) => {
                self.rejected_command = true;
                self.status(cx, tx);
            }
            Decoded::Rejected(Reject::Checksum) => {
                self.rx_error = true;
                self.crc_errors += 1;
            }
            Decoded::Frame(_) | Decoded::Rejected(Reject::Framing) => {}
        }
    }

    fn drive(&mut self, cx: &mut Context<'_>) {
        let wanted = if self.timed_out(cx.time_s) {
            0.0
        } else {
            self.command_n
        };
        cx.inputs.thrust_cmd_n = if cx.faults.is(SimFaultKind::Stuck) {
            *self.held_n.get_or_insert(cx.inputs.thrust_cmd_n)
        } else {
            self.held_n = None;
            wanted
        };
    }

    fn status(&mut self, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let thrust = cx.truth.thrust_n;
        let max = cx.plant.params().thruster.max_forward_n.max(1e-6);
        let rpm = thrust.signum() * (thrust.abs() / max).sqrt() * self.config.rpm_at_max_thrust;
        let current = self.config.idle_current_a + self.config.current_per_n * thrust.abs();
        let mut faults = 0;
        if self.timed_out(cx.time_s) {
            faults |= thruster_fault::COMMAND_TIMEOUT;
        }
        if self.rx_error {
            faults |= thruster_fault::RX_ERROR;
        }
        if self.rejected_command {
            faults |= thruster_fault::COMMAND_REJECTED;
        }
        self.rx_error = false;
        self.rejected_command = false;
        let nan = cx.faults.is(SimFaultKind::Nan);
        let f = |v: f64| if nan { f32::NAN } else { v as f32 };
        let status = Message::ThrusterStatus(ThrusterStatus {
            thrust_n: f(thrust),
            rpm: f(rpm),
            current_a: f(current),
            faults,
            seq: self.seq,
        });
        tx.frame(|out| auvbus::encode(out, &status));
    }
}
