//! The whole stack in the loop: `auv run` flies a short mission across real processes (the
//! simulator, five drivers, the estimator, control, the servo, the actuators), and the same with
//! the estimator killed in flight.

use auv_launcher::config::StackConfig;
use auv_tests::{bin, process_exists, unique_domain, wait_until};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// A short mission: two legs at 1 m, under a minute at 1.5 m/s.
const SHORT_MISSION: &str = r#"
name = "short test mission"
acceptance_radius_m = 3.0
speed_mps = 1.5
time_limit_s = 120
[[waypoint]]
north_m = 25.0
east_m = 0.0
depth_m = 1.0
[[waypoint]]
north_m = 25.0
east_m = 20.0
depth_m = 1.0
"#;

/// One whole stack at a time: two at once would share the same two CPUs and priorities.
static ONE_STACK: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Run {
    child: Child,
    summary: PathBuf,
    log: PathBuf,
    domain: String,
}

fn start_run(tag: &str) -> Run {
    let domain = unique_domain(tag);
    let dir = std::env::temp_dir().join(format!("auv-test-{domain}"));
    std::fs::create_dir_all(&dir).unwrap();
    let mission = dir.join("mission.toml");
    std::fs::write(&mission, SHORT_MISSION).unwrap();
    let summary = dir.join("summary.json");
    let log = dir.join("run.log");
    let child = Command::new(bin("auv"))
        .args([
            "run",
            "--config",
            "configs/sim.toml",
            "--quiet",
            "--domain",
            &domain,
        ])
        .arg("--mission")
        .arg(&mission)
        .arg("--summary")
        .arg(&summary)
        .arg("--runs-dir")
        .arg(dir.join("runs"))
        .env("AUV_STATE_DIR", auv_tests::state_dir(&domain))
        .current_dir(workspace_root())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    Run {
        child,
        summary,
        log,
        domain,
    }
}

impl Run {
    fn finish(mut self, timeout: Duration) -> (serde_json::Value, String) {
        let ended = wait_until(timeout, || matches!(self.child.try_wait(), Ok(Some(_))));
        if !ended {
            // SAFETY: SIGTERM to our own child: it stops the stack cleanly.
            unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
            let _ = self.child.wait();
        }
        let log = std::fs::read_to_string(&self.log).unwrap_or_default();
        let summary = std::fs::read_to_string(&self.summary)
            .unwrap_or_else(|_| panic!("no summary (ended: {ended}):\n{log}"));
        (serde_json::from_str(&summary).unwrap(), log)
    }
}

fn service<'a>(summary: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    summary["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("no service {name} in {summary}"))
}

