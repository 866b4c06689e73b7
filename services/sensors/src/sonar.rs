//! `auv-sonar`: a Blue Robotics Ping360 scanning sonar on the Ping protocol.
//!
//! The driver steers the transducer across the configured sector (`sector_center_deg` ±
//! `sector_half_width_deg` in body bearing), back and forth in steps of `step_grad` gradians:
//! one `transducer` request (move and transmit) at a time, the next one when its
//! `device_data` arrives or after `reply_timeout_ms`. Each profile becomes one
//! `SonarContacts`: samples nearer than `min_range_m` (the ringdown of the transducer and the
//! near field) are skipped; samples at or above `threshold` × 255 form clusters (runs of
//! adjacent samples, gaps of up to `max_gap_samples` bridged) of at least `min_cluster_samples`;
//! each cluster is a contact at its echo-weighted mean range, with its peak as strength, the
//! nearest 64 kept.
//!
//! The head scans one plane (`scan_plane`):
//! - `horizontal` (the default, the horizontal avoidance's sonar): the head angle is a body
//!   bearing and elevation is 0. A single-beam scanning sonar measures range along a fan beam
//!   (about 2° wide horizontally but 25° vertically on the Ping360) and cannot tell where in
//!   that vertical fan an echo came from; the contact lies somewhere in the beam's vertical
//!   extent.
//! - `vertical` (the head rolled 90°, its scan plane the vehicle's vertical plane ahead: the
//!   dissertation's forward-looking sonar with a 40° vertical scan, Fig. 5.10): the head angle
//!   is an elevation in body axes (positive down), the bearing is 0, and the mounting and sector
//!   angles are elevations too. Each contact then has the elevation its beam pointed at, to
//!   within the narrow side of the fan (2°), and its bearing is known only to within the wide
//!   side.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_duration_ms, check_range};
use crate::driver::{Device, DeviceIo, FrameOutcome, HealthLimits};
use crate::geometry::{fingerprint, wrap_pi};
use crate::serial::PortSettings;
use auv_wire::Reject;
use auv_wire::ping360::{self, Message, Packet, PingDecoder, PingSettings};
use ipc_types::{Header, SonarContact, SonarContacts, Topic, source, status};
use serde::Deserialize;
use tracing::warn;

const MS: u64 = 1_000_000;
/// The host's id on the Ping protocol (as Blue Robotics' own library sends).
const HOST_ID: u8 = 0;

/// The `[sonar]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    /// The sonar's id on the Ping protocol (the destination of requests).
    pub device_id: u8,
    /// The plane the head scans: `horizontal` or `vertical` (see the module docs).
    pub scan_plane: ScanPlane,
    /// Body bearing of the transducer's head angle 0 (degrees, positive to starboard; in the
    /// vertical scan plane its elevation, positive down). The default, 180, puts head angle
    /// 200 gradians dead ahead (the head's 0 towards the cable penetrator, mounted aft), as the
    /// simulator's sonar model has it.
    pub mounting_yaw_deg: f64,
    /// The head is mounted upside down: its angles turn to port as they grow.
    pub mounted_inverted: bool,
    /// Centre of the scanned sector, body bearing (degrees; in the vertical scan plane an
    /// elevation, positive down).
    pub sector_center_deg: f64,
    /// Half width of the sector (degrees; 180 scans the full circle).
    pub sector_half_width_deg: f64,
    /// Head step between pings (gradians, 400 per turn; 1 gradian = 0.9°).
    pub step_grad: u16,
    /// The range to sample to (m).
    pub range_m: f64,
    /// Samples per ping (200..=1200).
    pub number_of_samples: u16,
    /// Analog gain: 0 low, 1 normal, 2 high.
    pub gain_setting: u8,
    /// Transmit frequency (kHz).
    pub transmit_frequency_khz: u16,
    /// Transmit duration (µs); 0: from the range (`8000 × range / c`, 5..=500 µs).
    pub transmit_duration_us: u16,
    /// Speed of sound in the water (m/s).
    pub speed_of_sound_mps: f64,
    /// Time for a `device_data` to arrive after its request (ms).
    pub reply_timeout_ms: u64,
    /// Echo strength that makes a contact, as a fraction of full scale (0..1).
    pub threshold: f64,
    /// Samples nearer than this are not looked at (m).
    pub min_range_m: f64,
    /// Weak samples bridged inside one cluster.
    pub max_gap_samples: u16,
    /// Fewest samples in a cluster.
    pub min_cluster_samples: u16,
}

crate::driver::patched_tables!(SonarConfig);

