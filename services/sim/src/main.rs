//! `auv-sim`: the simulated vehicle in real time, every device on a pseudo-terminal speaking its
//! real wire protocol (`DIR/imu`, `DIR/dvl`, … with `--pty-dir DIR`), `sim/truth` on the bus.
//! See docs/simulator.md.
//!
//! Subcommands (no bus, no ptys):
//! - `auv-sim scenario NAME [--seed N] [--json FILE] [--plot DIR] [--truth-nav]`: the in-process
//!   scenario runner (docs/results.md); `--list` lists the scenarios, `all` runs every one.
//! - `auv-sim linearise [--speed U]`: the plant's linearised models as `configs/control.toml`'s
//!   `[models]` table.

use anyhow::Context as _;
use auv_runtime::{CommonArgs, Domain, Service};
use auv_sim::link::DevicePorts;
use auv_sim::plant::VehicleParams;
use auv_sim::realtime::{self, RunOptions};
use auv_sim::{SimConfig, Simulator};
use clap::Parser;
use std::path::PathBuf;
use tracing::info;

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(
    version,
    about = "The simulated vehicle, its devices on pseudo-terminals"
)]
struct Args {
    #[command(subcommand)]
    command: Option<Sub>,
    #[command(flatten)]
    common: CommonArgs,
    /// The simulator's configuration (default: every default, see docs/simulator.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The vehicle's parameters (default: the built-in copy of configs/vehicle.toml).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Where the devices' pty links go (default: /tmp/auv-sim/<domain>).
    #[arg(long)]
    pty_dir: Option<PathBuf>,
    /// Overrides `[sim] seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Stop after this much simulated time (s).
    #[arg(long)]
    run_for_s: Option<f64>,
}

#[derive(Debug, clap::Subcommand)]
enum Sub {
    /// Runs a scenario in-process (plant, sensors, estimator, sonar, control), faster than real
    /// time.
    Scenario(ScenarioArgs),
    /// Prints the plant's linearised steering and diving models as control.toml's `[models]`.
    Linearise(LineariseArgs),
}

#[derive(Debug, clap::Args)]
struct ScenarioArgs {
    /// The scenario (`--list` shows them; `all` runs every one).
    name: Option<String>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Several seeds, `A-B` or `A,B,C` (overrides --seed).
    #[arg(long)]
    seeds: Option<String>,
    /// Writes the figures as JSON (one report, or an array for several).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Writes the SVG plots into this directory.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Writes each run's records (CSV, 10 Hz) into this directory.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Control from the true state instead of the filter.
    #[arg(long)]
    truth_nav: bool,
    /// Where the stack's configs are (control.toml, mass-shifter.toml, estimator.toml,
    /// vehicle.toml, simulator.toml).
    #[arg(long, default_value = "configs")]
    configs: PathBuf,
    /// Where missions/default.toml is.
    #[arg(long, default_value = "missions")]
    missions: PathBuf,
    /// Fraction of each scenario's full length to run.
    #[arg(long, default_value_t = 1.0)]
    length: f64,
    /// Lists the scenarios.
    #[arg(long)]
    list: bool,
}

