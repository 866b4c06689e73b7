//! `configs/actuators.toml`: parsed and checked here, before anything runs, so that no value of
//! the file can panic the service later (a NaN stop in `f64::clamp`, a time-out whose ns overflow).

use crate::{RudderLinkage, ThrustLimits};
pub use auv_runtime::config::ConfigError;
use auv_serial::PortSettings;
use serde::Deserialize;

/// The longest setpoint time-out accepted (ms): a minute; beyond it the failsafe means nothing.
pub const MAX_SETPOINT_TIMEOUT_MS: u64 = 60_000;
/// The largest thrust limit accepted (N): well beyond the thruster (3.7 kgf), a typo guard.
pub const MAX_THRUST_N: f64 = 1_000.0;
/// The largest servo-per-rudder ratio accepted, either sign.
pub const MAX_SERVO_PER_RUDDER: f64 = 10.0;
/// The RX-28's travel either side of its centre (rad): 150°.
pub const SERVO_HALF_TRAVEL_RAD: f64 = 150.0 * std::f64::consts::PI / 180.0;
/// The highest Dynamixel id a single servo may have (254 is the broadcast id).
pub const MAX_DYNAMIXEL_ID: u8 = 253;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorsConfig {
    pub rudder_port: PortSettings,
    pub thruster_port: PortSettings,
    /// The servo's id on its bus.
    pub rudder_id: u8,
    pub rudder: RudderLinkage,
    pub thrust: ThrustLimits,
    /// A setpoint older than this is stale: thrust 0, rudder 0 (ms).
    pub setpoint_timeout_ms: u64,
}

impl Default for ActuatorsConfig {
    fn default() -> Self {
        Self {
            rudder_port: PortSettings::with_baud(57_600),
            thruster_port: PortSettings::default(),
            rudder_id: 1,
            rudder: RudderLinkage::default(),
            thrust: ThrustLimits::default(),
            setpoint_timeout_ms: 200,
        }
    }
}

/// `value` finite and within `[lo, hi]`, else an error naming `field`.
fn in_range(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("must be finite and in [{lo}, {hi}] {unit}, got {value}"),
        ))
    }
}

/// Checks a serial port's settings (the path only when `need_path`), naming `section`.
pub fn validate_port(
    section: &str,
    port: &PortSettings,
    need_path: bool,
) -> Result<(), ConfigError> {
    port.validate(need_path)
        .map_err(|e| ConfigError::invalid(format!("{section}.{}", e.field), e.message))
}

impl RudderLinkage {
    /// Checks the linkage: a finite, non-zero ratio, a centre inside the servo's travel and a
    /// stop in (0, 90°].
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "rudder.servo_per_rudder",
            self.servo_per_rudder,
            -MAX_SERVO_PER_RUDDER,
            MAX_SERVO_PER_RUDDER,
            "",
        )?;
        if self.servo_per_rudder == 0.0 {
            return Err(ConfigError::invalid(
                "rudder.servo_per_rudder",
                "must not be 0 (the rudder would not move)",
            ));
        }
        in_range(
            "rudder.centre_offset_rad",
            self.centre_offset_rad,
            -SERVO_HALF_TRAVEL_RAD,
            SERVO_HALF_TRAVEL_RAD,
            "rad",
        )?;
        in_range(
            "rudder.limit_rad",
            self.limit_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
            "rad",
        )?;
        if self.limit_rad == 0.0 {
            return Err(ConfigError::invalid(
                "rudder.limit_rad",
                "must be > 0 (the rudder would not move)",
            ));
        }
        Ok(())
    }
}

impl ThrustLimits {
    /// Checks the limits: finite, ≥ 0 and at most [`MAX_THRUST_N`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "thrust.max_forward_n",
            self.max_forward_n,
            0.0,
            MAX_THRUST_N,
            "N",
        )?;
        in_range(
            "thrust.max_reverse_n",
            self.max_reverse_n,
            0.0,
            MAX_THRUST_N,
            "N (a positive number)",
        )
    }
}

