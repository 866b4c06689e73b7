//! Line-of-sight waypoint guidance (Eq. 46-47) with the cross-track term (Eq. 50-51).
//!
//! Positions are NED (north x, east y, metres); headings are from north, clockwise positive
//! (towards east), in (−π, π]. The cross-track error ε is positive when the vehicle is to the
//! right (starboard side) of the track, looking along the track, so `−atan(ε/ρ)` steers back
//! to port.

use crate::angle::wrap_pi;
use crate::error::ConfigError;
use crate::mission::Mission;
use serde::{Deserialize, Serialize};

/// LOS parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LosConfig {
    /// ρ0 for waypoints that do not give one (m): 1 m (the sea trial; "vehicle length as a
    /// guide").
    pub acceptance_radius_m: f64,
    /// ρ, distance to the dead-reckoning point along the track (m): 6 m (obstacle runs).
    pub lookahead_m: f64,
    /// Add `−atan(ε/ρ)` (Eq. 51) to the LOS heading error.
    pub cross_track: bool,
    /// Also switch to the next waypoint when the vehicle has passed the current one along its
    /// leg (the along-track distance to go is ≤ 0) within this distance of it (m): 8*; 0 keeps
    /// Eq. 47's circle alone. A waypoint inside the turning circle cannot be captured with a
    /// small ρ0: pure pursuit then orbits it for good (seen with ρ0 = 1 m at 1.5 m/s, whose
    /// tightest turn is about 3.4 m in radius). Counted apart as `passed`.
    pub pass_radius_m: f64,
}

impl Default for LosConfig {
    fn default() -> Self {
        Self {
            acceptance_radius_m: 1.0,
            lookahead_m: 6.0,
            cross_track: true,
            pass_radius_m: 8.0,
        }
    }
}

impl LosConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.acceptance_radius_m.is_finite() && self.acceptance_radius_m > 0.0) {
            return Err(ConfigError::Invalid {
                field: "los.acceptance_radius_m",
                why: "must be > 0",
            });
        }
        if !(self.lookahead_m.is_finite() && self.lookahead_m > 0.0) {
            return Err(ConfigError::Invalid {
                field: "los.lookahead_m",
                why: "must be > 0",
            });
        }
        if !(self.pass_radius_m.is_finite() && self.pass_radius_m >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "los.pass_radius_m",
                why: "must be ≥ 0",
            });
        }
        Ok(())
    }
}

/// Eq. 46 with the quadrant check: the bearing from the vehicle to the waypoint,
/// `atan2(y_d − y, x_d − x)`, in (−π, π].
pub fn los_heading(north_m: f64, east_m: f64, wp_north_m: f64, wp_east_m: f64) -> f64 {
    wrap_pi((wp_east_m - east_m).atan2(wp_north_m - north_m))
}

/// Eq. 47: inside the circle of acceptance.
pub fn within_acceptance(
    north_m: f64,
    east_m: f64,
    wp_north_m: f64,
    wp_east_m: f64,
    radius_m: f64,
) -> bool {
    let (dn, de) = (wp_north_m - north_m, wp_east_m - east_m);
    dn * dn + de * de <= radius_m * radius_m
}

/// Signed distance from the track `from → to` (positive to the right of it, looking from
/// `from` to `to`). Zero for a zero-length track.
pub fn cross_track_error(from: [f64; 2], to: [f64; 2], pos: [f64; 2]) -> f64 {
    let (tn, te) = (to[0] - from[0], to[1] - from[1]);
    let len = (tn * tn + te * te).sqrt();
    if len < 1e-9 {
        return 0.0;
    }
    let (pn, pe) = (pos[0] - from[0], pos[1] - from[1]);
    // z of track × position: positive when pos is clockwise (right) of the track in NED.
    (tn * pe - te * pn) / len
}

/// The guidance result for one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LosOutput {
    /// ψ_WP of Eq. 46 (rad).
    pub heading_wp_rad: f64,
    /// ε (m), positive right of the track.
    pub cross_track_m: f64,
    /// `−atan(ε/ρ)` (rad), zero when disabled.
    pub cross_track_term_rad: f64,
    /// Horizontal distance to the current waypoint (m), s(t) of Eq. 61.
    pub distance_m: f64,
    /// Index of the waypoint being tracked (the last one once complete).
    pub index: usize,
    /// Waypoints reached so far (captured in their circle or passed).
    pub reached: usize,
    /// Of those, passed along the leg outside the circle (`pass_radius_m`).
    pub passed: usize,
    /// A waypoint was reached this step.
    pub switched: bool,
    /// Every waypoint has been reached.
    pub complete: bool,
}

/// Mission progress: which waypoint, how many reached, where the current leg started.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LosGuidance {
    index: usize,
    reached: usize,
    passed: usize,
    leg_start: Option<[f64; 2]>,
}

impl LosGuidance {
    pub fn new() -> Self {
        Self::default()
    }

