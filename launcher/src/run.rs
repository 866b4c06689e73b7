//! `auv run`: the main job. Brings the stack up under the supervisor, waits until every service
//! is ready, sends the mission, shows a live status while it flies, ends when the mission ends
//! (or aborts), brings the stack down, and writes a run folder: `summary.json`, `track.csv`,
//! `track.svg` (from above) and `depth.svg`.

use crate::config::StackConfig;
use crate::metrics::{MissionMetrics, Percentiles};
use crate::mission::Mission;
use crate::plots::{Series, svg};
use crate::supervisor::Supervisor;
use crate::tools::StatusRow;
use auv_runtime::{Domain, monotonic_ns};
use ipc_types::topics::{ACTUATORS, COMMAND, MISSION_PLAN, NAV_STATE, SETPOINT, SIM_TRUTH};
use ipc_types::{
    Command, CommandKind, ControlMode, Header, Name32, SimTruth, setpoint_flags, source,
};
use serde::Serialize;
use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use tracing::{info, warn};

const S: u64 = 1_000_000_000;

/// Options of one `auv run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub mission: PathBuf,
    /// Where the summary goes (also written into the run folder).
    pub summary: Option<PathBuf>,
    /// Run folders are made under this directory.
    pub runs_dir: PathBuf,
    /// How long to wait for every service to be ready (s).
    pub ready_timeout_s: f64,
    /// Print the live status line.
    pub live: bool,
}

/// The latency figures of the summary (µs).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct LatencySummary {
    pub samples: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl From<Percentiles> for LatencySummary {
    fn from(p: Percentiles) -> Self {
        Self {
            samples: p.samples,
            p50: p.p50,
            p99: p.p99,
            p999: p.p999,
            max: p.max,
        }
    }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub mission: String,
    pub completed: bool,
    pub aborted: bool,
    pub abort_reason: Option<String>,
    pub duration_s: f64,
    pub waypoints_reached: u32,
    pub waypoints_total: u32,
    pub max_cross_track_m: f64,
    /// Closest approach to an obstacle's surface (m); null when the scenario has none.
    pub min_obstacle_clearance_m: Option<f64>,
    /// RMS of the estimate's 3-D position error against `sim/truth` (m).
    pub nav_error_rms_m: Option<f64>,
    pub max_nav_error_m: Option<f64>,
    pub services: Vec<StatusRow>,
    /// IMU frame arrival to actuator command written.
    pub e2e_latency_us: LatencySummary,
    /// Every fault injected during the mission (`auv inject`), to line up with its effects.
    pub faults: Vec<crate::metrics::InjectedFault>,
    pub run_dir: PathBuf,
    /// The flight recorder's MCAP files in the run folder (empty when the stack has none).
    pub recording: Vec<PathBuf>,
}

struct TrackPoint {
    t_s: f64,
    truth: [f64; 3],
    estimate: [f64; 3],
    heading_deg: f64,
    rudder_deg: f64,
    mass_m: f64,
}

/// Runs `config` with the mission in `options` and returns the summary (the run folder is
/// written whatever the outcome).
pub fn run(
    mut config: StackConfig,
    domain: Domain,
    options: &RunOptions,
) -> anyhow::Result<Summary> {
    let limits = auv_runtime::limits::load(std::path::Path::new(
        auv_runtime::limits::DEFAULT_LIMITS_FILE,
    ))?;
    let mission = Mission::load(&options.mission, &limits)?;
    let run_dir = make_run_dir(&options.runs_dir)?;
    config.with_run_dir(Some(&run_dir));
    info!(mission = %mission.file.display(), run_dir = %run_dir.display(), "auv run");
    let mut supervisor = Supervisor::new(config, domain)?;

    let bus = supervisor.bus();
    let ports = Ports {
        plans: bus.publisher(MISSION_PLAN)?,
        commands: bus.publisher(COMMAND)?,
        setpoints: bus.subscriber(SETPOINT)?,
        navs: bus.subscriber(NAV_STATE)?,
        truths: bus.subscriber(SIM_TRUTH)?,
        actuators: bus.subscriber(ACTUATORS)?,
        faults: bus.subscriber(ipc_types::topics::FAULT_INJECTED)?,
    };
    let result = fly(&mut supervisor, ports, &mission, options);
    let (outcome, duration_s, metrics, track, reached, total) = match result {
        Ok(flown) => flown,
        Err(e) => {
            supervisor.stop();
            return Err(e);
        }
    };
    finish(
        supervisor, &mission, &run_dir, options, outcome, duration_s, &metrics, &track, reached,
        total,
    )
}

