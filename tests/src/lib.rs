//! Helpers for the cross-process integration tests: the workspace's binaries, unique domains,
//! and a stack under test that is always torn down.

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
fn test_dir(domain: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("auv-test-{domain}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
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
        let mut child = self.child.take()?;
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let start = Instant::now();
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                return status.code();
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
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
        let log_path = test_dir(domain).join("launcher.log");
        let log = std::fs::File::create(&log_path).expect("log file");
        let child = Command::new(bin("auv"))
            .args(["up", "--domain", domain, "--config"])
            .arg(&config_path)
            .current_dir(workspace_root())
            .env("AUV_LOG", "info")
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
