//! `auv-sonar-vertical`: the driver of the second Ping360, its head scanning the vehicle's
//! vertical plane ahead (`[sonar-vertical]` of the drivers' config, `sensor/sonar-vertical`).
//! See docs/drivers.md.

use auv_sensors::app;
use auv_sensors::sonar::VerticalSonarDriver;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    Ok(app::main::<VerticalSonarDriver>()?)
}
