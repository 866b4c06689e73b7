//! What `auv run` measures while a mission flies: pure accumulators fed with bus samples.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of a latency (µs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    pub samples: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// A latency histogram, 1 ns to 10 s.
#[derive(Debug, Clone)]
pub struct Latency {
    histogram: Histogram<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        let mut histogram =
            Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("constant bounds are valid");
        histogram.auto(false);
        Self { histogram }
    }
}

impl Latency {
    pub fn record_ns(&mut self, ns: u64) {
        self.histogram
            .saturating_record(ns.clamp(1, 10_000_000_000));
    }

    pub fn percentiles_us(&self) -> Percentiles {
        let h = &self.histogram;
        if h.is_empty() {
            return Percentiles::default();
        }
        let us = |ns: u64| (ns as f64 / 100.0).round() / 10.0;
        Percentiles {
            samples: h.len(),
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
        }
    }
}

/// Distance from `p` to the segment `a`–`b` (horizontal, m).
pub fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (cx, cy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt()
}

/// The mission's figures as it flies.
#[derive(Debug, Clone)]
pub struct MissionMetrics {
    waypoints: Vec<[f64; 2]>,
    start: Option<[f64; 2]>,
    pub max_cross_track_m: f64,
    pub min_obstacle_clearance_m: f64,
    nav_error_sum_m2: f64,
    nav_error_samples: u64,
    pub max_nav_error_m: f64,
    pub e2e: Latency,
    /// The faults injected during the mission, in order.
    pub faults: Vec<InjectedFault>,
}

/// A fault injected during a run, from `fault/injected`, for the summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InjectedFault {
    /// Seconds after the mission started.
    pub t_s: f64,
    pub fault: &'static str,
    pub target: String,
    /// The target service's pid at the injection (0 for a simulated device).
    pub target_pid: u32,
    /// 0: until cleared (or not timed).
    pub duration_s: f64,
    pub value: f64,
}

impl MissionMetrics {
    pub fn new(waypoints: Vec<[f64; 2]>) -> Self {
        Self {
            waypoints,
            start: None,
            max_cross_track_m: 0.0,
            min_obstacle_clearance_m: f64::INFINITY,
            nav_error_sum_m2: 0.0,
            nav_error_samples: 0,
            max_nav_error_m: 0.0,
            e2e: Latency::default(),
            faults: Vec::new(),
        }
    }

    /// An injection seen at `t_s` after the mission started.
    pub fn on_fault(&mut self, t_s: f64, fault: &ipc_types::FaultInjection) {
        self.faults.push(InjectedFault {
            t_s: (t_s * 1000.0).round() / 1000.0,
            fault: fault.kind.name(),
            target: fault.target.as_str().to_owned(),
            target_pid: fault.target_pid,
            duration_s: fault.duration_s,
            value: fault.value,
        });
    }

    /// A true position while tracking waypoint `index` (the leg from the previous waypoint, or
    /// from where the mission started).
    pub fn on_truth(&mut self, north_east: [f64; 2], tracking: usize, nearest_obstacle_m: f64) {
        let start = *self.start.get_or_insert(north_east);
        if let Some(&to) = self.waypoints.get(tracking) {
            let from = if tracking == 0 {
                start
            } else {
                self.waypoints[tracking - 1]
            };
            self.max_cross_track_m = self
                .max_cross_track_m
                .max(distance_to_segment(north_east, from, to));
        }
        if nearest_obstacle_m.is_finite() {
            self.min_obstacle_clearance_m = self.min_obstacle_clearance_m.min(nearest_obstacle_m);
        }
    }

    /// The estimate against the truth at (nearly) the same instant.
    pub fn on_nav(&mut self, estimate_ned: [f64; 3], truth_ned: [f64; 3]) {
        let error2: f64 = (0..3)
            .map(|i| (estimate_ned[i] - truth_ned[i]).powi(2))
            .sum();
        if error2.is_finite() {
            self.nav_error_sum_m2 += error2;
            self.nav_error_samples += 1;
            self.max_nav_error_m = self.max_nav_error_m.max(error2.sqrt());
        }
    }

    pub fn nav_error_rms_m(&self) -> f64 {
        if self.nav_error_samples == 0 {
            f64::NAN
        } else {
            (self.nav_error_sum_m2 / self.nav_error_samples as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_track_is_measured_from_the_leg_being_flown() {
        let mut m = MissionMetrics::new(vec![[0.0, 10.0], [10.0, 10.0]]);
        m.on_truth([0.0, 0.0], 0, f64::INFINITY); // start
        m.on_truth([1.0, 5.0], 0, 7.5); // 1 m off the leg (0,0)→(0,10)
        assert!((m.max_cross_track_m - 1.0).abs() < 1e-12);
        m.on_truth([5.0, 12.0], 1, 3.0); // 2 m off the leg (0,10)→(10,10)
        assert!((m.max_cross_track_m - 2.0).abs() < 1e-12);
        assert_eq!(m.min_obstacle_clearance_m, 3.0);
    }

    #[test]
    fn nav_error_rms_and_latency_percentiles() {
        let mut m = MissionMetrics::new(vec![]);
        m.on_nav([3.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
        m.on_nav([0.0, 4.0, 0.0], [0.0, 0.0, 0.0]);
        assert!((m.nav_error_rms_m() - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(m.max_nav_error_m, 4.0);
        for us in 1..=1000u64 {
            m.e2e.record_ns(us * 1000);
        }
        let p = m.e2e.percentiles_us();
        assert_eq!(p.samples, 1000);
        assert!((p.p50 - 500.0).abs() < 1.0 && (p.max - 1000.0).abs() < 1.0);
    }

    #[test]
    fn segment_distance_handles_the_ends_and_a_point_segment() {
        assert!((distance_to_segment([-3.0, 0.0], [0.0, 0.0], [10.0, 0.0]) - 3.0).abs() < 1e-12);
        assert!((distance_to_segment([13.0, 4.0], [0.0, 0.0], [10.0, 0.0]) - 5.0).abs() < 1e-12);
        assert!((distance_to_segment([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]) - 5.0).abs() < 1e-12);
    }
}
