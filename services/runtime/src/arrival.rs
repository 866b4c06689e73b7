//! When the next sample of a steady input is due: what a data-triggered loop's early wake
//! (`--prewake-us`, [`crate::Service::run_triggered`]) aims at. Pure arithmetic, no clock.
//!
//! The input's period is a running mean of the intervals between samples (gain 1/32), and its
//! phase follows the samples on a grid: a sample later than predicted (by at most a quarter of
//! the period) moves the grid only a sixteenth of its lateness later, so one late sample does
//! not make the next, back on time, come before the early wake (1 ms late moves the next
//! prediction 94 µs); a sample earlier than predicted, or much later, sets the grid to itself. A simulated device that sends every 10 ms on a 1 kHz
//! tick, one tick late now and then, is on time for this prediction where "the last sample plus
//! the last interval" came a tick early after each late one.

/// Predicts the next sample's send time from the ones seen.
#[derive(Debug, Clone, Copy)]
pub struct ArrivalPredictor {
    /// Intervals outside `(min_interval_ns, max_interval_ns]` do not count towards the period.
    min_interval_ns: u64,
    max_interval_ns: u64,
    last_sent_ns: Option<u64>,
    period_ns: Option<u64>,
    next_due_ns: Option<u64>,
}

impl ArrivalPredictor {
    /// A predictor that takes only intervals in `(min_interval_ns, max_interval_ns]` as the
    /// input's period (shorter: two samples of one burst; longer: a gap).
    pub fn new(min_interval_ns: u64, max_interval_ns: u64) -> Self {
        Self {
            min_interval_ns,
            max_interval_ns,
            last_sent_ns: None,
            period_ns: None,
            next_due_ns: None,
        }
    }

    /// Takes a sample sent at `sent_ns`; returns when the next one is due, once the period is
    /// known (from the second sample on).
    pub fn on_sample(&mut self, sent_ns: u64) -> Option<u64> {
        if let Some(last) = self.last_sent_ns {
            let interval = sent_ns.saturating_sub(last);
            if interval > self.min_interval_ns && interval <= self.max_interval_ns {
                self.period_ns = Some(match self.period_ns {
                    None => interval,
                    Some(period) => {
                        let step = (interval as i128 - period as i128) / 32;
                        (period as i128 + step).max(1) as u64
                    }
                });
            }
        }
        self.last_sent_ns = Some(sent_ns);
        let period = self.period_ns?;
        let anchor = match self.next_due_ns {
            Some(due) if sent_ns > due && sent_ns - due <= period / 4 => due + (sent_ns - due) / 16,
            _ => sent_ns,
        };
        self.next_due_ns = Some(anchor.saturating_add(period));
        self.next_due_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn predictor() -> ArrivalPredictor {
        ArrivalPredictor::new(400_000, 20 * MS)
    }

    /// A predictor that has seen samples at 0, 10, …, 90 ms: the next is due at 100 ms.
    fn on_the_10_ms_grid() -> ArrivalPredictor {
        let mut p = predictor();
        for k in 0..10 {
            p.on_sample(k * 10 * MS);
        }
        p
    }

    #[test]
    fn a_steady_input_is_predicted_one_period_on() {
        let mut p = predictor();
        assert_eq!(p.on_sample(100 * MS), None);
        assert_eq!(p.on_sample(110 * MS), Some(120 * MS));
        assert_eq!(p.on_sample(120 * MS), Some(130 * MS));
    }

    #[test]
    fn after_a_late_sample_the_next_on_time_one_is_not_early() {
        let mut p = on_the_10_ms_grid();
        // One tick (1 ms) late, then back on the 10 ms grid.
        let after_late = p.on_sample(101 * MS).unwrap();
        // The grid moves a sixteenth of the lateness, the period a thirty-second: 94 µs in all,
        // so the on-time sample at 110 ms comes after an early wake 200 µs before the
        // prediction.
        assert!(
            after_late > 110 * MS && after_late < 110 * MS + 100_000,
            "{after_late}"
        );
        let next = p.on_sample(110 * MS).unwrap();
        assert!(next > 119 * MS && next < 121 * MS, "{next}");
    }

    #[test]
    fn an_early_sample_resets_the_grid_to_itself() {
        let mut p = on_the_10_ms_grid();
        let next = p.on_sample(97 * MS).unwrap();
        assert!(next > 106 * MS && next < 107 * MS, "{next}");
    }

    #[test]
    fn a_much_later_sample_resets_the_grid_too() {
        let mut p = on_the_10_ms_grid();
        // 4 ms late: over a quarter of the period.
        let next = p.on_sample(104 * MS).unwrap();
        assert!(next >= 114 * MS, "{next}");
    }

    #[test]
    fn intervals_out_of_range_leave_the_period_alone() {
        let mut p = predictor();
        p.on_sample(0);
        p.on_sample(10 * MS);
        // Two at once (a burst): the period stays 10 ms, the grid follows the later one.
        assert_eq!(p.on_sample(20 * MS), Some(30 * MS));
        assert_eq!(p.on_sample(20 * MS + 100_000), Some(30 * MS + 100_000));
        // A gap longer than the deadline: not a period either.
        assert_eq!(p.on_sample(60 * MS), Some(70 * MS));
        // No period at all before two samples in range.
        let mut q = predictor();
        q.on_sample(0);
        assert_eq!(q.on_sample(100_000), None);
        assert_eq!(q.on_sample(30 * MS), None);
    }
}