impl Default for SonarConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(115_200),
            health: HealthLimits::with(4000, 0),
            device_id: 0,
            scan_plane: ScanPlane::Horizontal,
            mounting_yaw_deg: 180.0,
            mounted_inverted: false,
            sector_center_deg: 0.0,
            sector_half_width_deg: 60.0,
            step_grad: 2,
            range_m: 50.0,
            number_of_samples: 1200,
            gain_setting: 1,
            transmit_frequency_khz: 750,
            transmit_duration_us: 0,
            speed_of_sound_mps: ping360::DEFAULT_SPEED_OF_SOUND_MPS,
            reply_timeout_ms: 2000,
            threshold: 0.5,
            min_range_m: 0.75,
            max_gap_samples: 1,
            min_cluster_samples: 2,
        }
    }
}

impl Validate for SonarConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        check_range(
            "mounting_yaw_deg",
            self.mounting_yaw_deg,
            -360.0..=360.0,
            "°",
        )?;
        check_range(
            "sector_center_deg",
            self.sector_center_deg,
            -180.0..=180.0,
            "°",
        )?;
        check_range(
            "sector_half_width_deg",
            self.sector_half_width_deg,
            0.0..=180.0,
            "°",
        )?;
        if !(1..=50).contains(&self.step_grad) {
            return Err(FieldError::new(
                "step_grad",
                format!("{} is not in 1..=50 gradians", self.step_grad),
            ));
        }
        check_range("range_m", self.range_m, 0.5..=100.0, "m")?;
        if !(200..=1200).contains(&self.number_of_samples) {
            return Err(FieldError::new(
                "number_of_samples",
                format!("{} is not in 200..=1200", self.number_of_samples),
            ));
        }
        if self.gain_setting > 2 {
            return Err(FieldError::new(
                "gain_setting",
                format!("{} is not 0, 1 or 2", self.gain_setting),
            ));
        }
        if !(500..=1000).contains(&self.transmit_frequency_khz) {
            return Err(FieldError::new(
                "transmit_frequency_khz",
                format!("{} is not in 500..=1000 kHz", self.transmit_frequency_khz),
            ));
        }
        if self.transmit_duration_us > 1000 {
            return Err(FieldError::new("transmit_duration_us", "at most 1000 µs"));
        }
        check_range(
            "speed_of_sound_mps",
            self.speed_of_sound_mps,
            1300.0..=1700.0,
            "m/s",
        )?;
        check_duration_ms("reply_timeout_ms", self.reply_timeout_ms, 1)?;
        check_range("threshold", self.threshold, 0.0..=1.0, "of full scale")?;
        check_range("min_range_m", self.min_range_m, 0.0..=self.range_m, "m")?;
        if self.min_cluster_samples == 0 {
            return Err(FieldError::new("min_cluster_samples", "must be at least 1"));
        }
        Ok(())
    }
}

/// `[sonar-vertical]`: the second Ping360, its head rolled 90° to scan the vehicle's vertical
/// plane ahead (`auv-sonar-vertical`). The same settings as [`SonarConfig`], with other
/// defaults: `scan_plane = "vertical"`, a sector of ±20° about ahead (the dissertation's 40°
/// vertical scan, Fig. 5.10) and a threshold of 0.15 (the seafloor and a ridge's slope return
/// far less than an obstacle's face: a 1:2 slope 30 m ahead comes in at 40-70 counts in the
/// simulator's model, its echo spread over the range the 2° beam spans on it). A section read
/// from a file keeps these defaults for the fields it does not give.
#[derive(Debug, Clone, PartialEq)]
pub struct VerticalSonarConfig(pub SonarConfig);

impl VerticalSonarConfig {
    /// The fields whose defaults differ from the first head's, as TOML values.
    fn own_defaults() -> [(&'static str, toml::Value); 3] {
        [
            ("scan_plane", toml::Value::String("vertical".to_owned())),
            ("sector_half_width_deg", toml::Value::Float(20.0)),
            ("threshold", toml::Value::Float(0.15)),
        ]
    }
}

impl Default for VerticalSonarConfig {
    fn default() -> Self {
        Self(SonarConfig {
            scan_plane: ScanPlane::Vertical,
            sector_half_width_deg: 20.0,
            threshold: 0.15,
            ..SonarConfig::default()
        })
    }
}

impl<'de> Deserialize<'de> for VerticalSonarConfig {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(deserializer)?;
        for (key, value) in Self::own_defaults() {
            table.entry(key).or_insert(value);
        }
        serde_path_to_error::deserialize(toml::Value::Table(table))
            .map(Self)
            .map_err(|e| D::Error::custom(format!("field `{}`: {}", e.path(), e.inner())))
    }
}

