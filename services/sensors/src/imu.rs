//! `auv-imu`: Xsens MTi over its binary protocol (Xbus), MTData2 output.
//!
//! At every port open the driver configures the device: GoToConfig, SetOutputConfiguration
//! (packet counter and sample time fine with every packet; acceleration, rate of turn and
//! magnetic field as float32 in the NED convention at `rate_hz`), GoToMeasurement, each
//! checked against its acknowledgement and retried after `ack_timeout_ms`. A device that
//! streams MTData2 without acknowledging is used as it is.
//!
//! Conversion: the NED convention puts the sensor's calibrated data in its x forward, y right,
//! z down axes; items that arrive in the ENU or NWU convention (x forward, y left, z up) are
//! turned into those axes first. The mounting rotation then takes them into the body frame.
//! The magnetic field (arbitrary units, 1 = the field at calibration) is scaled to µT by
//! `magnetic_field_ut_per_au`.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_all, check_duration_ms, check_range};
use crate::driver::{
    Device, DeviceIo, FrameOutcome, HealthLimits, Refusal, RefusalReason, Unusable,
};
use crate::geometry::{Mounting, fingerprint, widen};
use crate::serial::PortSettings;
use auv_wire::Reject;
use auv_wire::xsens::{
    self, MAX_PAYLOAD, Message, MtData2, OutputConfiguration, OutputEntry, XsensDecoder, data_id,
    mid,
};
use ipc_types::{Header, ImuSample, Topic, source, status};
use serde::Deserialize;
use tracing::{info, warn};

const MS: u64 = 1_000_000;
/// MTData2 temperature item (float32, °C); not read by `auv-wire`, read here.
const TEMPERATURE: u16 = 0x0810;
/// The frame bits of the NED convention.
const NED: u16 = 0x0004;

/// The `[imu]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    /// Configure the device at every port open; false: use its output as it is.
    pub configure: bool,
    /// Output rate asked for acceleration and rate of turn (Hz); the magnetic field at most
    /// 100 Hz.
    pub rate_hz: u16,
    /// Time to wait for each acknowledgement (ms).
    pub ack_timeout_ms: u64,
    /// Retries of each configuration step before giving up on the sequence.
    pub config_retries: u32,
    /// After a sequence that got no answer, wait this long before starting again (ms).
    pub retry_pause_ms: u64,
    /// The MTi's axes in their z-down form (x along the case, y right, z down through the
    /// base) in the body frame: roll, pitch, yaw (degrees, ZYX). An MTi upright with its x
    /// forward is [0, 0, 0]: its z-up items (ENU/NWU ids) are turned by the driver itself.
    pub mounting_rpy_deg: [f64; 3],
    /// µT per arbitrary unit of the magnetic field: the field strength where the magnetometer
    /// was calibrated (default: 50.1 µT, the operating area of the simulator's default field).
    pub magnetic_field_ut_per_au: f64,
    /// Rate-of-turn range of the device (°/s): a larger reading is rejected.
    pub max_rate_dps: f64,
    /// Accelerometer range (m/s²).
    pub max_specific_force_mps2: f64,
    /// Magnetometer range (a.u.).
    pub max_magnetic_field_au: f64,
}

crate::driver::patched_tables!(ImuConfig);

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(115_200),
            health: HealthLimits::with(200, 50),
            configure: true,
            rate_hz: 100,
            ack_timeout_ms: 500,
            config_retries: 3,
            retry_pause_ms: 2000,
            mounting_rpy_deg: [0.0; 3],
            magnetic_field_ut_per_au: 50.1,
            max_rate_dps: 2000.0,
            max_specific_force_mps2: 160.0,
            max_magnetic_field_au: 8.0,
        }
    }
}

impl Validate for ImuConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        if !(1..=2000).contains(&self.rate_hz) {
            return Err(FieldError::new(
                "rate_hz",
                format!("{} is not in 1..=2000 Hz", self.rate_hz),
            ));
        }
        check_duration_ms("ack_timeout_ms", self.ack_timeout_ms, 1)?;
        check_duration_ms("retry_pause_ms", self.retry_pause_ms, 0)?;
        check_all(
            "mounting_rpy_deg",
            &self.mounting_rpy_deg,
            -360.0..=360.0,
            "°",
        )?;
        check_range(
            "magnetic_field_ut_per_au",
            self.magnetic_field_ut_per_au,
            1.0..=1000.0,
            "µT/a.u.",
        )?;
        check_range("max_rate_dps", self.max_rate_dps, 1.0..=5729.0, "°/s")?;
        check_range(
            "max_specific_force_mps2",
            self.max_specific_force_mps2,
            1.0..=1000.0,
            "m/s²",
        )?;
        check_range(
            "max_magnetic_field_au",
            self.max_magnetic_field_au,
            0.1..=100.0,
            "a.u.",
        )?;
        Ok(())
    }
}

