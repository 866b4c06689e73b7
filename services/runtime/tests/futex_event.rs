//! The bus's futex event (`auv_runtime::futex_event`) through `Subscriber::wait`: no
//! notification is lost however the publish and the wait interleave, a wait with nothing to
//! wake it lasts its time-out, and a termination signal cuts it short. Its own test binary: the
//! last test installs the shutdown handlers, which are process-wide.

use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Domain, monotonic_ns};
use ipc_types::topics::TICK;
use ipc_types::{Header, Name16, Tick, source};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

fn domain(test: &str) -> Domain {
    Domain::new(&format!("futex-{test}-{}", std::process::id())).unwrap()
}

fn tick(counter: u64) -> Tick {
    Tick {
        header: Header::stamped(monotonic_ns(), source::FIXTURE),
        counter,
        publisher: Name16::new("futex-test"),
    }
}

/// The publisher sends the next tick as soon as the listener has taken the last, sometimes at
/// once and sometimes after a pause, so the publish lands before, during and after the
/// listener's way into its sleep. A lost wake-up would leave the listener asleep until its 2 s
/// time-out.
#[test]
fn no_notification_is_lost_however_publish_and_wait_interleave() {
    const TICKS: u64 = 3000;
    let domain = domain("lost");
    let bus = Bus::open(&domain, "futex-listener").unwrap();
    let subscriber = bus.subscriber(TICK).unwrap();
    let taken = Arc::new(AtomicU64::new(0));
    let publisher = {
        let (domain, taken) = (domain.clone(), taken.clone());
        std::thread::spawn(move || {
            let bus = Bus::open(&domain, "futex-publisher").unwrap();
            let mut ticks = bus.publisher(TICK).unwrap();
            for counter in 1..=TICKS {
                let give_up = monotonic_ns() + 10_000_000_000;
                while taken.load(Ordering::Acquire) < counter - 1 {
                    assert!(
                        monotonic_ns() < give_up,
                        "the listener stopped at {counter}"
                    );
                    std::thread::yield_now();
                }
                match counter % 3 {
                    0 => {}
                    1 => std::thread::yield_now(),
                    _ => std::thread::sleep(Duration::from_micros(counter % 200)),
                }
                ticks.publish(&tick(counter)).unwrap();
            }
        })
    };
    let mut longest_wait_ns = 0;
    let mut count = 0;
    let give_up = monotonic_ns() + 120_000_000_000;
    while count < TICKS && monotonic_ns() < give_up {
        while let Some(sample) = subscriber.receive().unwrap() {
            count += 1;
            assert_eq!(sample.counter, count, "ticks in order, none dropped");
            taken.store(count, Ordering::Release);
        }
        if count == TICKS {
            break;
        }
        let start = monotonic_ns();
        subscriber.wait(2_000_000_000).unwrap();
        longest_wait_ns = longest_wait_ns.max(monotonic_ns() - start);
    }
    publisher.join().unwrap();
    assert_eq!(count, TICKS);
    assert!(
        longest_wait_ns < 1_000_000_000,
        "a wait lasted {} ms with a tick pending: a wake-up was lost",
        longest_wait_ns / 1_000_000
    );
}

#[test]
fn a_wait_lasts_its_time_out_unless_a_notification_is_pending() {
    let domain = domain("timeout");
    let bus = Bus::open(&domain, "futex-timeout").unwrap();
    let subscriber = bus.subscriber(TICK).unwrap();
    let mut ticks = bus.publisher(TICK).unwrap();

    let start = monotonic_ns();
    subscriber.wait(30_000_000).unwrap();
    let waited = monotonic_ns() - start;
    assert!(
        (30_000_000..5_000_000_000).contains(&waited),
        "a 30 ms wait with nothing to wake it took {waited} ns"
    );

    // Published before the wait: the wait returns at once, and only once.
    ticks.publish(&tick(1)).unwrap();
    let start = monotonic_ns();
    subscriber.wait(5_000_000_000).unwrap();
    assert!(
        monotonic_ns() - start < 1_000_000_000,
        "a pending wake-up was not seen"
    );
    let start = monotonic_ns();
    subscriber.wait(30_000_000).unwrap();
    assert!(
        monotonic_ns() - start >= 30_000_000,
        "a wake-up was taken twice"
    );
    assert_eq!(subscriber.receive().unwrap().map(|s| s.counter), Some(1));
}

#[test]
fn a_termination_signal_cuts_the_wait_short() {
    let shutdown = Shutdown::install().unwrap();
    let domain = domain("signal");
    let waiter_tid = Arc::new(AtomicU32::new(0));
    let waiter = {
        let (domain, waiter_tid) = (domain.clone(), waiter_tid.clone());
        std::thread::spawn(move || {
            let bus = Bus::open(&domain, "futex-signal").unwrap();
            let subscriber = bus.subscriber(TICK).unwrap();
            // SAFETY: gettid has no preconditions.
            waiter_tid.store(unsafe { libc::gettid() } as u32, Ordering::Release);
            let start = monotonic_ns();
            subscriber.wait(30_000_000_000).unwrap();
            monotonic_ns() - start
        })
    };
    while waiter_tid.load(Ordering::Acquire) == 0 {
        std::thread::sleep(Duration::from_millis(1));
    }
    // Signal that thread every 200 ms until its wait returns: a signal that lands before the
    // thread is in its wait is only seen when the wait ends; the next one then cuts it short.
    let give_up = monotonic_ns() + 10_000_000_000;
    while !waiter.is_finished() && monotonic_ns() < give_up {
        std::thread::sleep(Duration::from_millis(200));
        // SAFETY: SIGTERM to a thread of this process, whose handler Shutdown installed.
        let rc = unsafe {
            libc::syscall(
                libc::SYS_tgkill,
                libc::getpid(),
                waiter_tid.load(Ordering::Acquire) as libc::pid_t,
                libc::SIGTERM,
            )
        };
        assert!(rc == 0 || waiter.is_finished());
    }
    let waited = waiter.join().unwrap();
    assert!(shutdown.requested());
    assert!(
        waited < 10_000_000_000,
        "the wait went on {} ms after SIGTERM",
        waited / 1_000_000
    );
}
