//! `auv-bench loop`: wake-up latency (actual − intended wake) of the runtime's periodic loop,
//! side by side with a reference loop written the way cyclictest measures (clock_nanosleep to an
//! absolute time, nothing else), in the same process, at once (their wakes interleaved), with
//! and without SCHED_FIFO, idle and with the other core loaded by a busy process.

use crate::report::{self, Row};
use crate::stack::Stopped;
use auv_runtime::rt::{self, RtRequest};
use auv_runtime::{CommonArgs, Service};
use std::process::{Command, Stdio};

type Histogram = hdrhistogram::Histogram<u64>;

/// The reference loop: sleep to absolute deadlines, record lateness into `h`, nothing else;
/// its first wake at `first_wake_ns`. Returns its deadline misses. Ends early on a termination
/// signal.
fn reference_loop(first_wake_ns: u64, period_ns: u64, cycles: u64, h: &mut Histogram) -> u64 {
    auv_runtime::clock::reference_loop_from(first_wake_ns, period_ns, cycles, |late| {
        h.saturating_record(late.max(1));
        if crate::interrupt::requested() {
            std::ops::ControlFlow::Break(())
        } else {
            std::ops::ControlFlow::Continue(())
        }
    })
}

/// The runtime's loop, exactly as a service runs it (health publishing included), for
/// `cycles` cycles, lateness recorded into `h`; its first wake a period after the call. Returns
/// its deadline misses.
fn runtime_loop(service: &mut Service, period_ns: u64, cycles: u64, h: &mut Histogram) -> u64 {
    let mut done = 0;
    let misses_before = service.stats().deadline_misses();
    service
        .run_periodic(period_ns, period_ns, |cycle| {
            h.saturating_record(cycle.now_ns.saturating_sub(cycle.intended_ns).max(1));
            done += 1;
            if done >= cycles {
                cycle.status.stop();
            }
        })
        .expect("the periodic loop runs");
    service.stats().deadline_misses() - misses_before
}

/// A busy process pinned to `cpu` (this binary's hidden `burn` command), killed when the guard
/// is dropped, on every way out of the run.
fn start_burner(cpu: usize) -> std::io::Result<Stopped> {
    Command::new(std::env::current_exe()?)
        .args(["burn", "--cpu", &cpu.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map(|child| Stopped(child, libc::SIGKILL))
}

/// Spins forever on `cpu`; with `sched_idle`, under SCHED_IDLE (an error, before any spinning,
/// where that is refused: spinning at normal priority instead would load the CPU it was meant
/// only to keep awake). No `PAUSE` in the loop: a hypervisor's pause-loop exiting would take
/// the vCPU away from a guest spinning on it.
pub fn burn(cpu: Option<usize>, sched_idle: bool) -> anyhow::Result<std::convert::Infallible> {
    if let Some(cpu) = cpu {
        let _ = rt::apply(&RtRequest {
            cpu: Some(cpu),
            ..RtRequest::default()
        });
    }
    if sched_idle {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: sets the calling process's policy; `param` outlives the call.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
            anyhow::bail!(
                "cannot switch to SCHED_IDLE: {}",
                std::io::Error::last_os_error()
            );
        }
    }
    let mut x: u64 = 1;
    loop {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        std::hint::black_box(x);
    }
}

/// Cycles per block of [`both_loops`]: each block starts both loops again at a new phase.
pub const BLOCK_CYCLES: u64 = 20;

/// Where in the period block `k` starts (ns, in `[0, period_ns)`): spread over the period by a
/// fixed hash (splitmix64), the same in both threads.
fn block_phase_ns(k: u64, period_ns: u64) -> u64 {
    let mut z = k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) % period_ns.max(1)
}

