//! The service runner: what every service process does around its own logic.
//!
//! [`Service::start`] installs the signal handlers, applies the real-time request, opens the bus
//! and starts reporting `Health`; [`Service::run_periodic`] and [`Service::run_triggered`] run
//! the loop, account for every cycle and publish `Health` at 10 Hz until shutdown.
//!
//! Nothing in a steady-state cycle allocates, except one 48-byte block that iceoryx2 0.10 itself
//! allocates and frees on every `loan` (its sample's shared state): see
//! `tests/zero_alloc.rs`, which measures both.

use crate::bus::{Bus, Publisher, Subscriber};
use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::domain::{DEFAULT_DOMAIN, Domain};
use crate::error::RuntimeError;
use crate::rt::{self, RtRequest};
use crate::shutdown::Shutdown;
use crate::stats::LoopStats;
use crate::waiter::wait_readable;
use ipc_types::topics::HEALTH;
use ipc_types::{Counter, Health, Message, Name16, Name32, RtStatus, ServiceState, source};
use tracing::{info, warn};

/// Health is published every 100 ms.
pub const HEALTH_PERIOD_NS: u64 = 100_000_000;

/// The command-line options every service takes; the launcher fills them from the stack config.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CommonArgs {
    /// The name this process reports in its health (the launcher passes the service's name).
    #[arg(long)]
    pub name: Option<String>,
    /// The bus domain: stacks in different domains never see each other.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    pub domain: String,
    /// SCHED_FIFO priority (1-99) for the loop.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// The CPU to pin the process to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Lock all memory (mlockall) so the loop never page-faults.
    #[arg(long)]
    pub mlockall: bool,
    /// Loop period for periodic services (µs); overrides the service's default.
    #[arg(long)]
    pub period_us: Option<u64>,
    /// Loop deadline (µs); overrides the service's default.
    #[arg(long)]
    pub deadline_us: Option<u64>,
    /// Data-triggered loops: wake this long (µs) before the next sample is due, look at the
    /// input's queue and sleep again (see [`Service::run_triggered`]); absent: no early wake.
    #[arg(long)]
    pub prewake_us: Option<u64>,
}

impl CommonArgs {
    /// Options for a service called `name` in `domain`, with no real-time requests.
    pub fn for_domain(name: &str, domain: &str) -> Self {
        Self {
            name: Some(name.to_owned()),
            domain: domain.to_owned(),
            ..Self::default()
        }
    }

    pub fn rt_request(&self) -> RtRequest {
        RtRequest {
            fifo_priority: self.rt_priority,
            cpu: self.cpu,
            mlockall: self.mlockall,
        }
    }
}

/// How long a failing service keeps reporting its failure before it exits ([`Service::fail`]).
pub const FAILURE_REPORT_NS: u64 = 300_000_000;

/// A registered counter; see [`Service::counter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterId(usize);

/// The service's own state and counters, as the loop body sees them.
#[derive(Debug)]
pub struct Status {
    state: ServiceState,
    note: ipc_types::Text96,
    counters: [Counter; Health::MAX_COUNTERS],
    counter_count: usize,
    auto_ready: bool,
    stop_requested: bool,
    health_reports: u64,
    missed: u64,
}

impl Default for Status {
    fn default() -> Self {
        Self::new()
    }
}

impl Status {
    /// A status of its own, `Starting`, with no counters: what a service starts with, and
    /// what a stage run outside a process (the scenario runner) reports into.
    pub fn new() -> Self {
        Self {
            state: ServiceState::Starting,
            note: ipc_types::Text96::empty(),
            counters: [Counter::default(); Health::MAX_COUNTERS],
            counter_count: 0,
            auto_ready: true,
            stop_requested: false,
            health_reports: 0,
            missed: 0,
        }
    }