/// One MTData2 packet's readings in the sensor's x forward, y right, z down axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    pub packet_counter: Option<u16>,
    pub rate_radps: [f64; 3],
    pub specific_force_mps2: [f64; 3],
    pub magnetic_field_au: Option<[f64; 3]>,
    pub temperature_c: Option<f64>,
    /// Raw bit patterns of the readings, for the stuck check.
    pub fingerprint: u64,
}

/// Sensor-frame limits for [`read_mtdata2`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuLimits {
    pub max_rate_radps: f64,
    pub max_specific_force_mps2: f64,
    pub max_magnetic_field_au: f64,
}

/// The axes convention an item was sent in (its id's bits 2–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Convention {
    /// ENU or NWU: the sensor axes are x forward, y left, z up.
    ZUp,
    /// NED: x forward, y right, z down.
    ZDown,
}

fn to_z_down(v: [f64; 3], convention: Convention) -> [f64; 3] {
    match convention {
        Convention::ZDown => v,
        Convention::ZUp => [v[0], -v[1], -v[2]],
    }
}

/// Reads an MTData2 payload: acceleration and rate of turn are required; magnetic field,
/// temperature and packet counter are taken when present. Values are checked against the
/// device's ranges and returned in x forward, y right, z down sensor axes.
///
/// `auv-wire`'s [`MtData2::parse`] reads acceleration, rate of turn and magnetic field only
/// in the ENU convention (frame bits 00); this driver asks for NED, so the items are copied
/// into `scratch` with their frame bits cleared (and the convention noted) before parsing.
pub fn read_mtdata2(
    payload: &[u8],
    limits: &ImuLimits,
    scratch: &mut [u8; MAX_PAYLOAD],
) -> Result<ImuReading, Unusable> {
    let mut conventions = [Convention::ZUp; 3];
    let mut temperature_c = None;
    let n = payload.len().min(MAX_PAYLOAD);
    scratch[..n].copy_from_slice(&payload[..n]);
    let mut at = 0;
    while at + 3 <= n {
        let id = u16::from_be_bytes([scratch[at], scratch[at + 1]]);
        let size = usize::from(scratch[at + 2]);
        let data_at = at + 3;
        if data_at + size > n {
            break; // MtData2::parse reports the overrun
        }
        let group = id & !(data_id::FORMAT_MASK | data_id::FRAME_MASK);
        let float32 = id & data_id::FORMAT_MASK == 0;
        let slot = match group {
            data_id::ACCELERATION => Some(0),
            data_id::RATE_OF_TURN => Some(1),
            data_id::MAGNETIC_FIELD => Some(2),
            _ => None,
        };
        if let (Some(slot), true) = (slot, float32) {
            conventions[slot] = match id & data_id::FRAME_MASK {
                0x0 | 0x8 => Convention::ZUp,
                0x4 => Convention::ZDown,
                _ => return Err(Reject::Framing.into()),
            };
            scratch[at..at + 2].copy_from_slice(&group.to_be_bytes());
        } else if id == TEMPERATURE && size == 4 {
            let b = &scratch[data_at..data_at + 4];
            let t = f32::from_be_bytes([b[0], b[1], b[2], b[3]]);
            if !t.is_finite() || !(-60.0..=150.0).contains(&t) {
                return Err(Reject::Range.into());
            }
            temperature_c = Some(f64::from(t));
        }
        at = data_at + size;
    }
    let data = MtData2::parse(&scratch[..n])?;
    let (Some(acc), Some(rate)) = (data.acceleration_mps2, data.rate_of_turn_radps) else {
        return Err(Reject::Framing.into());
    };
    // Not a number: the frame is broken. A number beyond the device's range: refused, saying
    // which reading and by how much.
    let finite = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
    if !finite(&rate) || !finite(&acc) || data.magnetic_field_au.is_some_and(|m| !finite(&m)) {
        return Err(Reject::Range.into());
    }
    let largest = |v: &[f32; 3]| v.iter().map(|x| f64::from(x.abs())).fold(0.0, f64::max);
    let checks = [
        (R_RATE, largest(&rate), limits.max_rate_radps),
        (
            R_SPECIFIC_FORCE,
            largest(&acc),
            limits.max_specific_force_mps2,
        ),
        (
            R_MAGNETIC_FIELD,
            data.magnetic_field_au.map_or(0.0, |m| largest(&m)),
            limits.max_magnetic_field_au,
        ),
    ];
    if let Some(&(reason, value, limit)) = checks.iter().find(|(_, v, l)| v > l) {
        return Err(Refusal::new(reason, value, limit).into());
    }
    let mag = data.magnetic_field_au;
    let bits = acc
        .iter()
        .chain(&rate)
        .chain(mag.iter().flatten())
        .map(|x| u64::from(x.to_bits()));
    Ok(ImuReading {
        packet_counter: data.packet_counter,
        rate_radps: to_z_down(widen(rate), conventions[1]),
        specific_force_mps2: to_z_down(widen(acc), conventions[0]),
        magnetic_field_au: mag.map(|m| to_z_down(widen(m), conventions[2])),
        temperature_c,
        fingerprint: fingerprint(bits),
    })
}

