//! `auv-bench`: latency benchmarks of the AUV stack. Every figure printed is measured in the same
//! run as its baseline; nothing is asserted on wall-clock time.

mod all;
mod e2e;
mod interrupt;
mod ipc;
mod ipc_direct;
mod ipc_sampler;
mod ipc_wakes;
#[cfg(feature = "zenoh")]
mod ipc_zenoh;
mod loops;
mod parse;
mod recorder;
mod report;
mod spin;
mod stack;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "auv-bench",
    version,
    about = "Latency benchmarks of the AUV stack"
)]
struct Cli {
    #[command(subcommand)]
    command: Commands,
    /// Also write the rows as JSON here.
    #[arg(long, global = true)]
    json: Option<PathBuf>,
    /// Hold the CPUs' wake-up latency at this many µs for the whole run (the kernel's PM QoS
    /// request, /dev/cpu_dma_latency; needs root), to see what it buys: 0 keeps idle CPUs
    /// polling. `e2e` also holds its stack config's `[stack] cpu_wake_latency_us` for its
    /// baselines, as the stack's launcher does.
    #[arg(long, global = true, value_name = "US")]
    cpu_wake_latency_us: Option<u32>,
}

#[derive(Debug, Subcommand)]
enum Commands {
    /// Wake-up latency of the runtime's periodic loop against a cyclictest-style reference.
    Loop {
        /// Seconds per loop per case.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Cycles at least per loop per case (a p99.9 needs a thousand).
        #[arg(long, default_value_t = 1000)]
        min_cycles: u64,
        /// Loop rates (Hz).
        #[arg(long, value_delimiter = ',', default_value = "100,500,1000")]
        rates: Vec<u32>,
        #[arg(long, default_value_t = 80)]
        fifo_priority: u8,
    },
    /// One-way IPC latency between two processes: iceoryx2 against the alternatives and the floors.
    Ipc {
        /// Round trips per case.
        #[arg(long, default_value_t = 100_000)]
        round_trips: u64,
        /// Payload sizes (bytes); the iceoryx2 cases use a message of the nearest size class
        /// (64 B, 1 KiB, 64 KiB).
        #[arg(long, value_delimiter = ',', default_value = "64,1024,65536")]
        sizes: Vec<usize>,
        /// Seconds at most per polling case (on a VM whose vCPUs take turns, every polled
        /// hand-over costs a time slice, and 10^5 of them would take minutes).
        #[arg(long, default_value_t = 20.0)]
        polling_seconds: f64,
        /// Only these cases (comma-separated); all when not given.
        #[arg(long, value_delimiter = ',',
              value_parser = clap::builder::PossibleValuesParser::new(ipc::case_names()))]
        cases: Vec<String>,
    },
    /// Throughput (MB/s) and per-frame parse time of every wire decoder; run it from a
    /// release build.
    Parse {
        /// Bytes of encoded frames pushed per pass, per decoder.
        #[arg(long, default_value_t = 8_000_000)]
        bytes: usize,
        /// Throughput passes per decoder (the best and the median are printed).
        #[arg(long, default_value_t = 7)]
        passes: u32,
        /// Frames timed one by one per decoder.
        #[arg(long, default_value_t = 200_000)]
        frames: u64,
    },
    /// The flight loops with and without the flight recorder: one simulated stack, the
    /// recorder started and stopped so that windows without and with it alternate.
    Recorder {
        /// Seconds per window.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        /// Pairs of windows (without, with).
        #[arg(long, default_value_t = 6)]
        pairs: usize,
        /// The stack config.
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
    },
    /// The whole simulated stack: IMU frame arrival to actuator command, per hop and end to
    /// end, idle and with every CPU loaded; CPU time per cycle and memory of every service.
    E2e {
        /// Seconds measured per phase (idle, loaded).
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// The stack config.
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
    },
    /// What a spin-then-sleep wait on the expected arrival would buy over the flight loops'
    /// event wait (a 100 Hz publisher in another process), and its CPU cost.
    Spin {
        /// Seconds per case.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
    },
    /// loop, ipc, e2e and spin in one run: one JSON file (`--json`) with the machine, and a markdown
    /// report with ratios against the baselines and latency plots (SVG) beside it.
    All {
        /// Every case briefly: checks the harness, not the figures.
        #[arg(long)]
        quick: bool,
        /// IPC round trips per case.
        #[arg(long, default_value_t = 100_000)]
        round_trips: u64,
        /// Seconds at most per polling IPC case (on a VM whose vCPUs take turns, every polled
        /// hand-over costs a time slice).
        #[arg(long, default_value_t = 20.0)]
        polling_seconds: f64,
        /// The markdown report (its plots go beside it as <stem>-loop.svg, -ipc.svg, -e2e.svg,
        /// -spin.svg).
        #[arg(long)]
        report: Option<PathBuf>,
        /// The stack config of the e2e part.
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
    },
    /// The other side of `ipc`.
    #[command(hide = true)]
    IpcPeer {
        case: String,
        size: usize,
        owner: u32,
        /// The CPU to pin to.
        #[arg(long, default_value_t = 0)]
        cpu: usize,
    },
    /// The publisher of `spin`.
    #[command(hide = true)]
    SpinPeer { owner: u32, period_ns: u64 },
    /// Spin on a CPU (the load of `loop` and `e2e`; with `--sched-idle`, `e2e`'s idle poller).
    #[command(hide = true)]
    Burn {
        #[arg(long)]
        cpu: Option<usize>,
        /// Spin under SCHED_IDLE: below every other task, so the CPU never halts but anything
        /// runnable runs at once.
        #[arg(long)]
        sched_idle: bool,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A termination signal: whatever error the interrupted call returned (a wait cut short),
        // the signal is what happened.
        Err(_) if interrupt::requested() => {
            eprintln!("auv-bench: {}", interrupt::Interrupted);
            std::process::ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("Error: {e:?}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    // Held until the run ends.
    let _wake_latency = match cli.cpu_wake_latency_us {
        Some(limit_us) => {
            let held = auv_runtime::rt::CpuWakeLatency::hold(limit_us)
                .map_err(|error| anyhow::anyhow!("--cpu-wake-latency-us {limit_us}: {error}"))?;
            println!(
                "# the CPUs' wake-up latency held at {} µs for this run",
                held.limit_us()
            );
            Some(held)
        }
        None => None,
    };
    // The measuring process takes Ctrl-C and SIGTERM itself and stops at its next check
    // (`interrupt`); the peers and the load process keep their own handling, and `parse`,
    // which starts nothing, the default action.
    if !matches!(
        cli.command,
        Commands::IpcPeer { .. }
            | Commands::SpinPeer { .. }
            | Commands::Burn { .. }
            | Commands::Parse { .. }
    ) {
        interrupt::install()?;
    }
    // `loop` runs the runtime's loop in this process, and each of its blocks logs its stop at
    // info: keep the output to the figures unless AUV_LOG asks for more.
    auv_runtime::logging::install_stderr_subscriber_or(auv_runtime::logging::LevelFilter::WARN);
    let rows = match cli.command {
        Commands::Loop {
            seconds,
            min_cycles,
            rates,
            fifo_priority,
        } => loops::run(&loops::LoopOptions {
            seconds,
            min_cycles,
            rates_hz: rates,
            fifo_priority,
        })?,
        Commands::Ipc {
            round_trips,
            sizes,
            polling_seconds,
            cases,
        } => ipc::run(round_trips, &sizes, polling_seconds, &cases)?.rows,
        Commands::Parse {
            bytes,
            passes,
            frames,
        } => return parse::run(bytes, passes, frames, cli.json.as_deref()),
        Commands::IpcPeer {
            case,
            size,
            owner,
            cpu,
        } => {
            let case =
                ipc::Case::from_name(&case).ok_or_else(|| anyhow::anyhow!("no case {case}"))?;
            ipc::peer(case, size, owner, cpu)?;
            return Ok(());
        }
        Commands::Burn { cpu, sched_idle } => match loops::burn(cpu, sched_idle)? {},
        Commands::Spin { seconds } => return spin::run(seconds, cli.json.as_deref()),
        Commands::SpinPeer { owner, period_ns } => return spin::peer(owner, period_ns),
        Commands::All {
            quick,
            round_trips,
            polling_seconds,
            report,
            config,
        } => {
            return all::run(
                quick,
                round_trips,
                polling_seconds,
                &config,
                cli.json.as_deref(),
                report.as_deref(),
            );
        }
        Commands::E2e { seconds, config } => {
            return e2e::run(seconds, &config, cli.json.as_deref());
        }
        Commands::Recorder {
            seconds,
            pairs,
            config,
        } => {
            return recorder::run(seconds, pairs, &config, cli.json.as_deref());
        }
    };
    if let Some(path) = cli.json {
        std::fs::write(&path, serde_json::to_string_pretty(&rows)?)?;
        println!("# rows written to {}", path.display());
    }
    Ok(())
}
