//! `auvbus`: the project's own framed binary protocol for the thruster driver, the
//! mass-shifter motor board and the hull monitor. `docs/protocols.md` holds the full specification; this is its
//! summary.
//!
//! # Frame
//!
//! ```text
//! A5 5A | LEN u8 (payload bytes, 0..=64) | ID u8 | PAYLOAD (LEN bytes) | CRC u16 LE
//! ```
//!
//! CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected, no final XOR; check value of
//! `123456789` 0x29B1) over LEN, ID and PAYLOAD, sent low byte first. Payload fields are
//! little-endian; floats IEEE-754 binary32.
//!
//! # Messages
//!
//! | id | name | direction | payload |
//! |---|---|---|---|
//! | `0x10` | thruster command | host → thruster | thrust N f32, seq u16 (6 bytes) |
//! | `0x11` | thruster status | thruster → host | thrust N f32, speed rpm f32, current A f32, faults u16, seq u16 (16 bytes) |
//! | `0x20` | mass-shifter command | host → board | mode u8, force N f32, seq u16 (7 bytes) |
//! | `0x21` | mass-shifter status | board → host | position m f32, velocity m/s f32, current A f32, flags u16, seq u16 (16 bytes) |
//! | `0x30` | hull command | host → monitor | actions u8, seq u16 (3 bytes) |
//! | `0x31` | hull status | monitor → host | leaks u8, flags u8, pressure kPa f32, temperature °C f32, voltage V f32, current A f32, seq u16 (20 bytes) |
//!
//! # Checks
//!
//! A payload length that does not match its id, or an unknown id, is [`Reject::Framing`]
//! (after the CRC passed, the frame is consumed). NaN, infinities and values beyond the
//! limits below are [`Reject::Range`], as is an unknown mass-shifter mode.
//!
//! | quantity | limit |
//! |---|---|
//! | thrust (command and status) | \|T\| ≤ [`MAX_THRUST_N`] = 100 N |
//! | propeller speed | \|n\| ≤ [`MAX_RPM`] = 10000 rpm |
//! | thruster current | \|I\| ≤ [`MAX_THRUSTER_CURRENT_A`] = 50 A |
//! | mass-shifter force | \|F\| ≤ [`MAX_FORCE_N`] = 200 N |
//! | mass position | \|x\| ≤ [`MAX_POSITION_M`] = 0.2 m |
//! | mass velocity | \|v\| ≤ [`MAX_VELOCITY_MPS`] = 1 m/s |
//! | mass-shifter motor current | \|I\| ≤ [`MAX_SHIFTER_CURRENT_A`] = 20 A |
//! | hull internal pressure | 0 ≤ p ≤ [`MAX_HULL_PRESSURE_KPA`] = 400 kPa (absolute) |
//! | hull internal temperature | \|T\| ≤ [`MAX_HULL_TEMPERATURE_C`] = 150 °C |
//! | battery voltage | 0 ≤ V ≤ [`MAX_BATTERY_VOLTAGE_V`] = 60 V |
//! | battery current | \|I\| ≤ [`MAX_BATTERY_CURRENT_A`] = 100 A |
//!
//! A hull command with a reserved action bit set is [`Reject::Range`].

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, Reject};

/// Largest payload.
pub const MAX_PAYLOAD: usize = 64;
const MAX_FRAME: usize = 4 + MAX_PAYLOAD + 2;
/// First start byte.
pub const START_1: u8 = 0xA5;
/// Second start byte.
pub const START_2: u8 = 0x5A;

