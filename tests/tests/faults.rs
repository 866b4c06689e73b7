//! Process-level fault injection against real processes: `auv inject` into a running stack,
//! and what the stack must do about each fault (issue 10's table). Each case prints a `FAULT`
//! line with its times from the injection: to detection, to the safe state, to recovery.
//!
//! The fixture stack (three small services) carries the launcher-level cases cheaply; the
//! simulated vehicle (`configs/sim.toml`, ten processes) carries the flight cases.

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
    // Nothing was harmed.
    watch.poll().unwrap();
    assert!(all_up(watch.snapshot(), 2));
    assert_eq!(watch.snapshot().row("relay").unwrap().restarts, 0);
}

// ---------------------------------------------------------------------------------------------
// The simulated vehicle.

const SIM_SERVICES: usize = 10;

fn bring_up_vehicle(tag: &str) -> (Stack, StackWatch) {
    let domain = unique_domain(tag);
    let stack = Stack::up_workspace_config(&domain, "configs/sim.toml");
    let mut watch = watch(&stack);
    assert!(
        watch
            .wait_until(Duration::from_secs(180), |s| all_up(s, SIM_SERVICES))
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

/// Waits until control flies depth hold on navigation again after `after_ns`; returns when
/// (the setpoint's stamp), and when the estimator's new process first said it was ready (the
/// first health report the watcher saw in which it did).
fn wait_control_resumes(
    stack: &Stack,
    watch: &mut StackWatch,
    old_pid: u32,
    after_ns: u64,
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
    // The new estimator must align again, which needs the vehicle at rest: surfaced and
    // still, that can take a minute in the simulated swell.
    let resumed = wait_for(watch, Duration::from_secs(200), |w| {
        note_ready(w);
        first_setpoint(w, after_ns, flying_depth_hold_on_navigation)
    })
    .unwrap_or_else(|| panic!("control did not resume:\n{}", stack.log()));
    // Its ready report may follow the first valid navigation by one 10 Hz health period.
    wait_for(watch, Duration::from_secs(2), |w| {
        note_ready(w);
        estimator_ready_ns.get()
    });
    let ready = estimator_ready_ns.get().unwrap_or_else(|| {
        panic!(
            "control resumed {} ms after {after_ns} with no ready report from a new estimator \
             (old pid {old_pid}; latest health {:?}; row {:?})",
            ms_between(after_ns, resumed),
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

#[test]
fn the_estimator_killed_or_hung_is_replaced_and_control_waits_for_it() {
    let _one = one_stack();
    let (mut stack, mut watch) = bring_up_vehicle("faults-est");
    fly_depth_hold(&stack, &mut watch);
    std::thread::sleep(Duration::from_secs(2));
    watch.poll().unwrap();
    let files_before = domain_files(&stack.domain).len();

    // Kill: the launcher sees the exit at once; control surfaces on stale navigation.
    let old = pid(&watch, "estimator");
    let record = stack.inject(&["kill", "estimator"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let detected = wait_for(&mut watch, Duration::from_secs(2), |w| {
        ended_since(w, "estimator", t0)
    })
    .expect("the launcher saw the estimator's exit");
    let safe = wait_for(&mut watch, Duration::from_secs(3), |w| {
        first_setpoint(w, t0, surfacing_on_stale_navigation)
    })
    .expect("control went to its stale-navigation behaviour");
    let (resumed, ready) = wait_control_resumes(&stack, &mut watch, old, safe);
    assert!(
        ready <= resumed + READY_SLACK_NS,
        "control resumed {} ms before the estimator was ready",
        ms_between(resumed, ready)
    );
    // Within one 10 ms period of the estimator, given the launcher's SCHED_FIFO priority.
    assert!(
        ms_between(t0, detected) < 100.0,
        "the launcher saw the exit after {} ms",
        ms_between(t0, detected)
    );
    FaultFigures {
        fault: "kill".into(),
        target: "estimator".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, safe)),
        recover_ms: Some(ms_between(t0, resumed)),
        lost: "navigation during the re-alignment; depth hold resumed".into(),
    }
    .report();

    // Stop for 2 s: alive to the OS, silent on the bus; the heartbeat catches it.
    let old = pid(&watch, "estimator");
    let mut stopper = stack.inject_in_background(&["stop", "estimator", "--for", "2s"]);
    let t0 = injection_stamp(&mut watch, FaultKind::Stop, "estimator");
    let safe = wait_for(&mut watch, Duration::from_secs(3), |w| {
        first_setpoint(w, t0, surfacing_on_stale_navigation)
    })
    .expect("control treated the hung estimator's navigation as stale");
    let detected = wait_for(&mut watch, Duration::from_secs(3), |w| {
        ended_since(w, "estimator", t0)
    })
    .expect("the launcher killed the hung estimator");
    // Replaced: a new process reports (it then aligns again, as after the kill above).
    let replaced = wait_for(&mut watch, LONG, |w| {
        w.snapshot()
            .health("estimator")
            .filter(|h| h.value.pid != old && h.value.header.stamp_ns > detected)
            .map(|h| h.value.header.stamp_ns)
    })
    .expect("a new estimator process reports");
    // Control stayed on its stale-navigation behaviour from the hang to the new alignment.
    watch.holds_for(Duration::from_secs(2), |_| true).unwrap();
    assert!(
        first_setpoint(&watch, safe, flying_depth_hold_on_navigation).is_none(),
        "control flew on navigation while the estimator was hung or aligning"
    );
    assert!(stopper.wait().unwrap().success());
    assert!(stack.log().contains("hang: no health"), "{}", stack.log());
    FaultFigures {
        fault: "stop 2 s".into(),
        target: "estimator".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, safe)),
        recover_ms: Some(ms_between(t0, replaced)),
        lost: "navigation until the new process aligns (recover: the new process up)".into(),
    }
    .report();

    // Nothing stale (samples from before the hang included) or out of range reached an
    // actuator, and no shared memory was left over.
    assert!(watch.violations().is_empty(), "{:?}", watch.violations());
    assert!(
        wait_until(Duration::from_secs(5), || domain_files(&stack.domain).len()
            == files_before),
        "{files_before} files before, {} after",
        domain_files(&stack.domain).len()
    );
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

    // Killed control: safe again by the time-outs, restarted idle, flies when commanded.
    fly_depth_hold(&stack, &mut watch);
    std::thread::sleep(Duration::from_secs(1));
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
    watch.holds_for(Duration::from_secs(2), |_| true).unwrap();
    let moving = first_setpoint(&watch, t0, |p| p.thrust_n != 0.0);
    assert!(
        moving.is_none(),
        "the restarted control gave thrust without a command"
    );
    fly_depth_hold(&stack, &mut watch);
    let resumed = first_setpoint(&watch, t0, |p| p.thrust_n > 0.0).expect("flying again");
    FaultFigures {
        fault: "kill".into(),
        target: "control".into(),
        detect_ms: Some(ms_between(t0, detected)),
        safe_ms: Some(ms_between(t0, safe)),
        recover_ms: Some(ms_between(t0, resumed)),
        lost: "the mode: idle until commanded again (the test waits 2 s to show it)".into(),
    }
    .report();

    // Killed servo: restarted, and it reads the board's position back before it moves.
    std::thread::sleep(Duration::from_secs(2));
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
    let after = watch
        .mass_states()
        .find(|m| m.header.stamp_ns > detected)
        .expect("the new servo's first state");
    assert!(
        (after.position_m - before.position_m).abs() < 0.02,
        "the new servo starts at {} m, the mass was at {} m",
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
