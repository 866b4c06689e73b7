//! `auv-telemetry`: the vehicle's MAVLink 2 ground link over UDP and the RF modem
//! ([`auv_telemetry::stage`], docs/telemetry.md).

use auv_telemetry::stage::GroundLinkStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<GroundLinkStage>().map_err(anyhow::Error::from_boxed)
}
