//! `auv-bench all`: the loop, IPC, end-to-end and spin-then-sleep benchmarks in one run, one JSON file with the
//! machine they ran on, and a markdown report whose tables show each case against the
//! baseline measured in the same run, with latency-by-percentile plots (SVG) beside it.
//! `--quick` runs every case briefly: it checks the harness, not the figures.

use crate::report::Row;
use crate::{e2e, ipc, loops, spin};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The machine the figures come from.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    pub kernel: String,
    pub cpu_model: String,
    pub cores: usize,
    pub sched_fifo_granted: bool,
    pub pinning_granted: bool,
    /// Where the IPC cases' two sides ran, checked after each case.
    pub placement: String,
    pub load: String,
    /// The kernel's CPU wake-up latency limit when the run began (µs; the lowest request any
    /// process held, `--cpu-wake-latency-us` included; `None` where it cannot be read).
    pub cpu_wake_latency_us: Option<u32>,
}

/// One case, in nanoseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// `loop`, `ipc` or `spin` (the e2e hops are in `Report::e2e`).
    pub group: String,
    pub name: String,
    /// The payload (IPC), where the case has one.
    pub size_bytes: Option<usize>,
    pub samples: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    /// Loops: deadline misses and cycles.
    pub deadline_misses: Option<u64>,
    pub cycles: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub quick: bool,
    pub machine: Machine,
    pub cases: Vec<Case>,
    /// The sleeping IPC cases run a second time holding the stack config's CPU wake-up
    /// latency limit (group `ipc-held`); `None` where the config has none.
    pub sleeping_held: Option<SleepingHeld>,
    pub e2e: e2e::Report,
    /// The event wait against spin-then-sleep on the expected arrival.
    pub spin: Vec<spin::SpinCase>,
    pub seconds: f64,
}

/// The second pass of the sleeping IPC cases, under the stack's wake-up latency limit.
#[derive(Debug, Clone, Serialize)]
pub struct SleepingHeld {
    /// The limit held (µs): the stack config's `[stack] cpu_wake_latency_us`.
    pub limit_us: u32,
    /// Why it could not be held (needs root), where it was not; then no `ipc-held` cases.
    pub refused: Option<String>,
}

/// The group of the sleeping IPC cases run holding the wake-up latency limit.
const HELD_GROUP: &str = "ipc-held";

/// The IPC cases of that pass: the three iceoryx2 events and the two bare wakes.
const SLEEPING_CASES: [&str; 5] = [
    "iox2-event",
    "iox2-socket-event",
    "iox2-semaphore-event",
    "pipe-wake",
    "futex-wake",
];

/// The payload sizes of `all`'s IPC cases.
const IPC_SIZES: [usize; 3] = [64, 1024, 65536];

/// What both IPC passes of `all` run with.
struct IpcArgs {
    round_trips: u64,
    polling_seconds: f64,
}

/// The sleeping cases again, holding the CPUs' wake-up latency at `limit_us` as the stack's
/// launcher holds it (configs/sim.toml: 0 µs): the floors and the bus's event under the limit
/// the flight loops run under. Their cases go into `cases` (group [`HELD_GROUP`]); where the
/// limit is refused, none, and the answer says why.
fn sleeping_cases_held(
    limit_us: u32,
    args: &IpcArgs,
    cases: &mut Vec<Case>,
) -> anyhow::Result<SleepingHeld> {
    let held = match auv_runtime::rt::CpuWakeLatency::hold(limit_us) {
        Ok(held) => held,
        Err(error) => {
            eprintln!("# the sleeping cases with the wake-up latency held: skipped ({error})");
            return Ok(SleepingHeld {
                limit_us,
                refused: Some(error.to_string()),
            });
        }
    };
    let only: Vec<String> = SLEEPING_CASES.iter().map(|&c| c.to_owned()).collect();
    let run = ipc::run(args.round_trips, &IPC_SIZES, args.polling_seconds, &only)?;
    drop(held);
    let suffix = held_suffix(limit_us);
    cases.extend(run.rows.iter().map(|r| {
        let mut c = case(HELD_GROUP, r, false);
        c.name.push_str(&suffix);
        c
    }));
    Ok(SleepingHeld {
        limit_us,
        refused: None,
    })
}

/// What the names of that pass's cases end with.
fn held_suffix(limit_us: u32) -> String {
    format!(", CPUs' wake-up latency held at {limit_us} µs")
}

fn ns(us: f64) -> u64 {
    (us * 1000.0).round() as u64
}

