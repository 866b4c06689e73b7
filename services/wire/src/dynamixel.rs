//! Robotis Dynamixel protocol 1.0 (RX-28 rudder servo): instruction and status packets, both
//! directions.
//!
//! # Frames
//!
//! ```text
//! instruction: FF FF | id | length | instruction | params… | checksum
//! status:      FF FF | id | length | error       | params… | checksum
//! ```
//!
//! `length` = number of params + 2; checksum = bitwise NOT of the low byte of
//! (id + length + instruction/error + params). Id 254 (`0xFE`) is broadcast; id 255 cannot
//! occur (so `FF FF FF` resynchronises on the last two `FF`).
//!
//! # Supported
//!
//! Instructions ping (1), read (2), write (3), reg write (4), action (5), reset (6), sync write
//! (0x83), typed ([`Instruction`]); status packets with their error bits and parameters. The
//! [`InstructionDecoder`] is the emulator's, the [`StatusDecoder`] the driver's. Control-table
//! addresses of the RX-28 used here are constants ([`GOAL_POSITION`] …). Writes (plain, reg
//! and sync) that cover the goal position (> 1023), moving speed (> 1023) or torque enable
//! (> 1) with an impossible value are [`Reject::Range`].
//!
//! Parameters are bounded by [`MAX_PARAMS`] (the Robotis SDK's limit for transmitted
//! packets); a longer `length` is [`Reject::Framing`].
//!
//! # A weakness of the protocol
//!
//! The checksum does not protect the length byte well: a packet whose length is corrupted
//! to one more than sent, followed by another packet (which starts with `FF`), passes its
//! checksum (the old checksum becomes a parameter; the new one is always `0xFF`). Fixed-size
//! instructions (ping, read, action, reset) and sync writes are protected by their layout;
//! status packets are when the driver says how many parameters it expects
//! ([`StatusDecoder::expect_params`]); plain and registered writes are not.
//!
//! # Not supported
//!
//! Protocol 2.0, bulk read, status packets' meaning (a status does not say which address it
//! answers: the driver knows what it read; [`StatusPacket::u16_at`] helps).
//!
//! # Units
//!
//! Positions in servo units (0..=1023 over 0..=300°, 512 at the centre) with
//! [`position_to_rad`] / [`rad_to_position`] (radians about the centre); speeds and loads in
//! the servo's sign-magnitude units with [`signed_10bit`].

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, EncodeError, Reject};

/// Most parameters in one packet.
pub const MAX_PARAMS: usize = 150;
const MAX_FRAME: usize = 4 + 2 + MAX_PARAMS;
/// The broadcast id (no status is returned).
pub const BROADCAST_ID: u8 = 0xFE;

/// Instruction codes.
pub mod instruction {
    /// Ping.
    pub const PING: u8 = 0x01;
    /// Read data.
    pub const READ: u8 = 0x02;
    /// Write data.
    pub const WRITE: u8 = 0x03;
    /// Register a write, executed on action.
    pub const REG_WRITE: u8 = 0x04;
    /// Execute registered writes.
    pub const ACTION: u8 = 0x05;
    /// Reset to factory settings.
    pub const RESET: u8 = 0x06;
    /// Write to several servos at once.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// Status error bits.
pub mod error {
    /// Input voltage out of range.
    pub const INPUT_VOLTAGE: u8 = 0x01;
    /// Goal position outside the angle limits.
    pub const ANGLE_LIMIT: u8 = 0x02;
    /// Overheating.
    pub const OVERHEATING: u8 = 0x04;
    /// An instruction parameter out of range.
    pub const RANGE: u8 = 0x08;
    /// The instruction packet's checksum was wrong.
    pub const CHECKSUM: u8 = 0x10;
    /// The load exceeds the torque limit.
    pub const OVERLOAD: u8 = 0x20;
    /// Undefined instruction, or action without reg write.
    pub const INSTRUCTION: u8 = 0x40;
}

/// RX-28 control table: torque enable (1 byte, 0/1).
pub const TORQUE_ENABLE: u8 = 0x18;
/// RX-28 control table: goal position (2 bytes, 0..=1023).
pub const GOAL_POSITION: u8 = 0x1E;
/// RX-28 control table: moving speed (2 bytes, 0..=1023, 0 = maximum).
pub const MOVING_SPEED: u8 = 0x20;
/// RX-28 control table: present position (2 bytes).
pub const PRESENT_POSITION: u8 = 0x24;
/// RX-28 control table: present speed (2 bytes, bit 10 direction).
pub const PRESENT_SPEED: u8 = 0x26;
/// RX-28 control table: present load (2 bytes, bit 10 direction).
pub const PRESENT_LOAD: u8 = 0x28;
/// Position units over the full 300° range.
pub const POSITION_MAX: u16 = 1023;
/// The centre position (0 rad).
pub const POSITION_CENTRE: u16 = 512;
/// Degrees covered by `0..=POSITION_MAX`.
pub const POSITION_RANGE_DEG: f64 = 300.0;

/// Radians per position unit.
fn rad_per_unit() -> f64 {
    POSITION_RANGE_DEG.to_radians() / f64::from(POSITION_MAX)
}

/// Servo position units to radians about the centre (512 → 0).
pub fn position_to_rad(position: u16) -> f64 {
    (f64::from(position) - f64::from(POSITION_CENTRE)) * rad_per_unit()
}

/// Radians about the centre to the nearest servo position, clamped to 0..=1023.
pub fn rad_to_position(rad: f64) -> u16 {
    let p = (rad / rad_per_unit() + f64::from(POSITION_CENTRE)).round();
    if p.is_nan() {
        return POSITION_CENTRE;
    }
    p.clamp(0.0, f64::from(POSITION_MAX)) as u16
}

/// A sign-magnitude 10-bit value (present speed, present load): bits 0–9 magnitude, bit 10
/// set for the clockwise direction (returned negative).
pub fn signed_10bit(raw: u16) -> i16 {
    let magnitude = (raw & 0x03FF) as i16;
    if raw & 0x0400 != 0 {
        -magnitude
    } else {
        magnitude
    }
}

/// Fixed-capacity packet parameters.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Params {
    bytes: [u8; MAX_PARAMS],
    len: u8,
}

