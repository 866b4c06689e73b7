//! Blue Robotics Ping protocol, with the Ping360 scanning-sonar messages, both directions.
//!
//! # Frame
//!
//! ```text
//! 'B' 'R' | payload length u16 | message id u16 | source u8 | destination u8 | payload | checksum u16
//! ```
//!
//! Little-endian throughout; the checksum is the sum of every byte before it, modulo 65536.
//! Check vector: general_request for message 1211, `42 52 02 00 06 00 00 00 bb 04 5b 01`.
//!
//! # Supported
//!
//! Common: ack (1), nack (2), device_information (4), protocol_version (5),
//! general_request (6). Ping360: device_data (2300), auto_device_data (2301), reset (2600),
//! transducer (2601), auto_transmit (2602), motor_off (2903). Field layouts follow the
//! protocol's JSON definitions (`bluerobotics/ping-protocol`, `src/definitions/*.json`). Any
//! other id with a correct checksum is [`Message::Other`]. Encoders and decoders for every
//! message, so the driver and the emulator share them.
//!
//! Range checks: an angle (gradians) of 400 or more, a gain setting above 2, a `transmit`
//! flag other than 0/1, a sample count above [`MAX_SAMPLES`] are [`Reject::Range`]; a
//! payload whose length does not match its message is [`Reject::Framing`].
//!
//! # Not supported
//!
//! Ping1D and other devices' messages (they are `Other`), samples beyond [`MAX_SAMPLES`]
//! per ping, nack texts beyond [`MAX_TEXT`] bytes (rejected as [`Reject::Framing`]).
//!
//! # Units
//!
//! Angles in gradians (400 per turn) as sent, with [`gradians_to_rad`] and
//! [`rad_to_gradians`]; transmit duration µs; sample period in 25 ns ticks; frequency kHz;
//! [`sample_range_m`] gives the range of a sample.

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, EncodeError, Reject};

/// Most samples in one device_data (the Ping360 supports 200..=1200).
pub const MAX_SAMPLES: usize = 1200;
/// Longest nack text kept.
pub const MAX_TEXT: usize = 128;
/// Longest payload accepted: auto_device_data with [`MAX_SAMPLES`] samples.
pub const MAX_PAYLOAD: usize = 20 + MAX_SAMPLES;
const MAX_FRAME: usize = 8 + MAX_PAYLOAD + 2;
/// Speed of sound assumed when none is measured, m/s.
pub const DEFAULT_SPEED_OF_SOUND_MPS: f64 = 1500.0;
/// Duration of one sample-period tick, s.
pub const SAMPLE_PERIOD_TICK_S: f64 = 25e-9;
/// Gradians per turn.
pub const GRADIANS_PER_TURN: u16 = 400;

/// Message ids.
pub mod id {
    /// Acknowledged.
    pub const ACK: u16 = 1;
    /// Not acknowledged.
    pub const NACK: u16 = 2;
    /// Device information.
    pub const DEVICE_INFORMATION: u16 = 4;
    /// Protocol version.
    pub const PROTOCOL_VERSION: u16 = 5;
    /// Request a message.
    pub const GENERAL_REQUEST: u16 = 6;
    /// One ping's data.
    pub const DEVICE_DATA: u16 = 2300;
    /// One ping's data in auto-transmit mode.
    pub const AUTO_DEVICE_DATA: u16 = 2301;
    /// Reset.
    pub const RESET: u16 = 2600;
    /// Move the transducer and (optionally) ping.
    pub const TRANSDUCER: u16 = 2601;
    /// Scan a sector continuously.
    pub const AUTO_TRANSMIT: u16 = 2602;
    /// Switch the stepper motor off.
    pub const MOTOR_OFF: u16 = 2903;
}

