//! The IMU as an Xsens MTi on its binary protocol (Xbus, MTData2).
//!
//! # Behaviour
//!
//! - Powers up in measurement mode, streaming MTData2 (`0x36`) with the default output
//!   configuration: packet counter and sample time fine with every packet, quaternion (ENU),
//!   acceleration, rate of turn and magnetic field at 100 Hz, status word with every packet.
//! - `GoToConfig` (`0x30`) → ack `0x31`, streaming stops. `GoToMeasurement` (`0x10`) → ack
//!   `0x11`, streaming starts at the next sample.
//! - `SetOutputConfiguration` (`0xC0`) in config mode → ack `0xC1` carrying the configuration
//!   applied: the entries this emulator supports, in the order given (packet counter `0x1020`,
//!   sample time fine `0x1060`, quaternion `0x201x`, Euler angles `0x203x` with their frame
//!   bits ENU/NED/NWU, acceleration `0x4020`, rate of turn `0x8020`, magnetic field `0xC020`,
//!   status word `0xE020`; float32 only; other ids, number formats, and frequency 0 are left
//!   out). The packet rate is the highest frequency asked for (capped at `max_output_hz`; only
//!   `0xFFFF` entries: the spec's rate); an item at a lower frequency is sent in every k-th
//!   packet, k = round(packet rate / its frequency). With an empty payload (the request form)
//!   → ack with the current configuration. In measurement mode → error `0x42` code 4.
//! - `ReqDID` (`0x00`) → `DeviceID` (`0x01`, u32); `ReqProductCode` (`0x1C`) → `0x1D` (ASCII);
//!   `Reset` (`0x40`) → ack `0x41`, then `WakeUp` (`0x3E`) and measurement mode;
//!   `WakeUpAck` (`0x3F`) → config mode. Anything else → error `0x42` code 4 (message invalid).
//!
//! # Data
//!
//! The sensor frame is the MTi's own: with `mounting = "upright"` (the default) the case sits
//! upright in the hull, sensor x forward, y to port, z up; `"inverted"` is upside down, sensor
//! axes = body axes (x forward, y starboard, z down). Acceleration is the specific force (at
//! rest, upright: +9.81 m/s² on z), rate of turn rad/s, magnetic field normalised to the local
//! field's magnitude (a.u., ≈ 1), all in the sensor frame; orientation is the sensor frame's
//! attitude in the local frame the item's id names (ENU default: heading north is yaw +90°),
//! with a slowly varying error (first-order Gauss-Markov, σ `orientation_error_deg`).
//! Sample time fine: simulated time in 100 µs ticks. Status word: self-test and filter valid.
//!
//! Faults: `stuck` repeats the last measurement (counter and time go on); `nan` makes every
//! float NaN inside well-formed frames.

use super::{Context, Emulator, Schedule};
use crate::link::Tx;
use crate::sensors::{ImuModel, ImuReading, ImuSpec, Noise, body_to_ned};
use auv_wire::Decoded;
use auv_wire::xsens::{
    self, CoordFrame, Euler, MAX_OUTPUT_ENTRIES, Message, MtData2, OutputConfiguration,
    OutputEntry, Quaternion, XsensDecoder, data_id, mid,
};
use ipc_types::{SimDevice, SimFaultKind};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

/// How the MTi sits in the hull.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ImuMounting {
    /// Case upright: sensor x forward, y port, z up.
    #[default]
    Upright,
    /// Upside down: sensor x forward, y starboard, z down (the body axes).
    Inverted,
}

/// `[imu]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    pub mounting: ImuMounting,
    /// 1σ of the orientation output's error, roll, pitch, yaw (°); the MTi's static figures.
    pub orientation_error_deg: [f64; 3],
    /// Correlation time of that error (s).
    pub orientation_error_tau_s: f64,
    /// The highest output frequency the device accepts (Hz).
    pub max_output_hz: f64,
    /// Answer to ReqDID.
    pub device_id: u32,
    /// Answer to ReqProductCode.
    pub product_code: String,
    /// The sensor model; `spec.rate_hz` is the default output rate.
    pub spec: ImuSpec,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            mounting: ImuMounting::Upright,
            orientation_error_deg: [0.5, 0.5, 1.0],
            orientation_error_tau_s: 30.0,
            max_output_hz: 400.0,
            device_id: 0x0330_0001,
            product_code: "MTi-300-2A8G4".to_owned(),
            spec: ImuSpec::default(),
        }
    }
}

