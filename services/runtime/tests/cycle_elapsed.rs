//! Every publish inside a loop cycle stamps how long the cycle had run
//! (`Header::cycle_elapsed_ns`), so a chain's hops split into waiting and working; a publish
//! outside a cycle stamps 0.

use auv_runtime::{CommonArgs, Input, Service};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Qos, Tick, Topic, source};
use std::time::Duration;

const ECHO: Topic<Tick> = Topic::new("diag/test-cycle-echo", Qos::stream(16, 1_000_000_000));

/// What the loop sleeps in each cycle before it publishes.
const WORK: Duration = Duration::from_millis(3);

fn tick(counter: u64) -> Tick {
    Tick {
        header: Header::stamped(auv_runtime::monotonic_ns(), source::FIXTURE),
        counter,
        publisher: Name16::new("cycle-test"),
    }
}

#[test]
fn a_publish_stamps_how_long_its_loop_cycle_had_run() {
    let domain_name = format!("cycle{}", std::process::id());
    let args = CommonArgs::for_domain("cycle-elapsed", &domain_name);
    let mut service = Service::start("cycle-elapsed", &args).unwrap();
    let input = service.bus().subscriber(TICK).unwrap();
    let mut echo = service.bus().publisher(ECHO).unwrap();
    let echoes = service.bus().polling_subscriber(ECHO).unwrap();

    // Ticks published by a plain thread, outside any loop.
    let producer = {
        let domain = auv_runtime::Domain::new(&domain_name).unwrap();
        std::thread::spawn(move || {
            let bus = auv_runtime::Bus::open(&domain, "cycle-producer").unwrap();
            let mut ticks = bus.publisher(TICK).unwrap();
            for counter in 1..=200 {
                ticks.publish(&tick(counter)).unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };

    // Triggered: each tick is echoed after WORK; the tick itself came from outside a loop.
    let mut input_elapsed = Vec::new();
    let mut echoed = Vec::new();
    service
        .run_triggered(&input, 5_000_000_000, |cycle, input: Input<'_, Tick>| {
            if let Input::Sample(sample) = input {
                input_elapsed.push(sample.header.cycle_elapsed_ns);
                std::thread::sleep(WORK);
                echo.publish(&tick(sample.counter)).unwrap();
                while let Some(e) = echoes.receive().unwrap() {
                    echoed.push(e.header.cycle_elapsed_ns);
                }
            }
            if echoed.len() >= 5 || input_elapsed.len() >= 50 {
                cycle.status.stop();
            }
        })
        .unwrap();
    assert!(
        input_elapsed.iter().all(|&ns| ns == 0),
        "published outside a loop: {input_elapsed:?}"
    );
    check(&echoed, "triggered");

    // Periodic: the same at 50 Hz.
    let mut echoed = Vec::new();
    let mut cycles = 0;
    service
        .run_periodic(20_000_000, 1_000_000_000, |cycle| {
            cycles += 1;
            std::thread::sleep(WORK);
            echo.publish(&tick(cycles)).unwrap();
            while let Some(e) = echoes.receive().unwrap() {
                echoed.push(e.header.cycle_elapsed_ns);
            }
            if echoed.len() >= 5 || cycles >= 50 {
                cycle.status.stop();
            }
        })
        .unwrap();
    check(&echoed, "periodic");

    // And outside the loops again: 0.
    echo.publish(&tick(0)).unwrap();
    let after = echoes.wait_for(1_000_000_000).unwrap().expect("the echo");
    assert_eq!(after.header.cycle_elapsed_ns, 0);
    producer.join().unwrap();
}

/// At least the work done before the publish, and not absurdly more (a loaded machine may
/// stretch a 3 ms sleep, never to a second).
fn check(elapsed: &[u32], loop_kind: &str) {
    assert!(elapsed.len() >= 5, "{loop_kind}: {elapsed:?}");
    for &ns in elapsed {
        assert!(
            (WORK.as_nanos() as u32..1_000_000_000).contains(&ns),
            "{loop_kind}: cycle had run {ns} ns at the publish: {elapsed:?}"
        );
    }
}