/// The two loops run at once, in two threads of this process on the same CPU with the same
/// scheduling, the reference loop's wakes half a period after the runtime loop's: the machine's
/// drift and its episodes of stalls (a second or so with a hundred cycles over 100 µs late, then
/// none) fall on both alike, cycle by cycle. They run in many short blocks of
/// [`BLOCK_CYCLES`], each starting at a new phase within the period for both, so that neither
/// loop's wakes stay where the machine's own periodic work falls while the other's do not, and
/// no single episode decides the comparison. Returns (runtime, reference), each a histogram of
/// lateness and its deadline misses.
fn both_loops(
    service: &mut Service,
    period_ns: u64,
    cycles: u64,
) -> anyhow::Result<((Histogram, u64), (Histogram, u64))> {
    use auv_runtime::clock::{monotonic_ns, sleep_until_ns};
    let policy_here = current_policy();
    let period_ns = period_ns.max(1);
    let blocks = cycles.div_ceil(BLOCK_CYCLES);
    let cycles_in = move |k: u64| BLOCK_CYCLES.min(cycles - k * BLOCK_CYCLES);
    // Block k's runtime loop first wakes a period after a wake at `anchor(k)` less a period
    // (so at the anchor, or as late after it as that wake was), the reference loop half a
    // period after that; three periods between blocks leave room for the reference loop's
    // last wake and the next block's start.
    let start_ns = monotonic_ns() + 2 * period_ns;
    let anchor =
        move |k: u64| start_ns + k * (BLOCK_CYCLES + 3) * period_ns + block_phase_ns(k, period_ns);
    std::thread::scope(|scope| {
        let reference = std::thread::Builder::new()
            .name("reference-loop".into())
            .spawn_scoped(scope, move || {
                // A new thread inherits its creator's policy, priority and CPUs; checked, as
                // the comparison rests on it.
                let policy = current_policy();
                let mut h = report::histogram();
                let mut misses = 0;
                for k in 0..blocks {
                    if crate::interrupt::requested() {
                        break;
                    }
                    // As the runtime loop starts: a period after a wake a period ahead.
                    sleep_until_ns(anchor(k) + period_ns / 2 - period_ns);
                    let first_wake_ns = monotonic_ns() + period_ns;
                    misses += reference_loop(first_wake_ns, period_ns, cycles_in(k), &mut h);
                }
                (policy, (h, misses))
            })?;
        let mut h = report::histogram();
        let mut misses = 0;
        for k in 0..blocks {
            if crate::interrupt::requested() {
                break;
            }
            // `run_periodic` first wakes a period after it starts, here a period after this
            // wake; the reference loop starts the same way, so a wake that comes late before a
            // block shifts either loop's block alike.
            sleep_until_ns(anchor(k) - period_ns);
            misses += runtime_loop(service, period_ns, cycles_in(k), &mut h);
        }
        let (policy, reference) = reference
            .join()
            .map_err(|_| anyhow::anyhow!("the reference loop's thread panicked"))?;
        anyhow::ensure!(
            policy == policy_here,
            "the reference loop ran with scheduling {policy:?}, the runtime loop with {policy_here:?}"
        );
        Ok(((h, misses), reference))
    })
}

/// The calling thread's scheduling policy and priority, and the CPUs it may run on.
fn current_policy() -> (i32, i32, Vec<usize>) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: queries the calling thread; `param` is a valid out-parameter.
    let (policy, _) = unsafe {
        (
            libc::sched_getscheduler(0),
            libc::sched_getparam(0, &mut param),
        )
    };
    (policy, param.sched_priority, rt::allowed_cpus_of(0))
}

pub struct LoopOptions {
    pub seconds: f64,
    /// Cycles at least per loop per case, whatever `seconds` gives.
    pub min_cycles: u64,
    pub rates_hz: Vec<u32>,
    pub fifo_priority: u8,
}

