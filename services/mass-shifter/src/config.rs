//! `configs/mass-shifter.toml`: parsed and checked here, before anything runs, so that no value
//! of the file can panic the servo later (a time-out whose ns overflow, a NaN gain).

use crate::law::MassShifterConfig;
pub use auv_runtime::config::ConfigError;
use auv_serial::PortSettings;
use serde::Deserialize;

/// The longest setpoint or navigation time-out accepted (ms): a minute.
pub const MAX_TIMEOUT_MS: u64 = 60_000;
/// The longest board-silence time-out accepted (ms): the servo runs at 500 Hz, so a second is
/// already long.
pub const MAX_STATUS_TIMEOUT_MS: u64 = 1_000;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub port: PortSettings,
    pub servo: MassShifterConfig,
    /// A setpoint older than this is stale: drive to the safe position (ms).
    pub setpoint_timeout_ms: u64,
    /// A navigation sample older than this is not used for the gravity term (ms).
    pub nav_timeout_ms: u64,
    /// No status from the board for this long: stop the motor and poll (ms).
    pub status_timeout_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            port: PortSettings::default(),
            servo: MassShifterConfig::default(),
            setpoint_timeout_ms: 300,
            nav_timeout_ms: 200,
            status_timeout_ms: 50,
        }
    }
}

fn timeout(field: &str, value_ms: u64, max_ms: u64) -> Result<(), ConfigError> {
    if (1..=max_ms).contains(&value_ms) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("must be in [1, {max_ms}] ms, got {value_ms}"),
        ))
    }
}

impl Config {
    /// Parses and checks the TOML text of the file; the port's path may still come from the
    /// command line (checked by [`Self::validate`] with `need_path`).
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        auv_runtime::config::parse_checked(text, |config: &Self| config.validate(false))
    }

    /// Checks every field, naming the first bad one; `need_path`: the port's path too.
    pub fn validate(&self, need_path: bool) -> Result<(), ConfigError> {
        self.port
            .validate(need_path)
            .map_err(|e| ConfigError::invalid(format!("port.{}", e.field), e.message))?;
        self.servo
            .validate()
            .map_err(|e| ConfigError::invalid(format!("servo.{}", e.field), e.why))?;
        timeout(
            "setpoint_timeout_ms",
            self.setpoint_timeout_ms,
            MAX_TIMEOUT_MS,
        )?;
        timeout("nav_timeout_ms", self.nav_timeout_ms, MAX_TIMEOUT_MS)?;
        timeout(
            "status_timeout_ms",
            self.status_timeout_ms,
            MAX_STATUS_TIMEOUT_MS,
        )?;
        Ok(())
    }
}

/// Milliseconds as nanoseconds; cannot overflow for a validated config.
pub const fn ms_to_ns(ms: u64) -> u64 {
    ms.saturating_mul(1_000_000)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::MassShifterServo;
    use crate::{Servo, setpoint_target};
    use auv_runtime::config_probe;

    #[test]
    fn a_refusal_names_the_field_and_its_line() {
        let e =
            Config::parse("nav_timeout_ms = 200\n[servo]\nstroke_limit_m = -0.1\n").unwrap_err();
        assert_eq!(e.field(), Some("servo.stroke_limit_m"), "{e}");
        assert!(e.to_string().starts_with("line 3: "), "{e}");
        let e = Config::parse("[servo]\nforce_limit_n = \"many\"\n").unwrap_err();
        assert_eq!(e.field(), Some("servo.force_limit_n"), "{e}");
        assert!(e.to_string().starts_with("line 2: "), "{e}");
    }

    #[test]
    fn the_shipped_file_and_the_defaults_are_valid() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/mass-shifter.toml"
        );
        let text = std::fs::read_to_string(path).unwrap();
        Config::parse(&text).unwrap();
        Config::default().validate(false).unwrap();
    }

    /// Every numeric field fed a bad value: the parse fails naming that field, and nothing
    /// panics, neither the parse nor what the service does next with whatever got through.
    #[test]
    fn every_bad_numeric_field_is_refused_by_name_without_a_panic() {
        let cases: &[(&str, &str, &str)] = &[
            ("", "setpoint_timeout_ms", "0"),
            ("", "setpoint_timeout_ms", "18446744073709551615"),
            ("", "nav_timeout_ms", "0"),
            ("", "nav_timeout_ms", "18446744073709551615"),
            ("", "status_timeout_ms", "0"),
            ("", "status_timeout_ms", "18446744073709551615"),
            ("port", "baud", "0"),
            ("port", "reopen_initial_ms", "0"),
            ("port", "reopen_max_ms", "18446744073709551615"),
            ("servo", "moving_mass_kg", "0.0"),
            ("servo", "moving_mass_kg", "-2.5"),
            ("servo", "moving_mass_kg", "nan"),
            ("servo", "moving_mass_kg", "inf"),
            ("servo", "moving_mass_kg", "1e300"),
            ("servo", "gravity_mps2", "nan"),
            ("servo", "gravity_mps2", "-9.81"),
            ("servo", "gravity_mps2", "1e300"),
            ("servo", "stroke_limit_m", "0.0"),
            ("servo", "stroke_limit_m", "-0.1"),
            ("servo", "stroke_limit_m", "nan"),
            ("servo", "stroke_limit_m", "inf"),
            ("servo", "stroke_limit_m", "1e300"),
            ("servo", "end_stop_margin_m", "-0.001"),
            ("servo", "end_stop_margin_m", "0.5"),
            ("servo", "end_stop_margin_m", "nan"),
            ("servo", "force_limit_n", "0.0"),
            ("servo", "force_limit_n", "nan"),
            ("servo", "force_limit_n", "inf"),
            ("servo", "force_limit_n", "1e300"),
            ("servo", "safe_position_m", "nan"),
            ("servo", "safe_position_m", "-inf"),
            ("servo", "safe_position_m", "-5.0"),
            ("servo", "safe_position_m", "0.05"),
            ("servo.smc", "lambda", "0.0"),
            ("servo.smc", "lambda", "nan"),
            ("servo.smc", "lambda", "1e300"),
            ("servo.smc", "eta", "-0.7"),
            ("servo.smc", "eta", "inf"),
            ("servo.smc", "phi", "0.0"),
            ("servo.smc", "phi", "nan"),
            ("servo.pid", "kp", "-1.0"),
            ("servo.pid", "kp", "nan"),
            ("servo.pid", "kp", "1e300"),
            ("servo.pid", "ki", "inf"),
            ("servo.pid", "ki", "-1.0"),
            ("servo.pid", "kd", "nan"),
            ("servo.pid", "kd", "1e300"),
            ("servo.pid", "integral_limit_mps2", "-1.0"),
            ("servo.pid", "integral_limit_mps2", "inf"),
        ];
        let named = |table: &str, field: &str| match table {
            "" => field.to_owned(),
            "port" => "port.".to_owned(),
            _ => format!("{table}.{field}"),
        };
        config_probe::assert_refused_by_name(cases, named, |text| {
            let c = Config::parse(text)
                .map_err(|e| (e.field().unwrap_or_default().to_owned(), e.to_string()))?;
            // What the service does next: the time-outs in ns, the servo, a cycle.
            let _ = c.status_timeout_ms * 1_000_000;
            let _ = c.setpoint_timeout_ms * 1_000_000;
            let _ = c.nav_timeout_ms * 1_000_000;
            if let Ok(servo) = MassShifterServo::new(c.servo) {
                let s = Servo::new(servo, ms_to_ns(c.status_timeout_ms));
                let _ = setpoint_target(None, 0, 0, s.servo());
            }
            Ok(())
        });
    }
}