#[derive(Debug, clap::Args)]
struct LineariseArgs {
    /// Surge speed of the straight, level flight linearised about (m/s).
    #[arg(long, default_value_t = 1.543)]
    speed: f64,
    /// The vehicle's parameters (default: the built-in copy of configs/vehicle.toml).
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

fn seeds(args: &ScenarioArgs) -> anyhow::Result<Vec<u64>> {
    let Some(text) = &args.seeds else {
        return Ok(vec![args.seed]);
    };
    if let Some((a, b)) = text.split_once('-') {
        let (a, b): (u64, u64) = (a.trim().parse()?, b.trim().parse()?);
        anyhow::ensure!(a <= b, "--seeds {text}: empty range");
        return Ok((a..=b).collect());
    }
    Ok(text
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()?)
}

fn scenario(args: &ScenarioArgs) -> anyhow::Result<()> {
    use auv_sim::scenario::{self, Configs, Options, SCENARIOS};
    if args.list || args.name.is_none() {
        for s in SCENARIOS {
            println!("{:<16} {}", s.name, s.summary);
        }
        return Ok(());
    }
    let name = args.name.as_deref().unwrap_or_default();
    let names: Vec<&str> = if name == "all" {
        SCENARIOS.iter().map(|s| s.name).collect()
    } else {
        anyhow::ensure!(
            scenario::find(name).is_some(),
            "no scenario `{name}`; `auv-sim scenario --list` lists them"
        );
        vec![name]
    };
    let configs = Configs::load(&args.configs, &args.missions)?;
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let seeds = seeds(args)?;
    // Each scenario's plots have their own stems; only several seeds need the seed in the name.
    let several_seeds = seeds.len() > 1;
    let mut reports = Vec::new();
    let mut all_passed = true;
    for name in &names {
        for &seed in &seeds {
            let options = Options {
                seed,
                truth_nav: args.truth_nav,
                length: args.length,
                configs: configs.clone(),
            };
            let started = std::time::Instant::now();
            let report = scenario::run(name, &options)?;
            print!("{}", report.text());
            println!("  ({:.1} s of computing)", started.elapsed().as_secs_f64());
            all_passed &= report.passed();
            if let Some(dir) = &args.plot {
                for (stem, text) in &report.plots {
                    let file = if several_seeds {
                        dir.join(format!("{stem}-seed{seed}.svg"))
                    } else {
                        dir.join(format!("{stem}.svg"))
                    };
                    std::fs::write(&file, text)
                        .with_context(|| format!("cannot write {}", file.display()))?;
                }
            }
            if let Some(dir) = &args.trace {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                for (stem, text) in &report.traces {
                    let file = dir.join(format!("{stem}-seed{seed}.csv"));
                    std::fs::write(&file, text)
                        .with_context(|| format!("cannot write {}", file.display()))?;
                }
            }
            reports.push(report.to_json());
        }
    }
    if let Some(path) = &args.json {
        let value = if reports.len() == 1 {
            reports.remove(0)
        } else {
            serde_json::Value::Array(reports)
        };
        std::fs::write(path, serde_json::to_string_pretty(&value)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if !all_passed {
        eprintln!("some targets were missed");
    }
    Ok(())
}

fn linearise(args: &LineariseArgs) -> anyhow::Result<()> {
    let params = match &args.vehicle {
        Some(path) => VehicleParams::load(path)?,
        None => VehicleParams::default(),
    };
    anyhow::ensure!(
        args.speed.is_finite() && args.speed > 0.0,
        "--speed must be a positive speed (m/s)"
    );
    print!("{}", auv_sim::linearise::models_toml(&params, args.speed));
    Ok(())
}

fn setup(args: &Args) -> anyhow::Result<(SimConfig, VehicleParams)> {
    let mut config = match &args.config {
        Some(path) => SimConfig::load(path)?,
        None => SimConfig::default(),
    };
    if let Some(seed) = args.seed {
        config.sim.seed = seed;
    }
    let params = match &args.vehicle {
        Some(path) => VehicleParams::load(path)?,
        None => VehicleParams::default(),
    };
    Ok((config, params))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    match &args.command {
        Some(Sub::Scenario(s)) => return scenario(s),
        Some(Sub::Linearise(l)) => return linearise(l),
        None => {}
    }
    let domain = Domain::new(&args.common.domain)?;
    run(&args, &domain)
}

/// The process's life: everything it opened is closed when this returns.
fn run(args: &Args, domain: &Domain) -> anyhow::Result<()> {
    let mut service = Service::start("auv-sim", &args.common)?;
    let (config, params) = match setup(args) {
        Ok(setup) => setup,
        Err(error) => {
            service.fail(&format!("{error:#}"));
            return Err(error);
        }
    };
    let pty_dir = args
        .pty_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("/tmp/auv-sim").join(domain.name()));
    let created_dir = !pty_dir.exists();
    let remove_dir = || {
        if created_dir {
            let _ = std::fs::remove_dir(&pty_dir);
        }
    };
    let sim = DevicePorts::ptys(&pty_dir)
        .with_context(|| format!("cannot create the device ptys in {}", pty_dir.display()))
        .and_then(|ports| Ok(Simulator::new(&config, params, ports)?));
    let mut sim = match sim {
        Ok(sim) => sim,
        Err(error) => {
            remove_dir();
            service.fail(&format!("{error:#}"));
            return Err(error);
        }
    };
    for (device, path) in sim.port_paths() {
        if let Some(path) = path {
            info!(device = device.name(), path = %path.display(), "device");
        }
    }
    info!(
        seed = config.sim.seed,
        plant_hz = 1.0 / sim.dt_s(),
        dvl = ?config.dvl.protocol,
        pty_dir = %pty_dir.display(),
        "simulating"
    );
    let period_ns = service.period_ns(1_000_000);
    let options = RunOptions {
        period_ns,
        deadline_ns: service.deadline_ns(period_ns),
        max_catch_up_s: config.sim.max_catch_up_ms * 1e-3,
        run_for_s: args.run_for_s,
    };
    let result = realtime::run(&mut service, &mut sim, options);
    // The ptys and their links go with the simulator.
    drop(sim);
    remove_dir();
    match result {
        Ok(summary) => {
            info!(
                sim_time_s = summary.sim_time_s,
                overruns = summary.overruns,
                lag_ms = summary.lag_s * 1e3,
                truth_samples = summary.truth_published,
                faults = summary.faults_applied,
                "stopped"
            );
            Ok(())
        }
        Err(error) => {
            service.fail(&error.to_string());
            Err(error.into())
        }
    }
}