    /// Registers a named counter reported in `Health` (at most [`Health::MAX_COUNTERS`]; later
    /// ones are not reported, with a warning). Registering a name twice returns the same
    /// counter. A service's fixed counters are declared as a set instead
    /// ([`crate::counters!`], [`Status::counters`]), which cannot overflow the report; this
    /// is for names known only at run time (a driver's refusal reasons).
    pub fn counter(&mut self, name: &str) -> CounterId {
        if let Some(index) = self.counters[..self.counter_count]
            .iter()
            .position(|c| c.name.as_str() == name)
        {
            return CounterId(index);
        }
        if self.counter_count == Health::MAX_COUNTERS {
            warn!(
                name,
                "more than {} counters; this one is not reported",
                Health::MAX_COUNTERS
            );
            return CounterId(usize::MAX);
        }
        self.counters[self.counter_count] = Counter {
            name: Name16::new(name),
            value: 0,
        };
        self.counter_count += 1;
        CounterId(self.counter_count - 1)
    }

    /// Registers every counter of the set `C` ([`crate::counters!`]) at once, in its order:
    /// `counters[Variant]` is then the variant's id. The set fits beside the runtime's own
    /// counters by construction, so none of it is dropped.
    pub fn counters<C: crate::counters::CounterSet>(&mut self) -> crate::counters::Counters<C> {
        let mut ids = [CounterId(usize::MAX); crate::counters::MAX_DECLARED];
        for (id, name) in ids.iter_mut().zip(C::NAMES) {
            *id = self.counter(name);
        }
        crate::counters::Counters::new(ids)
    }

    /// The value of the counter called `name`, if registered.
    pub fn counter_value(&self, name: &str) -> Option<u64> {
        self.counters[..self.counter_count]
            .iter()
            .find(|c| c.name.as_str() == name)
            .map(|c| c.value)
    }

    pub fn state(&self) -> ServiceState {
        self.state
    }

    pub fn set_state(&mut self, state: ServiceState) {
        self.state = state;
    }

    /// Says why the service is in its state (degraded: what is wrong), or a standing warning;
    /// shown by `auv status` and sent in every health report until changed. Copies into a
    /// fixed buffer: allocation-free, fine in a loop.
    pub fn set_note(&mut self, note: &str) {
        if self.note.as_str() != note {
            self.note = ipc_types::Text96::new(note);
        }
    }

    /// Clears the note.
    pub fn clear_note(&mut self) {
        self.note = ipc_types::Text96::empty();
    }

    pub fn note(&self) -> &str {
        self.note.as_str()
    }

    /// The service says when it is ready (e.g. after alignment) instead of after its first cycle.
    pub fn manual_readiness(&mut self) {
        self.auto_ready = false;
    }

    pub fn count(&mut self, id: CounterId) {
        self.add(id, 1);
    }

    pub fn add(&mut self, id: CounterId, n: u64) {
        if let Some(counter) = self.counters.get_mut(id.0) {
            counter.value = counter.value.saturating_add(n);
        }
    }

    pub fn set(&mut self, id: CounterId, value: u64) {
        if let Some(counter) = self.counters.get_mut(id.0) {
            counter.value = value;
        }
    }

    pub fn get(&self, id: CounterId) -> u64 {
        self.counters.get(id.0).map_or(0, |c| c.value)
    }

    /// Reports a missed deadline from inside an I/O loop's body.
    pub fn deadline_missed(&mut self) {
        self.missed += 1;
    }

    /// `Health` reports published so far.
    pub fn health_reports(&self) -> u64 {
        self.health_reports
    }

    /// Ends the loop after this cycle.
    pub fn stop(&mut self) {
        self.stop_requested = true;
    }
}

/// What the loop body gets each cycle.
#[derive(Debug)]
pub struct Cycle<'a> {
    /// When this cycle started (CLOCK_MONOTONIC ns).
    pub now_ns: u64,
    /// When it should have started: the period boundary, or the input's send time.
    pub intended_ns: u64,
    pub status: &'a mut Status,
}

/// What woke a data-triggered loop.
#[derive(Debug)]
pub enum Input<'s, T> {
    /// A sample arrived (in arrival order; every queued sample is passed).
    Sample(&'s T),
    /// No sample arrived within the deadline; `quiet_ns` since the last one (or the start).
    Timeout { quiet_ns: u64 },
    /// The period came (a periodic stage, [`crate::stage::Wake::Periodic`]).
    Tick,
}

/// What woke an I/O loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoWake {
    /// The descriptor is readable (or hung up: a read will say which).
    Readable,
    /// The tick came: poll, check for silence, retry a closed port.
    Tick,
}