impl Params {
    /// Parameters from bytes; `None` if more than [`MAX_PARAMS`].
    pub fn new(bytes: &[u8]) -> Option<Self> {
        let mut p = Params {
            bytes: [0; MAX_PARAMS],
            len: u8::try_from(bytes.len()).ok()?,
        };
        p.bytes.get_mut(..bytes.len())?.copy_from_slice(bytes);
        Some(p)
    }

    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len).min(MAX_PARAMS)]
    }
}

impl Default for Params {
    fn default() -> Self {
        Params {
            bytes: [0; MAX_PARAMS],
            len: 0,
        }
    }
}

impl core::fmt::Debug for Params {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:02X?}", self.as_slice())
    }
}

/// An instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Instruction {
    /// Ask for a status packet.
    Ping,
    /// Read `length` bytes from `address`.
    Read {
        /// First control-table address.
        address: u8,
        /// Number of bytes.
        length: u8,
    },
    /// Write `data` at `address`.
    Write {
        /// First control-table address.
        address: u8,
        /// The bytes written.
        data: Params,
    },
    /// Register a write, executed on [`Instruction::Action`].
    RegWrite {
        /// First control-table address.
        address: u8,
        /// The bytes written.
        data: Params,
    },
    /// Execute the registered writes.
    Action,
    /// Factory reset.
    Reset,
    /// Write `data_len` bytes at `address` on several servos: `entries` is a sequence of
    /// `[id][data_len bytes]` (see [`Instruction::sync_entries`]).
    SyncWrite {
        /// First control-table address.
        address: u8,
        /// Bytes per servo.
        data_len: u8,
        /// The `[id][data]` entries.
        entries: Params,
    },
}

impl Instruction {
    /// The instruction code.
    pub fn code(&self) -> u8 {
        match self {
            Instruction::Ping => instruction::PING,
            Instruction::Read { .. } => instruction::READ,
            Instruction::Write { .. } => instruction::WRITE,
            Instruction::RegWrite { .. } => instruction::REG_WRITE,
            Instruction::Action => instruction::ACTION,
            Instruction::Reset => instruction::RESET,
            Instruction::SyncWrite { .. } => instruction::SYNC_WRITE,
        }
    }

    /// For a sync write, its `(id, data)` entries; empty otherwise.
    pub fn sync_entries(&self) -> impl Iterator<Item = (u8, &[u8])> {
        let (chunk, bytes) = match self {
            Instruction::SyncWrite {
                data_len, entries, ..
            } => (usize::from(*data_len) + 1, entries.as_slice()),
            _ => (1, &[][..]),
        };
        bytes
            .chunks_exact(chunk)
            .map(|c| (c[0], c.get(1..).unwrap_or(&[])))
    }
}

/// An instruction packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InstructionPacket {
    /// Target servo id (254 broadcast).
    pub id: u8,
    /// What to do.
    pub instruction: Instruction,
}

/// A status packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusPacket {
    /// The replying servo's id.
    pub id: u8,
    /// Error bits (see [`error`]).
    pub error: u8,
    /// Parameters (the bytes read, for a read).
    pub params: Params,
}

