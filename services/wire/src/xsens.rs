//! Xsens MTi binary protocol ("Xbus"): raw messages, MTData2 and the start-up configuration.
//!
//! # Frame
//!
//! ```text
//! FA | FF (bus id) | MID | LEN | [EXT LEN u16 BE, when LEN = FF] | DATA (LEN bytes) | CS
//! ```
//!
//! The checksum makes the sum of every byte from `FF` through `CS` zero modulo 256. Check
//! vectors: GoToConfig `FA FF 30 00 D1`, GoToMeasurement `FA FF 10 00 F1`.
//!
//! # Supported
//!
//! - [`XsensDecoder`]: any message with bus id `FF` and up to [`MAX_PAYLOAD`] data bytes, as
//!   a raw [`Message`] (MID + payload). Both directions: the driver reads MTData2 and acks, the
//!   emulator reads GoToConfig, SetOutputConfiguration and GoToMeasurement requests.
//! - [`MtData2::parse`]: MTData2 (MID `0x36`) payloads, repeated `[u16 BE id][u8 size][data]`:
//!   packet counter (`0x1020`), sample time fine (`0x1060`), quaternion (`0x2010`), Euler angles
//!   (`0x2030`), acceleration (`0x4020`), rate of turn (`0x8020`), magnetic field (`0xC020`),
//!   status word (`0xE020`). Orientation items record their coordinate frame (id bits 2–3:
//!   ENU, NED, NWU). Unknown ids, and known ids in a number format other than float32 (id
//!   bits 0–1 not zero: fixed 12.20, fixed 16.32, float64), are skipped by their size; an item
//!   that runs past the payload is [`Reject::Framing`].
//! - [`OutputConfiguration`]: the SetOutputConfiguration (`0xC0`) payload and its ack (`0xC1`),
//!   repeated `[u16 BE data id][u16 BE output frequency Hz]` (`0xFFFF`: every packet).
//! - Encoders for any message, GoToConfig, GoToMeasurement, acks (MID + 1),
//!   SetOutputConfiguration and MTData2.
//!
//! # Not supported
//!
//! Bus ids other than `FF` (multi-device Xbus masters), payloads over [`MAX_PAYLOAD`], MTData
//! (the legacy MID `0x32` format), typed parsing of other configuration messages (they are raw
//! [`Message`]s).
//!
//! # Units
//!
//! Quaternion dimensionless (w, x, y, z); Euler angles in degrees as the device sends them
//! (roll, pitch, yaw); acceleration m/s²; rate of turn rad/s; magnetic field in arbitrary
//! units normalised to the local earth field; sample time fine in ticks of 100 µs (10 kHz).

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, EncodeError, Reject};

/// The largest payload this crate decodes or encodes (bytes).
pub const MAX_PAYLOAD: usize = 2048;
/// Header (`FA FF MID LEN` and an extended length) plus checksum.
const MAX_FRAME: usize = 6 + MAX_PAYLOAD + 1;

/// Message identifiers used here.
pub mod mid {
    /// Switch to configuration mode.
    pub const GO_TO_CONFIG: u8 = 0x30;
    /// Its acknowledgement.
    pub const GO_TO_CONFIG_ACK: u8 = 0x31;
    /// Switch to measurement mode.
    pub const GO_TO_MEASUREMENT: u8 = 0x10;
    /// Its acknowledgement.
    pub const GO_TO_MEASUREMENT_ACK: u8 = 0x11;
    /// Set the MTData2 output configuration.
    pub const SET_OUTPUT_CONFIGURATION: u8 = 0xC0;
    /// Its acknowledgement, carrying the configuration the device applied.
    pub const OUTPUT_CONFIGURATION: u8 = 0xC1;
    /// Measurement data, MTData2 format.
    pub const MT_DATA2: u8 = 0x36;
    /// Error report (one error-code byte).
    pub const ERROR: u8 = 0x42;
    /// Sent by the device after power-up.
    pub const WAKE_UP: u8 = 0x3E;
}