/// A running service process.
pub struct Service {
    name: Name32,
    bus: Bus,
    shutdown: Shutdown,
    rt: RtStatus,
    health: Publisher<Health>,
    status: Status,
    stats: LoopStats,
    next_health_ns: u64,
    health_errors: u64,
    args: CommonArgs,
    alloc_counter: Option<CounterId>,
}

/// Set by the launcher while a service is under `auv inject crash-loop`: [`Service::start`]
/// exits with status 70 right after opening its node.
pub const INJECT_FAIL_AT_START: &str = "AUV_INJECT_FAIL_AT_START";

impl Service {
    /// Starts the process's runtime: signal handlers, real-time setup, bus node, first `Health`.
    pub fn start(default_name: &str, args: &CommonArgs) -> Result<Self, RuntimeError> {
        let name = args.name.clone().unwrap_or_else(|| default_name.to_owned());
        crate::logging::init(&name);
        let shutdown = Shutdown::install()?;
        let rt = rt::apply(&args.rt_request());
        let domain = Domain::new(&args.domain)?;
        let bus = Bus::open(&domain, &name)?;
        let health = bus.publisher(HEALTH)?;
        let mut service = Self {
            name: Name32::new(&name),
            bus,
            shutdown,
            rt,
            health,
            status: Status::new(),
            stats: LoopStats::new(),
            next_health_ns: 0,
            health_errors: 0,
            args: args.clone(),
            alloc_counter: None,
        };
        // With the counting allocator installed (`crate::alloc`), health carries the process's
        // allocations so far.
        if crate::alloc::allocations().is_some() {
            service.alloc_counter = Some(service.counter("heap_allocs"));
        }
        service.publish_health(monotonic_ns());
        info!(domain = %domain, pid = std::process::id(), rt = %rt, "started");
        if std::env::var_os(INJECT_FAIL_AT_START).is_some() {
            // `auv inject crash-loop`: crash as a broken build would, after the node is open and
            // without cleaning up, so the launcher's restart and clean-up paths are exercised.
            tracing::error!("injected fault: failing at start ({INJECT_FAIL_AT_START} is set)");
            std::process::exit(70);
        }
        Ok(service)
    }

    pub fn name(&self) -> &str {
        self.name.as_str()
    }

    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    pub fn args(&self) -> &CommonArgs {
        &self.args
    }

    pub fn rt_status(&self) -> RtStatus {
        self.rt
    }

    pub fn shutdown(&self) -> Shutdown {
        self.shutdown
    }

    pub fn status(&self) -> &Status {
        &self.status
    }

    pub fn status_mut(&mut self) -> &mut Status {
        &mut self.status
    }

    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The loop period: `--period-us`, else `default_ns`.
    pub fn period_ns(&self, default_ns: u64) -> u64 {
        self.args
            .period_us
            .map_or(default_ns, |us| us.max(1) * 1000)
    }

    /// The loop deadline: `--deadline-us`, else `default_ns`.
    pub fn deadline_ns(&self, default_ns: u64) -> u64 {
        self.args
            .deadline_us
            .map_or(default_ns, |us| us.max(1) * 1000)
    }

    /// Registers a named counter reported in `Health` ([`Status::counter`]).
    pub fn counter(&mut self, name: &str) -> CounterId {
        self.status.counter(name)
    }

    /// Registers every counter of the set `C` ([`Status::counters`]).
    pub fn counters<C: crate::counters::CounterSet>(&mut self) -> crate::counters::Counters<C> {
        self.status.counters()
    }

    /// Publishes `Health` now and schedules the next report.
    pub fn publish_health(&mut self, now_ns: u64) {
        self.stats.update_rate(now_ns);
        if let (Some(id), Some(n)) = (self.alloc_counter, crate::alloc::allocations()) {
            self.status.set(id, n);
        }
        let mut health = Health {
            header: ipc_types::Header::stamped(now_ns, source::UNKNOWN),
            service: self.name,
            pid: std::process::id(),
            state: self.status.state,
            rt: self.rt,
            counter_count: self.status.counter_count as u32,
            figures: self.stats.figures(),
            counters: self.status.counters,
            note: self.status.note,
        };
        if self.rt.degraded() {
            health.header.status |= ipc_types::status::DEGRADED;
        }
        match self.health.publish(&health) {
            Ok(()) => self.status.health_reports += 1,
            Err(error) => {
                if self.health_errors == 0 {
                    warn!(%error, "cannot publish health");
                }
                self.health_errors += 1;
            }
        }
        self.next_health_ns = now_ns + HEALTH_PERIOD_NS;
    }

