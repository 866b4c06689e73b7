//! The sonar as a Blue Robotics Ping360 on the Ping protocol.
//!
//! - `transducer` (2601) with `transmit = 1`: the head turns to the requested angle, pings
//!   with the requested settings, and answers `device_data` (2300) echoing the settings (mode 1)
//!   with the profile of [`crate::sonar::SonarModel`], once the ping is over: after
//!   `transmit_duration + number_of_samples × sample_period` of simulated time (the two-way
//!   travel time to the last bin), or at once with `reply_after_travel_time = false`. The
//!   geometry is the vehicle's at the request. A request that arrives while a ping is under way
//!   replaces it. With `transmit = 0` the head only turns; nothing is answered.
//! - `general_request` (6) for `device_information` (4: type 2 = Ping360), `protocol_version`
//!   (5), or `device_data` (2300: the last ping again) → that message; for anything else → `nack`.
//! - `motor_off` (2903) and `reset` (2600): no answer (the head stops; a reset forgets the last
//!   ping). `auto_transmit` (2602) and other ids → `nack` ("not supported").
//!
//! Replies come from `device_id` (default 2) to the requester's id. Faults: `stuck` repeats the
//! last profile (with the new settings); Ping360 samples are bytes, so `nan` does not apply.

use super::{Context, Emulator};
use crate::link::Tx;
use crate::sensors::Noise;
use crate::sonar::{PingRequest, Pose, SonarModel, SonarSpec};
use auv_wire::Decoded;
use auv_wire::ping360::{self, Message, Packet, PingDecoder, PingSettings, Samples, Text};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[sonar]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarConfig {
    /// The device's id on the Ping protocol.
    pub device_id: u8,
    /// Answer after the ping's two-way travel time (else at once).
    pub reply_after_travel_time: bool,
    /// Firmware version reported in device_information.
    pub firmware_version: [u8; 3],
    /// The sonar model.
    pub spec: SonarSpec,
}

impl Default for SonarConfig {
    fn default() -> Self {
        Self {
            device_id: 2,
            reply_after_travel_time: true,
            firmware_version: [3, 3, 1],
            spec: SonarSpec::default(),
        }
    }
}

impl SonarConfig {
    /// The second head's defaults (`[sonar-vertical]`): rolled 90° to scan the vertical plane
    /// ahead, 5 cm behind the first. A section read from a file starts from these.
    pub fn vertical() -> Self {
        Self {
            spec: SonarSpec {
                mount_roll_deg: 90.0,
                mount_body_m: [0.70, 0.0, 0.0],
                ..SonarSpec::default()
            },
            ..Self::default()
        }
    }
}

/// `[sonar-vertical]`, read over [`SonarConfig::vertical`].
pub fn deserialize_vertical<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<SonarConfig, D::Error> {
    use serde::de::Error;
    let mut table = toml::Table::deserialize(deserializer)?;
    let spec = table
        .entry("spec")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(spec) = spec {
        spec.entry("mount_roll_deg")
            .or_insert(toml::Value::Float(90.0));
        spec.entry("mount_body_m")
            .or_insert(toml::Value::Array(vec![
                toml::Value::Float(0.70),
                toml::Value::Float(0.0),
                toml::Value::Float(0.0),
            ]));
    }
    serde_path_to_error::deserialize(toml::Value::Table(table))
        .map_err(|e| D::Error::custom(format!("field `{}`: {}", e.path(), e.inner())))
}

/// The emulated Ping360.
pub struct SonarEmulator {
    device: SimDevice,
    decoder: PingDecoder,
    core: Core,
}

struct Core {
    config: SonarConfig,
    model: SonarModel,
    /// The last ping: settings and profile.
    settings: PingSettings,
    profile: [u8; ping360::MAX_SAMPLES],
    profile_len: usize,
    has_ping: bool,
    /// When the ping under way answers, and to whom.
    pending: Option<(f64, u8)>,
    rejected: u64,
}

impl SonarEmulator {
    pub fn new(config: SonarConfig, noise: Noise) -> Self {
        Self::for_device(SimDevice::Sonar, config, noise)
    }

    /// The emulator of `device` (the second head is [`SimDevice::SonarVertical`]).
    pub fn for_device(device: SimDevice, config: SonarConfig, noise: Noise) -> Self {
        Self {
            device,
            decoder: PingDecoder::new(),
            core: Core {
                model: SonarModel::new(config.spec.clone(), noise),
                config,
                settings: PingSettings::default(),
                profile: [0; ping360::MAX_SAMPLES],
                profile_len: 0,
                has_ping: false,
                pending: None,
                rejected: 0,
            },
        }
    }