/// A data id without its axes-convention bits when it is calibrated data (acceleration, rate
/// of turn, magnetic field): devices differ in whether they keep them.
fn without_axes_bits(id: u16) -> u16 {
    let group = id & !(data_id::FORMAT_MASK | data_id::FRAME_MASK);
    match group {
        data_id::ACCELERATION | data_id::RATE_OF_TURN | data_id::MAGNETIC_FIELD => {
            id & !data_id::FRAME_MASK
        }
        _ => id,
    }
}

/// Turns a 16-bit wrapping packet counter into a 32-bit one and counts the gaps.
#[derive(Debug, Clone, Copy, Default)]
pub struct CounterUnwrapper {
    last: Option<u16>,
    wraps: u32,
}

impl CounterUnwrapper {
    /// The extended counter, and how many packets are missing before this one.
    pub fn next(&mut self, counter: u16) -> (u32, u32) {
        let mut missing = 0;
        if let Some(last) = self.last {
            if counter < last {
                self.wraps = self.wraps.wrapping_add(1);
            }
            let step = counter.wrapping_sub(last);
            // A step beyond half the range is a restart or a reorder, not a gap.
            if (2..0x8000).contains(&step) {
                missing = u32::from(step - 1);
            }
        }
        self.last = Some(counter);
        ((self.wraps << 16) | u32::from(counter), missing)
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Where the start-up configuration stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the acknowledgement of `step`.
    Configuring(Step),
    /// A sequence got no answer: start again at this time.
    Paused { until_ns: u64 },
    /// Configured (or streaming without acknowledging): reading MTData2.
    Measuring,
}

/// A configuration step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    GoToConfig,
    SetOutputConfiguration,
    GoToMeasurement,
}

impl Step {
    fn ack(self) -> u8 {
        match self {
            Step::GoToConfig => mid::GO_TO_CONFIG_ACK,
            Step::SetOutputConfiguration => mid::OUTPUT_CONFIGURATION,
            Step::GoToMeasurement => mid::GO_TO_MEASUREMENT_ACK,
        }
    }
}

/// Counter indices of [`ImuDevice`].
const C_CONFIG_RETRY: usize = 0;
const C_LOST: usize = 1;

/// The IMU device logic.
pub struct ImuDevice {
    decoder: XsensDecoder,
    config: ImuConfig,
    mounting: Mounting,
    limits: ImuLimits,
    output: OutputConfiguration,
    phase: Phase,
    sent_ns: u64,
    tries: u32,
    /// MTData2 arrived since the configuration began.
    streaming: bool,
    counter: CounterUnwrapper,
    magnetic_field_ut: [f64; 3],
    temperature_c: f64,
    scratch: Box<[u8; MAX_PAYLOAD]>,
    warned_mismatch: bool,
    warned_error: bool,
}

