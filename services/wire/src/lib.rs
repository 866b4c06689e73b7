//! The wire protocols of the vehicle's devices, as pure code: encoders (what a device sends, for
//! the simulator's emulators and the tests) and incremental decoders (what a driver reads).
//!
//! No I/O, no clock, no allocation in any decoder: bytes go in one at a time (any chunking),
//! frames come out. Every decoder resynchronises after garbage, checks framing, length and
//! checksum, and rejects values that are out of range, NaN or infinite, saying which.
//!
//! # Conventions shared by every module
//!
//! - **Encoders** append to a caller-provided `&mut Vec<u8>` (the caller clears and reuses it).
//!   They do not range-check values, so a test or an emulator can produce a faulty frame on
//!   purpose; they only refuse what cannot be framed at all ([`EncodeError`]).
//! - **Decoders** implement [`Decoder`] (one byte in, at most one result out) and
//!   [`DecoderExt`] (`poll`, `flush`, `feed`). Internally each keeps a fixed buffer of at most
//!   one maximal frame; frames are fixed-size `Copy` structs (variable parts are arrays with a
//!   count).
//! - **Resynchronisation**: a decoder scans for the start marker. A candidate whose length field
//!   is impossible, which is overlong, or whose checksum fails is rejected and the scan restarts
//!   at the byte after its first byte, so a frame hidden inside garbage is still found. A frame
//!   whose checksum passes is consumed whole, even if its content is then rejected
//!   ([`Reject::Range`], or [`Reject::Framing`] for a layout we do not know; Dynamixel
//!   instructions are the exception, see [`dynamixel`]).
//! - **Units**: lengths in m, speeds in m/s, pressures in Pa, accelerations in m/s², rates in
//!   rad/s where the protocol defines them. Angles keep the unit the protocol defines (degrees,
//!   gradians, servo units), named in the field (`course_deg`, `angle_grad`), with conversion
//!   helpers: turning an f32 in degrees into radians and back would not survive a round trip.
//!   Frames carry the device's own axes; conversion into the vehicle frame is the drivers' job.

pub mod a50;
pub mod auvbus;
pub mod checksum;
pub mod dynamixel;
pub mod keller;
pub mod nmea;
pub mod pd0;
pub mod ping360;
mod scan;
mod text;
pub mod xsens;

/// Why a decoder threw a frame away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// The frame was complete but its checksum or CRC did not match.
    Checksum,
    /// The bytes could not be a frame: bad length, overlong, malformed field, unknown layout.
    Framing,
    /// The frame was intact but a value was out of range, NaN or infinite.
    Range,
}

/// What one byte fed to a decoder produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decoded<F> {
    /// A complete, checked frame.
    Frame(F),
    /// A frame that was thrown away, and why.
    Rejected(Reject),
}

/// An incremental decoder: feed it bytes as they arrive.
pub trait Decoder {
    /// What a complete, checked frame decodes to.
    type Frame;

    /// Feeds one byte; returns a frame or a rejection when this byte completes one.
    fn push(&mut self, byte: u8) -> Option<Decoded<Self::Frame>>;

    /// Forgets any partial frame (after a port was reopened, say).
    fn reset(&mut self);
}

/// What every decoder of this crate offers beyond [`Decoder`].
///
/// One byte can complete more than one result: when a long candidate is rejected, the bytes
/// after its start marker are scanned again and may hold complete frames. [`Decoder::push`]
/// returns the first; the others are returned by the next calls to `push`, or at once by
/// [`DecoderExt::poll`]. [`DecoderExt::feed`] does both for a chunk of bytes.
pub trait DecoderExt: Decoder {
    /// Returns a result that is already complete in the buffer, without consuming a new byte.
    fn poll(&mut self) -> Option<Decoded<Self::Frame>>;

    /// The line went idle (the caller's clock says so; decoders have none): gives up the
    /// partial frame, if any, as [`Reject::Framing`], and scans its bytes again. Call it until
    /// it returns `None` to drain everything buffered.
    fn flush(&mut self) -> Option<Decoded<Self::Frame>>;

    /// Feeds a chunk of bytes and hands every result to `sink`, including the ones the chunk's
    /// last byte left pending (see [`DecoderExt::poll`]).
    fn feed(&mut self, bytes: &[u8], mut sink: impl FnMut(Decoded<Self::Frame>)) {
        for &byte in bytes {
            if let Some(result) = self.push(byte) {
                sink(result);
            }
        }
        while let Some(result) = self.poll() {
            sink(result);
        }
    }
}

/// Why an encoder could not produce a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EncodeError {
    /// The payload does not fit the protocol's length field or this crate's bound.
    TooLong,
    /// A value cannot be represented in the protocol's field (e.g. a count that does not fit).
    Unrepresentable,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::TooLong => f.write_str("payload too long for the frame"),
            EncodeError::Unrepresentable => f.write_str("value not representable on the wire"),
        }
    }
}

impl std::error::Error for EncodeError {}
