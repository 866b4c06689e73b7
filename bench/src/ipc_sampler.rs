//! What the IPC cases share: the topics' QoS, the domain, and the round-trip sampler. A leaf
//! module, used by `ipc` (the cases' driver) and by `ipc_direct` and `ipc_wakes`.

use crate::report;
use auv_runtime::{Domain, monotonic_ns};
use ipc_types::Qos;

pub(crate) const QOS: Qos = Qos::stream(4, u64::MAX);

/// Round trips timed before the figures count: this many, or as many as fit in
/// [`WARM_UP_MAX_NS`].
pub(crate) const WARM_UP_ROUND_TRIPS: u64 = 1000;
pub(crate) const WARM_UP_MAX_NS: u64 = 1_000_000_000;

/// Times round trips: after the warm-up, until `round_trips` are recorded, the case's time
/// budget (polling cases) has run out or a termination signal arrived (the caller then stops
/// the run: [`crate::interrupt`]).
pub(crate) struct Sampler {
    pub h: hdrhistogram::Histogram<u64>,
    warm_up_left: u64,
    warm_up_until_ns: u64,
    round_trips: u64,
    deadline_ns: u64,
    /// True when the budget ended the case before `round_trips`.
    pub stopped_by_budget: bool,
    /// Both sides ran on the CPU each was pinned to (checked after the case).
    pub placed: bool,
    /// Written through, one byte per cache line, before each round trip (the iceoryx2 cases):
    /// a buffer larger than the caches leaves both sides' code and data cold, as a loop that
    /// woke 10 ms after its last turn finds them (`Sampler::flushing`).
    pub(crate) flush: Vec<u8>,
}

impl Sampler {
    pub fn new(round_trips: u64, budget_ns: Option<u64>) -> Self {
        let now = monotonic_ns();
        Self {
            h: report::histogram(),
            warm_up_left: WARM_UP_ROUND_TRIPS,
            warm_up_until_ns: now + WARM_UP_MAX_NS,
            round_trips: round_trips.max(1),
            deadline_ns: budget_ns.map_or(u64::MAX, |b| now.saturating_add(b)),
            stopped_by_budget: false,
            placed: true,
            flush: Vec::new(),
        }
    }

    /// The same, writing `bytes` of memory before each round trip (untimed).
    pub fn flushing(mut self, bytes: usize) -> Self {
        self.flush = vec![0; bytes];
        self
    }

    /// Before a round trip's start: evicts the caches when the sampler flushes.
    pub(crate) fn before_round_trip(&mut self) {
        for line in self.flush.iter_mut().step_by(64) {
            *line = line.wrapping_add(1);
        }
        std::hint::black_box(&self.flush);
    }

    /// Adds the round trips of `block`, one of the blocks of the same case (the case stopped by
    /// its budget, or misplaced, if any block was).
    pub(crate) fn absorb(&mut self, block: &Sampler) -> anyhow::Result<()> {
        self.h
            .add(&block.h)
            .map_err(|e| anyhow::anyhow!("ipc: merging a block's histogram: {e:?}"))?;
        self.stopped_by_budget |= block.stopped_by_budget;
        self.placed &= block.placed;
        Ok(())
    }

    /// Records the round trip that began at `start_ns` (one way = half of it); false once the
    /// case is done.
    pub fn record(&mut self, start_ns: u64) -> bool {
        let end = monotonic_ns();
        if self.warm_up_left > 0 && end < self.warm_up_until_ns {
            self.warm_up_left -= 1;
            return true;
        }
        self.warm_up_left = 0;
        self.h
            .saturating_record((end.saturating_sub(start_ns) / 2).max(1));
        if self.h.len() >= self.round_trips || crate::interrupt::requested() {
            return false;
        }
        if end >= self.deadline_ns {
            self.stopped_by_budget = true;
            return false;
        }
        true
    }
}

pub(crate) fn domain(pid: u32) -> Domain {
    Domain::new(&format!("bench-ipc-{pid}")).expect("valid domain")
}