    /// Back to the first waypoint; the first leg starts where the vehicle is at the next update.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    pub fn index(&self) -> usize {
        self.index
    }

    /// Makes waypoint `index` the current one; its leg starts where the vehicle is at the next
    /// update. The count of waypoints reached stays.
    pub fn jump_to(&mut self, index: usize) {
        self.index = index;
        self.leg_start = None;
    }

    /// Takes up a mission where another process left it: tracking waypoint `index`, with
    /// `reached` and `passed` counted; the leg starts where the vehicle is at the next update.
    pub fn restore(&mut self, index: usize, reached: usize, passed: usize) {
        *self = Self {
            index,
            reached,
            passed: passed.min(reached),
            leg_start: None,
        };
    }

    pub fn reached(&self) -> usize {
        self.reached
    }

    /// Waypoints passed outside their circle ([`LosConfig::pass_radius_m`]).
    pub fn passed(&self) -> usize {
        self.passed
    }

    /// Start of the current leg (the previous waypoint, or where the mission was started).
    pub fn leg_start(&self) -> Option<[f64; 2]> {
        self.leg_start
    }

    /// One step: switch waypoints (Eq. 47), then the LOS heading (Eq. 46) and cross-track
    /// term (Eq. 51) towards the current one.
    pub fn update(
        &mut self,
        mission: &Mission,
        north_m: f64,
        east_m: f64,
        config: &LosConfig,
    ) -> LosOutput {
        let pos = [north_m, east_m];
        self.leg_start.get_or_insert(pos);
        let mut switched = false;
        while let Some(w) = mission.get(self.index) {
            let inside =
                within_acceptance(north_m, east_m, w.north_m, w.east_m, w.acceptance_radius_m);
            let passed = !inside
                && config.pass_radius_m > 0.0
                && within_acceptance(north_m, east_m, w.north_m, w.east_m, config.pass_radius_m)
                && self.leg_start.is_some_and(|from| {
                    // Along-track distance to go: (wp − pos) · (wp − from).
                    let (tn, te) = (w.north_m - from[0], w.east_m - from[1]);
                    (tn * tn + te * te) > 1e-12
                        && (w.north_m - north_m) * tn + (w.east_m - east_m) * te <= 0.0
                });
            if !(inside || passed) {
                break;
            }
            self.leg_start = Some([w.north_m, w.east_m]);
            self.index += 1;
            self.reached += 1;
            if passed {
                self.passed += 1;
            }
            switched = true;
        }
        let complete = !mission.is_empty() && self.index >= mission.len();
        let Some(w) = mission.get(self.index.min(mission.len().saturating_sub(1))) else {
            return LosOutput {
                complete,
                ..LosOutput::default()
            };
        };
        let heading_wp_rad = los_heading(north_m, east_m, w.north_m, w.east_m);
        let from = self.leg_start.unwrap_or(pos);
        let eps = if complete {
            0.0
        } else {
            cross_track_error(from, [w.north_m, w.east_m], pos)
        };
        let term = if config.cross_track && !complete {
            -(eps / config.lookahead_m).atan()
        } else {
            0.0
        };
        let (dn, de) = (w.north_m - north_m, w.east_m - east_m);
        LosOutput {
            heading_wp_rad,
            cross_track_m: eps,
            cross_track_term_rad: term,
            distance_m: (dn * dn + de * de).sqrt(),
            index: self.index.min(mission.len() - 1),
            reached: self.reached,
            passed: self.passed,
            switched,
            complete,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Waypoint;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    #[test]
    fn quadrants() {
        // NE, SE, SW, NW of the vehicle: 45°, 135°, −135°, −45°.
        let cases = [
            ((1.0, 1.0), FRAC_PI_4),
            ((-1.0, 1.0), 3.0 * FRAC_PI_4),
            ((-1.0, -1.0), -3.0 * FRAC_PI_4),
            ((1.0, -1.0), -FRAC_PI_4),
            ((0.0, 1.0), FRAC_PI_2),
            ((0.0, -1.0), -FRAC_PI_2),
            ((1.0, 0.0), 0.0),
            ((-1.0, 0.0), PI),
        ];
        for ((n, e), want) in cases {
            let got = los_heading(10.0, -5.0, 10.0 + 7.0 * n, -5.0 + 7.0 * e);
            assert!((got - want).abs() < 1e-12, "({n},{e}): {got} vs {want}");
        }
        // Just either side of due south: headings near ±π stay on the right side.
        assert!((los_heading(0.0, 0.0, -10.0, 1e-3) - PI).abs() < 1e-3);
        assert!((los_heading(0.0, 0.0, -10.0, -1e-3) + PI).abs() < 1e-3);
    }

    #[test]
    fn heading_error_wraps_near_pi() {
        // Heading 179°, waypoint at bearing −179°: error +2°, not −358°.
        let psi = 179f64.to_radians();
        let wp = los_heading(0.0, 0.0, -10.0, -10.0 * 1f64.to_radians().tan());
        let err = crate::angle::angle_diff(wp, psi);
        assert!(
            (err - 2f64.to_radians()).abs() < 1e-9,
            "{}",
            err.to_degrees()
        );
    }

    #[test]
    fn cross_track_sign() {
        // Track north along the east = 0 line; vehicle 2 m east (right): ε = +2, term steers to port.
        assert!((cross_track_error([0.0, 0.0], [10.0, 0.0], [5.0, 2.0]) - 2.0).abs() < 1e-12);
        assert!((cross_track_error([0.0, 0.0], [10.0, 0.0], [5.0, -2.0]) + 2.0).abs() < 1e-12);
        // Track east: right of it is south.
        assert!((cross_track_error([0.0, 0.0], [0.0, 10.0], [-3.0, 4.0]) - 3.0).abs() < 1e-12);
        assert_eq!(cross_track_error([1.0, 1.0], [1.0, 1.0], [5.0, 5.0]), 0.0);
        let mission = Mission::new(&[
            Waypoint::at_depth(0.0, 0.0, 1.0, 1.5, 1.0),
            Waypoint::at_depth(100.0, 0.0, 1.0, 1.5, 1.0),
        ])
        .unwrap();
        let mut g = LosGuidance::new();
        let cfg = LosConfig::default();
        g.update(&mission, 0.0, 0.0, &cfg); // reaches waypoint 0
        let out = g.update(&mission, 50.0, 6.0, &cfg);
        assert_eq!(out.index, 1);
        assert!((out.cross_track_m - 6.0).abs() < 1e-12);
        assert!(
            (out.cross_track_term_rad + FRAC_PI_4).abs() < 1e-12,
            "−atan(6/6) = −45°"
        );
    }

    #[test]
    fn a_waypoint_passed_along_its_leg_is_reached_but_counted_apart() {
        let mission = Mission::new(&[
            Waypoint::at_depth(20.0, 0.0, 1.0, 1.5, 1.0),
            Waypoint::at_depth(20.0, 20.0, 1.0, 1.5, 1.0),
        ])
        .unwrap();
        let cfg = LosConfig::default();
        let mut g = LosGuidance::new();
        g.update(&mission, 0.0, 0.0, &cfg);
        // 3 m abeam, not yet past: still the first waypoint.
        let out = g.update(&mission, 19.5, 3.0, &cfg);
        assert_eq!((out.index, out.reached), (0, 0));
        // Past it along the leg, 3 m off: switched, counted as passed.
        let out = g.update(&mission, 20.5, 3.0, &cfg);
        assert_eq!((out.index, out.reached, out.passed), (1, 1, 1));
        assert_eq!(g.leg_start(), Some([20.0, 0.0]));
        // Eq. 47 alone: no switch outside the circle.
        let strict = LosConfig {
            pass_radius_m: 0.0,
            ..cfg
        };
        let mut g = LosGuidance::new();
        g.update(&mission, 0.0, 0.0, &strict);
        let out = g.update(&mission, 20.5, 3.0, &strict);
        assert_eq!((out.index, out.reached), (0, 0));
        // Far past (beyond pass_radius_m): not switched either.
        let mut g = LosGuidance::new();
        g.update(&mission, 0.0, 0.0, &cfg);
        assert_eq!(g.update(&mission, 25.0, 9.0, &cfg).index, 0);
    }

    #[test]
    fn switching_at_the_acceptance_radius_on_the_square() {
        // The sea-trial square (0,0), (0,12), (12,12), (12,0), ρ0 = 1 m, started 5 m south-west.
        let wps: Vec<Waypoint> = [(0.0, 0.0), (0.0, 12.0), (12.0, 12.0), (12.0, 0.0)]
            .iter()
            .map(|&(n, e)| Waypoint::at_depth(n, e, 1.0, 1.5, 1.0))
            .collect();
        let mission = Mission::new(&wps).unwrap();
        let cfg = LosConfig::default();
        let mut g = LosGuidance::new();
        let out = g.update(&mission, -5.0, -5.0, &cfg);
        assert_eq!((out.index, out.reached, out.switched), (0, 0, false));
        assert!((out.heading_wp_rad - FRAC_PI_4).abs() < 1e-12);
        assert_eq!(g.leg_start(), Some([-5.0, -5.0]));
        // 1.001 m away: not yet; exactly at 1 m: switch.
        let out = g.update(&mission, -1.001, 0.0, &cfg);
        assert_eq!(out.index, 0);
        let out = g.update(&mission, -1.0, 0.0, &cfg);
        assert_eq!((out.index, out.reached, out.switched), (1, 1, true));
        assert!((out.heading_wp_rad - (12f64).atan2(1.0)).abs() < 1e-12);
        assert_eq!(g.leg_start(), Some([0.0, 0.0]));
        for (n, e, idx) in [(0.5, 11.5, 2), (11.6, 12.3, 3)] {
            let out = g.update(&mission, n, e, &cfg);
            assert_eq!((out.index, out.reached), (idx, idx));
            assert!(!out.complete);
        }
        let out = g.update(&mission, 12.0, 0.9, &cfg);
        assert!(out.complete && out.reached == 4 && out.index == 3);
        assert_eq!(out.cross_track_term_rad, 0.0);
        g.reset();
        assert_eq!((g.index(), g.reached()), (0, 0));
        // Empty mission: nothing to do, not "complete".
        let out = LosGuidance::new().update(&Mission::empty(), 0.0, 0.0, &cfg);
        assert!(!out.complete);
    }
}
