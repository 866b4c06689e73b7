//! `auv-estimator`: the navigation filter on the bus. One step per `sensor/imu` sample (100 Hz)
//! with a 20 ms deadline; `nav/state` goes out right after the step and carries the IMU
//! sample's `origin_ns`; the GPS, DVL and depth samples that arrived since the last step are
//! fused after it (into the state at this step's time, as before it was published), so their
//! corrections show in the next step's output and the IMU → actuator chain waits on the IMU
//! step alone. If the IMU goes quiet it keeps publishing a propagated
//! state flagged degraded, and stops claiming validity after the filter's IMU time-out.
//!
//! Once aligned it writes its state to a checkpoint in shared memory every cycle
//! (`auv_estimator::checkpoint`); a successor started after a crash or a hang resumes from it
//! when it is fresh (`resume_max_age_s`) instead of aligning again, and reports ready at once.
//! A clean exit removes the checkpoint.

use anyhow::Context;
use auv_estimator::bus::{
    aids_for_bus_index, depth_from_bus, dvl_from_bus, gps_from_bus, imu_from_bus, nav_to_bus,
};
use auv_estimator::checkpoint::{self, CheckpointWriter};
use auv_estimator::params::index_of_aid;
use auv_estimator::{Config, Estimator, ImuSample, Mode, UpdateOutcome};
use auv_runtime::params::Params;
use auv_runtime::{CommonArgs, Input, Service};
use clap::Parser;
use ipc_types::topics::{COMMAND, DEPTH, DVL, GPS, IMU, NAV_STATE, PARAM_SET, PARAM_TABLE};
use ipc_types::{CommandKind, ParamSetResult, ServiceState, source};
use std::cell::{Cell, RefCell};
use std::path::PathBuf;
use tracing::{info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "Navigation estimator of the AUV")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The filter's config (TOML); absent: the defaults.
    #[arg(long, default_value = "configs/estimator.toml")]
    config: PathBuf,
    /// The parameter file: changes from the ground (PARAM_SET, aid commands) are saved here and
    /// applied on top of the config at the next start. Absent: they last until the exit.
    #[arg(long)]
    params: Option<PathBuf>,
}

