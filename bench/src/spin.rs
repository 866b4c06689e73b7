//! `auv-bench spin`: what a spin-then-sleep wait on the expected arrival time would buy over
//! the stack's event wait, and at what CPU cost.
//!
//! A publisher process sends a sample every period (10 ms: the IMU's 100 Hz), sleeping to
//! absolute deadlines, on CPU 0 at SCHED_FIFO 77 (the IMU driver's) when granted. This process
//! receives on CPU 1 at SCHED_FIFO 78 (the estimator's) when granted, and waits for each
//! sample in one of three ways, one after the other in the same run:
//!
//! - **event**: sleeps on the subscriber's wake-up (`Subscriber::wait`, the bus's futex event),
//!   as `Service::run_triggered` does for every data-triggered flight loop;
//! - **spin-then-sleep, margin M**: sleeps (`clock_nanosleep`) until M before the expected
//!   arrival (the last sample's send stamp plus the period), then polls the subscriber in a
//!   spin; a sample not there by half a period after the expected time is waited for on the
//!   event instead (counted as a fallback);
//! - **event wait after a wake W ahead**: sleeps until W before the expected arrival, looks at
//!   the queue once, then sleeps on the event as the first case does: what
//!   `Service::run_triggered` does with `--prewake-us W`.
//!
//! Latency is the time it was taken minus the sample's `sent_ns`; CPU is the receiving
//! thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`) per sample, and its share of one core.

use crate::ipc::Small;
use crate::report::{self, Row};
use crate::stack::Stopped;
use auv_runtime::bus::{Publisher, Subscriber};
use auv_runtime::clock::{monotonic_ns, sleep_until_ns};
use auv_runtime::rt::{self, RtRequest};
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Domain};
use ipc_types::{Message, Qos, Topic};
use serde::Serialize;
use std::process::{Command, Stdio};
use std::time::Duration;

/// The period of the publisher (the IMU's 100 Hz).
pub const PERIOD_NS: u64 = 10_000_000;
/// Spin margins measured (µs before the expected arrival).
pub const MARGINS_US: [u64; 4] = [20, 100, 500, 2000];
/// How far ahead of the expected arrival the pre-woken event waits wake (µs).
pub const PREWAKE_US: [u64; 2] = [200, 1000];

/// One way of waiting.
#[derive(Debug, Clone, Serialize)]
pub struct SpinCase {
    #[serde(flatten)]
    pub row: Row,
    /// The spin margin (µs); `None` for the event waits.
    pub margin_us: Option<u64>,
    /// For an event wait after an early wake: how far ahead of the expected arrival it woke
    /// (µs); `None` otherwise.
    pub prewake_us: Option<u64>,
    /// The receiving thread's CPU time per sample (µs) and its share of one core (%).
    pub cpu_us_per_sample: f64,
    pub cpu_percent: f64,
    /// Samples not there by half a period after the expected time: taken on the event.
    pub fallbacks: u64,
    /// Whether SCHED_FIFO was granted to the receiver.
    pub fifo: bool,
}

fn topic(owner: u32) -> Topic<Small> {
    // Leaked once per run: topic names are 'static in the table's type.
    let name: &'static str = Box::leak(format!("bench/{owner}/spin").into_boxed_str());
    Topic::new(name, Qos::stream(4, u64::MAX))
}

fn domain(owner: u32) -> Domain {
    Domain::new(&format!("bench-spin-{owner}")).expect("valid domain")
}

fn place(cpu: usize, priority: u8) -> bool {
    let cpus = auv_runtime::rt::online_cpus();
    rt::apply(&RtRequest {
        cpu: (cpus >= 2).then_some(cpu),
        fifo_priority: Some(priority),
        mlockall: false,
    })
    .fifo_granted
}

/// The publisher, in the child process: a sample every `period_ns` until SIGTERM.
pub fn peer(owner: u32, period_ns: u64) -> anyhow::Result<()> {
    place(0, 77);
    let shutdown = Shutdown::install()?;
    let bus = Bus::open(&domain(owner), "bench-spin-pub")?;
    let mut publisher: Publisher<Small> = bus.publisher(topic(owner))?;
    let mut next = monotonic_ns() + period_ns;
    while !shutdown.requested() {
        sleep_until_ns(next);
        publisher.publish(&Small::default())?;
        if publisher.published().is_multiple_of(100) {
            let _ = publisher.update_connections();
        }
        next += period_ns;
        let now = monotonic_ns();
        if next <= now {
            next = now + period_ns;
        }
    }
    Ok(())
}

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec; the thread CPU clock always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Takes the next sample, sleeping on the event: its `sent_ns`.
fn take_on_event(subscriber: &Subscriber<Small>) -> anyhow::Result<u64> {
    loop {
        if let Some(sample) = subscriber.receive()? {
            return Ok(sample.header().sent_ns);
        }
        subscriber.wait(100_000_000)?;
        // The publisher may be gone with the signal.
        crate::interrupt::check()?;
    }
}

