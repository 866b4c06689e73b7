//! Keller bus protocol (RS-485) for Keller pressure transmitters: initialise (function 48)
//! and read channel value (function 73), both directions.
//!
//! # Frames
//!
//! Every frame ends with the CRC-16/MODBUS (polynomial 0xA001 reflected, init 0xFFFF) of all
//! bytes before it, sent **high byte first** (unlike Modbus RTU).
//!
//! ```text
//! request  48: [addr][48][CRC hi][CRC lo]
//! reply    48: [addr][48][class][group][year][week][buffer][state][CRC hi][CRC lo]
//! request  73: [addr][73][channel][CRC hi][CRC lo]
//! reply    73: [addr][73][value f32 BE, 4 bytes][status][CRC hi][CRC lo]
//! exception:   [addr][function | 0x80][exception code][CRC hi][CRC lo]
//! ```
//!
//! Addresses are 1..=250 (250 is the "transparent" address every device answers; 0 is
//! broadcast and gets no reply). Channels: 0 CH0, 1 P1, 2 P2, 3 T, 4 TOB1, 5 TOB2. Exception
//! codes: 1 function not implemented, 2 incorrect parameter or address, 3 erroneous data, 32
//! device not initialised (send function 48 first).
//!
//! # Supported
//!
//! [`RequestDecoder`] (what the emulator reads: functions 48 and 73) and [`ReplyDecoder`]
//! (what the driver reads: replies to 48 and 73 and exceptions to any function); encoders for
//! all five frames.
//!
//! There is no start marker: any address byte followed by a known function code is a
//! candidate, and only the CRC tells a frame from noise.
//!
//! # Range checks
//!
//! The reply to function 73 does not say which channel it answers, so the [`ReplyDecoder`]
//! is told ([`ReplyDecoder::expect_channel`], P1 by default). A NaN or infinite value is
//! [`Reject::Range`] on any channel; on P1 and P2 so is a pressure outside −1..=1000 bar
//! ([`MIN_PRESSURE_BAR`], [`MAX_PRESSURE_BAR`]); on T, TOB1, TOB2 a temperature outside
//! −60..=150 °C.
//!
//! # Not supported
//!
//! Other functions (read serial number 69, zero 95, configuration), device units other than
//! the factory default (bar, °C), local echo on half-duplex buses (strip it before decoding;
//! an echoed request otherwise costs one [`Reject::Checksum`]).
//!
//! # Units
//!
//! The value is the f32 the device sends, in its configured unit (bar and °C by default);
//! [`ChannelValue::pressure_pa`] and [`ChannelValue::temperature_degc`] convert.

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, Reject};

/// Function 48: initialise (and identify).
pub const FN_INITIALISE: u8 = 48;
/// Function 73: read a channel value as a float.
pub const FN_READ_CHANNEL: u8 = 73;
/// The transparent address: any device answers it.
pub const TRANSPARENT_ADDRESS: u8 = 250;
/// Channel CH0 (calculated channel).
pub const CH0: u8 = 0;
/// Channel P1: pressure of sensor 1.
pub const P1: u8 = 1;
/// Channel P2: pressure of sensor 2.
pub const P2: u8 = 2;
/// Channel T: temperature.
pub const T: u8 = 3;
/// Channel TOB1: temperature of sensor 1.
pub const TOB1: u8 = 4;
/// Channel TOB2: temperature of sensor 2.
pub const TOB2: u8 = 5;
/// Lowest pressure accepted on P1/P2, bar.
pub const MIN_PRESSURE_BAR: f32 = -1.0;
/// Highest pressure accepted on P1/P2, bar.
pub const MAX_PRESSURE_BAR: f32 = 1000.0;
/// Exception: function not implemented.
pub const EXC_FUNCTION: u8 = 1;
/// Exception: incorrect parameter or address.
pub const EXC_PARAMETER: u8 = 2;
/// Exception: erroneous data.
pub const EXC_DATA: u8 = 3;
/// Exception: device not initialised.
pub const EXC_NOT_INITIALISED: u8 = 32;
/// Pascals per bar.
pub const PA_PER_BAR: f64 = 1.0e5;

/// A request from the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Request {
    /// Function 48.
    Initialise {
        /// Device address.
        address: u8,
    },
    /// Function 73.
    ReadChannel {
        /// Device address.
        address: u8,
        /// Channel number.
        channel: u8,
    },
}