impl crate::app::DriverConfig for VerticalSonarConfig {
    fn serial_mut(&mut self) -> &mut PortSettings {
        &mut self.0.serial
    }

    fn health(&self) -> &HealthLimits {
        &self.0.health
    }
}

impl Validate for VerticalSonarConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.0.validate()?;
        if self.0.scan_plane != ScanPlane::Vertical {
            return Err(FieldError::new(
                "scan_plane",
                "must be \"vertical\": this is the head scanning the vertical plane",
            ));
        }
        Ok(())
    }
}

/// The sample period (25 ns ticks, 80..=40000) that spreads `samples` over `range_m`.
pub fn sample_period_ticks(range_m: f64, samples: u16, speed_of_sound_mps: f64) -> u16 {
    let seconds = 2.0 * range_m / speed_of_sound_mps / f64::from(samples.max(1));
    (seconds / ping360::SAMPLE_PERIOD_TICK_S)
        .round()
        .clamp(80.0, 40_000.0) as u16
}

/// The transmit duration for `range_m` (µs): `8000 × range / c`, within 5..=500.
pub fn auto_transmit_duration_us(range_m: f64, speed_of_sound_mps: f64) -> u16 {
    (8000.0 * range_m / speed_of_sound_mps)
        .round()
        .clamp(5.0, 500.0) as u16
}

/// How profiles become contacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    pub threshold: u8,
    pub min_range_m: f64,
    pub max_gap_samples: usize,
    pub min_cluster_samples: usize,
    pub speed_of_sound_mps: f64,
}

/// Appends the contacts of one profile to `out` (nearest first; the nearest
/// [`SonarContacts::CAPACITY`] are kept). Bearing and elevation are left to the caller.
pub fn extract_contacts(
    samples: &[u8],
    sample_period_ticks: u16,
    p: &ContactParams,
    out: &mut SonarContacts,
) {
    let range = |i: usize| ping360::sample_range_m(i, sample_period_ticks, p.speed_of_sound_mps);
    // The first sample at or beyond the near field.
    let start = (0..samples.len())
        .find(|&i| range(i) >= p.min_range_m)
        .unwrap_or(samples.len());
    let mut i = start;
    while i < samples.len() {
        if samples[i] < p.threshold {
            i += 1;
            continue;
        }
        // A cluster: strong samples, with gaps of at most `max_gap_samples` weak ones.
        let (first, mut last, mut gap) = (i, i, 0);
        let mut j = i + 1;
        while j < samples.len() {
            if samples[j] >= p.threshold {
                last = j;
                gap = 0;
            } else {
                gap += 1;
                if gap > p.max_gap_samples {
                    break;
                }
            }
            j += 1;
        }
        i = last + 1;
        let strong = samples[first..=last]
            .iter()
            .filter(|&&s| s >= p.threshold)
            .count();
        if strong < p.min_cluster_samples {
            continue;
        }
        let (mut weight, mut moment, mut peak) = (0.0, 0.0, 0u8);
        for (k, &s) in samples.iter().enumerate().take(last + 1).skip(first) {
            if s >= p.threshold {
                weight += f64::from(s);
                moment += f64::from(s) * range(k);
                peak = peak.max(s);
            }
        }
        let contact = SonarContact {
            range_m: (moment / weight) as f32,
            bearing_rad: 0.0,
            elevation_rad: 0.0,
            strength: f32::from(peak) / 255.0,
        };
        if !out.push(contact) {
            return;
        }
    }
}

/// The plane a scanning head sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScanPlane {
    /// Head angles are body bearings; elevation unknown (reported 0).
    #[default]
    Horizontal,
    /// Head angles are body elevations (positive down) in the vertical plane ahead.
    Vertical,
}

/// Head angles ↔ body bearings (or elevations, in the vertical scan plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadMounting {
    pub yaw_rad: f64,
    pub inverted: bool,
    pub plane: ScanPlane,
}

impl HeadMounting {
    /// The beam's direction at head angle `grad`: (bearing, elevation positive down) in body
    /// axes (rad). In the horizontal plane the elevation is 0, in the vertical the bearing.
    pub fn beam_direction_rad(&self, grad: u16) -> (f64, f64) {
        let angle = self.bearing_rad(grad);
        match self.plane {
            ScanPlane::Horizontal => (angle, 0.0),
            ScanPlane::Vertical => (0.0, angle),
        }
    }