/// The bus ports `auv run` uses; dropped before the stack is stopped, so the launcher's check
/// that the domain's shared memory is gone is not fooled by its own ports.
struct Ports {
    plans: auv_runtime::Publisher<ipc_types::MissionPlan>,
    commands: auv_runtime::Publisher<Command>,
    setpoints: auv_runtime::Subscriber<ipc_types::Setpoint>,
    navs: auv_runtime::Subscriber<ipc_types::NavState>,
    truths: auv_runtime::Subscriber<SimTruth>,
    actuators: auv_runtime::Subscriber<ipc_types::ActuatorState>,
    faults: auv_runtime::Subscriber<ipc_types::FaultInjection>,
}

type Flown = (Outcome, f64, MissionMetrics, Vec<TrackPoint>, u32, u32);

fn fly(
    supervisor: &mut Supervisor,
    ports: Ports,
    mission: &Mission,
    options: &RunOptions,
) -> anyhow::Result<Flown> {
    let Ports {
        mut plans,
        mut commands,
        setpoints,
        navs,
        truths,
        actuators,
        faults,
    } = ports;
    let no_metrics = || MissionMetrics::new(vec![]);

    // 1. Up: every service ready.
    let up_since = monotonic_ns();
    let mut last_line = 0;
    while !supervisor.all_ready() {
        supervisor.poll()?;
        let now = monotonic_ns();
        if supervisor.shutdown_requested() {
            return Ok((
                Outcome::aborted("interrupted before the stack was ready"),
                0.0,
                no_metrics(),
                vec![],
                0,
                0,
            ));
        }
        if supervisor.abort_latched() || !supervisor.failed().is_empty() {
            let reason = format!("services failed while starting: {:?}", supervisor.failed());
            return Ok((Outcome::aborted(&reason), 0.0, no_metrics(), vec![], 0, 0));
        }
        if now - up_since > (options.ready_timeout_s * 1e9) as u64 {
            let waiting: Vec<String> = supervisor
                .rows()
                .iter()
                .filter(|r| {
                    !matches!(
                        r.state,
                        ipc_types::SupervisedState::Ready | ipc_types::SupervisedState::Degraded
                    )
                })
                .map(|r| r.name.as_str().to_owned())
                .collect();
            let reason = format!(
                "not ready within {} s: {}",
                options.ready_timeout_s,
                waiting.join(", ")
            );
            return Ok((Outcome::aborted(&reason), 0.0, no_metrics(), vec![], 0, 0));
        }
        if options.live && now - last_line > S {
            last_line = now;
            let ready = supervisor
                .rows()
                .iter()
                .filter(|r| {
                    matches!(
                        r.state,
                        ipc_types::SupervisedState::Ready | ipc_types::SupervisedState::Degraded
                    )
                })
                .count();
            eprintln!(
                "[ up {:5.1} s] {ready}/{} services ready",
                (now - up_since) as f64 / 1e9,
                supervisor.rows().len()
            );
        }
    }
    info!(
        after_s = (monotonic_ns() - up_since) as f64 / 1e9,
        "every service is ready; sending the mission"
    );

    // 2. The mission, then the mode.
    plans.publish(&mission.plan)?;
    let mission_start = monotonic_ns();
    let mut metrics = MissionMetrics::new(mission.waypoints());
    let mut track: Vec<TrackPoint> = Vec::new();
    let mut truth_window: VecDeque<SimTruth> = VecDeque::with_capacity(64);
    let mut last_truth: Option<SimTruth> = None;
    let mut last_setpoint: Option<ipc_types::Setpoint> = None;
    let mut last_nav: Option<ipc_types::NavState> = None;
    let mut mission_seen = false;
    let mut next_command_ns = 0;
    let mut next_track_ns = 0;
    let (mut reached, mut total) = (0, mission.spec.waypoints.len() as u32);
    let outcome = loop {
        supervisor.poll()?;
        let now = monotonic_ns();
        let _ = plans.update_connections();
        if !mission_seen && now >= next_command_ns {
            next_command_ns = now + S / 2;
            commands.publish(&Command {
                header: Header::stamped(now, source::LAUNCHER),
                kind: CommandKind::SetMode,
                mode: ControlMode::Mission,
                heading_rad: f64::NAN,
                depth_m: f64::NAN,
                speed_mps: f64::NAN,
                issuer: Name32::new("auv run"),
                ..Command::default()
            })?;
        }
        while let Some(truth) = truths.receive()? {
            if truth_window.len() == 64 {
                truth_window.pop_front();
            }
            truth_window.push_back(*truth);
            last_truth = Some(*truth);
        }
        while let Some(nav) = navs.receive()? {
            if mission_seen
                && nav.header.has(ipc_types::status::VALID)
                && let Some(truth) = truth_window
                    .iter()
                    .min_by_key(|t| t.header.stamp_ns.abs_diff(nav.header.stamp_ns))
            {
                metrics.on_nav(nav.position_ned_m, truth.position_ned_m);
            }
            last_nav = Some(*nav);
        }
        while let Some(fault) = faults.receive()? {
            let t_s = (fault.header.stamp_ns as f64 - mission_start as f64) / 1e9;
            metrics.on_fault(t_s, &fault);
        }
        while let Some(state) = actuators.receive()? {
            if mission_seen && state.e2e_latency_ns > 0 {
                metrics.e2e.record_ns(state.e2e_latency_ns);
            }
        }
        if let Some(setpoint) = setpoints.latest()? {
            if setpoint.mission_id == mission.plan.mission_id
                && setpoint.mode == ControlMode::Mission
            {
                mission_seen = true;
            }
            last_setpoint = Some(setpoint);
        }
        if let (Some(truth), Some(setpoint)) = (&last_truth, &last_setpoint)
            && mission_seen
        {
            metrics.on_truth(
                [truth.position_ned_m[0], truth.position_ned_m[1]],
                setpoint.waypoint_index as usize,
                truth.nearest_obstacle_m,
            );
            if now >= next_track_ns {
                next_track_ns = now + S / 10;
                track.push(TrackPoint {
                    t_s: (now - mission_start) as f64 / 1e9,
                    truth: truth.position_ned_m,
                    estimate: last_nav.map_or([f64::NAN; 3], |n| n.position_ned_m),
                    heading_deg: truth.euler_rad[2].to_degrees(),
                    rudder_deg: truth.rudder_rad.to_degrees(),
                    mass_m: truth.mass_position_m,
                });
            }
        }
        let elapsed_s = (now - mission_start) as f64 / 1e9;
        if let Some(setpoint) = &last_setpoint
            && setpoint.mission_id == mission.plan.mission_id
        {
            reached = setpoint.waypoints_reached;
            total = setpoint.waypoints_total.max(total);
            if setpoint.flags & setpoint_flags::MISSION_COMPLETE != 0 {
                break Outcome::completed();
            }
        }
        if supervisor.abort_latched() {
            break Outcome::aborted(&format!(
                "command/abort latched: failed services {:?}",
                supervisor.failed()
            ));
        }
        if last_setpoint.is_some_and(|s| s.flags & setpoint_flags::ABORT_LATCHED != 0) {
            break Outcome::aborted("control latched an abort");
        }
        if supervisor.shutdown_requested() {
            break Outcome::aborted("interrupted");
        }
        if elapsed_s > mission.spec.time_limit_s {
            break Outcome::aborted(&format!(
                "time limit of {} s reached",
                mission.spec.time_limit_s
            ));
        }
        if options.live && now - last_line > S {
            last_line = now;
            live_line(
                elapsed_s,
                last_setpoint.as_ref(),
                last_truth.as_ref(),
                supervisor,
            );
        }
    };
    let duration_s = (monotonic_ns() - mission_start) as f64 / 1e9;
    Ok((outcome, duration_s, metrics, track, reached, total))
}

