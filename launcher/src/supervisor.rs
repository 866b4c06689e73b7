//! `auv up`: start a stack in dependency order, keep it alive, stop it cleanly.
//!
//! One loop, woken at once by a child's exit (its pidfd), a health report, or a shutdown
//! request, and at least every 20 ms:
//! - start every service whose dependencies have been ready (and whose backoff has passed);
//! - take the health reports; a service is `ready` when it says so;
//! - reap exits; a hang (health older than `heartbeat_timeout_ms`, or no `ready` within
//!   `ready_timeout_ms`) is killed with SIGKILL; either way the restart policy, the backoff and
//!   the intensity limit decide what follows, after the dead process's shared memory is cleaned;
//! - never wait on a child: a killed process is reaped with `WNOHANG` on a later turn (one
//!   that SIGKILL cannot end at once, in uninterruptible sleep, may take seconds), and until
//!   it is reaped its replacement is not started, whatever the backoff says: two instances of
//!   one service at once could both drive the actuators. Its status row says so meanwhile;
//! - a critical service that fails for good latches `command/abort`;
//! - publish `launcher/status` at 5 Hz for `auv status`, and at once when a service's state
//!   changes (so a watcher sees an exit within one supervision turn);
//! - act on `fault/injected`: a `crash-loop` injection kills the service and starts it with
//!   `AUV_INJECT_FAIL_AT_START` set until a `clear` of it arrives.
//!
//! On SIGTERM/SIGINT the services are stopped in reverse dependency order (SIGTERM, then SIGKILL
//! after `stop_grace_ms`), and the domain's shared memory is checked to be gone.

use crate::config::StackConfig;
use crate::process::{ChildProcess, resolve_binary};
use crate::restart::{Decision, RestartTracker};
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Domain, Publisher, Subscriber, monotonic_ns};
use ipc_types::topics::{ABORT, FAULT_INJECTED, HEALTH, STACK_STATUS};
use ipc_types::{
    Abort, FaultInjection, FaultKind, Header, Health, Name32, ServiceRow, ServiceState,
    StackStatus, SupervisedState, Text96, source,
};
use std::path::PathBuf;
use tracing::{error, info, warn};

const MS: u64 = 1_000_000;
const TICK_NS: u64 = 20 * MS;
const STATUS_PERIOD_NS: u64 = 200 * MS;

/// The node name of the launcher; one per domain.
pub const LAUNCHER_NODE: &str = "auv-launcher";

/// The pid of the launcher running in `domain` (its bus node is alive), if any: `auv up`
/// refuses a second one, `auv replay` refuses to play into a live stack.
pub fn running_launcher(domain: &Domain) -> Option<u32> {
    domain
        .live_nodes()
        .into_iter()
        .find(|(_, name)| name == LAUNCHER_NODE)
        .map(|(pid, _)| pid)
}

/// Options of one `auv up`.
#[derive(Debug, Clone, Default)]
pub struct UpOptions {
    /// Stop by itself after this long (ns); `None`: until SIGTERM/SIGINT.
    pub run_for_ns: Option<u64>,
}

/// How a run of the stack ended.
#[derive(Debug, Clone)]
pub struct UpSummary {
    pub abort_latched: bool,
    pub failed: Vec<String>,
    /// Files of the domain still in shared memory after the stop (should be empty).
    pub leftover_files: Vec<PathBuf>,
}

struct Supervised {
    name: String,
    config: crate::config::ServiceConfig,
    program: PathBuf,
    argv: Vec<String>,
    dependencies: Vec<usize>,
    child: Option<ChildProcess>,
    state: SupervisedState,
    tracker: RestartTracker,
    started_ns: u64,
    last_health_ns: u64,
    health: Option<Health>,
    ever_ready: bool,
    ready_this_run: bool,
    next_start_ns: Option<u64>,
    /// When its process last ended (or was killed as hung); 0: never.
    last_end_ns: u64,
    /// Under `auv inject crash-loop`: every start fails until cleared.
    crash_loop: bool,
    /// Its last process, killed and not yet reaped: the next start waits for it.
    dying: Option<Dying>,
    /// Why its last process said it failed (its last health before it ended), shown until a
    /// later run of it reports ready.
    failure_note: Option<Text96>,
}

/// A process killed (SIGKILL sent) that has not been reaped yet.
struct Dying {
    child: ChildProcess,
    killed_ns: u64,
    /// Shown in the status row while it lasts (made once, at the kill).
    note: Text96,
    /// The "not reaped after 1 s" warning was logged.
    warned: bool,
}

