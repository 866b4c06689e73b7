//! `auv-depth`: a Keller pressure transmitter on the Keller bus (RS-485, half duplex).
//!
//! At every port open, and whenever the device says it is not initialised or stops
//! answering, the driver sends function 48 (initialise) until it answers; then it polls
//! channel P1 (pressure) at `rate_hz` with function 73, and the temperature channel every
//! `temperature_period_ms` between two pressure polls. One request is outstanding at a time;
//! a reply not complete within `reply_timeout_ms` is a `timeout`, and the next request waits
//! one more time-out so that a late reply is not taken for the next one's.
//!
//! Depth of the vehicle's origin (m, down positive): `(p − p_atm) / (ρ g) − sensor_offset_z_m`,
//! where `sensor_offset_z_m` is the sensor's z in the body frame (down positive). With the
//! vehicle pitched, a sensor forward of the origin also sits higher or lower by
//! `x sin(pitch)`: that term needs the attitude and is left to the estimator.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_range};
use crate::driver::{Device, DeviceIo, FrameOutcome, HealthLimits, Refusal, RefusalReason};
use crate::serial::PortSettings;
use auv_wire::Reject;
use auv_wire::keller::{self, Reply, ReplyBody, ReplyDecoder};
use ipc_types::{DepthSample, Header, Topic, source, status};
use serde::Deserialize;
use tracing::{info, warn};

const MS: u64 = 1_000_000;

/// The `[depth]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    /// The device's bus address (1..=250; 250 is answered by any device).
    pub address: u8,
    /// Pressure polls per second (Hz).
    pub rate_hz: f64,
    /// How often the temperature is read, between two pressure polls (ms).
    pub temperature_period_ms: u64,
    /// The temperature channel: 3 (T), 4 (TOB1) or 5 (TOB2).
    pub temperature_channel: u8,
    /// Time for a reply to be complete (ms).
    pub reply_timeout_ms: u64,
    /// Unanswered requests in a row after which the device is initialised again.
    pub reinit_after_timeouts: u32,
    /// Atmospheric pressure at the surface (Pa).
    pub atmospheric_pa: f64,
    /// Water density (kg/m³; sea water 1025, fresh 997).
    pub water_density_kgpm3: f64,
    /// Gravity (m/s²).
    pub gravity_mps2: f64,
    /// The sensor's z in the body frame (m, down positive).
    pub sensor_offset_z_m: f64,
    /// A depth outside `min_depth_m..=max_depth_m` is rejected as out of range (m).
    pub min_depth_m: f64,
    pub max_depth_m: f64,
}

crate::driver::patched_tables!(DepthConfig);

impl Default for DepthConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(9600),
            health: HealthLimits::with(250, 40),
            address: 1,
            rate_hz: 20.0,
            temperature_period_ms: 1000,
            temperature_channel: keller::T,
            reply_timeout_ms: 40,
            reinit_after_timeouts: 5,
            atmospheric_pa: 101_325.0,
            water_density_kgpm3: 1025.0,
            gravity_mps2: 9.80665,
            sensor_offset_z_m: 0.0,
            min_depth_m: -5.0,
            max_depth_m: 300.0,
        }
    }
}

impl Validate for DepthConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        if !(1..=keller::TRANSPARENT_ADDRESS).contains(&self.address) {
            return Err(FieldError::new(
                "address",
                format!("{} is not in 1..=250", self.address),
            ));
        }
        check_range("rate_hz", self.rate_hz, 0.1..=200.0, "Hz")?;
        if !matches!(
            self.temperature_channel,
            keller::T | keller::TOB1 | keller::TOB2
        ) {
            return Err(FieldError::new(
                "temperature_channel",
                format!(
                    "{} is not 3 (T), 4 (TOB1) or 5 (TOB2)",
                    self.temperature_channel
                ),
            ));
        }
        if self.reply_timeout_ms == 0 || self.reply_timeout_ms as f64 >= 1000.0 / self.rate_hz {
            return Err(FieldError::new(
                "reply_timeout_ms",
                format!(
                    "must be positive and shorter than the poll period ({:.0} ms)",
                    1000.0 / self.rate_hz
                ),
            ));
        }
        check_range(
            "atmospheric_pa",
            self.atmospheric_pa,
            50_000.0..=120_000.0,
            "Pa",
        )?;
        check_range(
            "water_density_kgpm3",
            self.water_density_kgpm3,
            900.0..=1100.0,
            "kg/m³",
        )?;
        check_range("gravity_mps2", self.gravity_mps2, 9.7..=9.9, "m/s²")?;
        check_range("sensor_offset_z_m", self.sensor_offset_z_m, -5.0..=5.0, "m")?;
        check_range("min_depth_m", self.min_depth_m, -100.0..=0.0, "m")?;
        check_range("max_depth_m", self.max_depth_m, 1.0..=11_000.0, "m")?;
        Ok(())
    }
}

