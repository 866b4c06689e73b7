//! `auv-dvl`: the DVL driver (Teledyne PD0 or Water Linked A50). See docs/drivers.md.

use auv_sensors::app::{self, DriverArgs};
use auv_sensors::dvl::DvlDriver;

fn main() -> anyhow::Result<()> {
    let args = DriverArgs::parse_for(
        "auv-dvl",
        "DVL driver: Teledyne PD0 or Water Linked A50 on a serial port, samples on the bus",
    );
    app::main::<DvlDriver>(args)?;
    Ok(())
}