/// Largest thrust magnitude, N.
pub const MAX_THRUST_N: f32 = 100.0;
/// Largest propeller speed magnitude, rpm.
pub const MAX_RPM: f32 = 10_000.0;
/// Largest thruster current magnitude, A.
pub const MAX_THRUSTER_CURRENT_A: f32 = 50.0;
/// Largest mass-shifter force magnitude, N.
pub const MAX_FORCE_N: f32 = 200.0;
/// Largest mass position magnitude from the centre of travel, m.
pub const MAX_POSITION_M: f32 = 0.2;
/// Largest mass velocity magnitude, m/s.
pub const MAX_VELOCITY_MPS: f32 = 1.0;
/// Largest mass-shifter motor current magnitude, A.
pub const MAX_SHIFTER_CURRENT_A: f32 = 20.0;

/// Largest internal hull pressure, kPa absolute.
pub const MAX_HULL_PRESSURE_KPA: f32 = 400.0;
/// Largest internal hull temperature magnitude, °C.
pub const MAX_HULL_TEMPERATURE_C: f32 = 150.0;
/// Largest battery voltage, V.
pub const MAX_BATTERY_VOLTAGE_V: f32 = 60.0;
/// Largest battery current magnitude, A.
pub const MAX_BATTERY_CURRENT_A: f32 = 100.0;

/// Message ids.
pub mod id {
    /// Thruster command.
    pub const THRUSTER_COMMAND: u8 = 0x10;
    /// Thruster status.
    pub const THRUSTER_STATUS: u8 = 0x11;
    /// Mass-shifter command.
    pub const MASS_SHIFTER_COMMAND: u8 = 0x20;
    /// Mass-shifter status.
    pub const MASS_SHIFTER_STATUS: u8 = 0x21;
    /// Hull command.
    pub const HULL_COMMAND: u8 = 0x30;
    /// Hull status.
    pub const HULL_STATUS: u8 = 0x31;
}

/// Hull command action bits.
pub mod hull_action {
    /// Release the drop weight (irreversible: the monitor keeps it released).
    pub const RELEASE_DROP_WEIGHT: u8 = 1 << 0;
    /// The bits a command may set; any other is out of range.
    pub const DEFINED: u8 = RELEASE_DROP_WEIGHT;
}

/// Hull status flag bits.
pub mod hull_flag {
    /// The drop weight's release has fired.
    pub const DROP_WEIGHT_RELEASED: u8 = 1 << 0;
    /// A frame with a bad CRC was received since the last status.
    pub const RX_ERROR: u8 = 1 << 1;
    /// A command was rejected as out of range since the last status.
    pub const COMMAND_REJECTED: u8 = 1 << 2;
}

/// Thruster fault bits.
pub mod thruster_fault {
    /// Over-current trip.
    pub const OVERCURRENT: u16 = 1 << 0;
    /// Driver over-temperature.
    pub const OVERTEMPERATURE: u16 = 1 << 1;
    /// Supply under-voltage.
    pub const UNDERVOLTAGE: u16 = 1 << 2;
    /// Motor stalled (current without rotation).
    pub const STALL: u16 = 1 << 3;
    /// No valid command for the command timeout: thrust forced to zero.
    pub const COMMAND_TIMEOUT: u16 = 1 << 4;
    /// A frame with a bad CRC was received since the last status.
    pub const RX_ERROR: u16 = 1 << 5;
    /// A command was rejected as out of range since the last status.
    pub const COMMAND_REJECTED: u16 = 1 << 6;
}

/// Mass-shifter limit-switch and fault bits.
pub mod shifter_flag {
    /// Forward limit switch closed.
    pub const LIMIT_FORWARD: u16 = 1 << 0;
    /// Aft limit switch closed.
    pub const LIMIT_AFT: u16 = 1 << 1;
    /// Homed: the position is referenced.
    pub const HOMED: u16 = 1 << 2;
    /// Homing in progress.
    pub const HOMING: u16 = 1 << 3;
    /// Motor over-current trip.
    pub const OVERCURRENT: u16 = 1 << 4;
    /// Encoder fault.
    pub const ENCODER_FAULT: u16 = 1 << 5;
    /// No valid command for the command timeout: motor stopped.
    pub const COMMAND_TIMEOUT: u16 = 1 << 6;
    /// A frame with a bad CRC was received since the last status.
    pub const RX_ERROR: u16 = 1 << 7;
    /// Driver over-temperature.
    pub const OVERTEMPERATURE: u16 = 1 << 8;
}

