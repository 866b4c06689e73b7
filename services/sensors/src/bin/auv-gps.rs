//! `auv-gps`: the GPS driver (NMEA 0183 GGA/RMC/VTG). See docs/drivers.md.

use auv_sensors::app;
use auv_sensors::gps::GpsDriver;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    Ok(app::main::<GpsDriver>()?)
}
