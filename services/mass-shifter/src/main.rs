//! `auv-mass-shifter`: the mass-shifter servo on the bus ([`auv_mass_shifter::stage`]).

use auv_mass_shifter::stage::MassShifterStage;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn main() -> anyhow::Result<()> {
    auv_runtime::host::main::<MassShifterStage>().map_err(anyhow::Error::from_boxed)
}