/// What the mass-shifter board should do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShifterMode {
    /// 0: motor off (no force), brake if fitted.
    Stop,
    /// 1: apply the commanded force.
    Run,
    /// 2: run the homing sequence (the force field is ignored).
    Home,
}

impl ShifterMode {
    fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(ShifterMode::Stop),
            1 => Some(ShifterMode::Run),
            2 => Some(ShifterMode::Home),
            _ => None,
        }
    }

    fn to_u8(self) -> u8 {
        match self {
            ShifterMode::Stop => 0,
            ShifterMode::Run => 1,
            ShifterMode::Home => 2,
        }
    }
}

/// Host → thruster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterCommand {
    /// Demanded thrust along the vehicle's forward axis, N (negative astern).
    pub thrust_n: f32,
    /// Sequence number, echoed in the status.
    pub seq: u16,
}

/// Thruster → host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterStatus {
    /// Thrust being produced (the driver's estimate), N.
    pub thrust_n: f32,
    /// Propeller speed, rpm (negative astern).
    pub rpm: f32,
    /// Motor current, A.
    pub current_a: f32,
    /// Fault bits ([`thruster_fault`]).
    pub faults: u16,
    /// Sequence number of the last valid command received.
    pub seq: u16,
}

/// Host → mass-shifter board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShifterCommand {
    /// What to do.
    pub mode: ShifterMode,
    /// Motor force on the mass along the vehicle's forward axis, N (used in `Run`).
    pub force_n: f32,
    /// Sequence number, echoed in the status.
    pub seq: u16,
}

/// Mass-shifter board → host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShifterStatus {
    /// Mass position from the centre of travel, forward positive, m.
    pub position_m: f32,
    /// Mass velocity, forward positive, m/s.
    pub velocity_mps: f32,
    /// Motor current, A.
    pub current_a: f32,
    /// Limit-switch and fault bits ([`shifter_flag`]).
    pub flags: u16,
    /// Sequence number of the last valid command received.
    pub seq: u16,
}

/// Host → hull monitor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HullCommand {
    /// Action bits ([`hull_action`]).
    pub actions: u8,
    /// Sequence number, echoed in the status.
    pub seq: u16,
}

/// Hull monitor → host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullStatus {
    /// One bit per leak detector, set while it is wet (bit 0: detector 1).
    pub leaks: u8,
    /// Flag bits ([`hull_flag`]).
    pub flags: u8,
    /// Pressure inside the hull, kPa absolute.
    pub internal_pressure_kpa: f32,
    /// Temperature inside the hull, °C.
    pub internal_temperature_c: f32,
    /// Battery voltage, V.
    pub battery_voltage_v: f32,
    /// Battery current, A (positive while discharging).
    pub battery_current_a: f32,
    /// Sequence number of the last valid command received.
    pub seq: u16,
}

/// One auvbus message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    /// `0x10`.
    ThrusterCommand(ThrusterCommand),
    /// `0x11`.
    ThrusterStatus(ThrusterStatus),
    /// `0x20`.
    ShifterCommand(ShifterCommand),
    /// `0x21`.
    ShifterStatus(ShifterStatus),
    /// `0x30`.
    HullCommand(HullCommand),
    /// `0x31`.
    HullStatus(HullStatus),
}

fn f32_at(p: &[u8], i: usize) -> f32 {
    p.get(i..i + 4)
        .map_or(f32::NAN, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn u16_at(p: &[u8], i: usize) -> u16 {
    p.get(i..i + 2)
        .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]))
}

fn within(v: f32, limit: f32) -> Result<f32, Reject> {
    if v.is_finite() && v.abs() <= limit {
        Ok(v)
    } else {
        Err(Reject::Range)
    }
}