/// MTData2 data identifiers (float32 variants, ENU).
pub mod data_id {
    /// Packet counter, u16.
    pub const PACKET_COUNTER: u16 = 0x1020;
    /// Sample time fine, u32, 10 kHz ticks.
    pub const SAMPLE_TIME_FINE: u16 = 0x1060;
    /// Orientation quaternion, 4 numbers.
    pub const QUATERNION: u16 = 0x2010;
    /// Orientation Euler angles, 3 numbers, degrees.
    pub const EULER_ANGLES: u16 = 0x2030;
    /// Calibrated acceleration, 3 numbers, m/s².
    pub const ACCELERATION: u16 = 0x4020;
    /// Calibrated rate of turn, 3 numbers, rad/s.
    pub const RATE_OF_TURN: u16 = 0x8020;
    /// Calibrated magnetic field, 3 numbers, a.u.
    pub const MAGNETIC_FIELD: u16 = 0xC020;
    /// Status word, u32.
    pub const STATUS_WORD: u16 = 0xE020;
    /// Mask of the number-format bits (0 float32, 1 fixed 12.20, 2 fixed 16.32, 3 float64).
    pub const FORMAT_MASK: u16 = 0x0003;
    /// Mask of the coordinate-frame bits (0 ENU, 4 NED, 8 NWU).
    pub const FRAME_MASK: u16 = 0x000C;
}

/// One raw message: MID and payload.
#[derive(Clone, Copy)]
pub struct Message {
    mid: u8,
    len: u16,
    payload: [u8; MAX_PAYLOAD],
}

impl Message {
    /// A message; `None` if the payload is longer than [`MAX_PAYLOAD`].
    pub fn new(mid: u8, payload: &[u8]) -> Option<Self> {
        let mut m = Message {
            mid,
            len: u16::try_from(payload.len()).ok()?,
            payload: [0; MAX_PAYLOAD],
        };
        m.payload.get_mut(..payload.len())?.copy_from_slice(payload);
        Some(m)
    }

    /// The message identifier.
    pub fn mid(&self) -> u8 {
        self.mid
    }

    /// The payload.
    pub fn payload(&self) -> &[u8] {
        &self.payload[..usize::from(self.len).min(MAX_PAYLOAD)]
    }
}

impl PartialEq for Message {
    fn eq(&self, other: &Self) -> bool {
        self.mid == other.mid && self.payload() == other.payload()
    }
}

impl Eq for Message {}

impl core::fmt::Debug for Message {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Message")
            .field("mid", &format_args!("{:#04x}", self.mid))
            .field("payload", &self.payload())
            .finish()
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct XsensFramer;

impl Framer for XsensFramer {
    type Frame = Message;

    fn is_start(&self, byte: u8) -> bool {
        byte == 0xFA
    }

    fn step(&self, buf: &[u8]) -> Step<Message> {
        match buf.get(1) {
            None => return Step::NeedMore,
            Some(0xFF) => {}
            Some(_) => return Step::Skip,
        }
        let Some(&len) = buf.get(3) else {
            return Step::NeedMore;
        };
        let (header, plen) = if len == 0xFF {
            let (Some(&hi), Some(&lo)) = (buf.get(4), buf.get(5)) else {
                return Step::NeedMore;
            };
            (6, usize::from(u16::from_be_bytes([hi, lo])))
        } else {
            (4, usize::from(len))
        };
        if plen > MAX_PAYLOAD {
            return Step::Bad(Reject::Framing);
        }
        let total = header + plen + 1;
        let Some(frame) = buf.get(..total) else {
            return Step::NeedMore;
        };
        if crate::checksum::sum8(&frame[1..]) != 0 {
            return Step::Bad(Reject::Checksum);
        }
        match Message::new(frame[2], &frame[header..total - 1]) {
            Some(m) => Step::Done(total, Decoded::Frame(m)),
            None => Step::Done(total, Decoded::Rejected(Reject::Framing)),
        }
    }
}

scanner_decoder!(
    /// Incremental Xsens decoder yielding raw [`Message`]s (see the module documentation).
    XsensDecoder,
    XsensFramer,
    Message,
    MAX_FRAME
);

impl XsensDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(XsensFramer),
        }
    }
}

