//! `configs/telemetry.toml`: ids, transports, rates, the navigation origin.

use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// A config that could not be used, naming the file and the field.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct ConfigError {
    pub file: PathBuf,
    pub field: String,
    pub message: String,
}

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
    #[serde(default)]
    pub rates_hz: Rates,
    pub origin: OriginConfig,
    #[serde(default)]
    pub mission: MissionDefaults,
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
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let error = |field: &str, message: String| ConfigError {
            file: file.to_owned(),
            field: field.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(file).map_err(|e| error("-", e.to_string()))?;
        Self::parse(&text).map_err(|(field, message)| error(&field, message))
    }

    /// Parses and checks `text`; an error names the field.
    pub fn parse(text: &str) -> Result<Self, (String, String)> {
        let deserializer =
            toml::de::Deserializer::parse(text).map_err(|e| ("-".into(), e.to_string()))?;
        let config: Self = serde_path_to_error::deserialize(deserializer)
            .map_err(|e| (e.path().to_string(), e.inner().message().to_owned()))?;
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
        if !(config.origin.latitude_deg.abs() <= 90.0 && config.origin.longitude_deg.abs() <= 180.0)
        {
            return Err(("origin".into(), "latitude ±90°, longitude ±180°".into()));
        }
        if !(config.max_thrust_n.is_finite() && config.max_thrust_n > 0.0) {
            return Err(("max_thrust_n".into(), "must be positive".into()));
        }
        if !(config.mission.speed_mps > 0.0 && config.mission.acceptance_radius_m > 0.0) {
            return Err((
                "mission".into(),
                "speed and acceptance radius must be positive".into(),
            ));
        }
        Ok(config)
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
}
