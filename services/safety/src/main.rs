//! `auv-safety`: the failsafe supervisor on the bus ([`auv_safety::stage`]).

use auv_safety::stage::SafetyStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<SafetyStage>().map_err(anyhow::Error::from_boxed)
}
