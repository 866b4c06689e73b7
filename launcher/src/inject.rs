//! `auv inject`: faults injected into a running stack, each recorded on `fault/injected`.
//!
//! - Process faults reach a service through its pid in `launcher/status`: `kill` (SIGKILL),
//!   `stop` (SIGSTOP, SIGCONT after `--for`), `slow` (a busy thread of this process on the
//!   target's CPU for `--for`, at `--priority`); `crash-loop` is carried out by the launcher,
//!   which kills the service and fails its every start until `clear`.
//! - Sensor faults go to the simulator's device knobs on `sim/fault`, and the tool waits for the
//!   simulator's record of them, so an injection into a stack without a simulator is an error
//!   rather than a silent no-op.

use crate::tools::read_status;
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Domain, monotonic_ns};
use ipc_types::topics::{FAULT_INJECTED, SIM_FAULT};
use ipc_types::{FaultInjection, FaultKind, Header, Name32, SimDevice, SimFault, source};
use std::time::Duration;

const MS: u64 = 1_000_000;
/// How long the simulator has to confirm a device fault.
const SIM_CONFIRM_TIMEOUT_NS: u64 = 3000 * MS;

/// What to inject.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    pub kind: FaultKind,
    /// A service name, or a simulated device for the sensor faults; `clear` takes either.
    pub target: String,
    /// How long it lasts (s); 0: until cleared. `stop` and `slow` need one.
    pub duration_s: f64,
    /// `corrupt`: byte-flip probability; `glitch`: jump (m); `slow`: busy fraction (0, 1].
    pub value: f64,
    /// `slow`: SCHED_FIFO priority of the competing thread (0: normal scheduling).
    pub priority: i32,
}

/// What an injection did: the record it published and, for the timed faults, when they ended.
#[derive(Debug, Clone, Copy)]
pub struct Injected {
    pub record: FaultInjection,
    /// `stop`/`slow`: when the fault ended (SIGCONT sent, load stopped).
    pub ended_ns: Option<u64>,
}

impl Injection {
    fn check(&self) -> anyhow::Result<()> {
        let kind = self.kind.name();
        if !self.duration_s.is_finite() || self.duration_s < 0.0 {
            anyhow::bail!("{kind}: --for must be a duration of 0 s or more");
        }
        match self.kind {
            FaultKind::Stop | FaultKind::Slow if self.duration_s <= 0.0 => {
                anyhow::bail!("{kind} needs --for DURATION (a hang or a load must end)")
            }
            FaultKind::Slow if !(self.value > 0.0 && self.value <= 1.0) => {
                anyhow::bail!(
                    "slow: --load must be a busy fraction in (0, 1], not {}",
                    self.value
                )
            }
            FaultKind::Slow if !(0..=99).contains(&self.priority) => {
                anyhow::bail!(
                    "slow: --priority must be 0 (normal) or a SCHED_FIFO priority 1-99, not {}",
                    self.priority
                )
            }
            FaultKind::Corrupt if !(self.value > 0.0 && self.value <= 1.0) => {
                anyhow::bail!(
                    "corrupt: --rate must be a probability in (0, 1], not {}",
                    self.value
                )
            }
            FaultKind::Glitch if !(self.value.is_finite() && self.value != 0.0) => {
                anyhow::bail!("glitch: --metres must be a non-zero distance")
            }
            FaultKind::Leak if !(self.value.is_finite() && self.value > 0.0) => {
                anyhow::bail!(
                    "leak: --ml-per-s must be a positive rate, not {}",
                    self.value
                )
            }
            FaultKind::Battery if !(0.0..=1.0).contains(&self.value) => {
                anyhow::bail!(
                    "battery: --level must be a fraction in [0, 1], not {}",
                    self.value
                )
            }
            FaultKind::Overheat if !(self.value.is_finite() && self.value > 0.0) => {
                anyhow::bail!(
                    "overheat: --by must be a positive rise (°C), not {}",
                    self.value
                )
            }
            _ => Ok(()),
        }
    }
}

/// Parses a duration: `2s`, `500ms`, `1.5` (seconds), `2m`.
pub fn parse_duration_s(text: &str) -> Result<f64, String> {
    let text = text.trim();
    let (number, scale) = if let Some(n) = text.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = text.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = text.strip_suffix('m') {
        (n, 60.0)
    } else {
        (text, 1.0)
    };
    match number.trim().parse::<f64>() {
        Ok(value) if value.is_finite() && value >= 0.0 => Ok(value * scale),
        _ => Err(format!(
            "`{text}` is not a duration (say 2s, 500ms, 1.5 or 2m)"
        )),
    }
}

