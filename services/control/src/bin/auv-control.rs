//! `auv-control`: guidance and control on the bus. Wakes on every `nav/state`; reads the two
//! sonars (`sensor/sonar`, horizontal, for both avoidances; `sensor/sonar-vertical`, the head
//! scanning the vertical plane, for the vertical avoidance), the mission, operator commands and the latched abort; publishes `control/setpoint` carrying
//! the navigation sample's `origin_ns`. Navigation stale or invalid → surface; an abort on the
//! bus → surface, latched (even if its publisher dies). Mission progress is kept in a state
//! file every cycle (`auv_control::progress`): a successor goes on from the same waypoint of the
//! same mission once resumed; a clean exit removes it.

use anyhow::Context;
use auv_control::autopilot::{Command, Mode, NavState};
use auv_control::avoidance::SonarContact;
use auv_control::bus::{
    ManualInput, command_from_bus, manual_command, mission_from_bus, nav_age_s, nav_from_bus,
    setpoint_to_bus,
};
use auv_control::file::ControlFile;
use auv_control::plan_intake::{PlanDecision, PlanIntake};
use auv_control::progress::{self, MissionProgress};
use auv_runtime::params::Params;
use auv_runtime::state_file::{self, StateRefused, StateWriter};
use auv_runtime::{AbortLatch, CommonArgs, Input, Service, monotonic_ns};
use clap::Parser;
use ipc_types::topics::{
    COMMAND, MISSION_PLAN, NAV_STATE, PARAM_SET, PARAM_TABLE, SETPOINT, SONAR, SONAR_VERTICAL,
};
use ipc_types::{CommandKind, Header, ParamSetResult, ServiceState, source, status};
use std::cell::{Cell, RefCell};
use std::path::PathBuf;
use tracing::{info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "Guidance and control of the AUV")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The control config (`[autopilot]`, `[process]`, optional `[models]`).
    #[arg(long, default_value = "configs/control.toml")]
    config: PathBuf,
    /// The parameter file: changes from the ground (PARAM_SET) are saved here and applied on
    /// top of the config at the next start. Absent: changes last until the process exits.
    #[arg(long)]
    params: Option<PathBuf>,
    /// The operating limits: a plan or a command outside them is refused and counted.
    #[arg(long, default_value = auv_runtime::limits::DEFAULT_LIMITS_FILE)]
    limits: PathBuf,
}

