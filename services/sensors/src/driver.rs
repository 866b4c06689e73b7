//! The driver loop every sensor process shares: port in, decoder, typed samples out, with
//! per-cause counters, silence, error-rate and stuck-value limits, and port recovery.
//!
//! The byte-level logic lives in [`Engine`] (no I/O, no clock: bytes and times in, samples and
//! counts out), so it is unit-tested; [`run`] wraps it in the service's I/O loop with a
//! [`SerialLink`].

use crate::config::check_duration_ms;
use crate::serial::{PortSettings, ReadOutcome, SerialLink, WriteOutcome};
use auv_runtime::config::FieldError;
use auv_runtime::{CounterId, Cycle, IoWake, Publisher, Service};
use auv_wire::{Decoded, Decoder, DecoderExt, Reject};
use ipc_types::{Message, ServiceState, Topic, status};
use serde::Deserialize;
use std::cell::Cell;
use std::fmt::Write as _;
use tracing::{info, warn};

/// Declares the deserialisers of a section's `serial` and `health` tables, which start from
/// the section's own defaults (`$config::default()`), not from the tables' generic ones.
macro_rules! patched_tables {
    ($config:ty) => {
        fn patched_serial<'de, D: serde::Deserializer<'de>>(
            d: D,
        ) -> Result<crate::serial::PortSettings, D::Error> {
            crate::serial::PortSettings::patch(d, <$config>::default().serial)
        }

        fn patched_health<'de, D: serde::Deserializer<'de>>(
            d: D,
        ) -> Result<crate::driver::HealthLimits, D::Error> {
            crate::driver::HealthLimits::patch(d, <$config>::default().health)
        }

        impl crate::app::DriverConfig for $config {
            fn serial_mut(&mut self) -> &mut crate::serial::PortSettings {
                &mut self.serial
            }

            fn health(&self) -> &crate::driver::HealthLimits {
                &self.health
            }
        }
    };
}
pub(crate) use patched_tables;

const MS: u64 = 1_000_000;
/// Most device-specific counters a device may declare.
pub const MAX_DEVICE_COUNTERS: usize = 4;
/// Most reasons a device may refuse samples for (see [`Device::REFUSALS`]).
pub const MAX_REFUSALS: usize = 4;
/// A refusal reason is logged at most once per this period, with the count since (ns).
pub const REFUSAL_LOG_PERIOD_NS: u64 = 5_000 * MS;

/// Limits that make a driver `degraded`, and the line's idle time-out: the `[DRIVER.health]`
/// table of the config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthLimits {
    /// No sample published for this long: `degraded`, and one `timeout` is counted (ms).
    pub silence_ms: u64,
    /// More than this fraction of the last `window_frames` frames rejected: `degraded`, and
    /// the samples published meanwhile carry `status::DEGRADED`.
    pub max_error_rate: f64,
    /// Frames the error rate is taken over (1..=64).
    pub window_frames: u32,
    /// No byte for this long with a frame begun: the line is idle, the partial frame is given
    /// up (counted as `framing`) and its bytes are scanned again (ms).
    pub idle_flush_ms: u64,
    /// Bit-identical readings in a row beyond this count are "stuck": published without
    /// `status::VALID`, and counted as `stuck`. 0 disables the check.
    pub stuck_limit: u32,
}

impl Default for HealthLimits {
    fn default() -> Self {
        Self {
            silence_ms: 500,
            max_error_rate: 0.2,
            window_frames: 50,
            idle_flush_ms: 50,
            stuck_limit: 0,
        }
    }
}

/// A `[DRIVER.health]` table as written (see [`PortSettings::patch`]).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct HealthLimitsPatch {
    silence_ms: Option<u64>,
    max_error_rate: Option<f64>,
    window_frames: Option<u32>,
    idle_flush_ms: Option<u64>,
    stuck_limit: Option<u32>,
}

impl HealthLimits {
    /// Deserialises a table over `base`: absent fields keep `base`'s values (the driver's
    /// own defaults).
    pub fn patch<'de, D: serde::Deserializer<'de>>(
        deserializer: D,
        base: HealthLimits,
    ) -> Result<HealthLimits, D::Error> {
        let p = HealthLimitsPatch::deserialize(deserializer)?;
        Ok(HealthLimits {
            silence_ms: p.silence_ms.unwrap_or(base.silence_ms),
            max_error_rate: p.max_error_rate.unwrap_or(base.max_error_rate),
            window_frames: p.window_frames.unwrap_or(base.window_frames),
            idle_flush_ms: p.idle_flush_ms.unwrap_or(base.idle_flush_ms),
            stuck_limit: p.stuck_limit.unwrap_or(base.stuck_limit),
        })
    }

    /// Defaults with another silence limit and stuck count.
    pub fn with(silence_ms: u64, stuck_limit: u32) -> Self {
        Self {
            silence_ms,
            stuck_limit,
            ..Self::default()
        }
    }

    /// Checks the limits; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_duration_ms("silence_ms", self.silence_ms, 1)?;
        if !(0.0..=1.0).contains(&self.max_error_rate) {
            return Err(FieldError::new(
                "max_error_rate",
                format!("{} is not a fraction in 0..=1", self.max_error_rate),
            ));
        }
        if !(1..=64).contains(&self.window_frames) {
            return Err(FieldError::new(
                "window_frames",
                format!("{} is not in 1..=64", self.window_frames),
            ));
        }
        check_duration_ms("idle_flush_ms", self.idle_flush_ms, 1)?;
        Ok(())
    }

    /// `silence_ms` in ns (saturating; a validated value cannot overflow).
    pub fn silence_ns(&self) -> u64 {
        self.silence_ms.saturating_mul(MS)
    }
}