/// The range of sample `i`, m: `i × sample_period × 25 ns × c / 2`.
pub fn sample_range_m(i: usize, sample_period_ticks: u16, speed_of_sound_mps: f64) -> f64 {
    i as f64 * f64::from(sample_period_ticks) * SAMPLE_PERIOD_TICK_S * speed_of_sound_mps / 2.0
}

/// Gradians (400 per turn) to radians.
pub fn gradians_to_rad(gradians: f64) -> f64 {
    gradians * core::f64::consts::TAU / f64::from(GRADIANS_PER_TURN)
}

/// Radians to the nearest whole gradian in 0..400.
pub fn rad_to_gradians(rad: f64) -> u16 {
    let g = (rad * f64::from(GRADIANS_PER_TURN) / core::f64::consts::TAU).round();
    if !g.is_finite() {
        return 0;
    }
    g.rem_euclid(f64::from(GRADIANS_PER_TURN)) as u16 % GRADIANS_PER_TURN
}

/// The ping settings shared by transducer, device_data and their auto variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PingSettings {
    /// Operating mode (1 for Ping360).
    pub mode: u8,
    /// Analog gain: 0 low, 1 normal, 2 high.
    pub gain_setting: u8,
    /// Head angle, gradians 0..400 (unused in auto_transmit, which has a sector instead).
    pub angle_grad: u16,
    /// Transmit duration, µs (1..=1000).
    pub transmit_duration_us: u16,
    /// Sample period, 25 ns ticks (80..=40000).
    pub sample_period_ticks: u16,
    /// Transmit frequency, kHz (500..=1000).
    pub transmit_frequency_khz: u16,
    /// Samples per ping (200..=1200).
    pub number_of_samples: u16,
}

impl PingSettings {
    /// Sample period in seconds.
    pub fn sample_period_s(&self) -> f64 {
        f64::from(self.sample_period_ticks) * SAMPLE_PERIOD_TICK_S
    }

    /// The range of sample `i` at speed of sound `c`, m.
    pub fn sample_range_m(&self, i: usize, c: f64) -> f64 {
        sample_range_m(i, self.sample_period_ticks, c)
    }

    fn check(&self, with_angle: bool) -> Result<(), Reject> {
        if self.gain_setting > 2
            || (with_angle && self.angle_grad >= GRADIANS_PER_TURN)
            || usize::from(self.number_of_samples) > MAX_SAMPLES
        {
            return Err(Reject::Range);
        }
        Ok(())
    }
}

/// Up to `N` bytes held inline, so that decoding never allocates.
#[derive(Clone, Copy)]
struct Inline<const N: usize> {
    bytes: [u8; N],
    len: u16,
}

impl<const N: usize> Inline<N> {
    fn new(bytes: &[u8]) -> Option<Self> {
        let mut inline = Self {
            bytes: [0; N],
            len: u16::try_from(bytes.len()).ok()?,
        };
        inline.bytes.get_mut(..bytes.len())?.copy_from_slice(bytes);
        Some(inline)
    }

    fn get(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len).min(N)]
    }
}

impl<const N: usize> Default for Inline<N> {
    fn default() -> Self {
        Self {
            bytes: [0; N],
            len: 0,
        }
    }
}

impl<const N: usize> PartialEq for Inline<N> {
    fn eq(&self, other: &Self) -> bool {
        self.get() == other.get()
    }
}

impl<const N: usize> Eq for Inline<N> {}

/// The echo samples of one ping.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct Samples(Inline<MAX_SAMPLES>);

impl Samples {
    /// Samples from `bytes`; `None` if more than [`MAX_SAMPLES`].
    pub fn new(bytes: &[u8]) -> Option<Self> {
        Inline::new(bytes).map(Self)
    }

    /// The samples, nearest first (return strength, 0..=255).
    pub fn as_slice(&self) -> &[u8] {
        self.0.get()
    }
}

impl core::fmt::Debug for Samples {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Samples({} bytes)", self.as_slice().len())
    }
}

