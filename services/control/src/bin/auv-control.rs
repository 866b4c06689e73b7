//! `auv-control`: guidance and control on the bus ([`auv_control::stage`]).

use auv_control::stage::ControlStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<ControlStage>().map_err(anyhow::Error::from_boxed)
}