impl Default for XsensDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Appends a message with any MID and payload.
pub fn encode_message(out: &mut Vec<u8>, mid: u8, payload: &[u8]) -> Result<(), EncodeError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(EncodeError::TooLong);
    }
    let start = out.len();
    out.extend_from_slice(&[0xFA, 0xFF, mid]);
    if payload.len() < 0xFF {
        out.push(payload.len() as u8);
    } else {
        out.push(0xFF);
        out.extend_from_slice(&(payload.len() as u16).to_be_bytes());
    }
    out.extend_from_slice(payload);
    let sum = crate::checksum::sum8(out.get(start + 1..).unwrap_or(&[]));
    out.push(sum.wrapping_neg());
    Ok(())
}

/// Appends a message with an empty payload (never fails).
fn encode_empty(out: &mut Vec<u8>, mid: u8) {
    // An empty payload always fits.
    let _ = encode_message(out, mid, &[]);
}

/// Appends GoToConfig (`FA FF 30 00 D1`).
pub fn encode_go_to_config(out: &mut Vec<u8>) {
    encode_empty(out, mid::GO_TO_CONFIG);
}

/// Appends GoToMeasurement (`FA FF 10 00 F1`).
pub fn encode_go_to_measurement(out: &mut Vec<u8>) {
    encode_empty(out, mid::GO_TO_MEASUREMENT);
}

/// Appends the acknowledgement of a request: MID + 1, with `payload` (empty for GoToConfig
/// and GoToMeasurement; the applied configuration for SetOutputConfiguration).
pub fn encode_ack(out: &mut Vec<u8>, request_mid: u8, payload: &[u8]) -> Result<(), EncodeError> {
    encode_message(out, request_mid.wrapping_add(1), payload)
}

/// Appends SetOutputConfiguration with these entries.
pub fn encode_set_output_configuration(
    out: &mut Vec<u8>,
    entries: &[OutputEntry],
) -> Result<(), EncodeError> {
    let config = OutputConfiguration::new(entries).ok_or(EncodeError::TooLong)?;
    let mut payload = [0u8; 4 * MAX_OUTPUT_ENTRIES];
    let n = config.write_payload(&mut payload);
    encode_message(out, mid::SET_OUTPUT_CONFIGURATION, &payload[..n])
}

/// Appends an MTData2 message carrying the fields of `data` that are set.
pub fn encode_mtdata2(out: &mut Vec<u8>, data: &MtData2) {
    let mut payload = [0u8; MTDATA2_MAX_ENCODED];
    let n = data.write_payload(&mut payload);
    // At most MTDATA2_MAX_ENCODED bytes, well under MAX_PAYLOAD.
    let _ = encode_message(out, mid::MT_DATA2, &payload[..n]);
}

/// One output-configuration entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct OutputEntry {
    /// MTData2 data identifier, format and frame bits included.
    pub data_id: u16,
    /// Output frequency, Hz (`0xFFFF`: with every packet).
    pub frequency_hz: u16,
}

/// Most entries in an [`OutputConfiguration`].
pub const MAX_OUTPUT_ENTRIES: usize = 32;

/// A SetOutputConfiguration / OutputConfiguration payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputConfiguration {
    entries: [OutputEntry; MAX_OUTPUT_ENTRIES],
    len: u8,
}

impl OutputConfiguration {
    /// A configuration; `None` with more than [`MAX_OUTPUT_ENTRIES`] entries.
    pub fn new(entries: &[OutputEntry]) -> Option<Self> {
        let mut c = OutputConfiguration {
            entries: [OutputEntry::default(); MAX_OUTPUT_ENTRIES],
            len: u8::try_from(entries.len()).ok()?,
        };
        c.entries.get_mut(..entries.len())?.copy_from_slice(entries);
        Some(c)
    }