/// The automatic-scan sector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Sector {
    /// First angle of the sector, gradians.
    pub start_angle_grad: u16,
    /// Last angle of the sector, gradians.
    pub stop_angle_grad: u16,
    /// Motor steps (0.9° each) between pings, 1..=10.
    pub num_steps: u8,
    /// Extra delay between pings, ms (0..=100).
    pub delay_ms: u8,
}

impl Sector {
    fn check(&self) -> Result<(), Reject> {
        if self.start_angle_grad >= GRADIANS_PER_TURN || self.stop_angle_grad >= GRADIANS_PER_TURN {
            return Err(Reject::Range);
        }
        Ok(())
    }
}

/// A nack's text.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Text(Inline<MAX_TEXT>);

impl Text {
    /// Text from bytes; `None` if longer than [`MAX_TEXT`].
    pub fn new(bytes: &[u8]) -> Option<Self> {
        Inline::new(bytes).map(Self)
    }

    /// The text's bytes (ASCII, not necessarily NUL-terminated).
    pub fn as_bytes(&self) -> &[u8] {
        self.0.get()
    }
}

impl core::fmt::Debug for Text {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "\"{}\"", self.as_bytes().escape_ascii())
    }
}

/// A Ping protocol message.
// device_data carries its samples inline so that decoding never allocates; the size
// difference between variants is intended.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    /// 1: the request with this id succeeded.
    Ack {
        /// The acknowledged message id.
        acked_id: u16,
    },
    /// 2: the request with this id failed.
    Nack {
        /// The refused message id.
        nacked_id: u16,
        /// Why.
        text: Text,
    },
    /// 4: device information.
    DeviceInformation {
        /// 0 unknown, 1 Ping echosounder, 2 Ping360.
        device_type: u8,
        /// Hardware revision.
        device_revision: u8,
        /// Firmware major, minor, patch.
        firmware_version: [u8; 3],
    },
    /// 5: protocol version (major, minor, patch).
    ProtocolVersion {
        /// Major, minor, patch.
        version: [u8; 3],
    },
    /// 6: ask the device to send the message with this id.
    GeneralRequest {
        /// The requested message id.
        requested_id: u16,
    },
    /// 2300: one ping.
    DeviceData {
        /// The settings the data was taken with.
        settings: PingSettings,
        /// The echo.
        samples: Samples,
    },
    /// 2301: one ping in auto-transmit mode.
    AutoDeviceData {
        /// The settings the data was taken with.
        settings: PingSettings,
        /// The sector being scanned.
        sector: Sector,
        /// The echo.
        samples: Samples,
    },
    /// 2600: reset.
    Reset {
        /// 0 skip the bootloader, 1 run it.
        bootloader: u8,
    },
    /// 2601: move to `settings.angle_grad` and, if `transmit`, ping.
    Transducer {
        /// The settings to apply.
        settings: PingSettings,
        /// Whether to transmit (ping) after moving.
        transmit: bool,
    },
    /// 2602: scan a sector continuously (`settings.angle_grad` unused).
    AutoTransmit {
        /// The settings to apply.
        settings: PingSettings,
        /// The sector to scan.
        sector: Sector,
    },
    /// 2903: switch the motor off.
    MotorOff,
    /// A message this module does not parse; its checksum was correct.
    Other {
        /// Message id.
        id: u16,
        /// Payload length.
        payload_len: u16,
    },
}

impl Message {
    /// The message id.
    pub fn id(&self) -> u16 {
        match self {
            Message::Ack { .. } => id::ACK,
            Message::Nack { .. } => id::NACK,
            Message::DeviceInformation { .. } => id::DEVICE_INFORMATION,
            Message::ProtocolVersion { .. } => id::PROTOCOL_VERSION,
            Message::GeneralRequest { .. } => id::GENERAL_REQUEST,
            Message::DeviceData { .. } => id::DEVICE_DATA,
            Message::AutoDeviceData { .. } => id::AUTO_DEVICE_DATA,
            Message::Reset { .. } => id::RESET,
            Message::Transducer { .. } => id::TRANSDUCER,
            Message::AutoTransmit { .. } => id::AUTO_TRANSMIT,
            Message::MotorOff => id::MOTOR_OFF,
            Message::Other { id, .. } => *id,
        }
    }
}