/// Depth conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hydrostatics {
    pub atmospheric_pa: f64,
    pub water_density_kgpm3: f64,
    pub gravity_mps2: f64,
    pub sensor_offset_z_m: f64,
}

impl Hydrostatics {
    /// Depth of the vehicle's origin (m, down positive) from the absolute pressure (Pa).
    pub fn depth_m(&self, pressure_pa: f64) -> f64 {
        (pressure_pa - self.atmospheric_pa) / (self.water_density_kgpm3 * self.gravity_mps2)
            - self.sensor_offset_z_m
    }
}

/// What the device is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Sending function 48 until it answers.
    Initialising,
    /// Polling.
    Polling,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Pending {
    /// `None`: initialise; else the channel read.
    channel: Option<u8>,
    sent_ns: u64,
}

/// Counter indices of [`DepthDevice`].
const C_EXCEPTION: usize = 0;

/// The depth device logic.
pub struct DepthDevice {
    decoder: ReplyDecoder,
    config: DepthConfig,
    hydro: Hydrostatics,
    phase: Phase,
    pending: Option<Pending>,
    /// No request before this time (after a time-out, a late reply must not be misread).
    quiet_until_ns: u64,
    next_poll_ns: u64,
    next_temperature_ns: u64,
    period_ns: u64,
    timeouts_in_a_row: u32,
    temperature_c: f64,
    warned_exception: bool,
}

impl DepthDevice {
    pub fn new(config: &DepthConfig) -> Self {
        Self {
            decoder: ReplyDecoder::new(),
            hydro: Hydrostatics {
                atmospheric_pa: config.atmospheric_pa,
                water_density_kgpm3: config.water_density_kgpm3,
                gravity_mps2: config.gravity_mps2,
                sensor_offset_z_m: config.sensor_offset_z_m,
            },
            phase: Phase::Initialising,
            pending: None,
            quiet_until_ns: 0,
            next_poll_ns: 0,
            next_temperature_ns: 0,
            period_ns: (1e9 / config.rate_hz) as u64,
            timeouts_in_a_row: 0,
            temperature_c: f64::NAN,
            warned_exception: false,
            config: config.clone(),
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    fn request(&mut self, channel: Option<u8>, now_ns: u64, io: &mut DeviceIo<'_>) {
        let address = self.config.address;
        match channel {
            None => keller::encode_initialise_request(io.requests(), address),
            Some(ch) => {
                self.decoder.expect_channel(ch);
                keller::encode_read_channel_request(io.requests(), address, ch);
            }
        }
        self.pending = Some(Pending {
            channel,
            sent_ns: now_ns,
        });
    }

    fn is_ours(&self, reply: &Reply) -> bool {
        self.config.address == keller::TRANSPARENT_ADDRESS || reply.address == self.config.address
    }

    fn answered(&mut self) {
        self.pending = None;
        self.timeouts_in_a_row = 0;
    }
}

/// Refusal reason: a depth above `min_depth_m` (m).
pub const R_TOO_SHALLOW: usize = 0;
/// Refusal reason: a depth below `max_depth_m`, or not a number (m).
pub const R_TOO_DEEP: usize = 1;

impl Device for DepthDevice {
    type Decoder = ReplyDecoder;
    type Message = DepthSample;
    const COUNTERS: &'static [&'static str] = &["exception"];
    const NAME: &'static str = "depth";
    const REFUSALS: &'static [RefusalReason] = &[
        RefusalReason {
            counter: "too_shallow",
            describe: |w, depth_m, limit_m| {
                write!(w, "depth {depth_m:.2} m above its limit ({limit_m:.2} m)")
            },
        },
        RefusalReason {
            counter: "too_deep",
            describe: |w, depth_m, limit_m| {
                write!(w, "depth {depth_m:.1} m beyond its limit ({limit_m:.1} m)")
            },
        },
    ];