#[test]
fn a_short_mission_flies_across_processes() {
    let _one = ONE_STACK.lock().unwrap_or_else(|e| e.into_inner());
    let run = start_run("mission");
    let (summary, log) = run.finish(Duration::from_secs(300));
    assert_eq!(summary["completed"], true, "{summary:#}\n{log}");
    assert_eq!(summary["waypoints_reached"], 2);
    assert_eq!(summary["waypoints_total"], 2);
    let names: Vec<&str> = summary["services"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    // Every service the stack's config names ran and is in the summary.
    let config = StackConfig::load(&workspace_root().join("configs/sim.toml")).unwrap();
    let configured: Vec<&str> = config.services.iter().map(|(n, _)| n.as_str()).collect();
    assert!(configured.contains(&"telemetry"), "{configured:?}");
    let mut reported = names.clone();
    reported.sort_unstable();
    let mut expected = configured;
    expected.sort_unstable();
    assert_eq!(reported, expected);
    // Every service's counters fit its heartbeat (`Health::MAX_COUNTERS`).
    assert!(
        !log.contains("this one is not reported"),
        "a counter left out of a heartbeat:\n{log}"
    );
    let duration = summary["duration_s"].as_f64().unwrap();
    for s in summary["services"].as_array().unwrap() {
        assert_eq!(s["restarts"], 0, "{} restarted:\n{log}", s["name"]);
        // A loaded 2-core machine misses some deadlines, more in some hours than others: the
        // servo's 500 Hz loop missed 2.2 % of its cycles in one full-suite run here (396 of
        // 18 146), under 1 % in others. This test holds the behaviour (the mission, the
        // navigation, the recording); the deadline figures are `auv-bench`'s to report. The
        // bound only catches a loop that has stopped keeping its period: 10 % of the cycles
        // for the flight software, 25 % for the simulator's 1 kHz plant loop, which runs
        // below every driver on CPU 0 (3.3 % in one full-suite run here, 8.4 % on a slower CI
        // machine) and catches up its steps after a late cycle; that it dropped no simulated
        // time is checked from its heartbeat below.
        let cycles = s["rate_hz"].as_f64().unwrap() * duration;
        let misses = s["deadline_misses"].as_f64().unwrap();
        let share = if s["name"] == "sim" { 0.25 } else { 0.10 };
        assert!(
            misses <= (share * cycles).max(50.0),
            "{}: {misses} misses in ~{cycles:.0} cycles",
            s["name"]
        );
    }
    let e2e = &summary["e2e_latency_us"];
    assert!(e2e["samples"].as_u64().unwrap() > 1000, "{e2e}");
    assert!(
        e2e["p50"].as_f64().unwrap() > 0.0
            && e2e["p99"].as_f64().unwrap() >= e2e["p50"].as_f64().unwrap()
    );
    // The filter's RMS position error over the whole mission, alignment included, with a
    // margin.
    assert!(
        summary["nav_error_rms_m"].as_f64().unwrap() < 2.0,
        "{summary:#}"
    );
    let run_dir = PathBuf::from(summary["run_dir"].as_str().unwrap());
    for file in ["summary.json", "track.csv", "track.svg", "depth.svg"] {
        assert!(
            run_dir.join(file).is_file(),
            "{file} missing from the run folder"
        );
    }
    let (recording, contents) = check_recording(&summary);
    check_plant_kept_wall_time(&contents, duration);
    check_actuator_feedback(&contents);
    // Re-running the estimator on the recorded sensors reproduces the recorded navigation.
    let rerun = auv_tests::rerun_estimator(&recording, "mission-replay", 2.0);
    eprintln!("estimator re-run on the recording: {rerun:?}");
    assert!(
        rerun.matched as f64 >= 0.95 * rerun.recorded as f64 && rerun.compared > 1000,
        "{rerun:?}"
    );
    assert!(rerun.p95_position_diff_m < 0.1, "{rerun:?}");
    assert!(rerun.max_position_diff_m < 1.0, "{rerun:?}");
    assert!(rerun.max_heading_diff_deg < 1.0, "{rerun:?}");
}

/// The run folder's recording: one closed file, every flight topic in it at its rate, nothing
/// lost by the recorder. Returns its path and what it holds.
fn check_recording(summary: &serde_json::Value) -> (PathBuf, auv_recorder::Contents) {
    let files = summary["recording"].as_array().expect("summary.recording");
    assert_eq!(files.len(), 1, "{summary:#}");
    let path = PathBuf::from(files[0].as_str().unwrap());
    let recording = auv_recorder::Recording::open(&path).unwrap();
    assert!(recording.is_complete(), "{} was not closed", path.display());
    let contents = recording.contents().unwrap();
    assert!(contents.truncated.is_none());
    let span = |topic: &str| {
        let stamps: Vec<u64> = contents
            .messages
            .iter()
            .filter(|m| m.topic == topic)
            .map(|m| m.log_time_ns)
            .collect();
        let seconds = (stamps.last().unwrap_or(&0) - stamps.first().unwrap_or(&0)) as f64 / 1e9;
        (stamps.len(), seconds)
    };
    let duration_s = summary["duration_s"].as_f64().unwrap();
    // Rates from configs/simulator.toml and the services' loops.
    for (topic, rate_hz) in [
        ("sensor/imu", 100.0),
        ("sensor/dvl", 5.0),
        ("sensor/gps", 5.0),
        ("sensor/depth", 20.0),
        ("nav/state", 100.0),
        ("sim/truth", 100.0),
    ] {
        let (count, seconds) = span(topic);
        assert!(
            seconds > duration_s,
            "{topic}: recorded over {seconds:.1} s of a {duration_s} s mission"
        );
        let measured = (count.saturating_sub(1)) as f64 / seconds;
        eprintln!("{topic}: {count} messages over {seconds:.1} s, {measured:.2} Hz");
        assert!(
            (measured - rate_hz).abs() <= 0.05 * rate_hz,
            "{topic}: {count} messages over {seconds:.1} s is {measured:.2} Hz, not {rate_hz} Hz"
        );
    }
    for topic in [
        "control/setpoint",
        "actuator/state",
        "actuator/mass",
        "health",
        "mission/plan",
        "launcher/status",
    ] {
        assert!(span(topic).0 > 0, "nothing on {topic} in the recording");
    }
    // The recorder's own count of samples it missed (sequence gaps), in its last heartbeat.
    let last_health = contents
        .last_health("recorder")
        .expect("the recorder's heartbeat is recorded");
    let recorded = last_health.counter("recorded").unwrap();
    let gaps = last_health.counter("gaps").unwrap();
    assert!(recorded > 10_000, "{last_health:?}");
    assert!(
        gaps * 1000 <= recorded,
        "{gaps} samples missed of {recorded}"
    );
    (path, contents)
}

/// The actuators' `actuator/state` carries what the devices answered over their wire
/// protocols (the Dynamixel servo's present position, the thruster's status frames), and it
/// follows what was commanded: the rudder within a few cycles of the servo's travel, the
/// thruster and its propeller turning whenever thrust was asked for.
fn check_actuator_feedback(contents: &auv_recorder::Contents) {
    let states: Vec<ipc_types::ActuatorState> = contents
        .messages
        .iter()
        .filter(|m| m.topic == "actuator/state")
        .map(|m| ipc_types::json::from_json(&m.data).unwrap())
        .collect();
    assert!(states.len() > 1000, "{} actuator states", states.len());
    // After the first second (the links opening, the first answers on their way).
    let flying = &states[100..];
    let n = flying.len() as f64;
    let mean = |f: &dyn Fn(&ipc_types::ActuatorState) -> f64| flying.iter().map(f).sum::<f64>() / n;
    let (cmd_mean, measured_mean) = (mean(&|s| s.rudder_cmd_rad), mean(&|s| s.rudder_rad));
    let covariance = mean(&|s| (s.rudder_cmd_rad - cmd_mean) * (s.rudder_rad - measured_mean));
    let cmd_sd = mean(&|s| (s.rudder_cmd_rad - cmd_mean).powi(2)).sqrt();
    let measured_sd = mean(&|s| (s.rudder_rad - measured_mean).powi(2)).sqrt();
    let correlation = covariance / (cmd_sd * measured_sd).max(1e-12);
    let mean_abs_error_rad = mean(&|s| (s.rudder_rad - s.rudder_cmd_rad).abs());
    let mean_abs_cmd_rad = mean(&|s| s.rudder_cmd_rad.abs());
    let thrusting: Vec<_> = flying.iter().filter(|s| s.thrust_cmd_n > 1.0).collect();
    let turning = thrusting
        .iter()
        .filter(|s| s.thrust_n > 0.0 && s.propeller_rpm > 0.0)
        .count();
    eprintln!(
        "actuator feedback: rudder measured vs commanded: correlation {correlation:.3}, \
         mean |error| {:.2}°, mean |command| {:.2}°, commanded sd {:.2}°; propeller turning in {turning} of {} \
         thrusting states",
        mean_abs_error_rad.to_degrees(),
        mean_abs_cmd_rad.to_degrees(),
        cmd_sd.to_degrees(),
        thrusting.len()
    );
    // Not a close match: the servo slews at its rated speed behind a command that moves
    // fast. A position never read would stay put (or NaN).
    assert!(
        cmd_sd > 1f64.to_radians(),
        "the rudder hardly moved: {cmd_sd} rad"
    );
    assert!(
        correlation > 0.7,
        "measured rudder does not follow the command: {correlation}"
    );
    assert!(
        mean_abs_error_rad < 0.75 * mean_abs_cmd_rad,
        "measured rudder {mean_abs_error_rad} rad off the command on average (mean |command| {mean_abs_cmd_rad} rad)"
    );
    assert!(
        thrusting.len() as f64 > 0.5 * n,
        "{} of {n}",
        thrusting.len()
    );
    assert!(
        turning as f64 >= 0.99 * thrusting.len() as f64,
        "thruster feedback in {turning} of {} thrusting states",
        thrusting.len()
    );
}

/// The simulator's last heartbeat in the recording: the plant kept level with wall time,
/// dropping (after stalls longer than its catch-up) at most 2 % of the mission's time.
fn check_plant_kept_wall_time(contents: &auv_recorder::Contents, duration_s: f64) {
    let sim = contents
        .last_health("sim")
        .expect("the simulator's heartbeat is recorded");
    let counter = |name: &str| {
        sim.counter(name)
            .unwrap_or_else(|| panic!("no {name} in {sim:?}"))
    };
    let (sim_time_ms, lag_ms) = (counter("sim_time_ms"), counter("lag_ms"));
    eprintln!(
        "plant: {sim_time_ms} ms simulated, {lag_ms} ms dropped, {} overruns",
        counter("overruns")
    );
    assert!(
        sim_time_ms as f64 >= duration_s * 1e3,
        "{sim_time_ms} ms simulated in a {duration_s} s mission"
    );
    assert!(
        lag_ms as f64 <= 0.02 * duration_s * 1e3,
        "the plant dropped {lag_ms} ms of simulated time ({} overruns) in {duration_s} s",
        counter("overruns")
    );
}

#[test]
fn the_estimator_killed_in_flight_is_restarted_and_the_run_reports_it() {
    let _one = ONE_STACK.lock().unwrap_or_else(|e| e.into_inner());
    let run = start_run("kill-est");
    // Wait until the mission flies (every service ready and the mode is mission), then kill.
    let domain = run.domain.clone();
    let status = || -> Option<Vec<serde_json::Value>> {
        let out = Command::new(bin("auv"))
            .args(["status", "--json", "--domain", &domain])
            .output()
            .ok()?;
        serde_json::from_slice(&out.stdout).ok()
    };
    let estimator_pid = || -> Option<u64> {
        status()?.into_iter().find(|r| r["name"] == "estimator")?["pid"].as_u64()
    };
    let file = workspace_root().join("configs/sim.toml");
    let services = StackConfig::load(&file).unwrap().services.len();
    assert!(
        wait_until(Duration::from_secs(120), || status().is_some_and(
            |rows| rows.len() == services
                && rows
                    .iter()
                    .all(|r| r["state"] == "ready" || r["state"] == "degraded")
        )),
        "the stack did not come up"
    );
    std::thread::sleep(Duration::from_secs(8));
    let pid = estimator_pid().expect("the estimator runs");
    let injected = Command::new(bin("auv"))
        .args(["inject", "kill", "estimator", "--domain", &domain])
        .output()
        .unwrap();
    assert!(injected.status.success(), "{injected:?}");
    assert!(wait_until(Duration::from_secs(10), || !process_exists(
        pid as u32
    )));
    assert!(
        wait_until(Duration::from_secs(30), || estimator_pid()
            .is_some_and(|p| p != pid && p != 0)),
        "the estimator was not restarted"
    );
    let (summary, log) = run.finish(Duration::from_secs(300));
    let estimator = service(&summary, "estimator");
    assert!(estimator["restarts"].as_u64().unwrap() >= 1, "{summary:#}");
    // The summary lines the injection up with the run.
    let faults = summary["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{summary:#}");
    assert_eq!(faults[0]["fault"], "kill");
    assert_eq!(faults[0]["target"], "estimator");
    assert_eq!(faults[0]["target_pid"].as_u64(), Some(pid));
    assert!(faults[0]["t_s"].as_f64().unwrap() > 0.0);
    // The safety chain: control surfaced while navigation was stale, then either flew on once
    // the estimator was back (mission completed) or the run ended with the reason.
    assert!(
        log.contains("estimator") && log.contains("restarting"),
        "{log}"
    );
    assert!(
        summary["completed"] == true || summary["abort_reason"].is_string(),
        "{summary:#}"
    );
}