impl ImuDevice {
    pub fn new(config: &ImuConfig) -> Self {
        let magnetometer_hz = config.rate_hz.min(100);
        let entries = [
            OutputEntry {
                data_id: data_id::PACKET_COUNTER,
                frequency_hz: 0xFFFF,
            },
            OutputEntry {
                data_id: data_id::SAMPLE_TIME_FINE,
                frequency_hz: 0xFFFF,
            },
            OutputEntry {
                data_id: data_id::ACCELERATION | NED,
                frequency_hz: config.rate_hz,
            },
            OutputEntry {
                data_id: data_id::RATE_OF_TURN | NED,
                frequency_hz: config.rate_hz,
            },
            OutputEntry {
                data_id: data_id::MAGNETIC_FIELD | NED,
                frequency_hz: magnetometer_hz,
            },
        ];
        Self {
            decoder: XsensDecoder::new(),
            mounting: Mounting::from_rpy_deg(config.mounting_rpy_deg),
            limits: ImuLimits {
                max_rate_radps: config.max_rate_dps.to_radians(),
                max_specific_force_mps2: config.max_specific_force_mps2,
                max_magnetic_field_au: config.max_magnetic_field_au,
            },
            output: OutputConfiguration::new(&entries).unwrap_or_else(|| {
                OutputConfiguration::new(&[]).expect("an empty configuration fits")
            }),
            phase: Phase::Measuring,
            sent_ns: 0,
            tries: 0,
            streaming: false,
            counter: CounterUnwrapper::default(),
            magnetic_field_ut: [f64::NAN; 3],
            temperature_c: f64::NAN,
            scratch: Box::new([0; MAX_PAYLOAD]),
            warned_mismatch: false,
            warned_error: false,
            config: config.clone(),
        }
    }

    /// The output configuration the driver asks for.
    pub fn output_configuration(&self) -> &OutputConfiguration {
        &self.output
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    fn send(&mut self, step: Step, now_ns: u64, io: &mut DeviceIo<'_>) {
        let out = io.requests();
        match step {
            Step::GoToConfig => xsens::encode_go_to_config(out),
            Step::SetOutputConfiguration => {
                // At most 32 entries: always encodable.
                let _ = xsens::encode_set_output_configuration(out, self.output.entries());
            }
            Step::GoToMeasurement => xsens::encode_go_to_measurement(out),
        }
        self.phase = Phase::Configuring(step);
        self.sent_ns = now_ns;
    }

    fn begin(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        self.tries = 1;
        self.streaming = false;
        self.send(Step::GoToConfig, now_ns, io);
    }

    fn next_step(&mut self, step: Step, now_ns: u64, io: &mut DeviceIo<'_>) {
        self.tries = 1;
        self.send(step, now_ns, io);
    }

    fn on_ack(&mut self, message: &Message, now_ns: u64, io: &mut DeviceIo<'_>) {
        let Phase::Configuring(step) = self.phase else {
            return;
        };
        if message.mid() != step.ack() {
            return;
        }
        match step {
            Step::GoToConfig => self.next_step(Step::SetOutputConfiguration, now_ns, io),
            Step::SetOutputConfiguration => {
                let applied = OutputConfiguration::parse(message.payload());
                if applied.as_ref() != Ok(&self.output) && !self.warned_mismatch {
                    self.warned_mismatch = true;
                    let same_but_axes = applied.as_ref().is_ok_and(|a| {
                        a.entries().len() == self.output.entries().len()
                            && a.entries().iter().zip(self.output.entries()).all(|(x, y)| {
                                x.frequency_hz == y.frequency_hz
                                    && without_axes_bits(x.data_id) == without_axes_bits(y.data_id)
                            })
                    });
                    if same_but_axes {
                        info!(
                            "the IMU keeps its own axes convention for calibrated data; its items are converted by their ids"
                        );
                    } else {
                        warn!(
                            asked = ?self.output.entries(),
                            applied = ?applied.as_ref().map(|c| c.entries()),
                            "the IMU applied another output configuration than asked"
                        );
                    }
                }
                self.next_step(Step::GoToMeasurement, now_ns, io);
            }
            Step::GoToMeasurement => {
                self.phase = Phase::Measuring;
                info!("IMU configured and measuring");
            }
        }
    }

    fn sample(
        &mut self,
        payload: &[u8],
        stamp_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<ImuSample> {
        let reading = match read_mtdata2(payload, &self.limits, &mut self.scratch) {
            Ok(r) => r,
            Err(why) => return why.into(),
        };
        self.streaming = true;
        let device_counter = match reading.packet_counter {
            Some(c) => {
                let (extended, missing) = self.counter.next(c);
                for _ in 0..missing.min(1000) {
                    io.count(C_LOST);
                }
                extended
            }
            None => 0,
        };
        if let Some(m) = reading.magnetic_field_au {
            let ut = m.map(|x| x * self.config.magnetic_field_ut_per_au);
            self.magnetic_field_ut = self.mounting.to_body(ut);
        }
        if let Some(t) = reading.temperature_c {
            self.temperature_c = t;
        }
        let mut header = Header::stamped(stamp_ns, source::IMU);
        header.status = status::VALID;
        FrameOutcome::Publish {
            message: ImuSample {
                header,
                angular_rate_radps: self.mounting.to_body(reading.rate_radps),
                specific_force_mps2: self.mounting.to_body(reading.specific_force_mps2),
                magnetic_field_ut: self.magnetic_field_ut,
                temperature_c: self.temperature_c,
                device_counter,
                reserved: 0,
            },
            fingerprint: Some(reading.fingerprint),
        }
    }
}

/// Refusal reason: a rate of turn beyond `max_rate_radps` (rad/s).
pub const R_RATE: usize = 0;
/// Refusal reason: a specific force beyond `max_specific_force_mps2` (m/s²).
pub const R_SPECIFIC_FORCE: usize = 1;
/// Refusal reason: a magnetic field beyond `max_magnetic_field_au` (a.u.).
pub const R_MAGNETIC_FIELD: usize = 2;

impl Device for ImuDevice {
    type Decoder = XsensDecoder;
    type Message = ImuSample;
    const COUNTERS: &'static [&'static str] = &["config_retry", "lost"];
    const NAME: &'static str = "imu";
    const REFUSALS: &'static [RefusalReason] = &[
        RefusalReason {
            counter: "rate_range",
            describe: |w, v, limit| write!(w, "rate of turn {v:.1} rad/s (limit {limit:.1} rad/s)"),
        },
        RefusalReason {
            counter: "accel_range",
            describe: |w, v, limit| write!(w, "specific force {v:.1} m/s² (limit {limit:.1} m/s²)"),
        },
        RefusalReason {
            counter: "mag_range",
            describe: |w, v, limit| write!(w, "magnetic field {v:.2} a.u. (limit {limit:.2} a.u.)"),
        },
    ];

