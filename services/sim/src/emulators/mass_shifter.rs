//! The mass-shifter motor board on `auvbus` (docs/protocols.md), driving the plant's moving
//! mass.
//!
//! - A valid mass-shifter command (`0x20`) is answered with one status (`0x21`) in the same
//!   cycle: position (from the power-up position, forward positive: the plant starts the mass
//!   centred, so this is the position from the centre of travel), velocity, motor current
//!   (`current_per_n × |F|`), flags, and the seq of the last valid command.
//! - Mode 0 (stop): motor off. Mode 1 (run): the commanded force on the mass (the plant clips
//!   it to its motor's limit). Mode 2 (home): drives aft at `homing_force_n` until the aft
//!   limit switch closes, then references the position there (−stroke), sets `homed` and stops;
//!   flag `homing` while it runs.
//! - Limit switches close within 0.5 mm of the stroke's ends; the board cuts any force towards
//!   a closed switch.
//! - A command beyond the limits (|F| > 200 N, NaN, unknown mode) is not acted on; a status is
//!   still sent. A frame with a bad CRC sets flag 7 (receive error) in the next status.
//! - Watchdog: no valid command for `watchdog_ms` (500) → motor off and flag 6 (command
//!   timeout) until the next valid command, also from power-up until the first command.
//!   `homed` starts as `homed_at_start` (false: the board must be homed to reference its
//!   position).
//!
//! Faults: `stuck` locks the motor at its last force; `nan` sends NaN floats in well-formed
//! statuses; a `dropout` cuts the line both ways (so the watchdog stops the motor).

use super::{Context, Emulator};
use crate::link::Tx;
use auv_wire::auvbus::{self, AuvbusDecoder, Message, ShifterMode, ShifterStatus, shifter_flag};
use auv_wire::{Decoded, Reject};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[mass-shifter]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassShifterConfig {
    /// Command time-out (ms).
    pub watchdog_ms: f64,
    /// Force of the homing run (N, towards aft).
    pub homing_force_n: f64,
    /// Whether the position is referenced at power-up.
    pub homed_at_start: bool,
    pub current_per_n: f64,
}

impl Default for MassShifterConfig {
    fn default() -> Self {
        Self {
            watchdog_ms: 500.0,
            homing_force_n: 10.0,
            homed_at_start: false,
            current_per_n: 0.2,
        }
    }
}

/// Within this of a stroke end the limit switch is closed (m).
const SWITCH_M: f64 = 0.0005;

/// The emulated mass-shifter board.
pub struct MassShifterEmulator {
    decoder: AuvbusDecoder,
    core: Core,
}

struct Core {
    config: MassShifterConfig,
    mode: ShifterMode,
    force_n: f64,
    last_command_s: Option<f64>,
    seq: u16,
    homed: bool,
    homing: bool,
    rx_error: bool,
    held_n: Option<f64>,
    applied_n: f64,
    crc_errors: u64,
}

impl MassShifterEmulator {
    pub fn new(config: MassShifterConfig) -> Self {
        Self {
            decoder: AuvbusDecoder::new(),
            core: Core {
                homed: config.homed_at_start,
                config,
                mode: ShifterMode::Stop,
                force_n: 0.0,
                last_command_s: None,
                seq: 0,
                homing: false,
                rx_error: false,
                held_n: None,
                applied_n: 0.0,
                crc_errors: 0,
            },
        }
    }
}

auvbus_board!(MassShifterEmulator, SimDevice::MassShifter);

impl Core {
    fn timed_out(&self, now_s: f64) -> bool {
        self.last_command_s
            .is_none_or(|t| now_s - t >= self.config.watchdog_ms * 1e-3)
    }

    fn switches(&self, cx: &Context<'_>) -> (bool, bool) {
        let stroke = cx.plant.params().mass_shifter.stroke_m;
        let x = cx.truth.mass_position_m;
        (x >= stroke - SWITCH_M, x <= -stroke + SWITCH_M)
    }

    fn handle(&mut self, result: Decoded<Message>, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        match result {
            Decoded::Frame(Message::ShifterCommand(command)) => {
                self.seq = command.seq;
                self.last_command_s = Some(cx.time_s);
                match command.mode {
                    ShifterMode::Home => {
                        if !self.homing {
                            self.homing = true;
                            self.homed = false;
                        }
                    }
                    mode => {
                        self.homing = false;
                        self.mode = mode;
                        self.force_n = f64::from(command.force_n);
                    }
                }
                self.drive(cx);
                self.status(cx, tx);
            }
            Decoded::Rejected(Reject::Range) => self.status(cx, tx),
            Decoded::Rejected(Reject::Checksum) => {
                self.rx_error = true;
                self.crc_errors += 1;
            }
            Decoded::Frame(_) | Decoded::Rejected(Reject::Framing) => {}
        }
    }

    fn drive(&mut self, cx: &mut Context<'_>) {
        let (forward, aft) = self.switches(cx);
        if self.homing && aft {
            self.homing = false;
            self.homed = true;
            self.mode = ShifterMode::Stop;
        }
        let mut force = if self.timed_out(cx.time_s) {
            self.homing = false;
            0.0
        } else if self.homing {
            -self.config.homing_force_n.abs()
        } else {
            match self.mode {
                ShifterMode::Run => self.force_n,
                _ => 0.0,
            }
        };
        if (forward && force > 0.0) || (aft && force < 0.0) {
            force = 0.0;
        }
        self.applied_n = if cx.faults.is(SimFaultKind::Stuck) {
            *self.held_n.get_or_insert(self.applied_n)
        } else {
            self.held_n = None;
            force
        };
        cx.inputs.mass_motor_force_n = self.applied_n;
    }

    fn status(&mut self, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let (forward, aft) = self.switches(cx);
        let mut flags = 0;
        if forward {
            flags |= shifter_flag::LIMIT_FORWARD;
        }
        if aft {
            flags |= shifter_flag::LIMIT_AFT;
        }
        if self.homed {
            flags |= shifter_flag::HOMED;
        }
        if self.homing {
            flags |= shifter_flag::HOMING;
        }
        if self.timed_out(cx.time_s) {
            flags |= shifter_flag::COMMAND_TIMEOUT;
        }
        if self.rx_error {
            flags |= shifter_flag::RX_ERROR;
        }
        self.rx_error = false;
        let nan = cx.faults.is(SimFaultKind::Nan);
        let f = |v: f64| if nan { f32::NAN } else { v as f32 };
        let status = Message::ShifterStatus(ShifterStatus {
            position_m: f(cx.truth.mass_position_m),
            velocity_mps: f(cx.truth.mass_velocity_mps),
            current_a: f(self.config.current_per_n * self.applied_n.abs()),
            flags,
            seq: self.seq,
        });
        tx.frame(|out| auvbus::encode(out, &status));
    }
}