fn load(path: &PathBuf) -> anyhow::Result<Config> {
    let config: Config = match std::fs::read_to_string(path) {
        Ok(text) => toml::from_str(&text).with_context(|| format!("{}", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            warn!(path = %path.display(), "no estimator config; using the defaults");
            Config::default()
        }
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    config
        .validate()
        .with_context(|| format!("{}", path.display()))?;
    Ok(config)
}

auv_runtime::counters! {
    /// The estimator's health counters.
    enum EstimatorCounter {
        ImuRejected = "imu_rejected",
        GpsRejected = "gps_rejected",
        DvlRejected = "dvl_rejected",
        DepthRejected = "depth_rejected",
        AidResets = "aid_resets",
        Propagated = "propagated",
        Resumed = "resumed",
        NotValid = "not_valid",
        PublishErr = "publish_err",
        ParamSets = "param_sets",
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    Service::start("auv-estimator", &args.common)?.run_main(|service| run(service, &args))
}

fn run(service: &mut Service, args: &Args) -> anyhow::Result<()> {
    let config = load(&args.config)?;
    let mut params = Params::load_logged("estimator", config, args.params.as_deref())?;
    let config = *params.current();
    let mut param_file_noted = false;
    let checkpoint_path = checkpoint::path_for(&args.common.domain);
    let max_age_ns = (config.resume_max_age_s * 1e9) as u64;
    let now = auv_runtime::monotonic_ns();
    let filter = match checkpoint::read(&checkpoint_path, now, max_age_ns) {
        Ok(saved) if max_age_ns > 0 => {
            info!(
                age_ms = now.saturating_sub(saved.state.stamp_ns) / 1_000_000,
                position_ned_m = ?saved.state.position_ned_m,
                "resuming from the predecessor's checkpoint"
            );
            Estimator::resume(config, &saved).context("the filter config")?
        }
        Ok(_) => Estimator::new(config).context("the filter config")?,
        Err(why) => {
            if !why.is_missing() {
                info!(path = %checkpoint_path.display(), %why, "checkpoint not used; aligning");
            }
            Estimator::new(config).context("the filter config")?
        }
    };
    let resumed = filter.is_aligned();
    let mut saver = match CheckpointWriter::create(&checkpoint_path) {
        Ok(writer) => Some(writer),
        Err(e) => {
            warn!(path = %checkpoint_path.display(), error = %e, "cannot write a checkpoint: a restart will align again");
            None
        }
    };
    service.status_mut().manual_readiness();

    let bus = service.bus();
    let imu = bus.subscriber(IMU)?;
    let gps = bus.subscriber(GPS)?;
    let dvl = bus.subscriber(DVL)?;
    let depth = bus.subscriber(DEPTH)?;
    let commands = bus.subscriber(COMMAND)?;
    let mut nav_out = bus.publisher(NAV_STATE)?;
    let param_requests = bus.subscriber(PARAM_SET)?;
    let mut param_tables = bus.publisher(PARAM_TABLE)?;
    param_tables.publish(&params.stamped_table(auv_runtime::monotonic_ns(), source::ESTIMATOR))?;

    let counters = service.counters::<EstimatorCounter>();
    let imu_bad = counters[EstimatorCounter::ImuRejected];
    let gps_rejected = counters[EstimatorCounter::GpsRejected];
    let dvl_rejected = counters[EstimatorCounter::DvlRejected];
    let depth_rejected = counters[EstimatorCounter::DepthRejected];
    let resets = counters[EstimatorCounter::AidResets];
    let propagated = counters[EstimatorCounter::Propagated];
    let resumes = counters[EstimatorCounter::Resumed];
    let not_valid = counters[EstimatorCounter::NotValid];
    if resumed {
        service.status_mut().count(resumes);
    }
    let publish_errors = counters[EstimatorCounter::PublishErr];
    // The table is published only when it changes: a late subscriber (a ground link or
    // `auv echo` started later) gets it from the history, handed over here once a second.
    let mut next_param_handover_ns = 0u64;
    let param_sets = counters[EstimatorCounter::ParamSets];

    let mut last_origin_ns = 0;
    let mut was_mode = Mode::Aligning;
    let deadline_ns = service.deadline_ns(20_000_000);
    // The rehearsal on an early wake (`--prewake-us`): the next IMU step on a copy of the
    // filter, with the last sample moved on by the last interval; nothing of it is kept.
    let filter = RefCell::new(filter);
    let mut scratch = filter.borrow().clone();
    let expected_imu: Cell<Option<ImuSample>> = Cell::new(None);
    let rehearse = || {
        if let Some(next) = expected_imu.get() {
            scratch.clone_from(&filter.borrow());
            let _ = std::hint::black_box(scratch.process_imu(&next));
            std::hint::black_box(nav_to_bus(&scratch.output(), 0));
        }
    };
    let mut last_imu_stamp_ns: Option<u64> = None;
    let body = |cycle: &mut auv_runtime::Cycle<'_>, input: Input<'_, ipc_types::ImuSample>| {
        let mut filter = filter.borrow_mut();
        let stepped = matches!(input, Input::Sample(_));
        let output =
            match input {
                Input::Sample(sample) => {
                    let imu_sample = imu_from_bus(sample);
                    if filter.process_imu(&imu_sample).is_err() {
                        cycle.status.count(imu_bad);
                    }
                    let stamp_ns = imu_sample.stamp_ns;
                    expected_imu.set(last_imu_stamp_ns.filter(|&last| last < stamp_ns).map(
                        |last| ImuSample {
                            stamp_ns: stamp_ns + (stamp_ns - last),
                            ..imu_sample
                        },
                    ));
                    last_imu_stamp_ns = Some(stamp_ns);
                    last_origin_ns = sample.header.origin_ns;
                    filter.output()
                }
                Input::Timeout { .. } => {
                    cycle.status.count(propagated);
                    filter.propagate_to(cycle.now_ns)
                }
            };
        // The state goes out first: control waits on it. What follows (the aids, commands and
        // parameter changes, which take effect at the next step, the health state, the
        // checkpoint) is off the IMU → actuator chain.
        let nav = nav_to_bus(&output, last_origin_ns);
        if nav_out.publish(&nav).is_err() {
            cycle.status.count(publish_errors);
        }
        if stepped {
            // Aids that arrived since the last IMU step, in arrival order per aid, fused into
            // the state at this step's time, as they were before it was published: the filter
            // runs the same updates in the same order, and the correction shows in the next
            // step's `nav/state`, 10 ms on. Fused before publishing, they made the chain's
            // slowest cycles (a DVL or depth update in about one IMU step in four).
            // `None`: a sample its driver did not mark VALID (stuck readings), not fused.
            let mut tally = |outcome: Option<UpdateOutcome>, rejected| match outcome {
                Some(UpdateOutcome::Rejected) => cycle.status.count(rejected),
                Some(UpdateOutcome::Reset) => cycle.status.count(resets),
                Some(_) => {}
                None => cycle.status.count(not_valid),
            };
            while let Ok(Some(fix)) = gps.receive() {
                if let Some(fix) = gps_from_bus(&fix) {
                    let outcome = filter.update_gps(&fix);
                    tally(Some(outcome.position), gps_rejected);
                }
            }
            while let Ok(Some(sample)) = dvl.receive() {
                let outcome = dvl_from_bus(&sample).map(|s| filter.update_dvl(&s));
                tally(outcome, dvl_rejected);
            }
            while let Ok(Some(sample)) = depth.receive() {
                let outcome = depth_from_bus(&sample).map(|s| filter.update_depth(&s));
                tally(outcome, depth_rejected);
            }
        }
        let mut table_changed = false;
        while let Ok(Some(command)) = commands.receive() {
            let enable = match command.kind {
                CommandKind::EnableAid => true,
                CommandKind::DisableAid => false,
                _ => continue,
            };
            // Through the parameters, so the ground station's table shows it (and it is saved).
            for &aid in aids_for_bus_index(command.arg) {
                match index_of_aid(aid) {
                    Some(index) => {
                        params.set(index, if enable { 1.0 } else { 0.0 });
                        table_changed = true;
                    }
                    None => filter.set_aid_enabled(aid, enable),
                }
            }
            if let Err(error) = filter.retune(*params.current()) {
                warn!(%error, "aid command not taken by the filter");
            }
            info!(
                aid = command.arg,
                enable, "navigation aid switched by command"
            );
        }
        if cycle.now_ns >= next_param_handover_ns {
            next_param_handover_ns = cycle.now_ns + 1_000_000_000;
            if param_tables.update_connections().is_err() {
                cycle.status.count(publish_errors);
            }
        }
        while let Ok(Some(request)) = param_requests.receive() {
            let Some(result) = params.handle(&request) else {
                continue; // another service's parameter
            };
            cycle.status.count(param_sets);
            table_changed = true;
            if matches!(result, ParamSetResult::Applied | ParamSetResult::NotSaved)
                && let Err(error) = filter.retune(*params.current())
            {
                warn!(%error, "parameter change not taken by the filter");
            }
            info!(id = %request.id, value = request.value, ?result, "parameter change");
        }
        if table_changed
            && param_tables
                .publish(&params.stamped_table(cycle.now_ns, source::ESTIMATOR))
                .is_err()
        {
            cycle.status.count(publish_errors);
        }
        if output.mode != was_mode {
            info!(from = ?was_mode, to = ?output.mode, "navigation mode");
            was_mode = output.mode;
        }
        // Starting until the first alignment ends; then ready while aided, degraded otherwise.
        let state = match output.mode {
            Mode::Aligning if cycle.status.state() == ServiceState::Starting => {
                ServiceState::Starting
            }
            Mode::Navigating if !output.propagated => ServiceState::Ready,
            _ => ServiceState::Degraded,
        };
        // A parameter file that could not be used (moved aside): degraded, saying why, until
        // a change from the ground writes it anew.
        let state = match params.file_problem() {
            Some(problem) => {
                cycle.status.set_note(problem);
                param_file_noted = true;
                if state == ServiceState::Ready {
                    ServiceState::Degraded
                } else {
                    state
                }
            }
            None => {
                if param_file_noted {
                    cycle.status.clear_note();
                    param_file_noted = false;
                }
                state
            }
        };
        cycle.status.set_state(state);
        if let (Some(saver), Some(state)) = (saver.as_mut(), filter.checkpoint()) {
            saver.write(&state);
        }
    };
    service.run_triggered_rehearsing(&imu, deadline_ns, body, rehearse)?;
    // A clean exit: nothing for a successor to resume.
    if let Some(saver) = saver
        && let Err(e) = saver.remove()
    {
        warn!(error = %e, "cannot remove the checkpoint");
    }
    Ok(())
}