/// One frame: who sent it to whom, and what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packet {
    /// Source device id (0 is the host by convention).
    pub src: u8,
    /// Destination device id.
    pub dst: u8,
    /// The message.
    pub message: Message,
}

/// A little-endian reader over a payload.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn u8(&mut self) -> Result<u8, Reject> {
        let (&b, rest) = self.0.split_first().ok_or(Reject::Framing)?;
        self.0 = rest;
        Ok(b)
    }
    fn u16(&mut self) -> Result<u16, Reject> {
        Ok(u16::from_le_bytes([self.u8()?, self.u8()?]))
    }
    fn end(&self) -> Result<(), Reject> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(Reject::Framing)
        }
    }
    fn samples(&mut self) -> Result<Samples, Reject> {
        let n = usize::from(self.u16()?);
        let data = self.0.get(..n).ok_or(Reject::Framing)?;
        self.0 = &self.0[n..];
        Samples::new(data).ok_or(Reject::Framing)
    }
}

fn parse(id: u16, payload: &[u8]) -> Result<Message, Reject> {
    let mut r = Reader(payload);
    let m = match id {
        id::ACK => Message::Ack { acked_id: r.u16()? },
        id::NACK => {
            let nacked_id = r.u16()?;
            let text = Text::new(r.0).ok_or(Reject::Framing)?;
            r.0 = &[];
            Message::Nack { nacked_id, text }
        }
        id::DEVICE_INFORMATION => {
            let m = Message::DeviceInformation {
                device_type: r.u8()?,
                device_revision: r.u8()?,
                firmware_version: [r.u8()?, r.u8()?, r.u8()?],
            };
            r.u8()?; // reserved
            m
        }
        id::PROTOCOL_VERSION => {
            let m = Message::ProtocolVersion {
                version: [r.u8()?, r.u8()?, r.u8()?],
            };
            r.u8()?; // reserved
            m
        }
        id::GENERAL_REQUEST => Message::GeneralRequest {
            requested_id: r.u16()?,
        },
        id::DEVICE_DATA => {
            let settings = PingSettings {
                mode: r.u8()?,
                gain_setting: r.u8()?,
                angle_grad: r.u16()?,
                transmit_duration_us: r.u16()?,
                sample_period_ticks: r.u16()?,
                transmit_frequency_khz: r.u16()?,
                number_of_samples: r.u16()?,
            };
            let samples = r.samples()?;
            settings.check(true)?;
            Message::DeviceData { settings, samples }
        }
        id::AUTO_DEVICE_DATA => {
            let (mode, gain_setting, angle_grad) = (r.u8()?, r.u8()?, r.u16()?);
            let (td, sp, tf) = (r.u16()?, r.u16()?, r.u16()?);
            let sector = Sector {
                start_angle_grad: r.u16()?,
                stop_angle_grad: r.u16()?,
                num_steps: r.u8()?,
                delay_ms: r.u8()?,
            };
            let settings = PingSettings {
                mode,
                gain_setting,
                angle_grad,
                transmit_duration_us: td,
                sample_period_ticks: sp,
                transmit_frequency_khz: tf,
                number_of_samples: r.u16()?,
            };
            let samples = r.samples()?;
            settings.check(true)?;
            sector.check()?;
            Message::AutoDeviceData {
                settings,
                sector,
                samples,
            }
        }
        id::RESET => {
            let m = Message::Reset {
                bootloader: r.u8()?,
            };
            r.u8()?; // reserved
            m
        }
        id::TRANSDUCER => {
            let settings = PingSettings {
                mode: r.u8()?,
                gain_setting: r.u8()?,
                angle_grad: r.u16()?,
                transmit_duration_us: r.u16()?,
                sample_period_ticks: r.u16()?,
                transmit_frequency_khz: r.u16()?,
                number_of_samples: r.u16()?,
            };
            let transmit = match r.u8()? {
                0 => false,
                1 => true,
                _ => return Err(Reject::Range),
            };
            r.u8()?; // reserved
            r.end()?;
            settings.check(true)?;
            Message::Transducer { settings, transmit }
        }
        id::AUTO_TRANSMIT => {
            let (mode, gain_setting) = (r.u8()?, r.u8()?);
            let settings = PingSettings {
                mode,
                gain_setting,
                angle_grad: 0,
                transmit_duration_us: r.u16()?,
                sample_period_ticks: r.u16()?,
                transmit_frequency_khz: r.u16()?,
                number_of_samples: r.u16()?,
            };
            let sector = Sector {
                start_angle_grad: r.u16()?,
                stop_angle_grad: r.u16()?,
                num_steps: r.u8()?,
                delay_ms: r.u8()?,
            };
            settings.check(false)?;
            sector.check()?;
            Message::AutoTransmit { settings, sector }
        }
        id::MOTOR_OFF => Message::MotorOff,
        other => {
            return Ok(Message::Other {
                id: other,
                payload_len: payload.len() as u16,
            });
        }
    };
    r.end()?;
    Ok(m)
}

