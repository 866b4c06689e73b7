//! `auv-imu`: the IMU driver (Xsens MTi (MTData2)). See docs/drivers.md.

use auv_sensors::app::{self, DriverArgs};
use auv_sensors::imu::ImuDriver;

fn main() -> anyhow::Result<()> {
    let args = DriverArgs::parse_for(
        "auv-imu",
        "IMU driver: Xsens MTi (MTData2) on a serial port, samples on the bus",
    );
    app::main::<ImuDriver>(args)?;
    Ok(())
}
