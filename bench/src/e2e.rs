//! `auv-bench e2e`: the whole simulated stack (`configs/sim.toml`), from an IMU frame's arrival
//! to the actuator command written, per hop and end to end, in four phases of one stack: idle;
//! idle with a SCHED_IDLE spinner keeping the chain's CPU from halting between cycles, then
//! every CPU (what an `idle=poll` would buy, and the CPU it takes); and with every CPU loaded
//! by a normal-priority spinner. CPU time per cycle and resident memory of every service.
//!
//! The hops come from the headers the chain already carries: every message behind one IMU
//! frame has that frame's arrival as its `origin_ns`, and each publisher stamps `sent_ns`:
//!
//! - driver: IMU frame arrival → `sensor/imu` sent (serial read, parse, publish);
//! - estimator: `sensor/imu` sent → `nav/state` sent (its wake-up and the filter step);
//! - control: `nav/state` sent → `control/setpoint` sent;
//! - actuators: `control/setpoint` sent → both commands written (`actuator/state` stamp);
//! - the bus chain: `sensor/imu` sent → written (the three bus hops together);
//! - each bus stage split into waiting (its input sent → its loop's cycle began: the wake-up
//!   and any wait for the CPU) and working (cycle began → its output sent), from the output's
//!   `cycle_elapsed_ns`; and the chain's three waits and three works together;
//! - end to end: `actuator/state.e2e_latency_ns` (frame arrival → written).
//!
//! `origin_ns` is the arrival of the frame's first byte, so the driver's hop holds the frame's
//! time on the wire (an Xsens MTData2 frame at 115200 baud: about 5 ms), which no software
//! can shorten.
//!
//! The bench reads the four topics with listener-less subscribers (as the flight recorder
//! does), so it adds no wake-up to the chain. The figures to compare with: one bare iceoryx2
//! event hop between two processes (`bench ipc`'s sleeping case), measured in the same run
//! before the stack starts, three times: between the two CPUs; with both processes on CPU 1,
//! where configs/sim.toml runs the whole chain (IMU driver, estimator, control, actuators);
//! and on CPU 1 with the caches flushed before each round trip (twice the largest cache
//! written), as a stage finds them when it wakes 10 ms after its last cycle with the other
//! services run in between. The bus chain has three hops.

use crate::ipc;
use crate::report::{self, Row};
use crate::stack::{ProcessCounters, Stopped, cpu_ticks, process_counters, sibling, status, up};
use anyhow::Context;
use auv_runtime::{Bus, Domain, monotonic_ns};
use hdrhistogram::Histogram;
use ipc_types::Health;
use ipc_types::topics::{ACTUATORS, HEALTH, IMU, NAV_STATE, SETPOINT};
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The rows of a phase. Each bus stage's hop (its input sent → its output sent) splits into
/// waiting (input sent → its loop's cycle began: the wake-up, and any wait for the CPU) and
/// working (cycle began → output sent), from `Header::cycle_elapsed_ns` of the output.
const HOPS: [&str; 14] = [
    "driver (frame's first byte → published)",
    "estimator",
    "estimator, waiting (IMU sent → its cycle began)",
    "estimator, working (cycle began → nav/state sent)",
    "control",
    "control, waiting (nav/state sent → its cycle began)",
    "control, working (cycle began → setpoint sent)",
    "actuators",
    "actuators, waiting (setpoint sent → its cycle began)",
    "actuators, working (cycle began → written)",
    CHAIN,
    "bus chain, waiting (its three waits together)",
    "bus chain, working (its three stages' work together)",
    "end to end (first byte → written)",
];

/// The row of the whole bus chain.
pub const CHAIN: &str = "bus chain (IMU published → written)";

/// Indices into [`HOPS`].
mod hop {
    pub const DRIVER: usize = 0;
    pub const ESTIMATOR: usize = 1;
    pub const CONTROL: usize = 4;
    pub const ACTUATORS: usize = 7;
    pub const CHAIN: usize = 10;
    pub const CHAIN_WAITING: usize = 11;
    pub const CHAIN_WORKING: usize = 12;
    pub const END_TO_END: usize = 13;
}

/// The bus hops of the chain (driver → estimator → control → actuators), each a wake-up.
pub const BUS_HOPS: u64 = 3;