#[derive(Debug, Clone, Copy, Default)]
struct PingFramer;

impl Framer for PingFramer {
    type Frame = Packet;

    fn is_start(&self, byte: u8) -> bool {
        byte == b'B'
    }

    fn step(&self, buf: &[u8]) -> Step<Packet> {
        match buf.get(1) {
            None => return Step::NeedMore,
            Some(b'R') => {}
            Some(_) => return Step::Skip,
        }
        let (Some(&lo), Some(&hi)) = (buf.get(2), buf.get(3)) else {
            return Step::NeedMore;
        };
        let plen = usize::from(u16::from_le_bytes([lo, hi]));
        if plen > MAX_PAYLOAD {
            return Step::Bad(Reject::Framing);
        }
        let total = 8 + plen + 2;
        let Some(frame) = buf.get(..total) else {
            return Step::NeedMore;
        };
        let sent = u16::from_le_bytes([frame[total - 2], frame[total - 1]]);
        if crate::checksum::sum16(&frame[..total - 2]) != sent {
            return Step::Bad(Reject::Checksum);
        }
        let id = u16::from_le_bytes([frame[4], frame[5]]);
        let result = match parse(id, &frame[8..total - 2]) {
            Ok(message) => Decoded::Frame(Packet {
                src: frame[6],
                dst: frame[7],
                message,
            }),
            Err(r) => Decoded::Rejected(r),
        };
        Step::Done(total, result)
    }
}

scanner_decoder!(
    /// Incremental Ping protocol decoder, both directions (see the module documentation).
    PingDecoder,
    PingFramer,
    Packet,
    MAX_FRAME
);

impl PingDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(PingFramer),
        }
    }
}

impl Default for PingDecoder {
    fn default() -> Self {
        Self::new()
    }
}

fn put_settings(p: &mut Vec<u8>, s: &PingSettings, with_angle: bool) {
    p.extend_from_slice(&[s.mode, s.gain_setting]);
    if with_angle {
        p.extend_from_slice(&s.angle_grad.to_le_bytes());
    }
    for v in [
        s.transmit_duration_us,
        s.sample_period_ticks,
        s.transmit_frequency_khz,
    ] {
        p.extend_from_slice(&v.to_le_bytes());
    }
}

fn put_sector(p: &mut Vec<u8>, s: &Sector) {
    p.extend_from_slice(&s.start_angle_grad.to_le_bytes());
    p.extend_from_slice(&s.stop_angle_grad.to_le_bytes());
    p.extend_from_slice(&[s.num_steps, s.delay_ms]);
}