pub fn run(options: &LoopOptions) -> anyhow::Result<Vec<Row>> {
    let cpus = auv_runtime::rt::online_cpus();
    let (measure_cpu, burn_cpu) = if cpus >= 2 { (Some(1), 0) } else { (None, 0) };
    let placement = match measure_cpu {
        Some(cpu) => format!("loops pinned to CPU {cpu}, load on CPU {burn_cpu}"),
        None => "one CPU: nothing pinned, load shares it".to_owned(),
    };
    println!(
        "# auv-bench loop: {placement}; {} s or {} cycles (the more) per case, the runtime loop and the reference loop at once in two threads, the reference's wakes half a period after the runtime's, in blocks of {BLOCK_CYCLES} cycles each at a new phase",
        options.seconds, options.min_cycles,
    );
    println!("# {}", report::machine_load());
    let domain = format!("bench-loop-{}", std::process::id());
    let mut service = Service::start(
        "auv-bench-loop",
        &CommonArgs::for_domain("auv-bench-loop", &domain),
    )?;
    if let Some(cpu) = measure_cpu {
        let status = rt::apply(&RtRequest {
            cpu: Some(cpu),
            ..RtRequest::default()
        });
        if !status.affinity_granted {
            println!("# could not pin to CPU {cpu}");
        }
    }
    let cyclictest_installed = cyclictest_path().is_some();
    if !cyclictest_installed {
        println!(
            "# cyclictest not found on PATH: no cyclictest rows (rt-tests: `apt install rt-tests`)"
        );
    }
    let mut rows = Vec::new();
    report::print_header();
    for load in [false, true] {
        let burner = if load {
            Some(start_burner(burn_cpu)?)
        } else {
            None
        };
        for fifo in [false, true] {
            let granted = set_fifo(fifo, options.fifo_priority);
            if fifo && !granted {
                println!(
                    "# SCHED_FIFO refused (needs CAP_SYS_NICE or RLIMIT_RTPRIO): skipping the FIFO cases"
                );
                continue;
            }
            for &rate in &options.rates_hz {
                let period_ns = 1_000_000_000 / rate as u64;
                let cycles = ((options.seconds * rate as f64) as u64).max(options.min_cycles);
                let label = format!(
                    "{} Hz, {}, {}",
                    rate,
                    if fifo { "FIFO" } else { "normal" },
                    if load { "other core loaded" } else { "idle" }
                );
                let ((runtime_h, runtime_misses), (reference_h, reference_misses)) =
                    both_loops(&mut service, period_ns, cycles)?;
                // A termination signal ends both loops at once.
                crate::interrupt::check()?;
                for row in [
                    Row::from_histogram(
                        format!("runtime loop   {label}"),
                        &runtime_h,
                        Some(runtime_misses),
                    ),
                    Row::from_histogram(
                        format!("reference loop {label}"),
                        &reference_h,
                        Some(reference_misses),
                    ),
                ] {
                    report::print_row(&row);
                    rows.push(row);
                }
                // cyclictest itself, where rt-tests is installed: the same rate, CPU, priority,
                // load and number of cycles, in one block after the two loops.
                if fifo && cyclictest_installed {
                    match cyclictest(period_ns, cycles, options.fifo_priority, measure_cpu) {
                        Ok((h, misses)) => {
                            let row = Row::from_histogram(
                                format!("cyclictest     {label}"),
                                &h,
                                Some(misses),
                            );
                            report::print_row(&row);
                            rows.push(row);
                        }
                        Err(_) if crate::interrupt::requested() => {
                            return Err(crate::interrupt::Interrupted.into());
                        }
                        Err(why) => println!("# cyclictest {label}: {why}"),
                    }
                }
            }
        }
        set_fifo(false, 0);
        drop(burner);
    }
    // What runs after this (other benches' peers and stacks) must not inherit the pin.
    rt::allow_all_cpus();
    Ok(rows)
}

fn set_fifo(on: bool, priority: u8) -> bool {
    // SAFETY: sched_setscheduler on the calling thread with a valid param.
    unsafe {
        let param = libc::sched_param {
            sched_priority: if on { priority as i32 } else { 0 },
        };
        let policy = if on {
            libc::SCHED_FIFO
        } else {
            libc::SCHED_OTHER
        };
        libc::sched_setscheduler(0, policy, &param) == 0
    }
}