impl StatusPacket {
    /// The little-endian u16 at byte `offset` of the parameters (for a read of
    /// [`PRESENT_POSITION`] of 6 bytes, offsets 0, 2, 4 are position, speed and load).
    pub fn u16_at(&self, offset: usize) -> Option<u16> {
        let p = self.params.as_slice();
        Some(u16::from_le_bytes([*p.get(offset)?, *p.get(offset + 1)?]))
    }
}

/// Checks the checksum and returns `(id, code, params)` of a complete packet, or a verdict.
fn frame(buf: &[u8]) -> Result<(usize, u8, u8, &[u8]), Step<()>> {
    match buf.get(1) {
        None => return Err(Step::NeedMore),
        Some(0xFF) => {}
        Some(_) => return Err(Step::Skip),
    }
    let Some(&id) = buf.get(2) else {
        return Err(Step::NeedMore);
    };
    if id == 0xFF {
        return Err(Step::Skip);
    }
    let Some(&length) = buf.get(3) else {
        return Err(Step::NeedMore);
    };
    let length = usize::from(length);
    if !(2..=MAX_PARAMS + 2).contains(&length) {
        return Err(Step::Bad(Reject::Framing));
    }
    let total = 4 + length;
    let Some(f) = buf.get(..total) else {
        return Err(Step::NeedMore);
    };
    if !crate::checksum::sum8(&f[2..total - 1]) != f[total - 1] {
        return Err(Step::Bad(Reject::Checksum));
    }
    Ok((total, id, f[4], &f[5..total - 1]))
}

fn relay<F>(s: Step<()>) -> Step<F> {
    match s {
        Step::NeedMore => Step::NeedMore,
        Step::Skip => Step::Skip,
        Step::Bad(r) => Step::Bad(r),
        Step::Done(n, _) => Step::Done(n, Decoded::Rejected(Reject::Framing)),
    }
}

/// Checks the values a write puts into the registers this crate knows.
fn check_write(address: u8, data: &[u8]) -> Result<(), Reject> {
    let reg = |a: u8, width: usize| -> Option<u16> {
        let i = usize::from(a.checked_sub(address)?);
        match width {
            1 => data.get(i).map(|&b| u16::from(b)),
            _ => Some(u16::from_le_bytes([*data.get(i)?, *data.get(i + 1)?])),
        }
    };
    if reg(TORQUE_ENABLE, 1).is_some_and(|v| v > 1)
        || reg(GOAL_POSITION, 2).is_some_and(|v| v > POSITION_MAX)
        || reg(MOVING_SPEED, 2).is_some_and(|v| v > 1023)
    {
        return Err(Reject::Range);
    }
    Ok(())
}

fn parse_instruction(id: u8, code: u8, p: &[u8]) -> Result<InstructionPacket, Reject> {
    let params = |b: &[u8]| Params::new(b).ok_or(Reject::Framing);
    let instruction = match (code, p) {
        (instruction::PING, []) => Instruction::Ping,
        (instruction::READ, [address, length]) => Instruction::Read {
            address: *address,
            length: *length,
        },
        (instruction::WRITE, [address, data @ ..]) if !data.is_empty() => {
            check_write(*address, data)?;
            Instruction::Write {
                address: *address,
                data: params(data)?,
            }
        }
        (instruction::REG_WRITE, [address, data @ ..]) if !data.is_empty() => {
            check_write(*address, data)?;
            Instruction::RegWrite {
                address: *address,
                data: params(data)?,
            }
        }
        (instruction::ACTION, []) => Instruction::Action,
        (instruction::RESET, []) => Instruction::Reset,
        (instruction::SYNC_WRITE, [address, data_len, entries @ ..]) => {
            let chunk = usize::from(*data_len) + 1;
            if *data_len == 0 || entries.is_empty() || !entries.len().is_multiple_of(chunk) {
                return Err(Reject::Framing);
            }
            for e in entries.chunks_exact(chunk) {
                check_write(*address, &e[1..])?;
            }
            Instruction::SyncWrite {
                address: *address,
                data_len: *data_len,
                entries: params(entries)?,
            }
        }
        _ => return Err(Reject::Framing),
    };
    Ok(InstructionPacket { id, instruction })
}

#[derive(Debug, Clone, Copy, Default)]
struct InstructionFramer;

impl Framer for InstructionFramer {
    type Frame = InstructionPacket;

    fn is_start(&self, byte: u8) -> bool {
        byte == 0xFF
    }