    fn health_if_due(&mut self, now_ns: u64) {
        if now_ns >= self.next_health_ns {
            self.publish_health(now_ns);
        }
    }

    fn after_cycle(&mut self) {
        if self.status.auto_ready && self.status.state == ServiceState::Starting {
            self.status.state = ServiceState::Ready;
            self.publish_health(monotonic_ns());
        }
    }

    /// Every loop starts with a fresh stop request (a body's `stop()` ends only its own loop).
    fn begin_loop(&mut self) {
        self.status.stop_requested = false;
    }

    fn should_stop(&self) -> bool {
        self.shutdown.requested() || self.status.stop_requested
    }

    /// Runs `body` every `period_ns` at absolute deadlines on CLOCK_MONOTONIC (no drift), until
    /// shutdown. A cycle that ends later than `deadline_ns` after its intended start is a
    /// deadline miss; periods that were overrun entirely are skipped (not caught up in a burst)
    /// and each counts as a miss.
    pub fn run_periodic(
        &mut self,
        period_ns: u64,
        deadline_ns: u64,
        mut body: impl FnMut(&mut Cycle<'_>),
    ) -> Result<(), RuntimeError> {
        self.begin_loop();
        let period_ns = period_ns.max(1);
        let mut next_ns = monotonic_ns() + period_ns;
        while !self.should_stop() {
            let wake_at = next_ns.min(self.next_health_ns);
            sleep_until_ns(wake_at);
            let now = monotonic_ns();
            if self.should_stop() {
                break;
            }
            if now < next_ns {
                self.health_if_due(now);
                continue;
            }
            let mut cycle = Cycle {
                now_ns: now,
                intended_ns: next_ns,
                status: &mut self.status,
            };
            crate::bus::in_cycle(now, || body(&mut cycle));
            let end = monotonic_ns();
            self.stats.record_cycle(now - next_ns, end - now);
            if end - next_ns > deadline_ns {
                self.stats.record_deadline_miss(1);
            }
            next_ns += period_ns;
            if next_ns <= end {
                let skipped = (end - next_ns) / period_ns + 1;
                self.stats.record_deadline_miss(skipped);
                next_ns += skipped * period_ns;
            }
            self.after_cycle();
            self.health_if_due(end);
        }
        self.stopping();
        Ok(())
    }

    /// Runs `body` for every sample of `input` as it arrives (woken through the topic's
    /// iceoryx2 event), and with [`Input::Timeout`] when no sample arrived for `deadline_ns`,
    /// until shutdown.
    ///
    /// Wake-up latency is the time from the sample's `sent_ns` to the start of its processing. A
    /// sample whose processing ends later than `deadline_ns` after it was sent, and a deadline
    /// that passes with no input once the first sample has arrived, each count as a deadline
    /// miss. Before the first sample the input's publisher has not started (the launcher starts
    /// a service before the ones that feed it: the actuators some 10 s before control, while
    /// the estimator aligns), so its quiet deadlines reach the body as [`Input::Timeout`] but
    /// are not counted: they were 51 misses of the actuators in every `auv run`.
    ///
    /// With `--prewake-us P`, the loop also wakes P before the next sample is due (from the
    /// samples' `sent_ns`: their mean interval, counting intervals over twice P and within the
    /// deadline, on a grid that one late sample hardly moves: [`crate::arrival`]), looks at
    /// the queue and sleeps again. The wake on the sample then finds the wait path, the loop
    /// and the input's shared memory in cache, which shortens each wait of the chain
    /// (docs/benchmarks.md), for one short wake a cycle. Each early wake that finds no sample
    /// counts in the `prewakes` counter, each sample that had a predicted time but no such
    /// wake before it in `prewake_missed` (the input came earlier than the margin allows, or
    /// the early wake came late).
    pub fn run_triggered<T: Message>(
        &mut self,
        input: &Subscriber<T>,
        deadline_ns: u64,
        body: impl FnMut(&mut Cycle<'_>, Input<'_, T>),
    ) -> Result<(), RuntimeError> {
        self.run_triggered_rehearsing(input, deadline_ns, body, || {})
    }

    /// [`Service::run_triggered`], and on each early wake that finds no sample (only with
    /// `--prewake-us`) also `rehearse`: the body's work done on a scratch copy of its state and
    /// the last input, its results dropped, so that the wake on the sample finds the body's
    /// code and data in cache too, not only the wait path. It must not publish, write a device
    /// or change the service's state, and it runs before the sample is due: it should take
    /// well under the `--prewake-us` margin.
    pub fn run_triggered_rehearsing<T: Message>(
        &mut self,
        input: &Subscriber<T>,
        deadline_ns: u64,
        mut body: impl FnMut(&mut Cycle<'_>, Input<'_, T>),
        mut rehearse: impl FnMut(),
    ) -> Result<(), RuntimeError> {
        self.begin_loop();
        let deadline_ns = deadline_ns.max(1);
        let mut last_input_ns = monotonic_ns();
        let mut quiet_deadline_ns = last_input_ns + deadline_ns;
        let mut input_started = false;
        let prewake_ns = self.args.prewake_us.map_or(0, |us| us.saturating_mul(1000));
        let prewakes = (prewake_ns > 0).then(|| self.counter("prewakes"));
        let prewake_missed = (prewake_ns > 0).then(|| self.counter("prewake_missed"));
        // A time was predicted for the next sample, and no early wake has found the queue
        // empty before it yet.
        let mut awaiting_prewake = false;
        // When the next sample is due, once two have come at a steady rate; taken (set to
        // `None`) by the early wake before it.
        let mut next_due_ns: Option<u64> = None;
        let mut arrivals =
            crate::arrival::ArrivalPredictor::new(prewake_ns.saturating_mul(2), deadline_ns);
        while !self.should_stop() {
            let now = monotonic_ns();
            let prewake_at = next_due_ns.map(|due| due.saturating_sub(prewake_ns));
            let wake_at = quiet_deadline_ns
                .min(self.next_health_ns)
                .min(prewake_at.unwrap_or(u64::MAX));
            if wake_at > now {
                // A termination signal cuts the wait short (helper threads block it, so it
                // reaches this thread); one just before the wait is seen by `wake_at` at the
                // latest.
                input.wait(wake_at - now)?;
            }
            if self.should_stop() {
                break;
            }
            input.clear_wakeups();
            let early = prewake_at.is_some_and(|at| monotonic_ns() >= at);
            if early {
                next_due_ns = None;
            }
            let mut handled = false;
            while let Some(sample) = input.receive()? {
                let start = monotonic_ns();
                let message: &T = &sample;
                let sent = message.header().sent_ns;
                if awaiting_prewake && let Some(id) = prewake_missed {
                    // Came before its early wake, or that wake came after it: the input's
                    // jitter is larger than the margin, or the wake was late.
                    self.status.count(id);
                }
                if prewake_ns > 0 {
                    next_due_ns = arrivals.on_sample(sent);
                    awaiting_prewake = next_due_ns.is_some();
                }
                let mut cycle = Cycle {
                    now_ns: start,
                    intended_ns: sent,
                    status: &mut self.status,
                };
                crate::bus::in_cycle(start, || body(&mut cycle, Input::Sample(message)));
                let end = monotonic_ns();
                self.stats
                    .record_cycle(start.saturating_sub(sent), end - start);
                if end.saturating_sub(sent) > deadline_ns {
                    self.stats.record_deadline_miss(1);
                }
                handled = true;
                last_input_ns = end;
                self.after_cycle();
                if self.should_stop() {
                    break;
                }
            }
            if early
                && !handled
                && let Some(id) = prewakes
            {
                self.status.count(id);
                awaiting_prewake = false;
                rehearse();
            }
            let now = monotonic_ns();
            if handled {
                quiet_deadline_ns = last_input_ns + deadline_ns;
                input_started = true;
            } else if now >= quiet_deadline_ns {
                if input_started {
                    self.stats.record_deadline_miss(1);
                }
                let mut cycle = Cycle {
                    now_ns: now,
                    intended_ns: quiet_deadline_ns,
                    status: &mut self.status,
                };
                crate::bus::in_cycle(now, || {
                    body(
                        &mut cycle,
                        Input::Timeout {
                            quiet_ns: now - last_input_ns,
                        },
                    )
                });
                quiet_deadline_ns = now + deadline_ns;
            }
            self.health_if_due(now);
        }
        self.stopping();
        Ok(())
    }

    /// Runs `body` whenever the descriptor that `fd` returns becomes readable (a serial port),
    /// and with [`IoWake::Tick`] at least every `tick_ns` (to poll a device, to notice silence,
    /// or to reopen a port: `fd` returns `None` while it is closed), until shutdown. `fd` is
    /// asked again every cycle, so the body may close and reopen its port.
    ///
    /// The intended start of an I/O cycle is unknown, so only execution time is recorded; the
    /// body reports deadline misses itself ([`Status::deadline_missed`]), e.g. a device silent
    /// for longer than its time-out.
    pub fn run_io(
        &mut self,
        tick_ns: u64,
        mut fd: impl FnMut() -> Option<i32>,
        mut body: impl FnMut(&mut Cycle<'_>, IoWake),
    ) -> Result<(), RuntimeError> {
        self.begin_loop();
        let tick_ns = tick_ns.max(1);
        let mut next_tick_ns = monotonic_ns() + tick_ns;
        while !self.should_stop() {
            let now = monotonic_ns();
            let wake_at = next_tick_ns.min(self.next_health_ns);
            let timeout = wake_at.saturating_sub(now);
            let ready = match fd() {
                Some(port) if timeout > 0 => {
                    wait_readable(&[port, self.shutdown.wake_fd()], timeout)
                        .map_err(RuntimeError::Wait)?
                        & 1
                        != 0
                }
                Some(_) => false,
                None => {
                    if timeout > 0 {
                        wait_readable(&[self.shutdown.wake_fd()], timeout)
                            .map_err(RuntimeError::Wait)?;
                    }
                    false
                }
            };
            if self.should_stop() {
                break;
            }
            let start = monotonic_ns();
            let wake = if ready {
                IoWake::Readable
            } else if start >= next_tick_ns {
                next_tick_ns = start + tick_ns;
                IoWake::Tick
            } else {
                self.health_if_due(start);
                continue;
            };
            let mut cycle = Cycle {
                now_ns: start,
                intended_ns: start,
                status: &mut self.status,
            };
            crate::bus::in_cycle(start, || body(&mut cycle, wake));
            let end = monotonic_ns();
            self.stats.record_io_cycle(end - start);
            let missed = core::mem::take(&mut self.status.missed);
            self.stats.record_deadline_miss(missed);
            self.after_cycle();
            self.health_if_due(end);
        }
        self.stopping();
        Ok(())
    }

    fn stopping(&mut self) {
        if self.status.state != ServiceState::Failed {
            self.status.state = ServiceState::Stopping;
        }
        self.publish_health(monotonic_ns());
        info!(
            cycles = self.stats.cycles(),
            deadline_misses = self.stats.deadline_misses(),
            "stopping"
        );
    }

    /// Runs the rest of a service's `main` on this service: an error from `run` (its config,
    /// its ports, its loop) is reported to the launcher as the service's failure, with the
    /// reason in `auv status` ([`Service::fail`]), before it is returned. Every flight
    /// service's `main` is `Service::start(..)?.run_main(|service| run(service, &args))`, so no
    /// path out of it fails silently.
    pub fn run_main<E: std::fmt::Display>(
        mut self,
        run: impl FnOnce(&mut Service) -> Result<(), E>,
    ) -> Result<(), E> {
        let result = run(&mut self);
        if let Err(e) = &result {
            self.fail(&format!("{e:#}"));
        }
        result
    }

    /// Reports `Failed` with `reason` (logged) before the process exits with an error. The
    /// report is sent a few times over [`FAILURE_REPORT_NS`]: the launcher's subscriber
    /// connects to a new process's publisher when it next looks, and a process that exits at
    /// once after its first report can be gone before that.
    pub fn fail(&mut self, reason: &str) {
        tracing::error!(reason, "failed");
        self.status.state = ServiceState::Failed;
        self.status.set_note(reason);
        let until_ns = monotonic_ns().saturating_add(FAILURE_REPORT_NS);
        loop {
            self.publish_health(monotonic_ns());
            if monotonic_ns() >= until_ns {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}
