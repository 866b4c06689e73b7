//! The simulator's configuration (`configs/simulator.toml`, documented in docs/simulator.md).
//!
//! Every section and every field is optional; what is left out takes its default (the sensor
//! models' defaults are the dissertation's figures, see [`crate::sensors`]). Unknown sections
//! and fields, wrong types and bad values are errors that name the file, the section and the
//! field: `configs/simulator.toml:12: section [dvl], field `protocol`: unknown variant ...`.

use crate::emulators::depth::DepthConfig;
use crate::emulators::dvl::DvlConfig;
use crate::emulators::gps::GpsConfig;
use crate::emulators::imu::ImuConfig;
use crate::emulators::mass_shifter::MassShifterConfig;
use crate::emulators::rudder::RudderConfig;
use crate::emulators::sonar::SonarConfig;
use crate::emulators::thruster::ThrusterConfig;
use crate::faults::ScheduledFault;
use crate::plant::{Environment, Obstacle, Seafloor};
use serde::Deserialize;
use std::path::Path;

/// `[sim]`: the runner.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seeds every noise source (each device draws from its own stream).
    pub seed: u64,
    /// Plant steps per second; default: the vehicle's `[integration] rate_hz` (1000).
    pub plant_rate_hz: Option<f64>,
    /// `sim/truth` rate (Hz).
    pub truth_rate_hz: f64,
    /// The most simulated time one runner cycle catches up (ms); a longer stall drops the rest
    /// (simulated time then falls behind wall time, counted as an overrun).
    pub max_catch_up_ms: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            plant_rate_hz: None,
            truth_rate_hz: 100.0,
            max_catch_up_ms: 50.0,
        }
    }
}

/// `[initial]`: the vehicle at simulated time 0, at rest relative to the water.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InitialConfig {
    /// North, east (m).
    pub position_ne_m: [f64; 2],
    /// Depth of the centre of buoyancy (m); default: floating at the surface equilibrium.
    pub depth_m: Option<f64>,
    /// Heading, clockwise from north (°).
    pub heading_deg: f64,
    /// Pitch, nose up (°), and roll, starboard down (°).
    pub pitch_deg: f64,
    pub roll_deg: f64,
}

/// `[environment]`: seafloor, obstacles, current.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentConfig {
    pub seafloor: Seafloor,
    pub obstacles: Vec<Obstacle>,
    /// Constant current over the ground, NED (m/s); down must be 0.
    pub current_ned_mps: [f64; 3],
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        Self {
            seafloor: Seafloor::Flat { depth_m: 50.0 },
            obstacles: Vec::new(),
            current_ned_mps: [0.0; 3],
        }
    }
}

impl EnvironmentConfig {
    pub fn to_environment(&self) -> Environment {
        Environment {
            seafloor: self.seafloor.clone(),
            obstacles: self.obstacles.clone(),
            current_ned_mps: self.current_ned_mps,
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub sim: RunConfig,
    pub initial: InitialConfig,
    pub environment: EnvironmentConfig,
    pub imu: ImuConfig,
    pub dvl: DvlConfig,
    pub gps: GpsConfig,
    pub depth: DepthConfig,
    pub sonar: SonarConfig,
    pub rudder: RudderConfig,
    pub thruster: ThrusterConfig,
    #[serde(rename = "mass-shifter")]
    pub mass_shifter: MassShifterConfig,
    /// `[sonar-vertical]`: the second Ping360, its head rolled 90° to scan the vertical plane
    /// ahead (device id 3, `mount_roll_deg = 90`, 5 cm behind the first).
    #[serde(
        rename = "sonar-vertical",
        default = "SonarConfig::vertical",
        deserialize_with = "crate::emulators::sonar::deserialize_vertical"
    )]
    pub sonar_vertical: SonarConfig,
    /// `[hull]`: the hull monitor, the battery and the hull's air.
    pub hull: crate::emulators::hull::HullConfig,
    /// `[[faults]]`: faults applied at given simulated times.
    pub faults: Vec<ScheduledFault>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            sim: Default::default(),
            initial: Default::default(),
            environment: Default::default(),
            imu: Default::default(),
            dvl: Default::default(),
            gps: Default::default(),
            depth: Default::default(),
            sonar: Default::default(),
            rudder: Default::default(),
            thruster: Default::default(),
            mass_shifter: Default::default(),
            sonar_vertical: SonarConfig::vertical(),
            hull: Default::default(),
            faults: Default::default(),
        }
    }
}