/// Carries out `injection` in `domain`: applies it, records it on `fault/injected`, and for
/// `stop` and `slow` stays until the fault has run its time (Ctrl-C ends it early).
pub fn inject(domain: &Domain, injection: &Injection) -> anyhow::Result<Injected> {
    injection.check()?;
    let shutdown = Shutdown::install()?;
    let bus = Bus::open(domain, &format!("auv-inject-{}", std::process::id()))?;
    let mut records = bus.publisher(FAULT_INJECTED)?;
    let target = injection.target.as_str();
    let mut record = FaultInjection {
        header: Header::stamped(monotonic_ns(), source::TOOL),
        kind: injection.kind,
        target_pid: 0,
        target: Name32::new(target),
        duration_s: injection.duration_s,
        value: injection.value,
        priority: injection.priority,
        injector_pid: std::process::id(),
    };

    let device = SimDevice::from_name(target);
    let sensor_fault = injection.kind.sim_kind().is_some()
        || (injection.kind == FaultKind::Clear && device.is_some());
    if sensor_fault {
        let device = device.ok_or_else(|| {
            let names: Vec<&str> = SimDevice::ALL.iter().map(|d| d.name()).collect();
            anyhow::anyhow!(
                "{} is a fault of a simulated device; `{target}` is none of: {}",
                injection.kind.name(),
                names.join(", ")
            )
        })?;
        let sim_kind = injection.kind.sim_kind().unwrap_or_default();
        if !sim_kind.applies_to(device) {
            let devices: Vec<&str> = SimDevice::ALL
                .iter()
                .filter(|d| sim_kind.applies_to(**d))
                .map(|d| d.name())
                .collect();
            anyhow::bail!(
                "{} means nothing for the {}; it applies to: {}",
                injection.kind.name(),
                device.name(),
                devices.join(", ")
            );
        }
        let fault = SimFault {
            header: Header::stamped(monotonic_ns(), source::TOOL),
            device,
            kind: injection.kind.sim_kind().unwrap_or_default(),
            duration_s: injection.duration_s,
            value: injection.value,
        };
        confirm_with_simulator(&bus, &fault)?;
        record.header.stamp_ns = monotonic_ns();
        records.publish(&record)?;
        linger();
        return Ok(Injected {
            record,
            ended_ns: None,
        });
    }

    // A process fault: find the service in the launcher's table.
    let status = read_status(domain, 2000 * MS)?;
    let row = status
        .services()
        .iter()
        .find(|r| r.name.as_str() == target)
        .ok_or_else(|| {
            let names: Vec<&str> = status.services().iter().map(|r| r.name.as_str()).collect();
            anyhow::anyhow!(
                "no service `{target}` in domain `{domain}`; its services are: {} (and the \
                 simulated devices take the sensor faults)",
                names.join(", ")
            )
        })?;
    let pid = row.pid;
    record.target_pid = pid;
    let needs_process = matches!(
        injection.kind,
        FaultKind::Kill | FaultKind::Stop | FaultKind::Slow
    );
    if needs_process && pid == 0 {
        anyhow::bail!(
            "service `{target}` has no running process now (state {:?})",
            row.state
        );
    }
    let mut ended_ns = None;
    match injection.kind {
        // Stamped just before the signal: the injection's time, from which detection counts.
        FaultKind::Kill => {
            record.header.stamp_ns = monotonic_ns();
            signal(pid, libc::SIGKILL)?;
            records.publish(&record)?;
        }
        FaultKind::Stop => {
            record.header.stamp_ns = monotonic_ns();
            signal(pid, libc::SIGSTOP)?;
            records.publish(&record)?;
            sleep_unless_stopped(&shutdown, injection.duration_s);
            // The launcher may have killed the hung process meanwhile: then there is no one
            // to continue, which is the point.
            let _ = signal(pid, libc::SIGCONT);
            ended_ns = Some(monotonic_ns());
        }
        FaultKind::Slow => {
            let cpu = cpu_of(pid)?;
            record.header.stamp_ns = monotonic_ns();
            records.publish(&record)?;
            busy_on(cpu, injection, &shutdown)?;
            ended_ns = Some(monotonic_ns());
        }
        FaultKind::CrashLoop | FaultKind::Clear => {
            // The launcher carries these out when it takes the record.
            record.header.stamp_ns = monotonic_ns();
            records.publish(&record)?;
        }
        other => unreachable!("{other:?} is a device fault, handled above"),
    }
    linger();
    Ok(Injected { record, ended_ns })
}