fn between(v: f32, low: f32, high: f32) -> Result<f32, Reject> {
    if v.is_finite() && (low..=high).contains(&v) {
        Ok(v)
    } else {
        Err(Reject::Range)
    }
}

fn parse(id: u8, p: &[u8]) -> Result<Message, Reject> {
    let expect = |n: usize| {
        if p.len() == n {
            Ok(())
        } else {
            Err(Reject::Framing)
        }
    };
    match id {
        id::THRUSTER_COMMAND => {
            expect(6)?;
            Ok(Message::ThrusterCommand(ThrusterCommand {
                thrust_n: within(f32_at(p, 0), MAX_THRUST_N)?,
                seq: u16_at(p, 4),
            }))
        }
        id::THRUSTER_STATUS => {
            expect(16)?;
            Ok(Message::ThrusterStatus(ThrusterStatus {
                thrust_n: within(f32_at(p, 0), MAX_THRUST_N)?,
                rpm: within(f32_at(p, 4), MAX_RPM)?,
                current_a: within(f32_at(p, 8), MAX_THRUSTER_CURRENT_A)?,
                faults: u16_at(p, 12),
                seq: u16_at(p, 14),
            }))
        }
        id::MASS_SHIFTER_COMMAND => {
            expect(7)?;
            Ok(Message::ShifterCommand(ShifterCommand {
                mode: ShifterMode::from_u8(p[0]).ok_or(Reject::Range)?,
                force_n: within(f32_at(p, 1), MAX_FORCE_N)?,
                seq: u16_at(p, 5),
            }))
        }
        id::MASS_SHIFTER_STATUS => {
            expect(16)?;
            Ok(Message::ShifterStatus(ShifterStatus {
                position_m: within(f32_at(p, 0), MAX_POSITION_M)?,
                velocity_mps: within(f32_at(p, 4), MAX_VELOCITY_MPS)?,
                current_a: within(f32_at(p, 8), MAX_SHIFTER_CURRENT_A)?,
                flags: u16_at(p, 12),
                seq: u16_at(p, 14),
            }))
        }
        id::HULL_COMMAND => {
            expect(3)?;
            if p[0] & !hull_action::DEFINED != 0 {
                return Err(Reject::Range);
            }
            Ok(Message::HullCommand(HullCommand {
                actions: p[0],
                seq: u16_at(p, 1),
            }))
        }
        id::HULL_STATUS => {
            expect(20)?;
            Ok(Message::HullStatus(HullStatus {
                leaks: p[0],
                flags: p[1],
                internal_pressure_kpa: between(f32_at(p, 2), 0.0, MAX_HULL_PRESSURE_KPA)?,
                internal_temperature_c: within(f32_at(p, 6), MAX_HULL_TEMPERATURE_C)?,
                battery_voltage_v: between(f32_at(p, 10), 0.0, MAX_BATTERY_VOLTAGE_V)?,
                battery_current_a: within(f32_at(p, 14), MAX_BATTERY_CURRENT_A)?,
                seq: u16_at(p, 18),
            }))
        }
        _ => Err(Reject::Framing),
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct AuvbusFramer;

impl Framer for AuvbusFramer {
    type Frame = Message;

    fn is_start(&self, byte: u8) -> bool {
        byte == START_1
    }

    fn step(&self, buf: &[u8]) -> Step<Message> {
        match buf.get(1) {
            None => return Step::NeedMore,
            Some(&START_2) => {}
            Some(_) => return Step::Skip,
        }
        let Some(&len) = buf.get(2) else {
            return Step::NeedMore;
        };
        let len = usize::from(len);
        if len > MAX_PAYLOAD {
            return Step::Bad(Reject::Framing);
        }
        let total = 4 + len + 2;
        let Some(f) = buf.get(..total) else {
            return Step::NeedMore;
        };
        let sent = u16::from_le_bytes([f[total - 2], f[total - 1]]);
        if crate::checksum::crc16_ccitt_false(&f[2..total - 2]) != sent {
            return Step::Bad(Reject::Checksum);
        }
        let result = match parse(f[3], &f[4..total - 2]) {
            Ok(m) => Decoded::Frame(m),
            Err(r) => Decoded::Rejected(r),
        };
        Step::Done(total, result)
    }
}

scanner_decoder!(
    /// Incremental auvbus decoder, both directions.
    AuvbusDecoder,
    AuvbusFramer,
    Message,
    MAX_FRAME
);

impl AuvbusDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(AuvbusFramer),
        }
    }
}