/// A configuration that could not be read or is not valid.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}{}: {}{message}", line.map(|l| format!(":{l}")).unwrap_or_default(), where_(section, field))]
    Invalid {
        file: String,
        line: Option<usize>,
        /// The section, e.g. `dvl`, `imu.spec`, `faults[2]`; empty for the document.
        section: String,
        /// The field inside it.
        field: String,
        message: String,
    },
}

fn where_(section: &str, field: &str) -> String {
    match (section.is_empty(), field.is_empty()) {
        (true, true) => String::new(),
        (false, true) => format!("section [{section}]: "),
        (true, false) => format!("field `{field}`: "),
        (false, false) => format!("section [{section}], field `{field}`: "),
    }
}

/// Splits a serde path (`imu.spec.rate_hz`, `faults[1].kind`) into the section (the tables
/// down to the last one) and the field.
fn split_path(path: &str) -> (String, String) {
    let path = path.trim_start_matches('.');
    if path.is_empty() || path == "?" {
        return (String::new(), String::new());
    }
    match path.rfind('.') {
        Some(dot) => (path[..dot].to_owned(), path[dot + 1..].to_owned()),
        None => (String::new(), path.to_owned()),
    }
}

impl SimConfig {
    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &file)
    }

    /// Parses and validates a document; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let config: SimConfig = auv_runtime::config::parse_toml(text).map_err(|e| {
            let (section, field) = split_path(&e.path_text);
            ConfigError::Invalid {
                file: file.to_owned(),
                line: e.line,
                section,
                field,
                message: e.message,
            }
        })?;
        if let Some(path) = auv_runtime::config::first_non_finite(text) {
            let (section, field) = split_path(&path);
            return Err(ConfigError::Invalid {
                file: file.to_owned(),
                line: None,
                section,
                field,
                message: "must be finite".to_owned(),
            });
        }
        config
            .validate()
            .map_err(|(section, field, message)| ConfigError::Invalid {
                file: file.to_owned(),
                line: None,
                section,
                field,
                message,
            })?;
        Ok(config)
    }

    /// Checks the values serde cannot: `(section, field, reason)` of the first bad one.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let bad = |section: &str, field: &str, reason: &str| {
            Err((section.to_owned(), field.to_owned(), reason.to_owned()))
        };
        let positive = |section: &str, field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                bad(section, field, "must be a positive number")
            }
        };
        let non_negative = |section: &str, field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                bad(section, field, "must be a number ≥ 0")
            }
        };
        let s = &self.sim;
        if let Some(rate) = s.plant_rate_hz {
            let range = crate::plant::PLANT_RATE_HZ;
            if !range.contains(&rate) {
                return bad(
                    "sim",
                    "plant_rate_hz",
                    &format!("must be in [{}, {}] Hz", range.start(), range.end()),
                );
            }
        }
        positive("sim", "truth_rate_hz", s.truth_rate_hz)?;
        if s.truth_rate_hz > 1000.0 {
            return bad("sim", "truth_rate_hz", "must be at most 1000 Hz");
        }
        positive("sim", "max_catch_up_ms", s.max_catch_up_ms)?;
        if s.max_catch_up_ms > 10_000.0 {
            return bad("sim", "max_catch_up_ms", "must be at most 10000 ms");
        }
        if let Err((field, reason)) = self.hull.validate() {
            return bad("hull", field, reason);
        }
        let i = &self.initial;
        for (field, v) in [
            ("position_ne_m", i.position_ne_m[0]),
            ("position_ne_m", i.position_ne_m[1]),
            ("heading_deg", i.heading_deg),
            ("pitch_deg", i.pitch_deg),
            ("roll_deg", i.roll_deg),
        ] {
            if !v.is_finite() {
                return bad("initial", field, "must be finite");
            }
        }
        if let Some(depth) = i.depth_m {
            non_negative("initial", "depth_m", depth)?;
        }
        if let Err(e) = self.environment.to_environment().validate() {
            let (field, reason) = match e {
                crate::plant::EnvironmentError::Invalid { field, reason } => (field, reason),
                crate::plant::EnvironmentError::Parse { field, message } => (field, message),
            };
            let (sub, field) = split_path(&field);
            let section = if sub.is_empty() {
                "environment".to_owned()
            } else {
                format!("environment.{sub}")
            };
            return Err((section, field, reason));
        }
        let imu = &self.imu;
        positive("imu.spec", "rate_hz", imu.spec.rate_hz)?;
        positive("imu", "max_output_hz", imu.max_output_hz)?;
        positive(
            "imu",
            "orientation_error_tau_s",
            imu.orientation_error_tau_s,
        )?;
        for v in imu.orientation_error_deg {
            non_negative("imu", "orientation_error_deg", v)?;
        }
        non_negative("imu.spec", "gyro_noise_dps", imu.spec.gyro_noise_dps)?;
        non_negative("imu.spec", "accel_noise_mg", imu.spec.accel_noise_mg)?;
        non_negative("imu.spec", "mag_noise_mgauss", imu.spec.mag_noise_mgauss)?;
        non_negative(
            "imu.spec",
            "gyro_bias_walk_dps_per_sqrt_s",
            imu.spec.gyro_bias_walk_dps_per_sqrt_s,
        )?;
        if !(imu.spec.magnetic_field_ned_ut.iter().all(|v| v.is_finite())
            && imu.spec.magnetic_field_ned_ut.iter().any(|v| *v != 0.0))
        {
            return bad(
                "imu.spec",
                "magnetic_field_ned_ut",
                "must be finite and not zero",
            );
        }
        if imu.product_code.len() > 64 {
            return bad("imu", "product_code", "at most 64 characters");
        }
        let dvl = &self.dvl.spec;
        positive("dvl.spec", "rate_hz", dvl.rate_hz)?;
        non_negative("dvl.spec", "scale_noise", dvl.scale_noise)?;
        non_negative("dvl.spec", "offset_noise_mps", dvl.offset_noise_mps)?;
        non_negative("dvl.spec", "min_altitude_m", dvl.min_altitude_m)?;
        positive("dvl.spec", "max_altitude_m", dvl.max_altitude_m)?;
        positive("dvl.spec", "sound_speed_mps", dvl.sound_speed_mps)?;
        if !(0.0..90.0).contains(&dvl.beam_angle_deg) {
            return bad("dvl.spec", "beam_angle_deg", "must be in [0, 90)");
        }
        let gps = &self.gps;
        if !(gps.talker.len() == 2 && gps.talker.bytes().all(|b| b.is_ascii_uppercase())) {
            return bad(
                "gps",
                "talker",
                "must be two upper-case letters (GP, GN, ...)",
            );
        }
        positive("gps.spec", "rate_hz", gps.spec.rate_hz)?;
        if !(-90.0..=90.0).contains(&gps.spec.origin_latitude_deg) {
            return bad("gps.spec", "origin_latitude_deg", "must be in [-90, 90]");
        }
        if !(-180.0..=180.0).contains(&gps.spec.origin_longitude_deg) {
            return bad("gps.spec", "origin_longitude_deg", "must be in [-180, 180]");
        }
        let date = gps.spec.date_ddmmyy;
        if !((1..=31).contains(&(date / 10_000)) && (1..=12).contains(&(date / 100 % 100))) {
            return bad("gps.spec", "date_ddmmyy", "must be a date ddmmyy");
        }
        if !(0.0..86_400.0).contains(&gps.spec.start_time_of_day_s) {
            return bad("gps.spec", "start_time_of_day_s", "must be in [0, 86400)");
        }
        let depth = &self.depth;
        if !(1..=249).contains(&depth.address) {
            return bad(
                "depth",
                "address",
                "must be 1..=249 (250 is the transparent address)",
            );
        }
        positive("depth.spec", "full_scale_bar", depth.spec.full_scale_bar)?;
        positive(
            "depth.spec",
            "water_density_kgpm3",
            depth.spec.water_density_kgpm3,
        )?;
        for (section, sonar) in [
            ("sonar.spec", &self.sonar.spec),
            ("sonar-vertical.spec", &self.sonar_vertical.spec),
        ] {
            if !(sonar.horizontal_fov_deg > 0.0 && sonar.horizontal_fov_deg <= 360.0) {
                return bad(section, "horizontal_fov_deg", "must be in (0, 360]");
            }
            if !(sonar.vertical_fov_deg >= 0.0 && sonar.vertical_fov_deg < 180.0) {
                return bad(section, "vertical_fov_deg", "must be in [0, 180)");
            }
            if !(sonar.mount_roll_deg.is_finite() && sonar.mount_roll_deg.abs() <= 180.0) {
                return bad(section, "mount_roll_deg", "must be in [-180, 180]");
            }
            positive(section, "max_range_m", sonar.max_range_m)?;
            positive(section, "speed_of_sound_mps", sonar.speed_of_sound_mps)?;
            if !(1..=200).contains(&sonar.rays_vertical) {
                return bad(section, "rays_vertical", "must be in 1..=200");
            }
            if !(1..=20).contains(&sonar.rays_horizontal) {
                return bad(section, "rays_horizontal", "must be in 1..=20");
            }
        }
        if self.rudder.id > 253 {
            return bad("rudder", "id", "must be 0..=253");
        }
        if !(self.rudder.linkage_ratio.is_finite() && self.rudder.linkage_ratio != 0.0) {
            return bad("rudder", "linkage_ratio", "must be finite and not zero");
        }
        positive("thruster", "watchdog_ms", self.thruster.watchdog_ms)?;
        positive(
            "thruster",
            "rpm_at_max_thrust",
            self.thruster.rpm_at_max_thrust,
        )?;
        positive("mass-shifter", "watchdog_ms", self.mass_shifter.watchdog_ms)?;
        non_negative(
            "mass-shifter",
            "homing_force_n",
            self.mass_shifter.homing_force_n,
        )?;
        for (k, fault) in self.faults.iter().enumerate() {
            let section = format!("faults[{k}]");
            if let Err(message) = fault.to_message() {
                let (field, reason) = message
                    .strip_prefix("field `")
                    .and_then(|rest| rest.split_once("`: "))
                    .map_or(("", message.as_str()), |(f, r)| (f, r));
                return bad(&section, field, reason);
            }
            non_negative(&section, "at_s", fault.at_s)?;
            if !fault.duration_s.is_finite() {
                return bad(&section, "duration_s", "must be finite");
            }
            if !fault.value.is_finite() {
                return bad(&section, "value", "must be finite");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_document_is_the_defaults() {
        assert_eq!(
            SimConfig::from_toml_str("", "x.toml").unwrap(),
            SimConfig::default()
        );
    }

    #[test]
    fn a_bad_hull_setting_is_refused_by_name() {
        for (text, field) in [
            ("[hull]\nhotel_current_a = -1.0\n", "hotel_current_a"),
            ("[hull]\ninitial_charge = 1.5\n", "initial_charge"),
            ("[hull]\nvoltage_curve_v = [16.8]\n", "voltage_curve_v"),
            (
                "[hull]\ndetector_thresholds_ml = []\n",
                "detector_thresholds_ml",
            ),
        ] {
            let e = SimConfig::from_toml_str(text, "sim.toml")
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with(&format!("sim.toml: section [hull], field `{field}`: ")),
                "{e}"
            );
        }
    }

    #[test]
    fn the_shipped_config_parses() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/simulator.toml");
        SimConfig::load(Path::new(path)).unwrap();
    }

    #[test]
    fn errors_name_the_file_the_section_and_the_field() {
        let e = SimConfig::from_toml_str("[dvl]\nprotocol = \"pd9\"\n", "sim.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("sim.toml:2: section [dvl], field `protocol`: "),
            "{e}"
        );
        let e = SimConfig::from_toml_str("[imu.spec]\nrate_hz = -1.0\n", "sim.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "sim.toml: section [imu.spec], field `rate_hz`: must be a positive number"
        );
        let e = SimConfig::from_toml_str("[gps]\ntalkr = \"GN\"\n", "sim.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("section [gps]") && e.contains("talkr"), "{e}");
        let text = "[[faults]]\ndevice = \"imu\"\nkind = \"melt\"\nat_s = 1.0\n";
        let e = SimConfig::from_toml_str(text, "sim.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "sim.toml: section [faults[0]], field `kind`: no fault kind `melt`"
        );
        let text = "[environment.seafloor]\nkind = \"flat\"\ndepth_m = -3.0\n";
        let e = SimConfig::from_toml_str(text, "sim.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("sim.toml: section [environment"), "{e}");
        let e = SimConfig::from_toml_str("[sim]\nseed = \"x\"\n", "sim.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("sim.toml:2: section [sim], field `seed`"),
            "{e}"
        );
    }
}
