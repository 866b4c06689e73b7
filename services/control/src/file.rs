//! `configs/control.toml`, the file the `auv-control` process reads, as a library type so the
//! in-process scenario runner flies exactly what the process flies: `[autopilot]`
//! ([`AutopilotConfig`]), `[process]` ([`ProcessConfig`]) and the optional `[models]` table
//! (the plant's linearised models, as `auv-sim linearise` prints them) that designed gains need.

use crate::autopilot::{Autopilot, AutopilotConfig, AutopilotDesign};
use crate::error::{ConfigError, ControlError};
use crate::gains::{LinearModel, VerticalModel};
use serde::{Deserialize, Serialize};

/// Linear models for designed gains: Eq. 15 (`x = [v r ψ]`, input δr in either sign) and
/// Eq. 13 (`x = [q θ z]`, input `x_m`), row-major; optionally the plant's vertical plane with
/// heave (`x = [w q θ z]`, input `x_m`, [`VerticalModel`]) for the heave-integral depth law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Models {
    pub steering_a: [[f64; 3]; 3],
    pub steering_b: [f64; 3],
    pub diving_a: [[f64; 3]; 3],
    pub diving_b: [f64; 3],
    #[serde(default)]
    pub vertical_a: Option<[[f64; 4]; 4]>,
    #[serde(default)]
    pub vertical_b: Option<[f64; 4]>,
}

impl Models {
    fn linear(a: &[[f64; 3]; 3], b: &[f64; 3]) -> LinearModel {
        LinearModel {
            a: nalgebra::Matrix3::from_fn(|i, j| a[i][j]),
            b: nalgebra::Vector3::from_column_slice(b),
        }
    }

    /// `(steering, diving)`.
    pub fn linear_models(&self) -> (LinearModel, LinearModel) {
        (
            Self::linear(&self.steering_a, &self.steering_b),
            Self::linear(&self.diving_a, &self.diving_b),
        )
    }

    /// From `(steering, diving)`.
    pub fn from_linear(steering: &LinearModel, diving: &LinearModel) -> Self {
        let rows = |m: &LinearModel| [0, 1, 2].map(|i| [0, 1, 2].map(|j| m.a[(i, j)]));
        Self {
            steering_a: rows(steering),
            steering_b: [steering.b[0], steering.b[1], steering.b[2]],
            diving_a: rows(diving),
            diving_b: [diving.b[0], diving.b[1], diving.b[2]],
            vertical_a: None,
            vertical_b: None,
        }
    }

    /// The vertical model, when the table has both halves of it.
    pub fn vertical(&self) -> Option<VerticalModel> {
        Some(VerticalModel {
            a: self.vertical_a?,
            b: self.vertical_b?,
        })
    }
}

/// A control file that cannot be used: its TOML, or the first bad field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FileError {
    #[error("{0}")]
    Parse(String),
    #[error("{field}: {why}")]
    Invalid { field: String, why: String },
}

/// The longest `nav_deadline_ms`: a minute without navigation is no deadline.
pub const MAX_NAV_DEADLINE_MS: u64 = 60_000;
/// The longest of `[process]`'s times in seconds (an hour).
pub const MAX_PROCESS_TIME_S: f64 = 3600.0;

/// Seconds (negative and NaN: 0) in ns, saturating.
fn seconds_to_ns(seconds: f64) -> u64 {
    (seconds.max(0.0) * 1e9) as u64
}

/// `[process]`: the process's own settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessConfig {
    /// No `nav/state` for this long: a cycle runs anyway, on stale navigation (ms).
    pub nav_deadline_ms: u64,
    /// How long a sonar contact is remembered (s) by [`crate::perception::SonarPicture`]: 6*. The
    /// Ping360's sweep of ±60° in 1.8° steps takes about 4.5 s each way, so a bearing is seen
    /// again after up to 9 s; with 3 s, obstacles left the picture between two passes.
    pub sonar_memory_s: f64,
    /// The sonar measures no elevation: echoes are put at the vehicle's depth
    /// ([`crate::perception::SonarPicture::with_level_beam`]): true (the Ping360).
    pub sonar_level_beam: bool,
    /// How long a contact of the sonar scanning the vertical plane (`sensor/sonar-vertical`)
    /// is remembered (s): 3. Its sweep of ±20° in 1.8° steps takes about 1.5 s each way.
    pub vertical_sonar_memory_s: f64,
    /// Manual mode obeys a joystick input (`ManualInput` on `command`) this long (s); older:
    /// no thrust, rudder centred, mass aft, until the next input.
    pub manual_input_timeout_s: f64,
    /// A predecessor's mission progress ([`crate::progress`]) older than this (s) is not taken
    /// up: the new process starts a loaded mission from its first waypoint. 0: never taken up.
    pub resume_max_age_s: f64,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        Self {
            nav_deadline_ms: 50,
            sonar_memory_s: 6.0,
            sonar_level_beam: true,
            vertical_sonar_memory_s: 3.0,
            manual_input_timeout_s: 1.0,
            resume_max_age_s: 60.0,
        }
    }
}