    /// The entries.
    pub fn entries(&self) -> &[OutputEntry] {
        &self.entries[..usize::from(self.len).min(MAX_OUTPUT_ENTRIES)]
    }

    /// Parses a payload of 4-byte entries.
    pub fn parse(payload: &[u8]) -> Result<Self, Reject> {
        if !payload.len().is_multiple_of(4) || payload.len() / 4 > MAX_OUTPUT_ENTRIES {
            return Err(Reject::Framing);
        }
        let mut c = OutputConfiguration {
            entries: [OutputEntry::default(); MAX_OUTPUT_ENTRIES],
            len: (payload.len() / 4) as u8,
        };
        for (slot, chunk) in c.entries.iter_mut().zip(payload.chunks_exact(4)) {
            *slot = OutputEntry {
                data_id: u16::from_be_bytes([chunk[0], chunk[1]]),
                frequency_hz: u16::from_be_bytes([chunk[2], chunk[3]]),
            };
        }
        Ok(c)
    }

    /// Writes the payload into `buf` (at least `4 * entries` long); returns its length.
    fn write_payload(&self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        for (e, chunk) in self.entries().iter().zip(buf.chunks_exact_mut(4)) {
            chunk[..2].copy_from_slice(&e.data_id.to_be_bytes());
            chunk[2..].copy_from_slice(&e.frequency_hz.to_be_bytes());
            n += 4;
        }
        n
    }

    /// Appends the payload to `out` (for an ack, say).
    pub fn encode_payload(&self, out: &mut Vec<u8>) {
        let mut buf = [0u8; 4 * MAX_OUTPUT_ENTRIES];
        let n = self.write_payload(&mut buf);
        out.extend_from_slice(&buf[..n]);
    }
}

/// The coordinate frame of an orientation output (id bits 2–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CoordFrame {
    /// East-north-up (bits 00), the default.
    #[default]
    Enu,
    /// North-east-down (bits 01).
    Ned,
    /// North-west-up (bits 10).
    Nwu,
}

impl CoordFrame {
    fn bits(self) -> u16 {
        match self {
            CoordFrame::Enu => 0x0,
            CoordFrame::Ned => 0x4,
            CoordFrame::Nwu => 0x8,
        }
    }

    fn from_id(id: u16) -> Result<Self, Reject> {
        match id & data_id::FRAME_MASK {
            0x0 => Ok(CoordFrame::Enu),
            0x4 => Ok(CoordFrame::Ned),
            0x8 => Ok(CoordFrame::Nwu),
            _ => Err(Reject::Framing),
        }
    }
}

/// Orientation as a unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quaternion {
    /// Components w, x, y, z (dimensionless).
    pub wxyz: [f32; 4],
    /// The frame the orientation is expressed in.
    pub frame: CoordFrame,
}

/// Orientation as Euler angles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Euler {
    /// Roll, pitch, yaw in degrees, as the device sends them.
    pub roll_pitch_yaw_deg: [f32; 3],
    /// The frame the orientation is expressed in.
    pub frame: CoordFrame,
}

impl Euler {
    /// Roll, pitch, yaw in radians.
    pub fn roll_pitch_yaw_rad(&self) -> [f64; 3] {
        self.roll_pitch_yaw_deg.map(|d| f64::from(d).to_radians())
    }
}