    fn decoder(&mut self) -> &mut ReplyDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        if self.config.address == keller::TRANSPARENT_ADDRESS {
            (1..=keller::TRANSPARENT_ADDRESS).contains(&byte)
        } else {
            byte == self.config.address
        }
    }

    fn max_frame_bytes(&self) -> usize {
        10
    }

    fn on_open(&mut self, now_ns: u64, _io: &mut DeviceIo<'_>) {
        self.phase = Phase::Initialising;
        self.pending = None;
        self.quiet_until_ns = now_ns;
        self.timeouts_in_a_row = 0;
    }

    fn on_tick(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        let timeout_ns = self.config.reply_timeout_ms * MS;
        if let Some(p) = self.pending {
            if now_ns.saturating_sub(p.sent_ns) < timeout_ns {
                return;
            }
            io.timeout();
            self.pending = None;
            self.quiet_until_ns = now_ns + timeout_ns;
            self.timeouts_in_a_row += 1;
            if self.phase == Phase::Polling
                && self.timeouts_in_a_row >= self.config.reinit_after_timeouts
            {
                warn!(
                    timeouts = self.timeouts_in_a_row,
                    "the pressure sensor stopped answering; initialising it again"
                );
                self.phase = Phase::Initialising;
            }
            return;
        }
        if now_ns < self.quiet_until_ns {
            return;
        }
        match self.phase {
            // Retried at the poll rate until it answers.
            Phase::Initialising if now_ns >= self.next_poll_ns => {
                self.request(None, now_ns, io);
                self.next_poll_ns = now_ns + self.period_ns;
            }
            // The temperature goes first after initialising (every sample carries one), then
            // between two pressure polls, where half a period is left before the next.
            Phase::Polling
                if now_ns >= self.next_temperature_ns
                    && (self.temperature_c.is_nan()
                        || self.next_poll_ns.saturating_sub(now_ns) >= self.period_ns / 2) =>
            {
                self.next_temperature_ns = now_ns + self.config.temperature_period_ms * MS;
                self.request(Some(self.config.temperature_channel), now_ns, io);
            }
            Phase::Polling if now_ns >= self.next_poll_ns => {
                self.request(Some(keller::P1), now_ns, io);
                // On a fixed schedule, without catching up a backlog.
                self.next_poll_ns += self.period_ns;
                if self.next_poll_ns <= now_ns {
                    self.next_poll_ns = now_ns + self.period_ns;
                }
            }
            _ => {}
        }
    }

    fn on_frame(
        &mut self,
        reply: Reply,
        stamp_ns: u64,
        now_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<DepthSample> {
        // Another device on the bus, or a reply nobody is waiting for (late, or an echo).
        let Some(pending) = self.pending.filter(|_| self.is_ours(&reply)) else {
            return FrameOutcome::Ignore;
        };
        match reply.body {
            ReplyBody::Initialise(info) if pending.channel.is_none() => {
                self.answered();
                self.phase = Phase::Polling;
                self.next_poll_ns = now_ns;
                self.next_temperature_ns = now_ns;
                info!(
                    class = info.class,
                    group = info.group,
                    firmware_year = info.year,
                    firmware_week = info.week,
                    "pressure sensor initialised"
                );
                FrameOutcome::Used
            }
            ReplyBody::ChannelValue(value) if pending.channel == Some(value.channel) => {
                self.answered();
                if let Some(t) = value.temperature_degc() {
                    self.temperature_c = f64::from(t);
                    return FrameOutcome::Used;
                }
                let Some(pressure_pa) = value.pressure_pa() else {
                    return FrameOutcome::Ignore;
                };
                let depth_m = self.hydro.depth_m(pressure_pa);
                if depth_m < self.config.min_depth_m {
                    return FrameOutcome::Refuse(Refusal::new(
                        R_TOO_SHALLOW,
                        depth_m,
                        self.config.min_depth_m,
                    ));
                }
                if depth_m.is_nan() || depth_m > self.config.max_depth_m {
                    return FrameOutcome::Refuse(Refusal::new(
                        R_TOO_DEEP,
                        depth_m,
                        self.config.max_depth_m,
                    ));
                }
                let mut header = Header::stamped(stamp_ns, source::DEPTH);
                header.status = status::VALID;
                FrameOutcome::Publish {
                    message: DepthSample {
                        header,
                        pressure_pa,
                        depth_m,
                        temperature_c: self.temperature_c,
                    },
                    fingerprint: Some(u64::from(value.value.to_bits())),
                }
            }
            ReplyBody::Exception { function, code } => {
                self.answered();
                io.count(C_EXCEPTION);
                if code == keller::EXC_NOT_INITIALISED {
                    self.phase = Phase::Initialising;
                } else if !self.warned_exception {
                    self.warned_exception = true;
                    warn!(function, code, "the pressure sensor refused a request");
                }
                FrameOutcome::Ignore
            }
            // An answer to another request than the one pending: that request is over.
            _ => {
                self.pending = None;
                FrameOutcome::Reject(Reject::Framing)
            }
        }
    }

    fn on_reject(&mut self, _reason: Reject, _now_ns: u64, _io: &mut DeviceIo<'_>) {
        // A corrupted reply: its request is over; the next poll goes out on schedule.
        self.pending = None;
    }
}