/// The device identification returned by function 48.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DeviceInfo {
    /// Device class.
    pub class: u8,
    /// Device group.
    pub group: u8,
    /// Firmware year.
    pub year: u8,
    /// Firmware week.
    pub week: u8,
    /// Receive buffer size.
    pub buffer: u8,
    /// Device state (set after power-up until the first initialise).
    pub state: u8,
}

/// A channel value returned by function 73.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelValue {
    /// The channel the decoder was told it answers.
    pub channel: u8,
    /// The value, in the device's unit (bar for P1/P2, °C for temperatures, by default).
    pub value: f32,
    /// The status byte as sent (bit layout per Keller's protocol document).
    pub status: u8,
}

impl ChannelValue {
    /// The pressure in Pa, if this is a pressure channel (P1, P2).
    pub fn pressure_pa(&self) -> Option<f64> {
        matches!(self.channel, P1 | P2).then(|| f64::from(self.value) * PA_PER_BAR)
    }

    /// The temperature in °C, if this is a temperature channel (T, TOB1, TOB2).
    pub fn temperature_degc(&self) -> Option<f32> {
        matches!(self.channel, T | TOB1 | TOB2).then_some(self.value)
    }
}

/// The content of a reply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplyBody {
    /// Reply to function 48.
    Initialise(DeviceInfo),
    /// Reply to function 73.
    ChannelValue(ChannelValue),
    /// The device refused a request.
    Exception {
        /// The function refused (without the 0x80 bit).
        function: u8,
        /// The exception code (see the module documentation).
        code: u8,
    },
}

/// A reply from a device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// The replying device's address.
    pub address: u8,
    /// What it said.
    pub body: ReplyBody,
}

/// Checks the CRC of `frame` (last two bytes, high first).
fn crc_ok(frame: &[u8]) -> bool {
    let Some((body, crc)) = frame.split_last_chunk::<2>() else {
        return false;
    };
    crate::checksum::crc16_modbus(body) == u16::from_be_bytes(*crc)
}

/// Appends `body` and its CRC (high byte first).
fn put(out: &mut Vec<u8>, body: &[u8]) {
    out.extend_from_slice(body);
    out.extend_from_slice(&crate::checksum::crc16_modbus(body).to_be_bytes());
}

/// The length of a request for `function`, if known.
fn request_len(function: u8) -> Option<usize> {
    match function {
        FN_INITIALISE => Some(4),
        FN_READ_CHANNEL => Some(5),
        _ => None,
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct RequestFramer;

impl Framer for RequestFramer {
    type Frame = Request;

    fn is_start(&self, byte: u8) -> bool {
        byte <= TRANSPARENT_ADDRESS
    }

    fn step(&self, buf: &[u8]) -> Step<Request> {
        let Some(&function) = buf.get(1) else {
            return Step::NeedMore;
        };
        let Some(len) = request_len(function) else {
            return Step::Skip;
        };
        let Some(frame) = buf.get(..len) else {
            return Step::NeedMore;
        };
        if !crc_ok(frame) {
            return Step::Bad(Reject::Checksum);
        }
        let address = frame[0];
        let request = if function == FN_INITIALISE {
            Request::Initialise { address }
        } else {
            Request::ReadChannel {
                address,
                channel: frame[2],
            }
        };
        Step::Done(len, Decoded::Frame(request))
    }
}

scanner_decoder!(
    /// Incremental decoder of requests (emulator side).
    RequestDecoder,
    RequestFramer,
    Request,
    8
);

impl RequestDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(RequestFramer),
        }
    }
}

impl Default for RequestDecoder {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Debug, Clone, Copy)]
struct ReplyFramer {
    channel: u8,
}

impl ReplyFramer {
    fn check(&self, value: f32) -> Result<(), Reject> {
        if !value.is_finite() {
            return Err(Reject::Range);
        }
        let ok = match self.channel {
            P1 | P2 => (MIN_PRESSURE_BAR..=MAX_PRESSURE_BAR).contains(&value),
            T | TOB1 | TOB2 => (-60.0..=150.0).contains(&value),
            _ => true,
        };
        if ok { Ok(()) } else { Err(Reject::Range) }
    }
}

impl Framer for ReplyFramer {
    type Frame = Reply;

