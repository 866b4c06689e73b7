//! A counting global allocator for the service binaries. A binary that installs it
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;
//! ```
//!
//! reports its heap allocations so far (every thread) as the `heap_allocs` counter of its
//! health, so a benchmark (`auv-bench e2e`) can tell allocations per loop cycle in steady
//! state. The cost is one relaxed atomic increment per allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

/// The system allocator, counting allocations and reallocations.
pub struct CountingAllocator;

// SAFETY: forwards every call to the system allocator unchanged; counting touches only a
// static atomic.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations so far in this process; `None` when the counting allocator is not installed
/// (nothing has been counted: a process allocates before `main`).
pub fn allocations() -> Option<u64> {
    let n = ALLOCATIONS.load(Ordering::Relaxed);
    (n > 0).then_some(n)
}
