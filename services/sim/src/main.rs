//! `auv-sim`: the simulated vehicle in real time, every device on a pseudo-terminal speaking its
//! real wire protocol (`DIR/imu`, `DIR/dvl`, … with `--pty-dir DIR`), `sim/truth` on the bus.
//! See docs/simulator.md.

use anyhow::Context as _;
use auv_runtime::{CommonArgs, Domain, Service};
use auv_sim::link::DevicePorts;
use auv_sim::plant::VehicleParams;
use auv_sim::realtime::{self, RunOptions};
use auv_sim::{SimConfig, Simulator};
use clap::Parser;
use std::path::PathBuf;
use tracing::info;

#[derive(Debug, Parser)]
#[command(
    version,
    about = "The simulated vehicle, its devices on pseudo-terminals"
)]
struct Args {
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
    let domain = Domain::new(&args.common.domain)?;
    let result = run(&args, &domain);
    // Standalone (no launcher alive in the domain): leave nothing in shared memory.
    domain.remove_global_segment_if_idle();
    result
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