fn case(group: &str, row: &Row, is_loop: bool) -> Case {
    let size_bytes = row
        .case
        .rsplit_once(", ")
        .and_then(|(_, tail)| tail.strip_suffix(" B"))
        .and_then(|n| n.parse().ok());
    Case {
        group: group.to_owned(),
        name: row.case.clone(),
        size_bytes,
        samples: row.samples,
        p50_ns: ns(row.p50_us),
        p99_ns: ns(row.p99_us),
        p999_ns: ns(row.p999_us),
        max_ns: ns(row.max_us),
        deadline_misses: is_loop.then(|| {
            row.misses_per_million
                .map_or(0, |m| (m * row.samples as f64 / 1e6).round() as u64)
        }),
        cycles: is_loop.then_some(row.samples),
    }
}

fn first_line(text: &str, key: &str) -> Option<String> {
    text.lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_owned())
}

fn machine() -> Machine {
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "unknown".into());
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| first_line(&t, "model name"))
        .unwrap_or_else(|| "unknown".into());
    // Ask on a thread of its own, so this process keeps its scheduling.
    let rt = std::thread::spawn(|| {
        auv_runtime::rt::apply(&auv_runtime::rt::RtRequest {
            fifo_priority: Some(1),
            cpu: Some(0),
            mlockall: false,
        })
    })
    .join()
    .unwrap_or_default();
    Machine {
        kernel,
        cpu_model,
        cores: auv_runtime::rt::online_cpus(),
        sched_fifo_granted: rt.fifo_granted,
        pinning_granted: rt.affinity_granted,
        placement: String::new(),
        load: crate::report::machine_load(),
        cpu_wake_latency_us: auv_runtime::rt::cpu_wake_latency_now_us(),
    }
}

fn progress(step: usize, steps: usize, what: &str, started: Instant) {
    eprintln!(
        "[{step}/{steps}] {what} (at {:.0} s)",
        started.elapsed().as_secs_f64()
    );
}

/// A polled hand-over slower than this means the machine's CPUs take turns (a VM time slice),
/// and the polling figures measure the hypervisor, not the transports.
const POLLING_FLOOR_ARTEFACT_NS: u64 = 100_000;

/// Services that are not flight loops: the simulated world. (The ground link flies, so its
/// allocations count.)
const NOT_FLIGHT_SERVICES: [&str; 1] = ["sim"];

/// Whether a polling floor (the cache line, beside any size) took so long per hand-over that
/// the machine's CPUs take turns: then no polled case measures its transport.
fn polling_floor_artefact(report: &Report) -> bool {
    report.cases.iter().any(|c| {
        c.group == "ipc"
            && c.name.contains("shared cache line")
            && c.p50_ns > POLLING_FLOOR_ARTEFACT_NS
    })
}

/// The head of an IPC table, whose rows [`ipc_row`] writes.
const IPC_TABLE_HEADER: &str =
    "| case | samples | p50 | p99 | p99.9 | max | p99 ÷ floor |\n|---|---|---|---|---|---|---|\n";

/// One row of an IPC table: the case's percentiles and its p99 against `floor`'s.
fn ipc_row(md: &mut String, c: &Case, floor: Option<&Case>) -> std::fmt::Result {
    let ratio = match floor {
        Some(f) if f.name == c.name => "(floor)".to_owned(),
        Some(f) => format!("{:.2}", c.p99_ns as f64 / f.p99_ns.max(1) as f64),
        None => "-".to_owned(),
    };
    writeln!(
        md,
        "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {ratio} |",
        c.name,
        c.samples,
        c.p50_ns as f64 / 1e3,
        c.p99_ns as f64 / 1e3,
        c.p999_ns as f64 / 1e3,
        c.max_ns as f64 / 1e3
    )
}

/// The floor of the sleeping cases: of the two bare wakes measured between the same two
/// processes (a futex and a pipe), the one with the lower p99, so the targets are set against
/// the better of them.
fn wake_floor<'r>(report: &'r Report, group: &str) -> Option<&'r Case> {
    report
        .cases
        .iter()
        .filter(|c| {
            c.group == group
                && (c.name.starts_with("floor: pipe wake")
                    || c.name.starts_with("floor: futex wake"))
        })
        .min_by_key(|c| c.p99_ns)
}