/// How long a killed process may stay unreaped before the launcher warns (ns).
const UNREAPED_WARN_NS: u64 = 1000 * MS;

impl Supervised {
    fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, ChildProcess::pid)
    }

    fn row(&self) -> ServiceRow {
        let figures = self.health.map(|h| h.figures).unwrap_or_default();
        ServiceRow {
            name: Name32::new(&self.name),
            pid: self.pid(),
            state: self.state,
            restarts: self.tracker.total_restarts(),
            rt_granted: self.health.is_some_and(|h| !h.rt.degraded()),
            reserved: [0; 3],
            rate_hz: figures.rate_hz,
            wake_p99_us: figures.wake_p99_us,
            wake_max_us: figures.wake_max_us,
            exec_p99_us: figures.exec_p99_us,
            deadline_misses: figures.deadline_misses,
            last_health_ns: self.last_health_ns,
            last_end_ns: self.last_end_ns,
            note: match (&self.dying, self.health) {
                (Some(dying), _) => dying.note,
                (None, Some(h)) if !h.note.is_empty() => h.note,
                _ => self.failure_note.unwrap_or_default(),
            },
        }
    }
}

/// A stack under supervision.
pub struct Supervisor {
    config: StackConfig,
    domain: Domain,
    services: Vec<Supervised>,
    health: Subscriber<Health>,
    faults: Subscriber<FaultInjection>,
    status: Publisher<StackStatus>,
    abort: Publisher<Abort>,
    abort_latched: bool,
    shutdown: Shutdown,
    next_status_ns: u64,
    /// A service's state changed since the last `launcher/status`.
    status_changed: bool,
    announced: bool,
    /// `[stack] cpu_wake_latency_us`, held until the launcher ends.
    _wake_latency: Option<auv_runtime::rt::CpuWakeLatency>,
    // Declared last: dropped after the ports.
    _bus: Bus,
}

impl Supervisor {
    /// Prepares `config` in `domain`: resolves every binary, cleans what dead processes of the
    /// domain left behind, and opens the launcher's ports. Starts nothing yet.
    /// Starts `config`'s services. Those that write into a run folder run only when
    /// [`StackConfig::with_run_dir`] gave them one.
    pub fn new(mut config: StackConfig, domain: Domain) -> anyhow::Result<Self> {
        for name in config.with_run_dir(None) {
            info!(service = %name, "not started: it writes into a run folder and there is none (auv up --run-dir)");
        }
        let shutdown = Shutdown::install()?;
        if let Some(priority) = config.settings.priority {
            set_own_priority(priority);
        }
        let wake_latency = config.settings.cpu_wake_latency_us.and_then(|limit_us| {
            match auv_runtime::rt::CpuWakeLatency::hold(limit_us) {
                Ok(held) => {
                    info!(
                        limit_us,
                        "holding the CPUs' wake-up latency to {limit_us} µs while the stack runs ({})",
                        auv_runtime::rt::CPU_WAKE_LATENCY_DEVICE
                    );
                    Some(held)
                }
                Err(error) => {
                    warn!(
                        limit_us,
                        %error,
                        "cannot hold the CPUs' wake-up latency to {limit_us} µs (needs root): every hop of the chain may wait for a CPU to leave a deep idle state"
                    );
                    None
                }
            }
        });
        if let Some(pid) = running_launcher(&domain) {
            anyhow::bail!(
                "domain `{domain}` already has a running launcher (pid {pid}); stop it first or use another --domain"
            );
        }
        match domain.remove_dead_nodes() {
            Ok(0) => {}
            Ok(n) => info!(
                count = n,
                "cleaned dead iceoryx2 nodes left by earlier crashes"
            ),
            Err(e) => warn!(error = %e, "could not clean every dead node"),
        }
        let mut services = Vec::with_capacity(config.services.len());
        for (name, service) in &config.services {
            let program = resolve_binary(&service.binary).map_err(|e| {
                anyhow::anyhow!(
                    "{}: service `{name}`, field `binary`: {e}",
                    config.file.display()
                )
            })?;
            let dependencies = service
                .depends_on
                .iter()
                .filter_map(|d| config.services.iter().position(|(n, _)| n == d))
                .collect();
            services.push(Supervised {
                name: name.clone(),
                argv: child_argv(name, service, &domain),
                config: service.clone(),
                program,
                dependencies,
                child: None,
                state: SupervisedState::Starting,
                tracker: RestartTracker::new(&config.settings),
                started_ns: 0,
                last_health_ns: 0,
                health: None,
                ever_ready: false,
                ready_this_run: false,
                next_start_ns: Some(0),
                last_end_ns: 0,
                crash_loop: false,
                dying: None,
                failure_note: None,
            });
        }
        let bus = Bus::open(&domain, LAUNCHER_NODE)?;
        // Polled every turn (a turn lasts at most TICK_NS): the futex event cannot be
        // waited on together with the children's exit descriptors.
        let health = bus.polling_subscriber(HEALTH)?;
        let faults = bus.polling_subscriber(FAULT_INJECTED)?;
        let status = bus.publisher(STACK_STATUS)?;
        let abort = bus.publisher(ABORT)?;
        Ok(Self {
            config,
            domain,
            services,
            health,
            faults,
            status,
            abort,
            abort_latched: false,
            shutdown,
            next_status_ns: 0,
            status_changed: false,
            announced: false,
            _wake_latency: wake_latency,
            _bus: bus,
        })
    }

