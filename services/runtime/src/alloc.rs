//! A counting global allocator for the service binaries. A binary that installs it
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;
//! ```
//!
//! reports its heap allocations so far (every thread) as the `heap_allocs` counter of its
//! health, so a benchmark (`auv-bench e2e`) can tell allocations per loop cycle in steady
//! state. The cost is one relaxed atomic increment and two thread-local additions per
//! allocation.
//!
//! Tests install the same allocator and read their own thread's figures
//! ([`thread_allocations`], [`thread_live_bytes`]), which other tests running beside them in
//! the same binary do not change.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static THREAD_LIVE_BYTES: Cell<i64> = const { Cell::new(0) };
}

/// Counts one allocation of `bytes` (and `freed` bytes given back) in the global and the
/// thread's figures. `try_with`: a thread being torn down has no thread-locals left.
fn count(bytes: usize, freed: usize) {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    let _ = THREAD_ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    let _ = THREAD_LIVE_BYTES.try_with(|n| n.set(n.get() + bytes as i64 - freed as i64));
}

/// The system allocator, counting allocations and reallocations.
pub struct CountingAllocator;

// SAFETY: forwards every call to the system allocator unchanged; counting touches only a
// static atomic.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size(), 0);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size(), 0);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size, layout.size());
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let _ = THREAD_LIVE_BYTES.try_with(|n| n.set(n.get() - layout.size() as i64));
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

/// Allocations and reallocations made by the calling thread so far (0 when the counting
/// allocator is not installed).
pub fn thread_allocations() -> u64 {
    THREAD_ALLOCATIONS.with(Cell::get)
}

/// Bytes the calling thread allocated and did not free so far (memory it freed that another
/// thread allocated counts against it).
pub fn thread_live_bytes() -> i64 {
    THREAD_LIVE_BYTES.with(Cell::get)
}
