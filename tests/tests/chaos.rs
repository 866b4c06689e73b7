//! `auv chaos` against the simulated vehicle: a short soak with a fault every few seconds,
//! every invariant held, every fault followed to recovery, and the report's figures filled in.

use auv_tests::{bin, unique_domain, workspace_root};
use std::process::Command;

#[test]
fn a_short_chaos_soak_breaks_no_invariant_and_recovers_from_every_fault() {
    let domain = unique_domain("chaos");
    let report = std::env::temp_dir().join(format!("auv-chaos-{domain}.json"));
    let output = Command::new(bin("auv"))
        .args([
            "chaos",
            "--duration",
            "45s",
            "--seed",
            "3",
            "--min-gap-s",
            "2",
            "--max-gap-s",
            "4",
            "--domain",
            &domain,
            "--report",
        ])
        .arg(&report)
        .env("AUV_STATE_DIR", auv_tests::state_dir(&domain))
        .current_dir(workspace_root())
        .output()
        .expect("auv chaos runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let text = std::fs::read_to_string(&report)
        .unwrap_or_else(|_| panic!("no report; auv chaos said:\n{stderr}"));
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        output.status.success(),
        "invariants broken: {:#}",
        report["violations"]
    );
    let faults = report["faults"].as_array().unwrap();
    assert!(faults.len() >= 4, "only {} faults in 45 s", faults.len());
    for fault in faults {
        assert!(
            fault["broken"].as_array().unwrap().is_empty() && fault["recover_ms"].is_number(),
            "{fault}"
        );
    }
    assert!(report["recover_ms"]["count"].as_u64().unwrap() >= 4);
    assert!(report["violations"].as_array().unwrap().is_empty());
    assert!(
        report["shared_memory_files_max"].as_u64().unwrap()
            <= report["shared_memory_files_start"].as_u64().unwrap() * 11 / 10
    );
}
