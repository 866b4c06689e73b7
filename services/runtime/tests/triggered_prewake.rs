//! A data-triggered loop given `--prewake-us` wakes ahead of each sample due at a steady rate,
//! finds nothing, rehearses its step, sleeps again, and still takes every sample once, on time,
//! as without it; one late sample does not make the next come before its early wake, an early
//! one is counted as missed; without the option the loop neither wakes early nor rehearses.

use auv_runtime::{CommonArgs, Input, Service};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Tick, source};
use std::cell::{Cell, RefCell};
use std::time::Duration;

/// Ticks the producer sends, tick k at k × [`PERIOD_NS`] plus an offset.
const TICKS: u64 = 40;
const PERIOD_NS: u64 = 10_000_000;

fn steady(_tick: u64) -> i64 {
    0
}

/// Every fourth tick 1.5 ms late, the others on the 10 ms grid.
fn every_fourth_late(tick: u64) -> i64 {
    if tick.is_multiple_of(4) { 1_500_000 } else { 0 }
}

/// Every fourth tick 3 ms early.
fn every_fourth_early(tick: u64) -> i64 {
    if tick.is_multiple_of(4) {
        -3_000_000
    } else {
        0
    }
}

/// What a loop fed [`TICKS`] ticks saw.
struct Run {
    /// The counters of the samples the body took, in order.
    counters: Vec<u64>,
    /// Early wakes that found no sample (the `prewakes` counter).
    prewakes: u64,
    /// Samples that came with a predicted time but before their early wake (`prewake_missed`).
    prewake_missed: u64,
    /// For each rehearsal, the counter of the last sample the body had taken before it.
    rehearsed_after: Vec<u64>,
    misses: u64,
}

fn run_loop(tag: &str, prewake_us: Option<u64>, offset_ns: fn(u64) -> i64) -> Run {
    let domain_name = format!("prewake{tag}{}", std::process::id());
    let mut args = CommonArgs::for_domain("prewake-triggered", &domain_name);
    args.prewake_us = prewake_us;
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
            // Starts 5 ms on, so an early tick is not before the start.
            let start = auv_runtime::monotonic_ns() + 5_000_000;
            for counter in 1..=TICKS {
                let at = (start + counter * PERIOD_NS).saturating_add_signed(offset_ns(counter));
                auv_runtime::clock::sleep_until_ns(at);
                ticks
                    .publish(&Tick {
                        header: Header::stamped(auv_runtime::monotonic_ns(), source::FIXTURE),
                        counter,
                        publisher: Name16::new("prewake-test"),
                    })
                    .unwrap();
            }
            // Kept alive until the loop has stopped on its quiet deadline.
            std::thread::sleep(Duration::from_millis(500));
        })
    };

    // 200 ms: a tick on a loaded machine is not late; the loop stops at the first time-out
    // after the ticks (or after 5 s of none).
    let deadline_ns = 200_000_000;
    let (mut counters, mut timeouts) = (Vec::new(), 0u32);
    let last_taken = Cell::new(0u64);
    let rehearsed_after = RefCell::new(Vec::new());
    service
        .run_triggered_rehearsing(
            &input,
            deadline_ns,
            |cycle, input: Input<'_, Tick>| match input {
                Input::Sample(tick) => {
                    counters.push(tick.counter);
                    last_taken.set(tick.counter);
                }
                Input::Timeout { .. } | Input::Tick => {
                    timeouts += 1;
                    if !counters.is_empty() || timeouts > 25 {
                        cycle.status.stop();
                    }
                }
            },
            || rehearsed_after.borrow_mut().push(last_taken.get()),
        )
        .unwrap();
    producer.join().unwrap();
    let prewakes_id = service.counter("prewakes");
    let missed_id = service.counter("prewake_missed");
    let run = Run {
        counters,
        prewakes: service.status().get(prewakes_id),
        prewake_missed: service.status().get(missed_id),
        rehearsed_after: rehearsed_after.into_inner(),
        misses: service.stats().deadline_misses(),
    };
    println!(
        "prewake {prewake_us:?}: {} samples, {} early wakes, {} missed, {} rehearsals, {} deadline misses",
        run.counters.len(),
        run.prewakes,
        run.prewake_missed,
        run.rehearsed_after.len(),
        run.misses
    );
    run
}

