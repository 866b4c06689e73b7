//! `auv-depth`: the depth driver (Keller bus pressure transmitter). See docs/drivers.md.

use auv_sensors::app;
use auv_sensors::depth::DepthDriver;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    Ok(app::main::<DepthDriver>()?)
}
