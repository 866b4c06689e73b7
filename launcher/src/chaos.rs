//! `auv chaos`: fly the default mission on the simulated vehicle while injecting random faults,
//! and check the invariants throughout.
//!
//! The stack runs under its own `auv up` (a child process) in a fresh domain; this process is
//! the operator: it sends the mission (again when it completes, and after a control restart,
//! whose new process starts idle), injects a fault every `min_gap_s`..`max_gap_s`, and watches
//! the bus with [`StackWatch`]. Invariants:
//! - no non-finite or out-of-range command reaches an actuator, and no setpoint without a
//!   navigation fault stands on stale data (checked on every sample);
//! - on the loss of control the actuators are safe (thrust 0, rudder 0) within 1 s, and on a
//!   navigation gap longer than control's time-out control surfaces within 1 s of its start;
//! - every service is back to `ready` within 30 s of each fault's end;
//! - the vehicle (the simulator's truth) never goes more than [`DEPTH_MARGIN_M`] below the
//!   mission's deepest waypoint (a mission with altitude-referenced legs has no such bound);
//! - the domain's shared-memory file count stays within 10 % of its count at the start.
//!
//! The report lists every fault with its detection, safe-state and recovery times, and the
//! percentiles of each over the run.

use crate::inject::{Injection, inject};
use crate::mission::Mission;
use crate::watch::{Snapshot, StackWatch};
use auv_runtime::{Bus, Domain, monotonic_ns};
use ipc_types::topics::{COMMAND, MISSION_PLAN};
use ipc_types::{
    Command, CommandKind, ControlMode, FaultKind, Header, Name32, SupervisedState, setpoint_flags,
    source,
};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Duration;
use tracing::{info, warn};

const S: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

/// How far below the mission's deepest waypoint the vehicle may go under faults (m): a depth
/// sensor stuck for its 3 s at 1.5 m/s with the pitch of a dive, with room to spare; a filter
/// flying on a wrong attitude goes past it.
pub const DEPTH_MARGIN_M: f64 = 2.0;

/// What `auv chaos` was asked.
#[derive(Debug, Clone)]
pub struct ChaosOptions {
    pub duration_s: f64,
    pub seed: u64,
    pub config: PathBuf,
    pub mission: PathBuf,
    pub domain: Domain,
    /// Seconds between one fault's recovery and the next injection: uniform in this range.
    pub min_gap_s: f64,
    pub max_gap_s: f64,
    /// Where the stack records the soak (`auv up --run-dir`): every topic's MCAP and the
    /// services' logs, to look at a broken invariant afterwards. None: nothing recorded.
    pub run_dir: Option<PathBuf>,
}

/// One fault of the run.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosFault {
    /// Seconds after the stack was up.
    pub t_s: f64,
    pub fault: String,
    pub target: String,
    pub detect_ms: Option<f64>,
    pub safe_ms: Option<f64>,
    pub recover_ms: Option<f64>,
    /// Invariants this fault broke (empty: none).
    pub broken: Vec<String>,
}

/// Percentiles of one figure over the run (ms).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Percentiles {
    pub count: usize,
    pub p50: f64,
    pub p90: f64,
    pub max: f64,
}

impl Percentiles {
    fn of(mut values: Vec<f64>) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        Self {
            count: values.len(),
            p50: at(0.5),
            p90: at(0.9),
            max: values[values.len() - 1],
        }
    }
}

/// The report of one run.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosReport {
    pub seed: u64,
    pub duration_s: f64,
    pub faults: Vec<ChaosFault>,
    pub detect_ms: Percentiles,
    pub safe_ms: Percentiles,
    pub recover_ms: Percentiles,
    pub missions_completed: u32,
    pub waypoints_reached: u32,
    pub shared_memory_files_start: usize,
    pub shared_memory_files_max: usize,
    /// The deepest the vehicle went (m, the simulator's truth), and the bound it was held to.
    pub deepest_m: f64,
    pub depth_limit_m: Option<f64>,
    /// Every broken invariant, with the time (s) it was seen.
    pub violations: Vec<String>,
    /// A SIGTERM or SIGINT ended the soak before its duration: the figures are of what ran.
    pub interrupted: bool,
}

