//! The process every flight service runs: a [`Stage`] on the bus.
//!
//! The host owns what each service's `main` would otherwise repeat: the command line, the
//! config (a missing file means the defaults, a bad one names the field), the parameters
//! (the file of changes from the ground, PARAM_SET, the table and its hand-over to late
//! subscribers, a parameter file that could not be used reported as degraded), the checkpoint
//! (read before the first write replaces it, written every cycle, removed by a clean exit),
//! the ports, the loop with its early-wake rehearsal, and the report of any failure, at start
//! or later, to the launcher ([`Service::run_main`]). A service's binary is then
//! `auv_runtime::host::main::<ItsStage>()`.

use crate::counters::Counters;
use crate::params::Params;
use crate::service::{CommonArgs, Input, Service};
use crate::stage::{
    BusInbox, BusOutbox, OutputPort, SideInput, SideOutput, Stage, StageConfig, StageCycle,
    StageError, Wake,
};
use crate::state_file::{self, StateRefused, StateWriter};
use crate::{Status, monotonic_ns};
use clap::{CommandFactory, FromArgMatches};
use ipc_types::ServiceState;
use ipc_types::topics::{PARAM_SET, PARAM_TABLE};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use tracing::{info, warn};

/// The command line of a hosted stage: the runtime's options, the config, the parameter file,
/// and the stage's own ([`Stage::Options`]).
#[derive(Debug, clap::Parser)]
#[command(version)]
pub struct HostArgs<O: clap::Args> {
    #[command(flatten)]
    pub common: CommonArgs,
    /// The service's config (TOML); absent: the service's usual file, and the defaults where
    /// that file does not exist.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The parameter file: changes from the ground (PARAM_SET) are saved here and applied on
    /// top of the config at the next start. Absent: they last until the process exits.
    #[arg(long)]
    pub params: Option<PathBuf>,
    #[command(flatten)]
    pub options: O,
}

impl<O: clap::Args> HostArgs<O> {
    /// Parses the command line of the service `name`.
    pub fn parse_for(name: &'static str, about: &'static str) -> Self {
        let matches = Self::command().name(name).about(about).get_matches();
        Self::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }
}

crate::counters! {
    /// What the host counts beside the stage's own counters.
    pub enum HostCounter {
        PublishErr = "publish_err",
        ParamSets = "param_sets",
    }
}

/// Runs the stage `S` as this process, from the command line.
pub fn main<S: Stage>() -> Result<(), StageError> {
    let args = HostArgs::<S::Options>::parse_for(S::NAME, S::ABOUT);
    Service::start(S::NAME, &args.common)?.run_main(|service| run::<S>(service, &args))
}

/// Reads the stage's config: `path`, or the stage's usual file; a missing file is the
/// defaults.
pub fn load_config<S: Stage>(path: Option<&Path>) -> Result<S::Config, StageError> {
    let path = path.unwrap_or(Path::new(S::DEFAULT_CONFIG));
    match std::fs::read_to_string(path) {
        Ok(text) => S::Config::parse(&text).map_err(|e| format!("{}: {e}", path.display()).into()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            warn!(path = %path.display(), "no config file; using the defaults");
            Ok(S::Config::default())
        }
        Err(e) => Err(format!("cannot read {}: {e}", path.display()).into()),
    }
}