    fn is_start(&self, byte: u8) -> bool {
        (1..=TRANSPARENT_ADDRESS).contains(&byte)
    }

    fn step(&self, buf: &[u8]) -> Step<Reply> {
        let Some(&function) = buf.get(1) else {
            return Step::NeedMore;
        };
        let len = match function {
            FN_INITIALISE => 10,
            FN_READ_CHANNEL => 9,
            f if f & 0x80 != 0 => 5,
            _ => return Step::Skip,
        };
        let Some(frame) = buf.get(..len) else {
            return Step::NeedMore;
        };
        if !crc_ok(frame) {
            return Step::Bad(Reject::Checksum);
        }
        let address = frame[0];
        let body = match function {
            FN_INITIALISE => ReplyBody::Initialise(DeviceInfo {
                class: frame[2],
                group: frame[3],
                year: frame[4],
                week: frame[5],
                buffer: frame[6],
                state: frame[7],
            }),
            FN_READ_CHANNEL => {
                let value = f32::from_be_bytes([frame[2], frame[3], frame[4], frame[5]]);
                if let Err(r) = self.check(value) {
                    return Step::Done(len, Decoded::Rejected(r));
                }
                ReplyBody::ChannelValue(ChannelValue {
                    channel: self.channel,
                    value,
                    status: frame[6],
                })
            }
            f => ReplyBody::Exception {
                function: f & 0x7F,
                code: frame[2],
            },
        };
        Step::Done(len, Decoded::Frame(Reply { address, body }))
    }
}

scanner_decoder!(
    /// Incremental decoder of replies (driver side).
    ReplyDecoder,
    ReplyFramer,
    Reply,
    16
);

impl ReplyDecoder {
    /// A decoder expecting replies from channel P1.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(ReplyFramer { channel: P1 }),
        }
    }

    /// Tells the decoder which channel the next function-73 replies answer (call it when
    /// sending the request); it selects the range check and is copied into the frame.
    pub fn expect_channel(&mut self, channel: u8) {
        self.inner.framer.channel = channel;
    }

    /// The channel replies are taken to answer.
    pub fn expected_channel(&self) -> u8 {
        self.inner.framer.channel
    }
}

impl Default for ReplyDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Appends a request: function 48 (initialise).
pub fn encode_initialise_request(out: &mut Vec<u8>, address: u8) {
    put(out, &[address, FN_INITIALISE]);
}

/// Appends a request: function 73 (read channel value).
pub fn encode_read_channel_request(out: &mut Vec<u8>, address: u8, channel: u8) {
    put(out, &[address, FN_READ_CHANNEL, channel]);
}

/// Appends the request as a frame.
pub fn encode_request(out: &mut Vec<u8>, request: &Request) {
    match *request {
        Request::Initialise { address } => encode_initialise_request(out, address),
        Request::ReadChannel { address, channel } => {
            encode_read_channel_request(out, address, channel)
        }
    }
}

/// Appends a reply to function 48.
pub fn encode_initialise_reply(out: &mut Vec<u8>, address: u8, info: &DeviceInfo) {
    put(
        out,
        &[
            address,
            FN_INITIALISE,
            info.class,
            info.group,
            info.year,
            info.week,
            info.buffer,
            info.state,
        ],
    );
}

/// Appends a reply to function 73.
pub fn encode_channel_reply(out: &mut Vec<u8>, address: u8, value: f32, status: u8) {
    let v = value.to_be_bytes();
    put(
        out,
        &[address, FN_READ_CHANNEL, v[0], v[1], v[2], v[3], status],
    );
}

/// Appends an exception reply to `function`.
pub fn encode_exception_reply(out: &mut Vec<u8>, address: u8, function: u8, code: u8) {
    put(out, &[address, function | 0x80, code]);
}

/// Appends the reply as a frame (the channel of a [`ChannelValue`] is not sent).
pub fn encode_reply(out: &mut Vec<u8>, reply: &Reply) {
    match &reply.body {
        ReplyBody::Initialise(info) => encode_initialise_reply(out, reply.address, info),
        ReplyBody::ChannelValue(v) => encode_channel_reply(out, reply.address, v.value, v.status),
        ReplyBody::Exception { function, code } => {
            encode_exception_reply(out, reply.address, *function, *code)
        }
    }
}
