//! The rudder servo as a Robotis Dynamixel RX-28 on protocol 1.0, driving the plant's rudder.
//!
//! # Control table
//!
//! The RX-28's 50 bytes with their factory values: model number 28, firmware 36, id
//! (`id`, default 1), baud 34 (57 600 bd; a pty ignores it), return delay 250, angle limits
//! 0 and 1023, temperature limit 80, voltage limits 60 and 190, max torque 1023, status return
//! level 2, alarm LED and shutdown 36; RAM: torque enable (24) 0, LED, compliance 1/1/32/32,
//! goal position (30), moving speed (32) 0, torque limit 1023, present position (36), speed
//! (38), load (40), voltage (42) 12.0 V, temperature (43) 32 °C, registered (44), moving (46),
//! lock (47), punch (48) 32.
//!
//! # Behaviour
//!
//! - Read (2) → status with the bytes asked for (beyond address 49: error bit `range`,
//!   no parameters). Present position is the plant's rudder angle divided by
//!   `linkage_ratio` (rudder rad per servo rad), in servo units about 512 (300° over 0..1023);
//!   present speed its rate (0.111 rpm per unit, bit 10 = clockwise); present load a hinge
//!   moment `load_per_u2_rad × u² × δ` (bit 10 = clockwise), clipped to 1023; moving is 1 while
//!   goal and present position differ by more than the compliance margin.
//! - Write (3), reg write (4) + action (5), sync write (0x83) to the writable addresses. Writing
//!   the goal position turns the torque on (as the AX/RX series do) and commands the plant's
//!   rudder: `linkage_ratio × angle of goal`, clipped to the angle limits, slewed at the moving
//!   speed when it is not 0 (0 = no limit; the plant applies the servo's own rate limit and the
//!   ±30° stop). Writes to read-only addresses are ignored and flagged with `range`. Torque
//!   enable 0 leaves the rudder free: it trails (commanded to 0).
//! - Ping (1) → status. Reset (6) → factory values (id 1).
//! - Status packets follow the status return level (0: ping only, 1: reads, 2: all); nothing
//!   answers a broadcast (254) or a sync write. Packets with a bad checksum are ignored.
//!
//! Faults: `stuck` jams the rudder where it is (the servo reports it truthfully); the protocol
//! has no floats, so `nan` does not apply.

use super::{Context, Emulator};
use crate::link::Tx;
use auv_wire::Decoded;
use auv_wire::dynamixel::{
    self, BROADCAST_ID, Instruction, InstructionDecoder, InstructionPacket, Params, StatusPacket,
    error,
};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[rudder]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RudderConfig {
    /// The servo's id at power-up (0..=253).
    pub id: u8,
    /// Rudder angle per servo angle (rad/rad); negative reverses the linkage.
    pub linkage_ratio: f64,
    /// Present load per u² δ (units per (m/s)² rad).
    pub load_per_u2_rad: f64,
}

impl Default for RudderConfig {
    fn default() -> Self {
        Self {
            id: 1,
            linkage_ratio: 1.0,
            load_per_u2_rad: 260.0,
        }
    }
}

const TABLE_LEN: usize = 50;
/// rad/s per speed unit: 0.111 rpm.
const RAD_S_PER_SPEED_UNIT: f64 = 0.111 * core::f64::consts::TAU / 60.0;

mod addr {
    pub const ID: usize = 3;
    pub const CW_LIMIT: usize = 6;
    pub const CCW_LIMIT: usize = 8;
    pub const STATUS_RETURN_LEVEL: usize = 16;
    pub const TORQUE_ENABLE: usize = 24;
    pub const CW_MARGIN: usize = 26;
    pub const GOAL: usize = 30;
    pub const SPEED: usize = 32;
    pub const PRESENT_POSITION: usize = 36;
    pub const PRESENT_SPEED: usize = 38;
    pub const PRESENT_LOAD: usize = 40;
    pub const REGISTERED: usize = 44;
    pub const MOVING: usize = 46;
}

fn factory_table(id: u8) -> [u8; TABLE_LEN] {
    let mut t = [0u8; TABLE_LEN];
    t[0] = 28; // model number, low byte
    t[2] = 36; // firmware
    t[addr::ID] = id;
    t[4] = 34; // 57 600 bd
    t[5] = 250; // return delay 500 µs
    t[addr::CW_LIMIT..addr::CW_LIMIT + 2].copy_from_slice(&0u16.to_le_bytes());
    t[addr::CCW_LIMIT..addr::CCW_LIMIT + 2].copy_from_slice(&1023u16.to_le_bytes());
    t[11] = 80; // temperature limit
    t[12] = 60; // low voltage limit
    t[13] = 190; // high voltage limit
    t[14..16].copy_from_slice(&1023u16.to_le_bytes()); // max torque
    t[addr::STATUS_RETURN_LEVEL] = 2;
    t[17] = 36; // alarm LED
    t[18] = 36; // alarm shutdown
    t[26] = 1; // CW compliance margin
    t[27] = 1; // CCW compliance margin
    t[28] = 32; // CW compliance slope
    t[29] = 32; // CCW compliance slope
    t[addr::GOAL..addr::GOAL + 2].copy_from_slice(&dynamixel::POSITION_CENTRE.to_le_bytes());
    t[34..36].copy_from_slice(&1023u16.to_le_bytes()); // torque limit
    t[42] = 120; // 12.0 V
    t[43] = 32; // °C
    t[48..50].copy_from_slice(&32u16.to_le_bytes()); // punch
    t
}