/// One service over one phase.
#[derive(Debug, Clone, Serialize)]
pub struct ServiceCost {
    pub name: String,
    pub rate_hz: f64,
    /// CPU time (user + system) per loop cycle (µs).
    pub cpu_us_per_cycle: f64,
    /// CPU share of one core (%).
    pub cpu_percent: f64,
    /// Resident memory: all of it, the private part (heap, stacks), and the shared memory of
    /// the bus mapped in (the same pages in every process that maps them).
    pub rss_kib: u64,
    pub rss_anon_kib: u64,
    pub rss_shmem_kib: u64,
    /// Proportional set size: each shared page (libc, the bus) divided among the processes
    /// that map it, so the services' figures add up to what they take together.
    pub pss_kib: u64,
    pub deadline_misses: u64,
    /// Heap allocations per loop cycle over the window (every thread of the process), from its
    /// health's `heap_allocs` and `cycles`; `None` without the counting allocator.
    pub allocs_per_cycle: Option<f64>,
    /// Of the samples over the window that had a predicted arrival (`--prewake-us`), the share
    /// that came before their early wake (%): from the health counters `prewake_missed` and
    /// `cycles`. Such a sample finds its stage as a plain event wait does, without what the
    /// early wake had warmed. `None` for a service that does not wake early.
    pub early_wake_missed_percent: Option<f64>,
    /// Page faults (minor and major, every thread) over the window: none once a locked
    /// process's loop has touched what it uses (`auv_runtime::rt::lock_memory`).
    pub page_faults: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Phase {
    pub name: String,
    pub seconds: f64,
    pub hops: Vec<Row>,
    pub services: Vec<ServiceCost>,
    /// Chains seen whole (all four messages of one IMU frame).
    pub chains: u64,
    /// The SCHED_IDLE spinners that kept CPUs out of idle in this phase; `None` in the others.
    pub idle_pollers: Option<IdlePollers>,
}

/// SCHED_IDLE spinners, one per CPU named, over one phase.
#[derive(Debug, Clone, Serialize)]
pub struct IdlePollers {
    pub cpus: Vec<usize>,
    /// Their CPU time over the phase, together, in % of one CPU.
    pub cpu_percent: f64,
}

/// Where configs/sim.toml runs the whole bus chain (IMU driver, estimator, control, actuators).
const CHAIN_CPU: usize = 1;

/// This binary's `burn`, one process per CPU in `cpus` (pinned there; under SCHED_IDLE with
/// `sched_idle`), killed when dropped.
fn spinners(bench: &Path, cpus: &[usize], sched_idle: bool) -> anyhow::Result<Vec<Stopped>> {
    cpus.iter()
        .map(|cpu| {
            let mut command = Command::new(bench);
            command.args(["burn", "--cpu", &cpu.to_string()]);
            if sched_idle {
                command.arg("--sched-idle");
            }
            command
                .stdout(Stdio::null())
                .spawn()
                .map(|c| Stopped(c, libc::SIGKILL))
        })
        .collect::<Result<_, _>>()
        .context("cannot start the spinners")
}

/// `sysconf(_SC_CLK_TCK)`: the unit of `/proc/PID/stat`'s CPU times.
fn clock_ticks_per_second() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if ticks > 0 { ticks as f64 } else { 100.0 }
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Between the two CPUs (this side on CPU 1, the peer on CPU 0).
    pub bare_event_hop: Row,
    /// Both processes on CPU 1, where the chain runs.
    pub bare_event_hop_same_cpu: Row,
    /// Both on CPU 1, the caches flushed before each round trip (`cold_flush_bytes` written):
    /// what a stage's wake costs when its loop last ran 10 ms and many other processes ago.
    pub bare_event_hop_cold: Row,
    pub cold_flush_bytes: usize,
    /// The stack config's `[stack] cpu_wake_latency_us`, held for the bare hops as the
    /// launcher holds it for the stack, and whether it was granted.
    pub cpu_wake_latency_us: Option<u32>,
    pub cpu_wake_latency_held: bool,
    pub bus_hops: u64,
    pub phases: Vec<Phase>,
    pub load: String,
}

/// A `/proc/PID/status` field in KiB (`VmRSS`, `RssAnon`, `RssShmem`).
fn status_kib(pid: u64, field: &str) -> Option<u64> {
    proc_kib(pid, "status", field)
}

