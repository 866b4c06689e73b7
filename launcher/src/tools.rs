//! `auv status`, `auv echo` and `auv topics`: tools that read a running stack's bus.

use auv_runtime::{Bus, Domain, monotonic_ns};
use ipc_types::topics::{self, STACK_STATUS, TopicVisitor};
use ipc_types::{Message, ServiceRow, StackStatus, Topic};
use serde::Serialize;
use std::io::Write;

const MS: u64 = 1_000_000;

/// One row of `auv status --json`: exactly these fields.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusRow {
    pub name: String,
    pub pid: u32,
    /// starting, ready, degraded, restarting, failed, stopped
    pub state: ipc_types::SupervisedState,
    pub restarts: u32,
    /// "granted" or "degraded"
    pub rt: &'static str,
    pub rate_hz: f32,
    pub wake_p99_us: f32,
    pub wake_max_us: f32,
    pub exec_p99_us: f32,
    pub deadline_misses: u64,
    /// The service's note: why it is degraded or failed, or a standing warning ("" if none).
    pub note: String,
}

impl From<&ServiceRow> for StatusRow {
    fn from(row: &ServiceRow) -> Self {
        Self {
            name: row.name.as_str().to_owned(),
            pid: row.pid,
            state: row.state,
            restarts: row.restarts,
            rt: if row.rt_granted {
                "granted"
            } else {
                "degraded"
            },
            rate_hz: round1(row.rate_hz),
            wake_p99_us: round1(row.wake_p99_us),
            wake_max_us: round1(row.wake_max_us),
            exec_p99_us: round1(row.exec_p99_us),
            deadline_misses: row.deadline_misses,
            note: row.note.as_str().to_owned(),
        }
    }
}

fn round1(value: f32) -> f32 {
    (value * 10.0).round() / 10.0
}

/// Reads the launcher's latest `launcher/status` in `domain`, waiting up to `timeout_ns`.
pub fn read_status(domain: &Domain, timeout_ns: u64) -> anyhow::Result<StackStatus> {
    let bus = Bus::open(domain, "auv-status")?;
    let subscriber = bus.subscriber(STACK_STATUS)?;
    subscriber.wait_for(timeout_ns)?.ok_or_else(|| {
        anyhow::anyhow!(
            "no launcher is running in domain `{domain}` (no launcher/status within {} ms)",
            timeout_ns / MS
        )
    })
}

/// Prints the status table (or JSON) of the stack in `domain`.
pub fn status(domain: &Domain, json: bool, out: &mut impl Write) -> anyhow::Result<()> {
    let status = read_status(domain, 2000 * MS)?;
    let rows: Vec<StatusRow> = status.services().iter().map(StatusRow::from).collect();
    if json {
        serde_json::to_writer_pretty(&mut *out, &rows)?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(
        out,
        "{:<16} {:>8} {:<11} {:>8} {:<9} {:>8} {:>10} {:>10} {:>10} {:>8}  NOTE",
        "SERVICE",
        "PID",
        "STATE",
        "RESTARTS",
        "RT",
        "RATE Hz",
        "WAKE p99",
        "WAKE max",
        "EXEC p99",
        "MISSES",
    )?;
    for row in &rows {
        let state = serde_json::to_value(row.state)?;
        writeln!(
            out,
            "{:<16} {:>8} {:<11} {:>8} {:<9} {:>8.1} {:>8.1}µs {:>8.1}µs {:>8.1}µs {:>8}  {}",
            row.name,
            row.pid,
            state.as_str().unwrap_or("?"),
            row.restarts,
            row.rt,
            row.rate_hz,
            row.wake_p99_us,
            row.wake_max_us,
            row.exec_p99_us,
            row.deadline_misses,
            row.note
        )?;
    }
    if status.abort_latched {
        writeln!(out, "ABORT LATCHED")?;
    }
    Ok(())
}

struct Echo<'a, W: Write> {
    bus: &'a Bus,
    count: Option<u64>,
    out: &'a mut W,
    timeout_ns: Option<u64>,
}

impl<W: Write> TopicVisitor for Echo<'_, W> {
    type Output = anyhow::Result<u64>;

    fn visit<T: Message>(self, topic: Topic<T>) -> anyhow::Result<u64> {
        let subscriber = self.bus.subscriber(topic)?;
        let shutdown = auv_runtime::shutdown::Shutdown::install()?;
        let started = monotonic_ns();
        let mut printed = 0u64;
        while !shutdown.requested() && self.count.is_none_or(|c| printed < c) {
            if self
                .timeout_ns
                .is_some_and(|t| monotonic_ns() - started > t)
            {
                break;
            }
            match subscriber.receive()? {
                Some(sample) => {
                    let message: &T = &sample;
                    serde_json::to_writer(&mut *self.out, message)?;
                    writeln!(self.out)?;
                    self.out.flush()?;
                    printed += 1;
                }
                None => {
                    // Ctrl-C cuts the wait short.
                    subscriber.wait(100 * MS)?;
                }
            }
        }
        Ok(printed)
    }
}

/// Prints samples of `topic` as JSON lines until `count` were printed, `timeout_ns` passed, or
/// Ctrl-C. Returns how many were printed.
pub fn echo(
    domain: &Domain,
    topic: &str,
    count: Option<u64>,
    timeout_ns: Option<u64>,
    out: &mut impl Write,
) -> anyhow::Result<u64> {
    let bus = Bus::open(domain, "auv-echo")?;
    topics::visit(
        topic,
        Echo {
            bus: &bus,
            count,
            out,
            timeout_ns,
        },
    )
    .unwrap_or_else(|| {
        let known: Vec<&str> = topics::ALL.iter().map(|t| t.name).collect();
        Err(anyhow::anyhow!(
            "no topic `{topic}`; the topics are: {}",
            known.join(", ")
        ))
    })
}

/// Prints the topic table.
pub fn list_topics(out: &mut impl Write) -> anyhow::Result<()> {
    writeln!(
        out,
        "{:<18} {:<18} {:>6} {:>7} {:>8} {:>10}",
        "TOPIC", "PAYLOAD", "BYTES", "BUFFER", "HISTORY", "MAX AGE"
    )?;
    for t in topics::ALL {
        let age = if t.qos.max_age_ns == u64::MAX {
            "-".to_owned()
        } else {
            format!("{} ms", t.qos.max_age_ns / MS)
        };
        writeln!(
            out,
            "{:<18} {:<18} {:>6} {:>7} {:>8} {:>10}",
            t.name, t.payload, t.size, t.qos.subscriber_buffer, t.qos.history, age
        )?;
    }
    Ok(())
}

/// A mode change for `auv command mode`.
#[derive(Debug, Clone, Copy)]
pub struct ModeCommand {
    pub mode: ipc_types::ControlMode,
    pub heading_rad: f64,
    pub depth_m: f64,
    pub speed_mps: f64,
}

/// Sends one command on the `command` topic of `domain` (repeated for half a second so a
/// subscriber that is just connecting gets it; control acts on the latest).
pub fn send_command(domain: &Domain, command: ipc_types::Command) -> anyhow::Result<()> {
    let bus = Bus::open(domain, "auv-command")?;
    let mut publisher = bus.publisher(ipc_types::topics::COMMAND)?;
    let end = monotonic_ns() + 500 * MS;
    while monotonic_ns() < end {
        publisher.publish(&command)?;
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    Ok(())
}
