//! `auv-hull`: the hull monitor driver (leaks, hull air, battery on auvbus). See docs/drivers.md.

use auv_sensors::app;
use auv_sensors::hull::HullDriver;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    Ok(app::main::<HullDriver>()?)
}