/// A field in KiB of `/proc/PID/<file>`.
fn proc_kib(pid: u64, file: &str, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/{file}")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

/// The latest health of every service heard within `wait`.
fn healths(
    subscriber: &auv_runtime::Subscriber<Health>,
    wait: Duration,
) -> anyhow::Result<HashMap<String, Health>> {
    let mut latest = HashMap::new();
    let start = Instant::now();
    while start.elapsed() < wait {
        while let Some(h) = subscriber.receive()? {
            latest.insert(h.service.as_str().to_owned(), *h);
        }
        crate::interrupt::sleep(Duration::from_millis(10))?;
    }
    Ok(latest)
}

/// A health counter's increase per loop cycle between two health reports of one service;
/// `None` where either report lacks it (allocations: without the counting allocator; early
/// wakes: a service that does not wake early).
fn counter_per_cycle(before: Option<&Health>, after: Option<&Health>, name: &str) -> Option<f64> {
    after?.counter_per_cycle_since(before?, name)
}

/// The messages of one IMU frame seen so far: their `sent_ns`.
#[derive(Debug, Default, Clone, Copy)]
struct Chain {
    imu_sent_ns: u64,
    nav_sent_ns: u64,
    /// How long the estimator's cycle had run when it sent `nav/state`.
    nav_elapsed_ns: u64,
    setpoint_sent_ns: u64,
    setpoint_elapsed_ns: u64,
}

/// One stage of a whole chain: (hop, waiting, working) from its input's send to its output
/// (`end_ns`), of which its cycle had run `working_ns`.
fn stage(input_sent_ns: u64, end_ns: u64, working_ns: u64) -> [u64; 3] {
    let hop = end_ns.saturating_sub(input_sent_ns);
    let working = working_ns.min(hop);
    [hop, hop - working, working]
}

fn phase(
    auv: &Path,
    domain_name: &str,
    bus: &Bus,
    name: &str,
    seconds: f64,
) -> anyhow::Result<Phase> {
    let imu = bus.recording_subscriber(IMU)?;
    let nav = bus.recording_subscriber(NAV_STATE)?;
    let setpoint = bus.recording_subscriber(SETPOINT)?;
    let actuators = bus.recording_subscriber(ACTUATORS)?;
    let mut hists: Vec<Histogram<u64>> = HOPS.iter().map(|_| report::histogram()).collect();
    let mut chains: HashMap<u64, Chain> = HashMap::with_capacity(1024);
    let health = bus.subscriber(HEALTH)?;
    let health_before = healths(&health, Duration::from_millis(400))?;
    let before = status(auv, domain_name).context("no status")?;
    let counters_before: HashMap<String, ProcessCounters> = before
        .iter()
        .filter_map(|r| {
            let pid = r["pid"].as_u64()?;
            Some((r["name"].as_str()?.to_owned(), process_counters(pid)?))
        })
        .collect();
    let start = Instant::now();
    let mut whole = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        while let Some(s) = imu.receive()? {
            chains.entry(s.header.origin_ns).or_default().imu_sent_ns = s.header.sent_ns;
            hists[hop::DRIVER]
                .saturating_record(s.header.sent_ns.saturating_sub(s.header.origin_ns).max(1));
        }
        while let Some(s) = nav.receive()? {
            if let Some(c) = chains.get_mut(&s.header.origin_ns) {
                c.nav_sent_ns = s.header.sent_ns;
                c.nav_elapsed_ns = u64::from(s.header.cycle_elapsed_ns);
            }
        }
        while let Some(s) = setpoint.receive()? {
            if let Some(c) = chains.get_mut(&s.header.origin_ns) {
                c.setpoint_sent_ns = s.header.sent_ns;
                c.setpoint_elapsed_ns = u64::from(s.header.cycle_elapsed_ns);
            }
        }
        while let Some(s) = actuators.receive()? {
            if s.e2e_latency_ns == 0 {
                continue;
            }
            hists[hop::END_TO_END].saturating_record(s.e2e_latency_ns.max(1));
            if let Some(c) = chains.remove(&s.header.origin_ns)
                && c.imu_sent_ns > 0
                && c.nav_sent_ns >= c.imu_sent_ns
                && c.setpoint_sent_ns >= c.nav_sent_ns
            {
                whole += 1;
                // The actuators' cycle ran on after the write until it sent its state.
                let written_ns = s.header.stamp_ns;
                let actuators_working = u64::from(s.header.cycle_elapsed_ns)
                    .saturating_sub(s.header.sent_ns.saturating_sub(written_ns));
                let stages = [
                    (
                        hop::ESTIMATOR,
                        stage(c.imu_sent_ns, c.nav_sent_ns, c.nav_elapsed_ns),
                    ),
                    (
                        hop::CONTROL,
                        stage(c.nav_sent_ns, c.setpoint_sent_ns, c.setpoint_elapsed_ns),
                    ),
                    (
                        hop::ACTUATORS,
                        stage(c.setpoint_sent_ns, written_ns, actuators_working),
                    ),
                ];
                let (mut waiting, mut working) = (0, 0);
                for (first, figures) in stages {
                    for (row, ns) in figures.into_iter().enumerate() {
                        hists[first + row].saturating_record(ns.max(1));
                    }
                    waiting += figures[1];
                    working += figures[2];
                }
                hists[hop::CHAIN]
                    .saturating_record(written_ns.saturating_sub(c.imu_sent_ns).max(1));
                hists[hop::CHAIN_WAITING].saturating_record(waiting.max(1));
                hists[hop::CHAIN_WORKING].saturating_record(working.max(1));
            }
        }
        // Frames whose chain never completed (a setpoint built on an older state) go after 1 s.
        let now = monotonic_ns();
        chains.retain(|origin, _| now.saturating_sub(*origin) < 1_000_000_000);
        crate::interrupt::sleep(Duration::from_millis(5))?;
    }
    let window_s = start.elapsed().as_secs_f64();
    let after = status(auv, domain_name).context("no status")?;
    let health_after = healths(&health, Duration::from_millis(400))?;
    let hz = clock_ticks_per_second();
    let misses_before: HashMap<String, u64> = before
        .iter()
        .filter_map(|r| {
            Some((
                r["name"].as_str()?.to_owned(),
                r["deadline_misses"].as_u64()?,
            ))
        })
        .collect();
    let services = after
        .iter()
        .filter_map(|r| {
            let name = r["name"].as_str()?.to_owned();
            let pid = r["pid"].as_u64()?;
            let rate_hz = r["rate_hz"].as_f64().unwrap_or(0.0);
            let (now, then) = (process_counters(pid)?, counters_before.get(&name)?);
            let used_s = now.cpu_ticks.saturating_sub(then.cpu_ticks) as f64 / hz;
            Some(ServiceCost {
                cpu_us_per_cycle: if rate_hz > 0.0 {
                    used_s * 1e6 / (rate_hz * window_s)
                } else {
                    0.0
                },
                cpu_percent: 100.0 * used_s / window_s,
                rss_kib: status_kib(pid, "VmRSS").unwrap_or(0),
                rss_anon_kib: status_kib(pid, "RssAnon").unwrap_or(0),
                rss_shmem_kib: status_kib(pid, "RssShmem").unwrap_or(0),
                pss_kib: proc_kib(pid, "smaps_rollup", "Pss").unwrap_or(0),
                deadline_misses: r["deadline_misses"]
                    .as_u64()
                    .unwrap_or(0)
                    .saturating_sub(misses_before.get(&name).copied().unwrap_or(0)),
                allocs_per_cycle: counter_per_cycle(
                    health_before.get(&name),
                    health_after.get(&name),
                    "heap_allocs",
                ),
                early_wake_missed_percent: counter_per_cycle(
                    health_before.get(&name),
                    health_after.get(&name),
                    "prewake_missed",
                )
                .map(|share| 100.0 * share),
                page_faults: now.page_faults.saturating_sub(then.page_faults),
                rate_hz,
                name,
            })
        })
        .collect();
    let hops = HOPS
        .iter()
        .zip(&hists)
        .map(|(hop, h)| Row::from_histogram(format!("{name}: {hop}"), h, None))
        .collect();
    Ok(Phase {
        name: name.to_owned(),
        seconds: window_s,
        hops,
        services,
        chains: whole,
        idle_pollers: None,
    })
}

