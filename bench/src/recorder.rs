//! `auv-bench recorder`: what the flight recorder costs the flight loops.
//!
//! One simulated stack (`auv up`, which starts no recorder without a run folder) runs the whole
//! time; the bench itself starts and stops `auv-recorder` on the stack's domain (normal
//! scheduling, CPU 0, as configs/sim.toml places it) so that windows without and with the
//! recorder alternate: off, on, off, on, ... each `seconds` long, with a settling pause after
//! every start and stop. Every service's deadline misses are counted per window (from `auv
//! status`), so the recorder's effect is compared pair by pair on the same stack instead of
//! across two stacks whose run-to-run spread is as large as the effect.

use crate::stack::{Stopped, cpu_ticks, sibling, status, up};
use anyhow::Context;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Services whose deadlines are the vehicle's: everything but the simulator and the recorder.
const FLIGHT_SERVICES: [&str; 10] = [
    "imu",
    "dvl",
    "gps",
    "depth",
    "sonar",
    "sonar-vertical",
    "estimator",
    "control",
    "actuators",
    "mass-shifter",
];

/// One window: each service's deadline misses in it.
#[derive(Debug, Clone, Serialize)]
pub struct Window {
    pub recorder: bool,
    pub seconds: f64,
    pub misses: BTreeMap<String, u64>,
}

/// The recorder over all its windows.
#[derive(Debug, Clone, Serialize)]
pub struct RecorderFigures {
    pub messages_per_s: f64,
    pub kib_per_s: f64,
    pub gaps: u64,
    pub cpu_percent: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub window_s: f64,
    pub pairs: usize,
    pub windows: Vec<Window>,
    /// Per service: misses summed over the windows without, and with, the recorder.
    pub totals: BTreeMap<String, (u64, u64)>,
    /// Pairs (off, on) in which the flight services missed more with the recorder, fewer, the same.
    pub flight_pairs_more_less_same: (usize, usize, usize),
    pub recorder: Option<RecorderFigures>,
    pub load: String,
}

fn misses(rows: &[serde_json::Value]) -> BTreeMap<String, u64> {
    rows.iter()
        .filter_map(|r| {
            Some((
                r["name"].as_str()?.to_owned(),
                r["deadline_misses"].as_u64()?,
            ))
        })
        .collect()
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
        if let Some(health) = contents.last_health("bench-recorder") {
            gaps += health.counter("gaps").unwrap_or(0);
        }
    }
    Ok((messages, gaps, bytes))
}

fn flight_sum(window: &Window) -> u64 {
    FLIGHT_SERVICES
        .iter()
        .map(|s| window.misses.get(*s).copied().unwrap_or(0))
        .sum()
}