/// Publishes `fault` on `sim/fault` and waits for the simulator's record of it.
fn confirm_with_simulator(bus: &Bus, fault: &SimFault) -> anyhow::Result<()> {
    let answers = bus.subscriber(SIM_FAULT)?;
    let mut requests = bus.publisher(SIM_FAULT)?;
    let start = monotonic_ns();
    let mut next_send = start;
    loop {
        let now = monotonic_ns();
        if now >= next_send {
            // Sent again every 500 ms until confirmed: the simulator applies each copy, which
            // for a lasting fault is the same state.
            requests.publish(fault)?;
            next_send = now + 500 * MS;
        }
        while let Some(sample) = answers.receive()? {
            let answer: &SimFault = &sample;
            if answer.header.source == source::SIMULATOR
                && answer.device == fault.device
                && answer.kind == fault.kind
            {
                return Ok(());
            }
        }
        if now - start > SIM_CONFIRM_TIMEOUT_NS {
            anyhow::bail!(
                "no simulator took the fault within {} ms: device faults need the simulated \
                 vehicle (`auv-sim`) running in this domain",
                SIM_CONFIRM_TIMEOUT_NS / MS
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Lets subscribers that are connecting take the record before the publisher goes.
fn linger() {
    std::thread::sleep(Duration::from_millis(200));
}

fn signal(pid: u32, signal: i32) -> anyhow::Result<()> {
    // SAFETY: kill(2) with a pid from the launcher's table; no memory is touched.
    let rc = unsafe { libc::kill(pid as libc::pid_t, signal) };
    if rc != 0 {
        anyhow::bail!(
            "cannot signal pid {pid}: {}",
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}

fn sleep_unless_stopped(shutdown: &Shutdown, duration_s: f64) {
    let end = monotonic_ns() + (duration_s * 1e9) as u64;
    while !shutdown.requested() {
        let now = monotonic_ns();
        if now >= end {
            break;
        }
        std::thread::sleep(Duration::from_nanos((end - now).min(20 * MS)));
    }
}

/// The CPU the target runs on: its only CPU when pinned, else the one it last ran on.
fn cpu_of(pid: u32) -> anyhow::Result<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid output buffer for sched_getaffinity.
    let pinned = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        let rc = libc::sched_getaffinity(
            pid as libc::pid_t,
            core::mem::size_of::<libc::cpu_set_t>(),
            &mut set,
        );
        (rc == 0 && libc::CPU_COUNT(&set) == 1)
            .then(|| (0..libc::CPU_SETSIZE as usize).find(|&c| libc::CPU_ISSET(c, &set)))
            .flatten()
    };
    if let Some(cpu) = pinned {
        return Ok(cpu);
    }
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map_err(|e| anyhow::anyhow!("cannot read /proc/{pid}/stat: {e}"))?;
    // Field 39 (processor), counted after the command name's closing parenthesis.
    stat.rsplit_once(')')
        .and_then(|(_, rest)| rest.split_whitespace().nth(36))
        .and_then(|f| f.parse().ok())
        .ok_or_else(|| anyhow::anyhow!("cannot find the CPU of pid {pid} in /proc/{pid}/stat"))
}

/// Busies `cpu` for the injection's time: `value` of every 10 ms window spinning, the rest
/// asleep, at the injection's priority.
fn busy_on(cpu: usize, injection: &Injection, shutdown: &Shutdown) -> anyhow::Result<()> {
    let priority = injection.priority;
    let busy_fraction = injection.value;
    let duration_ns = (injection.duration_s * 1e9) as u64;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let worker_stop = stop.clone();
    let worker = std::thread::Builder::new()
        .name(format!("auv-inject-slow-cpu{cpu}"))
        .spawn(move || {
            let status = auv_runtime::rt::apply(&auv_runtime::rt::RtRequest {
                fifo_priority: (priority > 0).then_some(priority as u8),
                cpu: Some(cpu),
                mlockall: false,
            });
            let window_ns = 10 * MS;
            let busy_ns = (window_ns as f64 * busy_fraction) as u64;
            let end = monotonic_ns() + duration_ns;
            while !worker_stop.load(std::sync::atomic::Ordering::Relaxed) {
                let window_start = monotonic_ns();
                if window_start >= end {
                    break;
                }
                while monotonic_ns() - window_start < busy_ns {
                    std::hint::spin_loop();
                }
                let rest = window_ns - busy_ns;
                if rest > 0 {
                    std::thread::sleep(Duration::from_nanos(rest));
                }
            }
            status
        })?;
    sleep_unless_stopped(shutdown, injection.duration_s);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let status = worker
        .join()
        .map_err(|_| anyhow::anyhow!("the load thread panicked"))?;
    if status.degraded() {
        tracing::warn!(%status, "the competing load ran without all it asked for");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_their_units() {
        assert_eq!(parse_duration_s("2s"), Ok(2.0));
        assert_eq!(parse_duration_s("500ms"), Ok(0.5));
        assert_eq!(parse_duration_s("1.5"), Ok(1.5));
        assert_eq!(parse_duration_s("2m"), Ok(120.0));
        assert!(parse_duration_s("-1s").is_err());
        assert!(parse_duration_s("soon").is_err());
    }

    #[test]
    fn injections_that_cannot_end_or_have_no_sense_are_refused() {
        let base = Injection {
            kind: FaultKind::Stop,
            target: "estimator".into(),
            duration_s: 0.0,
            value: 0.0,
            priority: 0,
        };
        assert!(base.check().unwrap_err().to_string().contains("--for"));
        let slow = Injection {
            kind: FaultKind::Slow,
            duration_s: 1.0,
            value: 1.5,
            ..base.clone()
        };
        assert!(slow.check().unwrap_err().to_string().contains("--load"));
        let corrupt = Injection {
            kind: FaultKind::Corrupt,
            value: 0.0,
            ..base.clone()
        };
        assert!(corrupt.check().unwrap_err().to_string().contains("--rate"));
        let kill = Injection {
            kind: FaultKind::Kill,
            ..base
        };
        assert!(kill.check().is_ok());
    }

    #[test]
    fn the_cpu_of_this_process_is_found() {
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert!(cpu_of(std::process::id()).unwrap() < cpus);
    }
}
