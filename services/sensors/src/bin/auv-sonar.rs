//! `auv-sonar`: the sonar driver (Ping360 scanning sonar). See docs/drivers.md.

use auv_sensors::app::{self, DriverArgs};
use auv_sensors::sonar::SonarDriver;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    let args = DriverArgs::parse_for(
        "auv-sonar",
        "sonar driver: Ping360 scanning sonar on a serial port, samples on the bus",
    );
    app::main::<SonarDriver>(args)?;
    Ok(())
}
