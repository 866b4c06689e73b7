//! `auv-bench recorder`: what the flight recorder costs the flight loops.
//!
//! Runs the simulated stack twice in the same invocation, the same number of seconds after
//! every service is ready: without the recorder (`auv up`), then with it (`auv up --run-dir`).
//! For every service it prints the deadline misses over the measured window and the wake-up and
//! execution p99 of its loop at the end of each run; for the recorder, what it wrote, what it
//! missed and the CPU it used.

use anyhow::Context;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One service in one run.
#[derive(Debug, Clone, Serialize)]
pub struct ServiceFigures {
    pub name: String,
    pub deadline_misses: u64,
    pub rate_hz: f64,
    pub wake_p99_us: f64,
    pub exec_p99_us: f64,
}

/// The recorder in the run with it.
#[derive(Debug, Clone, Serialize)]
pub struct RecorderFigures {
    pub messages_per_s: f64,
    pub kib_per_s: f64,
    pub gaps: u64,
    pub cpu_percent: f64,
    pub deadline_misses: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub seconds: f64,
    pub without: Vec<ServiceFigures>,
    pub with: Vec<ServiceFigures>,
    pub recorder: Option<RecorderFigures>,
    pub load: String,
}

fn auv() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe
        .parent()
        .map(|dir| dir.join("auv"))
        .context("no directory of auv-bench")?;
    anyhow::ensure!(
        path.is_file(),
        "{} is missing: build the workspace's binaries (cargo build --release --workspace)",
        path.display()
    );
    Ok(path)
}

fn status(auv: &Path, domain: &str) -> Option<Vec<serde_json::Value>> {
    let output = Command::new(auv)
        .args(["status", "--json", "--domain", domain])
        .output()
        .ok()?;
    serde_json::from_slice(&output.stdout).ok()
}

/// utime + stime of `pid` in clock ticks.
fn cpu_ticks(pid: u64) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
}

struct Run {
    child: Child,
}

impl Drop for Run {
    fn drop(&mut self) {
        // SAFETY: SIGTERM to our own child, the launcher: it stops its stack.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.child.wait();
    }
}

fn one_run(
    auv: &Path,
    config: &Path,
    seconds: f64,
    run_dir: Option<&Path>,
) -> anyhow::Result<(Vec<ServiceFigures>, Option<RecorderFigures>)> {
    let domain = format!(
        "bench-rec-{}-{}",
        std::process::id(),
        if run_dir.is_some() { "with" } else { "without" }
    );
    let mut command = Command::new(auv);
    command
        .args(["up", "--domain", &domain, "--config"])
        .arg(config)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if let Some(dir) = run_dir {
        command.arg("--run-dir").arg(dir);
    }
    let mut run = Run {
        child: command.spawn().context("cannot start auv up")?,
    };
    let started = Instant::now();
    let ready = loop {
        if let Some(rows) = status(auv, &domain)
            && !rows.is_empty()
            && rows.iter().all(|r| r["state"] == "ready")
        {
            break rows;
        }
        anyhow::ensure!(
            started.elapsed() < Duration::from_secs(240),
            "the stack in {domain} was not ready within 240 s"
        );
        if let Ok(Some(exit)) = run.child.try_wait() {
            anyhow::bail!("auv up exited early: {exit}");
        }
        std::thread::sleep(Duration::from_millis(500));
    };
    let recorder_pid = ready
        .iter()
        .find(|r| r["name"] == "recorder")
        .and_then(|r| r["pid"].as_u64());
    let ticks_before = recorder_pid.and_then(cpu_ticks);
    let window_start = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let end = status(auv, &domain).context("no status at the end of the window")?;
    let window_s = window_start.elapsed().as_secs_f64();
    let ticks_after = recorder_pid.and_then(cpu_ticks);
    let misses_at = |rows: &[serde_json::Value], name: &str| {
        rows.iter()
            .find(|r| r["name"] == name)
            .and_then(|r| r["deadline_misses"].as_u64())
            .unwrap_or(0)
    };
    let figures: Vec<ServiceFigures> = end
        .iter()
        .map(|row| {
            let name = row["name"].as_str().unwrap_or("?").to_owned();
            ServiceFigures {
                deadline_misses: misses_at(&end, &name).saturating_sub(misses_at(&ready, &name)),
                rate_hz: row["rate_hz"].as_f64().unwrap_or(0.0),
                wake_p99_us: row["wake_p99_us"].as_f64().unwrap_or(0.0),
                exec_p99_us: row["exec_p99_us"].as_f64().unwrap_or(0.0),
                name,
            }
        })
        .collect();
    drop(run);
    let recorder = match (run_dir, ticks_before, ticks_after) {
        (Some(dir), Some(before), Some(after)) => {
            let (messages, gaps, bytes) = recorded(&dir.join("recording"))?;
            // SAFETY: sysconf has no preconditions.
            let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
            let misses = figures
                .iter()
                .find(|f| f.name == "recorder")
                .map_or(0, |f| f.deadline_misses);
            let total_s = started.elapsed().as_secs_f64();
            Some(RecorderFigures {
                messages_per_s: messages as f64 / total_s,
                kib_per_s: bytes as f64 / 1024.0 / total_s,
                gaps,
                cpu_percent: 100.0 * (after - before) as f64 / hz / window_s,
                deadline_misses: misses,
            })
        }
        _ => None,
    };
    Ok((figures, recorder))
}