/// Runs the stage `S` on `service` until shutdown.
pub fn run<S: Stage>(service: &mut Service, args: &HostArgs<S::Options>) -> Result<(), StageError> {
    let config = load_config::<S>(args.config.as_deref())?;
    let mut params =
        Params::load_logged(S::PARAMS_OWNER, S::params(&config), args.params.as_deref())?;
    let periodic = matches!(S::WAKE, Wake::Periodic);
    let period_ns = if periodic {
        service.period_ns(S::period_ns(&config))
    } else {
        0
    };
    let deadline_ns = service.deadline_ns(S::deadline_ns(&config));

    // A predecessor's checkpoint, read before this process's first write replaces it.
    let state_path = S::STATE_NAME.map(|name| state_file::path_for(&args.common.domain, name));
    let max_age_ns = S::resume_max_age_ns(&config);
    let resume = match &state_path {
        Some(path) if max_age_ns > 0 => {
            let now_ns = monotonic_ns();
            match state_file::read::<S::Checkpoint>(path, now_ns, max_age_ns) {
                Ok(saved) => {
                    let age_ms = now_ns.saturating_sub(saved.0) / 1_000_000;
                    info!(path = %path.display(), age_ms, "the predecessor's state found");
                    Some(saved)
                }
                Err(StateRefused::Missing) => None,
                Err(why) => {
                    info!(path = %path.display(), %why, "the predecessor's state not taken up");
                    None
                }
            }
        }
        _ => None,
    };
    let config_path = args
        .config
        .as_deref()
        .unwrap_or(Path::new(S::DEFAULT_CONFIG));
    let stage = S::build(config, params.current(), &args.options, resume)
        .map_err(|e| format!("{}: {e}", config_path.display()))?;
    let mut state_writer = match &state_path {
        Some(path) => match StateWriter::<S::Checkpoint>::create(path) {
            Ok(writer) => Some(writer),
            Err(e) => {
                warn!(path = %path.display(), error = %e, "cannot keep a checkpoint: a successor will start afresh");
                None
            }
        },
        None => None,
    };
    if S::MANUAL_READINESS {
        service.status_mut().manual_readiness();
    }
    let counters: Counters<S::Counters> = service.counters();
    let host_counters: Counters<HostCounter> = service.counters();

    let bus = service.bus();
    let trigger = match S::WAKE {
        Wake::Sample(topic) => Some(bus.subscriber(topic)?),
        Wake::Periodic => None,
    };
    let mut output = OutputPort(bus.publisher(S::OUTPUT)?);
    let mut side: BusInbox<S::Side> = S::Side::subscribe(bus)?;
    let mut side_out: BusOutbox<S::SideOut> = S::SideOut::advertise(bus)?;
    // A stage with parameters has the parameter port; one without has none to show.
    let has_params = !<S::Params as crate::params::Tunable>::specs().is_empty();
    let mut param_ports = if has_params {
        let requests = bus.subscriber(PARAM_SET)?;
        let mut tables = bus.publisher(PARAM_TABLE)?;
        tables.publish(&params.stamped_table(monotonic_ns(), S::SOURCE))?;
        Some((requests, tables))
    } else {
        None
    };
    // The table is published only when it changes: a late subscriber (a ground link or `auv
    // echo` started later) gets it from the history, handed over here once a second.
    let mut next_param_handover_ns = 0u64;
    // The host degraded a ready stage for a parameter file that could not be used.
    let mut degraded_for_params = false;
    let mut params_noted = false;

    let stage = RefCell::new(stage);
    let rehearse = || stage.borrow_mut().rehearse();
    let body = |cycle: &mut crate::Cycle<'_>, input: Input<'_, S::Trigger>| {
        let mut stage = stage.borrow_mut();
        let now_ns = cycle.now_ns;
        let stepped = matches!(input, Input::Sample(_));
        if degraded_for_params {
            cycle.status.set_state(ServiceState::Ready);
            degraded_for_params = false;
        }
        side_out.refresh();
        let mut cx = StageCycle::<S> {
            now_ns,
            clock: monotonic_ns,
            period_ns,
            status: cycle.status,
            counters: &counters,
            side: &mut side,
            params: &mut params,
            params_changed: false,
            output: &mut output,
            side_out: &mut side_out,
        };
        if let Some(message) = stage.process(&mut cx, input)
            && !cx.output.send(message)
        {
            cx.status.count(host_counters[HostCounter::PublishErr]);
        }
        stage.after_output(&mut cx, stepped);
        let table_changed = cx.params_changed;
        if let Some((requests, tables)) = param_ports.as_mut() {
            take_parameters(
                &mut *stage,
                cycle.status,
                &host_counters,
                &mut params,
                requests,
                tables,
                (now_ns, &mut next_param_handover_ns),
                table_changed,
            );
        }
        // A parameter file that could not be used (moved aside): degraded, saying why, until
        // a change from the ground writes it anew.
        match params.file_problem() {
            Some(problem) => {
                cycle.status.set_note(problem);
                params_noted = true;
                if cycle.status.state() == ServiceState::Ready {
                    cycle.status.set_state(ServiceState::Degraded);
                    degraded_for_params = true;
                }
            }
            None if params_noted => {
                cycle.status.clear_note();
                params_noted = false;
            }
            None => {}
        }
        if let (Some(writer), Some((stamp_ns, record))) =
            (state_writer.as_mut(), stage.checkpoint(now_ns))
        {
            writer.write(stamp_ns, &record);
        }
    };
    match &trigger {
        Some(trigger) => service.run_triggered_rehearsing(trigger, deadline_ns, body, rehearse)?,
        None => {
            let mut body = body;
            service.run_periodic(period_ns, deadline_ns, |cycle| body(cycle, Input::Tick))?
        }
    }
    stage.borrow_mut().finish(monotonic_ns());
    // A clean exit: nothing for a successor to resume.
    if let Some(writer) = state_writer
        && let Err(e) = writer.remove()
    {
        warn!(error = %e, "cannot remove the checkpoint");
    }
    Ok(())
}

/// The parameter changes from the ground, and the table's hand-over to late subscribers.
#[allow(clippy::too_many_arguments)]
fn take_parameters<S: Stage>(
    stage: &mut S,
    status: &mut Status,
    host_counters: &Counters<HostCounter>,
    params: &mut Params<S::Params>,
    requests: &crate::Subscriber<ipc_types::ParamSet>,
    tables: &mut crate::Publisher<ipc_types::ParamTable>,
    (now_ns, next_handover_ns): (u64, &mut u64),
    mut table_changed: bool,
) {
    if now_ns >= *next_handover_ns {
        *next_handover_ns = now_ns + 1_000_000_000;
        if tables.update_connections().is_err() {
            status.count(host_counters[HostCounter::PublishErr]);
        }
    }
    while let Ok(Some(request)) = requests.receive() {
        let Some(result) = params.handle(&request) else {
            continue; // another service's parameter
        };
        status.count(host_counters[HostCounter::ParamSets]);
        table_changed = true;
        if matches!(
            result,
            ipc_types::ParamSetResult::Applied | ipc_types::ParamSetResult::NotSaved
        ) && let Err(error) = stage.retune(params.current())
        {
            warn!(%error, "parameter change not taken");
        }
        info!(id = %request.id, value = request.value, ?result, "parameter change");
    }
    if table_changed
        && tables
            .publish(&params.stamped_table(now_ns, S::SOURCE))
            .is_err()
    {
        status.count(host_counters[HostCounter::PublishErr]);
    }
}