impl Default for AuvbusDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Appends a frame with any id and payload (up to [`MAX_PAYLOAD`] bytes).
pub fn encode_raw(out: &mut Vec<u8>, id: u8, payload: &[u8]) -> Result<(), crate::EncodeError> {
    let len = u8::try_from(payload.len())
        .ok()
        .filter(|&l| usize::from(l) <= MAX_PAYLOAD)
        .ok_or(crate::EncodeError::TooLong)?;
    let start = out.len();
    out.extend_from_slice(&[START_1, START_2, len, id]);
    out.extend_from_slice(payload);
    let crc = crate::checksum::crc16_ccitt_false(out.get(start + 2..).unwrap_or(&[]));
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Appends the frame for `message`.
pub fn encode(out: &mut Vec<u8>, message: &Message) {
    let mut p = [0u8; 20];
    let (id, n) = match message {
        Message::ThrusterCommand(c) => {
            p[0..4].copy_from_slice(&c.thrust_n.to_le_bytes());
            p[4..6].copy_from_slice(&c.seq.to_le_bytes());
            (id::THRUSTER_COMMAND, 6)
        }
        Message::ThrusterStatus(s) => {
            p[0..4].copy_from_slice(&s.thrust_n.to_le_bytes());
            p[4..8].copy_from_slice(&s.rpm.to_le_bytes());
            p[8..12].copy_from_slice(&s.current_a.to_le_bytes());
            p[12..14].copy_from_slice(&s.faults.to_le_bytes());
            p[14..16].copy_from_slice(&s.seq.to_le_bytes());
            (id::THRUSTER_STATUS, 16)
        }
        Message::ShifterCommand(c) => {
            p[0] = c.mode.to_u8();
            p[1..5].copy_from_slice(&c.force_n.to_le_bytes());
            p[5..7].copy_from_slice(&c.seq.to_le_bytes());
            (id::MASS_SHIFTER_COMMAND, 7)
        }
        Message::ShifterStatus(s) => {
            p[0..4].copy_from_slice(&s.position_m.to_le_bytes());
            p[4..8].copy_from_slice(&s.velocity_mps.to_le_bytes());
            p[8..12].copy_from_slice(&s.current_a.to_le_bytes());
            p[12..14].copy_from_slice(&s.flags.to_le_bytes());
            p[14..16].copy_from_slice(&s.seq.to_le_bytes());
            (id::MASS_SHIFTER_STATUS, 16)
        }
        Message::HullCommand(c) => {
            p[0] = c.actions;
            p[1..3].copy_from_slice(&c.seq.to_le_bytes());
            (id::HULL_COMMAND, 3)
        }
        Message::HullStatus(s) => {
            p[0] = s.leaks;
            p[1] = s.flags;
            p[2..6].copy_from_slice(&s.internal_pressure_kpa.to_le_bytes());
            p[6..10].copy_from_slice(&s.internal_temperature_c.to_le_bytes());
            p[10..14].copy_from_slice(&s.battery_voltage_v.to_le_bytes());
            p[14..18].copy_from_slice(&s.battery_current_a.to_le_bytes());
            p[18..20].copy_from_slice(&s.seq.to_le_bytes());
            (id::HULL_STATUS, 20)
        }
    };
    // At most 20 bytes: always fits.
    let _ = encode_raw(out, id, &p[..n]);
}