    /// The angle in the scan plane (rad, in (−π, π]) of head angle `grad`: a body bearing
    /// (positive to starboard), or in the vertical plane an elevation (positive down).
    pub fn bearing_rad(&self, grad: u16) -> f64 {
        let head = ping360::gradians_to_rad(f64::from(grad));
        wrap_pi(self.yaw_rad + if self.inverted { -head } else { head })
    }

    /// The head angle (gradians, 0..400) pointing at body bearing `bearing_rad`.
    pub fn head_grad(&self, bearing_rad: f64) -> u16 {
        let head = if self.inverted {
            self.yaw_rad - bearing_rad
        } else {
            bearing_rad - self.yaw_rad
        };
        ping360::rad_to_gradians(head)
    }
}

/// The sweep: head angles from one edge of the sector to the other and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    center_grad: i32,
    half_width_grad: i32,
    step_grad: i32,
    offset_grad: i32,
    direction: i32,
}

impl Sweep {
    pub fn new(center_grad: u16, half_width_grad: u16, step_grad: u16) -> Self {
        let half = i32::from(half_width_grad.min(200));
        Self {
            center_grad: i32::from(center_grad),
            half_width_grad: half,
            step_grad: i32::from(step_grad.max(1)),
            offset_grad: -half,
            direction: 1,
        }
    }

    /// The head angle to ping now (0..400).
    pub fn angle_grad(&self) -> u16 {
        (self.center_grad + self.offset_grad).rem_euclid(400) as u16
    }

    /// Moves to the next angle, turning back at the edges (a full circle goes round).
    pub fn advance(&mut self) {
        if self.half_width_grad >= 200 {
            self.offset_grad = (self.offset_grad + self.step_grad).rem_euclid(400);
            return;
        }
        let next = self.offset_grad + self.direction * self.step_grad;
        if next > self.half_width_grad || next < -self.half_width_grad {
            self.direction = -self.direction;
            self.offset_grad = (self.offset_grad + self.direction * self.step_grad)
                .clamp(-self.half_width_grad, self.half_width_grad);
        } else {
            self.offset_grad = next;
        }
    }
}

/// Counter indices of [`SonarDevice`].
const C_NACK: usize = 0;

/// The sonar device logic.
pub struct SonarDevice {
    decoder: PingDecoder,
    config: SonarConfig,
    settings: PingSettings,
    contact_params: ContactParams,
    mounting: HeadMounting,
    sweep: Sweep,
    /// The request in flight: when it was sent.
    pending_since_ns: Option<u64>,
    warned_nack: bool,
}

impl SonarConfig {
    /// How the head angles map to body bearings.
    pub fn mounting(&self) -> HeadMounting {
        HeadMounting {
            yaw_rad: self.mounting_yaw_deg.to_radians(),
            inverted: self.mounted_inverted,
            plane: self.scan_plane,
        }
    }

    /// The sweep across the configured sector, starting at its port edge.
    pub fn sweep(&self) -> Sweep {
        let half_width_grad = (self.sector_half_width_deg / 0.9).round() as u16;
        let center_grad = self
            .mounting()
            .head_grad(self.sector_center_deg.to_radians());
        Sweep::new(center_grad, half_width_grad, self.step_grad)
    }

    /// The transducer settings of every request (the angle is the sweep's).
    pub fn ping_settings(&self) -> PingSettings {
        let c = self.speed_of_sound_mps;
        PingSettings {
            mode: 1,
            gain_setting: self.gain_setting,
            angle_grad: 0,
            transmit_duration_us: match self.transmit_duration_us {
                0 => auto_transmit_duration_us(self.range_m, c),
                d => d,
            },
            sample_period_ticks: sample_period_ticks(self.range_m, self.number_of_samples, c),
            transmit_frequency_khz: self.transmit_frequency_khz,
            number_of_samples: self.number_of_samples,
        }
    }

    /// How profiles become contacts.
    pub fn contact_params(&self) -> ContactParams {
        ContactParams {
            threshold: (self.threshold * 255.0).round().clamp(1.0, 255.0) as u8,
            min_range_m: self.min_range_m,
            max_gap_samples: usize::from(self.max_gap_samples),
            min_cluster_samples: usize::from(self.min_cluster_samples),
            speed_of_sound_mps: self.speed_of_sound_mps,
        }
    }
}

