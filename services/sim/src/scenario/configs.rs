//! The stack's config files as the processes read them, so a scenario flies what `auv run`
//! flies: `control.toml` (`auv-control`), `mass-shifter.toml` (`auv-mass-shifter`'s
//! `[servo]`), `estimator.toml` (`auv-estimator`), `vehicle.toml` and `simulator.toml`
//! (`auv-sim`), and the default mission `missions/default.toml` (`auv run`). A file that is not
//! there gives the defaults, as it does for the processes.

use super::ScenarioError;
use crate::SimConfig;
use crate::plant::VehicleParams;
use auv_control::file::ControlFile;
use auv_control::{Mission, SpeedRef, VerticalRef, Waypoint};
use auv_mass_shifter::law::MassShifterConfig;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `auv-mass-shifter`'s file: only `[servo]` matters here (the port and time-outs are the
/// process's).
#[derive(Debug, Clone, Default, Deserialize)]
struct MassShifterFile {
    #[serde(default)]
    servo: MassShifterConfig,
}

/// A mission file as `auv run` reads it (one definition: `ipc_types::mission_file`).
pub use ipc_types::mission_file::{MissionFile, WaypointFile as MissionWaypoint};

/// The autopilot's mission from a mission file, as `auv run` sends it and `auv-control` maps
/// it (`auv_control::bus::mission_from_bus`): depth or altitude, fixed speed or timed leg.
pub fn mission_from_file(file: &MissionFile) -> Result<Mission, ScenarioError> {
    let waypoints: Vec<Waypoint> = file
        .waypoints
        .iter()
        .map(|w| Waypoint {
            north_m: w.north_m,
            east_m: w.east_m,
            vertical: match (w.depth_m, w.altitude_m) {
                (None, Some(a)) => VerticalRef::Altitude(a),
                (d, _) => VerticalRef::Depth(d.unwrap_or(0.0)),
            },
            speed: match w.segment_time_s {
                Some(t) if t > 0.0 => SpeedRef::Timed(t),
                _ => SpeedRef::Fixed(w.speed_mps.unwrap_or(file.speed_mps)),
            },
            acceptance_radius_m: w.acceptance_radius_m.unwrap_or(file.acceptance_radius_m),
        })
        .collect();
    Mission::new(&waypoints).map_err(|e| ScenarioError::Setup(format!("mission: {e}")))
}

/// Everything the processes would read.
#[derive(Debug, Clone)]
pub struct Configs {
    pub control: ControlFile,
    pub actuators: auv_actuators::ActuatorsConfig,
    pub servo: MassShifterConfig,
    pub estimator: auv_estimator::Config,
    pub vehicle: VehicleParams,
    pub simulator: SimConfig,
    pub default_mission: MissionFile,
    /// Which files were read (for the report).
    pub sources: Vec<String>,
}

impl Configs {
    /// The defaults of every library (no file read), with the built-in copy of the default
    /// mission.
    pub fn defaults() -> Self {
        Self {
            control: ControlFile::default(),
            actuators: auv_actuators::ActuatorsConfig::default(),
            servo: MassShifterConfig::default(),
            estimator: auv_estimator::Config::default(),
            vehicle: VehicleParams::default(),
            simulator: SimConfig::default(),
            default_mission: toml::from_str(include_str!("../../../../missions/default.toml"))
                .expect("the built-in default mission parses"),
            sources: vec!["(defaults)".to_owned()],
        }
    }

    /// The files of the stack in `configs_dir` (`control.toml`, `actuators.toml`, `mass-shifter.toml`,
    /// `estimator.toml`, `vehicle.toml`, `simulator.toml`) and `missions_dir/default.toml`.
    pub fn load(configs_dir: &Path, missions_dir: &Path) -> Result<Self, ScenarioError> {
        let mut c = Self::defaults();
        c.sources.clear();
        let read = |path: PathBuf| -> Result<Option<(PathBuf, String)>, ScenarioError> {
            match std::fs::read_to_string(&path) {
                Ok(text) => Ok(Some((path, text))),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(e) => Err(ScenarioError::Setup(format!(
                    "cannot read {}: {e}",
                    path.display()
                ))),
            }
        };
        let bad = |path: &Path, e: &dyn std::fmt::Display| {
            ScenarioError::Setup(format!("{}: {e}", path.display()))
        };
        if let Some((path, text)) = read(configs_dir.join("control.toml"))? {
            c.control = ControlFile::parse(&text).map_err(|e| bad(&path, &e))?;
            c.sources.push(path.display().to_string());
        }
        if let Some((path, text)) = read(configs_dir.join("actuators.toml"))? {
            c.actuators =
                auv_actuators::ActuatorsConfig::parse(&text).map_err(|e| bad(&path, &e))?;
            c.sources.push(path.display().to_string());
        }
        if let Some((path, text)) = read(configs_dir.join("mass-shifter.toml"))? {
            let file: MassShifterFile = toml::from_str(&text).map_err(|e| bad(&path, &e))?;
            file.servo.validate().map_err(|e| bad(&path, &e))?;
            c.servo = file.servo;
            c.sources.push(path.display().to_string());
        }
        if let Some((path, text)) = read(configs_dir.join("estimator.toml"))? {
            c.estimator = auv_estimator::Config::parse(&text).map_err(|e| bad(&path, &e))?;
            c.sources.push(path.display().to_string());
        }
        let vehicle = configs_dir.join("vehicle.toml");
        if vehicle.exists() {
            c.vehicle = VehicleParams::load(&vehicle).map_err(|e| bad(&vehicle, &e))?;
            c.sources.push(vehicle.display().to_string());
        }
        let simulator = configs_dir.join("simulator.toml");
        if simulator.exists() {
            c.simulator = SimConfig::load(&simulator).map_err(|e| bad(&simulator, &e))?;
            c.sources.push(simulator.display().to_string());
        }
        if let Some((path, text)) = read(missions_dir.join("default.toml"))? {
            c.default_mission = toml::from_str(&text).map_err(|e| bad(&path, &e))?;
            c.sources.push(path.display().to_string());
        }
        Ok(c)
    }

    /// The workspace's own `configs/` and `missions/` (for tests).
    pub fn workspace() -> Result<Self, ScenarioError> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        Self::load(&root.join("configs"), &root.join("missions"))
    }
}