    fn decoder(&mut self) -> &mut XsensDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        byte == 0xFA
    }

    fn max_frame_bytes(&self) -> usize {
        6 + MAX_PAYLOAD + 1
    }

    fn on_open(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        self.counter.reset();
        if self.config.configure {
            self.begin(now_ns, io);
        } else {
            self.phase = Phase::Measuring;
        }
    }

    fn on_tick(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        match self.phase {
            Phase::Configuring(step)
                if now_ns.saturating_sub(self.sent_ns) >= self.config.ack_timeout_ms * MS =>
            {
                if self.tries <= self.config.config_retries {
                    self.tries += 1;
                    io.count(C_CONFIG_RETRY);
                    warn!(
                        ?step,
                        timeout_ms = self.config.ack_timeout_ms,
                        attempt = self.tries,
                        "IMU did not acknowledge; retrying"
                    );
                    self.send(step, now_ns, io);
                } else if self.streaming {
                    warn!(
                        ?step,
                        "IMU streams MTData2 without acknowledging its configuration; using its output as it is"
                    );
                    self.phase = Phase::Measuring;
                } else {
                    warn!(
                        ?step,
                        pause_ms = self.config.retry_pause_ms,
                        "IMU does not answer its configuration; starting again after a pause"
                    );
                    self.phase = Phase::Paused {
                        until_ns: now_ns + self.config.retry_pause_ms * MS,
                    };
                }
            }
            Phase::Paused { until_ns } if now_ns >= until_ns => {
                io.count(C_CONFIG_RETRY);
                self.begin(now_ns, io);
            }
            _ => {}
        }
    }

    fn on_frame(
        &mut self,
        message: Message,
        stamp_ns: u64,
        now_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<ImuSample> {
        match message.mid() {
            mid::MT_DATA2 => self.sample(message.payload(), stamp_ns, io),
            mid::GO_TO_CONFIG_ACK | mid::OUTPUT_CONFIGURATION | mid::GO_TO_MEASUREMENT_ACK => {
                self.on_ack(&message, now_ns, io);
                FrameOutcome::Ignore
            }
            mid::WAKE_UP => {
                if self.config.configure {
                    info!("IMU woke up (reset or power cycle); configuring it again");
                    self.begin(now_ns, io);
                }
                FrameOutcome::Ignore
            }
            mid::ERROR => {
                if !self.warned_error {
                    self.warned_error = true;
                    warn!(code = ?message.payload().first(), phase = ?self.phase, "IMU reported an error");
                }
                FrameOutcome::Ignore
            }
            _ => FrameOutcome::Ignore,
        }
    }
}

