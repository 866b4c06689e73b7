//! Steady-state cycles of both loop kinds allocate nothing on the heap, publishing included,
//! shown with a counting global allocator.
//!
//! iceoryx2 0.10 keeps a reference-counted handle with every loaned sample; under its own
//! `ipc::Service` that is one `Rc::new` per publish. The bus runs on
//! `auv_runtime::bus_service::BusService`, whose handles come from a per-thread pool, so after
//! the first publishes nothing is allocated. Going back to `ipc::Service` fails every test here.
//!
use auv_runtime::{CommonArgs, Input, Publisher, Service};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Tick, source};
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

/// This thread's allocations so far (other tests' threads do not count).
fn allocations() -> u64 {
    auv_runtime::alloc::thread_allocations()
}

fn tick(publisher: &Publisher<Tick>, now_ns: u64) -> Tick {
    Tick {
        header: Header::stamped(now_ns, source::FIXTURE),
        counter: publisher.published() + 1,
        publisher: Name16::new("alloc-test"),
    }
}

/// Publishes 20 ticks to warm the pool up, then 200 more, and returns the allocations the 200
/// made.
fn allocations_of_200_publishes(publisher: &mut Publisher<Tick>) -> u64 {
    for _ in 0..20 {
        publisher.publish(&tick(publisher, 1)).unwrap();
    }
    let before = allocations();
    for _ in 0..200 {
        publisher.publish(&tick(publisher, 1)).unwrap();
    }
    allocations() - before
}

#[test]
fn a_publish_after_the_first_allocates_nothing() {
    let args = CommonArgs::for_domain("alloc-publish", &domain("publish"));
    let service = Service::start("alloc-publish", &args).unwrap();
    let mut ticks = service.bus().publisher(TICK).unwrap();
    assert_eq!(allocations_of_200_publishes(&mut ticks), 0);
}

struct Window {
    allocations: u64,
    publishes: u64,
}

fn domain(tag: &str) -> String {
    format!("alloc{}-{tag}", std::process::id())
}

#[test]
fn a_periodic_loop_allocates_nothing_per_cycle() {
    let args = CommonArgs::for_domain("alloc-periodic", &domain("periodic"));
    let mut service = Service::start("alloc-periodic", &args).unwrap();
    let mut ticks = service.bus().publisher(TICK).unwrap();
    allocations_of_200_publishes(&mut ticks);

    let (first, last) = (100u64, 600u64);
    let mut cycles = 0u64;
    let mut start = None;
    let mut end = None;
    service
        .run_periodic(1_000_000, 1_000_000, |cycle| {
            cycles += 1;
            let window = Window {
                allocations: allocations(),
                publishes: ticks.published() + cycle.status.health_reports(),
            };
            if cycles == first {
                start = Some(window);
            } else if cycles == last {
                end = Some(window);
                cycle.status.stop();
                return;
            }
            let message = tick(&ticks, cycle.now_ns);
            ticks.publish(&message).unwrap();
        })
        .unwrap();
    let (start, end) = (start.unwrap(), end.unwrap());
    let publishes = end.publishes - start.publishes;
    let allocated = end.allocations - start.allocations;
    println!(
        "periodic: {} cycles, {publishes} publishes, {allocated} allocations",
        last - first
    );
    assert!(publishes >= last - first, "every cycle published a tick");
    assert_eq!(allocated, 0);
}

#[test]
fn a_data_triggered_loop_allocates_nothing_per_cycle() {
    let domain_name = domain("triggered");
    let args = CommonArgs::for_domain("alloc-triggered", &domain_name);
    let mut service = Service::start("alloc-triggered", &args).unwrap();
    {
        // The health reports are this thread's only publishes: warm its pool up.
        let mut own = service.bus().publisher(TICK).unwrap();
        allocations_of_200_publishes(&mut own);
    }
    let input = service.bus().subscriber(TICK).unwrap();
    // Drop what the measurement published.
    while input.receive().unwrap().is_some() {}

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let producer = {
        let stop = stop.clone();
        let domain = auv_runtime::Domain::new(&domain_name).unwrap();
        std::thread::spawn(move || {
            let bus = auv_runtime::Bus::open(&domain, "alloc-producer").unwrap();
            let mut ticks = bus.publisher(TICK).unwrap();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let message = tick(&ticks, auv_runtime::monotonic_ns());
                ticks.publish(&message).unwrap();
                std::thread::sleep(Duration::from_micros(500));
            }
        })
    };

    let (first, last) = (100u64, 600u64);
    let mut samples = 0u64;
    let mut start = None;
    let mut end = None;
    service
        .run_triggered(&input, 1_000_000_000, |cycle, input| {
            if let Input::Sample(tick) = input {
                std::hint::black_box(tick.counter);
                samples += 1;
                let window = Window {
                    allocations: allocations(),
                    publishes: cycle.status.health_reports(),
                };
                if samples == first {
                    start = Some(window);
                } else if samples == last {
                    end = Some(window);
                    cycle.status.stop();
                }
            }
        })
        .unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    producer.join().unwrap();
    let (start, end) = (start.unwrap(), end.unwrap());
    let publishes = end.publishes - start.publishes;
    let allocated = end.allocations - start.allocations;
    println!(
        "triggered: {} samples, {publishes} health publishes, {allocated} allocations",
        last - first
    );
    assert!(publishes >= 1, "the window held a health report");
    assert_eq!(allocated, 0);
}

#[test]
fn the_counting_allocator_sees_this_threads_allocations() {
    let before = allocations();
    let boxed = std::hint::black_box(Box::new([0u8; 64]));
    assert_eq!(allocations(), before + 1, "{}", boxed.len());
}
