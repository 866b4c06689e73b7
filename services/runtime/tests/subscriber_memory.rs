//! What one subscriber keeps on the heap: every subscriber preallocates a slot per connection it
//! may hold (iceoryx2), and a flight process locks all of it in memory (mlockall). With
//! iceoryx2's default expired-connection buffer (128 slots) one subscriber kept 521 784 bytes;
//! with the domain's configuration ([`auv_runtime::domain::EXPIRED_CONNECTION_BUFFER`], 8) it
//! keeps 80 184 (both measured by this test, debug build).

use auv_runtime::{CommonArgs, Service};
use ipc_types::topics::TICK;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    /// Bytes allocated and not yet freed by this thread.
    static LIVE_BYTES: Cell<i64> = const { Cell::new(0) };
}

fn add(bytes: usize) {
    let _ = LIVE_BYTES.try_with(|n| n.set(n.get() + bytes as i64));
}

fn remove(bytes: usize) {
    let _ = LIVE_BYTES.try_with(|n| n.set(n.get() - bytes as i64));
}

struct LiveBytesAllocator;

// SAFETY: forwards to the system allocator; counting touches only a const thread-local.
unsafe impl GlobalAlloc for LiveBytesAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        add(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        add(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        add(new_size);
        remove(layout.size());
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        remove(layout.size());
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: LiveBytesAllocator = LiveBytesAllocator;

fn live_bytes() -> i64 {
    LIVE_BYTES.with(Cell::get)
}

#[test]
fn a_subscriber_keeps_tens_of_kib_not_hundreds() {
    let domain = format!("submem{}", std::process::id());
    let args = CommonArgs::for_domain("submem", &domain);
    let service = Service::start("submem", &args).unwrap();
    // The publisher creates the topic's service, so what follows is the subscriber's own cost.
    let _publisher = service.bus().publisher(TICK).unwrap();
    let before = live_bytes();
    let subscriber = service.bus().subscriber(TICK).unwrap();
    let kept = live_bytes() - before;
    println!("one subscriber keeps {kept} bytes");
    assert!(
        kept < 160 * 1024,
        "one subscriber keeps {kept} bytes (with iceoryx2's default buffer: about 520 000)"
    );
    drop(subscriber);
}
