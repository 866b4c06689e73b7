//! Per-loop accounting: wake-up latency and execution time histograms, cycles, deadline misses.

use hdrhistogram::Histogram;
use ipc_types::LoopFigures;

/// Largest value a histogram holds (10 s); larger values are clamped to it.
const MAX_NS: u64 = 10_000_000_000;

/// Figures of one loop, in nanoseconds. Recording never allocates: the histograms are sized at
/// creation for 1 ns to 10 s at 2 significant digits (every figure within 1 % of the value
/// recorded), with 32-bit counts: 3584 counts, 14 KiB each, resident under mlockall; a count
/// saturates after 4.29e9 cycles of one value, 50 days of a 1 kHz loop all in one bucket.
///
/// Two digits, not three: the health report reads two quantiles of each histogram ten times a
/// second on the loop's own thread, between two cycles, and each quantile walks the counts up
/// to it. At three digits a histogram holds 25600 counts (100 KiB, more than the L1 cache) and
/// the four quantiles took 11.0 µs here even with the counts in cache, against 2.0 µs at two.
const SIGNIFICANT_DIGITS: u8 = 2;

#[derive(Debug, Clone)]
pub struct LoopStats {
    wake_ns: Histogram<u32>,
    exec_ns: Histogram<u32>,
    cycles: u64,
    deadline_misses: u64,
    rate_window_cycles: u64,
    rate_window_start_ns: u64,
    rate_hz: f32,
}

impl Default for LoopStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LoopStats {
    pub fn new() -> Self {
        let histogram = || {
            let mut h = Histogram::<u32>::new_with_bounds(1, MAX_NS, SIGNIFICANT_DIGITS)
                .expect("constant histogram bounds are valid");
            h.auto(false);
            h
        };
        Self {
            wake_ns: histogram(),
            exec_ns: histogram(),
            cycles: 0,
            deadline_misses: 0,
            rate_window_cycles: 0,
            rate_window_start_ns: 0,
            rate_hz: 0.0,
        }
    }

    /// Records one cycle.
    pub fn record_cycle(&mut self, wake_latency_ns: u64, exec_ns: u64) {
        self.wake_ns
            .saturating_record(wake_latency_ns.clamp(1, MAX_NS));
        self.exec_ns.saturating_record(exec_ns.clamp(1, MAX_NS));
        self.cycles += 1;
    }

    /// Records one cycle whose intended start is unknown (woken by I/O): execution time only.
    pub fn record_io_cycle(&mut self, exec_ns: u64) {
        self.exec_ns.saturating_record(exec_ns.clamp(1, MAX_NS));
        self.cycles += 1;
    }

    pub fn record_deadline_miss(&mut self, count: u64) {
        self.deadline_misses += count;
    }

    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Updates the rate over the window since the last call.
    pub fn update_rate(&mut self, now_ns: u64) {
        if self.rate_window_start_ns != 0 && now_ns > self.rate_window_start_ns {
            let dt_s = (now_ns - self.rate_window_start_ns) as f64 * 1e-9;
            self.rate_hz = ((self.cycles - self.rate_window_cycles) as f64 / dt_s) as f32;
        }
        self.rate_window_start_ns = now_ns;
        self.rate_window_cycles = self.cycles;
    }

    /// Wake-up latency at `quantile` (ns).
    pub fn wake_quantile_ns(&self, quantile: f64) -> u64 {
        if self.wake_ns.is_empty() {
            0
        } else {
            self.wake_ns.value_at_quantile(quantile)
        }
    }

    /// Execution time at `quantile` (ns).
    pub fn exec_quantile_ns(&self, quantile: f64) -> u64 {
        if self.exec_ns.is_empty() {
            0
        } else {
            self.exec_ns.value_at_quantile(quantile)
        }
    }

    /// The figures as `Health` carries them.
    pub fn figures(&self) -> LoopFigures {
        let us = |ns: u64| ns as f32 / 1000.0;
        let max = |h: &Histogram<u32>| if h.is_empty() { 0 } else { h.max() };
        LoopFigures {
            cycles: self.cycles,
            deadline_misses: self.deadline_misses,
            rate_hz: self.rate_hz,
            wake_p50_us: us(self.wake_quantile_ns(0.5)),
            wake_p99_us: us(self.wake_quantile_ns(0.99)),
            wake_max_us: us(max(&self.wake_ns)),
            exec_p50_us: us(self.exec_quantile_ns(0.5)),
            exec_p99_us: us(self.exec_quantile_ns(0.99)),
            exec_max_us: us(max(&self.exec_ns)),
            reserved: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_follow_the_recorded_cycles() {
        let mut stats = LoopStats::new();
        for i in 1..=100u64 {
            stats.record_cycle(i * 1000, 2000);
        }
        stats.record_deadline_miss(3);
        let figures = stats.figures();
        assert_eq!(figures.cycles, 100);
        assert_eq!(figures.deadline_misses, 3);
        assert!(
            (figures.wake_p50_us - 50.0).abs() < 0.5,
            "{}",
            figures.wake_p50_us
        );
        assert!(
            (figures.wake_p99_us - 99.0).abs() < 0.5,
            "{}",
            figures.wake_p99_us
        );
        assert!((figures.wake_max_us - 100.0).abs() < 0.5);
        assert!((figures.exec_p99_us - 2.0).abs() < 0.01);
        stats.update_rate(1_000_000_000);
        for _ in 0..50 {
            stats.record_cycle(1, 1);
        }
        stats.update_rate(1_500_000_000);
        assert!((stats.figures().rate_hz - 100.0).abs() < 0.01);
        // Values past the range are clamped, not lost.
        stats.record_cycle(u64::MAX, 0);
        assert_eq!(stats.figures().cycles, 151);
    }

    #[test]
    fn every_figure_is_within_one_percent_of_what_was_recorded() {
        for value_ns in [
            1u64,
            7,
            199,
            1_000,
            2_049,
            33_333,
            99_999,
            158_300,
            1_234_567,
            20_000_000,
            999_999_999,
        ] {
            let mut stats = LoopStats::new();
            stats.record_cycle(value_ns, value_ns);
            let figures = stats.figures();
            let recorded_us = value_ns as f32 / 1000.0;
            for (name, figure) in [
                ("wake p50", figures.wake_p50_us),
                ("wake p99", figures.wake_p99_us),
                ("wake max", figures.wake_max_us),
                ("exec p50", figures.exec_p50_us),
                ("exec p99", figures.exec_p99_us),
                ("exec max", figures.exec_max_us),
            ] {
                let error = (figure - recorded_us).abs() / recorded_us;
                assert!(
                    error <= 0.01,
                    "{name} {figure} µs for {recorded_us} µs recorded: {:.2} % off",
                    error * 100.0
                );
            }
        }
    }

    #[test]
    fn the_histograms_stay_small_enough_for_the_health_report_to_walk() {
        let stats = LoopStats::new();
        for histogram in [&stats.wake_ns, &stats.exec_ns] {
            // 4 bytes a count: 14 KiB, not the 100 KiB of three significant digits.
            assert!(
                histogram.distinct_values() <= 3584,
                "{}",
                histogram.distinct_values()
            );
        }
    }
}
