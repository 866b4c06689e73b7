//! What every test that runs real processes shares (these cross-process tests, and the
//! sensors' and the simulator's process tests): the workspace's binaries, unique domains,
//! bounded waits, processes and stacks under test that are always torn down.

use std::path::PathBuf;
use std::process::Command;
use std::sync::Once;

/// The directory the test binary was built into (`target/debug`), where the workspace's
/// executables are.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    // target/debug/deps/<test> → target/debug
    exe.parent()
        .and_then(|deps| deps.parent())
        .expect("test binaries live in target/<profile>/deps")
        .to_path_buf()
}

/// The path of the workspace executable `name`, building every binary of the workspace first
/// (once per test process): `cargo test` builds only the binaries of the package under test.
pub fn bin(name: &str) -> PathBuf {
    static BUILD: Once = Once::new();
    BUILD.call_once(|| {
        let profile_dir = profile_dir();
        let profile = profile_dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("debug");
        let target_dir = profile_dir.parent().expect("profile dir has a parent");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args(["build", "--workspace", "--bins", "--quiet", "--target-dir"])
            .arg(target_dir)
            .args([
                "--profile",
                if profile == "debug" { "dev" } else { profile },
            ])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the workspace's binaries failed");
    });
    let path = profile_dir().join(name);
    assert!(path.is_file(), "{} was not built", path.display());
    path
}

use std::io::Read;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// A domain name unique to this test process and `tag`, so tests never see each other.
pub fn unique_domain(tag: &str) -> String {
    format!("t{}-{}", std::process::id(), tag)
}