/// One profile as the driver publishes it: the contacts on the beam's body bearing, the range
/// the profile covers, stamped `stamp_ns` (header status VALID). `None` for a profile without a
/// sample period (nothing to range).
pub fn contacts_from_profile(
    settings: &PingSettings,
    samples: &[u8],
    mounting: &HeadMounting,
    params: &ContactParams,
    stamp_ns: u64,
) -> Option<SonarContacts> {
    if settings.sample_period_ticks == 0 {
        return None;
    }
    let (beam_bearing, beam_elevation) = mounting.beam_direction_rad(settings.angle_grad);
    let mut message = SonarContacts {
        header: Header::stamped(stamp_ns, source::SONAR),
        beam_bearing_rad: beam_bearing as f32,
        beam_elevation_rad: beam_elevation as f32,
        max_range_m: ping360::sample_range_m(
            samples.len(),
            settings.sample_period_ticks,
            params.speed_of_sound_mps,
        ) as f32,
        ..SonarContacts::default()
    };
    message.header.status = status::VALID;
    extract_contacts(samples, settings.sample_period_ticks, params, &mut message);
    let count = message.count as usize;
    for c in message.contacts.iter_mut().take(count) {
        c.bearing_rad = message.beam_bearing_rad;
        c.elevation_rad = message.beam_elevation_rad;
    }
    Some(message)
}

impl SonarDevice {
    pub fn new(config: &SonarConfig) -> Self {
        Self {
            decoder: PingDecoder::new(),
            settings: config.ping_settings(),
            contact_params: config.contact_params(),
            mounting: config.mounting(),
            sweep: config.sweep(),
            pending_since_ns: None,
            warned_nack: false,
            config: config.clone(),
        }
    }

    /// The settings sent with every request (angle aside).
    pub fn settings(&self) -> &PingSettings {
        &self.settings
    }

    fn request(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        let packet = Packet {
            src: HOST_ID,
            dst: self.config.device_id,
            message: Message::Transducer {
                settings: PingSettings {
                    angle_grad: self.sweep.angle_grad(),
                    ..self.settings
                },
                transmit: true,
            },
        };
        // A transducer request always encodes.
        let _ = ping360::encode(io.requests(), &packet);
        self.pending_since_ns = Some(now_ns);
    }

    fn profile(
        &self,
        settings: &PingSettings,
        samples: &[u8],
        stamp_ns: u64,
    ) -> FrameOutcome<SonarContacts> {
        let Some(message) = contacts_from_profile(
            settings,
            samples,
            &self.mounting,
            &self.contact_params,
            stamp_ns,
        ) else {
            return FrameOutcome::Reject(Reject::Range);
        };
        // The profile's bytes (not its angle): a stuck sonar repeats its last profile.
        let bits = samples.chunks(8).map(|c| {
            let mut word = [0u8; 8];
            word[..c.len()].copy_from_slice(c);
            u64::from_le_bytes(word)
        });
        FrameOutcome::Publish {
            message,
            fingerprint: Some(fingerprint(bits)),
        }
    }
}

impl Device for SonarDevice {
    type Decoder = PingDecoder;
    type Message = SonarContacts;
    const COUNTERS: &'static [&'static str] = &["nack"];

    fn decoder(&mut self) -> &mut PingDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        byte == b'B'
    }

    fn max_frame_bytes(&self) -> usize {
        8 + ping360::MAX_PAYLOAD + 2
    }

    fn on_open(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        self.request(now_ns, io);
    }

    fn on_tick(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        match self.pending_since_ns {
            Some(sent) if now_ns.saturating_sub(sent) >= self.config.reply_timeout_ms * MS => {
                io.timeout();
                self.request(now_ns, io);
            }
            None => self.request(now_ns, io),
            _ => {}
        }
    }

    fn on_frame(
        &mut self,
        packet: Packet,
        stamp_ns: u64,
        now_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<SonarContacts> {
        match packet.message {
            Message::DeviceData { settings, samples } => {
                let outcome = self.profile(&settings, samples.as_slice(), stamp_ns);
                if self.pending_since_ns.is_some() {
                    self.sweep.advance();
                    self.request(now_ns, io);
                }
                outcome
            }
            // The device scans by itself (auto_transmit): use its profiles, ask for nothing.
            Message::AutoDeviceData {
                settings, samples, ..
            } => {
                self.pending_since_ns = Some(now_ns);
                self.profile(&settings, samples.as_slice(), stamp_ns)
            }
            Message::Nack { nacked_id, text } => {
                io.count(C_NACK);
                if !self.warned_nack {
                    self.warned_nack = true;
                    warn!(nacked_id, text = %String::from_utf8_lossy(text.as_bytes()), "the sonar refused a request");
                }
                // Asked again at the next tick after the time-out.
                FrameOutcome::Ignore
            }
            _ => FrameOutcome::Ignore,
        }
    }
}

