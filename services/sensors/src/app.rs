//! What every driver binary does: parse the command line, load its config section, start the
//! service and run the driver loop. The binaries are one call to [`main`].

use crate::config::{self, ConfigError, Validate};
use crate::driver::{self, Device, HealthLimits};
use crate::serial::PortSettings;
use auv_runtime::{Bus, BusError, CommonArgs, RuntimeError, Service};
use clap::{CommandFactory, FromArgMatches};
use ipc_types::Topic;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use thiserror::Error;
use tracing::info;

/// The config file used when `--config` is not given (relative to the working directory; used
/// only if it exists).
pub const DEFAULT_CONFIG: &str = "configs/drivers.toml";

/// The command line of every driver.
#[derive(Debug, Clone, clap::Parser)]
pub struct DriverArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// The serial port (overrides `serial.path` of the config section).
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// The line rate in bit/s (overrides `serial.baud`).
    #[arg(long, value_name = "N")]
    pub baud: Option<u32>,
    /// The driver config file (one section per driver). Default: configs/drivers.toml if it
    /// exists, else built-in defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl DriverArgs {
    /// Parses the process's command line for driver `D`.
    pub fn parse_for<D: Driver>() -> Self {
        let command = Self::command().name(D::NAME).about(D::ABOUT);
        let matches = command.get_matches();
        match Self::from_arg_matches(&matches) {
            Ok(args) => args,
            Err(e) => e.exit(),
        }
    }

    /// Arguments for tests: `--port PATH` in `domain`.
    pub fn for_port(port: &str, domain: &str) -> Self {
        Self {
            common: CommonArgs {
                domain: domain.to_owned(),
                ..CommonArgs::default()
            },
            port: Some(port.to_owned()),
            baud: None,
            config: None,
        }
    }
}

/// Why a driver could not run.
#[derive(Debug, Error)]
pub enum DriverError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Bus(#[from] auv_runtime::BusError),
}

/// What every driver's config section holds: its `[NAME.serial]` and `[NAME.health]` tables
/// (implemented by `driver::patched_tables!`).
pub trait DriverConfig {
    fn serial_mut(&mut self) -> &mut PortSettings;
    fn health(&self) -> &HealthLimits;
}

/// One driver: its name, config section, device and topic.
pub trait Driver {
    /// The binary's name (`auv-imu`), also the default service name.
    const NAME: &'static str;
    /// What `--help` says it is.
    const ABOUT: &'static str;
    /// Its section in the config file (`imu`).
    const SECTION: &'static str;
    /// The topic its samples go out on.
    const TOPIC: Topic<<Self::Device as Device>::Message>;
    /// The section's content.
    type Config: DriverConfig + DeserializeOwned + Default + Validate + Clone + core::fmt::Debug;
    type Device: Device;

    fn device(config: &Self::Config) -> Self::Device;

    /// The device of the process, which may subscribe to what it obeys on `bus`.
    fn device_on_bus(config: &Self::Config, _bus: &Bus) -> Result<Self::Device, BusError> {
        Ok(Self::device(config))
    }

    /// How often the loop wakes without input (polls, silence, reopening), ns.
    fn tick_ns(_config: &Self::Config) -> u64 {
        20_000_000
    }
}

/// The effective config: the file's section (or the defaults) with `--port` and `--baud`
/// applied, validated. Returns the file it came from too.
pub fn load_config<D: Driver>(args: &DriverArgs) -> Result<(PathBuf, D::Config), ConfigError> {
    let (file, must_exist) = match &args.config {
        Some(file) => (file.clone(), true),
        None => (PathBuf::from(DEFAULT_CONFIG), false),
    };
    let mut config: D::Config = config::load_section(&file, D::SECTION, must_exist)?;
    let serial = config.serial_mut();
    if let Some(port) = &args.port {
        serial.path = port.clone();
    }
    if let Some(baud) = args.baud {
        serial.baud = baud;
    }
    let error = |field: &str, message: String| ConfigError {
        file: file.clone(),
        line: None,
        section: Some(D::SECTION.to_owned()),
        field: Some(field.to_owned()),
        message,
    };
    if serial.path.is_empty() {
        return Err(error(
            "serial.path",
            format!(
                "no serial port given: use --port PATH, or set `path` in [{}.serial]",
                D::SECTION
            ),
        ));
    }
    let overridden = args.port.is_some() || args.baud.is_some();
    serial.validate(true).map_err(|e| {
        let from = if overridden {
            " (with --port/--baud applied)"
        } else {
            ""
        };
        error(
            &format!("serial.{}", e.field),
            format!("{}{from}", e.message),
        )
    })?;
    Ok((file, config))
}