    fn step(&self, buf: &[u8]) -> Step<InstructionPacket> {
        match frame(buf) {
            Err(s) => relay(s),
            Ok((total, id, code, p)) => match parse_instruction(id, code, p) {
                Ok(packet) => Step::Done(total, Decoded::Frame(packet)),
                Err(Reject::Range) => Step::Done(total, Decoded::Rejected(Reject::Range)),
                // A layout that does not fit its instruction is most likely a corrupted length
                // (see the module documentation): rescan from the next byte rather than
                // consume what may be the start of the next packet.
                Err(r) => Step::Bad(r),
            },
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct StatusFramer {
    expected_params: Option<u8>,
}

impl Framer for StatusFramer {
    type Frame = StatusPacket;

    fn is_start(&self, byte: u8) -> bool {
        byte == 0xFF
    }

    fn step(&self, buf: &[u8]) -> Step<StatusPacket> {
        if let (Some(n), Some(&length), Some(&id)) = (self.expected_params, buf.get(3), buf.get(2))
            && buf.get(1) == Some(&0xFF)
            && id != 0xFF
            && usize::from(length) != usize::from(n) + 2
        {
            return Step::Bad(Reject::Framing);
        }
        match frame(buf) {
            Err(s) => relay(s),
            Ok((total, id, error, p)) => match Params::new(p) {
                // Bit 7 of the error byte is unused in protocol 1.0.
                Some(_) if error & 0x80 != 0 => Step::Done(total, Decoded::Rejected(Reject::Range)),
                Some(params) => {
                    Step::Done(total, Decoded::Frame(StatusPacket { id, error, params }))
                }
                None => Step::Done(total, Decoded::Rejected(Reject::Framing)),
            },
        }
    }
}

scanner_decoder!(
    /// Incremental decoder of instruction packets (emulator side).
    InstructionDecoder,
    InstructionFramer,
    InstructionPacket,
    MAX_FRAME
);

scanner_decoder!(
    /// Incremental decoder of status packets (driver side).
    StatusDecoder,
    StatusFramer,
    StatusPacket,
    MAX_FRAME
);

impl InstructionDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(InstructionFramer),
        }
    }
}

impl Default for InstructionDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl StatusDecoder {
    /// A decoder with an empty buffer, accepting any number of parameters.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(StatusFramer::default()),
        }
    }

    /// Tells the decoder how many parameters the next status packets carry (the length of the
    /// read the driver sent; 0 for ping, write and action), or `None` for any number. A
    /// packet of another length is then [`Reject::Framing`] and the scan goes on.
    ///
    /// Protocol 1.0 needs this: when a packet's length byte is corrupted to one more than
    /// sent, its old checksum becomes a parameter and the checksum it then requires is always
    /// `0xFF`, which is the first byte of the next packet, so the corrupted packet passes.
    pub fn expect_params(&mut self, count: Option<u8>) {
        self.inner.framer.expected_params = count;
    }
}

impl Default for StatusDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Appends `FF FF id length code params checksum`.
fn put(out: &mut Vec<u8>, id: u8, code: u8, parts: &[&[u8]]) -> Result<(), EncodeError> {
    let n: usize = parts.iter().map(|p| p.len()).sum();
    if n > MAX_PARAMS {
        return Err(EncodeError::TooLong);
    }
    let start = out.len();
    out.extend_from_slice(&[0xFF, 0xFF, id, (n + 2) as u8, code]);
    for p in parts {
        out.extend_from_slice(p);
    }
    let sum = crate::checksum::sum8(out.get(start + 2..).unwrap_or(&[]));
    out.push(!sum);
    Ok(())
}

/// Appends an instruction packet.
pub fn encode_instruction(
    out: &mut Vec<u8>,
    packet: &InstructionPacket,
) -> Result<(), EncodeError> {
    let id = packet.id;
    match &packet.instruction {
        Instruction::Ping => put(out, id, instruction::PING, &[]),
        Instruction::Read { address, length } => {
            put(out, id, instruction::READ, &[&[*address, *length]])
        }
        Instruction::Write { address, data } => {
            put(out, id, instruction::WRITE, &[&[*address], data.as_slice()])
        }
        Instruction::RegWrite { address, data } => put(
            out,
            id,
            instruction::REG_WRITE,
            &[&[*address], data.as_slice()],
        ),
        Instruction::Action => put(out, id, instruction::ACTION, &[]),
        Instruction::Reset => put(out, id, instruction::RESET, &[]),
        Instruction::SyncWrite {
            address,
            data_len,
            entries,
        } => put(
            out,
            id,
            instruction::SYNC_WRITE,
            &[&[*address, *data_len], entries.as_slice()],
        ),
    }
}

/// Appends a status packet.
pub fn encode_status(out: &mut Vec<u8>, status: &StatusPacket) -> Result<(), EncodeError> {
    put(out, status.id, status.error, &[status.params.as_slice()])
}

/// Appends a write of a goal position (servo units) to servo `id`.
pub fn encode_goal_position(out: &mut Vec<u8>, id: u8, position: u16) {
    // Three parameters always fit.
    let _ = put(
        out,
        id,
        instruction::WRITE,
        &[&[GOAL_POSITION], &position.to_le_bytes()],
    );
}