/// Issue 9's targets, each computed from this run's figures: (target, measured, verdict).
fn targets(report: &Report) -> Vec<(String, String, String)> {
    let find = |name: &str| report.cases.iter().find(|c| c.name == name);
    let verdict = |met: bool| if met { "met" } else { "not met" }.to_owned();
    let mut rows = Vec::new();

    let artefact = polling_floor_artefact(report);
    let polling_verdict = |met: bool| {
        if artefact {
            "not measurable here".to_owned()
        } else {
            verdict(met)
        }
    };
    for size in IPC_SIZES {
        let Some(iox) = find(&format!("iceoryx2 pub-sub, receiver polling, {size} B")) else {
            continue;
        };
        let udp_name = if size > 65_507 {
            "UDP loopback, receiver polling (65507 B)".to_owned()
        } else {
            format!("UDP loopback, receiver polling, {size} B")
        };
        for (what, other) in [
            (
                "Unix datagram",
                find(&format!("Unix datagram socket, receiver polling, {size} B")),
            ),
            ("UDP", find(&udp_name)),
        ] {
            let Some(other) = other else { continue };
            let ratio = other.p99_ns as f64 / iox.p99_ns.max(1) as f64;
            rows.push((
                format!("polling, {size} B: iceoryx2 p99 ≥ 10 × lower than {what} polled"),
                format!(
                    "{what} {:.1} µs ÷ iceoryx2 {:.1} µs = {ratio:.2}",
                    other.p99_ns as f64 / 1e3,
                    iox.p99_ns as f64 / 1e3
                ),
                polling_verdict(ratio >= 10.0),
            ));
        }
        if let Some(floor) = find(&crate::ipc::cache_line_label(size)) {
            let ratio = iox.p99_ns as f64 / floor.p99_ns.max(1) as f64;
            // iceoryx2 without the bus, in the same turns: how much of the hand-over is
            // iceoryx2's own.
            let direct = find(&format!(
                "iceoryx2 pub-sub used directly (its own service, no bus), receiver polling, {size} B"
            ))
            .map(|direct| {
                format!(
                    " (iceoryx2 used directly, without the bus: {:.1} µs, {:.2})",
                    direct.p99_ns as f64 / 1e3,
                    direct.p99_ns as f64 / floor.p99_ns.max(1) as f64
                )
            })
            .unwrap_or_default();
            rows.push((
                format!(
                    "polling, {size} B: iceoryx2 p99 ≤ 3 × the shared cache line's (measured in turns with it)"
                ),
                format!(
                    "{:.1} µs ÷ {:.1} µs = {ratio:.2}{direct}",
                    iox.p99_ns as f64 / 1e3,
                    floor.p99_ns as f64 / 1e3
                ),
                polling_verdict(ratio <= 3.0),
            ));
        }
    }

    let held = report
        .sleeping_held
        .as_ref()
        .filter(|h| h.refused.is_none())
        .map(|h| h.limit_us);
    let passes = std::iter::once(("ipc", String::new(), String::new())).chain(held.map(|us| {
        (
            HELD_GROUP,
            held_suffix(us),
            format!(", the CPUs' wake-up latency held at {us} µs as the stack holds it"),
        )
    }));
    for (group, suffix, condition) in passes {
        let Some(floor) = wake_floor(report, group) else {
            continue;
        };
        let floor_name = if floor.name.starts_with("floor: futex") {
            "futex"
        } else {
            "pipe"
        };
        for size in IPC_SIZES {
            for (what, case) in [
                (
                    "the bus's futex event",
                    "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping",
                ),
                (
                    "iceoryx2's socket event (not the bus's)",
                    "iceoryx2 pub-sub + iceoryx2's socket event, receiver sleeping",
                ),
                (
                    "iceoryx2's semaphore event (not the bus's)",
                    "iceoryx2 pub-sub + iceoryx2's semaphore event, receiver sleeping",
                ),
            ] {
                let Some(iox) = find(&format!("{case}, {size} B{suffix}")) else {
                    continue;
                };
                let ratio = iox.p99_ns as f64 / floor.p99_ns.max(1) as f64;
                rows.push((
                    format!(
                        "sleeping, {size} B{condition}: iceoryx2 + {what} p99 ≤ 1.2 × the bare wake's"
                    ),
                    format!(
                        "{:.1} µs ÷ {:.1} µs ({floor_name} wake, the lower floor) = {ratio:.2}",
                        iox.p99_ns as f64 / 1e3,
                        floor.p99_ns as f64 / 1e3
                    ),
                    verdict(ratio <= 1.2),
                ));
            }
        }
    }

    for c in report
        .cases
        .iter()
        .filter(|c| c.group == "loop" && c.name.starts_with("runtime loop"))
    {
        let condition = c.name.trim_start_matches("runtime loop").trim_start();
        if !(condition.starts_with("100 Hz") || condition.starts_with("500 Hz")) {
            continue;
        }
        let Some(reference) = find(&format!("reference loop {condition}")) else {
            continue;
        };
        let ratio = c.p999_ns as f64 / reference.p999_ns.max(1) as f64;
        let (misses, reference_misses) = (
            c.deadline_misses.unwrap_or(0),
            reference.deadline_misses.unwrap_or(0),
        );
        rows.push((
            format!("loop {condition}: p99.9 ≤ 1.5 × the reference loop's, misses ≤ its"),
            format!(
                "p99.9 {:.1} ÷ {:.1} µs = {ratio:.2}; misses {misses} against {reference_misses} in {} cycles",
                c.p999_ns as f64 / 1e3,
                reference.p999_ns as f64 / 1e3,
                c.cycles.unwrap_or(0)
            ),
            verdict(ratio <= 1.5 && misses <= reference_misses),
        ));
    }

    let hops = report.e2e.bus_hops as f64;
    for phase in &report.e2e.phases {
        if let Some(chain) = phase.hops.iter().find(|h| h.case.ends_with(e2e::CHAIN)) {
            for (placement, bare) in [
                ("between CPUs", &report.e2e.bare_event_hop),
                ("on the chain's CPU", &report.e2e.bare_event_hop_same_cpu),
            ] {
                let ratio = chain.p99_us / bare.p99_us.max(1e-9);
                rows.push((
                    format!(
                        "end to end, {}: bus chain p99 ≤ {hops} hops × one bare event hop's p99 ({placement})",
                        phase.name
                    ),
                    format!(
                        "{:.1} µs = {ratio:.2} × {:.1} µs",
                        chain.p99_us, bare.p99_us
                    ),
                    verdict(ratio <= hops),
                ));
            }
        }
        let flight = phase
            .services
            .iter()
            .filter(|s| !NOT_FLIGHT_SERVICES.contains(&s.name.as_str()));
        let worst = flight.clone().max_by(|a, b| {
            a.allocs_per_cycle
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.allocs_per_cycle.unwrap_or(f64::INFINITY))
        });
        if let Some(worst) = worst {
            let allocs = worst.allocs_per_cycle.unwrap_or(f64::INFINITY);
            rows.push((
                format!(
                    "{}: zero heap allocations per cycle in every flight service",
                    phase.name
                ),
                format!(
                    "{} flight services; most: {} {}",
                    flight.count(),
                    worst.name,
                    worst
                        .allocs_per_cycle
                        .map_or_else(|| "(not reported)".to_owned(), |a| format!("{a:.3}"))
                ),
                verdict(allocs == 0.0),
            ));
        }
        if let Some(largest) = phase.services.iter().max_by_key(|s| s.rss_kib) {
            let bytes = largest.rss_kib * 1024;
            rows.push((
                format!("{}: every service under 10 MB resident", phase.name),
                format!(
                    "{} services; largest: {} {} KiB ({:.2} MB)",
                    phase.services.len(),
                    largest.name,
                    largest.rss_kib,
                    bytes as f64 / 1e6
                ),
                verdict(bytes < 10_000_000),
            ));
        }
    }
    rows
}

