//! One shape for every flight service. A [`Stage`] is a service's algorithm for one cycle:
//! built from its config, given the sample that starts the cycle, its side inputs and the time
//! (passed in, never read inside), it returns what the service publishes. Its parameters, its
//! health counters and its checkpoint are declared on the type.
//!
//! [`crate::host`] runs a stage as a process on the bus; [`InProcess`] runs the same value in
//! one process on a simulated clock (the scenario runner), so the two share one definition of
//! each stage's inputs, outputs and conversions.

use crate::bus::{Bus, Publisher, Subscriber};
use crate::counters::{CounterSet, Counters};
use crate::error::BusError;
use crate::params::{Params, Tunable};
use crate::service::{Input, Status};
use crate::state_file::StateRecord;
use ipc_types::Message;
use ipc_types::topics::Topic;
use std::collections::VecDeque;

/// Why a stage could not be built or its config read.
pub type StageError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A stage's config file.
pub trait StageConfig: Sized + Default {
    /// Reads the file's text; an error names the field, and its line where the file sets it.
    fn parse(text: &str) -> Result<Self, StageError>;
}

/// The inputs a stage takes besides its trigger: one variant per topic, its "port".
pub trait SideInput: Sized + 'static {
    /// How many ports.
    const PORTS: usize;
    /// This input's port: its place in [`SideInput::subscribe`]'s inbox.
    fn port(&self) -> usize;
    /// The ports on the bus, in port order.
    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError>;
}

/// A stage without side inputs.
#[derive(Debug)]
pub enum NoSide {}

impl SideInput for NoSide {
    const PORTS: usize = 0;

    fn port(&self) -> usize {
        match *self {}
    }

    fn subscribe(_bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        Ok(BusInbox::new())
    }
}

/// Where a stage takes its side inputs from: what arrived on a port since it last looked, in
/// arrival order.
pub trait Inbox<S> {
    fn take(&mut self, port: usize) -> Option<S>;
}

type Port<S> = Box<dyn FnMut() -> Option<S>>;

/// Side inputs from the bus: one receive per port.
pub struct BusInbox<S> {
    ports: Vec<Port<S>>,
}

impl<S: 'static> BusInbox<S> {
    pub fn new() -> Self {
        Self { ports: Vec::new() }
    }

    /// The next port: `subscriber`'s samples, each made an input by `wrap`.
    pub fn topic<T: Message>(mut self, subscriber: Subscriber<T>, wrap: fn(T) -> S) -> Self {
        self.ports
            .push(Box::new(move || match subscriber.receive() {
                Ok(Some(sample)) => Some(wrap(*sample)),
                _ => None,
            }));
        self
    }

    /// The next port, read by `take` (a latch that is not a plain subscriber).
    pub fn source(mut self, take: impl FnMut() -> Option<S> + 'static) -> Self {
        self.ports.push(Box::new(take));
        self
    }

    /// How many ports.
    pub fn len(&self) -> usize {
        self.ports.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ports.is_empty()
    }
}

impl<S: 'static> Default for BusInbox<S> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S> Inbox<S> for BusInbox<S> {
    fn take(&mut self, port: usize) -> Option<S> {
        (self.ports.get_mut(port)?)()
    }
}

/// Side inputs queued in process: one queue per port.
#[derive(Debug)]
pub struct Queues<S> {
    queues: Vec<VecDeque<S>>,
}

impl<S: SideInput> Queues<S> {
    pub fn new() -> Self {
        Self {
            queues: (0..S::PORTS).map(|_| VecDeque::with_capacity(8)).collect(),
        }
    }

    /// Queues `input` on its port.
    pub fn push(&mut self, input: S) {
        let port = input.port();
        self.queues[port].push_back(input);
    }
}

impl<S: SideInput> Default for Queues<S> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S> Inbox<S> for Queues<S> {
    fn take(&mut self, port: usize) -> Option<S> {
        self.queues.get_mut(port)?.pop_front()
    }
}

/// The topics a stage publishes on besides its output: one variant per topic, its "port".
pub trait SideOutput: Sized + 'static {
    /// This output's port: its place in [`SideOutput::advertise`]'s outbox.
    fn port(&self) -> usize;
    /// The ports on the bus, in port order.
    fn advertise(bus: &Bus) -> Result<BusOutbox<Self>, BusError>;
}