fn load(path: &PathBuf) -> anyhow::Result<ControlFile> {
    match std::fs::read_to_string(path) {
        Ok(text) => ControlFile::parse(&text).with_context(|| format!("{}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            warn!(path = %path.display(), "no control config; using the defaults");
            Ok(ControlFile::default())
        }
        Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
    }
}

/// What the last autopilot step was given, kept for the rehearsal of the next one.
#[derive(Clone, Copy)]
struct StepInputs {
    nav: NavState,
    command: Command,
    /// How many horizontal-sonar contacts were in use.
    contacts: usize,
    /// How many of the vertical contacts were in use.
    vertical_contacts: usize,
    dt_s: f64,
}

auv_runtime::counters! {
    /// Control's health counters.
    enum ControlCounter {
        Resumed = "resumed",
        NavStale = "nav_stale",
        BadMission = "bad_mission",
        Commands = "commands",
        Aborts = "aborts",
        PublishErr = "publish_err",
        ParamSets = "param_sets",
        BadCommand = "bad_command",
        ManualTimeout = "manual_timeout",
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    Service::start("auv-control", &args.common)?.run_main(|service| run(service, &args))
}

fn run(service: &mut Service, args: &Args) -> anyhow::Result<()> {
    let file = load(&args.config)?;
    let limits = auv_runtime::limits::load(&args.limits)?;
    let mut params = Params::load_logged("control", file.autopilot, args.params.as_deref())?;
    let mut file = file;
    file.autopilot = *params.current();
    let autopilot = file
        .autopilot()
        .context("cannot build the autopilot from the config")?;
    info!(gains = ?file.autopilot.gains, "autopilot ready");

    // A predecessor's progress, read before this process's first write replaces it.
    let progress_path = progress::path_for(&args.common.domain);
    let max_age_ns = file.process.resume_max_age_ns();
    let mut saved_progress = match state_file::read::<MissionProgress>(
        &progress_path,
        monotonic_ns(),
        max_age_ns,
    ) {
        Ok((stamp_ns, saved)) => {
            info!(
                mission = saved.mission_id,
                waypoint = saved.waypoint_index,
                age_ms = monotonic_ns().saturating_sub(stamp_ns) / 1_000_000,
                "the predecessor's mission progress: going on from it once the mission is loaded"
            );
            Some(saved)
        }
        Err(StateRefused::Missing) => None,
        Err(why) => {
            info!(path = %progress_path.display(), %why, "mission progress not taken up");
            None
        }
    };
    let mut progress_file = match StateWriter::<MissionProgress>::create(&progress_path) {
        Ok(writer) => Some(writer),
        Err(e) => {
            warn!(path = %progress_path.display(), error = %e, "cannot keep the mission progress: a restart will start missions again");
            None
        }
    };
    let counters = service.counters::<ControlCounter>();
    let resumed = counters[ControlCounter::Resumed];

    let bus = service.bus();
    let nav_input = bus.subscriber(NAV_STATE)?;
    let sonar = bus.subscriber(SONAR)?;
    let vertical_sonar = bus.subscriber(SONAR_VERTICAL)?;
    let missions = bus.subscriber(MISSION_PLAN)?;
    let commands = bus.subscriber(COMMAND)?;
    let mut abort = AbortLatch::new(bus)?;
    let mut setpoints = bus.publisher(SETPOINT)?;
    let param_requests = bus.subscriber(PARAM_SET)?;
    let mut param_tables = bus.publisher(PARAM_TABLE)?;
    param_tables.publish(&params.stamped_table(monotonic_ns(), source::CONTROL))?;

    let stale_nav = counters[ControlCounter::NavStale];
    let rejected_missions = counters[ControlCounter::BadMission];
    let commands_taken = counters[ControlCounter::Commands];
    let aborts = counters[ControlCounter::Aborts];
    let publish_errors = counters[ControlCounter::PublishErr];
    // The table is published only when it changes: a late subscriber (a ground link or
    // `auv echo` started later) gets it from the history, handed over here once a second.
    let mut next_param_handover_ns = 0u64;
    let param_sets = counters[ControlCounter::ParamSets];

    let mut picture = file.process.sonar_picture();
    let contacts = RefCell::new([SonarContact::default(); 64]);
    let mut vertical_picture = file.process.vertical_sonar_picture();
    let vertical_contacts = RefCell::new([SonarContact::default(); 64]);
    let mut command = Command::default(); // Idle: no thrust until told.
    // The plan flown (its id goes out in every setpoint: the ground link starts a mission only
    // once control holds it).
    let mut intake = PlanIntake::default();
    let mut param_file_degraded = false;
    let refused_commands = counters[ControlCounter::BadCommand];
    let mut last_nav: Option<ipc_types::NavState> = None;
    let mut last_step_ns = 0u64;
    let mut abort_seen = false;
    let mut manual_input: Option<ManualInput> = None;
    let mut manual_fresh = false;
    let manual_timeouts = counters[ControlCounter::ManualTimeout];
    let manual_timeout_ns = file.process.manual_input_timeout_ns();

    let deadline_ns = file.process.nav_deadline_ns();
    // The rehearsal on an early wake (`--prewake-us`): the last step again on a copy of the
    // autopilot, with the same navigation, contacts and command; nothing of it is kept.
    let autopilot = RefCell::new(autopilot);
    let last_step: Cell<Option<StepInputs>> = Cell::new(None);
    let rehearse = || {
        if let Some(step) = last_step.get() {
            let mut scratch = *autopilot.borrow();
            let output = scratch.step_with_vertical_sonar(
                &step.nav,
                &contacts.borrow()[..step.contacts],
                &vertical_contacts.borrow()[..step.vertical_contacts],
                &step.command,
                step.dt_s,
            );
            std::hint::black_box(setpoint_to_bus(&output));
        }
    };
    let body = |cycle: &mut auv_runtime::Cycle<'_>, input: Input<'_, ipc_types::NavState>| {
        let now = cycle.now_ns;
        let mut autopilot = autopilot.borrow_mut();
        let mut contacts = contacts.borrow_mut();
        let mut vertical_contacts = vertical_contacts.borrow_mut();
        let nav_sample = match input {
            Input::Sample(nav) => {
                last_nav = Some(*nav);
                *nav
            }
            Input::Timeout { .. } => {
                cycle.status.count(stale_nav);
                last_nav.unwrap_or_default()
            }
        };
        let age_s = nav_age_s(nav_sample.header.stamp_ns, now);
        let nav: NavState = nav_from_bus(&nav_sample, age_s);

        if let Ok(Some(latched)) = abort.poll() {
            if !abort_seen {
                warn!(issuer = %latched.issuer, reason = %latched.reason, "abort latched: surfacing");
                cycle.status.count(aborts);
                abort_seen = true;
            }
            autopilot.abort();
        }
        while let Ok(Some(received)) = missions.receive() {
            let plan = *received;
            drop(received);
            let decision = intake.decide(&plan);
            if !decision.taken() {
                continue;
            }
            if decision == PlanDecision::Rewritten {
                warn!(
                    mission = plan.mission_id,
                    "a new plan under the id of the one held: taken"
                );
            }
            let checked = limits
                .check_plan(&plan)
                .map_err(|e| e.to_string())
                .and_then(|()| mission_from_bus(&plan).map_err(|e| e.to_string()));
            match checked {
                Ok(mission) => {
                    intake.hold(&plan);
                    info!(
                        mission = plan.mission_id,
                        waypoints = mission.len(),
                        "mission loaded"
                    );
                    autopilot.set_mission(mission);
                    if let Some(saved) = saved_progress.take() {
                        if autopilot.resume_progress(&saved, plan.mission_id) {
                            info!(waypoint = saved.waypoint_index, "mission progress taken up");
                            cycle.status.count(resumed);
                        } else {
                            info!(
                                saved = saved.mission_id,
                                "another mission: starting it at its first waypoint"
                            );
                        }
                    }
                }
                Err(e) => {
                    warn!(mission = plan.mission_id, error = %e, "mission refused");
                    cycle.status.count(rejected_missions);
                }
            }
        }
        let mission_id = intake.held_id();
        while let Ok(Some(received)) = commands.receive() {
            cycle.status.count(commands_taken);
            match received.kind {
                CommandKind::SetMode => {
                    let hold = [
                        (received.depth_m, limits.check_depth_m(received.depth_m)),
                        (
                            received.speed_mps,
                            limits.check_speed_mps(received.speed_mps),
                        ),
                    ];
                    // NaN: keep the current one; anything else must lie within the limits.
                    match hold
                        .iter()
                        .find_map(|(v, r)| (!v.is_nan()).then_some(*r)?.err())
                    {
                        Some(error) => {
                            warn!(issuer = %received.issuer, %error, "mode command refused");
                            cycle.status.count(refused_commands);
                        }
                        None => command = command_from_bus(&received, &nav),
                    }
                }
                CommandKind::ManualInput => manual_input = Some(ManualInput::from_bus(&received)),
                CommandKind::ResumeMission => command.mode = Mode::Mission,
                CommandKind::SetWaypoint => {
                    if autopilot.set_current_waypoint(received.arg as usize) {
                        info!(waypoint = received.arg, "current waypoint set");
                    } else {
                        warn!(
                            waypoint = received.arg,
                            "no such waypoint in the mission: ignored"
                        );
                        cycle.status.count(rejected_missions);
                    }
                }
                CommandKind::PauseMission => {
                    command = Command {
                        mode: Mode::HeadingHold,
                        heading_rad: Some(nav.euler_rad[2]),
                        depth_m: Some(nav.position_ned_m[2]),
                        speed_mps: 0.0,
                        ..Command::default()
                    }
                }
                _ => {}
            }
        }
        if now >= next_param_handover_ns {
            next_param_handover_ns = now + 1_000_000_000;
            if param_tables.update_connections().is_err() {
                cycle.status.count(publish_errors);
            }
        }
        while let Ok(Some(request)) = param_requests.receive() {
            let Some(result) = params.handle(&request) else {
                continue; // another service's parameter
            };
            cycle.status.count(param_sets);
            if matches!(result, ParamSetResult::Applied | ParamSetResult::NotSaved) {
                // Checked by the same validation as `retune`: it cannot refuse here.
                if let Err(error) = autopilot.retune(*params.current()) {
                    warn!(%error, "parameter change not taken by the autopilot");
                }
            }
            info!(id = %request.id, value = request.value, ?result, "parameter change");
            if param_tables
                .publish(&params.stamped_table(now, source::CONTROL))
                .is_err()
            {
                cycle.status.count(publish_errors);
            }
        }
        while let Ok(Some(ping)) = sonar.receive() {
            picture.add_ping(&ping, &nav, now);
        }
        let n = picture.relative_to(&nav, &mut *contacts);
        while let Ok(Some(ping)) = vertical_sonar.receive() {
            vertical_picture.add_ping(&ping, &nav, now);
        }
        let n_vertical = vertical_picture.relative_to(&nav, &mut *vertical_contacts);

        let dt_s = if last_step_ns == 0 {
            0.01
        } else {
            (now - last_step_ns) as f64 * 1e-9
        };
        last_step_ns = now;
        command.manual = manual_command(manual_input, now, manual_timeout_ns);
        let fresh =
            manual_input.is_some_and(|i| ipc_types::is_fresh(i.stamp_ns, now, manual_timeout_ns));
        // A parameter file that could not be used: degraded, saying why, until a change from
        // the ground writes it anew.
        match params.file_problem() {
            Some(problem) => {
                cycle.status.set_state(ServiceState::Degraded);
                cycle.status.set_note(problem);
                param_file_degraded = true;
            }
            None if param_file_degraded => {
                cycle.status.set_state(ServiceState::Ready);
                cycle.status.clear_note();
                param_file_degraded = false;
            }
            None => {}
        }
        if command.mode == Mode::Manual && manual_fresh && !fresh {
            warn!("manual input timed out: no thrust, rudder centred, mass aft");
            cycle.status.count(manual_timeouts);
        }
        manual_fresh = fresh;
        let output = autopilot.step_with_vertical_sonar(
            &nav,
            &contacts[..n],
            &vertical_contacts[..n_vertical],
            &command,
            dt_s.min(0.2),
        );
        last_step.set(Some(StepInputs {
            nav,
            command,
            contacts: n,
            vertical_contacts: n_vertical,
            dt_s: dt_s.min(0.2),
        }));
        let mut setpoint = setpoint_to_bus(&output);
        setpoint.mission_id = mission_id.unwrap_or(0);
        setpoint.header = Header {
            stamp_ns: now,
            origin_ns: if nav_sample.header.origin_ns != 0 {
                nav_sample.header.origin_ns
            } else {
                now
            },
            source: source::CONTROL,
            status: if output.nav_fault {
                status::STALE_INPUT
            } else {
                status::VALID
            },
            ..Header::default()
        };
        if setpoints.publish(&setpoint).is_err() {
            cycle.status.count(publish_errors);
        }
        if let (Some(file), Some(id)) = (progress_file.as_mut(), mission_id) {
            file.write(now, &autopilot.progress(id));
        }
    };
    service.run_triggered_rehearsing(&nav_input, deadline_ns, body, rehearse)?;
    // A clean exit: nothing for a successor to go on from.
    if let Some(file) = progress_file
        && let Err(e) = file.remove()
    {
        warn!(error = %e, "cannot remove the mission progress file");
    }
    Ok(())
}