/// The `auv-sonar` driver.
pub struct SonarDriver;

impl Driver for SonarDriver {
    const NAME: &'static str = "auv-sonar";
    const ABOUT: &'static str =
        "sonar driver: Ping360 scanning sonar on a serial port, samples on the bus";
    const SECTION: &'static str = "sonar";
    const TOPIC: Topic<SonarContacts> = ipc_types::topics::SONAR;
    type Config = SonarConfig;
    type Device = SonarDevice;

    fn tick_ns(_config: &SonarConfig) -> u64 {
        10 * MS
    }

    fn device(config: &SonarConfig) -> SonarDevice {
        SonarDevice::new(config)
    }
}

/// `auv-sonar-vertical`: the same driver for the head scanning the vertical plane, on
/// `sensor/sonar-vertical`.
pub struct VerticalSonarDriver;

impl Driver for VerticalSonarDriver {
    const NAME: &'static str = "auv-sonar-vertical";
    const ABOUT: &'static str = "sonar driver: a Ping360 scanning the vertical plane ahead, contacts with elevations on the bus";
    const SECTION: &'static str = "sonar-vertical";
    const TOPIC: Topic<SonarContacts> = ipc_types::topics::SONAR_VERTICAL;
    type Config = VerticalSonarConfig;
    type Device = SonarDevice;

    fn tick_ns(_config: &VerticalSonarConfig) -> u64 {
        10 * MS
    }