/// What a device made of a decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameOutcome<M> {
    /// A sample to publish, with a fingerprint of its raw readings for the stuck check
    /// (`None`: not checked).
    Publish {
        message: M,
        fingerprint: Option<u64>,
    },
    /// A valid frame that was used but publishes nothing by itself (a temperature reading, a
    /// velocity merged into the next fix): counted as accepted.
    Used,
    /// A valid frame that carries nothing we use (an acknowledgement, another sentence).
    Ignore,
    /// A frame whose content is unusable (out of range, missing what we need): counted, not
    /// published.
    Reject(Reject),
    /// An intact frame refused as implausible, for one of the device's [`Device::REFUSALS`]:
    /// counted as `range` and under the reason's own counter, logged and noted, not published.
    Refuse(Refusal),
}

/// An intact frame refused as implausible: the reason (an index into [`Device::REFUSALS`]),
/// the value seen and the limit it broke, both in the reason's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refusal {
    pub reason: usize,
    pub value: f64,
    pub limit: f64,
}

impl Refusal {
    pub fn new(reason: usize, value: f64, limit: f64) -> Self {
        Self {
            reason,
            value,
            limit,
        }
    }
}

/// One reason a device refuses samples: the name of its `Health` counter and how its note
/// reads, so that a degraded driver says why (`fix 212 km from the origin (limit 50 km)`).
#[derive(Debug, Clone, Copy)]
pub struct RefusalReason {
    /// The counter (at most 16 bytes): `far_origin`.
    pub counter: &'static str,
    /// Writes the value and the limit of a refusal, after the driver's name and `: `.
    pub describe: fn(&mut dyn core::fmt::Write, f64, f64) -> core::fmt::Result,
}

/// Why a reading gives no sample: a malformed frame, or an intact one refused as implausible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unusable {
    Reject(Reject),
    Refuse(Refusal),
}

impl From<Reject> for Unusable {
    fn from(reason: Reject) -> Self {
        Unusable::Reject(reason)
    }
}

impl From<Refusal> for Unusable {
    fn from(refusal: Refusal) -> Self {
        Unusable::Refuse(refusal)
    }
}

impl<M> From<Unusable> for FrameOutcome<M> {
    fn from(why: Unusable) -> Self {
        match why {
            Unusable::Reject(reason) => FrameOutcome::Reject(reason),
            Unusable::Refuse(refusal) => FrameOutcome::Refuse(refusal),
        }
    }
}

pub use ipc_types::text::NoteText;

/// What a device may do when called: queue bytes for the device, report a request that went
/// unanswered, count its own events.
#[derive(Debug)]
pub struct DeviceIo<'a> {
    requests: &'a mut Vec<u8>,
    timeouts: u64,
    counts: [u64; MAX_DEVICE_COUNTERS],
}

impl<'a> DeviceIo<'a> {
    /// Queues into `requests`.
    pub fn new(requests: &'a mut Vec<u8>) -> Self {
        Self {
            requests,
            timeouts: 0,
            counts: [0; MAX_DEVICE_COUNTERS],
        }
    }

    /// The bytes to send to the device after this call (append; the encoders take it).
    pub fn requests(&mut self) -> &mut Vec<u8> {
        self.requests
    }

    /// A request went unanswered within its time-out: counted as `timeout`, and as a rejected
    /// frame in the error rate.
    pub fn timeout(&mut self) {
        self.timeouts += 1;
    }

    /// Counts one event of the device's counter number `index` (see [`Device::COUNTERS`]).
    pub fn count(&mut self, index: usize) {
        if let Some(c) = self.counts.get_mut(index) {
            *c += 1;
        }
    }

    /// Time-outs reported in this call.
    pub fn timeouts(&self) -> u64 {
        self.timeouts
    }

    /// Events of counter `index` in this call.
    pub fn counted(&self, index: usize) -> u64 {
        self.counts.get(index).copied().unwrap_or(0)
    }
}

/// One kind of device: its decoder, what it must be told, and how its frames become samples.
/// Everything here is pure: times come in as arguments.
pub trait Device {
    type Decoder: DecoderExt;
    type Message: Message;