/// Xsens error code: the message sent is invalid.
const ERROR_INVALID_MESSAGE: u8 = 4;
const REQ_DID: u8 = 0x00;
const DEVICE_ID: u8 = 0x01;
const REQ_PRODUCT_CODE: u8 = 0x1C;
const PRODUCT_CODE: u8 = 0x1D;
const RESET: u8 = 0x40;
const WAKE_UP_ACK: u8 = 0x3F;
/// "Self test OK" and "filter valid" in the status word.
const STATUS_OK: u32 = 0b11;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Item {
    Counter,
    Time,
    Quaternion(CoordFrame),
    Euler(CoordFrame),
    Acceleration,
    RateOfTurn,
    MagneticField,
    Status,
}

#[derive(Debug, Clone, Copy)]
struct Output {
    item: Item,
    /// Sent in every `every`-th packet.
    every: u64,
}

/// The configuration in force.
#[derive(Debug, Clone)]
struct ActiveConfig {
    applied: OutputConfiguration,
    outputs: [Option<Output>; MAX_OUTPUT_ENTRIES],
    packet_rate_hz: f64,
}

fn frame_of(id: u16) -> Option<CoordFrame> {
    match id & data_id::FRAME_MASK {
        0x0 => Some(CoordFrame::Enu),
        0x4 => Some(CoordFrame::Ned),
        0x8 => Some(CoordFrame::Nwu),
        _ => None,
    }
}

impl ActiveConfig {
    /// Applies what `requested` asks for, keeping what this device supports.
    fn apply(requested: &[OutputEntry], base_rate_hz: f64, max_hz: f64) -> Self {
        let mut kept = [OutputEntry::default(); MAX_OUTPUT_ENTRIES];
        let mut items = [None; MAX_OUTPUT_ENTRIES];
        let mut n = 0;
        for entry in requested {
            let id = entry.data_id;
            let base = id & !(data_id::FORMAT_MASK | data_id::FRAME_MASK);
            let float = id & data_id::FORMAT_MASK == 0;
            let (item, sent_id) = match base {
                _ if id == data_id::PACKET_COUNTER => (Item::Counter, id),
                _ if id == data_id::SAMPLE_TIME_FINE => (Item::Time, id),
                _ if id == data_id::STATUS_WORD => (Item::Status, id),
                data_id::QUATERNION if float => match frame_of(id) {
                    Some(f) => (Item::Quaternion(f), id),
                    None => continue,
                },
                data_id::EULER_ANGLES if float => match frame_of(id) {
                    Some(f) => (Item::Euler(f), id),
                    None => continue,
                },
                // Calibrated data are always in the sensor frame: frame bits are dropped.
                data_id::ACCELERATION if float => (Item::Acceleration, data_id::ACCELERATION),
                data_id::RATE_OF_TURN if float => (Item::RateOfTurn, data_id::RATE_OF_TURN),
                data_id::MAGNETIC_FIELD if float => (Item::MagneticField, data_id::MAGNETIC_FIELD),
                _ => continue,
            };
            if entry.frequency_hz == 0 || n == MAX_OUTPUT_ENTRIES {
                continue;
            }
            let frequency_hz = if entry.frequency_hz == 0xFFFF {
                0xFFFF
            } else {
                (f64::from(entry.frequency_hz).min(max_hz)) as u16
            };
            kept[n] = OutputEntry {
                data_id: sent_id,
                frequency_hz,
            };
            items[n] = Some(item);
            n += 1;
        }
        let fastest = kept[..n]
            .iter()
            .filter(|e| e.frequency_hz != 0xFFFF)
            .map(|e| f64::from(e.frequency_hz))
            .fold(0.0, f64::max);
        let packet_rate_hz = if fastest > 0.0 {
            fastest
        } else {
            base_rate_hz.min(max_hz)
        };
        let mut outputs = [None; MAX_OUTPUT_ENTRIES];
        for i in 0..n {
            let every = if kept[i].frequency_hz == 0xFFFF {
                1
            } else {
                (packet_rate_hz / f64::from(kept[i].frequency_hz))
                    .round()
                    .max(1.0) as u64
            };
            outputs[i] = items[i].map(|item| Output { item, every });
        }
        Self {
            applied: OutputConfiguration::new(&kept[..n]).unwrap_or_else(|| {
                OutputConfiguration::new(&[]).expect("an empty configuration fits")
            }),
            outputs,
            packet_rate_hz,
        }
    }
}