fn writable(address: usize) -> bool {
    matches!(address, 3..=9 | 11..=18 | 24..=35 | 47..=49)
}

/// The emulated RX-28.
pub struct RudderEmulator {
    decoder: InstructionDecoder,
    core: Core,
}

struct Core {
    config: RudderConfig,
    table: [u8; TABLE_LEN],
    /// A registered write waiting for Action: address and bytes.
    registered: Option<(u8, Params)>,
    /// Where the servo drives its horn now (servo rad about the centre).
    command_rad: f64,
    last_rudder_rad: Option<f64>,
    jammed_at_rad: Option<f64>,
    rejected: u64,
}

impl RudderEmulator {
    pub fn new(config: RudderConfig) -> Self {
        let table = factory_table(config.id);
        Self {
            decoder: InstructionDecoder::new(),
            core: Core {
                config,
                table,
                registered: None,
                command_rad: 0.0,
                last_rudder_rad: None,
                jammed_at_rad: None,
                rejected: 0,
            },
        }
    }

    /// The control table as it stands.
    pub fn table(&self) -> &[u8] {
        &self.core.table
    }

    /// Instructions that failed their checksum, framing or range checks.
    pub fn rejected(&self) -> u64 {
        self.core.rejected
    }
}

impl Emulator for RudderEmulator {
    fn device(&self) -> SimDevice {
        SimDevice::Rudder
    }

    fn receive(&mut self, bytes: &[u8], _cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        super::decode_each(&mut self.decoder, bytes, |result| {
            self.core.handle(result, tx)
        });
    }

    fn tick(&mut self, cx: &mut Context<'_>, _tx: &mut Tx<'_>) {
        self.core.drive(cx);
        self.core.refresh(cx);
    }
}

impl Core {
    fn u16_at(&self, address: usize) -> u16 {
        u16::from_le_bytes([self.table[address], self.table[address + 1]])
    }

    fn put_u16(&mut self, address: usize, value: u16) {
        self.table[address..address + 2].copy_from_slice(&value.to_le_bytes());
    }

    fn id(&self) -> u8 {
        self.table[addr::ID]
    }

    fn status(&self, error_bits: u8, params: &[u8], tx: &mut Tx<'_>) {
        let status = StatusPacket {
            id: self.id(),
            error: error_bits,
            params: Params::new(params).unwrap_or_default(),
        };
        tx.frame(|out| {
            let _ = dynamixel::encode_status(out, &status);
        });
    }

    /// Writes `data` at `address`; returns the error bits.
    fn write(&mut self, address: u8, data: &[u8]) -> u8 {
        let mut bits = 0;
        let start = usize::from(address);
        let goal_before = self.u16_at(addr::GOAL);
        let mut goal_written = false;
        for (i, &byte) in data.iter().enumerate() {
            let a = start + i;
            if a >= TABLE_LEN || !writable(a) {
                bits |= error::RANGE;
                continue;
            }
            self.table[a] = byte;
            goal_written |= a == addr::GOAL || a == addr::GOAL + 1;
        }
        if goal_written {
            // Writing a goal turns the torque on.
            self.table[addr::TORQUE_ENABLE] = 1;
            let goal = self.u16_at(addr::GOAL);
            let (cw, ccw) = (self.u16_at(addr::CW_LIMIT), self.u16_at(addr::CCW_LIMIT));
            if goal < cw || goal > ccw {
                bits |= error::ANGLE_LIMIT;
                self.put_u16(addr::GOAL, goal_before);
            }
        }
        self.table[addr::TORQUE_ENABLE] = self.table[addr::TORQUE_ENABLE].min(1);
        bits
    }