    /// Names of the device's own counters (at most [`MAX_DEVICE_COUNTERS`]), reported in
    /// `Health` after the common ones.
    const COUNTERS: &'static [&'static str] = &[];

    /// The device's short name, first in its notes and refusal logs (`gps`).
    const NAME: &'static str = "device";

    /// The reasons the device refuses intact frames as implausible (at most
    /// [`MAX_REFUSALS`]; [`FrameOutcome::Refuse`] names one by its index), each reported as a
    /// `Health` counter after the device's own.
    const REFUSALS: &'static [RefusalReason] = &[];

    fn decoder(&mut self) -> &mut Self::Decoder;

    /// Whether a frame may start with `byte` (the protocol's start marker): the arrival of
    /// such a byte, between frames, is a frame's stamp.
    fn is_frame_start(&self, _byte: u8) -> bool {
        true
    }

    /// The longest frame, bytes (bounds how old a frame's first byte can be).
    fn max_frame_bytes(&self) -> usize;

    /// The port was (re)opened: reset and queue what the device must be told first.
    fn on_open(&mut self, _now_ns: u64, _io: &mut DeviceIo<'_>) {}

    /// Called every cycle while the port is open: queue polls that are due, time out
    /// requests.
    fn on_tick(&mut self, _now_ns: u64, _io: &mut DeviceIo<'_>) {}

    /// A decoded frame whose first byte arrived at `stamp_ns`.
    fn on_frame(
        &mut self,
        frame: <Self::Decoder as auv_wire::Decoder>::Frame,
        stamp_ns: u64,
        now_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<Self::Message>;

    /// The decoder rejected a frame (a polled device may stop waiting for its reply).
    fn on_reject(&mut self, _reason: Reject, _now_ns: u64, _io: &mut DeviceIo<'_>) {}

    /// A message the device held back for the rest of its epoch and no longer waits to
    /// complete (the epoch ended, or its wait ran out), with its fingerprint: published as a
    /// frame's would be. Asked after every frame, before that frame's own message, and every
    /// cycle.
    fn take_held(&mut self, _now_ns: u64) -> Option<(Self::Message, Option<u64>)> {
        None
    }
}

/// The rejected fraction of the last frames.
#[derive(Debug, Clone)]
pub struct ErrorWindow {
    bits: u64,
    capacity: u32,
}

impl ErrorWindow {
    /// A window over the last `capacity` frames (1..=64).
    pub fn new(capacity: u32) -> Self {
        Self {
            bits: 0,
            capacity: capacity.clamp(1, 64),
        }
    }

    pub fn push(&mut self, rejected: bool) {
        let mask = if self.capacity == 64 {
            u64::MAX
        } else {
            (1u64 << self.capacity) - 1
        };
        self.bits = ((self.bits << 1) | u64::from(rejected)) & mask;
    }

    /// Rejected frames over the window's capacity: until the window has filled, the frames
    /// not yet seen count as good, so one bad frame at start-up (a port opened mid-frame) does
    /// not make the driver degraded.
    pub fn rate(&self) -> f64 {
        f64::from(self.bits.count_ones()) / f64::from(self.capacity)
    }
}

/// Counts bit-identical readings in a row.
#[derive(Debug, Clone, Default)]
pub struct StuckDetector {
    last: Option<u64>,
    repeats: u32,
}

impl StuckDetector {
    /// Observes a reading's fingerprint; returns how many readings in a row before it were
    /// identical to it.
    pub fn observe(&mut self, fingerprint: Option<u64>) -> u32 {
        match fingerprint {
            None => {
                self.last = None;
                self.repeats = 0;
            }
            Some(f) if self.last == Some(f) => self.repeats = self.repeats.saturating_add(1),
            Some(f) => {
                self.last = Some(f);
                self.repeats = 0;
            }
        }
        self.repeats
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Counts since the last [`Engine::take_tally`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    pub accepted: u64,
    pub checksum: u64,
    pub framing: u64,
    pub range: u64,
    pub timeout: u64,
    pub stuck: u64,
    pub device: [u64; MAX_DEVICE_COUNTERS],
    /// Refusals by reason (the device's [`Device::REFUSALS`]); each is in `range` too.
    pub refused: [u64; MAX_REFUSALS],
}

impl Tally {
    fn reject(&mut self, reason: Reject) {
        match reason {
            Reject::Checksum => self.checksum += 1,
            Reject::Framing => self.framing += 1,
            Reject::Range => self.range += 1,
        }
    }
}

/// The driver's byte-level logic: stamping, decoding (draining every result a byte produces),
/// the idle flush, the error window, the stuck check, and the device's requests.
pub struct Engine<D: Device> {
    device: D,
    limits: HealthLimits,
    window: ErrorWindow,
    stuck: StuckDetector,
    /// Arrival of the first byte of the frame being decoded.
    frame_start_ns: Option<u64>,
    /// Bytes were pushed since the last idle flush (the decoder may hold a partial frame).
    unflushed: bool,
    /// When the last chunk was read (or the port opened).
    last_byte_ns: u64,
    /// The next chunk's bytes arrived after this: the last read, or a later idle flush, which
    /// found the line quiet (and may have stamped a frame at its own time).
    arrivals_after_ns: u64,
    /// One character's time on the line (ns).
    char_ns: u64,
    /// Longest a frame can take to arrive (its first byte is older than this: not its start).
    max_frame_ns: u64,
    requests: Vec<u8>,
    tally: Tally,
    last_published_ns: Option<u64>,
    /// Per refusal reason, then one for range rejections without a reason (the decoder's).
    refusal_logs: [RefusalLog; MAX_REFUSALS + 1],
    /// When the last frame was refused as out of range, and what its note says.
    last_refusal_ns: Option<u64>,
    refusal_note: NoteText,
    refusals_logged: u64,
}

/// The rate limit of one refusal reason's log.
#[derive(Debug, Clone, Copy, Default)]
struct RefusalLog {
    last_logged_ns: Option<u64>,
    since_logged: u64,
}

impl<D: Device> Engine<D> {
    /// An engine for `device` on a line with `port`'s settings.
    pub fn new(device: D, limits: HealthLimits, port: &PortSettings) -> Self {
        // The whole frame at the line rate, plus scheduling slack.
        let max_frame_ns = device.max_frame_bytes() as u64 * port.char_time_ns() + 50 * MS;
        Self {
            window: ErrorWindow::new(limits.window_frames),
            device,
            limits,
            stuck: StuckDetector::default(),
            frame_start_ns: None,
            unflushed: false,
            last_byte_ns: 0,
            arrivals_after_ns: 0,
            char_ns: port.char_time_ns(),
            max_frame_ns,
            requests: Vec::with_capacity(4096),
            tally: Tally::default(),
            last_published_ns: None,
            refusal_logs: [RefusalLog::default(); MAX_REFUSALS + 1],
            last_refusal_ns: None,
            refusal_note: NoteText::new(),
            refusals_logged: 0,
        }
    }

    /// The note of the latest refusal (`gps: fix 212 km from the origin (limit 50 km)`) when
    /// it is at most `within_ns` old.
    pub fn recent_refusal(&self, now_ns: u64, within_ns: u64) -> Option<&str> {
        self.last_refusal_ns
            .filter(|at| now_ns.saturating_sub(*at) <= within_ns)
            .map(|_| self.refusal_note.as_str())
    }

    /// Refusal log lines written so far (at most one per reason per
    /// [`REFUSAL_LOG_PERIOD_NS`]).
    pub fn refusals_logged(&self) -> u64 {
        self.refusals_logged
    }

    /// A frame refused as out of range: noted, and logged at most once per reason per
    /// [`REFUSAL_LOG_PERIOD_NS`] with the count since. `None`: a range rejection without a
    /// reason of the device's (the decoder's own range checks).
    fn refused(&mut self, refusal: Option<Refusal>, now_ns: u64) {
        let reason = refusal.and_then(|r| D::REFUSALS.get(r.reason).map(|why| (r, why)));
        let note = &mut self.refusal_note;
        note.clear();
        let _ = write!(note, "{}: ", D::NAME);
        let _ = match reason {
            Some((r, why)) => (why.describe)(note, r.value, r.limit),
            None => note.write_str("a field out of its protocol's range"),
        };
        self.last_refusal_ns = Some(now_ns);
        let slot = reason.map_or(MAX_REFUSALS, |(r, _)| r.reason.min(MAX_REFUSALS));
        let log = &mut self.refusal_logs[slot];
        log.since_logged += 1;
        if log
            .last_logged_ns
            .is_some_and(|at| now_ns.saturating_sub(at) < REFUSAL_LOG_PERIOD_NS)
        {
            return;
        }
        let count = core::mem::take(&mut log.since_logged);
        log.last_logged_ns = Some(now_ns);
        self.refusals_logged += 1;
        let counter = reason.map_or("range", |(_, why)| why.counter);
        let (value, limit) = reason.map_or((f64::NAN, f64::NAN), |(r, _)| (r.value, r.limit));
        warn!(
            reason = counter,
            value,
            limit,
            count,
            period_s = REFUSAL_LOG_PERIOD_NS / 1_000_000_000,
            "sample refused: {}",
            self.refusal_note.as_str()
        );
    }

    pub fn device(&self) -> &D {
        &self.device
    }

    pub fn device_mut(&mut self) -> &mut D {
        &mut self.device
    }

    /// The error rate over the window.
    pub fn error_rate(&self) -> f64 {
        self.window.rate()
    }

    /// Whether the error rate is over its limit.
    pub fn error_rate_exceeded(&self) -> bool {
        self.window.rate() > self.limits.max_error_rate
    }

    /// When the last sample was published.
    pub fn last_published_ns(&self) -> Option<u64> {
        self.last_published_ns
    }

    /// The counts since the last call.
    pub fn take_tally(&mut self) -> Tally {
        core::mem::take(&mut self.tally)
    }

    /// The bytes the device should be sent now; the caller sends and clears them.
    pub fn requests(&mut self) -> &mut Vec<u8> {
        &mut self.requests
    }

    /// The port was (re)opened.
    pub fn on_open(&mut self, now_ns: u64) {
        self.device.decoder().reset();
        self.frame_start_ns = None;
        self.unflushed = false;
        self.last_byte_ns = now_ns;
        self.arrivals_after_ns = now_ns;
        self.stuck.reset();
        self.requests.clear();
        let mut io = DeviceIo::new(&mut self.requests);
        self.device.on_open(now_ns, &mut io);
        absorb(&mut self.tally, &mut self.window, &io);
    }

    /// Bytes read at `now_ns`; every sample they complete goes to `publish`.
    ///
    /// The bytes of one read arrived after the previous read (or idle flush) and by `now_ns`, one character
    /// time apart at most: byte `i` of `n` is taken to have arrived `(n − 1 − i)` character
    /// times before `now_ns` (squeezed into the time since the previous read when the line
    /// delivered them faster, as a pty does). A frame's stamp is its first byte's arrival, so
    /// two frames read together still get increasing stamps, spaced as the line spaced them.
    pub fn push_bytes(&mut self, bytes: &[u8], now_ns: u64, publish: &mut impl FnMut(D::Message)) {
        let n = bytes.len() as u64;
        let since_last_read = now_ns.saturating_sub(self.arrivals_after_ns);
        let spacing = self.char_ns.min(since_last_read / n.max(1));
        let arrival = |i: usize| now_ns - (n - 1 - i as u64) * spacing;
        for (i, &byte) in bytes.iter().enumerate() {
            let at = arrival(i);
            if self.frame_start_ns.is_none() && self.device.is_frame_start(byte) {
                self.frame_start_ns = Some(at);
            }
            self.unflushed = true;
            let Some(first) = self.device.decoder().push(byte) else {
                continue;
            };
            let mut last_rejected = matches!(first, Decoded::Rejected(_));
            let stamp = self.take_stamp(at);
            self.handle(first, stamp, now_ns, publish);
            // One byte can complete more than one result: drain them all.
            while let Some(more) = self.device.decoder().poll() {
                last_rejected = matches!(more, Decoded::Rejected(_));
                let stamp = self.take_stamp(at);
                self.handle(more, stamp, now_ns, publish);
            }
            // A rejected candidate is rescanned from its second byte: this byte may start the
            // next frame.
            if last_rejected && self.device.is_frame_start(byte) {
                self.frame_start_ns = Some(at);
            }
        }
        if !bytes.is_empty() {
            self.last_byte_ns = now_ns;
            self.arrivals_after_ns = now_ns;
        }
    }

    /// Called every cycle: flushes a partial frame when the line has been idle, and lets the
    /// device poll (only while the port is open).
    pub fn tick(&mut self, now_ns: u64, port_open: bool, publish: &mut impl FnMut(D::Message)) {
        if self.unflushed
            && now_ns.saturating_sub(self.last_byte_ns) >= self.limits.idle_flush_ms * MS
        {
            self.unflushed = false;
            while let Some(result) = self.device.decoder().flush() {
                let stamp = self.take_stamp(now_ns);
                self.handle(result, stamp, now_ns, publish);
            }
            self.frame_start_ns = None;
            // Nothing had arrived by now: the next read's bytes must not be dated before a
            // frame this flush stamped.
            self.arrivals_after_ns = now_ns;
        }
        if port_open {
            let mut io = DeviceIo::new(&mut self.requests);
            self.device.on_tick(now_ns, &mut io);
            absorb(&mut self.tally, &mut self.window, &io);
        }
        self.publish_held(now_ns, publish);
    }

    fn publish_held(&mut self, now_ns: u64, publish: &mut impl FnMut(D::Message)) {
        while let Some((message, fingerprint)) = self.device.take_held(now_ns) {
            self.publish_checked(message, fingerprint, now_ns, publish);
        }
    }

    /// Publishes `message` with the stuck and error-rate checks applied to its header.
    fn publish_checked(
        &mut self,
        mut message: D::Message,
        fingerprint: Option<u64>,
        now_ns: u64,
        publish: &mut impl FnMut(D::Message),
    ) {
        let repeats = self.stuck.observe(fingerprint);
        let header = message.header_mut();
        if self.limits.stuck_limit > 0
            && repeats >= self.limits.stuck_limit
            && header.status & status::VALID != 0
        {
            header.status &= !status::VALID;
            self.tally.stuck += 1;
        }
        if self.window.rate() > self.limits.max_error_rate {
            header.status |= status::DEGRADED;
        }
        self.last_published_ns = Some(now_ns);
        publish(message);
    }

    /// The stamp of a frame whose last byte arrived at `end_ns`: the arrival of its first
    /// byte, unless that is older than the longest frame could take (a start marker in
    /// garbage), then `end_ns`.
    fn take_stamp(&mut self, end_ns: u64) -> u64 {
        match self.frame_start_ns.take() {
            Some(start) if end_ns.saturating_sub(start) <= self.max_frame_ns => start,
            _ => end_ns,
        }
    }

    fn handle(
        &mut self,
        decoded: Decoded<<D::Decoder as auv_wire::Decoder>::Frame>,
        stamp_ns: u64,
        now_ns: u64,
        publish: &mut impl FnMut(D::Message),
    ) {
        let mut io = DeviceIo::new(&mut self.requests);
        let outcome = match decoded {
            Decoded::Frame(frame) => self.device.on_frame(frame, stamp_ns, now_ns, &mut io),
            Decoded::Rejected(reason) => {
                self.device.on_reject(reason, now_ns, &mut io);
                FrameOutcome::Reject(reason)
            }
        };
        absorb(&mut self.tally, &mut self.window, &io);
        // What the device held back is older than this frame's message.
        self.publish_held(now_ns, publish);
        match outcome {
            FrameOutcome::Publish {
                message,
                fingerprint,
            } => {
                self.window.push(false);
                self.tally.accepted += 1;
                self.publish_checked(message, fingerprint, now_ns, publish);
            }
            FrameOutcome::Used => {
                self.window.push(false);
                self.tally.accepted += 1;
            }
            FrameOutcome::Ignore => {}
            FrameOutcome::Reject(reason) => {
                self.window.push(true);
                self.tally.reject(reason);
                if reason == Reject::Range {
                    self.refused(None, now_ns);
                }
            }
            FrameOutcome::Refuse(refusal) => {
                self.window.push(true);
                self.tally.reject(Reject::Range);
                if let Some(n) = self.tally.refused.get_mut(refusal.reason) {
                    *n += 1;
                }
                self.refused(Some(refusal), now_ns);
            }
        }
    }
}

fn absorb(tally: &mut Tally, window: &mut ErrorWindow, io: &DeviceIo<'_>) {
    for _ in 0..io.timeouts {
        window.push(true);
    }
    tally.timeout += io.timeouts;
    for (t, c) in tally.device.iter_mut().zip(io.counts) {
        *t += c;
    }
}

struct Counters {
    accepted: CounterId,
    checksum: CounterId,
    framing: CounterId,
    range: CounterId,
    timeout: CounterId,
    stuck: CounterId,
    reopened: CounterId,
    publish_errors: CounterId,
    device: [Option<CounterId>; MAX_DEVICE_COUNTERS],
    refused: [Option<CounterId>; MAX_REFUSALS],
}

/// Runs `device` on `port` until shutdown, publishing on `topic`, waking when the port is
/// readable and at least every `tick_ns`. Returns when the service is asked to stop; a port
/// that cannot be opened, or is lost, is retried with backoff, forever, and reported in the
/// log and in `Health` (state `degraded` once the silence limit passes, counter `reopened`).
///
/// State: `starting` until the first sample or the silence limit, then `degraded` while the
/// device is silent for longer than `silence_ms` or the error rate is over its limit, else
/// `ready`. A degraded driver's note says why: the latest refusal (value and limit) when one
/// came within the silence limit or [`REFUSAL_LOG_PERIOD_NS`], else the silence or the rate.
pub fn run<D: Device>(
    service: &mut Service,
    port: PortSettings,
    limits: HealthLimits,
    topic: Topic<D::Message>,
    device: D,
    tick_ns: u64,
) -> Result<(), auv_runtime::RuntimeError> {
    let mut device_counters = [None; MAX_DEVICE_COUNTERS];
    for (slot, name) in device_counters.iter_mut().zip(D::COUNTERS) {
        *slot = Some(service.counter(name));
    }
    let mut refusal_counters = [None; MAX_REFUSALS];
    for (slot, reason) in refusal_counters.iter_mut().zip(D::REFUSALS) {
        *slot = Some(service.counter(reason.counter));
    }
    let counters = Counters {
        accepted: service.counter("accepted"),
        checksum: service.counter("checksum"),
        framing: service.counter("framing"),
        range: service.counter("range"),
        timeout: service.counter("timeout"),
        stuck: service.counter("stuck"),
        reopened: service.counter("reopened"),
        publish_errors: service.counter("publish_err"),
        device: device_counters,
        refused: refusal_counters,
    };
    service.status_mut().manual_readiness();
    let mut publisher: Publisher<D::Message> = service.bus().publisher(topic)?;
    let silence_ns = limits.silence_ns();
    let max_error_rate = limits.max_error_rate;
    let mut engine = Engine::new(device, limits, &port);
    let mut link = SerialLink::new(port);
    let fd = Cell::new(None);
    let mut buffer = [0u8; 4096];
    let started_ns = auv_runtime::monotonic_ns();
    let mut silent = false;
    let mut publish_errors = 0u64;
    let mut dropped_warned = false;
    // The note this loop set (cleared again when the driver is ready).
    let mut noted = false;
    let mut note = NoteText::new();
    let refusal_within_ns = silence_ns.max(REFUSAL_LOG_PERIOD_NS);

    service.run_io(
        tick_ns,
        || fd.get(),
        |cycle: &mut Cycle<'_>, wake| {
            let now = cycle.now_ns;
            let mut publish = |message: D::Message| {
                if publisher.publish(&message).is_err() {
                    publish_errors += 1;
                }
            };
            if !link.is_open() && link.try_open(now) {
                if link.opens > 1 {
                    cycle.status.count(counters.reopened);
                }
                engine.on_open(now);
                dropped_warned = false;
            }
            if wake == IoWake::Readable && link.is_open() {
                let mut read_ns = now;
                while let ReadOutcome::Data(n) = link.read(&mut buffer, read_ns) {
                    engine.push_bytes(&buffer[..n], read_ns, &mut publish);
                    if n < buffer.len() {
                        break;
                    }
                    read_ns = auv_runtime::monotonic_ns();
                }
            }
            engine.tick(now, link.is_open(), &mut publish);
            if !engine.requests().is_empty() {
                if link.is_open()
                    && let WriteOutcome::Dropped(n) = link.write(engine.requests(), now)
                    && !dropped_warned
                {
                    dropped_warned = true;
                    warn!(
                        dropped_bytes = n,
                        "the port's output buffer is full; requests dropped"
                    );
                }
                engine.requests().clear();
            }
            fd.set(link.fd());

            let tally = engine.take_tally();
            let status = &mut *cycle.status;
            status.add(counters.accepted, tally.accepted);
            status.add(counters.checksum, tally.checksum);
            status.add(counters.framing, tally.framing);
            status.add(counters.range, tally.range);
            status.add(counters.timeout, tally.timeout);
            status.add(counters.stuck, tally.stuck);
            for (id, n) in counters.device.iter().zip(tally.device) {
                if let Some(id) = id {
                    status.add(*id, n);
                }
            }
            for (id, n) in counters.refused.iter().zip(tally.refused) {
                if let Some(id) = id {
                    status.add(*id, n);
                }
            }
            status.add(
                counters.publish_errors,
                core::mem::take(&mut publish_errors),
            );

            let last = engine.last_published_ns();
            let quiet = now.saturating_sub(last.unwrap_or(started_ns)) > silence_ns;
            if quiet && !silent {
                silent = true;
                status.count(counters.timeout);
                status.deadline_missed();
                warn!(
                    silent_ms = now.saturating_sub(last.unwrap_or(started_ns)) / MS,
                    port_open = link.is_open(),
                    "no sample within the silence limit"
                );
            } else if !quiet && silent {
                silent = false;
                info!("samples flowing again");
            }
            let degraded = quiet || engine.error_rate_exceeded();
            let new_state = match (last.is_some() || quiet, degraded) {
                (false, _) => ServiceState::Starting,
                (true, true) => ServiceState::Degraded,
                (true, false) => ServiceState::Ready,
            };
            if new_state != status.state() {
                if new_state == ServiceState::Degraded && !quiet {
                    warn!(
                        error_rate = engine.error_rate(),
                        "error rate over its limit"
                    );
                }
                status.set_state(new_state);
            }
            if new_state == ServiceState::Degraded {
                note.clear();
                let _ = match engine.recent_refusal(now, refusal_within_ns) {
                    Some(refusal) => note.write_str(refusal),
                    None if quiet && !link.is_open() => {
                        write!(note, "{}: serial port not open", D::NAME)
                    }
                    None if quiet => write!(
                        note,
                        "{}: no sample within the silence limit ({} ms)",
                        D::NAME,
                        silence_ns / MS
                    ),
                    None => write!(
                        note,
                        "{}: {:.0} % of frames rejected (limit {:.0} %)",
                        D::NAME,
                        engine.error_rate() * 100.0,
                        max_error_rate * 100.0
                    ),
                };
                status.set_note(note.as_str());
                noted = true;
            } else if noted {
                status.clear_note();
                noted = false;
            }
        },
    )
}

/// Every frame a fresh `decoder` finds in `bytes`: what a device sent, for the devices' unit
/// tests.
#[cfg(test)]
pub(crate) fn frames_in<D: DecoderExt>(mut decoder: D, bytes: &[u8]) -> Vec<D::Frame> {
    let mut out = Vec::new();
    decoder.feed(bytes, |r| {
        if let auv_wire::Decoded::Frame(frame) = r {
            out.push(frame)
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{Header, Tick};

    /// A toy protocol over the NMEA decoder: every GGA becomes a Tick whose counter is the
    /// GGA's satellites, stamped; an RMC is `Used`; a GGA with 99 satellites is out of range.
    struct Toy {
        decoder: auv_wire::nmea::NmeaDecoder,
        opens: u32,
    }

    impl Device for Toy {
        type Decoder = auv_wire::nmea::NmeaDecoder;
        type Message = Tick;
        const COUNTERS: &'static [&'static str] = &["opens"];

        fn decoder(&mut self) -> &mut Self::Decoder {
            &mut self.decoder
        }

        fn is_frame_start(&self, byte: u8) -> bool {
            byte == b'$'
        }

        fn max_frame_bytes(&self) -> usize {
            96
        }

        fn on_open(&mut self, _now_ns: u64, io: &mut DeviceIo<'_>) {
            self.opens += 1;
            io.count(0);
            io.requests().extend_from_slice(b"hello");
        }

        fn on_frame(
            &mut self,
            frame: auv_wire::nmea::Sentence,
            stamp_ns: u64,
            _now_ns: u64,
            _io: &mut DeviceIo<'_>,
        ) -> FrameOutcome<Tick> {
            match frame {
                auv_wire::nmea::Sentence::Gga(g) if g.satellites == Some(99) => {
                    FrameOutcome::Reject(Reject::Range)
                }
                auv_wire::nmea::Sentence::Gga(g) => {
                    let mut header = Header::stamped(stamp_ns, 0);
                    header.status = status::VALID;
                    FrameOutcome::Publish {
                        message: Tick {
                            header,
                            counter: u64::from(g.satellites.unwrap_or(0)),
                            ..Tick::default()
                        },
                        fingerprint: g.latitude_deg.map(f64::to_bits),
                    }
                }
                auv_wire::nmea::Sentence::Rmc(_) => FrameOutcome::Used,
                _ => FrameOutcome::Ignore,
            }
        }
    }

    fn engine(limits: HealthLimits) -> Engine<Toy> {
        Engine::new(
            Toy {
                decoder: auv_wire::nmea::NmeaDecoder::new(),
                opens: 0,
            },
            limits,
            &PortSettings::with_baud(115_200),
        )
    }

    fn gga(sats: u8, lat: f64) -> Vec<u8> {
        let mut out = Vec::new();
        auv_wire::nmea::encode_gga(
            &mut out,
            &auv_wire::nmea::Gga {
                talker: auv_wire::nmea::Talker::GP,
                time_s: Some(100.0),
                latitude_deg: Some(lat),
                longitude_deg: Some(11.5),
                fix_quality: 1,
                satellites: Some(sats),
                hdop: Some(0.9),
                altitude_m: Some(1.0),
                geoid_separation_m: Some(0.0),
                dgps_age_s: None,
                dgps_station: None,
            },
            &auv_wire::nmea::NmeaFormat::PRECISE,
        );
        out
    }

    fn run_bytes(e: &mut Engine<Toy>, bytes: &[u8], now: u64) -> Vec<Tick> {
        let mut out = Vec::new();
        e.push_bytes(bytes, now, &mut |m| out.push(m));
        out
    }

    /// One character at 115200 baud, 8N1.
    fn char_ns() -> u64 {
        PortSettings::with_baud(115_200).char_time_ns()
    }

    #[test]
    fn a_frame_is_stamped_at_the_arrival_of_its_first_byte_not_of_trailing_bytes() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        assert_eq!(e.requests().as_slice(), b"hello");
        assert_eq!(e.take_tally().device[0], 1);
        let frame = gga(7, 48.1);
        let (a, b) = frame.split_at(20);
        // The first 20 bytes read at 100 ms: the first of them came 19 characters earlier.
        assert!(run_bytes(&mut e, a, 100 * MS).is_empty());
        let out = run_bytes(&mut e, b, 102 * MS);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.stamp_ns, 100 * MS - 19 * char_ns());
        assert_eq!(out[0].header.origin_ns, out[0].header.stamp_ns);
        // The sentence ends at CR; the LF that follows must not stamp the next one.
        let out = run_bytes(&mut e, b"\n", 103 * MS);
        assert!(out.is_empty());
        let next = gga(8, 48.2);
        let out = run_bytes(&mut e, &next, 300 * MS);
        assert_eq!(
            out[0].header.stamp_ns,
            300 * MS - (next.len() as u64 - 1) * char_ns()
        );
        assert_eq!(e.take_tally().accepted, 2);
    }

    #[test]
    fn frames_read_together_get_increasing_stamps_spaced_as_the_line_spaced_them() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        let (a, b) = (gga(7, 48.1), gga(8, 48.2));
        let both = [a.clone(), b.clone()].concat();
        let out = run_bytes(&mut e, &both, 500 * MS);
        assert_eq!(out.len(), 2);
        assert_eq!(
            out[1].header.stamp_ns - out[0].header.stamp_ns,
            a.len() as u64 * char_ns()
        );
        assert_eq!(
            out[1].header.stamp_ns,
            500 * MS - (b.len() as u64 - 1) * char_ns()
        );
        // Delivered faster than the line could (a pty): squeezed into the time since the last
        // read, still increasing and never before it.
        let out = run_bytes(&mut e, &both, 500 * MS + 1000);
        assert_eq!(out.len(), 2);
        assert!(out[0].header.stamp_ns > 500 * MS);
        assert!(out[1].header.stamp_ns > out[0].header.stamp_ns);
        assert!(out[1].header.stamp_ns <= 500 * MS + 1000);
    }

    #[test]
    fn a_start_marker_in_old_garbage_does_not_stamp_a_later_frame() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        // A lone '$' that never becomes a sentence, then a real one much later.
        run_bytes(&mut e, b"$", 1_000);
        let late = 5_000_000_000;
        let frame = gga(7, 48.1);
        let out = run_bytes(&mut e, &frame, late);
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].header.stamp_ns,
            late - (frame.len() as u64 - 1) * char_ns()
        );
        assert_eq!(e.take_tally().framing, 1, "the cut candidate is counted");
    }

    #[test]
    fn every_result_of_one_byte_is_drained_and_counted() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        // A corrupted sentence, a good one, one out of range, an RMC (used), garbage.
        let mut bytes = gga(7, 48.1);
        bytes[10] ^= 0x01;
        bytes.extend(gga(9, 48.2));
        bytes.extend(gga(99, 48.3));
        auv_wire::nmea::encode_rmc(
            &mut bytes,
            &auv_wire::nmea::Rmc {
                talker: auv_wire::nmea::Talker::GP,
                time_s: Some(1.0),
                valid: true,
                latitude_deg: Some(1.0),
                longitude_deg: Some(1.0),
                speed_knots: Some(1.0),
                course_true_deg: Some(1.0),
                date: None,
                magnetic_variation_deg: None,
                mode: None,
                nav_status: None,
            },
            &auv_wire::nmea::NmeaFormat::PRECISE,
        );
        bytes.extend_from_slice(b"\x00\xff garbage");
        let out = run_bytes(&mut e, &bytes, 10);
        assert_eq!(out.iter().map(|t| t.counter).collect::<Vec<_>>(), vec![9]);
        let t = e.take_tally();
        assert_eq!((t.accepted, t.checksum, t.range), (2, 1, 1), "{t:?}");
    }

    #[test]
    fn an_idle_line_flushes_a_partial_frame() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        let frame = gga(7, 48.1);
        run_bytes(&mut e, &frame[..30], MS);
        let mut out = Vec::new();
        e.tick(20 * MS, true, &mut |m| out.push(m));
        assert_eq!(e.take_tally().framing, 0, "not idle yet");
        e.tick(60 * MS, true, &mut |m| out.push(m));
        assert_eq!(
            e.take_tally().framing,
            1,
            "the partial sentence was given up"
        );
        // The rest of that sentence, arriving late, is garbage, and the next one decodes.
        let out = run_bytes(&mut e, &frame[30..], 70 * MS);
        assert!(out.is_empty());
        let next = gga(8, 48.2);
        let out = run_bytes(&mut e, &next, 80 * MS);
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].header.stamp_ns,
            80 * MS - (next.len() as u64 - 1) * char_ns()
        );
    }

    #[test]
    fn a_high_error_rate_flags_samples_degraded() {
        let mut e = engine(HealthLimits {
            window_frames: 10,
            max_error_rate: 0.2,
            ..HealthLimits::default()
        });
        e.on_open(0);
        let mut bad = gga(7, 48.1);
        bad[12] ^= 0x02;
        for _ in 0..3 {
            run_bytes(&mut e, &bad, 1);
        }
        assert!(e.error_rate_exceeded());
        let out = run_bytes(&mut e, &gga(8, 48.2), 2);
        assert!(out[0].header.has(status::DEGRADED));
        for _ in 0..10 {
            run_bytes(&mut e, &gga(8, 48.2), 3);
        }
        assert!(!e.error_rate_exceeded());
        let out = run_bytes(&mut e, &gga(8, 48.3), 4);
        assert!(!out[0].header.has(status::DEGRADED));
    }

    #[test]
    fn a_single_bad_frame_at_start_up_does_not_degrade() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        let frame = gga(7, 48.1);
        run_bytes(&mut e, &frame[5..], 1);
        run_bytes(&mut e, &frame, 2);
        assert!(!e.error_rate_exceeded());
    }

    #[test]
    fn bit_identical_readings_beyond_the_limit_lose_valid() {
        let mut e = engine(HealthLimits {
            stuck_limit: 3,
            ..HealthLimits::default()
        });
        e.on_open(0);
        let mut valid = Vec::new();
        for _ in 0..6 {
            let out = run_bytes(&mut e, &gga(7, 48.1), 1);
            valid.push(out[0].header.has(status::VALID));
        }
        // Three identical readings are fine; the fourth in a row is beyond the limit.
        assert_eq!(valid, vec![true, true, true, false, false, false]);
        assert_eq!(e.take_tally().stuck, 3);
        let out = run_bytes(&mut e, &gga(7, 48.2), 1);
        assert!(out[0].header.has(status::VALID), "a new reading clears it");
    }

    #[test]
    fn reopening_forgets_a_partial_frame() {
        let mut e = engine(HealthLimits::default());
        e.on_open(0);
        let frame = gga(7, 48.1);
        run_bytes(&mut e, &frame[..25], 1);
        e.on_open(2);
        assert_eq!(e.device().opens, 2);
        let out = run_bytes(&mut e, &frame, 3);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.stamp_ns, 3);
        assert!(e.device_mut().decoder().poll().is_none());
    }

    #[test]
    fn limits_are_checked() {
        assert!(HealthLimits::default().validate().is_ok());
        let bad = HealthLimits {
            window_frames: 65,
            ..HealthLimits::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "window_frames");
        let bad = HealthLimits {
            max_error_rate: 1.5,
            ..HealthLimits::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "max_error_rate");
    }
}