impl ProcessConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), FileError> {
        let invalid = |field: &str, why: &str| {
            Err(FileError::Invalid {
                field: format!("process.{field}"),
                why: why.to_owned(),
            })
        };
        if !(1..=MAX_NAV_DEADLINE_MS).contains(&self.nav_deadline_ms) {
            return invalid(
                "nav_deadline_ms",
                &format!(
                    "must be in [1, {MAX_NAV_DEADLINE_MS}] ms, is {}",
                    self.nav_deadline_ms
                ),
            );
        }
        for (field, value, min_s) in [
            ("sonar_memory_s", self.sonar_memory_s, f64::MIN_POSITIVE),
            (
                "vertical_sonar_memory_s",
                self.vertical_sonar_memory_s,
                f64::MIN_POSITIVE,
            ),
            (
                "manual_input_timeout_s",
                self.manual_input_timeout_s,
                f64::MIN_POSITIVE,
            ),
            ("resume_max_age_s", self.resume_max_age_s, 0.0),
        ] {
            if !(value.is_finite() && value >= min_s && value <= MAX_PROCESS_TIME_S) {
                let range = if min_s > 0.0 { "(0" } else { "[0" };
                return invalid(
                    field,
                    &format!("must be in {range}, {MAX_PROCESS_TIME_S}] s, is {value}"),
                );
            }
        }
        Ok(())
    }

    /// `nav_deadline_ms` in ns.
    pub fn nav_deadline_ns(&self) -> u64 {
        self.nav_deadline_ms.saturating_mul(1_000_000)
    }

    /// `manual_input_timeout_s` in ns.
    pub fn manual_input_timeout_ns(&self) -> u64 {
        seconds_to_ns(self.manual_input_timeout_s)
    }

    /// `resume_max_age_s` in ns.
    pub fn resume_max_age_ns(&self) -> u64 {
        seconds_to_ns(self.resume_max_age_s)
    }

    /// The sonar picture these settings describe.
    pub fn sonar_picture(&self) -> crate::perception::SonarPicture {
        crate::perception::SonarPicture::new(seconds_to_ns(self.sonar_memory_s))
            .with_level_beam(self.sonar_level_beam)
    }

    /// The picture of the sonar scanning the vertical plane.
    pub fn vertical_sonar_picture(&self) -> crate::perception::SonarPicture {
        crate::perception::SonarPicture::new(seconds_to_ns(self.vertical_sonar_memory_s))
            .with_vertical_scan(true)
    }
}

/// The whole file; every table is optional.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlFile {
    pub autopilot: AutopilotConfig,
    pub process: ProcessConfig,
    pub models: Option<Models>,
}

impl ControlFile {
    /// Parses the TOML text of a control file.
    pub fn from_toml_str(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// Parses the TOML text of a control file and checks it ([`Self::validate`]).
    pub fn parse(text: &str) -> Result<Self, FileError> {
        let file = Self::from_toml_str(text).map_err(|e| FileError::Parse(e.to_string()))?;
        file.validate()?;
        Ok(file)
    }

    /// Checks every field of every table, naming the first bad one (`autopilot.los.lookahead_m`).
    /// What only the design can tell (poles that give no sliding surface) is found by
    /// [`Self::autopilot`], which names the poles too.
    pub fn validate(&self) -> Result<(), FileError> {
        self.autopilot
            .validate()
            .map_err(|ConfigError::Invalid { field, why }| FileError::Invalid {
                field: format!("autopilot.{field}"),
                why: why.to_owned(),
            })?;
        self.process.validate()?;
        if let Some(models) = &self.models {
            let matrices: [(&str, &[f64]); 6] = [
                ("steering_a", models.steering_a.as_flattened()),
                ("steering_b", &models.steering_b),
                ("diving_a", models.diving_a.as_flattened()),
                ("diving_b", &models.diving_b),
                (
                    "vertical_a",
                    models.vertical_a.as_ref().map_or(&[], |a| a.as_flattened()),
                ),
                (
                    "vertical_b",
                    models.vertical_b.as_ref().map_or(&[], |b| b.as_slice()),
                ),
            ];
            for (field, values) in matrices {
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(FileError::Invalid {
                        field: format!("models.{field}"),
                        why: "every entry must be finite".to_owned(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The autopilot this file describes (designed gains and the heave-integral law's model
    /// from `[models]`; without them the built-in ones).
    pub fn autopilot(&self) -> Result<Autopilot, ControlError> {
        let models = self.models.map(|m| m.linear_models());
        let vertical = self.models.and_then(|m| m.vertical());
        Autopilot::new(
            self.autopilot,
            AutopilotDesign {
                gains: None,
                models: models.as_ref().map(|(s, d)| (s, d)),
                vertical: vertical.as_ref(),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::GainPreset;

    #[test]
    fn the_shipped_file_parses_and_builds_an_autopilot() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/control.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let file = ControlFile::from_toml_str(&text).unwrap();
        file.autopilot().unwrap();
        if file.autopilot.gains == GainPreset::Designed {
            assert!(file.models.is_some(), "designed gains need [models]");
        }
    }

    #[test]
    fn models_round_trip_and_unknown_fields_are_refused() {
        let m = Models {
            steering_a: [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]],
            steering_b: [0.1, 0.2, 0.3],
            diving_a: [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.5, 0.0]],
            diving_b: [-2.0, 0.0, 0.0],
            vertical_a: None,
            vertical_b: None,
        };
        let (s, d) = m.linear_models();
        assert_eq!(s.a[(1, 2)], 6.0);
        assert_eq!(Models::from_linear(&s, &d), m);
        assert!(ControlFile::from_toml_str("[autopilot]\ngainz = 1\n").is_err());
        assert!(ControlFile::from_toml_str("[process]\nsonar_memory_s = 2.0\n").is_ok());
    }
}
