//! Process-level fault injection against real processes: `auv inject` into a running stack,
//! and what the stack must do about each fault (issue 10's table). Each case prints a `FAULT`
//! line with its times from the injection: to detection, to the safe state, to recovery.
//!
//! The fixture stack (three small services) carries the launcher-level cases cheaply; the
//! simulated vehicle (`configs/sim.toml`, ten processes) carries the flight cases.

use auv_launcher::config::StackConfig;
use auv_launcher::watch::{Snapshot, StackWatch};
use auv_runtime::Domain;
use auv_tests::{FaultFigures, Stack, domain_files, ms_between, unique_domain, wait_until};
use ipc_types::{ControlMode, FaultKind, ServiceState, SupervisedState, setpoint_flags};
use std::time::Duration;

const LONG: Duration = Duration::from_secs(20);

/// One simulated vehicle at a time: two would share the same two CPUs and priorities.
static ONE_STACK: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_stack() -> std::sync::MutexGuard<'static, ()> {
    ONE_STACK.lock().unwrap_or_else(|e| e.into_inner())
}

fn watch(stack: &Stack) -> StackWatch {
    StackWatch::open(&Domain::new(&stack.domain).unwrap()).expect("the watcher opens")
}

fn is_up(state: Option<SupervisedState>) -> bool {
    matches!(
        state,
        Some(SupervisedState::Ready | SupervisedState::Degraded)
    )
}

fn all_up(s: &Snapshot, count: usize) -> bool {
    s.rows.len() == count && s.rows.iter().all(|r| is_up(Some(r.state)))
}

fn pid(watch: &StackWatch, service: &str) -> u32 {
    watch.snapshot().row(service).map_or(0, |r| r.pid)
}