    /// Runs the stack until SIGTERM/SIGINT (or `run_for_ns`), then stops it.
    pub fn run(mut self, options: &UpOptions) -> anyhow::Result<UpSummary> {
        let started = monotonic_ns();
        loop {
            if self.shutdown.requested() {
                info!("stop requested");
                break;
            }
            if options
                .run_for_ns
                .is_some_and(|d| monotonic_ns() - started >= d)
            {
                info!("run time over");
                break;
            }
            self.poll()?;
        }
        Ok(self.stop())
    }

    fn announce(&self) {
        info!(
            domain = %self.domain,
            services = self.services.len(),
            config = %self.config.file.display(),
            "starting the stack"
        );
    }

    /// One turn of supervision: start what is due, wait up to one tick for an exit or a stop
    /// request, then take the health reports and injections that arrived meanwhile, reap exits,
    /// catch hangs and publish the status when due. `auv up` and `auv run` call it in a loop.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        if !self.announced {
            self.announced = true;
            self.announce();
        }
        let now = monotonic_ns();
        self.start_due(now);
        self.wait(TICK_NS)?;
        let now = monotonic_ns();
        self.take_health(now);
        self.take_faults(now);
        self.reap_killed(now);
        self.reap_exits(now);
        self.catch_hangs(now);
        if self.abort_latched
            && let Err(e) = self.abort.update_connections()
        {
            warn!(error = %e, "cannot hand the latched abort to new subscribers");
        }
        if now >= self.next_status_ns || self.status_changed {
            self.status_changed = false;
            self.publish_status(now);
            self.next_status_ns = now + STATUS_PERIOD_NS;
        }
        Ok(())
    }

    /// True once SIGTERM or SIGINT arrived.
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown.requested()
    }

    /// True when every service has reported ready (or degraded) in its current run.
    pub fn all_ready(&self) -> bool {
        self.services.iter().all(|s| s.ready_this_run)
    }

    /// The services that are `failed`.
    pub fn failed(&self) -> Vec<String> {
        self.services
            .iter()
            .filter(|s| s.state == SupervisedState::Failed)
            .map(|s| s.name.clone())
            .collect()
    }

    pub fn abort_latched(&self) -> bool {
        self.abort_latched
    }

    /// The status rows, as `launcher/status` carries them.
    pub fn rows(&self) -> Vec<ServiceRow> {
        self.services.iter().map(Supervised::row).collect()
    }

    /// The launcher's bus node, for a caller that needs ports of its own (`auv run`).
    pub fn bus(&self) -> &Bus {
        &self._bus
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Stops the stack in reverse dependency order and checks that nothing is left.
    pub fn stop(mut self) -> UpSummary {
        self.stop_all();
        self.finish()
    }

    /// Test seam: the current process of `service` is not reaped before `until_ns`, as if a
    /// SIGKILL found it in uninterruptible sleep; returns its pid (0: none running).
    #[cfg(test)]
    fn hold_reap(&mut self, service: &str, until_ns: u64) -> u32 {
        self.services
            .iter_mut()
            .find(|s| s.name == service)
            .and_then(|s| s.child.as_mut())
            .map_or(0, |child| {
                child.hold_reap_until(until_ns);
                child.pid()
            })
    }

    fn start_due(&mut self, now: u64) {
        for index in 0..self.services.len() {
            let due = {
                let s = &self.services[index];
                s.child.is_none()
                    && s.dying.is_none()
                    && s.next_start_ns.is_some_and(|t| now >= t)
                    && s.dependencies.iter().all(|&d| self.services[d].ever_ready)
            };
            if due {
                self.spawn(index, now);
            }
        }
    }

    fn spawn(&mut self, index: usize, now: u64) {
        let service = &mut self.services[index];
        let env: &[(&str, &str)] = if service.crash_loop {
            &[(auv_runtime::INJECT_FAIL_AT_START, "1")]
        } else {
            &[]
        };
        match ChildProcess::spawn(&service.program, &service.argv, env) {
            Ok(child) => {
                info!(service = %service.name, pid = child.pid(), "started");
                service.child = Some(child);
                service.state = SupervisedState::Starting;
                self.status_changed = true;
                service.started_ns = now;
                service.last_health_ns = 0;
                service.health = None;
                service.ready_this_run = false;
                service.next_start_ns = None;
            }
            Err(e) => {
                let reason = format!("cannot start {}: {e}", service.program.display());
                service.started_ns = now;
                self.on_end(index, now, true, &reason);
            }
        }
    }

    fn wait(&self, timeout_ns: u64) -> anyhow::Result<()> {
        let mut fds: Vec<libc::pollfd> = self
            .services
            .iter()
            .filter_map(|s| s.child.as_ref().and_then(ChildProcess::exit_fd))
            .chain([self.shutdown.wake_fd()])
            .map(|fd| libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        // SAFETY: `fds` is a valid array of initialised pollfds.
        let rc = unsafe {
            libc::poll(
                fds.as_mut_ptr(),
                fds.len() as libc::nfds_t,
                (timeout_ns / MS) as libc::c_int,
            )
        };
        if rc < 0 {
            let err = std::io::Error::last_os_error();
            if err.kind() != std::io::ErrorKind::Interrupted {
                return Err(err.into());
            }
        }
        Ok(())
    }

    /// Logs every injection, and carries out the two the launcher owns: `crash-loop` (kill
    /// the service now, and fail every start until cleared) and `clear`.
    fn take_faults(&mut self, now: u64) {
        loop {
            let fault = match self.faults.receive() {
                Ok(Some(sample)) => *sample,
                Ok(None) => break,
                Err(e) => {
                    warn!(error = %e, "cannot read fault/injected");
                    break;
                }
            };
            let target = fault.target.as_str();
            warn!(
                fault = fault.kind.name(),
                target,
                pid = fault.target_pid,
                duration_s = fault.duration_s,
                value = fault.value,
                injector = fault.injector_pid,
                "fault injected"
            );
            let Some(index) = self.services.iter().position(|s| s.name == target) else {
                continue;
            };
            match fault.kind {
                FaultKind::CrashLoop => {
                    let service = &mut self.services[index];
                    service.crash_loop = true;
                    if service.child.is_some() {
                        self.kill(index, now, "injected crash-loop");
                    }
                }
                FaultKind::Clear => {
                    let service = &mut self.services[index];
                    if service.crash_loop {
                        info!(service = %service.name, "crash-loop cleared");
                    }
                    service.crash_loop = false;
                }
                _ => {}
            }
        }
    }

    fn take_health(&mut self, now: u64) {
        loop {
            let health = match self.health.receive() {
                Ok(Some(sample)) => *sample,
                Ok(None) => break,
                Err(e) => {
                    warn!(error = %e, "cannot read health");
                    break;
                }
            };
            let Some(service) = self
                .services
                .iter_mut()
                .find(|s| s.name == health.service.as_str())
            else {
                continue;
            };
            // A late report of an earlier run must not count for the new one.
            if service.child.is_none() || service.pid() != health.pid {
                continue;
            }
            service.last_health_ns = now;
            service.health = Some(health);
            let new_state = match health.state {
                ServiceState::Ready => SupervisedState::Ready,
                ServiceState::Degraded => SupervisedState::Degraded,
                ServiceState::Starting => SupervisedState::Starting,
                ServiceState::Failed | ServiceState::Stopping => service.state,
            };
            if matches!(
                new_state,
                SupervisedState::Ready | SupervisedState::Degraded
            ) && !service.ready_this_run
            {
                service.ready_this_run = true;
                service.ever_ready = true;
                service.failure_note = None;
                info!(
                    service = %service.name,
                    pid = health.pid,
                    after_ms = (now - service.started_ns) / MS,
                    "ready"
                );
            }
            if new_state != service.state {
                if service.state != SupervisedState::Starting {
                    info!(service = %service.name, from = ?service.state, to = ?new_state, "state");
                }
                service.state = new_state;
                self.status_changed = true;
            }
        }
    }

    fn reap_exits(&mut self, now: u64) {
        for index in 0..self.services.len() {
            let ended = self.services[index]
                .child
                .as_mut()
                .and_then(ChildProcess::try_ended);
            if let Some(ended) = ended {
                // Its last health (a failure report sent just before the exit) may have come
                // since this turn's read: take it while the run still counts as this one.
                self.take_health(now);
                self.services[index].child = None;
                // Stamp the end when it was found, not with this pass's `now`: a process killed
                // after `now` was read and reaped in this pass would otherwise end before the
                // kill (the fault tests and `auv chaos` time detection from the kill).
                let found_ns = monotonic_ns().max(now);
                self.on_end(index, found_ns, !ended.clean(), &format!("ended: {ended}"));
            }
        }
    }

    fn catch_hangs(&mut self, now: u64) {
        for index in 0..self.services.len() {
            let service = &self.services[index];
            if service.child.is_none() {
                continue;
            }
            let reason = if service.ready_this_run {
                let silent_ns = now.saturating_sub(service.last_health_ns);
                (silent_ns > service.config.heartbeat_timeout_ms.saturating_mul(MS)).then(|| {
                    format!(
                        "hang: no health for {} ms (heartbeat time-out {} ms)",
                        silent_ns / MS,
                        service.config.heartbeat_timeout_ms
                    )
                })
            } else {
                let starting_ns = now.saturating_sub(service.started_ns);
                (starting_ns > service.config.ready_timeout_ms.saturating_mul(MS)).then(|| {
                    format!(
                        "not ready within its ready time-out of {} ms",
                        service.config.ready_timeout_ms
                    )
                })
            };
            if let Some(reason) = reason {
                self.kill(index, now, &reason);
            }
        }
    }

    /// SIGKILLs the running process of service `index` for `reason` without waiting for it,
    /// and decides what follows as for any failure. If the kernel has not ended it by the
    /// next look, it is held as dying, reaped by [`Self::reap_killed`], and the service is
    /// not started again before that.
    fn kill(&mut self, index: usize, now: u64, reason: &str) {
        let service = &mut self.services[index];
        let Some(mut child) = service.child.take() else {
            return;
        };
        let pid = child.pid();
        child.kill();
        warn!(service = %service.name, pid, %reason, "killed");
        let detail = match child.try_ended() {
            Some(ended) => format!("{reason}; killed ({ended})"),
            None => {
                service.dying = Some(Dying {
                    child,
                    killed_ns: now,
                    note: Text96::new(&format!(
                        "killed pid {pid}, not yet reaped; restart waits for it"
                    )),
                    warned: false,
                });
                format!("{reason}; killed (SIGKILL sent to pid {pid})")
            }
        };
        self.on_end(index, now, true, &detail);
    }

    /// Reaps, without waiting, the killed processes that were not reaped yet; cleans what
    /// they left in shared memory, which frees their service to start again.
    fn reap_killed(&mut self, now: u64) {
        let mut reaped = false;
        for service in &mut self.services {
            let Some(dying) = service.dying.as_mut() else {
                continue;
            };
            let pid = dying.child.pid();
            let after_ms = now.saturating_sub(dying.killed_ns) / MS;
            if let Some(ended) = dying.child.try_ended() {
                info!(service = %service.name, pid, after_ms, %ended, "killed process reaped");
                service.dying = None;
                reaped = true;
            } else if !dying.warned && now.saturating_sub(dying.killed_ns) > UNREAPED_WARN_NS {
                dying.warned = true;
                warn!(
                    service = %service.name,
                    pid,
                    after_ms,
                    "killed process not yet reaped (uninterruptible sleep?): its restart waits until it is"
                );
            }
        }
        if reaped {
            self.status_changed = true;
            match self.domain.remove_dead_nodes() {
                Ok(0) => {}
                Ok(n) => info!(count = n, "cleaned the killed process's shared memory"),
                Err(e) => warn!(error = %e, "could not clean the killed process's shared memory"),
            }
        }
    }

    fn on_end(&mut self, index: usize, now: u64, failure: bool, reason: &str) {
        match self.domain.remove_dead_nodes() {
            Ok(0) => {}
            Ok(n) => info!(count = n, "cleaned the dead process's shared memory"),
            Err(e) => warn!(error = %e, "could not clean the dead process's shared memory"),
        }
        self.status_changed = true;
        let service = &mut self.services[index];
        service.last_end_ns = now;
        let ran_for = now.saturating_sub(service.started_ns);
        if let Some(h) = service.health.filter(|h| h.state == ServiceState::Failed) {
            service.failure_note = Some(h.note);
        }
        service.health = None;
        service.ready_this_run = false;
        match service
            .tracker
            .on_end(now, ran_for, failure, service.config.restart)
        {
            Decision::RestartAt(at) => {
                warn!(
                    service = %service.name,
                    %reason,
                    restart_in_ms = (at - now) / MS,
                    restarts = service.tracker.total_restarts(),
                    "restarting"
                );
                service.state = SupervisedState::Restarting;
                service.next_start_ns = Some(at);
            }
            Decision::Stop => {
                info!(service = %service.name, %reason, "stopped");
                service.state = SupervisedState::Stopped;
                service.next_start_ns = None;
            }
            Decision::Fail(why) => {
                error!(service = %service.name, %reason, %why, "failed");
                service.state = SupervisedState::Failed;
                service.next_start_ns = None;
                if service.config.critical {
                    let text = format!("critical service `{}` failed: {why}", service.name);
                    let name = service.name.clone();
                    self.latch_abort(&name, &text);
                }
            }
        }
    }

    fn latch_abort(&mut self, issuer: &str, reason: &str) {
        if self.abort_latched {
            return;
        }
        error!(%reason, "latching command/abort");
        let abort = Abort {
            header: Header::stamped(monotonic_ns(), source::LAUNCHER),
            active: true,
            reserved: [0; 7],
            issuer: Name32::new(issuer),
            reason: Text96::new(reason),
        };
        match self.abort.publish(&abort) {
            Ok(()) => self.abort_latched = true,
            Err(e) => error!(error = %e, "cannot publish command/abort"),
        }
    }

    fn publish_status(&mut self, now: u64) {
        let services = &self.services;
        let launcher_pid = std::process::id();
        let abort_latched = self.abort_latched;
        let result = self.status.publish_with(|status| {
            status.header = Header::stamped(now, source::LAUNCHER);
            status.launcher_pid = launcher_pid;
            status.abort_latched = abort_latched;
            for (slot, service) in status.services.iter_mut().zip(services) {
                *slot = service.row();
            }
            status.count = services.len().min(StackStatus::CAPACITY) as u32;
        });
        if let Err(e) = result {
            warn!(error = %e, "cannot publish launcher/status");
        }
    }

    fn stop_all(&mut self) {
        let grace_ns = self.config.settings.stop_grace_ms.saturating_mul(MS);
        for index in (0..self.services.len()).rev() {
            let service = &mut self.services[index];
            service.next_start_ns = None;
            if let Some(mut dying) = service.dying.take()
                && dying
                    .child
                    .reap_within(crate::process::KILL_REAP_NS)
                    .is_none()
            {
                error!(service = %service.name, pid = dying.child.pid(), "killed process still not reaped; left behind");
            }
            if let Some(mut child) = service.child.take() {
                let pid = child.pid();
                let stopped = child.stop(grace_ns);
                match (stopped.ended, stopped.killed) {
                    (None, _) => {
                        error!(service = %service.name, pid, "did not end even after SIGKILL; left behind unreaped");
                    }
                    (Some(_), true) => {
                        warn!(service = %service.name, pid, "did not stop within the grace period; killed");
                    }
                    (Some(ended), false) => info!(service = %service.name, pid, %ended, "stopped"),
                }
                service.state = SupervisedState::Stopped;
            } else if service.state != SupervisedState::Failed {
                service.state = SupervisedState::Stopped;
            }
        }
        self.publish_status(monotonic_ns());
        if let Err(e) = self.domain.remove_dead_nodes() {
            warn!(error = %e, "could not clean every dead node");
        }
    }

    fn finish(self) -> UpSummary {
        let failed = self
            .services
            .iter()
            .filter(|s| s.state == SupervisedState::Failed)
            .map(|s| s.name.clone())
            .collect();
        let abort_latched = self.abort_latched;
        let domain = self.domain.clone();
        // With the supervisor's bus and ports goes the domain's last node, and with it the
        // domain's global segment (`auv_runtime::Bus`).
        drop(self);
        let leftover_files = domain.resource_files();
        if leftover_files.is_empty() {
            info!(domain = %domain, "stack down; no shared memory left");
        } else {
            warn!(domain = %domain, files = leftover_files.len(), "shared-memory files left behind");
        }
        UpSummary {
            abort_latched,
            failed,
            leftover_files,
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        // An error path out of `run` must not leave children behind; it waits for them a
        // bounded time only, as everything else here.
        let mut children: Vec<ChildProcess> = self
            .services
            .iter_mut()
            .flat_map(|s| [s.child.take(), s.dying.take().map(|d| d.child)])
            .flatten()
            .collect();
        for child in &children {
            child.kill();
        }
        let deadline = monotonic_ns() + crate::process::KILL_REAP_NS;
        children.retain_mut(|child| {
            child
                .reap_within(deadline.saturating_sub(monotonic_ns()))
                .is_none()
        });
        for child in &children {
            warn!(
                pid = child.pid(),
                "killed child not reaped before the launcher ends"
            );
        }
    }
}

/// Puts the launcher on SCHED_FIFO `priority` with SCHED_RESET_ON_FORK, so the services it
/// starts begin on normal scheduling and take only the priority their config gives them. A
/// refusal leaves it on normal scheduling with one warning.
fn set_own_priority(priority: u8) {
    let param = libc::sched_param {
        sched_priority: i32::from(priority.clamp(1, 99)),
    };
    // SAFETY: sched_setscheduler on the calling process with a valid sched_param.
    let rc = unsafe {
        libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &param)
    };
    if rc == 0 {
        info!(priority, "launcher on SCHED_FIFO");
    } else {
        warn!(
            priority,
            error = %std::io::Error::last_os_error(),
            "SCHED_FIFO refused for the launcher: it runs on normal scheduling and may see a \
             death or a hang late under load. Fix: grant CAP_SYS_NICE or an rtprio limit \
             (ulimit -r 99; systemd LimitRTPRIO=99)"
        );
    }
}

/// The command line a service gets: the runtime's common options, then its own args.
fn child_argv(name: &str, service: &crate::config::ServiceConfig, domain: &Domain) -> Vec<String> {
    let mut argv = vec![
        "--name".to_owned(),
        name.to_owned(),
        "--domain".to_owned(),
        domain.name().to_owned(),
    ];
    if let Some(priority) = service.priority {
        argv.extend(["--rt-priority".to_owned(), priority.to_string()]);
    }
    if let Some(cpu) = service.cpu {
        argv.extend(["--cpu".to_owned(), cpu.to_string()]);
    }
    if service.mlockall {
        argv.push("--mlockall".to_owned());
    }
    if let Some(period) = service.period_us {
        argv.extend(["--period-us".to_owned(), period.to_string()]);
    }
    if let Some(deadline) = service.deadline_us {
        argv.extend(["--deadline-us".to_owned(), deadline.to_string()]);
    }
    if let Some(prewake) = service.prewake_us {
        argv.extend(["--prewake-us".to_owned(), prewake.to_string()]);
    }
    // `{domain}` in an argument becomes the domain's name, so one config serves every domain
    // (the simulator's pty directory, say); `{state_dir}` the domain's state folder.
    let state_dir = crate::config::state_dir(domain.name());
    let state_dir = state_dir.to_string_lossy();
    argv.extend(service.args.iter().map(|a| {
        a.replace("{domain}", domain.name())
            .replace(crate::config::STATE_DIR, &state_dir)
    }));
    argv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn child_arguments_carry_the_runtime_options_and_expand_the_domain() {
        let config = crate::config::StackConfig::parse(
            std::path::Path::new("t.toml"),
            "[service.imu]\nbinary = \"auv-imu\"\npriority = 80\ncpu = 1\nmlockall = true\nperiod_us = 5000\nargs = [\"--port\", \"/tmp/auv-sim/{domain}/imu\"]\n",
        )
        .unwrap();
        let domain = Domain::new("blue").unwrap();
        let argv = child_argv("imu", config.service("imu").unwrap(), &domain);
        assert_eq!(
            argv,
            [
                "--name",
                "imu",
                "--domain",
                "blue",
                "--rt-priority",
                "80",
                "--cpu",
                "1",
                "--mlockall",
                "--period-us",
                "5000",
                "--port",
                "/tmp/auv-sim/blue/imu"
            ]
        );
        let config = crate::config::StackConfig::parse(
            std::path::Path::new("t.toml"),
            "[service.control]\nbinary = \"auv-control\"\nargs = [\"--params\", \"{state_dir}/control.params.toml\"]\n",
        )
        .unwrap();
        let argv = child_argv("control", config.service("control").unwrap(), &domain);
        let expected = crate::config::state_dir("blue").join("control.params.toml");
        let config_prewake = crate::config::StackConfig::parse(
            std::path::Path::new("t.toml"),
            "[service.estimator]\nbinary = \"auv-estimator\"\ntrigger = \"sensor/imu\"\ndeadline_us = 20000\nprewake_us = 200\n",
        )
        .unwrap();
        let prewake_argv = child_argv(
            "estimator",
            config_prewake.service("estimator").unwrap(),
            &domain,
        );
        assert!(
            prewake_argv
                .windows(4)
                .any(|w| w == ["--deadline-us", "20000", "--prewake-us", "200"]),
            "{prewake_argv:?}"
        );
        assert_eq!(argv.last().map(String::as_str), expected.to_str());
        assert!(!argv.iter().any(|a| a.contains("{state_dir}")));
    }
    /// A script that ignores its arguments and sleeps: a service that never reports health.
    fn sleeper(dir: &std::path::Path) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        std::fs::create_dir_all(dir).unwrap();
        let path = dir.join("sleeper.sh");
        std::fs::write(&path, "#!/bin/sh\nexec sleep 30\n").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        path
    }

    #[test]
    fn a_killed_child_not_yet_reaped_neither_stops_supervision_nor_gets_a_twin() {
        let dir = std::env::temp_dir().join(format!("auv-launcher-reap-{}", std::process::id()));
        let script = sleeper(&dir);
        // `stuck` is killed as not ready after 200 ms, and its death is then held back 1.5 s;
        // `other`, critical and never restarted, is killed after 600 ms, which fails it and
        // latches the abort: both must happen while `stuck` is still unreaped.
        let text = format!(
            "[stack]\nbackoff_initial_ms = 10\n\
             [service.stuck]\nbinary = \"{0}\"\nready_timeout_ms = 200\n\
             [service.other]\nbinary = \"{0}\"\nready_timeout_ms = 600\nrestart = \"never\"\ncritical = true\n",
            script.display()
        );
        let config = StackConfig::parse(&dir.join("stack.toml"), &text).unwrap();
        let domain = Domain::new(&format!("u{}-reap", std::process::id())).unwrap();
        let mut supervisor = Supervisor::new(config, domain.clone()).unwrap();
        let watcher = Bus::open(&domain, "reap-watch").unwrap();
        let status = watcher.subscriber(STACK_STATUS).unwrap();

        supervisor.poll().unwrap();
        let hold_until = monotonic_ns() + 1500 * MS;
        let stuck_pid = supervisor.hold_reap("stuck", hold_until);
        assert!(stuck_pid > 0, "stuck was started by the first turn");
        let stuck_row = |s: &Supervisor| s.rows().into_iter().find(|r| r.name.as_str() == "stuck");

        let mut slowest_turn_ms = 0;
        let mut statuses_while_held = 0;
        let mut abort_while_held = false;
        let mut unreaped_note = String::new();
        let mut restarted_pid = 0;
        let end = hold_until + 3000 * MS;
        while monotonic_ns() < end && restarted_pid == 0 {
            let before = monotonic_ns();
            supervisor.poll().unwrap();
            let after = monotonic_ns();
            slowest_turn_ms = slowest_turn_ms.max((after - before) / MS);
            let row = stuck_row(&supervisor).unwrap();
            if after < hold_until {
                while let Ok(Some(_)) = status.receive() {
                    statuses_while_held += 1;
                }
                abort_while_held |= supervisor.abort_latched();
                if row.note.as_str().contains("not yet reaped") {
                    unreaped_note = row.note.as_str().to_owned();
                }
                assert!(
                    row.pid == 0 || row.pid == stuck_pid,
                    "a second `stuck` (pid {}) was started while pid {stuck_pid} was not yet reaped",
                    row.pid
                );
            } else if row.pid != 0 && row.pid != stuck_pid {
                restarted_pid = row.pid;
            }
        }
        let summary = supervisor.stop();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            slowest_turn_ms < 200,
            "a turn of supervision took {slowest_turn_ms} ms while a killed child was not yet reaped"
        );
        assert!(
            statuses_while_held >= 3,
            "launcher/status was published {statuses_while_held} times while the child was unreaped"
        );
        assert!(
            abort_while_held,
            "the critical service's failure did not latch the abort while the other child was unreaped"
        );
        assert!(
            unreaped_note.contains(&stuck_pid.to_string()),
            "the status row does not say the killed process is not yet reaped: {unreaped_note:?}"
        );
        assert!(
            restarted_pid > 0,
            "`stuck` was not restarted once its old process was reaped"
        );
        assert!(summary.abort_latched);
    }
}