/// The faults chaos draws from: every row of the fault table that the stack survives without
/// an abort (a crash loop of a critical service ends the mission by design).
const MENU: &[(&str, &str, f64, f64)] = &[
    // (fault, target, duration s, value)
    ("kill", "estimator", 0.0, 0.0),
    ("kill", "control", 0.0, 0.0),
    ("kill", "mass-shifter", 0.0, 0.0),
    ("kill", "actuators", 0.0, 0.0),
    ("kill", "imu", 0.0, 0.0),
    ("kill", "dvl", 0.0, 0.0),
    ("kill", "gps", 0.0, 0.0),
    ("kill", "depth", 0.0, 0.0),
    ("kill", "sonar", 0.0, 0.0),
    ("kill", "sonar-vertical", 0.0, 0.0),
    ("stop", "estimator", 1.5, 0.0),
    ("stop", "control", 1.0, 0.0),
    ("dropout", "dvl", 4.0, 0.0),
    ("dropout", "depth", 2.0, 0.0),
    ("corrupt", "imu", 3.0, 0.1),
    ("truncate", "gps", 3.0, 0.0),
    ("stuck", "depth", 3.0, 0.0),
    ("nan", "dvl", 2.0, 0.0),
    ("glitch", "gps", 0.0, 30.0),
    ("bottom-lock-loss", "dvl", 3.0, 0.0),
];

/// xorshift64*: a seeded, dependency-free draw.
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn all_ready(s: &Snapshot) -> bool {
    !s.rows.is_empty()
        && s.rows
            .iter()
            .all(|r| matches!(r.state, SupervisedState::Ready | SupervisedState::Degraded))
}

/// Runs the soak; the report is returned whether or not invariants held.
pub fn chaos(options: &ChaosOptions) -> anyhow::Result<ChaosReport> {
    let domain = &options.domain;
    let exe = std::env::current_exe()?;
    // From here a SIGTERM or SIGINT ends the soak (below) instead of this process, so the
    // stack it starts is always stopped with it.
    auv_runtime::shutdown::Shutdown::install()?;
    let mut up = std::process::Command::new(&exe);
    up.args(["up", "--domain", domain.name(), "--config"])
        .arg(&options.config)
        .stdin(std::process::Stdio::null());
    if let Some(dir) = &options.run_dir {
        up.arg("--run-dir").arg(dir);
    }
    let mut stack = up.spawn()?;
    let result = soak(options);
    // SAFETY: SIGTERM to the `auv up` this function started: it stops the stack in order.
    unsafe { libc::kill(stack.id() as libc::pid_t, libc::SIGTERM) };
    let _ = stack.wait();
    result
}

/// The operator's part: keeps the mission flying (again once complete, and after a control
/// restart, whose new process starts idle).
struct Operator {
    plans: auv_runtime::Publisher<ipc_types::MissionPlan>,
    commands: auv_runtime::Publisher<Command>,
    mission: Mission,
    next_command_ns: u64,
    missions_completed: u32,
    waypoints_reached: u32,
}

impl Operator {
    fn fly(&mut self, watch: &StackWatch, now: u64) -> anyhow::Result<()> {
        let setpoint = watch.snapshot().setpoint.map(|p| p.value);
        if let Some(p) = setpoint
            && p.mission_id == self.mission.plan.mission_id
            && p.flags & setpoint_flags::MISSION_COMPLETE != 0
        {
            self.missions_completed += 1;
            self.waypoints_reached += p.waypoints_reached;
            info!(
                missions_completed = self.missions_completed,
                "mission complete; flying it again"
            );
            self.mission.plan.mission_id = self.mission.plan.mission_id.wrapping_add(2) | 1;
            self.next_command_ns = 0;
        }
        let flying = setpoint.is_some_and(|p| {
            p.mode == ControlMode::Mission && p.mission_id == self.mission.plan.mission_id
        });
        if !flying && now >= self.next_command_ns {
            self.next_command_ns = now + S;
            self.plans.publish(&self.mission.plan)?;
            self.commands.publish(&Command {
                header: Header::stamped(now, source::TOOL),
                kind: CommandKind::SetMode,
                mode: ControlMode::Mission,
                heading_rad: f64::NAN,
                depth_m: f64::NAN,
                speed_mps: f64::NAN,
                issuer: Name32::new("auv chaos"),
                ..Command::default()
            })?;
        }
        Ok(())
    }
}