/// The markdown report and its plots (`<report stem>-<group>.svg` beside it).
fn write_report(report: &Report, path: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let us = |n: u64| n as f64 / 1000.0;
    let find = |name: &str| report.cases.iter().find(|c| c.name == name);
    let mut md = String::new();
    let m = &report.machine;
    writeln!(
        md,
        "# auv-bench all{}\n",
        if report.quick { " --quick" } else { "" }
    )?;
    if report.quick {
        writeln!(
            md,
            "**Quick run: every case briefly, to check the harness; the figures mean little.**\n"
        )?;
    }
    writeln!(
        md,
        "Machine: {} ({} cores), Linux {}; SCHED_FIFO {}, pinning {}; {}; {}; {}. Took {:.0} s.\n",
        m.cpu_model,
        m.cores,
        m.kernel,
        if m.sched_fifo_granted {
            "granted"
        } else {
            "refused"
        },
        if m.pinning_granted {
            "granted"
        } else {
            "refused"
        },
        m.placement,
        m.load,
        match m.cpu_wake_latency_us {
            // The kernel's default: no process asks for a limit.
            Some(us) if us >= 2_000_000_000 => {
                "no CPU wake-up latency limit held at the start (the kernel's default)".to_owned()
            }
            Some(us) => format!("the CPUs' wake-up latency held at {us} µs from the start"),
            None => "the CPU wake-up latency limit could not be read".to_owned(),
        },
        report.seconds
    )?;
    writeln!(
        md,
        "Latencies in µs; ratios are p99 (loops: p99.9) against the baseline named, measured in this run.\n"
    )?;

    writeln!(md, "## Targets (issue 9), from this run\n")?;
    if polling_floor_artefact(report) {
        writeln!(
            md,
            "The polling floor (a counter passed through one cache line) took over {} µs per hand-over: this machine's CPUs take turns, so every polled case measures the time slice, not the transport.\n",
            POLLING_FLOOR_ARTEFACT_NS / 1000
        )?;
    }
    writeln!(md, "| target | measured | verdict |")?;
    writeln!(md, "|---|---|---|")?;
    for (target, measured, verdict) in targets(report) {
        writeln!(md, "| {target} | {measured} | {verdict} |")?;
    }
    writeln!(md)?;

    writeln!(md, "## Loops: wake-up latency against the reference loop\n")?;
    let cyclictest_rows = report
        .cases
        .iter()
        .any(|c| c.group == "loop" && c.name.starts_with("cyclictest"));
    if cyclictest_rows {
        writeln!(
            md,
            "The cyclictest rows are rt-tests' cyclictest at the same rate, CPU, SCHED_FIFO priority, load and number of cycles, run once after each FIFO pair, with `--laptop`: by default it holds the CPUs' wake-up latency at 0 µs (idle CPUs poll), which the two loops do not; their ratio is against the reference loop too.\n"
        )?;
    } else {
        writeln!(
            md,
            "cyclictest (rt-tests) is not installed here, or could not run: no cyclictest rows.\n"
        )?;
    }
    writeln!(
        md,
        "The runtime loop and the reference loop run at once, in two threads on the same CPU with the same scheduling, the reference's wakes half a period after the runtime's, so that the machine's episodes of stalls fall on both alike; in blocks of {} cycles, each at a new phase within the period, so that neither loop keeps a phase where the machine's own periodic work falls; each loop starts its block as a service's loop starts, a period after a wake a period ahead.\n",
        loops::BLOCK_CYCLES
    )?;
    writeln!(
        md,
        "| case | cycles | p50 | p99 | p99.9 | max | misses | p99.9 ÷ reference |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    for c in report.cases.iter().filter(|c| c.group == "loop") {
        let reference = c
            .name
            .strip_prefix("runtime loop")
            .or_else(|| c.name.strip_prefix("cyclictest"))
            .and_then(|rest| find(&format!("reference loop {}", rest.trim_start())));
        let ratio = reference.map_or_else(
            || "(baseline)".to_owned(),
            |r| format!("{:.2}", c.p999_ns as f64 / r.p999_ns.max(1) as f64),
        );
        writeln!(
            md,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {ratio} |",
            c.name,
            c.cycles.unwrap_or(0),
            us(c.p50_ns),
            us(c.p99_ns),
            us(c.p999_ns),
            us(c.max_ns),
            c.deadline_misses.unwrap_or(0)
        )?;
    }

    writeln!(md, "\n## IPC: one-way latency against the floors\n")?;
    writeln!(
        md,
        "Polling cases against the shared cache line measured in turns with them ({} blocks each, per size); sleeping ones against the bare wake floor: the futex or the pipe wake, whichever has the lower p99 in this run.\n",
        crate::ipc::POLLED_BLOCKS
    )?;
    if !cfg!(feature = "zenoh") {
        writeln!(
            md,
            "Zenoh is not in this build: `cargo build --release -p auv-bench --features zenoh` adds it.\n"
        )?;
    }
    md.push_str(IPC_TABLE_HEADER);
    let cache_lines: Vec<&Case> = report
        .cases
        .iter()
        .filter(|c| c.group == "ipc" && c.name.contains("shared cache line"))
        .collect();
    let wake = wake_floor(report, "ipc");
    for c in report.cases.iter().filter(|c| c.group == "ipc") {
        let floor = if c.name.contains("sleeping") || c.name.contains("blocking") {
            wake
        } else if c.name.contains("shared cache line") {
            Some(c)
        } else {
            // The floor measured in turns with this size's polled cases (the UDP row at 64 KiB
            // carries 65,507 bytes: the floor beside the largest size); the crossbeam channel,
            // which has no size, against the first.
            let beside = |size: usize| {
                cache_lines
                    .iter()
                    .copied()
                    .find(|f| f.name == crate::ipc::cache_line_label(size))
            };
            match c.size_bytes {
                Some(size) => beside(size).or_else(|| cache_lines.last().copied()),
                None if c.name.contains("65507 B") => cache_lines.last().copied(),
                None => cache_lines.first().copied(),
            }
        };
        ipc_row(&mut md, c, floor)?;
    }

    match &report.sleeping_held {
        Some(SleepingHeld {
            limit_us,
            refused: None,
        }) => {
            writeln!(
                md,
                "\nThe sleeping cases again, holding the CPUs' wake-up latency at {limit_us} µs, as the stack's launcher holds it (`[stack] cpu_wake_latency_us`; an idle CPU polls instead of halting at 0), against the lower of the two bare wakes measured under the same limit:\n"
            )?;
            md.push_str(IPC_TABLE_HEADER);
            let wake = wake_floor(report, HELD_GROUP);
            for c in report.cases.iter().filter(|c| c.group == HELD_GROUP) {
                ipc_row(&mut md, c, wake)?;
            }
        }
        Some(SleepingHeld {
            limit_us,
            refused: Some(why),
        }) => writeln!(
            md,
            "\nThe stack holds the CPUs' wake-up latency at {limit_us} µs; holding it for the sleeping cases was refused here ({why}), so they ran once, without it.\n"
        )?,
        None => {}
    }

    writeln!(
        md,
        "\n## End to end: the simulated stack, IMU frame → actuator command\n"
    )?;
    let bare = &report.e2e.bare_event_hop;
    let bare_same = &report.e2e.bare_event_hop_same_cpu;
    let bare_cold = &report.e2e.bare_event_hop_cold;
    let wake_latency = match (
        report.e2e.cpu_wake_latency_us,
        report.e2e.cpu_wake_latency_held,
    ) {
        (Some(us), true) => format!(
            "The stack's launcher holds the CPUs' wake-up latency at {us} µs (`[stack] cpu_wake_latency_us`: an idle CPU does not enter a state slower to leave; at 0 it polls instead of halting), and the baselines were measured holding the same; the SCHED_IDLE phases below run on top of it. "
        ),
        (Some(us), false) => format!(
            "The config asks for the CPUs' wake-up latency held at {us} µs, which was refused here (/dev/cpu_dma_latency needs root): stack and baselines ran without it. "
        ),
        (None, _) => "No CPU wake-up latency limit in the config: stack and baselines wake CPUs from whatever idle state they chose. ".to_owned(),
    };
    writeln!(
        md,
        "{wake_latency}Baselines: {} p99 {:.1} µs; {} p99 {:.1} µs; {} p99 {:.1} µs (the caches as a stage finds them when it wakes 10 ms after its last cycle, other services run in between). The bus chain has {} hops; configs/sim.toml runs all of it on CPU 1. Phases, one stack: idle; idle with a SCHED_IDLE spinner on the chain's CPU, then on every CPU, which keeps those CPUs from halting between cycles (on a VM, from handing their physical core back) at the cost of the whole CPU, and otherwise runs only when nothing else would; loaded, a normal-priority spinner on every CPU.\n",
        bare.case,
        bare.p99_us,
        bare_same.case,
        bare_same.p99_us,
        bare_cold.case,
        bare_cold.p99_us,
        report.e2e.bus_hops
    )?;
    writeln!(
        md,
        "| hop | samples | p50 | p99 | p99.9 | max | p99 ÷ bare hop between CPUs | p99 ÷ bare hop on one CPU | p99 ÷ cold bare hop on one CPU |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
    for h in [bare, bare_same, bare_cold] {
        writeln!(
            md,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | | | |",
            h.case, h.samples, h.p50_us, h.p99_us, h.p999_us, h.max_us
        )?;
    }
    for p in &report.e2e.phases {
        for h in &p.hops {
            writeln!(
                md,
                "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} |",
                h.case,
                h.samples,
                h.p50_us,
                h.p99_us,
                h.p999_us,
                h.max_us,
                h.p99_us / bare.p99_us.max(1e-9),
                h.p99_us / bare_same.p99_us.max(1e-9),
                h.p99_us / bare_cold.p99_us.max(1e-9)
            )?;
        }
    }
    writeln!(md)?;
    for p in &report.e2e.phases {
        let row = |suffix: &str| p.hops.iter().find(|h| h.case.contains(suffix));
        if let (Some(chain), Some(waiting), Some(working)) = (
            row(e2e::CHAIN),
            row("bus chain, waiting"),
            row("bus chain, working"),
        ) {
            writeln!(
                md,
                "- {}: bus chain p99 {:.1} µs; its three waits together p99 {:.1} µs = {:.2} × one bare hop on the chain's CPU ({} hops: {}×), {:.2} × one cold bare hop; its three stages' work together p99 {:.1} µs{}.",
                p.name,
                chain.p99_us,
                waiting.p99_us,
                waiting.p99_us / bare_same.p99_us.max(1e-9),
                report.e2e.bus_hops,
                report.e2e.bus_hops,
                waiting.p99_us / bare_cold.p99_us.max(1e-9),
                working.p99_us,
                p.idle_pollers.as_ref().map_or_else(String::new, |pollers| format!(
                    "; the SCHED_IDLE spinners that kept CPU {:?} out of idle used {:.0} % of a CPU",
                    pollers.cpus, pollers.cpu_percent
                ))
            )?;
        }
    }
    writeln!(
        md,
        "\nPer service: \"early wake missed\" is the share of a data-triggered stage's samples that came before its early wake (`prewake_us`, from its health counters `prewake_missed` and `cycles`): those found the stage as a plain event wait does, without what the early wake had warmed."
    )?;
    for p in &report.e2e.phases {
        writeln!(md, "\n{}: per service\n", p.name)?;
        writeln!(
            md,
            "| service | rate Hz | CPU µs/cycle | RSS KiB | PSS KiB | private KiB | misses | allocations/cycle | early wake missed |"
        )?;
        writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
        for s in &p.services {
            writeln!(
                md,
                "| {} | {:.1} | {:.1} | {} | {} | {} | {} | {} | {} |",
                s.name,
                s.rate_hz,
                s.cpu_us_per_cycle,
                s.rss_kib,
                s.pss_kib,
                s.rss_anon_kib,
                s.deadline_misses,
                s.allocs_per_cycle
                    .map_or_else(|| "-".to_owned(), |a| format!("{a:.3}")),
                s.early_wake_missed_percent
                    .map_or_else(|| "-".to_owned(), |m| format!("{m:.1} %"))
            )?;
        }
    }

    writeln!(
        md,
        "\n## Spin-then-sleep: what waiting on the expected arrival would buy\n"
    )?;
    writeln!(
        md,
        "A {} Hz publisher in another process; the receiver sleeps on the event (as the flight loops do) or sleeps until a margin before the expected arrival and then spins. Latency from the send stamp; CPU of the receiving thread.\n",
        1_000_000_000 / spin::PERIOD_NS
    )?;
    writeln!(
        md,
        "| case | samples | p50 | p99 | p99.9 | max | p99 ÷ event | CPU µs/sample | CPU % | fallbacks |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|")?;
    let event_p99 = report.spin.first().map_or(1.0, |c| c.row.p99_us.max(1e-9));
    for c in &report.spin {
        writeln!(
            md,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} | {:.2} | {} |",
            c.row.case,
            c.row.samples,
            c.row.p50_us,
            c.row.p99_us,
            c.row.p999_us,
            c.row.max_us,
            c.row.p99_us / event_p99,
            c.cpu_us_per_sample,
            c.cpu_percent,
            c.fallbacks
        )?;
    }

    // Plots: latency by percentile, one line per case, log scale.
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("report")
        .to_owned();
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut plots = Vec::new();
    let e2e_cases: Vec<Case> = report
        .e2e
        .phases
        .iter()
        .flat_map(|p| p.hops.iter())
        // The waiting/working split is in the table; the plot keeps the hops.
        .filter(|row| !row.case.contains(", waiting") && !row.case.contains(", working"))
        .chain([bare, bare_same])
        .map(|row| case("e2e", row, false))
        .collect();
    writeln!(md, "\n## Plots\n")?;
    for (group, cases) in [
        (
            "loop",
            report
                .cases
                .iter()
                .filter(|c| c.group == "loop")
                .cloned()
                .collect::<Vec<_>>(),
        ),
        (
            "ipc",
            report
                .cases
                .iter()
                .filter(|c| c.group == "ipc")
                .cloned()
                .collect(),
        ),
        ("e2e", e2e_cases),
        (
            "spin",
            report
                .cases
                .iter()
                .filter(|c| c.group == "spin")
                .cloned()
                .collect(),
        ),
    ] {
        let file = dir.join(format!("{stem}-{group}.svg"));
        std::fs::write(&file, percentile_plot(group, &cases))?;
        writeln!(
            md,
            "![{group}: latency by percentile]({})\n",
            file.file_name().and_then(|f| f.to_str()).unwrap_or("")
        )?;
        plots.push(file);
    }
    std::fs::write(path, md)?;
    Ok(plots)
}

