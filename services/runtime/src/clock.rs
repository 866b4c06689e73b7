//! CLOCK_MONOTONIC, the time base of the bus.

/// Nanoseconds of CLOCK_MONOTONIC: comparable across the processes of one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (an absolute time, so loops built on it do
/// not drift). Returns `false` when a signal cut the sleep short.
pub fn sleep_until_ns(deadline_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    let rc = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            core::ptr::null_mut(),
        )
    };
    // EINVAL cannot happen with a normalised timespec; only EINTR cuts the sleep short.
    rc != libc::EINTR
}

/// The reference periodic loop, written the way cyclictest measures: sleep to absolute
/// deadlines, nothing else, for `cycles` cycles. `on_wake` gets each wake's lateness (ns).
/// Returns the deadline misses counted as the runtime's periodic loop counts its own
/// ([`crate::Service::run_periodic`] with the deadline at one period): a cycle ending more
/// than a period after its intended wake, and every period skipped. It is the floor the flight
/// loops are compared with (`auv-bench loop`, and the competing-load fault case).
pub fn reference_loop(period_ns: u64, cycles: u64, mut on_wake: impl FnMut(u64)) -> u64 {
    reference_loop_from(monotonic_ns() + period_ns, period_ns, cycles, |late| {
        on_wake(late);
        core::ops::ControlFlow::Continue(())
    })
}

/// [`reference_loop`] with its first wake at `first_wake_ns` (to set its phase against another
/// loop's), and `on_wake` able to end it early (`ControlFlow::Break`: a termination signal).
pub fn reference_loop_from(
    first_wake_ns: u64,
    period_ns: u64,
    cycles: u64,
    mut on_wake: impl FnMut(u64) -> core::ops::ControlFlow<()>,
) -> u64 {
    let period_ns = period_ns.max(1);
    let mut misses = 0;
    let mut next = first_wake_ns;
    for _ in 0..cycles {
        sleep_until_ns(next);
        if on_wake(monotonic_ns().saturating_sub(next)).is_break() {
            break;
        }
        let end = monotonic_ns();
        if end.saturating_sub(next) > period_ns {
            misses += 1;
        }
        next += period_ns;
        if next <= end {
            let skipped = (end - next) / period_ns + 1;
            misses += skipped;
            next += skipped * period_ns;
        }
    }
    misses
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_advances_and_sleep_reaches_its_deadline() {
        let start = monotonic_ns();
        let deadline = start + 2_000_000;
        assert!(sleep_until_ns(deadline));
        let end = monotonic_ns();
        assert!(end >= deadline, "woke {} ns early", deadline - end);
        // A deadline in the past returns at once.
        assert!(sleep_until_ns(start));
    }

    #[test]
    fn the_reference_loop_keeps_its_period_and_counts_a_stall_as_the_runtime_does() {
        let start = monotonic_ns();
        let mut wakes = 0;
        let misses = reference_loop(1_000_000, 20, |_| wakes += 1);
        assert_eq!(wakes, 20);
        assert!(monotonic_ns() - start >= 20_000_000, "20 periods of 1 ms");
        assert!(misses <= 20, "{misses}");
        // A 10 ms stall in a 1 ms loop: that wake is late and about nine periods were slept
        // through (on a loaded machine a few more).
        let mut first = true;
        let misses = reference_loop(1_000_000, 2, |_| {
            if first {
                first = false;
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        });
        assert!(misses >= 9, "a 10 ms stall counted {misses} misses");
    }

    #[test]
    fn the_reference_loop_starts_at_the_wake_asked_and_stops_when_told() {
        let first = monotonic_ns() + 5_000_000;
        let mut wakes = 0;
        reference_loop_from(first, 1_000_000, 100, |_| {
            wakes += 1;
            if wakes == 3 {
                core::ops::ControlFlow::Break(())
            } else {
                core::ops::ControlFlow::Continue(())
            }
        });
        assert_eq!(wakes, 3, "stopped at the third wake, not after 100");
        // Not before its first wake (5 ms on), then two periods more.
        assert!(monotonic_ns() >= first + 2_000_000);
    }
}