/// A stage that publishes nothing besides its output.
#[derive(Debug)]
pub enum NoSideOutput {}

impl SideOutput for NoSideOutput {
    fn port(&self) -> usize {
        match *self {}
    }

    fn advertise(_bus: &Bus) -> Result<BusOutbox<Self>, BusError> {
        Ok(BusOutbox::new())
    }
}

/// Where a stage sends what it publishes during a cycle.
pub trait Outbox<O> {
    /// Sends `item` now; false when it could not go out.
    fn send(&mut self, item: O) -> bool;
}

/// One side output's publisher, with what it takes from an output.
struct TopicPort<O, T: Message> {
    publisher: Publisher<T>,
    pick: fn(&O) -> Option<&T>,
    latched: bool,
}

trait OutPort<O> {
    fn send(&mut self, item: &O) -> bool;
    fn refresh(&mut self);
}

impl<O, T: Message> OutPort<O> for TopicPort<O, T> {
    fn send(&mut self, item: &O) -> bool {
        (self.pick)(item).is_some_and(|m| self.publisher.publish(m).is_ok())
    }

    fn refresh(&mut self) {
        if self.latched {
            let _ = self.publisher.update_connections();
        }
    }
}

/// Side outputs to the bus: one publisher per port.
pub struct BusOutbox<O> {
    ports: Vec<Box<dyn OutPort<O>>>,
}

impl<O: 'static> BusOutbox<O> {
    pub fn new() -> Self {
        Self { ports: Vec::new() }
    }

    /// The next port: `publisher`, sending what `pick` finds in an output of this port.
    pub fn topic<T: Message>(self, publisher: Publisher<T>, pick: fn(&O) -> Option<&T>) -> Self {
        self.port(publisher, pick, false)
    }

    /// The next port, on a latched topic (a plan, an abort): its publisher also looks for new
    /// subscribers every cycle, so one that connects later (a restarted control) gets the
    /// latest sample from the history.
    pub fn latched_topic<T: Message>(
        self,
        publisher: Publisher<T>,
        pick: fn(&O) -> Option<&T>,
    ) -> Self {
        self.port(publisher, pick, true)
    }

    fn port<T: Message>(
        mut self,
        publisher: Publisher<T>,
        pick: fn(&O) -> Option<&T>,
        latched: bool,
    ) -> Self {
        self.ports.push(Box::new(TopicPort {
            publisher,
            pick,
            latched,
        }));
        self
    }

    /// Lets the latched topics' publishers find new subscribers (once per cycle).
    pub fn refresh(&mut self) {
        for port in &mut self.ports {
            port.refresh();
        }
    }
}

impl<O: 'static> Default for BusOutbox<O> {
    fn default() -> Self {
        Self::new()
    }
}

impl<O: SideOutput> Outbox<O> for BusOutbox<O> {
    fn send(&mut self, item: O) -> bool {
        self.ports
            .get_mut(item.port())
            .is_some_and(|port| port.send(&item))
    }
}

/// The output topic's publisher, as an [`Outbox`].
pub struct OutputPort<T: Message>(pub Publisher<T>);

impl<T: Message> Outbox<T> for OutputPort<T> {
    fn send(&mut self, item: T) -> bool {
        self.0.publish(&item).is_ok()
    }
}

/// Outputs collected in process, in the order they were sent.
impl<O> Outbox<O> for Vec<O> {
    fn send(&mut self, item: O) -> bool {
        self.push(item);
        true
    }
}

/// What a stage's cycle is given besides its trigger.
pub struct StageCycle<'a, S: Stage> {
    /// The time of this cycle (ns; CLOCK_MONOTONIC in a process, the simulated clock in the
    /// scenario runner).
    pub now_ns: u64,
    /// The clock `now_ns` was read from, for a time taken later in the cycle (when a command
    /// went out).
    pub clock: fn() -> u64,
    /// A periodic stage's period (ns; the command line's `--period-us` where given); 0 for a
    /// stage woken by samples.
    pub period_ns: u64,
    /// Its state and counters, reported in `Health`.
    pub status: &'a mut Status,
    pub counters: &'a Counters<S::Counters>,
    pub side: &'a mut dyn Inbox<S::Side>,
    /// The parameters in force.
    pub params: &'a mut Params<S::Params>,
    /// Set by a stage that changed a parameter itself (an aid switched by command), so the
    /// host publishes the table.
    pub params_changed: bool,
    /// The output topic, for a stage that sends more than one message in a cycle (the ground
    /// link's commands); what `process` returns goes out after them, on the same publisher.
    pub output: &'a mut dyn Outbox<S::Output>,
    /// The stage's other topics ([`Stage::SideOut`]).
    pub side_out: &'a mut dyn Outbox<S::SideOut>,
}

