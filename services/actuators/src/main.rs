//! `auv-actuators`: the rudder and thruster links on the bus ([`auv_actuators::stage`]).

use auv_actuators::stage::ActuatorsStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<ActuatorsStage>().map_err(anyhow::Error::from_boxed)
}
