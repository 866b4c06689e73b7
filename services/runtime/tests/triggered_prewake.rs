//! A data-triggered loop given `--prewake-us` wakes ahead of each sample due at a steady rate,
//! finds nothing, sleeps again, and still takes every sample once, on time, as without it.

use auv_runtime::{CommonArgs, Input, Service};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Tick, source};
use std::time::Duration;

/// Ticks the producer sends, one every [`PERIOD_NS`].
const TICKS: u64 = 40;
const PERIOD_NS: u64 = 10_000_000;

#[test]
fn a_prewoken_loop_wakes_ahead_of_steady_input_and_takes_every_sample() {
    let domain_name = format!("prewake{}", std::process::id());
    let mut args = CommonArgs::for_domain("prewake-triggered", &domain_name);
    // 2 ms ahead of a 10 ms period: an early wake that comes late on a loaded machine still
    // comes before the sample.
    args.prewake_us = Some(2000);
    let mut service = Service::start("prewake-triggered", &args).unwrap();
    let input = service.bus().subscriber(TICK).unwrap();

    let producer = {
        let domain = auv_runtime::Domain::new(&domain_name).unwrap();
        std::thread::spawn(move || {
            let bus = auv_runtime::Bus::open(&domain, "prewake-producer").unwrap();
            let mut ticks = bus.publisher(TICK).unwrap();
            // Until the loop has subscribed: its subscriber exists before the loop starts, so
            // a short pause is enough; the first tick connects it.
            std::thread::sleep(Duration::from_millis(200));
            let mut next = auv_runtime::monotonic_ns();
            for counter in 1..=TICKS {
                auv_runtime::clock::sleep_until_ns(next);
                ticks
                    .publish(&Tick {
                        header: Header::stamped(auv_runtime::monotonic_ns(), source::FIXTURE),
                        counter,
                        publisher: Name16::new("prewake-test"),
                    })
                    .unwrap();
                next += PERIOD_NS;
            }
            // Kept alive until the loop has stopped on its quiet deadline.
            std::thread::sleep(Duration::from_millis(500));
        })
    };

    // 200 ms: a tick on a loaded machine is not late; the loop stops at the first time-out
    // after the ticks (or after 5 s of none).
    let deadline_ns = 200_000_000;
    let (mut counters, mut timeouts) = (Vec::new(), 0u32);
    service
        .run_triggered(
            &input,
            deadline_ns,
            |cycle, input: Input<'_, Tick>| match input {
                Input::Sample(tick) => counters.push(tick.counter),
                Input::Timeout { .. } => {
                    timeouts += 1;
                    if !counters.is_empty() || timeouts > 25 {
                        cycle.status.stop();
                    }
                }
            },
        )
        .unwrap();
    producer.join().unwrap();
    let prewakes_id = service.counter("prewakes");
    let prewakes = service.status().get(prewakes_id);
    let misses = service.stats().deadline_misses();
    println!(
        "{} samples, {prewakes} early wakes, {misses} deadline misses",
        counters.len()
    );
    // Every tick once, in order: the early wakes lose and repeat nothing.
    assert_eq!(counters, (1..=TICKS).collect::<Vec<_>>());
    // One early wake before each tick from the third on (the first two give the rate), and
    // one before a 41st that never comes: 39. A loaded machine may run a few of them too late
    // to find the queue empty.
    assert!(
        (20..TICKS).contains(&prewakes),
        "{prewakes} early wakes for {TICKS} samples"
    );
    // The only miss is the quiet deadline that ended the loop.
    assert!(misses <= 2, "{misses} misses");
}