impl<S: Stage> StageCycle<'_, S> {
    pub fn count(&mut self, counter: S::Counters) {
        self.status.count(self.counters[counter]);
    }

    /// The next input that arrived on `port`.
    pub fn take(&mut self, port: usize) -> Option<S::Side> {
        self.side.take(port)
    }

    /// Sends `message` on the output topic now; false when it could not go out.
    pub fn emit(&mut self, message: S::Output) -> bool {
        self.output.send(message)
    }

    /// Sends `message` on its side-output topic now; false when it could not go out.
    pub fn publish(&mut self, message: S::SideOut) -> bool {
        self.side_out.send(message)
    }
}

/// A flight service's algorithm, one cycle at a time (copper-rs's `CuTask`, PX4's
/// module/library split).
pub trait Stage: Sized {
    /// The process's name, as the launcher and `auv status` know it (`auv-estimator`).
    const NAME: &'static str;
    /// One line for `--help`.
    const ABOUT: &'static str;
    /// The config read when `--config` is not given; a missing file means the defaults.
    const DEFAULT_CONFIG: &'static str;
    /// The parameter table's owner (`estimator`) and its `ipc_types::source` id.
    const PARAMS_OWNER: &'static str;
    const SOURCE: u16;
    /// The state file's name (`/dev/shm/auv-state-<domain>-<name>`), for a stage that keeps
    /// a checkpoint for its successor.
    const STATE_NAME: Option<&'static str> = None;
    /// Whether it says itself when it is ready ([`Status::set_state`]) rather than after its
    /// first cycle.
    const MANUAL_READINESS: bool = false;
    /// What starts its cycles: each sample of a topic, or the period.
    const WAKE: Wake<Self::Trigger>;
    /// The topic its cycles' outputs go out on.
    const OUTPUT: Topic<Self::Output>;

    type Config: StageConfig;
    /// What the ground station may change (PARAM_SET), taken from the config.
    type Params: Tunable;
    type Counters: CounterSet;
    type Trigger: Message;
    type Side: SideInput;
    type Output: Message;
    /// What it publishes besides its output ([`NoSideOutput`] for most).
    type SideOut: SideOutput;
    /// What a successor resumes from (`()` for a stage without [`Stage::STATE_NAME`]).
    type Checkpoint: StateRecord;
    /// Its own command-line options beside the host's.
    type Options: clap::Args + std::fmt::Debug;

    /// The parameters of `config`.
    fn params(config: &Self::Config) -> Self::Params;

    /// How old a checkpoint may be to be resumed from (ns); 0: never resumed.
    fn resume_max_age_ns(_config: &Self::Config) -> u64 {
        0
    }

    /// How long after its trigger was sent a cycle must have ended, and how long the trigger
    /// may be silent before a cycle runs without it ([`Input::Timeout`]); for a periodic stage,
    /// how long after its tick a cycle must have ended (its period, or more for a loose loop).
    fn deadline_ns(config: &Self::Config) -> u64;

    /// A periodic stage's period (ns), unless the command line says otherwise.
    fn period_ns(_config: &Self::Config) -> u64 {
        0
    }

    /// Builds it from `config` with the parameters in force, and the predecessor's checkpoint
    /// (its stamp and record) when there is a fresh one.
    fn build(
        config: Self::Config,
        params: &Self::Params,
        options: &Self::Options,
        resume: Option<(u64, Self::Checkpoint)>,
    ) -> Result<Self, StageError>;

    /// Takes parameters changed from the ground.
    fn retune(&mut self, params: &Self::Params) -> Result<(), String>;

