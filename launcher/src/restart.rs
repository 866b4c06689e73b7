//! When to restart a service that ended: the policy, exponential backoff, and the intensity
//! limit. Pure logic, no clock: times come in as arguments. The settings are validated with
//! the config ([`StackSettings::validate`]); the arithmetic saturates all the same.

use crate::config::{RestartPolicy, StackSettings};
use std::collections::VecDeque;

/// What to do with a service that ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// Start it again at this time (CLOCK_MONOTONIC ns).
    RestartAt(u64),
    /// Give up: it is `failed`.
    Fail(String),
    /// It ended as its policy allows: it is `stopped`.
    Stop,
}

/// Restart history of one service.
#[derive(Debug, Clone)]
pub struct RestartTracker {
    settings: StackSettings,
    recent_restarts_ns: VecDeque<u64>,
    next_backoff_ns: u64,
    total_restarts: u32,
}

impl RestartTracker {
    pub fn new(settings: &StackSettings) -> Self {
        Self {
            settings: settings.clone(),
            recent_restarts_ns: VecDeque::new(),
            next_backoff_ns: settings.backoff_initial_ms.saturating_mul(1_000_000),
            total_restarts: 0,
        }
    }

    /// Restarts so far.
    pub fn total_restarts(&self) -> u32 {
        self.total_restarts
    }

    /// Decides what follows an end at `now_ns` of a run that lasted `ran_for_ns`. `failure` is
    /// a non-zero exit, a signal, or a hang.
    pub fn on_end(
        &mut self,
        now_ns: u64,
        ran_for_ns: u64,
        failure: bool,
        policy: RestartPolicy,
    ) -> Decision {
        match policy {
            RestartPolicy::Never if failure => {
                return Decision::Fail("it failed and its restart policy is `never`".into());
            }
            RestartPolicy::Never => return Decision::Stop,
            RestartPolicy::OnFailure if !failure => return Decision::Stop,
            _ => {}
        }
        let ms = 1_000_000;
        if ran_for_ns >= self.settings.backoff_reset_ms.saturating_mul(ms) {
            self.next_backoff_ns = self.settings.backoff_initial_ms.saturating_mul(ms);
        }
        let window_ns = self.settings.restart_window_ms.saturating_mul(ms);
        while self
            .recent_restarts_ns
            .front()
            .is_some_and(|&t| now_ns.saturating_sub(t) > window_ns)
        {
            self.recent_restarts_ns.pop_front();
        }
        if self.recent_restarts_ns.len() >= self.settings.max_restarts as usize {
            return Decision::Fail(format!(
                "restart intensity exceeded: {} restarts within {} s",
                self.recent_restarts_ns.len(),
                self.settings.restart_window_ms as f64 / 1000.0
            ));
        }
        self.recent_restarts_ns.push_back(now_ns);
        self.total_restarts += 1;
        let delay = self.next_backoff_ns;
        self.next_backoff_ns = delay
            .saturating_mul(2)
            .min(self.settings.backoff_max_ms.saturating_mul(ms));
        Decision::RestartAt(now_ns.saturating_add(delay))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn backs_off_exponentially_then_fails_past_the_intensity_limit() {
        let mut tracker = RestartTracker::new(&StackSettings::default());
        let mut now = 1000 * MS;
        let mut delays = Vec::new();
        for _ in 0..5 {
            match tracker.on_end(now, 10 * MS, true, RestartPolicy::Always) {
                Decision::RestartAt(at) => {
                    delays.push((at - now) / MS);
                    now = at + 10 * MS;
                }
                other => panic!("expected a restart, got {other:?}"),
            }
        }
        assert_eq!(delays, [100, 200, 400, 800, 1600]);
        assert_eq!(tracker.total_restarts(), 5);
        assert!(matches!(
            tracker.on_end(now, 10 * MS, true, RestartPolicy::Always),
            Decision::Fail(reason) if reason.contains("5 restarts within 30 s")
        ));
    }

    #[test]
    fn backoff_is_capped_and_restarts_outside_the_window_do_not_count() {
        let settings = StackSettings {
            max_restarts: 3,
            restart_window_ms: 1000,
            ..StackSettings::default()
        };
        let mut tracker = RestartTracker::new(&settings);
        let mut now = 0;
        let mut last_delay = 0;
        for _ in 0..20 {
            now += 2000 * MS; // each end is outside the window of the previous restarts
            match tracker.on_end(now, 5 * MS, true, RestartPolicy::Always) {
                Decision::RestartAt(at) => last_delay = (at - now) / MS,
                other => panic!("expected a restart, got {other:?}"),
            }
        }
        assert_eq!(last_delay, 5000, "backoff is capped at 5 s");
        // A long run resets the backoff.
        match tracker.on_end(now + 60_000 * MS, 60_000 * MS, true, RestartPolicy::Always) {
            Decision::RestartAt(at) => assert_eq!(at - (now + 60_000 * MS), 100 * MS),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn policies_decide_which_ends_restart() {
        let mut tracker = RestartTracker::new(&StackSettings::default());
        assert_eq!(
            tracker.on_end(0, 0, false, RestartPolicy::OnFailure),
            Decision::Stop
        );
        assert!(matches!(
            tracker.on_end(0, 0, true, RestartPolicy::OnFailure),
            Decision::RestartAt(_)
        ));
        assert!(matches!(
            tracker.on_end(0, 0, false, RestartPolicy::Always),
            Decision::RestartAt(_)
        ));
        assert_eq!(
            tracker.on_end(0, 0, false, RestartPolicy::Never),
            Decision::Stop
        );
        assert!(matches!(
            tracker.on_end(0, 0, true, RestartPolicy::Never),
            Decision::Fail(_)
        ));
    }
}
