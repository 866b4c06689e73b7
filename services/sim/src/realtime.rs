//! The real-time runner: the [`Simulator`] paced to wall time inside a service's periodic loop,
//! publishing `sim/truth` and taking `SimFault`s from `sim/fault`.
//!
//! Each cycle of the loop (1 ms by default, `--period-us`), the [`Pacer`] says how many plant
//! steps bring simulated time level with wall time since the first cycle; the simulator takes
//! them, the drivers' bytes first. A late cycle catches up in one burst of steps, up to
//! `max_catch_up_ms` of simulated time; a longer stall drops the rest (an overrun): simulated
//! time then stays behind wall time by what was dropped, and device schedules, which run on
//! simulated time, stay regular.
//!
//! `sim/truth` samples are stamped with the wall time of their simulated instant. Faults from
//! `sim/fault` are applied at the current simulated time; every applied fault (scheduled ones
//! too) is published back on `sim/fault` as a record with `source = SIMULATOR`, and samples with
//! that source are never applied (the simulator hears its own records).

use crate::sim::{SimError, Simulator};
use auv_runtime::Service;
use ipc_types::topics::{SIM_FAULT, SIM_TRUTH};
use ipc_types::{SimFault, source};
use tracing::warn;

/// Paces plant steps to wall time.
#[derive(Debug, Clone)]
pub struct Pacer {
    step_ns: f64,
    start_ns: Option<u64>,
    steps: u64,
    dropped: u64,
    max_catch_up: u64,
    overruns: u64,
}

impl Pacer {
    /// For a plant step of `dt_s`, catching up at most `max_catch_up_s` per cycle.
    pub fn new(dt_s: f64, max_catch_up_s: f64) -> Self {
        Self {
            step_ns: dt_s * 1e9,
            start_ns: None,
            steps: 0,
            dropped: 0,
            max_catch_up: (max_catch_up_s / dt_s).round().max(1.0) as u64,
            overruns: 0,
        }
    }

    /// The steps due at wall time `now_ns` (the first call starts the clock and returns 0).
    pub fn due(&mut self, now_ns: u64) -> u32 {
        let start = *self.start_ns.get_or_insert(now_ns);
        let elapsed = (now_ns.saturating_sub(start) as f64 / self.step_ns).floor() as u64;
        let target = elapsed.saturating_sub(self.dropped);
        let mut due = target.saturating_sub(self.steps);
        if due > self.max_catch_up {
            self.overruns += 1;
            self.dropped += due - self.max_catch_up;
            due = self.max_catch_up;
        }
        self.steps += due;
        due as u32
    }

    /// Wall time (ns) of simulated time `t_s`.
    pub fn wall_ns(&self, t_s: f64) -> u64 {
        let start = self.start_ns.unwrap_or(0) as f64;
        (start + t_s * 1e9 + self.dropped as f64 * self.step_ns) as u64
    }

    /// Cycles that had more to catch up than allowed.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Simulated time dropped by overruns (s).
    pub fn lag_s(&self) -> f64 {
        self.dropped as f64 * self.step_ns * 1e-9
    }
}

/// How the runner runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Loop period (ns).
    pub period_ns: u64,
    /// Loop deadline (ns).
    pub deadline_ns: u64,
    /// See [`crate::config::RunConfig::max_catch_up_ms`] (s).
    pub max_catch_up_s: f64,
    /// Stop after this much simulated time (s).
    pub run_for_s: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunSummary {
    pub sim_time_s: f64,
    pub overruns: u64,
    pub lag_s: f64,
    pub truth_published: u64,
    pub faults_applied: u64,
}