    /// One cycle: the trigger's sample (or its silence), returning what goes out at once.
    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        input: Input<'_, Self::Trigger>,
    ) -> Option<Self::Output>;

    /// The cycle's work after its output went out (off the chain that waits on it); `stepped`:
    /// the cycle had a sample.
    fn after_output(&mut self, _cx: &mut StageCycle<'_, Self>, _stepped: bool) {}

    /// On an early wake (`--prewake-us`): the next cycle's work on scratch state, its results
    /// dropped, so the cycle on the sample finds its code and data in cache.
    fn rehearse(&mut self) {}

    /// The record for a successor, and its stamp, after a cycle at `now_ns`.
    fn checkpoint(&self, _now_ns: u64) -> Option<(u64, Self::Checkpoint)> {
        None
    }

    /// The clean exit's last word at `now_ns` (the checkpoint is removed after it).
    fn finish(&mut self, _now_ns: u64) {}
}

/// What starts a stage's cycles.
#[derive(Debug, Clone, Copy)]
pub enum Wake<T> {
    /// Each sample of the topic, and its silence past the deadline ([`Input::Timeout`]).
    Sample(Topic<T>),
    /// Every period, at absolute deadlines ([`Input::Tick`]); its inputs are side inputs.
    Periodic,
}

/// No options beside the host's.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct NoOptions {}

// SAFETY: a unit has no bytes.
unsafe impl StateRecord for () {
    const FORMAT: u64 = 0;
}

thread_local! {
    static SIMULATED_NS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// The simulated clock of [`InProcess`] on this thread: the time of the cycle being run.
fn simulated_ns() -> u64 {
    SIMULATED_NS.with(|t| t.get())
}

/// A stage run in process on a simulated clock: the cycle the host runs, without the bus.
pub struct InProcess<S: Stage> {
    stage: S,
    status: Status,
    counters: Counters<S::Counters>,
    params: Params<S::Params>,
    side: Queues<S::Side>,
    period_ns: u64,
    emitted: Vec<S::Output>,
    side_out: Vec<S::SideOut>,
}

impl<S: Stage> InProcess<S> {
    /// Builds the stage from `config` as the host would, without a parameter file or a
    /// checkpoint.
    pub fn new(config: S::Config, options: &S::Options) -> Result<Self, StageError> {
        let (params, _) = Params::load(S::PARAMS_OWNER, S::params(&config), None)?;
        let period_ns = S::period_ns(&config);
        let stage = S::build(config, params.current(), options, None)?;
        let mut stage = Self::from_stage(stage, params);
        stage.period_ns = period_ns;
        Ok(stage)
    }

    /// A stage built by its caller, with the parameters it was built with.
    pub fn from_stage(stage: S, params: Params<S::Params>) -> Self {
        let mut status = Status::new();
        let counters = status.counters::<S::Counters>();
        Self {
            stage,
            status,
            counters,
            params,
            side: Queues::new(),
            period_ns: 0,
            emitted: Vec::new(),
            side_out: Vec::new(),
        }
    }

    /// Queues a side input for the next cycle.
    pub fn push(&mut self, input: S::Side) {
        self.side.push(input);
    }

    /// One cycle at `now_ns`: [`Stage::process`], then [`Stage::after_output`].
    pub fn cycle(&mut self, now_ns: u64, input: Input<'_, S::Trigger>) -> Option<S::Output> {
        let stepped = matches!(input, Input::Sample(_));
        SIMULATED_NS.with(|t| t.set(now_ns));
        let mut cx = StageCycle {
            now_ns,
            clock: simulated_ns,
            period_ns: self.period_ns,
            status: &mut self.status,
            counters: &self.counters,
            side: &mut self.side,
            params: &mut self.params,
            params_changed: false,
            output: &mut self.emitted,
            side_out: &mut self.side_out,
        };
        let output = self.stage.process(&mut cx, input);
        self.stage.after_output(&mut cx, stepped);
        output
    }

    /// What the cycles sent on the output topic besides what they returned
    /// ([`StageCycle::emit`]), and on the side outputs, since the last call.
    pub fn take_sent(&mut self) -> (Vec<S::Output>, Vec<S::SideOut>) {
        (
            std::mem::take(&mut self.emitted),
            std::mem::take(&mut self.side_out),
        )
    }

    pub fn stage(&self) -> &S {
        &self.stage
    }

    pub fn stage_mut(&mut self) -> &mut S {
        &mut self.stage
    }

    pub fn status(&self) -> &Status {
        &self.status
    }

    /// The parameters in force.
    pub fn params(&self) -> &Params<S::Params> {
        &self.params
    }

    /// The value of counter `counter`.
    pub fn count(&self, counter: S::Counters) -> u64 {
        self.status.get(self.counters[counter])
    }
}
