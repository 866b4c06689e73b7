//! `auv-bench e2e` against the whole simulated stack: the harness sees whole IMU → actuator
//! chains in both phases, and every service's heap allocations per cycle are exactly what
//! iceoryx2 costs per publish (one block per loaned sample, see services/runtime/tests/
//! zero_alloc.rs) plus its 10 Hz health, nothing of our own. No timing is asserted.

use auv_tests::{bin, workspace_root};
use std::process::Command;

/// Samples each service publishes per loop cycle in the shipped stack (besides its health):
/// the data-triggered chain one per cycle, the IMU driver 100 Hz of its 150 Hz loop.
const PUBLISHES_PER_CYCLE: [(&str, f64); 5] = [
    ("estimator", 1.0),
    ("control", 1.0),
    ("actuators", 1.0),
    ("mass-shifter", 1.0),
    ("imu", 100.0 / 150.0),
];

#[test]
fn the_e2e_bench_sees_whole_chains_and_the_flight_loops_allocate_only_iceoryx2s_blocks() {
    let report = std::env::temp_dir().join(format!("auv-bench-e2e-{}.json", std::process::id()));
    let output = Command::new(bin("auv-bench"))
        .arg("--json")
        .arg(&report)
        .args(["e2e", "--seconds", "5"])
        .env(
            "AUV_STATE_DIR",
            std::env::temp_dir().join("auv-bench-e2e-state"),
        )
        .current_dir(workspace_root())
        .output()
        .expect("auv-bench runs");
    assert!(
        output.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let _ = std::fs::remove_file(&report);
    let phases = json["phases"].as_array().unwrap();
    assert_eq!(phases.len(), 2, "idle and loaded");
    for phase in phases {
        let name = phase["name"].as_str().unwrap();
        // 5 s of a 100 Hz chain: 500; a loaded VM may lose some, never most.
        let chains = phase["chains"].as_u64().unwrap();
        assert!(chains >= 200, "{name}: {chains} whole chains");
        for hop in phase["hops"].as_array().unwrap() {
            assert!(hop["samples"].as_u64().unwrap() >= 200, "{name}: {hop}");
            let (p50, p99) = (
                hop["p50_us"].as_f64().unwrap(),
                hop["p99_us"].as_f64().unwrap(),
            );
            assert!(p50 > 0.0 && p50 <= p99, "{name}: {hop}");
        }
        let services = phase["services"].as_array().unwrap();
        for (service, publishes) in PUBLISHES_PER_CYCLE {
            let row = services
                .iter()
                .find(|s| s["name"] == service)
                .unwrap_or_else(|| panic!("{name}: no {service} in {services:?}"));
            let allocs = row["allocs_per_cycle"]
                .as_f64()
                .unwrap_or_else(|| panic!("{name}: {service} reports no allocations: {row}"));
            let rate = row["rate_hz"].as_f64().unwrap();
            // One block per publish, its health at 10 Hz; 0.05 per cycle of slack for a log
            // line or a reconnect in the window, far below one allocation per cycle.
            let expected = publishes + 10.0 / rate;
            assert!(
                (allocs - expected).abs() < 0.05,
                "{name}: {service} allocates {allocs:.3} per cycle, iceoryx2 accounts for {expected:.3}"
            );
        }
    }
}
