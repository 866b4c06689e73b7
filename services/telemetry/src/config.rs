//! `configs/telemetry.toml`: ids, transports, rates, the navigation origin.

use serde::Deserialize;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TelemetryConfig {
    /// The vehicle's MAVLink system id.
    #[serde(default = "one")]
    pub system_id: u8,
    #[serde(default = "one")]
    pub component_id: u8,
    /// Commands, missions and mode changes are accepted only from this system (the ground
    /// station; QGroundControl is 255 by default).
    #[serde(default = "gcs")]
    pub gcs_system_id: u8,
    pub udp: UdpConfig,
    /// The RF modem, as the drivers open their ports (path, baud, parity, …, reopen backoff);
    /// telemetry goes out on both links at once.
    pub serial: Option<auv_serial::PortSettings>,
    #[serde(default)]
    pub rates_hz: Rates,
    pub origin: OriginConfig,
    #[serde(default)]
    pub mission: MissionDefaults,
    /// MAVLink 2 message signing: with it, telemetry goes out signed and only correctly signed
    /// commands and requests are obeyed. Required unless `insecure = true`.
    pub signing: Option<SigningSettings>,
    /// Runs the link without signing: anyone who can reach its port or radio can command the
    /// vehicle (the system id is a header byte, not authentication). Logged as a warning at
    /// every start and shown in `auv status`. For the simulator and the bench only.
    #[serde(default)]
    pub insecure: bool,
    #[serde(default)]
    pub manual: ManualSettings,
    #[serde(default)]
    pub gcs_link: GcsLinkSettings,
    /// Full forward thrust (N): VFR_HUD's throttle is thrust over this, in percent.
    #[serde(default = "max_thrust")]
    pub max_thrust_n: f64,
}

fn max_thrust() -> f64 {
    36.3
}

fn one() -> u8 {
    1
}
fn gcs() -> u8 {
    255
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UdpConfig {
    /// Where the vehicle listens.
    pub bind: SocketAddr,
    /// Where telemetry goes (ground stations listen on 14550). Every peer that sends to the
    /// vehicle gets it too.
    pub remote: SocketAddr,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningSettings {
    /// The secret: 64 hex digits (the 32-byte key), or a passphrase whose SHA-256 is the key (as
    /// QGroundControl and MAVProxy's `signing setup` derive it). Relative to the working
    /// directory.
    pub key_file: PathBuf,
    /// The link id the vehicle signs with.
    #[serde(default)]
    pub link_id: u8,
    /// A stream (link id, system, component) the vehicle has not heard yet is accepted when its
    /// timestamp is newer than the newest the vehicle has accepted from any stream, less this
    /// (s). 0: strictly newer (no replay of another stream's captures); MAVLink's own rule
    /// allows 60 against the system clock.
    #[serde(default)]
    pub new_stream_window_s: f64,
}

impl SigningSettings {
    /// The 32-byte key from `key_file`.
    pub fn key(&self) -> Result<[u8; 32], String> {
        let text = std::fs::read_to_string(&self.key_file)
            .map_err(|e| format!("cannot read {}: {e}", self.key_file.display()))?;
        key_from_secret(text.trim())
    }
}

/// What a secret (a key file's contents) is, and how the vehicle takes it: 64 hex digits are
/// the key itself (pymavlink, mavlink-router); anything else is a passphrase whose SHA-256 is
/// the key, as QGroundControl and MAVProxy derive theirs (`auv keygen` writes one).
pub fn key_from_secret(secret: &str) -> Result<[u8; 32], String> {
    if secret.is_empty() {
        return Err("the key file is empty".into());
    }
    if secret.len() == 64 && secret.bytes().all(|b| b.is_ascii_hexdigit()) {
        let mut key = [0u8; 32];
        for (i, byte) in key.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&secret[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
        }
        return Ok(key);
    }
    use sha2::Digest;
    Ok(sha2::Sha256::digest(secret.as_bytes()).into())
}

/// MANUAL_CONTROL (a joystick) → manual-mode input: full forward stick (x = 1000) is
/// `max_thrust_n`, full twist (r = ±1000) is ±`rudder_limit_deg` (positive: to starboard), the
/// slider (z = ±1000, positive up) is the mass ∓`mass_limit_m` (aft rises, forward dives).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManualSettings {
    pub rudder_limit_deg: f64,
    pub mass_limit_m: f64,
}

impl Default for ManualSettings {
    fn default() -> Self {
        Self {
            rudder_limit_deg: 30.0,
            mass_limit_m: 0.1,
        }
    }
}

/// What the vehicle does when the ground station's heartbeat stops while it is at the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeoutAction {
    /// Nothing (log it).
    None,
    /// No thrust, rudder centred, mass aft.
    Idle,
    /// Surface mode.
    Surface,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GcsLinkSettings {
    /// No HEARTBEAT from `gcs_system_id` for this long (s), once one was heard, while the
    /// vehicle is shallower than `surfaced_depth_m`: `action`.
    pub timeout_s: f64,
    pub action: TimeoutAction,
    pub surfaced_depth_m: f64,
}

impl Default for GcsLinkSettings {
    fn default() -> Self {
        Self {
            timeout_s: 10.0,
            action: TimeoutAction::Idle,
            surfaced_depth_m: 0.5,
        }
    }
}

/// Messages per second of each stream; 0 turns one off.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    pub heartbeat: f64,
    pub sys_status: f64,
    pub attitude: f64,
    pub position: f64,
    pub vfr_hud: f64,
    pub named_values: f64,
    pub mission_current: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            heartbeat: 1.0,
            sys_status: 1.0,
            attitude: 10.0,
            position: 10.0,
            vfr_hud: 10.0,
            named_values: 10.0,
            mission_current: 1.0,
        }
    }
}

