//! The filter's recent past: what the IMU steps alone did to the state, step by step, so that
//! an aid stamped before the newest IMU sample is predicted from the state at its own time. A
//! GPS fix on a 9600-baud NMEA line reaches the filter some 0.3 s after its epoch; on a hull
//! rolling at 1 rad/s its antenna's lever-arm velocity changes by 0.1 m/s in that time, ten
//! times the velocity's σ.
//!
//! The past is kept relative to now (sums of the propagation's changes), so the corrections
//! that aids make to the newest state carry over to the past one as they are: the error state
//! is taken to be the same over the delay, but for the terms [`Past`] names.

use nalgebra::{UnitQuaternion, Vector3};

/// IMU steps kept: 0.64 s at 100 Hz, beyond the aids' `max_age_s` (0.5 s).
pub(super) const HISTORY_CAPACITY: usize = 64;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    stamp_ns: u64,
    /// Sums, since the history started, of what propagation changed.
    velocity_sum: Vector3<f64>,
    position_sum: Vector3<f64>,
    /// Product of the body rotations (body at start → body at this step).
    rotation: UnitQuaternion<f64>,
    /// The gyro's reading at this step (bias not removed), rad/s.
    rate: Vector3<f64>,
}

const EMPTY: Entry = Entry {
    stamp_ns: 0,
    velocity_sum: Vector3::new(0.0, 0.0, 0.0),
    position_sum: Vector3::new(0.0, 0.0, 0.0),
    rotation: UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
    rate: Vector3::new(0.0, 0.0, 0.0),
};

/// A ring of the newest IMU steps; no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct History {
    entries: [Entry; HISTORY_CAPACITY],
    /// Index of the newest entry.
    head: usize,
    len: usize,
}

/// The state at a past time, relative to the newest: `v_then = v_now − velocity_change`,
/// `p_then = p_now − position_change`, `C_then = C_now · rotation_sinceᵀ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Past {
    /// From the step taken for "then" to the newest (s); ≥ 0.
    pub dt_s: f64,
    pub velocity_change: Vector3<f64>,
    pub position_change: Vector3<f64>,
    /// Body then → body now.
    pub rotation_since: UnitQuaternion<f64>,
    /// The gyro's reading then (bias not removed), rad/s.
    pub rate: Vector3<f64>,
}

impl Default for History {
    fn default() -> Self {
        Self::new()
    }
}

impl History {
    pub const fn new() -> Self {
        Self {
            entries: [EMPTY; HISTORY_CAPACITY],
            head: 0,
            len: 0,
        }
    }

    /// One IMU step at `stamp_ns`: propagation changed the velocity by `velocity_change`, the
    /// position by `position_change`, and turned the body by `body_rotation` (body before →
    /// body after); the gyro read `rate`.
    pub fn push(
        &mut self,
        stamp_ns: u64,
        velocity_change: Vector3<f64>,
        position_change: Vector3<f64>,
        body_rotation: UnitQuaternion<f64>,
        rate: Vector3<f64>,
    ) {
        let previous = if self.len == 0 {
            EMPTY
        } else {
            self.entries[self.head]
        };
        let entry = Entry {
            stamp_ns,
            velocity_sum: previous.velocity_sum + velocity_change,
            position_sum: previous.position_sum + position_change,
            rotation: UnitQuaternion::new_normalize(
                *(previous.rotation * body_rotation).quaternion(),
            ),
            rate,
        };
        self.head = (self.head + 1) % HISTORY_CAPACITY;
        self.entries[self.head] = entry;
        self.len = (self.len + 1).min(HISTORY_CAPACITY);
    }

    /// The step at or just before `stamp_ns` (the oldest kept if it is older still), relative
    /// to the newest; `None` before the first step.
    pub fn at(&self, stamp_ns: u64) -> Option<Past> {
        if self.len == 0 {
            return None;
        }
        let newest = self.entries[self.head];
        let mut then = newest;
        for back in 0..self.len {
            then = self.entries[(self.head + HISTORY_CAPACITY - back) % HISTORY_CAPACITY];
            if then.stamp_ns <= stamp_ns {
                break;
            }
        }
        Some(Past {
            dt_s: newest.stamp_ns.saturating_sub(then.stamp_ns) as f64 * 1e-9,
            velocity_change: newest.velocity_sum - then.velocity_sum,
            position_change: newest.position_sum - then.position_sum,
            rotation_since: then.rotation.inverse() * newest.rotation,
            rate: then.rate,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turn(z_rad: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.0, 0.0, z_rad)
    }

    #[test]
    fn the_past_is_the_sum_of_the_steps_since_it() {
        let mut h = History::new();
        assert!(h.at(0).is_none());
        for k in 1..=10u64 {
            let x = k as f64;
            h.push(
                k * 10,
                Vector3::new(x, 0.0, 0.0),
                Vector3::new(0.0, x, 0.0),
                turn(0.1),
                Vector3::new(x, 0.0, 0.0),
            );
        }
        // Stamp 75 falls between steps 7 and 8: step 7 is "then".
        let past = h.at(75).unwrap();
        assert!((past.dt_s - 30e-9).abs() < 1e-18);
        assert_eq!(
            past.velocity_change,
            Vector3::new(8.0 + 9.0 + 10.0, 0.0, 0.0)
        );
        assert_eq!(past.position_change, Vector3::new(0.0, 27.0, 0.0));
        assert!(past.rotation_since.angle_to(&turn(0.3)) < 1e-12);
        assert_eq!(past.rate, Vector3::new(7.0, 0.0, 0.0));
        // Newer than the newest: nothing has changed since.
        let now = h.at(1000).unwrap();
        assert_eq!(now.dt_s, 0.0);
        assert_eq!(now.velocity_change, Vector3::zeros());
        // Older than the oldest kept: the oldest.
        let oldest = h.at(0).unwrap();
        assert_eq!(oldest.rate, Vector3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn the_ring_keeps_its_newest_steps() {
        let mut h = History::new();
        for k in 1..=(HISTORY_CAPACITY as u64 + 20) {
            h.push(
                k,
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::zeros(),
                UnitQuaternion::identity(),
                Vector3::new(k as f64, 0.0, 0.0),
            );
        }
        let oldest = h.at(0).unwrap();
        assert_eq!(oldest.rate.x, 21.0);
        assert_eq!(oldest.velocity_change.x, (HISTORY_CAPACITY - 1) as f64);
    }
}