    fn device(config: &VerticalSonarConfig) -> SonarDevice {
        SonarDevice::new(&config.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ContactParams {
        ContactParams {
            threshold: 128,
            min_range_m: 0.75,
            max_gap_samples: 1,
            min_cluster_samples: 2,
            speed_of_sound_mps: 1500.0,
        }
    }

    /// A profile of `n` samples over `range_m` with echoes (range m, width samples, strength).
    fn profile(n: usize, range_m: f64, echoes: &[(f64, usize, u8)]) -> (Vec<u8>, u16) {
        let period = sample_period_ticks(range_m, n as u16, 1500.0);
        let mut s = vec![10u8; n];
        // Ringdown: the first samples are saturated.
        for x in s.iter_mut().take(12) {
            *x = 255;
        }
        for &(r, width, strength) in echoes {
            let i = (r / ping360::sample_range_m(1, period, 1500.0)).round() as usize;
            for x in s.iter_mut().skip(i - width / 2).take(width) {
                *x = strength;
            }
        }
        (s, period)
    }

    #[test]
    fn echoes_become_contacts_at_their_ranges_skipping_the_ringdown() {
        let (s, period) = profile(1200, 50.0, &[(10.0, 5, 200), (32.5, 9, 250)]);
        let mut out = SonarContacts::default();
        extract_contacts(&s, period, &params(), &mut out);
        let c = out.contacts();
        assert_eq!(c.len(), 2, "{c:?}");
        assert!((c[0].range_m - 10.0).abs() < 0.1, "{c:?}");
        assert!((c[1].range_m - 32.5).abs() < 0.1, "{c:?}");
        assert!((c[0].strength - 200.0 / 255.0).abs() < 1e-6);
        assert_eq!(c[1].strength, 250.0 / 255.0);
        assert!(c.iter().all(|c| c.elevation_rad == 0.0));
    }

    #[test]
    fn single_spikes_are_noise_gaps_are_bridged_and_weak_echoes_ignored() {
        let (mut s, period) = profile(1200, 50.0, &[(20.0, 1, 255), (30.0, 6, 100)]);
        // A cluster with a one-sample dip inside: still one contact.
        let i = (40.0 / ping360::sample_range_m(1, period, 1500.0)) as usize;
        s[i..i + 6].copy_from_slice(&[200, 200, 50, 200, 200, 200]);
        let mut out = SonarContacts::default();
        extract_contacts(&s, period, &params(), &mut out);
        assert_eq!(out.count, 1, "{:?}", out.contacts());
        assert!((out.contacts()[0].range_m - 40.1).abs() < 0.1);
        // Nothing at all above the threshold: no contacts.
        let (s, period) = profile(1200, 50.0, &[]);
        let mut out = SonarContacts::default();
        extract_contacts(&s, period, &params(), &mut out);
        assert_eq!(out.count, 0);
    }

    #[test]
    fn at_most_the_nearest_sixty_four_are_kept() {
        let echoes: Vec<(f64, usize, u8)> = (0..100)
            .map(|k| (2.0 + 0.45 * f64::from(k), 3, 220))
            .collect();
        let (s, period) = profile(1200, 50.0, &echoes);
        let mut out = SonarContacts::default();
        extract_contacts(&s, period, &params(), &mut out);
        assert_eq!(out.count as usize, SonarContacts::CAPACITY);
        let c = out.contacts();
        assert!((c[0].range_m - 2.0).abs() < 0.1);
        assert!(c.windows(2).all(|w| w[0].range_m < w[1].range_m));
    }

    #[test]
    fn profiles_of_any_content_never_panic() {
        let mut out = SonarContacts::default();
        for n in [0usize, 1, 2, 3, 200, 1200] {
            for fill in [0u8, 127, 128, 255] {
                out.count = 0;
                extract_contacts(&vec![fill; n], 80, &params(), &mut out);
                assert!(out.count as usize <= SonarContacts::CAPACITY);
            }
        }
    }

    #[test]
    fn sample_period_and_transmit_duration_for_a_range() {
        // 50 m over 1200 samples at 1500 m/s: 2 × 50 / 1500 / 1200 = 55.6 µs = 2222 ticks.
        assert_eq!(sample_period_ticks(50.0, 1200, 1500.0), 2222);
        assert!((ping360::sample_range_m(1200, 2222, 1500.0) - 50.0).abs() < 0.01);
        assert_eq!(
            sample_period_ticks(0.1, 1200, 1500.0),
            80,
            "clamped to the device's minimum"
        );
        assert_eq!(auto_transmit_duration_us(50.0, 1500.0), 267);
        assert_eq!(auto_transmit_duration_us(1.0, 1500.0), 5);
    }

    #[test]
    fn the_vertical_heads_section_keeps_its_own_defaults_and_must_scan_vertically() {
        use crate::config::parse_section;
        let f = std::path::Path::new("drivers.toml");
        let c: VerticalSonarConfig =
            parse_section(f, "[sonar-vertical]\nstep_grad = 1\n", "sonar-vertical").unwrap();
        assert_eq!(c.0.step_grad, 1);
        assert_eq!(
            (c.0.scan_plane, c.0.sector_half_width_deg, c.0.threshold),
            (ScanPlane::Vertical, 20.0, 0.15),
            "the fields not given keep the vertical head's defaults"
        );
        let e = parse_section::<VerticalSonarConfig>(
            f,
            "[sonar-vertical]\nscan_plane = \"horizontal\"\n",
            "sonar-vertical",
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("scan_plane"), "{e}");
        let e = parse_section::<VerticalSonarConfig>(
            f,
            "[sonar-vertical]\nsector_half_width_deg = \"wide\"\n",
            "sonar-vertical",
        )
        .unwrap_err();
        assert!(e.to_string().contains("sector_half_width_deg"), "{e}");
        let e = parse_section::<VerticalSonarConfig>(
            f,
            "[sonar-vertical]\nsector_half_width_deg = 200.0\n",
            "sonar-vertical",
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("sector_half_width_deg"), "{e}");
    }

    #[test]
    fn a_head_scanning_the_vertical_plane_gives_elevations_not_bearings() {
        let config = SonarConfig {
            scan_plane: ScanPlane::Vertical,
            sector_center_deg: 0.0,
            sector_half_width_deg: 20.0,
            ..SonarConfig::default()
        };
        let mounting = config.mounting();
        // Head angle 200 is ahead; 222 gradians is 19.8° below it.
        assert_eq!(mounting.beam_direction_rad(200), (0.0, 0.0));
        let (bearing, elevation) = mounting.beam_direction_rad(222);
        assert_eq!(bearing, 0.0);
        assert!((elevation.to_degrees() - 19.8).abs() < 1e-9, "{elevation}");
        // The sweep starts at the upper edge, 20° above ahead (178 gradians).
        assert_eq!(config.sweep().angle_grad(), 178);
        let (samples, period) = profile(1200, 50.0, &[(9.0, 5, 200)]);
        let settings = PingSettings {
            angle_grad: 222,
            sample_period_ticks: period,
            ..config.ping_settings()
        };
        let message =
            contacts_from_profile(&settings, &samples, &mounting, &config.contact_params(), 5)
                .unwrap();
        assert_eq!(message.count, 1);
        let c = message.contacts()[0];
        assert_eq!(c.bearing_rad, 0.0);
        assert!((f64::from(c.elevation_rad) - elevation).abs() < 1e-6);
        assert_eq!(message.beam_elevation_rad, c.elevation_rad);
        assert!((c.range_m - 9.0).abs() < 0.2, "{}", c.range_m);
        // The horizontal plane (the default) keeps elevation 0 and the bearing.
        let horizontal = SonarConfig::default();
        let message = contacts_from_profile(
            &settings,
            &samples,
            &horizontal.mounting(),
            &horizontal.contact_params(),
            5,
        )
        .unwrap();
        assert_eq!(message.contacts()[0].elevation_rad, 0.0);
        assert!((f64::from(message.contacts()[0].bearing_rad) - elevation).abs() < 1e-6);
    }

    #[test]
    fn head_angles_map_to_body_bearings_through_the_mounting() {
        use core::f64::consts::PI;
        let straight = HeadMounting {
            yaw_rad: 0.0,
            inverted: false,
            plane: ScanPlane::Horizontal,
        };
        assert!(straight.bearing_rad(0).abs() < 1e-12);
        assert!(
            (straight.bearing_rad(100) - PI / 2.0).abs() < 1e-12,
            "100 grad is 90° to starboard"
        );
        assert!(
            (straight.bearing_rad(300) + PI / 2.0).abs() < 1e-12,
            "300 grad is 90° to port"
        );
        assert_eq!(straight.head_grad(-PI / 3.0), 333);
        let inverted = HeadMounting {
            yaw_rad: PI,
            inverted: true,
            plane: ScanPlane::Horizontal,
        };
        assert!(
            (inverted.bearing_rad(0) - PI).abs() < 1e-12,
            "head 0 points aft"
        );
        assert!((inverted.bearing_rad(100) - PI / 2.0).abs() < 1e-12);
        for g in [0u16, 17, 100, 250, 399] {
            assert_eq!(inverted.head_grad(inverted.bearing_rad(g)), g);
        }
    }

    #[test]
    fn the_sweep_goes_back_and_forth_across_the_sector() {
        // ±60° ahead is ±67 gradians around 0.
        let mut s = Sweep::new(0, 67, 20);
        let mut angles = Vec::new();
        for _ in 0..12 {
            angles.push(s.angle_grad());
            s.advance();
        }
        assert_eq!(
            angles,
            vec![333, 353, 373, 393, 13, 33, 53, 33, 13, 393, 373, 353]
        );
        let mut full = Sweep::new(0, 200, 100);
        let mut angles = Vec::new();
        for _ in 0..5 {
            angles.push(full.angle_grad());
            full.advance();
        }
        assert_eq!(angles, vec![200, 300, 0, 100, 200]);
    }

    #[test]
    fn a_device_data_publishes_contacts_on_its_bearing_and_asks_for_the_next_angle() {
        let config = SonarConfig {
            step_grad: 10,
            ..SonarConfig::default()
        };
        let mut d = SonarDevice::new(&config);
        let mut requests = Vec::new();
        d.on_open(0, &mut DeviceIo::new(&mut requests));
        let mut decoder = PingDecoder::new();
        let mut sent = Vec::new();
        auv_wire::DecoderExt::feed(&mut decoder, &requests, |r| sent.push(r));
        let Some(auv_wire::Decoded::Frame(Packet {
            message:
                Message::Transducer {
                    settings,
                    transmit: true,
                },
            ..
        })) = sent.pop()
        else {
            panic!("{sent:?}")
        };
        assert_eq!(
            settings.angle_grad, 133,
            "starts at the port edge of ±60° around 200"
        );
        assert_eq!(settings.sample_period_ticks, 2222);
        requests.clear();
        let (s, _) = profile(1200, 50.0, &[(10.0, 5, 200)]);
        let samples = ping360::Samples::new(&s).unwrap();
        let out = d.on_frame(
            Packet {
                src: 2,
                dst: 0,
                message: Message::DeviceData { settings, samples },
            },
            99,
            100,
            &mut DeviceIo::new(&mut requests),
        );
        let FrameOutcome::Publish { message, .. } = out else {
            panic!()
        };
        assert_eq!(message.count, 1);
        let bearing = ping360::gradians_to_rad(-67.0);
        assert!((f64::from(message.beam_bearing_rad) - bearing).abs() < 1e-6);
        assert_eq!(message.contacts()[0].bearing_rad, message.beam_bearing_rad);
        assert!((message.max_range_m - 50.0).abs() < 0.01);
        assert_eq!(
            (message.header.stamp_ns, message.header.source),
            (99, source::SONAR)
        );
        assert!(!requests.is_empty(), "the next transducer request");
    }
}