struct Outcome {
    completed: bool,
    reason: Option<String>,
}

impl Outcome {
    fn completed() -> Self {
        Self {
            completed: true,
            reason: None,
        }
    }
    fn aborted(reason: &str) -> Self {
        Self {
            completed: false,
            reason: Some(reason.to_owned()),
        }
    }
}

fn live_line(
    elapsed_s: f64,
    setpoint: Option<&ipc_types::Setpoint>,
    truth: Option<&SimTruth>,
    supervisor: &Supervisor,
) {
    let mut line = format!("[{elapsed_s:6.1} s]");
    if let Some(s) = setpoint {
        line += &format!(
            " {:?} wp {}/{}",
            s.mode,
            s.waypoint_index + 1,
            s.waypoints_total
        );
    }
    if let Some(t) = truth {
        let speed = t.velocity_ned_mps[..2]
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        line += &format!(
            "  N {:7.1} E {:7.1}  depth {:5.2} m  hdg {:4.0}°  {:4.2} m/s",
            t.position_ned_m[0],
            t.position_ned_m[1],
            t.position_ned_m[2],
            t.euler_rad[2].to_degrees().rem_euclid(360.0),
            speed
        );
    }
    let rows = supervisor.rows();
    let not_ready: Vec<String> = rows
        .iter()
        .filter(|r| r.state != ipc_types::SupervisedState::Ready)
        .map(|r| format!("{}:{:?}", r.name.as_str(), r.state))
        .collect();
    let misses: u64 = rows.iter().map(|r| r.deadline_misses).sum();
    if not_ready.is_empty() {
        line += &format!(" | {} ready, {misses} misses", rows.len());
    } else {
        line += &format!(" | {}", not_ready.join(" "));
    }
    eprintln!("{line}");
}