/// The power-up output configuration.
fn default_entries(rate_hz: u16) -> [OutputEntry; 7] {
    let e = |data_id, frequency_hz| OutputEntry {
        data_id,
        frequency_hz,
    };
    [
        e(data_id::PACKET_COUNTER, 0xFFFF),
        e(data_id::SAMPLE_TIME_FINE, 0xFFFF),
        e(data_id::QUATERNION, rate_hz),
        e(data_id::ACCELERATION, rate_hz),
        e(data_id::RATE_OF_TURN, rate_hz),
        e(data_id::MAGNETIC_FIELD, rate_hz),
        e(data_id::STATUS_WORD, 0xFFFF),
    ]
}

/// The emulated MTi.
pub struct ImuEmulator {
    decoder: XsensDecoder,
    core: Core,
}

struct Core {
    config: ImuConfig,
    model: ImuModel,
    orientation_noise: Noise,
    orientation_error_rad: [f64; 3],
    sensor_to_body: Matrix3<f64>,
    measuring: bool,
    active: ActiveConfig,
    schedule: Schedule,
    packets: u64,
    /// The last measurement: reading and attitude (with its error), repeated while stuck.
    held: Option<(ImuReading, Rotation3<f64>)>,
    payload: Vec<u8>,
    rejected: u64,
}

impl ImuEmulator {
    pub fn new(config: ImuConfig, noise: Noise, orientation_noise: Noise) -> Self {
        let mut orientation_noise = orientation_noise;
        let orientation_error_rad = config
            .orientation_error_deg
            .map(|s| orientation_noise.gauss(s.to_radians()));
        let sensor_to_body = match config.mounting {
            ImuMounting::Upright => Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)),
            ImuMounting::Inverted => Matrix3::identity(),
        };
        let rate = config.spec.rate_hz.min(config.max_output_hz);
        let active = ActiveConfig::apply(
            &default_entries(rate.round() as u16),
            rate,
            config.max_output_hz,
        );
        let schedule = Schedule::new(active.packet_rate_hz, 1.0 / active.packet_rate_hz);
        Self {
            decoder: XsensDecoder::new(),
            core: Core {
                model: ImuModel::new(config.spec.clone(), noise),
                config,
                orientation_noise,
                orientation_error_rad,
                sensor_to_body,
                measuring: true,
                active,
                schedule,
                packets: 0,
                held: None,
                payload: Vec::with_capacity(256),
                rejected: 0,
            },
        }
    }

    /// Whether it is streaming (measurement mode).
    pub fn measuring(&self) -> bool {
        self.core.measuring
    }

    /// Frames from the driver that failed their checksum or framing.
    pub fn rejected(&self) -> u64 {
        self.core.rejected
    }
}

impl Emulator for ImuEmulator {
    fn device(&self) -> SimDevice {
        SimDevice::Imu
    }

    fn receive(&mut self, bytes: &[u8], cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        super::decode_each(&mut self.decoder, bytes, |result| {
            self.core.handle(result, cx, tx)
        });
    }

    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        if self.core.measuring && self.core.schedule.due(cx.time_s) {
            self.core.sample(cx, tx);
        }
    }
}