/// The `auv-imu` driver.
pub struct ImuDriver;

impl Driver for ImuDriver {
    const NAME: &'static str = "auv-imu";
    const ABOUT: &'static str =
        "IMU driver: Xsens MTi (MTData2) on a serial port, samples on the bus";
    const SECTION: &'static str = "imu";
    const TOPIC: Topic<ImuSample> = ipc_types::topics::IMU;
    type Config = ImuConfig;
    type Device = ImuDevice;

    fn device(config: &ImuConfig) -> ImuDevice {
        ImuDevice::new(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(out: &mut Vec<u8>, id: u16, data: &[u8]) {
        out.extend_from_slice(&id.to_be_bytes());
        out.push(data.len() as u8);
        out.extend_from_slice(data);
    }

    fn floats(v: [f32; 3]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_be_bytes()).collect()
    }

    fn payload(frame_bits: u16, acc: [f32; 3], rate: [f32; 3], mag: [f32; 3]) -> Vec<u8> {
        let mut p = Vec::new();
        item(&mut p, data_id::PACKET_COUNTER, &7u16.to_be_bytes());
        item(&mut p, data_id::SAMPLE_TIME_FINE, &1234u32.to_be_bytes());
        item(&mut p, data_id::ACCELERATION | frame_bits, &floats(acc));
        item(&mut p, data_id::RATE_OF_TURN | frame_bits, &floats(rate));
        item(&mut p, data_id::MAGNETIC_FIELD | frame_bits, &floats(mag));
        p
    }

    fn limits() -> ImuLimits {
        ImuLimits {
            max_rate_radps: 2000f64.to_radians(),
            max_specific_force_mps2: 160.0,
            max_magnetic_field_au: 8.0,
        }
    }

    fn read(p: &[u8]) -> Result<ImuReading, Unusable> {
        read_mtdata2(p, &limits(), &mut [0; MAX_PAYLOAD])
    }

    #[test]
    fn ned_items_are_taken_as_is_and_enu_nwu_items_are_turned_into_z_down_axes() {
        let acc = [0.5, 0.25, -9.75];
        let rate = [0.125, -0.5, 1.0];
        let mag = [0.5, -0.125, 0.75];
        let ned = read(&payload(NED, acc, rate, mag)).unwrap();
        assert_eq!(ned.specific_force_mps2, [0.5, 0.25, -9.75]);
        assert_eq!(ned.rate_radps, [0.125, -0.5, 1.0]);
        assert_eq!(ned.magnetic_field_au, Some([0.5, -0.125, 0.75]));
        assert_eq!(ned.packet_counter, Some(7));
        // ENU/NWU: the sensor's y points left and z up. At rest and level, an accelerometer
        // reads +g on z up, which is −g on z down.
        for bits in [0x0, 0x8] {
            let up = read(&payload(bits, [0.5, 0.25, 9.75], rate, mag)).unwrap();
            assert_eq!(up.specific_force_mps2, [0.5, -0.25, -9.75]);
            assert_eq!(up.rate_radps, [0.125, 0.5, -1.0]);
            assert_eq!(up.magnetic_field_au, Some([0.5, 0.125, -0.75]));
        }
    }

    #[test]
    fn ranges_missing_items_and_temperature() {
        let ok = payload(NED, [0.0, 0.0, -9.8], [0.0; 3], [0.5, 0.0, 0.8]);
        let mut with_t = ok.clone();
        item(&mut with_t, TEMPERATURE, &21.5f32.to_be_bytes());
        assert_eq!(read(&with_t).unwrap().temperature_c, Some(21.5));
        // A rate beyond the device's range (2000 °/s ≈ 34.9 rad/s).
        let limits = limits();
        let refused = |p: &[u8]| match read(p) {
            Err(Unusable::Refuse(r)) => (r.reason, r.value, r.limit),
            other => panic!("{other:?}"),
        };
        assert_eq!(
            refused(&payload(NED, [0.0; 3], [0.0, 0.0, 40.0], [0.5; 3])),
            (R_RATE, 40.0, limits.max_rate_radps)
        );
        assert_eq!(
            refused(&payload(NED, [200.0, 0.0, 0.0], [0.0; 3], [0.5; 3])),
            (R_SPECIFIC_FORCE, 200.0, limits.max_specific_force_mps2)
        );
        assert_eq!(
            refused(&payload(NED, [0.0; 3], [0.0; 3], [9.0, 0.0, 0.0])),
            (R_MAGNETIC_FIELD, 9.0, limits.max_magnetic_field_au)
        );
        assert_eq!(
            read(&payload(NED, [f32::NAN, 0.0, 0.0], [0.0; 3], [0.5; 3])),
            Err(Reject::Range.into())
        );
        assert_eq!(
            read(&payload(NED, [f32::INFINITY, 0.0, 0.0], [0.0; 3], [0.5; 3])),
            Err(Reject::Range.into())
        );
        let mut hot = ok.clone();
        item(&mut hot, TEMPERATURE, &f32::NAN.to_be_bytes());
        assert_eq!(read(&hot), Err(Reject::Range.into()));
        // Without a rate of turn there is no IMU sample.
        let mut p = Vec::new();
        item(&mut p, data_id::ACCELERATION | NED, &floats([0.0; 3]));
        assert_eq!(read(&p), Err(Reject::Framing.into()));
        // Frame bits 11 do not exist; a truncated item is framing.
        assert_eq!(
            read(&payload(0xC, [0.0; 3], [0.0; 3], [0.5; 3])),
            Err(Reject::Framing.into())
        );
        assert_eq!(read(&ok[..ok.len() - 2]), Err(Reject::Framing.into()));
    }

    #[test]
    fn the_mounting_rotation_takes_sensor_axes_into_the_body_frame() {
        // Mounted turned 90° to starboard (yaw 90°): the sensor's forward is the body's
        // starboard, the sensor's right is the body's aft.
        let config = ImuConfig {
            mounting_rpy_deg: [0.0, 0.0, 90.0],
            magnetic_field_ut_per_au: 50.0,
            ..ImuConfig::default()
        };
        let mut device = ImuDevice::new(&config);
        let mut requests = Vec::new();
        let mut io = DeviceIo::new(&mut requests);
        let p = payload(
            NED,
            [1.0, 2.0, -9.75],
            [0.125, 0.25, 0.5],
            [0.5, 0.25, 0.75],
        );
        let message = Message::new(mid::MT_DATA2, &p).unwrap();
        let FrameOutcome::Publish { message: s, .. } = device.on_frame(message, 42, 43, &mut io)
        else {
            panic!("no sample");
        };
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(
            close(s.specific_force_mps2, [-2.0, 1.0, -9.75]),
            "{:?}",
            s.specific_force_mps2
        );
        assert!(close(s.angular_rate_radps, [-0.25, 0.125, 0.5]));
        assert!(
            close(s.magnetic_field_ut, [-12.5, 25.0, 37.5]),
            "a.u. × 50 µT"
        );
        assert_eq!(s.header.stamp_ns, 42);
        assert_eq!(s.header.origin_ns, 42);
        assert_eq!(s.header.source, source::IMU);
        assert!(s.header.has(status::VALID));
        assert_eq!(s.device_counter, 7);
        assert!(s.temperature_c.is_nan(), "not sent");
    }

    #[test]
    fn packet_counter_wraps_and_gaps_are_counted() {
        let mut c = CounterUnwrapper::default();
        assert_eq!(c.next(65534), (65534, 0));
        assert_eq!(c.next(65535), (65535, 0));
        assert_eq!(c.next(0), (65536, 0));
        assert_eq!(c.next(3), (65539, 2));
        assert_eq!(c.next(3), (65539, 0), "a repeat is not a gap");
    }

    /// Hands `device` an ack; `requests` then holds only what it sends in answer.
    fn ack(device: &mut ImuDevice, mid: u8, payload: &[u8], now: u64, requests: &mut Vec<u8>) {
        requests.clear();
        let mut io = DeviceIo::new(requests);
        let outcome = device.on_frame(Message::new(mid, payload).unwrap(), now, now, &mut io);
        assert_eq!(outcome, FrameOutcome::Ignore);
    }

    fn decode_requests(bytes: &[u8]) -> Vec<Message> {
        crate::driver::frames_in(XsensDecoder::new(), bytes)
    }

    #[test]
    fn the_configuration_sequence_follows_the_acks() {
        let mut device = ImuDevice::new(&ImuConfig::default());
        let mut requests = Vec::new();
        device.on_open(0, &mut DeviceIo::new(&mut requests));
        assert_eq!(requests, [0xFA, 0xFF, 0x30, 0x00, 0xD1], "GoToConfig");
        // An ack of something else does not advance it.
        ack(
            &mut device,
            mid::GO_TO_MEASUREMENT_ACK,
            &[],
            1,
            &mut requests,
        );
        assert!(requests.is_empty());
        ack(&mut device, mid::GO_TO_CONFIG_ACK, &[], 2, &mut requests);
        let sent = decode_requests(&requests);
        assert_eq!(sent.len(), 1);
        assert_eq!(sent[0].mid(), mid::SET_OUTPUT_CONFIGURATION);
        let asked = OutputConfiguration::parse(sent[0].payload()).unwrap();
        let ids: Vec<(u16, u16)> = asked
            .entries()
            .iter()
            .map(|e| (e.data_id, e.frequency_hz))
            .collect();
        assert_eq!(
            ids,
            vec![
                (0x1020, 0xFFFF),
                (0x1060, 0xFFFF),
                (0x4024, 100),
                (0x8024, 100),
                (0xC024, 100)
            ]
        );
        ack(
            &mut device,
            mid::OUTPUT_CONFIGURATION,
            sent[0].payload(),
            3,
            &mut requests,
        );
        assert_eq!(requests, [0xFA, 0xFF, 0x10, 0x00, 0xF1], "GoToMeasurement");
        ack(
            &mut device,
            mid::GO_TO_MEASUREMENT_ACK,
            &[],
            4,
            &mut requests,
        );
        assert_eq!(device.phase(), Phase::Measuring);
        assert!(requests.is_empty());
    }

    #[test]
    fn an_unacknowledged_step_is_retried_then_paused_or_used_as_it_streams() {
        let config = ImuConfig {
            ack_timeout_ms: 100,
            config_retries: 2,
            retry_pause_ms: 1000,
            ..ImuConfig::default()
        };
        let mut device = ImuDevice::new(&config);
        let mut requests = Vec::new();
        device.on_open(0, &mut DeviceIo::new(&mut requests));
        let mut retries = 0;
        for t in (10..=350).step_by(10) {
            let mut io = DeviceIo::new(&mut requests);
            device.on_tick(t * MS, &mut io);
            retries += io.counted(C_CONFIG_RETRY);
        }
        assert_eq!(retries, 2);
        assert_eq!(
            decode_requests(&requests).len(),
            3,
            "GoToConfig three times"
        );
        assert!(matches!(device.phase(), Phase::Paused { .. }));
        requests.clear();
        let mut io = DeviceIo::new(&mut requests);
        device.on_tick(1400 * MS, &mut io);
        assert_eq!(
            decode_requests(&requests)[0].mid(),
            mid::GO_TO_CONFIG,
            "starts again"
        );

        // A device that streams but never acks is used as it is.
        let mut device = ImuDevice::new(&config);
        requests.clear();
        device.on_open(0, &mut DeviceIo::new(&mut requests));
        let p = payload(NED, [0.0, 0.0, -9.8], [0.0; 3], [0.5, 0.0, 0.8]);
        let mut io = DeviceIo::new(&mut requests);
        let out = device.on_frame(Message::new(mid::MT_DATA2, &p).unwrap(), 5, 5, &mut io);
        assert!(
            matches!(out, FrameOutcome::Publish { .. }),
            "its samples are published meanwhile"
        );
        for t in (10..=400).step_by(10) {
            device.on_tick(t * MS, &mut DeviceIo::new(&mut requests));
        }
        assert_eq!(device.phase(), Phase::Measuring);
    }

    #[test]
    fn config_checks_name_the_field() {
        assert!(ImuConfig::default().validate().is_ok());
        let bad = ImuConfig {
            rate_hz: 0,
            ..ImuConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "rate_hz");
        let mut bad = ImuConfig::default();
        bad.serial.parity = "sometimes".into();
        assert_eq!(bad.validate().unwrap_err().field, "serial.parity");
        let bad = ImuConfig {
            mounting_rpy_deg: [0.0, f64::NAN, 0.0],
            ..ImuConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "mounting_rpy_deg");
    }
}
