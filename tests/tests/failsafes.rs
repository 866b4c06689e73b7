//! The failsafe supervisor against the whole simulated vehicle: a condition injected into the
//! simulated hull monitor, the supervisor's trip and escalation, and what the vehicle does.
//! Each case prints a `FAILSAFE` line with its figures from the injection.
//!
//! The override case runs the stack without its control process: the test itself is a control
//! that is running but wrong, commanding a dive (thrust and the mass forward) at 50 Hz whatever
//! happens. Only the override, which the actuators and the servo obey directly, can bring the
//! vehicle up.

use auv_launcher::watch::{Snapshot, StackWatch};
use auv_runtime::{Bus, Domain, monotonic_ns};
use auv_tests::{Stack, ms_between, test_dir, unique_domain};
use ipc_types::topics::SETPOINT;
use ipc_types::{
    ControlMode, Header, SafetyAction, Setpoint, SupervisedState, condition, source, status,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The supervisor's config for the test: the leak escalates to the override after 5 s.
const SAFETY_CONFIG: &str = r#"
[row.leak]
action = "surface"
then = "override"
escalate_after_s = 5.0
trip_after_s = 0.5
"#;

/// configs/sim.toml without control and the ground link, the supervisor on the test's config.
fn stack_without_control(domain: &str) -> (String, usize) {
    let root = auv_tests::workspace_root();
    let text = std::fs::read_to_string(root.join("configs/sim.toml")).unwrap();
    let mut stack: toml::Table = toml::from_str(&text).unwrap();
    let safety_path = test_dir(domain).join("safety.toml");
    std::fs::write(&safety_path, SAFETY_CONFIG).unwrap();
    let services = stack["service"].as_table().cloned().unwrap();
    let mut kept = toml::Table::new();
    for (name, mut service) in services {
        if matches!(name.as_str(), "control" | "telemetry" | "recorder") {
            continue;
        }
        if name == "safety" {
            service["args"] = toml::Value::Array(vec![
                "--config".into(),
                safety_path.display().to_string().into(),
            ]);
        }
        kept.insert(name, service);
    }
    let count = kept.len();
    stack.insert("service".into(), toml::Value::Table(kept));
    (toml::to_string(&stack).unwrap(), count)
}

fn up(s: &Snapshot, count: usize) -> bool {
    s.rows.len() == count
        && s.rows
            .iter()
            .all(|r| matches!(r.state, SupervisedState::Ready | SupervisedState::Degraded))
}

/// A control that is running but wrong: thrust 20 N and the mass fully forward (nose down),
/// at 50 Hz, until `stop`.
fn wrong_control(domain: &str, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    let domain = Domain::new(domain).unwrap();
    std::thread::spawn(move || {
        let bus = Bus::open(&domain, "wrong-control").unwrap();
        let mut publisher = bus.publisher(SETPOINT).unwrap();
        while !stop.load(Ordering::Relaxed) {
            let now = monotonic_ns();
            let _ = publisher.publish(&Setpoint {
                header: Header {
                    stamp_ns: now,
                    origin_ns: now,
                    source: source::CONTROL,
                    status: status::VALID,
                    ..Header::default()
                },
                thrust_n: 20.0,
                mass_position_m: 0.1,
                mode: ControlMode::Manual,
                ..Setpoint::default()
            });
            std::thread::sleep(Duration::from_millis(20));
        }
    })
}

fn true_depth_m(watch: &StackWatch) -> f64 {
    watch
        .snapshot()
        .truth
        .map_or(f64::NAN, |t| t.value.position_ned_m[2])
}

#[test]
fn a_leak_with_control_commanding_a_dive_is_overridden_and_the_vehicle_floats_up() {
    let domain = unique_domain("failsafe-leak");
    let (config, count) = stack_without_control(&domain);
    let mut stack = Stack::up(&domain, &config);
    let mut watch = StackWatch::open(&Domain::new(&domain).unwrap()).unwrap();
    assert!(
        watch
            .wait_until(Duration::from_secs(180), |s| up(s, count))
            .unwrap()
            .is_some(),
        "the stack did not come up:\n{}",
        stack.log()
    );
    let stop = Arc::new(AtomicBool::new(false));
    let control = wrong_control(&domain, stop.clone());
    let dived = watch
        .wait_until(Duration::from_secs(60), |s| {
            s.truth.is_some_and(|t| t.value.position_ned_m[2] > 2.0)
        })
        .unwrap();
    assert!(
        dived.is_some(),
        "the wrong control did not dive the vehicle: {:.2} m\n{}",
        true_depth_m(&watch),
        stack.log()
    );
    assert_eq!(
        watch.snapshot().safety.map(|s| s.value.action),
        Some(SafetyAction::None),
        "nothing tripped before the leak: {:?}",
        watch.snapshot().safety.map(|s| s.value.reason)
    );

    let record = stack.inject(&["leak", "hull", "--ml-per-s", "20"]);
    let t0 = record["header"]["stamp_ns"].as_u64().unwrap();
    let surfacing = watch
        .wait_until(Duration::from_secs(5), |s| {
            s.safety.is_some_and(|p| {
                p.value.action == SafetyAction::Surface && p.value.tripped & condition::LEAK != 0
            })
        })
        .unwrap()
        .unwrap_or_else(|| {
            panic!(
                "no leak trip: {:?}\n{}",
                watch.snapshot().safety,
                stack.log()
            )
        });
    let reason = watch.snapshot().safety.unwrap().value.reason;
    assert!(reason.as_str().starts_with("leak → surface"), "{reason}");
    // Control ignores the supervisor: the actuators still obey its dive until the override.
    let a = watch.snapshot().actuators.unwrap().value;
    assert!(!a.overridden && a.thrust_cmd_n == 20.0, "{a:?}");

    let overridden = watch
        .wait_until(Duration::from_secs(10), |s| {
            s.safety
                .is_some_and(|p| p.value.action == SafetyAction::Override)
                && s.actuators.is_some_and(|a| a.value.overridden)
                && s.mass.is_some_and(|m| m.value.overridden)
        })
        .unwrap()
        .unwrap_or_else(|| {
            panic!(
                "no override: safety {:?}, actuators {:?}\n{}",
                watch.snapshot().safety.map(|s| s.value.action),
                watch.snapshot().actuators,
                stack.log()
            )
        });
    let depth_at_override = true_depth_m(&watch);
    std::thread::sleep(Duration::from_millis(300));
    watch.poll().unwrap();
    let s = watch.snapshot();
    let (a, m, p) = (
        s.actuators.unwrap().value,
        s.mass.unwrap().value,
        s.setpoint.unwrap().value,
    );
    assert_eq!(p.thrust_n, 20.0, "control still commands the dive");
    assert_eq!((a.thrust_cmd_n, a.rudder_cmd_rad), (0.0, 0.0), "{a:?}");
    assert!(m.target_m < 0.0, "the mass goes aft: {m:?}");

    let surfaced = watch
        .wait_until(Duration::from_secs(120), |s| {
            s.truth.is_some_and(|t| t.value.position_ned_m[2] < 0.5)
        })
        .unwrap()
        .unwrap_or_else(|| {
            panic!(
                "the vehicle did not float up: {:.2} m\n{}",
                true_depth_m(&watch),
                stack.log()
            )
        });
    // `auv status` names the trip.
    let row = stack.service("safety").expect("the supervisor's row");
    let note = row["note"].as_str().unwrap_or_default();
    assert!(note.starts_with("leak → override"), "{row}");
    assert!(watch.violations().is_empty(), "{:?}", watch.violations());
    println!(
        "FAILSAFE leak 20 ml/s, control diving: trip {:.0} ms, override {:.0} ms at {:.2} m, \
         surface {:.1} s; deepest {:.2} m",
        ms_between(t0, surfacing),
        ms_between(t0, overridden),
        depth_at_override,
        ms_between(t0, surfaced) / 1e3,
        watch.deepest_m()
    );
    stop.store(true, Ordering::Relaxed);
    control.join().unwrap();
    drop(watch);
    stack.stop_cleanly();
}