fn soak(options: &ChaosOptions) -> anyhow::Result<ChaosReport> {
    let domain = &options.domain;
    let mut watch = StackWatch::open(domain)?;
    let bus = Bus::open(domain, &format!("auv-chaos-{}", std::process::id()))?;
    let mut operator = Operator {
        plans: bus.publisher(MISSION_PLAN)?,
        commands: bus.publisher(COMMAND)?,
        mission: Mission::load(
            &options.mission,
            &auv_runtime::limits::load(std::path::Path::new(
                auv_runtime::limits::DEFAULT_LIMITS_FILE,
            ))?,
        )?,
        next_command_ns: 0,
        missions_completed: 0,
        waypoints_reached: 0,
    };
    let waypoints = &operator.mission.spec.waypoints;
    let depth_limit_m = waypoints
        .iter()
        .map(|w| w.depth_m.filter(|_| w.altitude_m.is_none()))
        .collect::<Option<Vec<f64>>>()
        .map(|depths| depths.into_iter().fold(0.0, f64::max) + DEPTH_MARGIN_M);
    if let Some(limit) = depth_limit_m {
        watch.set_depth_limit(limit);
    }
    if watch
        .wait_until(Duration::from_secs(180), all_ready)?
        .is_none()
    {
        anyhow::bail!("the stack did not come up within 180 s");
    }
    let up_ns = monotonic_ns();
    let files_start = domain.resource_files().len();
    let mut files_max = files_start;
    let mut draw = Draw(options.seed.max(1).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut faults: Vec<ChaosFault> = Vec::new();
    let mut violations: Vec<String> = Vec::new();
    let end_ns = up_ns + (options.duration_s * 1e9) as u64;
    let mut next_fault_ns = up_ns + 10 * S;
    let mut seen_violations = 0;
    let mut next_files_ns = 0;
    // SIGTERM or SIGINT ends the soak at its next turn (the fault under way finishes first)
    // and the stack is stopped in order.
    let shutdown = auv_runtime::shutdown::Shutdown::install()?;

    while monotonic_ns() < end_ns && !shutdown.requested() {
        let now = monotonic_ns();
        watch.poll()?;
        operator.fly(&watch, now)?;
        if now >= next_files_ns {
            next_files_ns = now + S;
            files_max = files_max.max(domain.resource_files().len());
        }
        if watch.violations().len() > seen_violations {
            for v in &watch.violations()[seen_violations..] {
                violations.push(format!("{:.1} s: {v}", (now - up_ns) as f64 / 1e9));
            }
            seen_violations = watch.violations().len();
        }
        if now < next_fault_ns {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        let (fault, target, duration_s, value) = MENU[(draw.next() % MENU.len() as u64) as usize];
        info!(fault, target, "injecting");
        let record = run_fault(
            &mut watch,
            &mut operator,
            domain,
            (fault, target, duration_s, value),
            up_ns,
        )?;
        for broken in &record.broken {
            violations.push(format!("{:.1} s: {fault} {target}: {broken}", record.t_s));
        }
        info!(?record, "fault done");
        faults.push(record);
        next_fault_ns =
            monotonic_ns() + (draw.uniform(options.min_gap_s, options.max_gap_s) * 1e9) as u64;
    }
    watch.poll()?;
    for v in &watch.violations()[seen_violations..] {
        violations.push(format!("end: {v}"));
    }
    let waypoints_reached = operator.waypoints_reached
        + watch
            .snapshot()
            .setpoint
            .filter(|p| p.value.mission_id == operator.mission.plan.mission_id)
            .map_or(0, |p| p.value.waypoints_reached);
    let figure =
        |f: fn(&ChaosFault) -> Option<f64>| Percentiles::of(faults.iter().filter_map(f).collect());
    if files_max > files_start + files_start / 10 {
        violations.push(format!(
            "shared-memory files grew from {files_start} to {files_max}"
        ));
    }
    Ok(ChaosReport {
        seed: options.seed,
        duration_s: options.duration_s,
        detect_ms: figure(|f| f.detect_ms),
        safe_ms: figure(|f| f.safe_ms),
        recover_ms: figure(|f| f.recover_ms),
        faults,
        missions_completed: operator.missions_completed,
        waypoints_reached,
        shared_memory_files_start: files_start,
        shared_memory_files_max: files_max,
        deepest_m: watch.deepest_m(),
        depth_limit_m,
        interrupted: shutdown.requested(),
        violations,
    })
}

/// Injects one fault and follows it to recovery (every service ready again; control flying
/// the mission again), measuring its times and checking its bounds.
fn run_fault(
    watch: &mut StackWatch,
    operator: &mut Operator,
    domain: &Domain,
    (fault, target, duration_s, value): (&str, &str, f64, f64),
    up_ns: u64,
) -> anyhow::Result<ChaosFault> {
    let kind = FaultKind::from_name(fault).expect("the menu names known faults");
    let injection = Injection {
        kind,
        target: target.to_owned(),
        duration_s,
        value,
        priority: 0,
    };
    let started_ns = monotonic_ns();
    // `stop` blocks for its duration: inject from a thread and keep watching.
    let worker = {
        let domain = domain.clone();
        std::thread::spawn(move || inject(&domain, &injection))
    };
    // Times count from the injection's own record (stamped just before the signal, or when
    // the simulator applied a device fault), not from the tool's start.
    let mut t0 = None;
    while t0.is_none() && monotonic_ns() < started_ns + 10 * S {
        watch.poll()?;
        operator.fly(watch, monotonic_ns())?;
        t0 = watch
            .injections()
            .iter()
            .rev()
            .find(|i| {
                i.value.kind == kind
                    && i.value.target.as_str() == target
                    && i.value.header.stamp_ns >= started_ns
            })
            .map(|i| i.value.header.stamp_ns);
        if t0.is_none() && worker.is_finished() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let t0 = t0.unwrap_or(started_ns);
    let mut broken = Vec::new();
    let mut detect_ns = None;
    let mut safe_ns = None;
    let fault_end_ns = t0 + (duration_s * 1e9) as u64;
    let process_fault = kind.is_process_fault();
    let recover_deadline = fault_end_ns + 30 * S;
    let mut recovered_ns = None;
    let shutdown = auv_runtime::shutdown::Shutdown::install()?;
    while monotonic_ns() < recover_deadline && !shutdown.requested() {
        let now = monotonic_ns();
        watch.poll()?;
        operator.fly(watch, now)?;
        let s = watch.snapshot();
        if process_fault
            && detect_ns.is_none()
            && let Some(row) = s.row(target)
            && row.last_end_ns >= t0
        {
            detect_ns = Some(row.last_end_ns);
        }
        if safe_ns.is_none() {
            safe_ns = match target {
                "control" | "actuators" => watch
                    .actuator_states()
                    .find(|a| {
                        a.header.stamp_ns > t0 && a.thrust_cmd_n == 0.0 && a.rudder_cmd_rad == 0.0
                    })
                    .map(|a| a.header.stamp_ns),
                "estimator" => watch
                    .setpoints()
                    .find(|p| p.header.stamp_ns > t0 && p.flags & setpoint_flags::NAV_FAULT != 0)
                    .map(|p| p.header.stamp_ns),
                _ => None,
            };
        }
        let flying = s.setpoint.is_some_and(|p| {
            p.value.mode == ControlMode::Mission && p.value.flags & setpoint_flags::NAV_FAULT == 0
        });
        if worker.is_finished() && now >= fault_end_ns && all_ready(s) && flying {
            recovered_ns = Some(now);
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    match worker.join() {
        Ok(Ok(_)) => {}
        Ok(Err(e)) => broken.push(format!("the injection failed: {e:#}")),
        Err(_) => broken.push("the injection thread panicked".into()),
    }
    // Bounds: control lost → actuators safe within 1 s (their 200 ms time-out, or the new
    // control's idle); the estimator lost past control's time-out → surfacing within 1 s.
    if target == "control" && kind == FaultKind::Stop {
        match safe_ns {
            Some(t) if t - t0 <= S => {}
            Some(t) => broken.push(format!("actuators safe only after {} ms", (t - t0) / MS)),
            None => broken.push("actuators never safe".into()),
        }
    }
    if target == "estimator" && kind == FaultKind::Stop {
        match safe_ns {
            Some(t) if t - t0 <= S => {}
            Some(t) => broken.push(format!("surfaced only after {} ms", (t - t0) / MS)),
            None => broken.push("control never surfaced on stale navigation".into()),
        }
    }
    if recovered_ns.is_none() && !shutdown.requested() {
        let waiting: Vec<String> = watch
            .snapshot()
            .rows
            .iter()
            .filter(|r| !matches!(r.state, SupervisedState::Ready | SupervisedState::Degraded))
            .map(|r| format!("{} {:?}", r.name.as_str(), r.state))
            .collect();
        let s = watch.snapshot();
        let control = s.setpoint.map(|p| {
            format!(
                "mode {:?}, flags {:#x}, waypoint {}/{}, depth ref {:.2} m, thrust {:.1} N, \
                 mass {:+.3} m",
                p.value.mode,
                p.value.flags,
                p.value.waypoint_index,
                p.value.waypoints_total,
                p.value.depth_ref_m,
                p.value.thrust_n,
                p.value.mass_position_m
            )
        });
        // What the actuators and the servo did with it.
        let actuators = s.actuators.map(|a| {
            format!(
                "thrust {:.1} N (commanded {:.1}), rudder {:.3} rad, timed out {}",
                a.value.thrust_n,
                a.value.thrust_cmd_n,
                a.value.rudder_rad,
                a.value.setpoint_timed_out
            )
        });
        let mass = s.mass.map(|m| {
            format!(
                "at {:+.3} m, target {:+.3} m, homed {}, timed out {}",
                m.value.position_m, m.value.target_m, m.value.homed, m.value.setpoint_timed_out
            )
        });
        let nav = s.nav.map(|n| {
            format!(
                "{:?}, position σ {:.1} m, depth {:.2} m, pitch {:.1}°",
                n.value.mode,
                (n.value.covariance_diag[0] + n.value.covariance_diag[1]).sqrt(),
                n.value.position_ned_m[2],
                n.value.euler_rad[1].to_degrees()
            )
        });
        let truth = s.truth.map(|t| {
            format!(
                "depth {:.2} m, pitch {:.1}°, surge {:.2} m/s, mass {:+.3} m, thrust {:.1} N, \
                 antenna dry {}",
                t.value.position_ned_m[2],
                t.value.euler_rad[1].to_degrees(),
                t.value.velocity_body_mps[0],
                t.value.mass_position_m,
                t.value.thrust_n,
                t.value.gps_antenna_dry
            )
        });
        // What the aids did: the estimator's refusals and the GPS driver's fixes and note.
        let counters = |service: &str, names: &[&str]| {
            s.health(service).map(|h| {
                let mut text: Vec<String> = names
                    .iter()
                    .map(|&n| format!("{n} {}", h.value.counter(n).unwrap_or(0)))
                    .collect();
                if !h.value.note.is_empty() {
                    text.push(format!("note {:?}", h.value.note.as_str()));
                }
                text.join(", ")
            })
        };
        let estimator = counters(
            "estimator",
            &[
                "imu_rejected",
                "gps_rejected",
                "dvl_rejected",
                "depth_rejected",
                "aid_resets",
                "not_valid",
            ],
        );
        let gps = counters("gps", &["accepted", "range", "timeout"]);
        broken.push(format!(
            "not recovered within 30 s of the fault's end (not ready: {waiting:?}; control: \
             {control:?}; actuators: {actuators:?}; servo: {mass:?}; navigation: {nav:?}; \
             truth: {truth:?}; \
             estimator: {estimator:?}; gps: {gps:?})"
        ));
        warn!(fault, target, "no recovery");
    }
    let ms = |t: Option<u64>| t.map(|t| t.saturating_sub(t0) as f64 / 1e6);
    Ok(ChaosFault {
        t_s: (t0 - up_ns) as f64 / 1e9,
        fault: fault.to_owned(),
        target: target.to_owned(),
        detect_ms: ms(detect_ns),
        safe_ms: ms(safe_ns),
        recover_ms: ms(recovered_ns),
        broken,
    })
}