/// Polls `condition` every 20 ms until it holds or `timeout` passes; returns whether it held.
pub fn wait_until(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    loop {
        if condition() {
            return true;
        }
        if start.elapsed() > timeout {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// True while a process with `pid` exists (zombies included).
pub fn process_exists(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
}

/// The directory of `domain`'s test files (created).
pub fn test_dir(domain: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("auv-test-{domain}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// The state folder (`AUV_STATE_DIR`: the parameter files) of `domain`'s stacks in the tests,
/// so no test reads or leaves parameters in the user's `~/.local/state/auv`.
pub fn state_dir(domain: &str) -> PathBuf {
    test_dir(domain).join("state")
}

/// A stack run by `auv up` for a test: its log goes to a file, and it is stopped (SIGTERM, then
/// SIGKILL) when dropped, whatever the test did.
pub struct Stack {
    pub domain: String,
    pub child: Option<Child>,
    pub log_path: PathBuf,
    pub config_path: PathBuf,
}

impl Stack {
    /// Writes `config` to a file and starts `auv up` on it in `domain`.
    pub fn up(domain: &str, config: &str) -> Self {
        let config_path = test_dir(domain).join("stack.toml");
        std::fs::write(&config_path, config).expect("write config");
        Self::spawn(domain, config_path)
    }

    /// The launcher's log so far.
    pub fn log(&self) -> String {
        let mut text = String::new();
        if let Ok(mut file) = std::fs::File::open(&self.log_path) {
            let _ = file.read_to_string(&mut text);
        }
        text
    }

    /// `auv status --json` of this stack, or `None` when it does not answer.
    pub fn status(&self) -> Option<Vec<serde_json::Value>> {
        let output = Command::new(bin("auv"))
            .args(["status", "--json", "--domain", &self.domain])
            .output()
            .ok()?;
        if !output.status.success() {
            return None;
        }
        serde_json::from_slice(&output.stdout).ok()
    }

    /// The status row of `service`.
    pub fn service(&self, service: &str) -> Option<serde_json::Value> {
        self.status()?
            .into_iter()
            .find(|row| row["name"] == service)
    }

    /// Waits until every service in `names` is `ready`.
    pub fn wait_ready(&self, names: &[&str], timeout: Duration) -> bool {
        wait_until(timeout, || {
            self.status().is_some_and(|rows| {
                names.iter().all(|name| {
                    rows.iter()
                        .any(|r| r["name"] == *name && r["state"] == "ready")
                })
            })
        })
    }

    /// Samples of `topic` as JSON, from `auv echo`.
    pub fn echo(&self, topic: &str, count: u32, timeout_s: f64) -> Vec<serde_json::Value> {
        let output = Command::new(bin("auv"))
            .args(["echo", topic, "--domain", &self.domain, "--count"])
            .arg(count.to_string())
            .arg("--timeout-s")
            .arg(timeout_s.to_string())
            .output()
            .expect("auv echo runs");
        String::from_utf8_lossy(&output.stdout)
            .lines()
            .filter_map(|line| serde_json::from_str(line).ok())
            .collect()
    }

    /// The launcher's pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// SIGTERM to the launcher, then waits up to `timeout` for it to exit; returns its exit code.
    pub fn terminate(&mut self, timeout: Duration) -> Option<i32> {
        terminate(&mut self.child.take()?, timeout)
    }

    /// [`Self::terminate`], asserting that the launcher stops within 20 s with exit code 0.
    pub fn stop_cleanly(&mut self) {
        let code = self.terminate(Duration::from_secs(20));
        assert_eq!(code, Some(0), "{}", self.log());
    }
}

/// SIGTERM to `child`, then waits up to `timeout` for it to exit (SIGKILL after that); returns
/// its exit code, `None` if it had to be killed. A service or the simulator stopped so cleans
/// up its shared memory, which SIGKILL (`Child::kill`) leaves behind.
pub fn terminate(child: &mut Child, timeout: Duration) -> Option<i32> {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    match wait_exit(child, timeout) {
        Some(status) => status.code(),
        None => {
            let _ = child.kill();
            let _ = child.wait();
            None
        }
    }
}

/// Waits up to `timeout` for `child` to end by itself; how it ended, `None` while it still
/// runs.
pub fn wait_exit(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        if start.elapsed() > timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        if self.child.is_some() {
            self.terminate(Duration::from_secs(15));
        }
    }
}

/// The shared-memory and management files of `domain` still present.
pub fn domain_files(domain: &str) -> Vec<PathBuf> {
    auv_runtime::Domain::new(domain)
        .map(|d| d.resource_files())
        .unwrap_or_default()
}

/// The workspace's root (where `configs/` and `missions/` are).
pub fn workspace_root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is inside the workspace")
        .to_owned()
}

impl Stack {
    /// Starts `auv up` on the workspace's config `config` (e.g. `configs/sim.toml`) in
    /// `domain`, from the workspace root so the config's relative paths resolve.
    pub fn up_workspace_config(domain: &str, config: &str) -> Self {
        Self::spawn(domain, workspace_root().join(config))
    }

    /// `auv up --config CONFIG_PATH` in `domain`, run from the workspace root, its log in the
    /// test's directory.
    fn spawn(domain: &str, config_path: PathBuf) -> Self {
        Self::spawn_with(domain, config_path, &[])
    }

    /// Writes `config` to a file and starts `auv up --run-dir RUN_DIR` on it: the services that
    /// write into a run folder (the recorder) run too.
    pub fn up_with_run_dir(domain: &str, config: &str, run_dir: &std::path::Path) -> Self {
        let config_path = test_dir(domain).join("stack.toml");
        std::fs::write(&config_path, config).expect("write config");
        let run_dir = run_dir.display().to_string();
        Self::spawn_with(domain, config_path, &["--run-dir", &run_dir])
    }

    fn spawn_with(domain: &str, config_path: PathBuf, extra: &[&str]) -> Self {
        let log_path = test_dir(domain).join("launcher.log");
        let log = std::fs::File::create(&log_path).expect("log file");
        let child = Command::new(bin("auv"))
            .args(["up", "--domain", domain, "--config"])
            .arg(&config_path)
            .args(extra)
            .current_dir(workspace_root())
            .env("AUV_LOG", "info")
            .env("AUV_STATE_DIR", state_dir(domain))
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("log fd"))
            .stderr(log)
            .spawn()
            .expect("auv up starts");
        Self {
            domain: domain.to_owned(),
            child: Some(child),
            log_path,
            config_path,
        }
    }

    /// Runs `auv inject ARGS --domain D` to the end and returns the record it printed.
    pub fn inject(&self, args: &[&str]) -> serde_json::Value {
        let output = Command::new(bin("auv"))
            .arg("inject")
            .args(args)
            .args(["--domain", &self.domain])
            .output()
            .expect("auv inject runs");
        assert!(
            output.status.success(),
            "auv inject {args:?} failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        serde_json::from_slice(&output.stdout).expect("auv inject prints its record")
    }

    /// Starts `auv inject ARGS --domain D` without waiting (for `stop --for`, `slow --for`).
    pub fn inject_in_background(&self, args: &[&str]) -> Child {
        Command::new(bin("auv"))
            .arg("inject")
            .args(args)
            .args(["--domain", &self.domain])
            .stdout(Stdio::null())
            .spawn()
            .expect("auv inject starts")
    }

    /// Runs `auv command ARGS --domain D`.
    /// `auv param set ID VALUE` in this stack's domain; panics when it is refused.
    pub fn param_set(&self, id: &str, value: f64) {
        let output = Command::new(bin("auv"))
            .args([
                "param",
                "set",
                id,
                &value.to_string(),
                "--domain",
                &self.domain,
            ])
            .output()
            .expect("auv param runs");
        assert!(
            output.status.success(),
            "auv param set {id} {value}: {output:?}"
        );
    }

    pub fn command(&self, args: &[&str]) {
        let status = Command::new(bin("auv"))
            .arg("command")
            .args(args)
            .args(["--domain", &self.domain])
            .status()
            .expect("auv command runs");
        assert!(status.success(), "auv command {args:?} failed");
    }
}

/// The figures of one fault case, printed as a `FAULT` JSON line (and appended to the file
/// `AUV_FAULT_REPORT` names, when set): times from the injection, in milliseconds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultFigures {
    pub fault: String,
    pub target: String,
    pub detect_ms: Option<f64>,
    pub safe_ms: Option<f64>,
    pub recover_ms: Option<f64>,
    /// What was lost, in words ("nothing", "mission progress kept", ...).
    pub lost: String,
}

impl FaultFigures {
    pub fn report(&self) {
        let line = serde_json::to_string(self).expect("figures serialise");
        println!("FAULT {line}");
        if let Some(path) = std::env::var_os("AUV_FAULT_REPORT") {
            use std::io::Write;
            if let Ok(mut file) = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
            {
                let _ = writeln!(file, "{line}");
            }
        }
    }
}

/// Milliseconds from `from_ns` to `to_ns` (monotonic).
pub fn ms_between(from_ns: u64, to_ns: u64) -> f64 {
    to_ns.saturating_sub(from_ns) as f64 / 1e6
}

/// How closely a re-run estimator followed a recorded one: recorded `nav/state` samples paired
/// with the re-run's by stamp (less the replay's stamp offset).
#[derive(Debug, Clone, Copy)]
pub struct NavReplayMatch {
    pub recorded: usize,
    pub matched: usize,
    /// Of the matched pairs more than `settle_s` after the first.
    pub compared: usize,
    pub max_position_diff_m: f64,
    pub p95_position_diff_m: f64,
    pub max_heading_diff_deg: f64,
}

/// Pairs the `nav/state` of two recordings: `rerun`'s stamps are `recorded`'s plus `offset_ns`.
pub fn match_nav_states(
    recorded: &std::path::Path,
    rerun: &[std::path::PathBuf],
    offset_ns: i64,
    settle_s: f64,
) -> NavReplayMatch {
    use ipc_types::NavState;
    let read = |path: &std::path::Path| -> Vec<NavState> {
        auv_recorder::Recording::open(path)
            .expect("a recording")
            .contents()
            .expect("readable")
            .messages
            .iter()
            .filter(|m| m.topic == "nav/state")
            .filter_map(|m| ipc_types::json::from_json::<NavState>(&m.data).ok())
            .collect()
    };
    let original = read(recorded);
    let mut by_stamp = std::collections::HashMap::new();
    for file in rerun {
        for nav in read(file) {
            by_stamp.insert(
                (nav.header.stamp_ns as i128 - offset_ns as i128) as u64,
                nav,
            );
        }
    }
    let first = original.first().map_or(0, |n| n.header.stamp_ns);
    let mut matched = 0;
    let mut diffs = Vec::new();
    let mut max_heading_diff_deg: f64 = 0.0;
    for nav in &original {
        let Some(again) = by_stamp.get(&nav.header.stamp_ns) else {
            continue;
        };
        matched += 1;
        if (nav.header.stamp_ns - first) as f64 / 1e9 < settle_s {
            continue;
        }
        let d: f64 = (0..3)
            .map(|i| (nav.position_ned_m[i] - again.position_ned_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        diffs.push(d);
        let dh = (nav.euler_rad[2] - again.euler_rad[2] + std::f64::consts::PI)
            .rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        max_heading_diff_deg = max_heading_diff_deg.max(dh.abs().to_degrees());
    }
    diffs.sort_by(f64::total_cmp);
    let p95 = diffs
        .get(((diffs.len() as f64 * 0.95) as usize).min(diffs.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::NAN);
    NavReplayMatch {
        recorded: original.len(),
        matched,
        compared: diffs.len(),
        max_position_diff_m: diffs.last().copied().unwrap_or(f64::NAN),
        p95_position_diff_m: p95,
        max_heading_diff_deg,
    }
}

/// The estimator alone, fed by `auv replay`, and the recorder: what re-runs navigation on a
/// recording.
pub const ESTIMATOR_REPLAY_STACK: &str = r#"
[stack]
stop_grace_ms = 3000

[service.estimator]
binary = "auv-estimator"
args = ["--config", "configs/estimator.toml"]
trigger = "sensor/imu"
deadline_us = 20000
ready_timeout_ms = 180000

[service.recorder]
binary = "auv-recorder"
args = ["--output-dir", "{run_dir}/recording", "--topics", "nav/state,health"]
period_us = 10000
"#;

/// Seconds from the start of `recording` to the IMU sample its estimator started from (the
/// origin of its first `nav/state`), less half an IMU period: where a re-run starts so that it
/// sees the same samples from the first.
pub fn estimator_start_s(recording: &std::path::Path) -> f64 {
    let messages = auv_recorder::Recording::open(recording)
        .expect("a recording")
        .contents()
        .expect("readable")
        .messages;
    let first_nav: ipc_types::NavState = messages
        .iter()
        .find(|m| m.topic == "nav/state")
        .map(|m| ipc_types::json::from_json(&m.data).expect("a nav/state"))
        .expect("the recording has nav/state");
    let imu = messages
        .iter()
        .find(|m| {
            m.topic == "sensor/imu"
                && ipc_types::json::from_json::<ipc_types::ImuSample>(&m.data)
                    .is_ok_and(|s| s.header.stamp_ns == first_nav.header.origin_ns)
        })
        .expect("the IMU sample behind the first nav/state is recorded");
    (imu.log_time_ns - messages[0].log_time_ns) as f64 / 1e9 - 0.005
}

/// Replays the sensor topics of `recording` at `speed` into a fresh domain where only the
/// estimator (and a recorder) run, from the IMU sample the recorded estimator started from, and
/// pairs the re-run `nav/state` with the recorded one.
pub fn rerun_estimator(recording: &std::path::Path, tag: &str, speed: f64) -> NavReplayMatch {
    let from_s = estimator_start_s(recording);
    let domain = unique_domain(tag);
    let run_dir = test_dir(&domain).join("run");
    let _ = std::fs::remove_dir_all(&run_dir);
    let config = ESTIMATOR_REPLAY_STACK.replace(
        "configs/estimator.toml",
        &workspace_root()
            .join("configs/estimator.toml")
            .display()
            .to_string(),
    );
    let mut stack = Stack::up_with_run_dir(&domain, &config, &run_dir);
    assert!(
        wait_until(Duration::from_secs(30), || stack
            .service("recorder")
            .is_some_and(|r| r["state"] == "ready")
            && stack
                .service("estimator")
                .is_some_and(|r| r["pid"].as_u64() > Some(0))),
        "the replay stack did not start:\n{}",
        stack.log()
    );
    // Give the estimator time to open its subscribers before the first sample.
    std::thread::sleep(Duration::from_secs(1));
    let output = Command::new(bin("auv"))
        .arg("replay")
        .arg(recording)
        .args(["--domain", &domain, "--speed", &speed.to_string()])
        .args(["--topics", "sensor/imu,sensor/dvl,sensor/gps,sensor/depth"])
        .args(["--from-s", &format!("{from_s:.6}")])
        // The re-run stack is a launcher of its own: replaying into it is the point.
        .arg("--into-live-domain")
        .output()
        .expect("auv replay runs");
    assert!(
        output.status.success(),
        "auv replay failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&output.stdout).expect("replay prints its summary");
    std::thread::sleep(Duration::from_millis(500));
    stack.stop_cleanly();
    let offset_ns = summary["stamp_offset_ns"].as_i64().expect("stamp offset");
    let mut files: Vec<PathBuf> = std::fs::read_dir(run_dir.join("recording"))
        .expect("the replay stack recorded")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    match_nav_states(recording, &files, offset_ns, 20.0)
}

/// The newest health of each service of a domain, from its bus: call [`Healths::poll`] at least
/// every 100 ms or so (the subscriber keeps 8 reports, and twelve services publish).
pub struct Healths {
    subscriber: auv_runtime::Subscriber<ipc_types::Health>,
    latest: std::collections::HashMap<String, ipc_types::Health>,
    _bus: auv_runtime::Bus,
}

impl Healths {
    pub fn open(domain: &str) -> Self {
        let domain = auv_runtime::Domain::new(domain).expect("a valid domain");
        let bus = auv_runtime::Bus::open(&domain, "test-healths").expect("the bus");
        let subscriber = bus
            .subscriber(ipc_types::topics::HEALTH)
            .expect("a health subscriber");
        Self {
            subscriber,
            latest: std::collections::HashMap::new(),
            _bus: bus,
        }
    }

    /// Takes the reports that arrived since the last call.
    pub fn poll(&mut self) {
        while let Ok(Some(health)) = self.subscriber.receive() {
            self.latest
                .insert(health.service.as_str().to_owned(), *health);
        }
    }

    /// The newest report of `service` taken so far.
    pub fn of(&self, service: &str) -> Option<ipc_types::Health> {
        self.latest.get(service).copied()
    }
}
