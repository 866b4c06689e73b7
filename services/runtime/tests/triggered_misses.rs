//! A data-triggered loop counts a quiet deadline as a miss only once its input has started:
//! before the first sample its publisher is not up yet (the launcher starts a service before
//! the ones that feed it), and those time-outs are not the loop's misses.

use auv_runtime::{CommonArgs, Input, Service};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Tick, source};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

#[test]
fn quiet_deadlines_before_the_first_sample_are_not_misses_and_after_it_they_are() {
    let domain_name = format!("misses{}", std::process::id());
    let args = CommonArgs::for_domain("misses-triggered", &domain_name);
    let mut service = Service::start("misses-triggered", &args).unwrap();
    let input = service.bus().subscriber(TICK).unwrap();

    // The producer waits until the loop has timed out 4 times with no input, then publishes a
    // tick every millisecond until the loop has taken 10 (or 5 s have passed), and stops.
    let timeouts_before_input = Arc::new(AtomicU32::new(0));
    let samples_taken = Arc::new(AtomicU32::new(0));
    let producer = {
        let (seen, taken) = (timeouts_before_input.clone(), samples_taken.clone());
        let domain = auv_runtime::Domain::new(&domain_name).unwrap();
        std::thread::spawn(move || {
            while seen.load(Ordering::Relaxed) < 4 {
                std::thread::sleep(Duration::from_millis(5));
            }
            let bus = auv_runtime::Bus::open(&domain, "misses-producer").unwrap();
            let mut ticks = bus.publisher(TICK).unwrap();
            let give_up = auv_runtime::monotonic_ns() + 5_000_000_000;
            let mut counter = 0;
            while taken.load(Ordering::Relaxed) < 10 && auv_runtime::monotonic_ns() < give_up {
                counter += 1;
                ticks
                    .publish(&Tick {
                        header: Header::stamped(auv_runtime::monotonic_ns(), source::FIXTURE),
                        counter,
                        publisher: Name16::new("misses-test"),
                    })
                    .unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
            // Kept alive until the loop has timed out after the ticks.
            std::thread::sleep(Duration::from_millis(500));
        })
    };

    // 50 ms: long enough that a tick on a loaded machine is not late.
    let deadline_ns = 50_000_000;
    let (mut samples, mut timeouts_after_input) = (0u32, 0u32);
    service
        .run_triggered(
            &input,
            deadline_ns,
            |cycle, input: Input<'_, Tick>| match input {
                Input::Sample(_) => {
                    samples += 1;
                    samples_taken.store(samples, Ordering::Relaxed);
                }
                _ if samples == 0 => {
                    // No tick in 5 s after the producer started: stop, and fail below.
                    if timeouts_before_input.fetch_add(1, Ordering::Relaxed) > 200 {
                        cycle.status.stop();
                    }
                }
                _ => {
                    timeouts_after_input += 1;
                    if timeouts_after_input == 3 {
                        cycle.status.stop();
                    }
                }
            },
        )
        .unwrap();
    producer.join().unwrap();
    let before = timeouts_before_input.load(Ordering::Relaxed);
    let misses = service.stats().deadline_misses();
    println!(
        "{before} time-outs before the first sample, {samples} samples, \
         {timeouts_after_input} time-outs after; {misses} deadline misses"
    );
    assert!(before >= 4 && samples >= 1, "{before} {samples}");
    // The 3 quiet deadlines after the input started are misses; the ones before it are not
    // (counted, there would be at least 7). A late tick would add one: 2 allowed.
    assert!(
        (3..=5).contains(&misses),
        "{misses} misses: {before} time-outs before the input, 3 after"
    );
}
