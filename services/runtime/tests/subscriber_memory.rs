//! What one subscriber keeps on the heap: every subscriber preallocates a slot per connection it
//! may hold (iceoryx2), and a flight process locks all of it in memory (mlockall). With
//! iceoryx2's default expired-connection buffer (128 slots) one subscriber kept 521 784 bytes;
//! with the domain's configuration ([`auv_runtime::domain::EXPIRED_CONNECTION_BUFFER`], 8) it
//! keeps 80 184 (both measured by this test, debug build).

use auv_runtime::{CommonArgs, Service};
use ipc_types::topics::TICK;

#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

/// Bytes this thread holds on the heap.
fn live_bytes() -> i64 {
    auv_runtime::alloc::thread_live_bytes()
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