impl Core {
    fn handle(&mut self, result: Decoded<Message>, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let Decoded::Frame(message) = result else {
            self.rejected += 1;
            return;
        };
        match message.mid() {
            mid::GO_TO_CONFIG => {
                self.measuring = false;
                tx.frame(|out| {
                    let _ = xsens::encode_ack(out, mid::GO_TO_CONFIG, &[]);
                });
            }
            mid::GO_TO_MEASUREMENT => {
                if !self.measuring {
                    self.measuring = true;
                    self.schedule.restart(cx.time_s + self.schedule.period_s());
                }
                tx.frame(|out| {
                    let _ = xsens::encode_ack(out, mid::GO_TO_MEASUREMENT, &[]);
                });
            }
            mid::SET_OUTPUT_CONFIGURATION if message.payload().is_empty() => {
                self.ack_configuration(tx);
            }
            mid::SET_OUTPUT_CONFIGURATION if !self.measuring => {
                match OutputConfiguration::parse(message.payload()) {
                    Ok(requested) => {
                        self.active = ActiveConfig::apply(
                            requested.entries(),
                            self.config.spec.rate_hz,
                            self.config.max_output_hz,
                        );
                        self.schedule.set_rate(self.active.packet_rate_hz);
                        self.ack_configuration(tx);
                    }
                    Err(_) => error(tx),
                }
            }
            REQ_DID => {
                let id = self.config.device_id.to_be_bytes();
                tx.frame(|out| {
                    let _ = xsens::encode_message(out, DEVICE_ID, &id);
                });
            }
            REQ_PRODUCT_CODE => {
                let code = self.config.product_code.as_bytes();
                tx.frame(|out| {
                    let _ = xsens::encode_message(out, PRODUCT_CODE, code);
                });
            }
            RESET => {
                tx.frame(|out| {
                    let _ = xsens::encode_ack(out, RESET, &[]);
                });
                tx.frame(|out| {
                    let _ = xsens::encode_message(out, mid::WAKE_UP, &[]);
                });
                self.measuring = true;
                self.schedule.restart(cx.time_s + self.schedule.period_s());
            }
            WAKE_UP_ACK => self.measuring = false,
            _ => error(tx),
        }
    }

    fn ack_configuration(&mut self, tx: &mut Tx<'_>) {
        self.payload.clear();
        self.active.applied.encode_payload(&mut self.payload);
        let payload = &self.payload;
        tx.frame(|out| {
            let _ = xsens::encode_ack(out, mid::SET_OUTPUT_CONFIGURATION, payload);
        });
    }