/// `samples` samples waited for with `margin_ns` (`None`: on the event), spinning from then
/// on, or (`prewake`) waking then and sleeping on the event again.
fn wait_case(
    subscriber: &Subscriber<Small>,
    margin_ns: Option<u64>,
    prewake: bool,
    samples: u64,
    fifo: bool,
) -> anyhow::Result<SpinCase> {
    let mut h = report::histogram();
    let mut fallbacks = 0;
    // In step with the publisher first: the send stamp of a sample just taken.
    while subscriber.receive()?.is_some() {}
    let mut last_sent = take_on_event(subscriber)?;
    let cpu_start = thread_cpu_ns();
    let wall_start = monotonic_ns();
    for _ in 0..samples {
        crate::interrupt::check()?;
        let sent = match (margin_ns, prewake) {
            (None, _) => take_on_event(subscriber)?,
            (Some(margin), true) => {
                // Up ahead of the sample: one look at the queue (the receive path and the
                // bus's shared memory in cache again), then asleep on the event as usual.
                sleep_until_ns((last_sent + PERIOD_NS).saturating_sub(margin));
                match subscriber.receive()? {
                    Some(sample) => sample.header().sent_ns,
                    None => take_on_event(subscriber)?,
                }
            }
            (Some(margin), false) => {
                let expected = last_sent + PERIOD_NS;
                sleep_until_ns(expected.saturating_sub(margin));
                let give_up = expected + PERIOD_NS / 2;
                loop {
                    if let Some(sample) = subscriber.receive()? {
                        break sample.header().sent_ns;
                    }
                    if monotonic_ns() > give_up {
                        fallbacks += 1;
                        break take_on_event(subscriber)?;
                    }
                    std::hint::spin_loop();
                }
            }
        };
        let taken = monotonic_ns();
        // The event is not waited on while spinning: drop its pending wake-ups.
        subscriber.clear_wakeups();
        h.saturating_record(taken.saturating_sub(sent).max(1));
        last_sent = sent;
    }
    let cpu_ns = thread_cpu_ns() - cpu_start;
    let wall_ns = monotonic_ns() - wall_start;
    let name = match (margin_ns, prewake) {
        (None, _) => "event wait (the flight loops' way)".to_owned(),
        (Some(m), true) => format!("event wait after a wake {} µs ahead", m / 1000),
        (Some(m), false) => format!("spin-then-sleep, margin {} µs", m / 1000),
    };
    Ok(SpinCase {
        row: Row::from_histogram(name, &h, None),
        margin_us: margin_ns.filter(|_| !prewake).map(|m| m / 1000),
        prewake_us: margin_ns.filter(|_| prewake).map(|m| m / 1000),
        cpu_us_per_sample: cpu_ns as f64 / 1000.0 / samples.max(1) as f64,
        cpu_percent: 100.0 * cpu_ns as f64 / wall_ns.max(1) as f64,
        fallbacks,
        fifo,
    })
}

/// Every case, `seconds` each, on a receiver thread of its own (so this process keeps its
/// scheduling); prints the table.
pub fn measure(seconds: f64) -> anyhow::Result<Vec<SpinCase>> {
    let owner = std::process::id();
    let _peer = Stopped(
        Command::new(std::env::current_exe()?)
            .args(["spin-peer", &owner.to_string(), &PERIOD_NS.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()?,
        libc::SIGTERM,
    );
    let samples = ((seconds * 1e9 / PERIOD_NS as f64) as u64).max(20);
    let cases = std::thread::spawn(move || -> anyhow::Result<Vec<SpinCase>> {
        let fifo = place(1, 78);
        let bus = Bus::open(&domain(owner), "bench-spin-sub")?;
        let subscriber: Subscriber<Small> = bus.subscriber(topic(owner))?;
        let deadline = monotonic_ns() + 10_000_000_000;
        while subscriber.receive()?.is_none() {
            anyhow::ensure!(
                monotonic_ns() < deadline,
                "the publisher sent nothing in 10 s"
            );
            crate::interrupt::sleep(Duration::from_millis(5))?;
        }
        let mut cases = vec![wait_case(&subscriber, None, false, samples, fifo)?];
        for margin_us in MARGINS_US {
            cases.push(wait_case(
                &subscriber,
                Some(margin_us * 1000),
                false,
                samples,
                fifo,
            )?);
        }
        for margin_us in PREWAKE_US {
            cases.push(wait_case(
                &subscriber,
                Some(margin_us * 1000),
                true,
                samples,
                fifo,
            )?);
        }
        // The event wait again last, so a drift of the machine over the run shows.
        cases.push(wait_case(&subscriber, None, false, samples, fifo)?);
        cases.last_mut().expect("pushed").row.case = "event wait, again".to_owned();
        Ok(cases)
    })
    .join()
    .map_err(|_| anyhow::anyhow!("the receiver thread panicked"))??;
    print(&cases);
    Ok(cases)
}

fn print(cases: &[SpinCase]) {
    println!(
        "# spin-then-sleep: a {} Hz publisher (CPU 0), the receiver on CPU 1 (SCHED_FIFO {}); latency from the send stamp",
        1_000_000_000 / PERIOD_NS,
        if cases.first().is_some_and(|c| c.fifo) {
            "granted"
        } else {
            "refused"
        }
    );
    report::print_header();
    for c in cases {
        report::print_row(&c.row);
    }
    let event_p99 = cases.first().map_or(1.0, |c| c.row.p99_us.max(1e-9));
    println!(
        "{:<52} {:>12} {:>8} {:>10} {:>12}",
        "case", "CPU µs/smp", "CPU %", "fallbacks", "p99 ÷ event"
    );
    for c in cases {
        println!(
            "{:<52} {:>12.1} {:>8.2} {:>10} {:>12.2}",
            c.row.case,
            c.cpu_us_per_sample,
            c.cpu_percent,
            c.fallbacks,
            c.row.p99_us / event_p99
        );
    }
}

pub fn run(seconds: f64, json: Option<&std::path::Path>) -> anyhow::Result<()> {
    println!("# {}", report::machine_load());
    let cases = measure(seconds)?;
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&cases)?)?;
        println!("# rows written to {}", path.display());
    }
    Ok(())
}