/// The MTData2 items this crate reads; each is `None` when absent from the message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MtData2 {
    /// Packet counter (wraps at 65536).
    pub packet_counter: Option<u16>,
    /// Sample time fine: ticks of 100 µs (10 kHz) since power-up.
    pub sample_time_fine: Option<u32>,
    /// Orientation quaternion.
    pub quaternion: Option<Quaternion>,
    /// Orientation Euler angles.
    pub euler: Option<Euler>,
    /// Calibrated acceleration in the sensor frame, m/s².
    pub acceleration_mps2: Option<[f32; 3]>,
    /// Calibrated rate of turn in the sensor frame, rad/s.
    pub rate_of_turn_radps: Option<[f32; 3]>,
    /// Calibrated magnetic field in the sensor frame, arbitrary units (earth field ≈ 1).
    pub magnetic_field_au: Option<[f32; 3]>,
    /// Status word (filter valid, clipping flags, …; bit layout per Xsens).
    pub status_word: Option<u32>,
}

/// Largest payload [`MtData2::write_payload`] produces: 8 items, 3 header bytes each.
const MTDATA2_MAX_ENCODED: usize = 8 * 3 + 2 + 4 + 16 + 12 + 12 + 12 + 12 + 4;

fn floats<const N: usize>(data: &[u8]) -> Result<[f32; N], Reject> {
    if data.len() != 4 * N {
        return Err(Reject::Framing);
    }
    let mut v = [0f32; N];
    for (slot, c) in v.iter_mut().zip(data.chunks_exact(4)) {
        *slot = f32::from_be_bytes([c[0], c[1], c[2], c[3]]);
    }
    Ok(v)
}

fn all_within(v: &[f32], limit: f32) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= limit)
}

impl MtData2 {
    /// Sample time fine in seconds since power-up.
    pub fn sample_time_s(&self) -> Option<f64> {
        self.sample_time_fine.map(|t| f64::from(t) * 1e-4)
    }

    /// Parses an MTData2 payload. Structure errors are [`Reject::Framing`]; NaN, infinities
    /// and impossible values are [`Reject::Range`]: a quaternion whose norm is not within 0.05
    /// of 1, roll or yaw outside ±180° (yaw up to 360°), pitch outside ±90°, an acceleration
    /// component above 1000 m/s², a rate above 100 rad/s, a field above 100 a.u.
    pub fn parse(payload: &[u8]) -> Result<Self, Reject> {
        let mut d = MtData2::default();
        let mut rest = payload;
        while !rest.is_empty() {
            let [hi, lo, size, tail @ ..] = rest else {
                return Err(Reject::Framing);
            };
            let id = u16::from_be_bytes([*hi, *lo]);
            let size = usize::from(*size);
            let (data, next) = (tail.get(..size), tail.get(size..));
            let (Some(data), Some(next)) = (data, next) else {
                return Err(Reject::Framing);
            };
            rest = next;
            let float = id & data_id::FORMAT_MASK == 0;
            match (id & !(data_id::FORMAT_MASK | data_id::FRAME_MASK), float) {
                _ if id == data_id::PACKET_COUNTER => {
                    let [a, b] = data else {
                        return Err(Reject::Framing);
                    };
                    d.packet_counter = Some(u16::from_be_bytes([*a, *b]));
                }
                _ if id == data_id::SAMPLE_TIME_FINE => {
                    let [a, b, c, e] = data else {
                        return Err(Reject::Framing);
                    };
                    d.sample_time_fine = Some(u32::from_be_bytes([*a, *b, *c, *e]));
                }
                _ if id == data_id::STATUS_WORD => {
                    let [a, b, c, e] = data else {
                        return Err(Reject::Framing);
                    };
                    d.status_word = Some(u32::from_be_bytes([*a, *b, *c, *e]));
                }
                (data_id::QUATERNION, true) => {
                    d.quaternion = Some(Quaternion {
                        wxyz: floats(data)?,
                        frame: CoordFrame::from_id(id)?,
                    });
                }
                (data_id::EULER_ANGLES, true) => {
                    d.euler = Some(Euler {
                        roll_pitch_yaw_deg: floats(data)?,
                        frame: CoordFrame::from_id(id)?,
                    });
                }
                (data_id::ACCELERATION, true) if id & data_id::FRAME_MASK == 0 => {
                    d.acceleration_mps2 = Some(floats(data)?);
                }
                (data_id::RATE_OF_TURN, true) if id & data_id::FRAME_MASK == 0 => {
                    d.rate_of_turn_radps = Some(floats(data)?);
                }
                (data_id::MAGNETIC_FIELD, true) if id & data_id::FRAME_MASK == 0 => {
                    d.magnetic_field_au = Some(floats(data)?);
                }
                // Unknown item, or a format we do not read: skipped by its size.
                _ => {}
            }
        }
        d.check()?;
        Ok(d)
    }