impl ActuatorsConfig {
    /// Parses and checks the TOML text of the file; the ports' paths may still come from the
    /// command line (checked by [`Self::validate`] with `need_paths`).
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        auv_runtime::config::parse_checked(text, |config: &Self| config.validate(false))
    }

    /// Checks every field, naming the first bad one; `need_paths`: the ports' paths too.
    pub fn validate(&self, need_paths: bool) -> Result<(), ConfigError> {
        validate_port("rudder_port", &self.rudder_port, need_paths)?;
        validate_port("thruster_port", &self.thruster_port, need_paths)?;
        if self.rudder_id > MAX_DYNAMIXEL_ID {
            return Err(ConfigError::invalid(
                "rudder_id",
                format!(
                    "must be at most {MAX_DYNAMIXEL_ID} (254 is the broadcast id), got {}",
                    self.rudder_id
                ),
            ));
        }
        self.rudder.validate()?;
        self.thrust.validate()?;
        if !(1..=MAX_SETPOINT_TIMEOUT_MS).contains(&self.setpoint_timeout_ms) {
            return Err(ConfigError::invalid(
                "setpoint_timeout_ms",
                format!(
                    "must be in [1, {MAX_SETPOINT_TIMEOUT_MS}] ms, got {}",
                    self.setpoint_timeout_ms
                ),
            ));
        }
        Ok(())
    }

    /// The setpoint time-out (ns); cannot overflow once validated.
    pub fn setpoint_timeout_ns(&self) -> u64 {
        self.setpoint_timeout_ms.saturating_mul(1_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_runtime::config_probe;

    #[test]
    fn a_refusal_names_the_field_and_its_line() {
        let e = ActuatorsConfig::parse("rudder_id = 1\n[rudder]\nlimit_rad = 0.0\n").unwrap_err();
        assert_eq!(e.field(), Some("rudder.limit_rad"), "{e}");
        assert!(e.to_string().starts_with("line 3: "), "{e}");
        let e = ActuatorsConfig::parse("[thrust]\nmax_forward_n = \"many\"\n").unwrap_err();
        assert_eq!(e.field(), Some("thrust.max_forward_n"), "{e}");
        assert!(e.to_string().starts_with("line 2: "), "{e}");
    }

    #[test]
    fn the_shipped_file_and_the_defaults_are_valid() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/actuators.toml");
        let text = std::fs::read_to_string(path).unwrap();
        ActuatorsConfig::parse(&text).unwrap();
        ActuatorsConfig::default().validate(false).unwrap();
    }

    /// Every numeric field fed a bad value: the parse fails naming that field, and nothing
    /// panics, neither the parse nor a first command with whatever got through.
    #[test]
    fn every_bad_numeric_field_is_refused_by_name_without_a_panic() {
        let cases: &[(&str, &str, &str)] = &[
            ("rudder", "limit_rad", "-0.5"),
            ("rudder", "limit_rad", "nan"),
            ("rudder", "limit_rad", "inf"),
            ("rudder", "limit_rad", "0.0"),
            ("rudder", "limit_rad", "1e300"),
            ("rudder", "servo_per_rudder", "nan"),
            ("rudder", "servo_per_rudder", "0.0"),
            ("rudder", "servo_per_rudder", "-inf"),
            ("rudder", "servo_per_rudder", "1e9"),
            ("rudder", "centre_offset_rad", "nan"),
            ("rudder", "centre_offset_rad", "100.0"),
            ("thrust", "max_forward_n", "-1.0"),
            ("thrust", "max_forward_n", "nan"),
            ("thrust", "max_forward_n", "inf"),
            ("thrust", "max_forward_n", "1e12"),
            ("thrust", "max_reverse_n", "-18.0"),
            ("thrust", "max_reverse_n", "nan"),
            ("thrust", "max_reverse_n", "-inf"),
            ("", "setpoint_timeout_ms", "0"),
            ("", "setpoint_timeout_ms", "18446744073709551615"),
            ("", "setpoint_timeout_ms", "100000000000"),
            ("", "rudder_id", "254"),
            ("rudder_port", "baud", "0"),
            ("rudder_port", "reopen_initial_ms", "0"),
            ("rudder_port", "reopen_max_ms", "18446744073709551615"),
            ("thruster_port", "reopen_max_ms", "18446744073709551615"),
            ("thruster_port", "baud", "0"),
        ];
        let named = |table: &str, field: &str| match table {
            "" => field.to_owned(),
            "rudder" | "thrust" => format!("{table}.{field}"),
            port => format!("{port}."),
        };
        config_probe::assert_refused_by_name(cases, named, |text| {
            let c = ActuatorsConfig::parse(text)
                .map_err(|e| (e.field().unwrap_or_default().to_owned(), e.to_string()))?;
            // What the service would do with it at its first setpoint.
            let s = ipc_types::Setpoint {
                rudder_rad: 0.2,
                thrust_n: 5.0,
                ..Default::default()
            };
            let _ = crate::command_for(Some(&s), 0, c.setpoint_timeout_ns(), &c.rudder, &c.thrust);
            let _ = c.setpoint_timeout_ms * 1_000_000;
            Ok(())
        });
    }
}