fn make_run_dir(runs: &Path) -> anyhow::Result<PathBuf> {
    // Seconds since the epoch keep names sortable without a date library.
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut dir = runs.join(format!("run-{stamp}"));
    let mut n = 1;
    while dir.exists() {
        dir = runs.join(format!("run-{stamp}-{n}"));
        n += 1;
    }
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    supervisor: Supervisor,
    mission: &Mission,
    run_dir: &Path,
    options: &RunOptions,
    outcome: Outcome,
    duration_s: f64,
    metrics: &MissionMetrics,
    track: &[TrackPoint],
    reached: u32,
    total: u32,
) -> anyhow::Result<Summary> {
    let rows: Vec<StatusRow> = supervisor.rows().iter().map(StatusRow::from).collect();
    let down = supervisor.stop();
    if !down.leftover_files.is_empty() {
        warn!(
            files = down.leftover_files.len(),
            "shared-memory files left behind"
        );
    }
    let finite = |v: f64| v.is_finite().then_some((v * 1000.0).round() / 1000.0);
    let summary = Summary {
        mission: mission.spec.name.clone(),
        completed: outcome.completed,
        aborted: !outcome.completed,
        abort_reason: outcome.reason,
        duration_s: (duration_s * 10.0).round() / 10.0,
        waypoints_reached: reached,
        waypoints_total: total,
        max_cross_track_m: (metrics.max_cross_track_m * 1000.0).round() / 1000.0,
        min_obstacle_clearance_m: finite(metrics.min_obstacle_clearance_m),
        nav_error_rms_m: finite(metrics.nav_error_rms_m()),
        max_nav_error_m: finite(metrics.max_nav_error_m),
        services: rows,
        e2e_latency_us: metrics.e2e.percentiles_us().into(),
        faults: metrics.faults.clone(),
        run_dir: run_dir.to_owned(),
        recording: recording_files(run_dir),
    };
    write_run_dir(run_dir, &summary, mission, track)?;
    if let Some(path) = &options.summary {
        std::fs::write(path, serde_json::to_string_pretty(&summary)?)?;
    }
    Ok(summary)
}

/// The MCAP files under the run folder, sorted (the recorder has stopped by now).
fn recording_files(run_dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run_dir.join("recording"))
        .map(|entries| {
            entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

fn write_run_dir(
    dir: &Path,
    summary: &Summary,
    mission: &Mission,
    track: &[TrackPoint],
) -> anyhow::Result<()> {
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(summary)?,
    )?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("track.csv"))?);
    writeln!(
        csv,
        "t_s,truth_north_m,truth_east_m,truth_depth_m,nav_north_m,nav_east_m,nav_depth_m,heading_deg,rudder_deg,mass_m"
    )?;
    for p in track {
        writeln!(
            csv,
            "{:.2},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.2},{:.2},{:.4}",
            p.t_s,
            p.truth[0],
            p.truth[1],
            p.truth[2],
            p.estimate[0],
            p.estimate[1],
            p.estimate[2],
            p.heading_deg,
            p.rudder_deg,
            p.mass_m
        )?;
    }
    csv.flush()?;
    // From above: east to the right, north up.
    let truth: Vec<[f64; 2]> = track.iter().map(|p| [p.truth[1], p.truth[0]]).collect();
    let estimate: Vec<[f64; 2]> = track
        .iter()
        .map(|p| [p.estimate[1], p.estimate[0]])
        .collect();
    let waypoints: Vec<[f64; 2]> = mission.waypoints().iter().map(|w| [w[1], w[0]]).collect();
    let top = svg(
        &format!("track: {}", mission.spec.name),
        "east (m)",
        "north (m)",
        &[
            Series::line("truth", "black", &truth),
            Series::line("estimate", "blue", &estimate),
            Series::markers("waypoints", "red", &waypoints),
        ],
        true,
    );
    std::fs::write(dir.join("track.svg"), top)?;
    let depth_truth: Vec<[f64; 2]> = track.iter().map(|p| [p.t_s, -p.truth[2]]).collect();
    let depth_estimate: Vec<[f64; 2]> = track.iter().map(|p| [p.t_s, -p.estimate[2]]).collect();
    let side = svg(
        "depth",
        "time (s)",
        "height above the surface (m)",
        &[
            Series::line("truth", "black", &depth_truth),
            Series::line("estimate", "blue", &depth_estimate),
        ],
        false,
    );
    std::fs::write(dir.join("depth.svg"), side)?;
    Ok(())
}
