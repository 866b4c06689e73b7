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
    // The depth invariant was in force: the default mission flies at 2 m.
    assert_eq!(report["depth_limit_m"].as_f64(), Some(4.0), "{text}");
    assert!(report["deepest_m"].as_f64().unwrap() > 1.0, "{text}");
    assert!(
        report["shared_memory_files_max"].as_u64().unwrap()
            <= report["shared_memory_files_start"].as_u64().unwrap() * 11 / 10
    );
}

#[test]
fn a_soak_stopped_by_sigterm_stops_its_stack_and_says_so() {
    let domain = unique_domain("chaos-term");
    // To a file, not a pipe: a stack left running would hold a pipe open.
    let log_path = std::env::temp_dir().join(format!("auv-{domain}.log"));
    let log = std::fs::File::create(&log_path).unwrap();
    let mut chaos = Command::new(bin("auv"))
        .args([
            "chaos",
            "--duration",
            "300s",
            "--seed",
            "4",
            "--domain",
            &domain,
        ])
        .env("AUV_STATE_DIR", auv_tests::state_dir(&domain))
        .current_dir(workspace_root())
        .stdout(std::process::Stdio::null())
        .stderr(log)
        .spawn()
        .expect("auv chaos runs");
    // The stack up and the first fault under way (the first comes 10 s after the start).
    std::thread::sleep(std::time::Duration::from_secs(15));
    // SAFETY: signalling the process this test started.
    unsafe { libc::kill(chaos.id() as libc::pid_t, libc::SIGTERM) };
    let stopped = auv_tests::wait_until(std::time::Duration::from_secs(60), || {
        chaos.try_wait().unwrap().is_some()
    });
    if !stopped {
        let _ = chaos.kill();
    }
    let status = chaos.wait().unwrap();
    // Whatever of the stack is still running, found by its domain, is what the soak left.
    let running = Command::new("pgrep")
        .args(["-f", &format!("--domain {domain}")])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .unwrap_or_default();
    if !running.is_empty() {
        let _ = Command::new("pkill")
            .args(["-TERM", "-f", &format!("--domain {domain}")])
            .status();
        std::thread::sleep(std::time::Duration::from_secs(5));
    }
    let stderr = std::fs::read_to_string(&log_path).unwrap_or_default();
    let _ = std::fs::remove_file(&log_path);
    assert!(stopped, "auv chaos went on for 60 s after SIGTERM");
    assert!(
        running.is_empty(),
        "the soak left its stack running: pids {running}"
    );
    assert!(!status.success(), "{stderr}");
    let last = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(
        last.starts_with("auv: error: interrupted"),
        "last line {last:?}"
    );
    let left = auv_tests::domain_files(&domain);
    assert!(left.is_empty(), "the stopped soak left {left:?}");
}
