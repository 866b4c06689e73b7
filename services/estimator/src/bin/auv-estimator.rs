//! `auv-estimator`: the navigation filter on the bus ([`auv_estimator::stage`]).

use auv_estimator::stage::EstimatorStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<EstimatorStage>().map_err(anyhow::Error::from_boxed)
}
