//! `auv-sonar`: the sonar driver (Ping360 scanning sonar). See docs/drivers.md.

use auv_sensors::app::{self, DriverArgs};
use auv_sensors::sonar::SonarDriver;

fn main() -> anyhow::Result<()> {
    let args = DriverArgs::parse_for(
        "auv-sonar",
        "sonar driver: Ping360 scanning sonar on a serial port, samples on the bus",
    );
    app::main::<SonarDriver>(args)?;
    Ok(())
}