    /// Requests that failed their checksum, framing or range checks.
    pub fn rejected(&self) -> u64 {
        self.core.rejected
    }
}

impl Emulator for SonarEmulator {
    fn device(&self) -> SimDevice {
        self.device
    }

    fn receive(&mut self, bytes: &[u8], cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        super::decode_each(&mut self.decoder, bytes, |result| {
            self.core.handle(result, cx, tx)
        });
        // An immediate answer goes out in the same cycle.
        self.core.answer_if_due(cx.time_s, tx);
    }

    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        self.core.answer_if_due(cx.time_s, tx);
    }
}

impl Core {
    fn send(&self, dst: u8, message: Message, tx: &mut Tx<'_>) {
        let packet = Packet {
            src: self.config.device_id,
            dst,
            message,
        };
        tx.frame(|out| {
            let _ = ping360::encode(out, &packet);
        });
    }

    fn nack(&self, dst: u8, id: u16, why: &str, tx: &mut Tx<'_>) {
        let text = Text::new(why.as_bytes()).unwrap_or_else(|| Text::new(b"").expect("empty"));
        self.send(
            dst,
            Message::Nack {
                nacked_id: id,
                text,
            },
            tx,
        );
    }

    fn device_data(&self) -> Message {
        Message::DeviceData {
            settings: self.settings,
            samples: Samples::new(&self.profile[..self.profile_len]).unwrap_or_default(),
        }
    }

    fn handle(&mut self, result: Decoded<Packet>, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let packet = match result {
            Decoded::Frame(p) => p,
            Decoded::Rejected(_) => {
                self.rejected += 1;
                return;
            }
        };
        let from = packet.src;
        match packet.message {
            Message::Transducer { settings, transmit } => {
                if transmit {
                    self.ping(settings, cx);
                    let delay = if self.config.reply_after_travel_time {
                        PingRequest::from(&self.settings).duration_s()
                    } else {
                        0.0
                    };
                    self.pending = Some((cx.time_s + delay, from));
                }
            }
            Message::GeneralRequest { requested_id } => match requested_id {
                ping360::id::DEVICE_INFORMATION => self.send(
                    from,
                    Message::DeviceInformation {
                        device_type: 2,
                        device_revision: 1,
                        firmware_version: self.config.firmware_version,
                    },
                    tx,
                ),
                ping360::id::PROTOCOL_VERSION => {
                    self.send(from, Message::ProtocolVersion { version: [1, 0, 0] }, tx)
                }
                ping360::id::DEVICE_DATA if self.has_ping => {
                    self.send(from, self.device_data(), tx)
                }
                id => self.nack(from, id, "not available", tx),
            },
            Message::MotorOff => self.pending = None,
            Message::Reset { .. } => {
                self.pending = None;
                self.has_ping = false;
            }
            other => self.nack(from, other.id(), "not supported", tx),
        }
    }

    fn ping(&mut self, settings: PingSettings, cx: &Context<'_>) {
        let n = usize::from(settings.number_of_samples).min(ping360::MAX_SAMPLES);
        self.settings = PingSettings {
            mode: 1,
            number_of_samples: n as u16,
            ..settings
        };
        if cx.faults.is(SimFaultKind::Stuck) && self.has_ping {
            self.profile_len = n.min(self.profile_len);
            return;
        }
        let pose = Pose {
            position_ned_m: cx.truth.position_ned_m,
            euler_rad: cx.truth.euler_rad,
        };
        self.model.ping(
            cx.env,
            &pose,
            &PingRequest::from(&self.settings),
            &mut self.profile[..n],
        );
        self.profile_len = n;
        self.has_ping = true;
    }

    fn answer_if_due(&mut self, now_s: f64, tx: &mut Tx<'_>) {
        if let Some((due_s, to)) = self.pending
            && now_s + 5e-7 >= due_s
        {
            self.pending = None;
            self.send(to, self.device_data(), tx);
        }
    }
}

impl From<&PingSettings> for PingRequest {
    fn from(s: &PingSettings) -> Self {
        PingRequest {
            angle_grad: s.angle_grad,
            gain_setting: s.gain_setting,
            transmit_duration_us: s.transmit_duration_us,
            sample_period_ticks: s.sample_period_ticks,
            number_of_samples: s.number_of_samples,
        }
    }
}