    /// One output packet.
    fn sample(&mut self, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let dt = self.schedule.period_s();
        let tau = self.config.orientation_error_tau_s.max(1e-3);
        let a = (-dt / tau).exp();
        let drive = (1.0 - a * a).sqrt();
        for (e, sigma) in self
            .orientation_error_rad
            .iter_mut()
            .zip(self.config.orientation_error_deg)
        {
            *e = *e * a + self.orientation_noise.gauss(sigma.to_radians() * drive);
        }
        let reading = self.model.measure(cx.truth, dt);
        let euler = cx.truth.euler_rad;
        let err = self.orientation_error_rad;
        let attitude = body_to_ned([euler[0] + err[0], euler[1] + err[1], euler[2] + err[2]]);
        let (reading, attitude) = if cx.faults.is(SimFaultKind::Stuck) {
            *self.held.get_or_insert((reading, attitude))
        } else {
            self.held = Some((reading, attitude));
            (reading, attitude)
        };
        let nan = cx.faults.is(SimFaultKind::Nan);
        let index = self.packets;
        self.packets += 1;
        let mut data = MtData2::default();
        let m = self.sensor_to_body;
        let to_sensor = |v: [f64; 3]| -> [f32; 3] {
            let s = m.transpose() * Vector3::from(v);
            if nan {
                [f32::NAN; 3]
            } else {
                [s.x as f32, s.y as f32, s.z as f32]
            }
        };
        let field_norm = Vector3::from(self.config.spec.magnetic_field_ned_ut)
            .norm()
            .max(1e-9);
        for output in self.active.outputs.iter().flatten() {
            if !index.is_multiple_of(output.every) {
                continue;
            }
            match output.item {
                Item::Counter => data.packet_counter = Some(index as u16),
                Item::Time => {
                    data.sample_time_fine = Some(((cx.time_s * 1e4).round() as u64) as u32)
                }
                Item::Quaternion(frame) => {
                    let r = self.local_from_sensor(&attitude, frame);
                    let q = UnitQuaternion::from_rotation_matrix(&r);
                    let wxyz = if nan {
                        [f32::NAN; 4]
                    } else {
                        [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
                    };
                    data.quaternion = Some(Quaternion { wxyz, frame });
                }
                Item::Euler(frame) => {
                    let r = self.local_from_sensor(&attitude, frame);
                    let (roll, pitch, yaw) = r.euler_angles();
                    let deg = if nan {
                        [f32::NAN; 3]
                    } else {
                        [
                            roll.to_degrees() as f32,
                            pitch.to_degrees() as f32,
                            yaw.to_degrees() as f32,
                        ]
                    };
                    data.euler = Some(Euler {
                        roll_pitch_yaw_deg: deg,
                        frame,
                    });
                }
                Item::Acceleration => {
                    data.acceleration_mps2 = Some(to_sensor(reading.specific_force_mps2))
                }
                Item::RateOfTurn => {
                    data.rate_of_turn_radps = Some(to_sensor(reading.angular_rate_radps))
                }
                Item::MagneticField => {
                    data.magnetic_field_au =
                        Some(to_sensor(reading.magnetic_field_ut.map(|b| b / field_norm)))
                }
                Item::Status => data.status_word = Some(STATUS_OK),
            }
        }
        tx.frame(|out| xsens::encode_mtdata2(out, &data));
    }

    /// The sensor frame's attitude in the local frame `frame`.
    fn local_from_sensor(
        &self,
        ned_from_body: &Rotation3<f64>,
        frame: CoordFrame,
    ) -> Rotation3<f64> {
        let local_from_ned = match frame {
            CoordFrame::Enu => Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0),
            CoordFrame::Ned => Matrix3::identity(),
            CoordFrame::Nwu => Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)),
        };
        Rotation3::from_matrix_unchecked(
            local_from_ned * ned_from_body.matrix() * self.sensor_to_body,
        )
    }
}

fn error(tx: &mut Tx<'_>) {
    tx.frame(|out| {
        let _ = xsens::encode_message(out, mid::ERROR, &[ERROR_INVALID_MESSAGE]);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_configurations_keep_what_is_supported() {
        let requested = [
            OutputEntry {
                data_id: data_id::PACKET_COUNTER,
                frequency_hz: 0xFFFF,
            },
            OutputEntry {
                data_id: data_id::EULER_ANGLES | 0x4,
                frequency_hz: 50,
            },
            OutputEntry {
                data_id: data_id::ACCELERATION | 0x3, // float64: not supported
                frequency_hz: 100,
            },
            OutputEntry {
                data_id: data_id::RATE_OF_TURN,
                frequency_hz: 1000,
            },
            OutputEntry {
                data_id: 0x5042, // unknown
                frequency_hz: 100,
            },
        ];
        let active = ActiveConfig::apply(&requested, 100.0, 400.0);
        let ids: Vec<u16> = active.applied.entries().iter().map(|e| e.data_id).collect();
        assert_eq!(
            ids,
            [data_id::PACKET_COUNTER, 0x2034, data_id::RATE_OF_TURN]
        );
        assert_eq!(active.packet_rate_hz, 400.0);
        assert_eq!(active.applied.entries()[2].frequency_hz, 400);
        let every: Vec<u64> = active.outputs.iter().flatten().map(|o| o.every).collect();
        assert_eq!(every, [1, 8, 1]);
    }
}