/// Runs `sim` in real time in `service`'s periodic loop until shutdown (or `run_for_s`).
pub fn run(
    service: &mut Service,
    sim: &mut Simulator,
    options: RunOptions,
) -> Result<RunSummary, SimError> {
    let mut truth_publisher = service.bus().publisher(SIM_TRUTH)?;
    let mut fault_publisher = service.bus().publisher(SIM_FAULT)?;
    let faults = service.bus().subscriber(SIM_FAULT)?;
    let counters = [
        service.counter("sim_time_ms"),
        service.counter("overruns"),
        service.counter("lag_ms"),
        service.counter("faults"),
        service.counter("frames_out"),
        service.counter("frames_damaged"),
        service.counter("bytes_in"),
        service.counter("bytes_lost"),
    ];
    let mut pacer = Pacer::new(sim.dt_s(), options.max_catch_up_s);
    let mut summary = RunSummary::default();
    let mut publish_errors = 0u64;
    let mut last_overruns = 0;
    let mut next_overrun_log_s = 0.0;
    service.run_periodic(options.period_ns, options.deadline_ns, |cycle| {
        while let Ok(Some(sample)) = faults.receive() {
            let fault: &SimFault = &sample;
            if fault.header.source != source::SIMULATOR {
                sim.apply_fault(fault);
            }
        }
        let steps = pacer.due(cycle.now_ns);
        sim.advance(steps, |truth| {
            let mut sample = *truth;
            let stamp = pacer.wall_ns(truth.sim_time_s);
            sample.header.stamp_ns = stamp;
            sample.header.origin_ns = stamp;
            match truth_publisher.publish(&sample) {
                Ok(()) => summary.truth_published += 1,
                Err(error) => {
                    if publish_errors == 0 {
                        warn!(%error, "cannot publish sim/truth");
                    }
                    publish_errors += 1;
                }
            }
        });
        sim.drain_fault_records(|record| {
            summary.faults_applied += 1;
            let mut record = *record;
            record.header.source = source::SIMULATOR;
            record.header.stamp_ns = cycle.now_ns;
            let _ = fault_publisher.publish(&record);
        });
        let time_s = sim.time_s();
        if pacer.overruns() > last_overruns && time_s >= next_overrun_log_s {
            warn!(
                overruns = pacer.overruns(),
                lag_ms = pacer.lag_s() * 1e3,
                "the plant could not keep up with wall time; simulated time was dropped"
            );
            last_overruns = pacer.overruns();
            next_overrun_log_s = time_s + 10.0;
        }
        let mut totals = crate::link::LinkStats::default();
        for device in ipc_types::SimDevice::ALL {
            let s = sim.link_stats(device);
            totals.frames += s.frames - s.frames_silenced;
            totals.frames_damaged += s.frames_damaged;
            totals.bytes_received += s.bytes_received;
            totals.bytes_lost += s.bytes_lost;
        }
        let values = [
            (time_s * 1e3) as u64,
            pacer.overruns(),
            (pacer.lag_s() * 1e3) as u64,
            summary.faults_applied,
            totals.frames,
            totals.frames_damaged,
            totals.bytes_received,
            totals.bytes_lost,
        ];
        for (id, value) in counters.iter().zip(values) {
            cycle.status.set(*id, value);
        }
        if options.run_for_s.is_some_and(|limit| time_s >= limit) {
            cycle.status.stop();
        }
    })?;
    summary.sim_time_s = sim.time_s();
    summary.overruns = pacer.overruns();
    summary.lag_s = pacer.lag_s();
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_keeps_level_with_wall_time_and_bounds_catch_up() {
        let mut p = Pacer::new(0.001, 0.05);
        assert_eq!(p.due(1_000_000_000), 0);
        assert_eq!(p.due(1_001_000_000), 1);
        assert_eq!(p.due(1_001_500_000), 0);
        assert_eq!(p.due(1_004_000_000), 3);
        // A 200 ms stall: 50 steps, 146 dropped.
        assert_eq!(p.due(1_200_000_000), 50);
        assert_eq!(p.overruns(), 1);
        assert!((p.lag_s() - 0.146).abs() < 1e-9);
        assert_eq!(p.due(1_201_000_000), 1);
        // Simulated time 0.055 s happened at wall 1.201 s.
        assert_eq!(p.wall_ns(0.055), 1_201_000_000);
    }
}