fn put_samples(p: &mut Vec<u8>, s: &Samples) {
    let data = s.as_slice();
    p.extend_from_slice(&(data.len() as u16).to_le_bytes());
    p.extend_from_slice(data);
}

/// Appends a frame for `packet`. Fails only for an [`Message::Other`], whose payload is not
/// known (use [`encode_raw`]).
pub fn encode(out: &mut Vec<u8>, packet: &Packet) -> Result<(), EncodeError> {
    let start = out.len();
    out.extend_from_slice(&[b'B', b'R', 0, 0]);
    out.extend_from_slice(&packet.message.id().to_le_bytes());
    out.extend_from_slice(&[packet.src, packet.dst]);
    let p = out;
    match &packet.message {
        Message::Ack { acked_id } => p.extend_from_slice(&acked_id.to_le_bytes()),
        Message::Nack { nacked_id, text } => {
            p.extend_from_slice(&nacked_id.to_le_bytes());
            p.extend_from_slice(text.as_bytes());
        }
        Message::DeviceInformation {
            device_type,
            device_revision,
            firmware_version,
        } => {
            p.extend_from_slice(&[*device_type, *device_revision]);
            p.extend_from_slice(firmware_version);
            p.push(0);
        }
        Message::ProtocolVersion { version } => {
            p.extend_from_slice(version);
            p.push(0);
        }
        Message::GeneralRequest { requested_id } => {
            p.extend_from_slice(&requested_id.to_le_bytes())
        }
        Message::DeviceData { settings, samples } => {
            put_settings(p, settings, true);
            p.extend_from_slice(&settings.number_of_samples.to_le_bytes());
            put_samples(p, samples);
        }
        Message::AutoDeviceData {
            settings,
            sector,
            samples,
        } => {
            put_settings(p, settings, true);
            put_sector(p, sector);
            p.extend_from_slice(&settings.number_of_samples.to_le_bytes());
            put_samples(p, samples);
        }
        Message::Reset { bootloader } => p.extend_from_slice(&[*bootloader, 0]),
        Message::Transducer { settings, transmit } => {
            put_settings(p, settings, true);
            p.extend_from_slice(&settings.number_of_samples.to_le_bytes());
            p.extend_from_slice(&[u8::from(*transmit), 0]);
        }
        Message::AutoTransmit { settings, sector } => {
            put_settings(p, settings, false);
            p.extend_from_slice(&settings.number_of_samples.to_le_bytes());
            put_sector(p, sector);
        }
        Message::MotorOff => {}
        Message::Other { .. } => {
            p.truncate(start);
            return Err(EncodeError::Unrepresentable);
        }
    }
    finish(p, start)
}

/// Appends a frame with any id and payload.
pub fn encode_raw(
    out: &mut Vec<u8>,
    id: u16,
    src: u8,
    dst: u8,
    payload: &[u8],
) -> Result<(), EncodeError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(EncodeError::TooLong);
    }
    let start = out.len();
    out.extend_from_slice(&[b'B', b'R', 0, 0]);
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&[src, dst]);
    out.extend_from_slice(payload);
    finish(out, start)
}

/// Fills in the payload length of the frame begun at `start` and appends the checksum.
fn finish(out: &mut Vec<u8>, start: usize) -> Result<(), EncodeError> {
    let plen = out.len().saturating_sub(start + 8);
    if plen > MAX_PAYLOAD {
        out.truncate(start);
        return Err(EncodeError::TooLong);
    }
    if let Some(len) = out.get_mut(start + 2..start + 4) {
        len.copy_from_slice(&(plen as u16).to_le_bytes());
    }
    let sum = crate::checksum::sum16(out.get(start..).unwrap_or(&[]));
    out.extend_from_slice(&sum.to_le_bytes());
    Ok(())
}