    fn check(&self) -> Result<(), Reject> {
        if let Some(q) = &self.quaternion {
            let norm2: f32 = q.wxyz.iter().map(|c| c * c).sum();
            if !all_within(&q.wxyz, 1.1) || !((0.95 * 0.95)..=(1.05 * 1.05)).contains(&norm2) {
                return Err(Reject::Range);
            }
        }
        if let Some(e) = &self.euler {
            let [r, p, y] = e.roll_pitch_yaw_deg;
            let ok = all_within(&e.roll_pitch_yaw_deg, 360.0)
                && r.abs() <= 180.0
                && p.abs() <= 90.0
                && (-180.0..=360.0).contains(&y);
            if !ok {
                return Err(Reject::Range);
            }
        }
        let vectors = [
            (self.acceleration_mps2, 1000.0),
            (self.rate_of_turn_radps, 100.0),
            (self.magnetic_field_au, 100.0),
        ];
        for (v, limit) in vectors {
            if let Some(v) = v
                && !all_within(&v, limit)
            {
                return Err(Reject::Range);
            }
        }
        Ok(())
    }

    /// Writes the payload into `buf` (at least [`MTDATA2_MAX_ENCODED`] long) in the order
    /// counter, time, quaternion, Euler, acceleration, rate, field, status; returns its length.
    fn write_payload(&self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        let mut item = |id: u16, data: &[u8]| {
            if let Some(dst) = buf.get_mut(n..n + 3 + data.len()) {
                dst[..2].copy_from_slice(&id.to_be_bytes());
                dst[2] = data.len() as u8;
                dst[3..].copy_from_slice(data);
                n += 3 + data.len();
            }
        };
        fn be<const N: usize, const B: usize>(v: [f32; N]) -> [u8; B] {
            let mut out = [0u8; B];
            for (c, x) in out.chunks_exact_mut(4).zip(v) {
                c.copy_from_slice(&x.to_be_bytes());
            }
            out
        }
        if let Some(c) = self.packet_counter {
            item(data_id::PACKET_COUNTER, &c.to_be_bytes());
        }
        if let Some(t) = self.sample_time_fine {
            item(data_id::SAMPLE_TIME_FINE, &t.to_be_bytes());
        }
        if let Some(q) = self.quaternion {
            item(data_id::QUATERNION | q.frame.bits(), &be::<4, 16>(q.wxyz));
        }
        if let Some(e) = self.euler {
            item(
                data_id::EULER_ANGLES | e.frame.bits(),
                &be::<3, 12>(e.roll_pitch_yaw_deg),
            );
        }
        if let Some(a) = self.acceleration_mps2 {
            item(data_id::ACCELERATION, &be::<3, 12>(a));
        }
        if let Some(w) = self.rate_of_turn_radps {
            item(data_id::RATE_OF_TURN, &be::<3, 12>(w));
        }
        if let Some(m) = self.magnetic_field_au {
            item(data_id::MAGNETIC_FIELD, &be::<3, 12>(m));
        }
        if let Some(s) = self.status_word {
            item(data_id::STATUS_WORD, &s.to_be_bytes());
        }
        n
    }

    /// Appends the MTData2 payload (without framing) to `out`.
    pub fn encode_payload(&self, out: &mut Vec<u8>) {
        let mut buf = [0u8; MTDATA2_MAX_ENCODED];
        let n = self.write_payload(&mut buf);
        out.extend_from_slice(&buf[..n]);
    }
}
