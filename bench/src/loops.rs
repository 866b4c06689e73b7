//! `auv-bench loop`: wake-up latency (actual − intended wake) of the runtime's periodic loop,
//! side by side with a reference loop written the way cyclictest measures (clock_nanosleep to an
//! absolute time, nothing else), in the same process, alternating, with and without
//! SCHED_FIFO, idle and with the other core loaded by a busy process.

use crate::report::{self, Row};
use auv_runtime::rt::{self, RtRequest};
use auv_runtime::{CommonArgs, Service};
use std::process::{Child, Command, Stdio};

/// The reference loop: sleep to absolute deadlines, record lateness, nothing else.
fn reference_loop(period_ns: u64, cycles: u64) -> (hdrhistogram::Histogram<u64>, u64) {
    let mut h = report::histogram();
    let misses = auv_runtime::clock::reference_loop(period_ns, cycles, |late| {
        h.saturating_record(late.max(1));
    });
    (h, misses)
}

/// The runtime's loop, exactly as a service runs it (health publishing included).
fn runtime_loop(
    service: &mut Service,
    period_ns: u64,
    cycles: u64,
) -> (hdrhistogram::Histogram<u64>, u64) {
    let mut h = report::histogram();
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
    (h, service.stats().deadline_misses() - misses_before)
}

/// A busy process pinned to `cpu` (this binary's hidden `burn` command).
fn start_burner(cpu: usize) -> std::io::Result<Child> {
    Command::new(std::env::current_exe()?)
        .args(["burn", "--cpu", &cpu.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
}

/// Spins forever on `cpu`.
pub fn burn(cpu: Option<usize>) -> ! {
    if let Some(cpu) = cpu {
        let _ = rt::apply(&RtRequest {
            cpu: Some(cpu),
            ..RtRequest::default()
        });
    }
    let mut x: u64 = 1;
    loop {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        std::hint::black_box(x);
    }
}

/// Blocks per case: the runtime loop and the reference loop take turns this many times each.
const ALTERNATIONS: u64 = 10;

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
        "# auv-bench loop: {placement}; {} s or {} cycles (the more) per loop per case, in {ALTERNATIONS} blocks alternating with the reference loop",
        options.seconds, options.min_cycles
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
    let mut rows = Vec::new();
    report::print_header();
    for load in [false, true] {
        let mut burner = if load {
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
                let cycles = ((options.seconds * rate as f64) as u64)
                    .max(options.min_cycles)
                    .max(ALTERNATIONS);
                let label = format!(
                    "{} Hz, {}, {}",
                    rate,
                    if fifo { "FIFO" } else { "normal" },
                    if load { "other core loaded" } else { "idle" }
                );
                // Alternate in blocks so drift in machine load affects both alike.
                let mut runtime_h = report::histogram();
                let mut reference_h = report::histogram();
                let (mut runtime_misses, mut reference_misses) = (0, 0);
                for _ in 0..ALTERNATIONS {
                    let block = cycles / ALTERNATIONS;
                    let (h, m) = runtime_loop(&mut service, period_ns, block);
                    runtime_h.add(&h).ok();
                    runtime_misses += m;
                    let (h, m) = reference_loop(period_ns, block);
                    reference_h.add(&h).ok();
                    reference_misses += m;
                }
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
            }
        }
        set_fifo(false, 0);
        if let Some(child) = burner.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
    // What runs after this (other benches' peers and stacks) must not inherit the pin.
    rt::allow_all_cpus();
    if let Some(row) = cyclictest(options) {
        report::print_row(&row);
        rows.push(row);
    }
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

/// cyclictest's own figures on this machine, if rt-tests is installed.
fn cyclictest(options: &LoopOptions) -> Option<Row> {
    let loops = (options.seconds * 1000.0) as u64;
    let output = Command::new("cyclictest")
        .args([
            "-q",
            "-m",
            "-n",
            "-p",
            &options.fifo_priority.to_string(),
            "-i",
            "1000",
            "-l",
        ])
        .arg(loops.to_string())
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&output.stdout);
    let field = |name: &str| -> Option<f64> {
        let at = text.find(name)? + name.len();
        text[at..].split_whitespace().next()?.parse().ok()
    };
    Some(Row {
        case: "cyclictest -p FIFO -i 1000 (its avg in p50 column)".into(),
        samples: loops,
        p50_us: field("Avg:")?,
        p99_us: f64::NAN,
        p999_us: f64::NAN,
        max_us: field("Max:")?,
        misses_per_million: None,
    })
}