/// Runs driver `D` as this process, from the command line, until SIGTERM/SIGINT. A failure
/// (its config, its port, its loop) is reported to the launcher before the process exits.
pub fn main<D: Driver>() -> Result<(), DriverError> {
    let args = DriverArgs::parse_for::<D>();
    Service::start(D::NAME, &args.common)?.run_main(|service| run::<D>(service, &args))
}

/// Runs driver `D` with `args` on `service`.
pub fn run<D: Driver>(service: &mut Service, args: &DriverArgs) -> Result<(), DriverError> {
    let (file, mut config) = load_config::<D>(args)?;
    let used = if Path::new(&file).exists() {
        file.display().to_string()
    } else {
        "built-in defaults".to_owned()
    };
    info!(config = %used, section = D::SECTION, settings = ?config, "configured");
    let port = config.serial_mut().clone();
    let limits = config.health().clone();
    let tick_ns = D::tick_ns(&config);
    let device = D::device_on_bus(&config, service.bus())?;
    driver::run(service, port, limits, D::TOPIC, device, tick_ns)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{depth, dvl, gps, hull, imu, sonar};

    fn shipped<D: Driver>() -> D::Config
    where
        D::Config: PartialEq,
    {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/drivers.toml");
        config::load_section(&file, D::SECTION, true).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn the_shipped_config_holds_exactly_the_defaults() {
        assert_eq!(shipped::<imu::ImuDriver>(), imu::ImuConfig::default());
        assert_eq!(shipped::<dvl::DvlDriver>(), dvl::DvlConfig::default());
        assert_eq!(shipped::<gps::GpsDriver>(), gps::GpsConfig::default());
        assert_eq!(
            shipped::<depth::DepthDriver>(),
            depth::DepthConfig::default()
        );
        assert_eq!(shipped::<hull::HullDriver>(), hull::HullConfig::default());
        assert_eq!(
            shipped::<sonar::SonarDriver>(),
            sonar::SonarConfig::default()
        );
        assert_eq!(
            shipped::<sonar::VerticalSonarDriver>(),
            sonar::VerticalSonarConfig::default()
        );
    }

    #[test]
    fn a_partial_table_keeps_the_drivers_own_defaults_for_the_rest() {
        let f = Path::new("drivers.toml");
        let c: depth::DepthConfig =
            config::parse_section(f, "[depth.serial]\npath = \"/dev/ttyS1\"\n", "depth").unwrap();
        assert_eq!(
            (c.serial.path.as_str(), c.serial.baud),
            ("/dev/ttyS1", 9600)
        );
        let c: imu::ImuConfig =
            config::parse_section(f, "[imu.health]\nmax_error_rate = 0.3\n", "imu").unwrap();
        assert_eq!(
            (
                c.health.silence_ms,
                c.health.stuck_limit,
                c.health.max_error_rate
            ),
            (200, 50, 0.3)
        );
        let e = config::parse_section::<imu::ImuConfig>(f, "[imu.serial]\nbuad = 9600\n", "imu")
            .unwrap_err();
        assert_eq!(
            (e.section.as_deref(), e.line),
            (Some("imu"), Some(2)),
            "{e}"
        );
        assert!(e.message.contains("unknown field `buad`"), "{e}");
        let e =
            config::parse_section::<imu::ImuConfig>(f, "[imu.health]\nsilence_ms = -1\n", "imu")
                .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("health.silence_ms"), "{e}");
    }

    #[test]
    fn port_and_baud_on_the_command_line_override_the_file() {
        let dir = std::env::temp_dir().join(format!("auv-sensors-app-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("drivers.toml");
        std::fs::write(&file, "[gps.serial]\npath = \"/dev/ttyS9\"\nbaud = 4800\n").unwrap();
        let mut args = DriverArgs::for_port("/dev/ttyUSB0", "t");
        args.config = Some(file.clone());
        args.baud = Some(115_200);
        let (_, c) = load_config::<gps::GpsDriver>(&args).unwrap();
        assert_eq!(
            (c.serial.path.as_str(), c.serial.baud),
            ("/dev/ttyUSB0", 115_200)
        );
        args.port = None;
        args.baud = None;
        let (_, c) = load_config::<gps::GpsDriver>(&args).unwrap();
        assert_eq!(
            (c.serial.path.as_str(), c.serial.baud),
            ("/dev/ttyS9", 4800)
        );
        args.baud = Some(0);
        let e = load_config::<gps::GpsDriver>(&args).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("serial.baud"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