/// An SVG of latency (log µs) at p50, p99, p99.9 and max, one polyline per case.
fn percentile_plot(title: &str, cases: &[Case]) -> String {
    let (w, h, left, right, top, bottom) = (900.0, 520.0, 70.0, 330.0, 30.0, 40.0);
    let plot_w = w - left - right;
    let plot_h = h - top - bottom;
    let values: Vec<f64> = cases
        .iter()
        .flat_map(|c| [c.p50_ns, c.p99_ns, c.p999_ns, c.max_ns])
        .map(|n| (n.max(1) as f64 / 1000.0).max(0.01))
        .collect();
    let lo = values
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .log10()
        .floor();
    let hi = values
        .iter()
        .copied()
        .fold(0.01f64, f64::max)
        .log10()
        .ceil()
        .max(lo + 1.0);
    let y = |us: f64| top + plot_h * (1.0 - (us.max(0.01).log10() - lo) / (hi - lo));
    let x = |i: usize| left + plot_w * i as f64 / 3.0;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"18\" font-size=\"14\">{title}: latency (µs, log scale) by percentile</text>\n"
    );
    for decade in (lo as i32)..=(hi as i32) {
        let yy = y(10f64.powi(decade));
        let _ = writeln!(
            svg,
            "<line x1=\"{left}\" y1=\"{yy:.1}\" x2=\"{:.1}\" y2=\"{yy:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            left + plot_w,
            left - 6.0,
            yy + 4.0,
            10f64.powi(decade)
        );
    }
    for (i, label) in ["p50", "p99", "p99.9", "max"].iter().enumerate() {
        let _ = writeln!(
            svg,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{label}</text>",
            x(i),
            h - 15.0
        );
    }
    const COLOURS: [&str; 10] = [
        "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
        "#bcbd22", "#17becf",
    ];
    for (k, c) in cases.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let dash = if k >= COLOURS.len() {
            " stroke-dasharray=\"4 3\""
        } else {
            ""
        };
        let points: Vec<String> = [c.p50_ns, c.p99_ns, c.p999_ns, c.max_ns]
            .iter()
            .enumerate()
            .map(|(i, n)| format!("{:.1},{:.1}", x(i), y(*n as f64 / 1000.0)))
            .collect();
        let _ = writeln!(
            svg,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"{dash}/>\
             <text x=\"{:.1}\" y=\"{:.1}\" fill=\"{colour}\">{}</text>",
            points.join(" "),
            w - right + 10.0,
            top + 12.0 + 13.0 * k as f64,
            escape(&c.name)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn run(
    quick: bool,
    round_trips: u64,
    polling_seconds: f64,
    config: &Path,
    json: Option<&Path>,
    report_path: Option<&Path>,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let steps = 4;
    let mut machine = machine();
    let mut cases = Vec::new();
    progress(
        1,
        steps,
        "loop: the runtime's loops against the reference loop",
        started,
    );
    let rows = loops::run(&loops::LoopOptions {
        seconds: if quick { 0.3 } else { 8.0 },
        min_cycles: if quick { 10 } else { 3000 },
        rates_hz: vec![100, 500, 1000],
        fifo_priority: 80,
    })?;
    cases.extend(rows.iter().map(|r| case("loop", r, true)));
    progress(
        2,
        steps,
        "ipc: iceoryx2 against the alternatives and the floors",
        started,
    );
    let ipc_args = IpcArgs {
        round_trips: if quick { 500 } else { round_trips },
        polling_seconds: if quick { 2.0 } else { polling_seconds },
    };
    let ipc = ipc::run(
        ipc_args.round_trips,
        &IPC_SIZES,
        ipc_args.polling_seconds,
        &[],
    )?;
    machine.placement = ipc.placement;
    cases.extend(ipc.rows.iter().map(|r| case("ipc", r, false)));
    let sleeping_held = match auv_launcher::config::StackConfig::load(config)?
        .settings
        .cpu_wake_latency_us
    {
        Some(limit_us) => Some(sleeping_cases_held(limit_us, &ipc_args, &mut cases)?),
        None => None,
    };
    progress(
        3,
        steps,
        "e2e: the simulated stack, idle and loaded",
        started,
    );
    let e2e = if quick {
        e2e::measure(5.0, config, 2_000)?
    } else {
        e2e::measure(30.0, config, 20_000)?
    };
    progress(
        4,
        steps,
        "spin: the event wait against spin-then-sleep",
        started,
    );
    let spin = spin::measure(if quick { 0.5 } else { 20.0 })?;
    crate::interrupt::check()?;
    cases.extend(spin.iter().map(|c| case("spin", &c.row, false)));
    let report = Report {
        quick,
        machine,
        cases,
        sleeping_held,
        e2e,
        spin,
        seconds: started.elapsed().as_secs_f64(),
    };
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("# report written to {}", path.display());
    }
    if let Some(path) = report_path {
        let plots = write_report(&report, path)?;
        println!(
            "# markdown report written to {} (plots: {})",
            path.display(),
            plots
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    eprintln!("[done] {:.0} s", report.seconds);
    Ok(())
}