/// The navigation origin (NED 0, 0, 0), as the GPS driver has it.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    #[serde(default)]
    pub altitude_m: f64,
}

/// What an uploaded waypoint gets when the mission does not say.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionDefaults {
    pub speed_mps: f64,
    pub acceptance_radius_m: f64,
}

impl Default for MissionDefaults {
    fn default() -> Self {
        Self {
            speed_mps: 1.5,
            acceptance_radius_m: 3.0,
        }
    }
}

impl TelemetryConfig {
    /// The line `auv status` and the log show while the link runs unsigned.
    pub const INSECURE_NOTE: &'static str = "INSECURE: ground link unsigned (insecure = true): anyone on the link can command the vehicle";

    /// Parses and checks `text`; an error names the field.
    pub fn parse(text: &str) -> Result<Self, (String, String)> {
        let deserializer =
            toml::de::Deserializer::parse(text).map_err(|e| ("-".into(), e.to_string()))?;
        let config: Self = serde_path_to_error::deserialize(deserializer)
            .map_err(|e| (e.path().to_string(), e.inner().message().to_owned()))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the values; an error names the field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let config = self;
        if let Some(serial) = &config.serial {
            serial
                .validate(true)
                .map_err(|e| (format!("serial.{}", e.field), e.message.clone()))?;
        }
        match (&config.signing, config.insecure) {
            (None, false) => {
                return Err((
                    "signing.key_file".into(),
                    "the ground link needs a signing key: make one with `auv keygen PATH` and \
                     name it in [signing] key_file, or set `insecure = true` to run unsigned \
                     (the simulator only)"
                        .into(),
                ));
            }
            (Some(_), true) => {
                return Err((
                    "insecure".into(),
                    "`insecure = true` and a [signing] table together: remove one".into(),
                ));
            }
            _ => {}
        }
        if let Some(signing) = &config.signing {
            let window = signing.new_stream_window_s;
            if !(window.is_finite() && (0.0..=60.0).contains(&window)) {
                return Err((
                    "signing.new_stream_window_s".into(),
                    format!("{window} is not 0-60 s"),
                ));
            }
        }
        let rates = &config.rates_hz;
        for (name, rate) in [
            ("heartbeat", rates.heartbeat),
            ("sys_status", rates.sys_status),
            ("attitude", rates.attitude),
            ("position", rates.position),
            ("vfr_hud", rates.vfr_hud),
            ("named_values", rates.named_values),
            ("mission_current", rates.mission_current),
        ] {
            if !(rate.is_finite() && (0.0..=100.0).contains(&rate)) {
                return Err((
                    format!("rates_hz.{name}"),
                    format!("{rate} is not 0-100 Hz"),
                ));
            }
        }
        if !(-90.0..=90.0).contains(&config.origin.latitude_deg) {
            return Err(("origin.latitude_deg".into(), "must be within ±90°".into()));
        }
        if !(-180.0..=180.0).contains(&config.origin.longitude_deg) {
            return Err(("origin.longitude_deg".into(), "must be within ±180°".into()));
        }
        let within = |field: &str, value: f64, min: f64, max: f64| {
            if value.is_finite() && value > min && value <= max {
                Ok(())
            } else {
                Err((
                    field.to_owned(),
                    format!("{value} is not in {min} < x ≤ {max}"),
                ))
            }
        };
        within(
            "gcs_link.timeout_s",
            config.gcs_link.timeout_s,
            0.0,
            86_400.0,
        )?;
        let surfaced = config.gcs_link.surfaced_depth_m;
        if !(surfaced.is_finite() && (0.0..=100.0).contains(&surfaced)) {
            return Err((
                "gcs_link.surfaced_depth_m".into(),
                format!("{surfaced} is not 0-100 m"),
            ));
        }
        within(
            "manual.rudder_limit_deg",
            config.manual.rudder_limit_deg,
            0.0,
            90.0,
        )?;
        within("manual.mass_limit_m", config.manual.mass_limit_m, 0.0, 1.0)?;
        within("max_thrust_n", config.max_thrust_n, 0.0, 10_000.0)?;
        within("mission.speed_mps", config.mission.speed_mps, 0.0, 100.0)?;
        within(
            "mission.acceptance_radius_m",
            config.mission.acceptance_radius_m,
            0.0,
            10_000.0,
        )?;
        if !(config.origin.altitude_m.is_finite() && config.origin.altitude_m.abs() <= 10_000.0) {
            return Err(("origin.altitude_m".into(), "must be within ±10 km".into()));
        }
        Ok(())
    }
}