#[test]
fn a_prewoken_loop_wakes_ahead_of_steady_input_rehearses_and_takes_every_sample() {
    // 2 ms ahead of a 10 ms period: an early wake that comes late on a loaded machine still
    // comes before the sample.
    let Run {
        counters,
        prewakes,
        prewake_missed,
        rehearsed_after,
        misses,
    } = run_loop("on", Some(2000), steady);
    // Every tick once, in order: the early wakes lose and repeat nothing.
    assert_eq!(counters, (1..=TICKS).collect::<Vec<_>>());
    // One early wake before each tick from the third on (the first two give the rate), and
    // one before a 41st that never comes: 39. A loaded machine may run a few of them too late
    // to find the queue empty.
    assert!(
        (20..TICKS).contains(&prewakes),
        "{prewakes} early wakes for {TICKS} samples"
    );
    // Each early wake that found nothing rehearsed once, between two samples: after the
    // second at the earliest (the rate is known from then on), never twice after the same one.
    assert_eq!(rehearsed_after.len() as u64, prewakes);
    assert!(
        rehearsed_after.windows(2).all(|w| w[0] < w[1])
            && rehearsed_after
                .iter()
                .all(|&after| (2..=TICKS).contains(&after)),
        "rehearsals after samples {rehearsed_after:?}"
    );
    // The only miss is the quiet deadline that ended the loop.
    assert!(misses <= 2, "{misses} misses");
    // Every sample with a predicted time had its early wake first, but for one that a loaded
    // machine woke too late for.
    assert!(
        prewake_missed + prewakes <= TICKS && prewake_missed <= TICKS - 20,
        "{prewake_missed} missed"
    );
}

#[test]
fn a_late_sample_does_not_make_the_next_one_miss_its_early_wake() {
    // After a tick 1.5 ms late, "the last tick plus the last interval" would expect the next
    // 11.5 ms on, wake 2 ms before that, and find the tick, back on the grid 8.5 ms on,
    // already there: a quarter of the ticks missed. The grid hardly moves for one late tick.
    let run = run_loop("late", Some(2000), every_fourth_late);
    assert_eq!(run.counters, (1..=TICKS).collect::<Vec<_>>());
    // A loaded machine may wake one or two too late.
    assert!(run.prewake_missed <= 2, "{} missed", run.prewake_missed);
    assert!(run.prewakes >= 30, "{} early wakes", run.prewakes);
}

#[test]
fn a_sample_earlier_than_its_early_wake_is_counted_as_missed() {
    // Every fourth tick comes 3 ms early, before its early wake (2 ms ahead): ticks 4, 8, …,
    // 40 are missed; the one after each, 3 ms later than expected, has its early wake.
    let run = run_loop("early", Some(2000), every_fourth_early);
    assert_eq!(run.counters, (1..=TICKS).collect::<Vec<_>>());
    // A loaded machine may also wake a few of the others too late (11 of 40 seen on CI).
    let early_ticks = TICKS / 4;
    assert!(
        (early_ticks - 3..=early_ticks + 3).contains(&run.prewake_missed),
        "{} missed of {TICKS}",
        run.prewake_missed
    );
    assert!(
        run.prewakes + run.prewake_missed >= TICKS - 5,
        "{} early wakes, {} missed",
        run.prewakes,
        run.prewake_missed
    );
}

#[test]
fn without_the_option_a_loop_neither_wakes_early_nor_rehearses() {
    let run = run_loop("off", None, steady);
    assert_eq!(run.counters, (1..=TICKS).collect::<Vec<_>>());
    assert_eq!(run.prewakes, 0);
    assert_eq!(run.prewake_missed, 0);
    assert!(
        run.rehearsed_after.is_empty(),
        "rehearsed after {:?}",
        run.rehearsed_after
    );
}