/// Where `cyclictest` (rt-tests) is on `PATH`, if it is.
pub fn cyclictest_path() -> Option<std::path::PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|dir| dir.join("cyclictest"))
            .find(|path| path.is_file())
    })
}

/// Histogram range asked of cyclictest (µs); a wake-up later than this counts as an overflow.
const CYCLICTEST_HISTOGRAM_US: u64 = 100_000;

/// Runs cyclictest (rt-tests 2.x) for `cycles` wake-ups every `period_ns` on `cpu` at
/// SCHED_FIFO `priority`, and reads its wake-up latencies from its JSON summary: a histogram
/// per µs, as [`cyclictest_histogram`] turns it into ours.
fn cyclictest(
    period_ns: u64,
    cycles: u64,
    priority: u8,
    cpu: Option<usize>,
) -> Result<(hdrhistogram::Histogram<u64>, u64), String> {
    let json_path = std::env::temp_dir().join(format!(
        "auv-bench-cyclictest-{}-{period_ns}.json",
        std::process::id()
    ));
    let mut command = Command::new("cyclictest");
    command
        .args(["-q", "-m", "-p", &priority.to_string()])
        // cyclictest holds the CPUs' wake-up latency at 0 µs while it runs (an idle CPU polls
        // instead of halting), which the two loops beside it do not: `--laptop` leaves it as
        // they find it, so the three rows compare the loops, not the idle states.
        .arg("--laptop")
        .args(["-i", &(period_ns / 1000).to_string()])
        .args(["-l", &cycles.to_string()])
        .args(["-h", &CYCLICTEST_HISTOGRAM_US.to_string()])
        // The histogram goes to the JSON summary; its text dump (one line per µs) nowhere.
        .arg("--histfile=/dev/null")
        .arg(format!("--json={}", json_path.display()))
        .stdin(Stdio::null());
    if let Some(cpu) = cpu {
        command.args(["-a", &cpu.to_string()]);
    }
    let output = command
        .output()
        .map_err(|error| format!("cannot run cyclictest: {error}"))?;
    let json = std::fs::read_to_string(&json_path);
    let _ = std::fs::remove_file(&json_path);
    if !output.status.success() {
        return Err(format!(
            "cyclictest exited with {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        ));
    }
    let json = json.map_err(|error| format!("no JSON summary from cyclictest: {error}"))?;
    cyclictest_histogram(&json, period_ns / 1000)
}

#[derive(serde::Deserialize)]
struct CyclictestSummary {
    return_code: i32,
    thread: std::collections::BTreeMap<String, CyclictestThread>,
}

#[derive(serde::Deserialize)]
struct CyclictestThread {
    /// Wake-ups per latency in µs (the keys), zero counts left out.
    histogram: std::collections::BTreeMap<String, u64>,
    cycles: u64,
    max: u64,
}

/// cyclictest's `--json` summary of a one-thread run as a latency histogram in ns, and its
/// deadline misses: wake-ups later than the period (`period_us`), as the reference loop
/// counts them. Wake-ups beyond the histogram's range (its overflows: cycles not in any
/// bucket) are recorded at the run's maximum.
pub fn cyclictest_histogram(
    json: &str,
    period_us: u64,
) -> Result<(hdrhistogram::Histogram<u64>, u64), String> {
    let summary: CyclictestSummary = serde_json::from_str(json)
        .map_err(|error| format!("cyclictest's JSON summary does not parse: {error}"))?;
    if summary.return_code != 0 {
        return Err(format!("cyclictest returned {}", summary.return_code));
    }
    let mut threads = summary.thread.into_values();
    let (Some(thread), None) = (threads.next(), threads.next()) else {
        return Err("cyclictest's summary does not hold exactly one thread".into());
    };
    if thread.cycles == 0 {
        return Err("cyclictest ran no cycles".into());
    }
    let mut h = report::histogram();
    let (mut bucketed, mut misses) = (0u64, 0u64);
    for (latency, &count) in &thread.histogram {
        let latency_us: u64 = latency
            .parse()
            .map_err(|_| format!("cyclictest's histogram has a bucket {latency:?}"))?;
        h.saturating_record_n(latency_us.saturating_mul(1000).max(1), count);
        bucketed += count;
        if latency_us > period_us {
            misses += count;
        }
    }
    let overflows = thread.cycles.saturating_sub(bucketed);
    if overflows > 0 {
        h.saturating_record_n(thread.max.saturating_mul(1000).max(1), overflows);
        if thread.max > period_us {
            misses += overflows;
        }
    }
    Ok((h, misses))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_blocks_phases_spread_over_the_period() {
        let period_ns = 10_000_000;
        let phases: Vec<u64> = (0..200).map(|k| block_phase_ns(k, period_ns)).collect();
        assert!(phases.iter().all(|&p| p < period_ns));
        // Every tenth of the period gets some of 200 blocks (about 20 each).
        for tenth in 0..10 {
            let n = phases
                .iter()
                .filter(|&&p| p / (period_ns / 10) == tenth)
                .count();
            assert!((8..=40).contains(&n), "tenth {tenth}: {n} of 200");
        }
    }

    /// A real summary: `cyclictest -q -m -p 80 -a 1 -i 10000 -l 200 -h 2000 --json=FILE`,
    /// rt-tests 2.40, on the project's 2-CPU VM.
    const CAPTURED: &str = include_str!("../testdata/cyclictest-2.40-100hz.json");

    #[test]
    fn a_captured_cyclictest_summary_becomes_its_histogram() {
        let (h, misses) = cyclictest_histogram(CAPTURED, 10_000).unwrap();
        assert_eq!(h.len(), 200, "every cycle once");
        assert_eq!(misses, 0);
        // Worked out by hand from the file's buckets (µs): the 100th, 198th and last samples.
        assert!(h.equivalent(h.value_at_quantile(0.5), 42_000));
        assert!(h.equivalent(h.value_at_quantile(0.99), 97_000));
        assert!(h.equivalent(h.max(), 126_000));
        assert!(h.equivalent(h.min(), 14_000));
    }

    #[test]
    fn late_wake_ups_and_overflows_count_as_misses() {
        // 10 cycles: 7 in buckets, one of them later than the 1 ms period, 3 beyond the range.
        let json = r#"{"return_code": 0, "thread": {"0": {
            "histogram": {"5": 4, "0": 2, "1500": 1}, "cycles": 10, "min": 0, "max": 250000}}}"#;
        let (h, misses) = cyclictest_histogram(json, 1000).unwrap();
        assert_eq!(h.len(), 10);
        assert_eq!(misses, 4);
        assert!(h.equivalent(h.max(), 250_000_000));
    }

    #[test]
    fn a_failed_or_foreign_summary_is_an_error_not_a_row() {
        for (json, why) in [
            ("not json", "does not parse"),
            (
                r#"{"return_code": 1, "thread": {"0": {"histogram": {}, "cycles": 1, "max": 1}}}"#,
                "returned 1",
            ),
            (
                r#"{"return_code": 0, "thread": {"0": {"histogram": {}, "cycles": 0, "max": 0}}}"#,
                "no cycles",
            ),
            (
                r#"{"return_code": 0, "thread": {"0": {"histogram": {"x": 1}, "cycles": 1, "max": 1}}}"#,
                "bucket",
            ),
            (r#"{"return_code": 0, "thread": {}}"#, "exactly one thread"),
        ] {
            let error = cyclictest_histogram(json, 1000).unwrap_err();
            assert!(error.contains(why), "{json}: {error}");
        }
    }
}