/// What a missing config file gives: no signing key, so the link refuses to start and says
/// why (`signing.key_file`); the rest as the shipped file has it.
impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            system_id: one(),
            component_id: one(),
            gcs_system_id: gcs(),
            udp: UdpConfig {
                bind: SocketAddr::from(([0, 0, 0, 0], 14551)),
                remote: SocketAddr::from(([127, 0, 0, 1], 14550)),
            },
            serial: None,
            rates_hz: Rates::default(),
            origin: OriginConfig {
                latitude_deg: 0.0,
                longitude_deg: 0.0,
                altitude_m: 0.0,
            },
            mission: MissionDefaults::default(),
            signing: None,
            insecure: false,
            manual: ManualSettings::default(),
            gcs_link: GcsLinkSettings::default(),
            max_thrust_n: max_thrust(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses_and_errors_name_the_field() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/telemetry.toml"
        ))
        .unwrap();
        let config = TelemetryConfig::parse(&text).unwrap();
        assert_eq!(config.gcs_system_id, 255);
        assert_eq!(config.udp.remote.port(), 14550);
        let bad = text.replace("attitude = 10.0", "attitude = 1000.0");
        assert_eq!(
            TelemetryConfig::parse(&bad).unwrap_err().0,
            "rates_hz.attitude"
        );
        let bad = text.replace("system_id = 1", "system_id = 300");
        assert_eq!(TelemetryConfig::parse(&bad).unwrap_err().0, "system_id");
    }

    #[test]
    fn the_vehicle_must_sign_and_running_unsigned_is_said_in_so_many_words() {
        let read = |name: &str| {
            std::fs::read_to_string(format!(
                "{}/../../configs/{name}",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap()
        };
        // The vehicle's config signs; without its [signing] table it does not start, and the
        // error names the field and the command that makes a key.
        assert!(
            read("hardware.toml").contains("\"--config\", \"configs/telemetry-hardware.toml\""),
            "the hardware stack runs the signed ground link"
        );
        let hardware = read("telemetry-hardware.toml");
        let config = TelemetryConfig::parse(&hardware).unwrap();
        assert!(config.signing.is_some() && !config.insecure);
        assert!(
            !config.udp.bind.ip().is_unspecified(),
            "bound to every interface"
        );
        let start = hardware.find("[signing]").unwrap();
        let end = hardware[start..]
            .find("\n[")
            .map_or(hardware.len(), |e| start + e + 1);
        let unsigned = format!("{}{}", &hardware[..start], &hardware[end..]);
        let (field, why) = TelemetryConfig::parse(&unsigned).unwrap_err();
        assert_eq!(field, "signing.key_file");
        assert!(
            why.contains("auv keygen") && why.contains("insecure = true"),
            "{why}"
        );
        // The simulator's runs unsigned only because it says so; saying both is refused.
        let sim = read("telemetry.toml");
        assert!(TelemetryConfig::parse(&sim).unwrap().insecure);
        let silent = sim.replace("\ninsecure = true\n", "\n");
        assert_eq!(
            TelemetryConfig::parse(&silent).unwrap_err().0,
            "signing.key_file"
        );
        let both = format!("{sim}\n[signing]\nkey_file = \"/etc/auv/ground-link.key\"\n");
        assert_eq!(TelemetryConfig::parse(&both).unwrap_err().0, "insecure");
    }

    #[test]
    fn signing_keys_are_hex_or_the_sha256_of_a_passphrase() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
        let key = key_from_secret(hex).unwrap();
        assert_eq!(key[1], 0x11);
        assert_eq!(key[31], 0xff);
        // SHA-256("abc"), the FIPS 180-2 check value.
        let key = key_from_secret("abc").unwrap();
        assert_eq!(&key[..4], &[0xba, 0x78, 0x16, 0xbf]);
        assert!(key_from_secret("").is_err());
    }
}