    fn handle(&mut self, result: Decoded<InstructionPacket>, tx: &mut Tx<'_>) {
        let packet = match result {
            Decoded::Frame(p) => p,
            Decoded::Rejected(_) => {
                self.rejected += 1;
                return;
            }
        };
        let broadcast = packet.id == BROADCAST_ID;
        if let Instruction::SyncWrite { address, .. } = packet.instruction {
            let id = self.id();
            let mine = packet
                .instruction
                .sync_entries()
                .find(|(entry_id, _)| *entry_id == id)
                .map(|(_, data)| Params::new(data).unwrap_or_default());
            if let Some(data) = mine {
                self.write(address, data.as_slice());
            }
            return;
        }
        if packet.id != self.id() && !broadcast {
            return;
        }
        let level = self.table[addr::STATUS_RETURN_LEVEL];
        let answer = |instruction_is_read: bool, is_ping: bool| {
            !broadcast && (is_ping || level >= 2 || (level == 1 && instruction_is_read))
        };
        match packet.instruction {
            Instruction::Ping => {
                if answer(false, true) {
                    self.status(0, &[], tx);
                }
            }
            Instruction::Read { address, length } => {
                if !answer(true, false) {
                    return;
                }
                let (a, n) = (usize::from(address), usize::from(length));
                match self.table.get(a..a + n) {
                    Some(bytes) => {
                        let mut params = [0u8; TABLE_LEN];
                        params[..n].copy_from_slice(bytes);
                        self.status(0, &params[..n], tx);
                    }
                    None => self.status(error::RANGE, &[], tx),
                }
            }
            Instruction::Write { address, data } => {
                let bits = self.write(address, data.as_slice());
                if answer(false, false) {
                    self.status(bits, &[], tx);
                }
            }
            Instruction::RegWrite { address, data } => {
                self.registered = Some((address, data));
                self.table[addr::REGISTERED] = 1;
                if answer(false, false) {
                    self.status(0, &[], tx);
                }
            }
            Instruction::Action => {
                let mut bits = 0;
                if let Some((address, data)) = self.registered.take() {
                    bits = self.write(address, data.as_slice());
                }
                self.table[addr::REGISTERED] = 0;
                if answer(false, false) {
                    self.status(bits, &[], tx);
                }
            }
            Instruction::Reset => {
                // The status comes from the id that was addressed, then the factory values.
                if answer(false, false) {
                    self.status(0, &[], tx);
                }
                self.table = factory_table(1);
                self.registered = None;
            }
            Instruction::SyncWrite { .. } => {}
        }
    }

    /// Moves the horn towards the goal and sets the plant's rudder command.
    fn drive(&mut self, cx: &mut Context<'_>) {
        let ratio = self.config.linkage_ratio;
        if cx.faults.is(SimFaultKind::Stuck) {
            let at = *self.jammed_at_rad.get_or_insert(cx.truth.rudder_rad);
            cx.inputs.rudder_cmd_rad = at;
            return;
        }
        self.jammed_at_rad = None;
        if self.table[addr::TORQUE_ENABLE] == 0 {
            // A free rudder trails behind the propeller.
            self.command_rad = cx.truth.rudder_rad / ratio;
            cx.inputs.rudder_cmd_rad = 0.0;
            return;
        }
        let goal = dynamixel::position_to_rad(self.u16_at(addr::GOAL));
        let speed = self.u16_at(addr::SPEED) & 0x03FF;
        if speed == 0 {
            self.command_rad = goal;
        } else {
            let step = f64::from(speed) * RAD_S_PER_SPEED_UNIT * cx.dt_s;
            self.command_rad += (goal - self.command_rad).clamp(-step, step);
        }
        cx.inputs.rudder_cmd_rad = self.command_rad * ratio;
    }

    /// The present-value registers from the plant.
    fn refresh(&mut self, cx: &Context<'_>) {
        let ratio = self.config.linkage_ratio;
        let rudder = cx.truth.rudder_rad;
        let servo = rudder / ratio;
        let position = dynamixel::rad_to_position(servo);
        self.put_u16(addr::PRESENT_POSITION, position);
        let rate = self
            .last_rudder_rad
            .map_or(0.0, |last| (rudder - last) / ratio / cx.dt_s.max(1e-6));
        self.last_rudder_rad = Some(rudder);
        self.put_u16(
            addr::PRESENT_SPEED,
            sign_magnitude(rate / RAD_S_PER_SPEED_UNIT),
        );
        let u = cx.truth.velocity_body_mps[0];
        // The water pushes the rudder back towards the centre: load against the deflection.
        let load = -self.config.load_per_u2_rad * u * u * servo;
        self.put_u16(addr::PRESENT_LOAD, sign_magnitude(load));
        let margin = u16::from(self.table[addr::CW_MARGIN].max(self.table[addr::CW_MARGIN + 1]));
        let goal = self.u16_at(addr::GOAL);
        let moving = self.table[addr::TORQUE_ENABLE] == 1 && goal.abs_diff(position) > margin;
        self.table[addr::MOVING] = u8::from(moving);
    }
}

/// A value as the RX-28's sign-magnitude 10-bit field: positive counter-clockwise, bit 10 set
/// for clockwise (negative).
fn sign_magnitude(value: f64) -> u16 {
    let magnitude = value.abs().round().min(1023.0) as u16;
    if value < 0.0 && magnitude > 0 {
        magnitude | 0x0400
    } else {
        magnitude
    }
}