pub fn run(window_s: f64, pairs: usize, config: &Path, json: Option<&Path>) -> anyhow::Result<()> {
    anyhow::ensure!(pairs >= 1, "--pairs must be at least 1");
    let auv = sibling("auv")?;
    let recorder_bin = sibling("auv-recorder")?;
    let out_dir = std::env::temp_dir().join(format!("auv-bench-recorder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    std::fs::create_dir_all(&out_dir)?;
    let domain = format!("bench-rec-{}", std::process::id());
    let stack = up(&auv, &domain, config)?;
    println!(
        "# one stack; {pairs} pairs of {window_s} s windows, without then with the recorder, 3 s settling between"
    );
    let settle = Duration::from_secs(3);
    let mut windows = Vec::new();
    let mut recorder_ticks = 0u64;
    let mut recorder_s = 0.0;
    for pair in 0..pairs {
        for with in [false, true] {
            let recorder = if with {
                let child = Command::new(&recorder_bin)
                    .args([
                        "--name",
                        "bench-recorder",
                        "--domain",
                        &domain,
                        "--cpu",
                        "0",
                        "--period-us",
                        "10000",
                        "--output-dir",
                    ])
                    .arg(out_dir.join(format!("pair-{pair}")))
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .context("cannot start auv-recorder")?;
                Some(Stopped(child, libc::SIGTERM))
            } else {
                None
            };
            crate::interrupt::sleep(settle)?;
            let before = status(&auv, &domain).context("no status")?;
            let ticks_before = recorder
                .as_ref()
                .and_then(|r| cpu_ticks(u64::from(r.0.id())));
            let t0 = Instant::now();
            crate::interrupt::sleep(Duration::from_secs_f64(window_s))?;
            let after = status(&auv, &domain).context("no status")?;
            let seconds = t0.elapsed().as_secs_f64();
            if let (Some(r), Some(t)) = (&recorder, ticks_before)
                && let Some(now) = cpu_ticks(u64::from(r.0.id()))
            {
                recorder_ticks += now.saturating_sub(t);
                recorder_s += seconds;
            }
            drop(recorder);
            let (b, a) = (misses(&before), misses(&after));
            let delta = a
                .iter()
                .map(|(name, n)| (name.clone(), n.saturating_sub(*b.get(name).unwrap_or(n))))
                .collect();
            let window = Window {
                recorder: with,
                seconds,
                misses: delta,
            };
            println!(
                "pair {pair} {:<4} flight misses {:>4}  sim {:>4}",
                if with { "on" } else { "off" },
                flight_sum(&window),
                window.misses.get("sim").copied().unwrap_or(0)
            );
            windows.push(window);
            if !with {
                continue;
            }
            crate::interrupt::sleep(settle)?;
        }
    }
    let total_s = recorder_s.max(1e-9);
    drop(stack);
    let mut totals: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    for w in &windows {
        for (name, n) in &w.misses {
            let slot = totals.entry(name.clone()).or_default();
            if w.recorder {
                slot.1 += n;
            } else {
                slot.0 += n;
            }
        }
    }
    let (mut more, mut less, mut same) = (0, 0, 0);
    for pair in windows.chunks(2) {
        if let [off, on] = pair {
            match flight_sum(on).cmp(&flight_sum(off)) {
                std::cmp::Ordering::Greater => more += 1,
                std::cmp::Ordering::Less => less += 1,
                std::cmp::Ordering::Equal => same += 1,
            }
        }
    }
    println!("{:<14} {:>14} {:>14}", "service", "misses off", "misses on");
    for (name, (off, on)) in &totals {
        println!("{name:<14} {off:>14} {on:>14}");
    }
    println!(
        "flight services: {} misses without, {} with; pairs with more / fewer / the same with the recorder: {more} / {less} / {same}",
        FLIGHT_SERVICES
            .iter()
            .map(|s| totals.get(*s).map_or(0, |t| t.0))
            .sum::<u64>(),
        FLIGHT_SERVICES
            .iter()
            .map(|s| totals.get(*s).map_or(0, |t| t.1))
            .sum::<u64>(),
    );
    let mut recorder = None;
    let (mut messages, mut gaps, mut bytes) = (0, 0, 0);
    for pair in 0..pairs {
        let dir = out_dir.join(format!("pair-{pair}"));
        if dir.is_dir() {
            let (m, g, b) = recorded(&dir)?;
            messages += m;
            gaps += g;
            bytes += b;
        }
    }
    if messages > 0 {
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        // Each recording also spans its settling pause.
        let recorded_s = total_s + pairs as f64 * settle.as_secs_f64();
        let figures = RecorderFigures {
            messages_per_s: messages as f64 / recorded_s,
            kib_per_s: bytes as f64 / 1024.0 / recorded_s,
            gaps,
            cpu_percent: 100.0 * recorder_ticks as f64 / hz / total_s,
        };
        println!(
            "recorder: {:.0} messages/s, {:.0} KiB/s to disk, {} samples missed, {:.1} % of a CPU",
            figures.messages_per_s, figures.kib_per_s, figures.gaps, figures.cpu_percent
        );
        recorder = Some(figures);
    }
    let report = Report {
        window_s,
        pairs,
        windows,
        totals,
        flight_pairs_more_less_same: (more, less, same),
        recorder,
        load: crate::report::machine_load(),
    };
    println!("# {}", report.load);
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("# report written to {}", path.display());
    }
    let _ = std::fs::remove_dir_all(&out_dir);
    Ok(())
}