pub fn run(seconds: f64, config: &Path, json: Option<&Path>) -> anyhow::Result<()> {
    let report = measure(seconds, config, 20_000)?;
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("# report written to {}", path.display());
    }
    Ok(())
}

/// Runs the stack, measures both phases, prints the tables; the bare hop over
/// `hop_round_trips` round trips first.
pub fn measure(seconds: f64, config: &Path, hop_round_trips: u64) -> anyhow::Result<Report> {
    // The stack's services pin themselves as configured; one left unpinned must not inherit a
    // pin of this process.
    auv_runtime::rt::allow_all_cpus();
    let auv = sibling("auv")?;
    let bench = std::env::current_exe()?;
    println!("# auv-bench e2e: {seconds} s per phase after every service is ready");
    println!("# {}", report::machine_load());
    // The launcher holds the config's wake-up latency limit while the stack runs; the bare
    // hops it is compared with are measured under the same limit (until this returns).
    let cpu_wake_latency_us = auv_launcher::config::StackConfig::load(config)?
        .settings
        .cpu_wake_latency_us;
    let wake_latency = match cpu_wake_latency_us.map(auv_runtime::rt::CpuWakeLatency::hold) {
        None => {
            println!("# no CPU wake-up latency limit in {}", config.display());
            None
        }
        Some(Ok(held)) => {
            println!(
                "# the CPUs' wake-up latency held at {} µs for the bare hops, as the stack's launcher holds it ({})",
                held.limit_us(),
                config.display()
            );
            Some(held)
        }
        Some(Err(error)) => {
            println!(
                "# cannot hold the CPUs' wake-up latency ({error}): neither can the stack's launcher"
            );
            None
        }
    };
    let (hop, placed_across) = ipc::event_hop(hop_round_trips, 1, 0, 0)?;
    crate::interrupt::check()?;
    let bare_event_hop = Row::from_histogram(
        "bare iceoryx2 event hop, CPU 1 → CPU 0 (bench ipc, 128 B)",
        &hop,
        None,
    );
    let (hop, placed_same) = ipc::event_hop(hop_round_trips, 1, 1, 0)?;
    crate::interrupt::check()?;
    let bare_event_hop_same_cpu = Row::from_histogram(
        "bare iceoryx2 event hop, both on CPU 1 as the chain (128 B)",
        &hop,
        None,
    );
    // Each flush writes tens of MiB (milliseconds): a tenth of the round trips.
    let cold_flush_bytes = ipc::cache_flush_bytes();
    let (hop, placed_cold) =
        ipc::event_hop((hop_round_trips / 10).max(100), 1, 1, cold_flush_bytes)?;
    crate::interrupt::check()?;
    let bare_event_hop_cold = Row::from_histogram(
        format!(
            "bare iceoryx2 event hop, both on CPU 1, caches flushed before each ({} MiB written) (128 B)",
            cold_flush_bytes >> 20
        ),
        &hop,
        None,
    );
    if !(placed_across && placed_same && placed_cold) {
        println!("# the bare hops did not run where they were pinned: compare with care");
    }
    let domain_name = format!("bench-e2e-{}", std::process::id());
    let domain = Domain::new(&domain_name)?;
    let stack = up(&auv, &domain_name, config)?;
    let bus = Bus::open(&domain, "auv-bench-e2e")?;
    let mut phases = vec![phase(&auv, &domain_name, &bus, "idle", seconds)?];
    // What keeping CPUs out of idle buys: a SCHED_IDLE spinner runs only when nothing else
    // would, so the CPU never halts (on a VM, never gives its physical core back), at the
    // cost of the whole CPU.
    let cpus = auv_runtime::rt::online_cpus();
    let chain_cpu = if cpus >= 2 { CHAIN_CPU } else { 0 };
    for (name, polled) in [
        (
            format!("idle, CPU {chain_cpu} polled when idle"),
            vec![chain_cpu],
        ),
        (
            "idle, every CPU polled when idle".to_owned(),
            (0..cpus).collect(),
        ),
    ] {
        if cpus < 2 && polled.len() > 1 {
            continue;
        }
        let mut pollers = spinners(&bench, &polled, true)?;
        crate::interrupt::sleep(Duration::from_secs(1))?;
        for poller in &mut pollers {
            if let Some(exit) = poller.0.try_wait()? {
                anyhow::bail!("the SCHED_IDLE spinner ended ({exit}): see its error above");
            }
            // SAFETY: reads the policy of our own child, which is alive (just checked).
            let policy = unsafe { libc::sched_getscheduler(poller.0.id() as libc::pid_t) };
            anyhow::ensure!(
                policy == libc::SCHED_IDLE,
                "the idle spinner runs with policy {policy}, not SCHED_IDLE"
            );
        }
        println!("# {name}: a SCHED_IDLE spinner on CPU {polled:?}");
        let ticks_before: Vec<u64> = pollers
            .iter()
            .filter_map(|p| cpu_ticks(p.0.id().into()))
            .collect();
        let started = Instant::now();
        let mut measured = phase(&auv, &domain_name, &bus, &name, seconds)?;
        let ticks_after: Vec<u64> = pollers
            .iter()
            .filter_map(|p| cpu_ticks(p.0.id().into()))
            .collect();
        let elapsed_s = started.elapsed().as_secs_f64();
        let ticks: u64 = ticks_after
            .iter()
            .sum::<u64>()
            .saturating_sub(ticks_before.iter().sum());
        measured.idle_pollers = Some(IdlePollers {
            cpus: polled,
            cpu_percent: 100.0 * ticks as f64 / clock_ticks_per_second() / elapsed_s.max(1e-9),
        });
        phases.push(measured);
    }
    {
        let _spinners = spinners(&bench, &(0..cpus).collect::<Vec<_>>(), false)?;
        crate::interrupt::sleep(Duration::from_secs(1))?;
        println!("# loaded: {cpus} normal-priority spinners, one per CPU");
        phases.push(phase(&auv, &domain_name, &bus, "loaded", seconds)?);
    }
    drop(bus);
    drop(stack);

    report::print_header();
    report::print_row(&bare_event_hop);
    report::print_row(&bare_event_hop_same_cpu);
    report::print_row(&bare_event_hop_cold);
    for p in &phases {
        for row in &p.hops {
            report::print_row(row);
        }
        let chain = &p.hops[hop::CHAIN];
        let (waiting, working) = (&p.hops[hop::CHAIN_WAITING], &p.hops[hop::CHAIN_WORKING]);
        println!(
            "# {}: the chain's three waits together p99 {:.1} µs = {:.2} × the bare hop's p99 on one CPU, {:.2} × the cold one's; its three stages' work together p99 {:.1} µs",
            p.name,
            waiting.p99_us,
            waiting.p99_us / bare_event_hop_same_cpu.p99_us.max(1e-9),
            waiting.p99_us / bare_event_hop_cold.p99_us.max(1e-9),
            working.p99_us,
        );
        if let Some(pollers) = &p.idle_pollers {
            println!(
                "# {}: the SCHED_IDLE spinners on CPU {:?} used {:.0} % of a CPU",
                p.name, pollers.cpus, pollers.cpu_percent
            );
        }
        println!(
            "# {}: {} whole chains; bus chain p99 {:.1} µs = {:.2} × the bare hop's p99 between CPUs, {:.2} × on one CPU (target ≤ {BUS_HOPS}×, one per bus hop); \
             the driver's hop is mostly the frame's time on the wire (first byte to last)",
            p.name,
            p.chains,
            chain.p99_us,
            chain.p99_us / bare_event_hop.p99_us.max(1e-9),
            chain.p99_us / bare_event_hop_same_cpu.p99_us.max(1e-9),
        );
        println!(
            "{:<14} {:>9} {:>14} {:>8} {:>10} {:>10} {:>10} {:>10} {:>8} {:>14} {:>8} {:>16}",
            "service",
            "rate Hz",
            "CPU µs/cycle",
            "CPU %",
            "RSS KiB",
            "PSS KiB",
            "private",
            "bus shm",
            "misses",
            "allocs/cycle",
            "faults",
            "early wake missed"
        );
        for s in &p.services {
            let allocs = s
                .allocs_per_cycle
                .map_or_else(|| "-".to_owned(), |a| format!("{a:.3}"));
            println!(
                "{:<14} {:>9.1} {:>14.1} {:>8.2} {:>10} {:>10} {:>10} {:>10} {:>8} {:>14} {:>8} {:>16}",
                s.name,
                s.rate_hz,
                s.cpu_us_per_cycle,
                s.cpu_percent,
                s.rss_kib,
                s.pss_kib,
                s.rss_anon_kib,
                s.rss_shmem_kib,
                s.deadline_misses,
                allocs,
                s.page_faults,
                s.early_wake_missed_percent
                    .map_or_else(|| "-".to_owned(), |m| format!("{m:.1} %"))
            );
        }
    }
    let report = Report {
        bare_event_hop,
        bare_event_hop_same_cpu,
        bare_event_hop_cold,
        cold_flush_bytes,
        cpu_wake_latency_us,
        cpu_wake_latency_held: wake_latency.is_some(),
        bus_hops: BUS_HOPS,
        phases,
        load: report::machine_load(),
    };
    println!("# {}", report.load);
    Ok(report)
}