/// The stamp of the latest injection of `kind` into `target`, waiting for its record.
fn injection_stamp(watch: &mut StackWatch, kind: FaultKind, target: &str) -> u64 {
    let started = std::time::Instant::now();
    loop {
        watch.poll().unwrap();
        if let Some(record) = watch
            .injections()
            .iter()
            .rev()
            .find(|i| i.value.kind == kind && i.value.target.as_str() == target)
        {
            return record.value.header.stamp_ns;
        }
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "no record of {kind:?} into {target} on fault/injected"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

// ---------------------------------------------------------------------------------------------
// The fixture stack: the launcher's side of kill, crash-loop and clean-up.

const FIXTURE: &str = r#"
[stack]
backoff_initial_ms = 10
backoff_max_ms = 50
max_restarts = 1000
restart_window_ms = 60000

[service.clock]
binary = "auv-fixture"
args = ["--publish-ticks"]
critical = true

[service.relay]
binary = "auv-fixture"
args = ["--trigger-on-ticks"]
depends_on = ["clock"]
"#;

#[test]
fn a_hundred_kills_leave_as_many_shared_memory_files_as_before() {
    let domain = unique_domain("kill100");
    let stack = Stack::up(&domain, FIXTURE);
    let mut watch = watch(&stack);
    assert!(
        watch.wait_until(LONG, |s| all_up(s, 2)).unwrap().is_some(),
        "{}",
        stack.log()
    );
    std::thread::sleep(Duration::from_millis(300));
    let files_before = domain_files(&domain).len();
    let mut detect_ms = Vec::new();
    let mut recover_ms = Vec::new();
    for cycle in 0..100 {
        let old = pid(&watch, "relay");
        assert_ne!(old, 0);
        let t0 = if cycle == 0 {
            // The first through the tool, the rest by the same signal for speed.
            let record = stack.inject(&["kill", "relay"]);
            assert_eq!(record["kind"], "kill");
            assert_eq!(record["target_pid"].as_u64(), Some(u64::from(old)));
            record["header"]["stamp_ns"].as_u64().unwrap()
        } else {
            let t0 = auv_runtime::monotonic_ns();
            // SAFETY: SIGKILL to the fixture the launcher started.
            unsafe { libc::kill(old as libc::pid_t, libc::SIGKILL) };
            t0
        };
        let detected = wait_for(&mut watch, LONG, |w| ended_since(w, "relay", t0))
            .unwrap_or_else(|| panic!("cycle {cycle}: the kill was not seen\n{}", stack.log()));
        let recovered = watch
            .wait_until(LONG, |s| {
                s.row("relay")
                    .is_some_and(|r| r.pid != old && r.pid != 0 && is_up(Some(r.state)))
            })
            .unwrap()
            .unwrap_or_else(|| panic!("cycle {cycle}: relay not back\n{}", stack.log()));
        detect_ms.push(ms_between(t0, detected));
        recover_ms.push(ms_between(t0, recovered));
    }
    assert_eq!(
        watch.snapshot().row("relay").unwrap().restarts,
        100,
        "{}",
        stack.log()
    );
    assert!(
        wait_until(Duration::from_secs(5), || domain_files(&domain).len()
            == files_before),
        "{files_before} shared-memory files before 100 kills, {} after",
        domain_files(&domain).len()
    );
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    FaultFigures {
        fault: "kill ×100".into(),
        target: "relay (fixture)".into(),
        detect_ms: Some(median(&mut detect_ms)),
        safe_ms: None,
        recover_ms: Some(median(&mut recover_ms)),
        lost: format!("nothing: {files_before} shared-memory files before and after"),
    }
    .report();
}

#[test]
fn a_crash_loop_backs_off_until_cleared_and_a_critical_one_latches_the_abort() {
    let domain = unique_domain("crashloop");
    let stack = Stack::up(
        &domain,
        &FIXTURE.replace("max_restarts = 1000", "max_restarts = 6"),
    );
    let mut watch = watch(&stack);
    assert!(
        watch.wait_until(LONG, |s| all_up(s, 2)).unwrap().is_some(),
        "{}",
        stack.log()
    );
    let files_before = domain_files(&domain).len();

    // relay: crash-looping, then cleared before the intensity limit: it comes back.
    let record = stack.inject(&["crash-loop", "relay"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, LONG, |w| ended_since(w, "relay", t0))
        .expect("the launcher killed the crash-looping relay");
    assert!(
        watch
            .wait_until(LONG, |s| s.row("relay").is_some_and(|r| r.restarts >= 3))
            .unwrap()
            .is_some(),
        "relay was not restarted again and again:\n{}",
        stack.log()
    );
    assert!(stack.log().contains("injected fault: failing at start"));
    stack.inject(&["clear", "relay"]);
    let recovered = watch
        .wait_until(LONG, |s| is_up(s.state("relay")))
        .unwrap()
        .unwrap_or_else(|| panic!("relay did not come back after clear:\n{}", stack.log()));
    let restarts = watch.snapshot().row("relay").unwrap().restarts;
    assert!((3..=6).contains(&restarts), "{restarts} restarts");
    assert!(!watch.snapshot().abort_latched);
    FaultFigures {
        fault: "crash-loop, cleared".into(),
        target: "relay (fixture)".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: None,
        recover_ms: Some(ms_between(t0, recovered)),
        lost: format!("nothing; {restarts} restarts with backoff"),
    }
    .report();

    // clock (critical): crash-looping for good: backoff, the intensity limit, failed, abort.
    let record = stack.inject(&["crash-loop", "clock"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let failed = watch
        .wait_until(Duration::from_secs(30), |s| {
            s.state("clock") == Some(SupervisedState::Failed) && s.abort_latched
        })
        .unwrap()
        .unwrap_or_else(|| panic!("clock did not fail with an abort:\n{}", stack.log()));
    // No fork storm: the intensity limit stopped it at its count, and it stays stopped.
    std::thread::sleep(Duration::from_secs(1));
    watch.poll().unwrap();
    let row = *watch.snapshot().row("clock").unwrap();
    assert_eq!(row.state, SupervisedState::Failed);
    assert!(row.restarts <= 6, "{} restarts", row.restarts);
    assert_eq!(row.pid, 0);
    // No growth of shared memory: the failed clock's files are gone, nothing was added.
    let files_after = domain_files(&domain).len();
    assert!(
        files_after <= files_before,
        "{files_before} files before, {files_after} after"
    );
    FaultFigures {
        fault: "crash-loop (critical)".into(),
        target: "clock (fixture)".into(),
        detect_ms: None,
        safe_ms: Some(ms_between(t0, failed)),
        recover_ms: None,
        lost: format!(
            "service failed, abort latched after {} restarts",
            row.restarts
        ),
    }
    .report();
}

#[test]
fn inject_refuses_what_it_cannot_do_with_a_clear_error() {
    let domain = unique_domain("badinject");
    let stack = Stack::up(&domain, FIXTURE);
    let mut watch = watch(&stack);
    assert!(watch.wait_until(LONG, |s| all_up(s, 2)).unwrap().is_some());
    let run = |args: &[&str]| {
        let output = std::process::Command::new(auv_tests::bin("auv"))
            .arg("inject")
            .args(args)
            .args(["--domain", &domain])
            .output()
            .unwrap();
        assert!(!output.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    let error = run(&["kill", "navigator"]);
    assert!(
        error.contains("no service `navigator`") && error.contains("clock, relay"),
        "{error}"
    );
    let error = run(&["dropout", "gps"]);
    assert!(error.contains("auv-sim"), "{error}");
    let error = run(&["stop", "relay"]);
    assert!(error.contains("--for"), "{error}");
    let error = run(&["explode", "relay"]);
    assert!(error.contains("no fault `explode`"), "{error}");
    // A fault the device cannot have is refused before anything is sent.
    let error = run(&["glitch", "imu", "--metres", "10"]);
    assert!(
        error.contains("glitch means nothing for the imu") && error.contains("gps"),
        "{error}"
    );
    // Nothing was harmed.
    watch.poll().unwrap();
    assert!(all_up(watch.snapshot(), 2));
    assert_eq!(watch.snapshot().row("relay").unwrap().restarts, 0);
}

// ---------------------------------------------------------------------------------------------
// The simulated vehicle.

/// The services `auv up` starts from configs/sim.toml: all but those that need a run folder.
fn sim_services() -> usize {
    let file = auv_tests::workspace_root().join("configs/sim.toml");
    let config = StackConfig::load(&file).unwrap_or_else(|e| panic!("{e}"));
    config
        .services
        .iter()
        .filter(|(_, s)| !s.writes_run_dir())
        .count()
}

fn bring_up_vehicle(tag: &str) -> (Stack, StackWatch) {
    let domain = unique_domain(tag);
    let stack = Stack::up_workspace_config(&domain, "configs/sim.toml");
    let mut watch = watch(&stack);
    let services = sim_services();
    assert!(
        watch
            .wait_until(Duration::from_secs(180), |s| all_up(s, services))
            .unwrap()
            .is_some(),
        "the simulated vehicle did not come up:\n{}",
        stack.log()
    );
    (stack, watch)
}

/// Depth hold at 1 m, heading north, 1 m/s; waits until control flies it.
fn fly_depth_hold(stack: &Stack, watch: &mut StackWatch) {
    stack.command(&[
        "mode",
        "depth-hold",
        "--depth-m",
        "1",
        "--heading-deg",
        "0",
        "--speed-mps",
        "1",
    ]);
    assert!(
        watch
            .wait_until(Duration::from_secs(20), |s| s.setpoint.is_some_and(|p| {
                p.value.mode == ControlMode::DepthHold && p.value.thrust_n > 0.0
            }))
            .unwrap()
            .is_some(),
        "control does not fly depth hold:\n{}",
        stack.log()
    );
}

/// Polls until `find` answers a time (a sample's or a row's stamp), or `timeout` passes.
fn wait_for(
    watch: &mut StackWatch,
    timeout: Duration,
    mut find: impl FnMut(&StackWatch) -> Option<u64>,
) -> Option<u64> {
    let started = std::time::Instant::now();
    loop {
        watch.poll().unwrap();
        if let Some(t) = find(watch) {
            return Some(t);
        }
        if started.elapsed() > timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// When the launcher saw `service` end (or killed it), if that was at `t0` or later.
fn ended_since(watch: &StackWatch, service: &str, t0: u64) -> Option<u64> {
    watch
        .snapshot()
        .row(service)
        .map(|r| r.last_end_ns)
        .filter(|&t| t >= t0)
}

/// The stamp of the first setpoint after `t0` for which `condition` holds.
fn first_setpoint(
    watch: &StackWatch,
    t0: u64,
    condition: impl Fn(&ipc_types::Setpoint) -> bool,
) -> Option<u64> {
    watch
        .setpoints()
        .find(|p| p.header.stamp_ns > t0 && condition(p))
        .map(|p| p.header.stamp_ns)
}

fn surfacing_on_stale_navigation(p: &ipc_types::Setpoint) -> bool {
    p.flags & setpoint_flags::NAV_FAULT != 0 && p.thrust_n == 0.0
}

fn flying_depth_hold_on_navigation(p: &ipc_types::Setpoint) -> bool {
    p.flags & setpoint_flags::NAV_FAULT == 0 && p.mode == ControlMode::DepthHold
}

/// Waits until control flies depth hold on navigation from the estimator's new process: a
/// setpoint standing on an IMU sample newer than `replaced_ns` (when the launcher saw the old
/// process end). Returns when (the setpoint's stamp), and when the new process first said it
/// was ready (the first health report the watcher saw in which it did).
fn wait_control_resumes(
    stack: &Stack,
    watch: &mut StackWatch,
    old_pid: u32,
    replaced_ns: u64,
) -> (u64, u64) {
    let estimator_ready_ns = std::cell::Cell::new(None);
    let note_ready = |w: &StackWatch| {
        if estimator_ready_ns.get().is_none()
            && let Some(h) = w.snapshot().health("estimator")
            && h.value.pid != old_pid
            && matches!(h.value.state, ServiceState::Ready | ServiceState::Degraded)
        {
            estimator_ready_ns.set(Some(h.value.header.stamp_ns));
        }
    };
    // The new estimator resumes from the checkpoint; were it to align again, that would need
    // the vehicle at rest, surfaced and still, which takes a minute in the simulated swell.
    let resumed = wait_for(watch, Duration::from_secs(200), |w| {
        note_ready(w);
        w.setpoints()
            .find(|p| p.header.origin_ns > replaced_ns && flying_depth_hold_on_navigation(p))
            .map(|p| p.header.stamp_ns)
    })
    .unwrap_or_else(|| panic!("control did not resume:\n{}", stack.log()));
    // Its ready report may follow the first valid navigation by one 10 Hz health period.
    wait_for(watch, Duration::from_secs(2), |w| {
        note_ready(w);
        estimator_ready_ns.get()
    });
    let ready = estimator_ready_ns.get().unwrap_or_else(|| {
        panic!(
            "control resumed {} ms after the replacement with no ready report from a new \
             estimator (old pid {old_pid}; latest health {:?}; row {:?})",
            ms_between(replaced_ns, resumed),
            watch
                .snapshot()
                .health("estimator")
                .map(|h| (h.value.pid, h.value.state)),
            watch.snapshot().row("estimator")
        )
    });
    (resumed, ready)
}

/// Control may resume on the first valid navigation, up to one 10 Hz health report before the
/// estimator says it is ready; a resumption on stale or unaligned navigation would come
/// seconds (the re-alignment) earlier.
const READY_SLACK_NS: u64 = 500 * 1_000_000;

/// Control's navigation time-out (configs/control.toml `nav_timeout_s`).
const CONTROL_NAV_TIMEOUT_NS: u64 = 500 * 1_000_000;

/// One estimator fault, from its injection at `t0` (the old process `old`): the launcher
/// replaces the process, control surfaces if the navigation gap outlasts its time-out, and
/// flies again only on the new process's navigation once that is ready, which resumed from
/// the checkpoint instead of aligning again.
fn estimator_case(
    stack: &Stack,
    watch: &mut StackWatch,
    fault: &str,
    old: u32,
    t0: u64,
) -> FaultFigures {
    let detected = wait_for(watch, Duration::from_secs(3), |w| {
        ended_since(w, "estimator", t0)
    })
    .unwrap_or_else(|| panic!("{fault}: the launcher did not replace the estimator"));
    let (resumed, ready) = wait_control_resumes(stack, watch, old, detected);
    assert!(
        ready <= resumed + READY_SLACK_NS,
        "{fault}: control resumed {} ms before the estimator was ready",
        ms_between(resumed, ready)
    );
    let resumes = watch
        .snapshot()
        .health("estimator")
        .and_then(|h| h.value.counter("resumed"));
    assert_eq!(
        resumes,
        Some(1),
        "{fault}: the new estimator did not resume from the checkpoint"
    );
    // Between the fault and the new navigation: control surfaced, or the gap was shorter than
    // its navigation time-out and every setpoint stood on navigation younger than that (the
    // watcher checks the data age of every setpoint).
    let safe = first_setpoint(watch, t0, surfacing_on_stale_navigation).filter(|&t| t < resumed);
    let first_new_nav = watch
        .setpoints()
        .find(|p| p.header.origin_ns > detected)
        .map_or(resumed, |p| p.header.origin_ns);
    let gap_ns = first_new_nav.saturating_sub(t0);
    assert!(
        safe.is_some() || gap_ns < CONTROL_NAV_TIMEOUT_NS,
        "{fault}: a navigation gap of {} ms and control never surfaced",
        gap_ns / 1_000_000
    );
    FaultFigures {
        fault: fault.into(),
        target: "estimator".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: safe.map(|t| ms_between(t0, t)),
        recover_ms: Some(ms_between(t0, resumed)),
        lost: match safe {
            Some(_) => "nothing: surfaced during the gap, resumed from the checkpoint".into(),
            None => format!(
                "nothing: a {} ms navigation gap, under control's 500 ms time-out",
                gap_ns / 1_000_000
            ),
        },
    }
}

#[test]
fn the_estimator_killed_or_hung_is_replaced_and_control_waits_for_it() {
    let _one = one_stack();
    let (mut stack, mut watch) = bring_up_vehicle("faults-est");
    fly_depth_hold(&stack, &mut watch);
    std::thread::sleep(Duration::from_secs(2));
    watch.poll().unwrap();

    // Kill: the launcher sees the exit at once (within one 10 ms period of the estimator,
    // given its SCHED_FIFO priority).
    let old = pid(&watch, "estimator");
    let record = stack.inject(&["kill", "estimator"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let figures = estimator_case(&stack, &mut watch, "kill", old, t0);
    assert!(
        figures.detect_ms.unwrap() < 100.0,
        "the launcher saw the exit after {:?} ms",
        figures.detect_ms
    );
    figures.report();

    // Stop for 2 s: alive to the OS, silent on the bus; the heartbeat catches it, and the
    // navigation gap (the 500 ms heartbeat time-out and the restart) outlasts control's.
    std::thread::sleep(Duration::from_secs(3));
    watch.poll().unwrap();
    let old = pid(&watch, "estimator");
    let mut stopper = stack.inject_in_background(&["stop", "estimator", "--for", "2s"]);
    let t0 = injection_stamp(&mut watch, FaultKind::Stop, "estimator");
    let figures = estimator_case(&stack, &mut watch, "stop 2 s", old, t0);
    assert!(
        figures.safe_ms.is_some(),
        "control did not surface during the hang"
    );
    assert!(stopper.wait().unwrap().success());
    assert!(stack.log().contains("hang: no health"), "{}", stack.log());
    figures.report();

    // Nothing stale (samples from before the hang included) or out of range reached an
    // actuator.
    assert!(watch.violations().is_empty(), "{:?}", watch.violations());

    // Shared memory does not grow with restarts: after three more kills the domain holds the
    // same nodes, ports, services, events and data segments as before them. Connection files
    // (one per publisher-subscriber pair) are made lazily, when a pair first exchanges a
    // sample, so their count can differ by one that no sample has needed yet; the fixture test
    // pins the total exactly over 100 cycles.
    std::thread::sleep(Duration::from_secs(1));
    let split = |files: Vec<std::path::PathBuf>| {
        let (connections, others): (Vec<_>, Vec<_>) = files
            .into_iter()
            .partition(|f| f.extension().is_some_and(|e| e == "connection"));
        (connections.len(), others)
    };
    let (connections_before, others_before) = split(domain_files(&stack.domain));
    for _ in 0..3 {
        let old = pid(&watch, "estimator");
        let record = stack.inject(&["kill", "estimator"]);
        let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
        estimator_case(&stack, &mut watch, "kill", old, t0);
        std::thread::sleep(Duration::from_millis(500));
    }
    let settled = wait_until(Duration::from_secs(5), || {
        let (connections, others) = split(domain_files(&stack.domain));
        others.len() == others_before.len() && connections.abs_diff(connections_before) <= 1
    });
    let (connections_after, others_after) = split(domain_files(&stack.domain));
    assert!(
        settled,
        "before three kills: {} files and {connections_before} connections; after: {} and \
         {connections_after}; new: {:?}",
        others_before.len(),
        others_after.len(),
        others_after
            .iter()
            .filter(|f| !others_before.contains(f))
            .collect::<Vec<_>>()
    );

    // Competing CPU load on control's core (CPU 1, with the estimator and the IMU driver).
    // At normal priority it does not stop the SCHED_FIFO flight loops: control keeps its rate,
    // nothing restarts, and no loop misses more deadlines than a bare reference loop run at
    // the same time on the same CPU at the servo's period and priority (the machine's floor).
    // Above them (SCHED_FIFO 90) for 300 ms it starves the chain, and the misses are
    // counted, not hidden, with no restart (under the heartbeat).
    let misses =
        |w: &StackWatch, service: &str| w.snapshot().row(service).map_or(0, |r| r.deadline_misses);
    let control_rate = |w: &StackWatch, from: u64, to: u64| {
        w.setpoints()
            .filter(|p| {
                p.header.source == ipc_types::source::CONTROL
                    && (from..to).contains(&p.header.stamp_ns)
            })
            .count()
    };
    watch.holds_for(Duration::from_secs(1), |_| true).unwrap();
    let chain = ["imu", "estimator", "control", "mass-shifter"];
    let pids_before: Vec<u32> = chain.iter().map(|s| pid(&watch, s)).collect();
    // The same 3 s without the load first: the baseline of this loaded machine.
    let quiet_start: Vec<u64> = chain.iter().map(|s| misses(&watch, s)).collect();
    let floor = reference_floor(3);
    watch.holds_for(Duration::from_secs(3), |_| true).unwrap();
    let floor_quiet = floor.join().unwrap();
    watch
        .holds_for(Duration::from_millis(500), |_| true)
        .unwrap();
    let baseline: Vec<u64> = chain
        .iter()
        .zip(&quiet_start)
        .map(|(s, b)| misses(&watch, s) - b)
        .collect();
    // One loaded window, with the reference loop beside it: the control cycles, each loop's
    // added misses, and the reference's misses (None when SCHED_FIFO or pinning was refused).
    let loaded_window = |stack: &Stack, watch: &mut StackWatch| {
        let before: Vec<u64> = chain.iter().map(|s| misses(watch, s)).collect();
        let mut load =
            stack.inject_in_background(&["slow", "control", "--for", "3s", "--load", "1"]);
        let t0 = injection_stamp(watch, FaultKind::Slow, "control");
        let floor = reference_floor(3);
        watch.holds_for(Duration::from_secs(3), |_| true).unwrap();
        let floor_loaded = floor.join().unwrap();
        watch.holds_for(Duration::from_secs(1), |_| true).unwrap();
        assert!(load.wait().unwrap().success());
        let cycles = control_rate(watch, t0, t0 + 3_000_000_000);
        let added: Vec<u64> = chain
            .iter()
            .zip(&before)
            .map(|(s, b)| misses(watch, s) - b)
            .collect();
        assert!(
            cycles >= 270,
            "control ran {cycles} cycles in 3 s under a normal-priority load"
        );
        (cycles, added, floor_loaded)
    };
    // The loops are held to the floor measured beside them: twice the reference loop's misses
    // in the worse of its two windows, plus 5 cycles (a stall of this VM's CPU costs the
    // reference and a loop of another phase or period a different one or two cycles each).
    // The servo, the lowest SCHED_FIFO loop on CPU 1 with its motor board behind a pty, gets
    // no more: its link learns of input from the tty's wake-ups, so it never waits for the
    // tty's receive work, a kworker at normal priority that the load delays
    // (`auv_runtime::readiness`, docs/faults.md). A stall of the VM's host hits one window and
    // not the next, so a loop over its allowance gets a second loaded window and fails only
    // when it is over in both.
    let over = |added: &[u64], allowed: u64| {
        chain
            .iter()
            .zip(added)
            .filter(|&(_, &m)| m > allowed)
            .map(|(s, &m)| format!("{s} missed {m}"))
            .collect::<Vec<_>>()
    };
    let mut windows = Vec::new();
    let (cycles, added, floor_text) = loop {
        let (cycles, added, floor_loaded) = loaded_window(&stack, &mut watch);
        let Some((quiet, loaded)) = floor_quiet.zip(floor_loaded) else {
            break (
                cycles,
                added,
                "no reference loop: SCHED_FIFO or pinning refused to the test".to_owned(),
            );
        };
        let allowed = 2 * loaded.max(quiet) + 5;
        let too_many = over(&added, allowed);
        windows.push(format!(
            "{} (allowed {allowed}: the reference {loaded} with the load, {quiet} without)",
            if too_many.is_empty() {
                "none over".to_owned()
            } else {
                too_many.join(", ")
            }
        ));
        if too_many.is_empty() || windows.len() == 2 {
            assert!(
                too_many.is_empty(),
                "under a normal-priority load in 3 s, in both windows, more deadlines missed \
                 than the reference loop beside them allows: {windows:?} (the loops without the \
                 load: {baseline:?})"
            );
            break (
                cycles,
                added,
                format!("reference loop {loaded} (without the load {quiet}); windows: {windows:?}"),
            );
        }
    };
    FaultFigures {
        fault: "slow 3 s, normal priority".into(),
        target: "control (CPU 1)".into(),
        detect_ms: None,
        safe_ms: None,
        recover_ms: None,
        lost: format!(
            "nothing: {cycles} control cycles in 3 s; misses (imu, estimator, control, servo) \
             {added:?}, without the load {baseline:?}; {floor_text}"
        ),
    }
    .report();

    let before: Vec<u64> = chain.iter().map(|s| misses(&watch, s)).collect();
    let mut load = stack.inject_in_background(&[
        "slow",
        "control",
        "--for",
        "300ms",
        "--load",
        "1",
        "--priority",
        "90",
    ]);
    injection_stamp(&mut watch, FaultKind::Slow, "control");
    watch.holds_for(Duration::from_secs(2), |_| true).unwrap();
    assert!(load.wait().unwrap().success());
    let added: Vec<u64> = chain
        .iter()
        .zip(&before)
        .map(|(s, b)| misses(&watch, s) - b)
        .collect();
    assert!(
        added.iter().any(|&m| m > 0),
        "300 ms of starvation and no miss counted (imu, estimator, control, servo): {added:?}"
    );
    let pids_after: Vec<u32> = chain.iter().map(|s| pid(&watch, s)).collect();
    assert_eq!(pids_before, pids_after, "a starved service was restarted");
    FaultFigures {
        fault: "slow 300 ms, SCHED_FIFO 90".into(),
        target: "control (CPU 1)".into(),
        detect_ms: None,
        safe_ms: None,
        recover_ms: None,
        lost: format!("misses counted (imu, estimator, control, servo): {added:?}; no restart"),
    }
    .report();
    drop(watch);
    stack.terminate(Duration::from_secs(20));
}

#[test]
fn control_or_servo_lost_leaves_the_actuators_safe_by_their_own_time_outs() {
    let _one = one_stack();
    let (mut stack, mut watch) = bring_up_vehicle("faults-ctl");
    fly_depth_hold(&stack, &mut watch);
    std::thread::sleep(Duration::from_secs(2));

    // A hung control: the launcher needs its 500 ms heartbeat time-out, the actuators and the
    // servo their own 200 ms and 300 ms setpoint time-outs, so they are safe before it acts.
    let mut stopper = stack.inject_in_background(&["stop", "control", "--for", "1s"]);
    let t0 = injection_stamp(&mut watch, FaultKind::Stop, "control");
    let actuators_safe = wait_for(&mut watch, Duration::from_secs(2), |w| {
        w.actuator_states()
            .find(|a| {
                a.header.stamp_ns > t0
                    && a.setpoint_timed_out
                    && a.thrust_cmd_n == 0.0
                    && a.rudder_cmd_rad.abs() < 1e-9
            })
            .map(|a| a.header.stamp_ns)
    })
    .expect("the actuators did not time out to thrust 0, rudder 0");
    let mass_safe = wait_for(&mut watch, Duration::from_secs(2), |w| {
        w.mass_states()
            .find(|m| m.header.stamp_ns > t0 && m.setpoint_timed_out && m.target_m < -0.09)
            .map(|m| m.header.stamp_ns)
    })
    .expect("the servo did not time out to the safe position");
    let detected = wait_for(&mut watch, Duration::from_secs(3), |w| {
        ended_since(w, "control", t0)
    })
    .expect("the launcher replaced the hung control");
    assert!(
        actuators_safe < detected && mass_safe < detected,
        "safe at {} ms (actuators) and {} ms (servo), the launcher acted at {} ms",
        ms_between(t0, actuators_safe),
        ms_between(t0, mass_safe),
        ms_between(t0, detected)
    );
    assert!(stopper.wait().unwrap().success());
    FaultFigures {
        fault: "stop 1 s".into(),
        target: "control".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, actuators_safe.max(mass_safe))),
        recover_ms: None,
        lost: "the mode: idle until commanded again".into(),
    }
    .report();
    // The new control holds no thrust until it is told to fly again: every setpoint since the
    // hang (the old process sent none after it) is idle.
    assert!(
        watch
            .wait_until(LONG, |s| is_up(s.state("control")))
            .unwrap()
            .is_some()
    );
    watch.holds_for(Duration::from_secs(2), |_| true).unwrap();
    let moving = first_setpoint(&watch, t0, |p| {
        p.thrust_n != 0.0 || p.mode != ControlMode::Idle
    });
    assert!(
        moving.is_none(),
        "the restarted control gave thrust without a command"
    );

    // Killed control in a mission: safe again by the time-outs, restarted idle, and once the
    // mission is resumed it goes on from the waypoint it was flying to, its count kept.
    let bus =
        auv_runtime::Bus::open(&Domain::new(&stack.domain).unwrap(), "test-operator").unwrap();
    let mut plans = bus.publisher(ipc_types::topics::MISSION_PLAN).unwrap();
    let mission = auv_launcher::mission::Mission::load(
        &auv_tests::workspace_root().join("missions/default.toml"),
        &ipc_types::limits::OperatingLimits::default(),
    )
    .unwrap();
    let mission_id = mission.plan.mission_id;
    assert!(
        mission.plan.count >= 3,
        "the default mission has at least 3 waypoints"
    );
    plans.publish(&mission.plan).unwrap();
    stack.command(&["mode", "mission"]);
    let in_mission = |p: &ipc_types::Setpoint, index: u32| {
        p.mission_id == mission_id
            && p.mode == ControlMode::Mission
            && p.waypoint_index == index
            && p.thrust_n > 0.0
    };
    assert!(
        watch
            .wait_until(LONG, |s| s
                .setpoint
                .is_some_and(|p| in_mission(&p.value, 0)))
            .unwrap()
            .is_some(),
        "control does not fly the mission:\n{}",
        stack.log()
    );
    // Skipping ahead stands for the waypoints a long flight would have reached.
    stack.command(&["waypoint", "2"]);
    assert!(
        watch
            .wait_until(LONG, |s| s
                .setpoint
                .is_some_and(|p| in_mission(&p.value, 2)))
            .unwrap()
            .is_some(),
        "control does not fly to waypoint 2:\n{}",
        stack.log()
    );
    std::thread::sleep(Duration::from_secs(1));
    let before = *watch
        .setpoints()
        .last()
        .expect("a setpoint before the kill");
    let record = stack.inject(&["kill", "control"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(2), |w| {
        ended_since(w, "control", t0)
    })
    .expect("the launcher saw control's exit");
    let safe = wait_for(&mut watch, Duration::from_secs(2), |w| {
        w.actuator_states()
            .find(|a| {
                a.header.stamp_ns > t0 && a.thrust_cmd_n == 0.0 && a.rudder_cmd_rad.abs() < 1e-9
            })
            .map(|a| a.header.stamp_ns)
    })
    .expect("the actuators went safe");
    assert!(
        watch
            .wait_until(LONG, |s| is_up(s.state("control"))
                && s.row("control").is_some_and(|r| r.last_end_ns >= t0))
            .unwrap()
            .is_some()
    );
    // The plan is latched: handed to the new subscriber by the publisher's next connection
    // update, as `auv run` does every cycle.
    for _ in 0..20 {
        plans.update_connections().unwrap();
        watch
            .holds_for(Duration::from_millis(100), |_| true)
            .unwrap();
    }
    let moving = first_setpoint(&watch, t0, |p| p.thrust_n != 0.0);
    assert!(
        moving.is_none(),
        "the restarted control gave thrust without a command"
    );
    let idle = *watch
        .setpoints()
        .last()
        .expect("the new control's setpoints");
    assert!(idle.header.stamp_ns > detected);
    assert_eq!(
        (idle.mode, idle.mission_id, idle.waypoint_index),
        (ControlMode::Idle, mission_id, 2),
        "the new control holds the mission's progress while idle: {idle:?}"
    );
    assert_eq!(counter(&watch, "control", "resumed"), 1);
    stack.command(&["mode", "mission"]);
    let resumed = wait_for(&mut watch, LONG, |w| {
        first_setpoint(w, t0, |p| p.thrust_n > 0.0)
    })
    .expect("flying again");
    let first = watch
        .setpoints()
        .find(|p| p.header.stamp_ns >= resumed)
        .copied()
        .unwrap();
    assert!(
        in_mission(&first, 2) && first.waypoints_reached == before.waypoints_reached,
        "the resumed mission starts over: before the kill {before:?}, after {first:?}"
    );
    FaultFigures {
        fault: "kill".into(),
        target: "control".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, safe)),
        recover_ms: Some(ms_between(t0, resumed)),
        lost: "the mode: idle until resumed (the test waits 2 s to show it), then on to the same waypoint (2) with the count kept".into(),
    }
    .report();

    // Dead reckoning past its budget: with the budget set just above the present position σ
    // (0.5 m at least) and the DVL silent, σ grows past it; the mission surfaces for a fix and goes on once
    // the fixes have brought σ back under it.
    watch.poll().unwrap();
    let sigma_now = horizontal_sigma_m(&watch.snapshot().nav.expect("navigation").value);
    // 0.5 m is the lowest budget MIS_MAX_SIGMA_M takes.
    let budget_m = (((sigma_now + 0.1) * 100.0).ceil() / 100.0).max(0.5);
    stack.param_set("MIS_MAX_SIGMA_M", budget_m);
    let record = stack.inject(&["dropout", "dvl", "--for", "15s"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let past = wait_for(&mut watch, Duration::from_secs(20), |w| {
        w.nav_states()
            .find(|n| n.header.stamp_ns > t0 && horizontal_sigma_m(n) > budget_m)
            .map(|n| n.header.stamp_ns)
    })
    .unwrap_or_else(|| panic!("σ {sigma_now:.2} m did not pass {budget_m} m without the DVL"));
    let surfacing = wait_for(&mut watch, Duration::from_secs(5), |w| {
        first_setpoint(w, past, |p| {
            p.mode == ControlMode::Surface
                && p.flags & setpoint_flags::NAV_FAULT != 0
                && p.thrust_n == 0.0
        })
    })
    .expect("past the dead-reckoning budget the mission did not surface");
    let mission_again = wait_for(&mut watch, Duration::from_secs(90), |w| {
        first_setpoint(w, surfacing, |p| {
            p.mode == ControlMode::Mission
                && p.mission_id == mission_id
                && p.flags & setpoint_flags::NAV_FAULT == 0
        })
    })
    .unwrap_or_else(|| {
        panic!(
            "no fix brought the mission back under its budget:\n{}",
            stack.log()
        )
    });
    let fixed = watch
        .nav_states()
        .rev()
        .find(|n| n.header.stamp_ns <= mission_again)
        .copied()
        .expect("the navigation the mission went on with");
    assert!(
        horizontal_sigma_m(&fixed) <= budget_m,
        "the mission went on at σ {:.2} m, over its budget {budget_m} m",
        horizontal_sigma_m(&fixed)
    );
    stack.param_set("MIS_MAX_SIGMA_M", 15.0);
    FaultFigures {
        fault: format!("dropout 15 s, budget {budget_m} m"),
        target: "dvl (dead-reckoning budget)".into(),
        detect_ms: Some(ms_between(t0, past)),
        safe_ms: Some(ms_between(t0, surfacing)),
        recover_ms: Some(ms_between(t0, mission_again)),
        lost: "time: the mission surfaced for a fix, then went on".into(),
    }
    .report();
    drop(plans);
    fly_depth_hold(&stack, &mut watch);

    // Killed servo: restarted, and it reads the board's position back before it moves. The
    // motor board keeps driving to its last goal while no servo runs, so the position to read
    // back is where the mass truly is then (the simulator's truth), not where it was at the kill.
    std::thread::sleep(Duration::from_secs(2));
    let truth_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let truth_log = {
        let stop = truth_stop.clone();
        let domain = stack.domain.clone();
        std::thread::spawn(move || {
            let bus = auv_runtime::Bus::open(&Domain::new(&domain).unwrap(), "test-truth").unwrap();
            let truth = bus
                .recording_subscriber(ipc_types::topics::SIM_TRUTH)
                .unwrap();
            let mut log: Vec<(u64, f64)> = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                while let Ok(Some(t)) = truth.receive() {
                    log.push((t.header.stamp_ns, t.mass_position_m));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            log
        })
    };
    std::thread::sleep(Duration::from_millis(300));
    let record = stack.inject(&["kill", "mass-shifter"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(2), |w| {
        ended_since(w, "mass-shifter", t0)
    })
    .expect("the launcher saw the servo's exit");
    let first = wait_for(&mut watch, LONG, |w| {
        w.mass_states()
            .find(|m| m.header.stamp_ns > detected && m.header.has(ipc_types::status::VALID))
            .map(|m| m.header.stamp_ns)
    })
    .expect("the new servo runs");
    let before = watch
        .mass_states()
        .rev()
        .find(|m| m.header.stamp_ns < t0)
        .expect("the old servo's last state");
    // Its first valid state: before its first reply from the motor board a servo does not know
    // the position and says so (NaN, not VALID).
    let after = watch
        .mass_states()
        .find(|m| m.header.stamp_ns > detected && m.header.has(ipc_types::status::VALID))
        .expect("the new servo's first valid state");
    truth_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let truth = truth_log.join().unwrap();
    let (truth_ns, truth_m) = truth
        .iter()
        .min_by_key(|(stamp, _)| stamp.abs_diff(after.header.stamp_ns))
        .copied()
        .expect("the simulator's truth during the restart");
    assert!(
        truth_ns.abs_diff(after.header.stamp_ns) < 50_000_000,
        "no truth sample within 50 ms of the new servo's first state"
    );
    assert!(
        (after.position_m - truth_m).abs() < 0.01,
        "the new servo starts at {} m, the mass is at {truth_m} m (it was at {} m at the kill)",
        after.position_m,
        before.position_m
    );
    FaultFigures {
        fault: "kill".into(),
        target: "mass-shifter".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: None,
        recover_ms: Some(ms_between(t0, first)),
        lost: "nothing: position read back".into(),
    }
    .report();

    // A crash-looping servo: backoff, the intensity limit, failed, abort, the vehicle surfaces.
    let record = stack.inject(&["crash-loop", "mass-shifter"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let aborted = wait_for(&mut watch, Duration::from_secs(40), |w| {
        first_setpoint(w, t0, |p| {
            p.flags & setpoint_flags::ABORT_LATCHED != 0 && p.thrust_n == 0.0
        })
    })
    .unwrap_or_else(|| panic!("no abort after the servo crash-looped:\n{}", stack.log()));
    watch.poll().unwrap();
    assert!(watch.snapshot().abort_latched);
    assert_eq!(
        watch.snapshot().state("mass-shifter"),
        Some(SupervisedState::Failed)
    );
    assert!(watch.snapshot().row("mass-shifter").unwrap().restarts <= 7);
    FaultFigures {
        fault: "crash-loop".into(),
        target: "mass-shifter".into(),
        detect_ms: None,
        safe_ms: Some(ms_between(t0, aborted)),
        recover_ms: None,
        lost: "the mission: abort latched, surfacing".into(),
    }
    .report();

    assert!(watch.violations().is_empty(), "{:?}", watch.violations());
    drop(watch);
    stack.terminate(Duration::from_secs(20));
}

/// A bare reference loop (`auv_runtime::clock::reference_loop`) for `seconds` in a thread of
/// this process, on the servo's CPU (1), at its SCHED_FIFO priority (76, the lowest of the
/// flight loops on that CPU) and period (2 ms): its deadline misses, counted as the runtime
/// counts a loop's, or None when the pinning or SCHED_FIFO was refused.
fn reference_floor(seconds: u64) -> std::thread::JoinHandle<Option<u64>> {
    const PERIOD_NS: u64 = 2_000_000;
    std::thread::spawn(move || {
        let granted = auv_runtime::rt::apply(&auv_runtime::rt::RtRequest {
            fifo_priority: Some(76),
            cpu: Some(1),
            mlockall: false,
        });
        let cycles = seconds * 1_000_000_000 / PERIOD_NS;
        let misses = auv_runtime::clock::reference_loop(PERIOD_NS, cycles, |_| {});
        (granted.fifo_granted && granted.affinity_granted).then_some(misses)
    })
}

/// A counter of `service`'s latest health report (0 when absent).
fn counter(watch: &StackWatch, service: &str, name: &str) -> u64 {
    watch
        .snapshot()
        .health(service)
        .and_then(|h| h.value.counter(name))
        .unwrap_or(0)
}

fn horizontal_sigma_m(nav: &ipc_types::NavState) -> f64 {
    (nav.covariance_diag[0] + nav.covariance_diag[1]).sqrt()
}

#[test]
fn sensor_faults_are_detected_flagged_and_kept_from_the_actuators() {
    use ipc_types::aid;
    let _one = one_stack();
    let (mut stack, mut watch) = bring_up_vehicle("faults-sensors");
    fly_depth_hold(&stack, &mut watch);
    std::thread::sleep(Duration::from_secs(3));
    watch.poll().unwrap();
    let pids: Vec<(String, u32)> = ["imu", "dvl", "gps", "depth"]
        .iter()
        .map(|s| (s.to_string(), pid(&watch, s)))
        .collect();

    // DVL silent for 6 s: the driver's silence limit makes it degraded; the estimator flags
    // the aid invalid and dead-reckons with a growing covariance; both recover after it.
    let record = stack.inject(&["dropout", "dvl", "--for", "6s"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(3), |w| {
        (w.snapshot().state("dvl") == Some(SupervisedState::Degraded))
            .then_some(w.snapshot().now_ns)
    })
    .expect("the DVL driver did not report its silence");
    let flagged = wait_for(&mut watch, Duration::from_secs(3), |w| {
        w.snapshot()
            .nav
            .filter(|n| n.value.header.stamp_ns > t0 && !n.value.aids[aid::DVL].valid)
            .map(|n| n.value.header.stamp_ns)
    })
    .expect("the estimator did not flag the silent DVL");
    let sigma_at_flag = horizontal_sigma_m(&watch.snapshot().nav.unwrap().value);
    std::thread::sleep(Duration::from_secs(3));
    watch.poll().unwrap();
    let sigma_later = horizontal_sigma_m(&watch.snapshot().nav.unwrap().value);
    assert!(
        sigma_later > sigma_at_flag,
        "dead reckoning without the DVL: position σ {sigma_at_flag:.3} m → {sigma_later:.3} m"
    );
    assert!(
        watch.snapshot().control_has_navigation(),
        "depth hold needs no DVL: control should fly on"
    );
    let recovered = wait_for(&mut watch, Duration::from_secs(10), |w| {
        w.snapshot()
            .nav
            .filter(|n| {
                n.value.header.stamp_ns > t0 + 6_000_000_000 && n.value.aids[aid::DVL].valid
            })
            .map(|n| n.value.header.stamp_ns)
    })
    .expect("the DVL aid did not come back");
    assert!(
        watch
            .wait_until(Duration::from_secs(5), |s| s.state("dvl")
                == Some(SupervisedState::Ready))
            .unwrap()
            .is_some()
    );
    FaultFigures {
        fault: "dropout 6 s".into(),
        target: "dvl".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, flagged)),
        recover_ms: Some(ms_between(t0, recovered)),
        lost: format!(
            "DVL aiding for the dropout: position σ {sigma_at_flag:.2} → {sigma_later:.2} m"
        ),
    }
    .report();

    // Depth stuck for 6 s: past the driver's stuck limit the readings go out without VALID,
    // and the estimator fuses none of them.
    let stuck_before = counter(&watch, "depth", "stuck");
    let record = stack.inject(&["stuck", "depth", "--for", "6s"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(5), |w| {
        (counter(w, "depth", "stuck") > stuck_before).then_some(w.snapshot().now_ns)
    })
    .expect("the depth driver did not find its readings stuck");
    std::thread::sleep(Duration::from_millis(300));
    watch.poll().unwrap();
    let accepted = |w: &StackWatch| w.snapshot().nav.unwrap().value.aids[aid::DEPTH].accepted;
    let accepted_while_stuck = accepted(&watch);
    std::thread::sleep(Duration::from_secs(1));
    watch.poll().unwrap();
    assert_eq!(
        accepted(&watch),
        accepted_while_stuck,
        "the estimator fused stuck depth readings"
    );
    let recovered = wait_for(&mut watch, Duration::from_secs(10), |w| {
        (accepted(w) > accepted_while_stuck).then_some(w.snapshot().now_ns)
    })
    .expect("depth aiding did not resume after the fault");
    FaultFigures {
        fault: "stuck 6 s".into(),
        target: "depth".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: None,
        recover_ms: Some(ms_between(t0, recovered)),
        lost: "depth aiding while stuck (readings before the stuck limit were fused)".into(),
    }
    .report();

    // Corrupt IMU bytes (30 % of bytes for 3 s): frames rejected and counted, the driver
    // degraded past its error-rate limit, no restart, back to ready after.
    let bad_before = counter(&watch, "imu", "checksum") + counter(&watch, "imu", "framing");
    let record = stack.inject(&["corrupt", "imu", "--rate", "0.3", "--for", "3s"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(3), |w| {
        (w.snapshot().state("imu") == Some(SupervisedState::Degraded))
            .then_some(w.snapshot().now_ns)
    })
    .expect("the IMU driver did not report its error rate");
    let recovered = wait_for(&mut watch, Duration::from_secs(10), |w| {
        (w.snapshot().now_ns > t0 + 3_000_000_000
            && w.snapshot().state("imu") == Some(SupervisedState::Ready))
        .then_some(w.snapshot().now_ns)
    })
    .expect("the IMU driver did not recover");
    // With most frames refused the estimator coasts and loses its attitude (control surfaces
    // meanwhile); once frames come through again the gravity aid re-levels it, rolling at the
    // surface included, and control flies on the estimate again.
    let nav_back = wait_for(&mut watch, Duration::from_secs(15), |w| {
        w.snapshot()
            .control_has_navigation()
            .then_some(w.snapshot().now_ns)
    })
    .unwrap_or_else(|| {
        let nav = watch.snapshot().nav.map(|n| n.value);
        panic!(
            "control without navigation 15 s after the IMU recovered: mode {:?}, attitude σ² {:?} rad²",
            nav.map(|n| n.mode),
            nav.map(|n| [6, 7, 8].map(|i| n.covariance_diag[i])),
        )
    });
    let bad = counter(&watch, "imu", "checksum") + counter(&watch, "imu", "framing") - bad_before;
    assert!(bad > 10, "only {bad} rejected IMU frames counted");
    FaultFigures {
        fault: "corrupt 30 % 3 s".into(),
        target: "imu".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: None,
        recover_ms: Some(ms_between(t0, recovered)),
        lost: format!(
            "{bad} IMU frames rejected and counted; navigation back {:.1} s after the driver",
            ms_between(recovered, nav_back) / 1e3
        ),
    }
    .report();

    // Truncated depth frames for 3 s (each cut after its first half): rejected and counted,
    // the driver degraded, no restart (the process ids are checked at the end), ready after.
    let bad_before = counter(&watch, "depth", "checksum") + counter(&watch, "depth", "framing");
    let record = stack.inject(&["truncate", "depth", "--for", "3s"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(3), |w| {
        (w.snapshot().state("depth") == Some(SupervisedState::Degraded))
            .then_some(w.snapshot().now_ns)
    })
    .expect("the depth driver did not report the truncated frames");
    let recovered = wait_for(&mut watch, Duration::from_secs(10), |w| {
        (w.snapshot().now_ns > t0 + 3_000_000_000
            && w.snapshot().state("depth") == Some(SupervisedState::Ready))
        .then_some(w.snapshot().now_ns)
    })
    .expect("the depth driver did not recover");
    let bad =
        counter(&watch, "depth", "checksum") + counter(&watch, "depth", "framing") - bad_before;
    // 20 Hz for 3 s is 60 frames; a cut frame and the next may be rejected as one.
    assert!(bad >= 20, "only {bad} truncated depth frames counted");
    assert!(
        watch.snapshot().control_has_navigation(),
        "depth hold flies on the estimate through 3 s without depth readings"
    );
    FaultFigures {
        fault: "truncate 3 s".into(),
        target: "depth".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: None,
        recover_ms: Some(ms_between(t0, recovered)),
        lost: format!("{bad} truncated frames rejected and counted"),
    }
    .report();

    // NaN measurements from the IMU, the DVL and the depth sensor at once for 3 s: refused
    // by the drivers or the estimator, counted, and never in a command (the watcher checks
    // every setpoint, actuator and servo state).
    let refused = |w: &StackWatch| {
        counter(w, "imu", "range")
            + counter(w, "dvl", "range")
            + counter(w, "depth", "range")
            + counter(w, "estimator", "imu_rejected")
            + counter(w, "estimator", "dvl_rejected")
            + counter(w, "estimator", "depth_rejected")
    };
    let refused_before = refused(&watch);
    let t0 = auv_runtime::monotonic_ns();
    for device in ["imu", "dvl", "depth"] {
        stack.inject(&["nan", device, "--for", "3s"]);
    }
    watch.holds_for(Duration::from_secs(4), |_| true).unwrap();
    let refused_count = refused(&watch) - refused_before;
    assert!(
        refused_count > 10,
        "only {refused_count} NaN samples refused"
    );
    let setpoints = watch.setpoints().filter(|p| p.header.stamp_ns > t0).count();
    assert!(setpoints > 100, "control stopped: {setpoints} setpoints");
    FaultFigures {
        fault: "nan 3 s".into(),
        target: "imu, dvl, depth".into(),
        detect_ms: None,
        safe_ms: None,
        recover_ms: None,
        lost: format!("{refused_count} samples refused; no NaN in {setpoints} setpoints"),
    }
    .report();

    // A rogue publisher's NaN setpoints (50 at 100 Hz) between control's own: the actuators
    // refuse each whole (thrust 0, rudder 0), count them, and never deflect the rudder for one.
    let refused_before = counter(&watch, "actuators", "nan_refused");
    let t0 = auv_runtime::monotonic_ns();
    {
        let bus = auv_runtime::Bus::open(&Domain::new(&stack.domain).unwrap(), "rogue-setpoints")
            .unwrap();
        let mut rogue = bus.publisher(ipc_types::topics::SETPOINT).unwrap();
        for _ in 0..50 {
            let now = auv_runtime::monotonic_ns();
            rogue
                .publish(&ipc_types::Setpoint {
                    header: ipc_types::Header::stamped(now, ipc_types::source::TOOL),
                    rudder_rad: f64::NAN,
                    thrust_n: f64::NAN,
                    mass_position_m: f64::NAN,
                    mode: ControlMode::DepthHold,
                    ..Default::default()
                })
                .unwrap();
            std::thread::sleep(Duration::from_millis(10));
            watch.poll().unwrap();
        }
    }
    watch
        .holds_for(Duration::from_millis(500), |_| true)
        .unwrap();
    let refused = counter(&watch, "actuators", "nan_refused") - refused_before;
    assert!(
        refused >= 40,
        "the actuators refused {refused} of 50 NaN setpoints"
    );
    // Every rudder command meanwhile is control's own (clamped to the stop) or the refusal's 0:
    // none came from a NaN (a NaN clamped naively becomes a full deflection).
    let limit = 30f64.to_radians();
    let control_rudders: Vec<f64> = watch
        .setpoints()
        .filter(|p| {
            p.header.source == ipc_types::source::CONTROL && p.header.stamp_ns + 300_000_000 > t0
        })
        .map(|p| p.rudder_rad.clamp(-limit, limit))
        .collect();
    let foreign: Vec<f64> = watch
        .actuator_states()
        .filter(|a| a.header.stamp_ns > t0)
        .map(|a| a.rudder_cmd_rad)
        .filter(|&cmd| cmd != 0.0 && !control_rudders.iter().any(|r| (r - cmd).abs() < 1e-9))
        .collect();
    assert!(
        foreign.is_empty(),
        "rudder commands that no control setpoint asked for: {foreign:?}"
    );
    FaultFigures {
        fault: "NaN setpoints ×50".into(),
        target: "actuators".into(),
        detect_ms: None,
        safe_ms: None,
        recover_ms: None,
        lost: format!("{refused} refused whole (thrust 0, rudder 0 for that cycle)"),
    }
    .report();

    // Nothing panicked or restarted, and nothing unsafe reached an actuator.
    for (service, old) in &pids {
        assert_eq!(pid(&watch, service), *old, "{service} restarted");
    }
    assert!(watch.violations().is_empty(), "{:?}", watch.violations());
    drop(watch);
    stack.terminate(Duration::from_secs(20));
}

#[test]
fn a_killed_launcher_leaves_the_rudder_centred_and_a_new_launcher_takes_the_domain() {
    let _one = one_stack();
    let domain = unique_domain("launcher-kill");
    let root = auv_tests::workspace_root();
    let pty_dir = std::env::temp_dir().join(format!("auv-sim-{domain}"));
    // The simulated vehicle outside the stack, so it outlives the launcher and shows what the
    // devices were last told.
    /// Stops the simulator whatever the test does (it is this test's child, not the stack's),
    /// with SIGTERM, so that it cleans up its shared memory.
    struct Sim(std::process::Child);
    impl Drop for Sim {
        fn drop(&mut self) {
            auv_tests::terminate(&mut self.0, Duration::from_secs(10));
        }
    }
    let sim = Sim(std::process::Command::new(auv_tests::bin("auv-sim"))
        .args(["--domain", &domain, "--name", "sim", "--pty-dir"])
        .arg(&pty_dir)
        .args([
            "--config",
            "configs/simulator.toml",
            "--vehicle",
            "configs/vehicle.toml",
        ])
        .current_dir(&root)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap());
    assert!(wait_until(LONG, || pty_dir.join("rudder").exists()));
    let config = format!(
        r#"
[service.actuators]
binary = "auv-actuators"
args = ["--rudder-port", "{dir}/rudder", "--thruster-port", "{dir}/thruster", "--config", "{root}/configs/actuators.toml"]
trigger = "control/setpoint"
restart = "on-failure"
"#,
        dir = pty_dir.display(),
        root = root.display()
    );
    let bus = auv_runtime::Bus::open(&Domain::new(&domain).unwrap(), "test-helm").unwrap();
    let truth = bus.subscriber(ipc_types::topics::SIM_TRUTH).unwrap();
    let rudder_now = || {
        let mut latest = None;
        while let Ok(Some(t)) = truth.receive() {
            latest = Some(t.rudder_rad);
        }
        latest
    };
    // The helm: 0.3 rad of rudder and 10 N at 50 Hz, whoever listens. (The simulator's truth
    // gives the rudder angle with the opposite sign, so the test compares magnitudes.)
    let helm_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let helm = {
        let stop = helm_stop.clone();
        let domain = domain.clone();
        std::thread::spawn(move || {
            let bus =
                auv_runtime::Bus::open(&Domain::new(&domain).unwrap(), "test-helm-pub").unwrap();
            let mut setpoints = bus.publisher(ipc_types::topics::SETPOINT).unwrap();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = setpoints.publish(&ipc_types::Setpoint {
                    header: ipc_types::Header::stamped(
                        auv_runtime::monotonic_ns(),
                        ipc_types::source::TOOL,
                    ),
                    rudder_rad: 0.3,
                    thrust_n: 10.0,
                    mode: ControlMode::Manual,
                    ..Default::default()
                });
                std::thread::sleep(Duration::from_millis(20));
            }
        })
    };
    let mut first = Stack::up(&domain, &config);
    let deflected = || {
        let mut last = None;
        let held = wait_until(LONG, || {
            last = rudder_now().or(last);
            last.is_some_and(|r| (r.abs() - 0.3).abs() < 0.03)
        });
        if !held {
            eprintln!("the rudder is at {last:?} rad");
        }
        held
    };
    assert!(
        deflected(),
        "the rudder never followed the helm:\n{}",
        first.log()
    );
    let mut first_watch = watch(&first);
    first_watch
        .wait_until(LONG, |s| is_up(s.state("actuators")))
        .unwrap();
    let actuators = pid(&first_watch, "actuators");
    drop(first_watch);

    // SIGKILL to the launcher: its children get SIGTERM (their parent-death signal), and the
    // actuators' last act is to centre the rudder and stop the thruster, while the helm still
    // asks for 0.3 rad: a servo keeps its last goal, so without that the rudder would stay over.
    let killed_at = std::time::Instant::now();
    let mut launcher = first.child.take().unwrap();
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    assert!(
        wait_until(Duration::from_secs(5), || !auv_tests::process_exists(
            actuators
        )),
        "the actuators outlived their launcher"
    );
    let mut last = None;
    assert!(
        wait_until(Duration::from_secs(3), || {
            last = rudder_now().or(last);
            last.is_some_and(|r| r.abs() < 0.02)
        }),
        "the rudder stayed at {last:?} rad after the launcher died"
    );
    FaultFigures {
        fault: "kill".into(),
        target: "launcher".into(),
        detect_ms: None,
        safe_ms: Some(killed_at.elapsed().as_secs_f64() * 1e3),
        recover_ms: None,
        lost: "the stack: its services stop; rudder centred, thrust 0".into(),
    }
    .report();

    // A new launcher in the same domain cleans what the dead one left and runs the stack again.
    let second = Stack::up(&domain, &config);
    let mut watch = watch(&second);
    assert!(
        watch
            .wait_until(LONG, |s| is_up(s.state("actuators")))
            .unwrap()
            .is_some(),
        "the new launcher did not bring the stack up:\n{}",
        second.log()
    );
    // The dead launcher's node is gone (cleaned by the new launcher, or by the first node
    // created after the death, as iceoryx2 does): one launcher, the new one.
    let launchers: Vec<u32> = Domain::new(&domain)
        .unwrap()
        .live_nodes()
        .into_iter()
        .filter(|(_, name)| name == auv_launcher::supervisor::LAUNCHER_NODE)
        .map(|(pid, _)| pid)
        .collect();
    assert_eq!(launchers, [second.pid()], "{}", second.log());
    assert!(deflected(), "the new stack does not steer");
    drop(watch);
    drop(second);
    helm_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    helm.join().unwrap();
    drop(truth);
    drop(bus);
    // The simulator last: the domain is left as it was found, the dead launcher's files
    // included (the new launcher cleaned them).
    drop(sim);
    assert!(
        wait_until(Duration::from_secs(5), || auv_tests::domain_files(&domain)
            .is_empty()),
        "left behind: {:?}",
        auv_tests::domain_files(&domain)
    );
}