/// Messages, the recorder's own gap count and bytes, from its files.
fn recorded(dir: &Path) -> anyhow::Result<(u64, u64, u64)> {
    let mut messages = 0;
    let mut gaps = 0;
    let mut bytes = 0;
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        bytes += std::fs::metadata(&path)?.len();
        let contents = auv_recorder::Recording::open(&path)?.contents()?;
        messages += contents.messages.len() as u64;
        if let Some(health) = contents.last_health("recorder") {
            gaps += health.counter("gaps").unwrap_or(0);
        }
    }
    Ok((messages, gaps, bytes))
}

pub fn run(seconds: f64, config: &Path, json: Option<&Path>) -> anyhow::Result<()> {
    let auv = auv()?;
    let run_dir = std::env::temp_dir().join(format!("auv-bench-recorder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    std::fs::create_dir_all(&run_dir)?;
    println!("# {seconds} s after every service is ready, without and then with the recorder");
    let (without, _) = one_run(&auv, config, seconds, None)?;
    let (with, recorder) = one_run(&auv, config, seconds, Some(&run_dir))?;
    println!(
        "{:<14} {:>12} {:>12} {:>14} {:>14} {:>14} {:>14}",
        "service",
        "misses w/o",
        "misses with",
        "wake p99 w/o",
        "wake p99 with",
        "exec p99 w/o",
        "exec p99 with"
    );
    for before in &without {
        let Some(after) = with.iter().find(|w| w.name == before.name) else {
            continue;
        };
        println!(
            "{:<14} {:>12} {:>12} {:>11.1} µs {:>11.1} µs {:>11.1} µs {:>11.1} µs",
            before.name,
            before.deadline_misses,
            after.deadline_misses,
            before.wake_p99_us,
            after.wake_p99_us,
            before.exec_p99_us,
            after.exec_p99_us
        );
    }
    if let Some(r) = &recorder {
        println!(
            "recorder: {:.0} messages/s, {:.0} KiB/s to disk, {} samples missed, {:.1} % of a CPU, {} deadline misses",
            r.messages_per_s, r.kib_per_s, r.gaps, r.cpu_percent, r.deadline_misses
        );
    }
    let report = Report {
        seconds,
        without,
        with,
        recorder,
        load: crate::report::machine_load(),
    };
    println!("# {}", report.load);
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("# report written to {}", path.display());
    }
    let _ = std::fs::remove_dir_all(&run_dir);
    Ok(())
}