/// The `auv-depth` driver.
pub struct DepthDriver;

impl Driver for DepthDriver {
    const NAME: &'static str = "auv-depth";
    const ABOUT: &'static str =
        "depth driver: Keller bus pressure transmitter on a serial port, samples on the bus";
    const SECTION: &'static str = "depth";
    const TOPIC: Topic<DepthSample> = ipc_types::topics::DEPTH;
    type Config = DepthConfig;
    type Device = DepthDevice;

    fn tick_ns(config: &DepthConfig) -> u64 {
        // A fifth of the poll period, at most 5 ms: the schedule's jitter.
        ((1e9 / config.rate_hz) as u64 / 5).clamp(MS, 5 * MS)
    }

    fn device(config: &DepthConfig) -> DepthDevice {
        DepthDevice::new(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_wire::keller::{ChannelValue, DeviceInfo};

    #[test]
    fn depth_from_pressure_follows_hydrostatics_and_the_sensor_offset() {
        let h = Hydrostatics {
            atmospheric_pa: 101_325.0,
            water_density_kgpm3: 1025.0,
            gravity_mps2: 9.80665,
            sensor_offset_z_m: 0.0,
        };
        let ten_m = 101_325.0 + 1025.0 * 9.80665 * 10.0;
        assert!((h.depth_m(ten_m) - 10.0).abs() < 1e-9);
        assert!(h.depth_m(101_325.0).abs() < 1e-12);
        // The sensor 0.1 m below the origin reads 0.1 m deeper than the origin is.
        let below = Hydrostatics {
            sensor_offset_z_m: 0.1,
            ..h
        };
        assert!((below.depth_m(ten_m) - 9.9).abs() < 1e-9);
        // 1 bar of gauge pressure in fresh water: about 10.2 m.
        let fresh = Hydrostatics {
            water_density_kgpm3: 997.0,
            ..h
        };
        assert!((fresh.depth_m(201_325.0) - 10.228).abs() < 1e-3);
    }

    fn reply(body: ReplyBody) -> Reply {
        Reply { address: 1, body }
    }

    /// A device on `config`, opened and ticked once at time 0; what it sent.
    fn opened(config: &DepthConfig) -> (DepthDevice, Vec<u8>) {
        let mut d = DepthDevice::new(config);
        let mut requests = Vec::new();
        d.on_open(0, &mut DeviceIo::new(&mut requests));
        d.on_tick(0, &mut DeviceIo::new(&mut requests));
        (d, requests)
    }

    fn decode_requests(bytes: &[u8]) -> Vec<keller::Request> {
        crate::driver::frames_in(keller::RequestDecoder::new(), bytes)
    }

    #[test]
    fn initialises_then_polls_pressure_at_the_rate_and_temperature_now_and_then() {
        let config = DepthConfig {
            rate_hz: 20.0,
            temperature_period_ms: 1000,
            ..DepthConfig::default()
        };
        let (mut d, mut requests) = opened(&config);
        assert_eq!(
            decode_requests(&requests),
            vec![keller::Request::Initialise { address: 1 }]
        );
        requests.clear();
        let out = d.on_frame(
            reply(ReplyBody::Initialise(DeviceInfo::default())),
            1,
            MS,
            &mut DeviceIo::new(&mut requests),
        );
        assert_eq!(out, FrameOutcome::Used);
        assert_eq!(d.phase(), Phase::Polling);
        let mut channels = Vec::new();
        let mut pressure_polls_ms = Vec::new();
        let mut samples = 0;
        // Two seconds, answering every request at once.
        for ms in (1..2001).step_by(5) {
            let now = ms * MS;
            requests.clear();
            d.on_tick(now, &mut DeviceIo::new(&mut requests));
            for q in decode_requests(&requests) {
                let keller::Request::ReadChannel { channel, .. } = q else {
                    panic!("{q:?}")
                };
                channels.push(channel);
                if channel == keller::P1 {
                    pressure_polls_ms.push(ms);
                }
                let value = if channel == keller::P1 { 2.0 } else { 15.5 };
                let out = d.on_frame(
                    reply(ReplyBody::ChannelValue(ChannelValue {
                        channel,
                        value,
                        status: 0,
                    })),
                    now,
                    now,
                    &mut DeviceIo::new(&mut requests),
                );
                if let FrameOutcome::Publish { message, .. } = out {
                    samples += 1;
                    assert!(
                        (message.depth_m - (2.0e5 - 101_325.0) / (1025.0 * 9.80665)).abs() < 1e-9
                    );
                    assert_eq!(message.pressure_pa, 2.0e5);
                }
            }
        }
        let temperatures = channels.iter().filter(|&&c| c == keller::T).count();
        assert_eq!(temperatures, 2, "{channels:?}");
        // The temperature reads go between pressure polls: none of the 20 Hz is lost.
        assert!(
            (39..=40).contains(&samples),
            "{samples} pressure samples in 2 s at 20 Hz"
        );
        let longest_gap_ms = pressure_polls_ms
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap();
        assert!(
            longest_gap_ms <= 55,
            "{longest_gap_ms} ms between pressure polls: {pressure_polls_ms:?}"
        );
    }

    #[test]
    fn a_missing_reply_times_out_and_repeated_time_outs_reinitialise() {
        let config = DepthConfig {
            reply_timeout_ms: 20,
            reinit_after_timeouts: 3,
            ..DepthConfig::default()
        };
        let (mut d, mut requests) = opened(&config);
        d.on_frame(
            reply(ReplyBody::Initialise(DeviceInfo::default())),
            0,
            0,
            &mut DeviceIo::new(&mut requests),
        );
        let mut timeouts = 0;
        for ms in (0..400).step_by(5) {
            let mut io = DeviceIo::new(&mut requests);
            d.on_tick(ms * MS, &mut io);
            timeouts += io.timeouts();
        }
        assert!(timeouts >= 3);
        assert_eq!(d.phase(), Phase::Initialising);
        // A reply that comes when none is pending is ignored.
        let late = reply(ReplyBody::ChannelValue(ChannelValue {
            channel: keller::P1,
            value: 1.0,
            status: 0,
        }));
        d.pending = None;
        assert_eq!(
            d.on_frame(late, 0, 0, &mut DeviceIo::new(&mut requests)),
            FrameOutcome::Ignore
        );
    }

    #[test]
    fn not_initialised_sends_it_back_to_initialising_and_out_of_range_depth_is_rejected() {
        let (mut d, mut requests) = opened(&DepthConfig::default());
        d.on_frame(
            reply(ReplyBody::Initialise(DeviceInfo::default())),
            0,
            0,
            &mut DeviceIo::new(&mut requests),
        );
        d.on_tick(MS, &mut DeviceIo::new(&mut requests));
        let mut io = DeviceIo::new(&mut requests);
        d.on_frame(
            reply(ReplyBody::Exception {
                function: 73,
                code: 32,
            }),
            0,
            0,
            &mut io,
        );
        assert_eq!(io.counted(C_EXCEPTION), 1);
        assert_eq!(d.phase(), Phase::Initialising);
        d.on_tick(100 * MS, &mut DeviceIo::new(&mut requests));
        d.on_frame(
            reply(ReplyBody::Initialise(DeviceInfo::default())),
            0,
            0,
            &mut DeviceIo::new(&mut requests),
        );
        requests.clear();
        d.on_tick(200 * MS, &mut DeviceIo::new(&mut requests));
        // The first poll after initialising reads the temperature: a pressure answer is not
        // the answer to it.
        let deep = reply(ReplyBody::ChannelValue(ChannelValue {
            channel: keller::P1,
            value: 40.0,
            status: 0,
        }));
        assert_eq!(
            d.on_frame(deep, 0, 0, &mut DeviceIo::new(&mut requests)),
            FrameOutcome::Reject(Reject::Framing)
        );
        // 40 bar: about 390 m, deeper than the 300 m limit.
        requests.clear();
        d.on_tick(300 * MS, &mut DeviceIo::new(&mut requests));
        let deep = reply(ReplyBody::ChannelValue(ChannelValue {
            channel: keller::P1,
            value: 40.0,
            status: 0,
        }));
        let refused = d.on_frame(deep, 0, 0, &mut DeviceIo::new(&mut requests));
        assert!(
            matches!(refused, FrameOutcome::Refuse(Refusal { reason: R_TOO_DEEP, value, limit })
                if value > 300.0 && limit == d.config.max_depth_m),
            "{refused:?}"
        );
    }
}
