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
    pub load: String,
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
    pub e2e: e2e::Report,
    /// The event wait against spin-then-sleep on the expected arrival.
    pub spin: Vec<spin::SpinCase>,
    pub seconds: f64,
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
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        sched_fifo_granted: rt.fifo_granted,
        pinning_granted: rt.affinity_granted,
        load: crate::report::machine_load(),
    }
}

fn progress(step: usize, steps: usize, what: &str, started: Instant) {
    eprintln!(
        "[{step}/{steps}] {what} (at {:.0} s)",
        started.elapsed().as_secs_f64()
    );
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
        "Machine: {} ({} cores), Linux {}; SCHED_FIFO {}, pinning {}; {}. Took {:.0} s.\n",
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
        m.load,
        report.seconds
    )?;
    writeln!(
        md,
        "Latencies in µs; ratios are p99 (loops: p99.9) against the baseline named, measured in this run.\n"
    )?;

    writeln!(md, "## Loops: wake-up latency against the reference loop\n")?;
    writeln!(
        md,
        "| case | cycles | p50 | p99 | p99.9 | max | misses | p99.9 ÷ reference |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    for c in report.cases.iter().filter(|c| c.group == "loop") {
        let reference = c
            .name
            .strip_prefix("runtime loop")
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
        "Polling cases against the shared cache line; sleeping ones against the pipe wake.\n"
    )?;
    if !cfg!(feature = "zenoh") {
        writeln!(
            md,
            "Zenoh is not in this build: `cargo build --release -p auv-bench --features zenoh` adds it.\n"
        )?;
    }
    writeln!(
        md,
        "| case | samples | p50 | p99 | p99.9 | max | p99 ÷ floor |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    let cache_line = report
        .cases
        .iter()
        .find(|c| c.group == "ipc" && c.name.contains("shared cache line"));
    let pipe = report
        .cases
        .iter()
        .find(|c| c.group == "ipc" && c.name.contains("pipe wake"));
    for c in report.cases.iter().filter(|c| c.group == "ipc") {
        let floor = if c.name.contains("sleeping") || c.name.contains("blocking") {
            pipe
        } else {
            cache_line
        };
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
            us(c.p50_ns),
            us(c.p99_ns),
            us(c.p999_ns),
            us(c.max_ns)
        )?;
    }

    writeln!(
        md,
        "\n## End to end: the simulated stack, IMU frame → actuator command\n"
    )?;
    let bare = &report.e2e.bare_event_hop;
    writeln!(
        md,
        "Baseline: {} p99 {:.1} µs. The bus chain has {} hops.\n",
        bare.case, bare.p99_us, report.e2e.bus_hops
    )?;
    writeln!(
        md,
        "| hop | samples | p50 | p99 | p99.9 | max | p99 ÷ bare hop |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    for p in &report.e2e.phases {
        for h in &p.hops {
            writeln!(
                md,
                "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} |",
                h.case,
                h.samples,
                h.p50_us,
                h.p99_us,
                h.p999_us,
                h.max_us,
                h.p99_us / bare.p99_us.max(1e-9)
            )?;
        }
    }
    for p in &report.e2e.phases {
        writeln!(md, "\n{}: per service\n", p.name)?;
        writeln!(
            md,
            "| service | rate Hz | CPU µs/cycle | RSS KiB | PSS KiB | private KiB | misses | allocations/cycle |"
        )?;
        writeln!(md, "|---|---|---|---|---|---|---|---|")?;
        for s in &p.services {
            writeln!(
                md,
                "| {} | {:.1} | {:.1} | {} | {} | {} | {} | {} |",
                s.name,
                s.rate_hz,
                s.cpu_us_per_cycle,
                s.rss_kib,
                s.pss_kib,
                s.rss_anon_kib,
                s.deadline_misses,
                s.allocs_per_cycle
                    .map_or_else(|| "-".to_owned(), |a| format!("{a:.3}"))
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
        .chain(std::iter::once(bare))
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
    config: &Path,
    json: Option<&Path>,
    report_path: Option<&Path>,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let steps = 4;
    let machine = machine();
    let mut cases = Vec::new();
    progress(
        1,
        steps,
        "loop: the runtime's loops against the reference loop",
        started,
    );
    let rows = loops::run(&loops::LoopOptions {
        seconds: if quick { 0.3 } else { 2.0 },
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
    let rows = ipc::run(if quick { 500 } else { round_trips }, &[64, 1024, 65536])?;
    cases.extend(rows.iter().map(|r| case("ipc", r, false)));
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
    cases.extend(spin.iter().map(|c| case("spin", &c.row, false)));
    let report = Report {
        quick,
        machine,
        cases,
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
