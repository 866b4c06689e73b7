//! What the whole-stack benchmarks (`e2e`, `recorder`) share: the workspace's binaries, a
//! stack started with `auv up` and waited on, `auv status`, and a process's CPU time.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A binary beside `auv-bench`.
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe
        .parent()
        .map(|dir| dir.join(name))
        .context("no directory of auv-bench")?;
    anyhow::ensure!(
        path.is_file(),
        "{} is missing: build the workspace's binaries (cargo build --release --workspace)",
        path.display()
    );
    Ok(path)
}

/// `auv status --json` of `domain`.
pub fn status(auv: &Path, domain: &str) -> Option<Vec<serde_json::Value>> {
    let output = Command::new(auv)
        .args(["status", "--json", "--domain", domain])
        .output()
        .ok()?;
    serde_json::from_slice(&output.stdout).ok()
}

/// What `/proc/PID/stat` counts for a process so far (every thread).
#[derive(Debug, Clone, Copy)]
pub struct ProcessCounters {
    /// utime + stime, in clock ticks.
    pub cpu_ticks: u64,
    /// Minor and major page faults (`minflt` + `majflt`).
    pub page_faults: u64,
}

/// Reads `pid`'s [`ProcessCounters`] from one read of `/proc/PID/stat`.
pub fn process_counters(pid: u64) -> Option<ProcessCounters> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name, from state (field 3): minflt is field 10,
    // majflt 12, utime 14, stime 15.
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let field = |n: usize| fields.get(n - 3)?.parse::<u64>().ok();
    Some(ProcessCounters {
        cpu_ticks: field(14)? + field(15)?,
        page_faults: field(10)? + field(12)?,
    })
}

/// utime + stime of `pid` in clock ticks.
pub fn cpu_ticks(pid: u64) -> Option<u64> {
    process_counters(pid).map(|c| c.cpu_ticks)
}

/// A child sent this signal and waited for when dropped.
pub struct Stopped(pub Child, pub i32);

impl Drop for Stopped {
    fn drop(&mut self) {
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(self.0.id() as libc::pid_t, self.1) };
        let _ = self.0.wait();
    }
}

/// `auv up --config CONFIG` in `domain`, once every service is ready (stopped with SIGTERM
/// when dropped).
pub fn up(auv: &Path, domain: &str, config: &Path) -> anyhow::Result<Stopped> {
    let stack = Stopped(
        Command::new(auv)
            .args(["up", "--domain", domain, "--config"])
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start auv up")?,
        libc::SIGTERM,
    );
    let started = Instant::now();
    loop {
        if let Some(rows) = status(auv, domain)
            && !rows.is_empty()
            && rows.iter().all(|r| r["state"] == "ready")
        {
            return Ok(stack);
        }
        anyhow::ensure!(
            started.elapsed() < Duration::from_secs(240),
            "the stack in {domain} was not ready within 240 s"
        );
        crate::interrupt::sleep(Duration::from_millis(500))?;
    }
}
