//! Horizontal obstacle avoidance (Eq. 52-55) and the speed command (Eq. 61-62).

use crate::angle::KNOT_MPS;
use crate::error::ConfigError;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_6;

/// Contacts one sonar picture holds (`ipc_types::sensors::SonarContacts::CAPACITY`).
pub const CONTACT_CAPACITY: usize = 64;

/// One sonar contact, in body axes (the conventions of `ipc_types::sensors::SonarContact`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SonarContact {
    /// Slant range from the transducer (m).
    pub range_m: f64,
    /// Bearing (rad), positive to starboard, 0 ahead.
    pub bearing_rad: f64,
    /// Elevation (rad), positive **down**.
    pub elevation_rad: f64,
    /// Normalised echo strength, 0-1.
    pub strength: f64,
}

impl SonarContact {
    /// Depression below the horizontal in the vehicle's vertical plane: `elevation − θ`
    /// (the beam tilts up with the nose).
    pub fn depression_rad(&self, pitch_rad: f64) -> f64 {
        self.elevation_rad - pitch_rad
    }

    /// Horizontal distance and depth offset (m, down positive) of the echo from the vehicle.
    pub fn horizontal_and_down_m(&self, pitch_rad: f64) -> (f64, f64) {
        let d = self.depression_rad(pitch_rad);
        (self.range_m * d.cos(), self.range_m * d.sin())
    }

    fn usable(&self, min_strength: f64) -> bool {
        self.range_m.is_finite()
            && self.range_m > 0.0
            && self.bearing_rad.is_finite()
            && self.elevation_rad.is_finite()
            && self.strength.is_finite()
            && self.strength >= min_strength
    }
}

/// A fixed-capacity set of contacts (one sonar picture).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarContacts {
    contacts: [SonarContact; CONTACT_CAPACITY],
    len: usize,
}

impl Default for SonarContacts {
    fn default() -> Self {
        Self {
            contacts: [SonarContact::default(); CONTACT_CAPACITY],
            len: 0,
        }
    }
}

impl SonarContacts {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends; false when full.
    pub fn push(&mut self, c: SonarContact) -> bool {
        if self.len >= CONTACT_CAPACITY {
            return false;
        }
        self.contacts[self.len] = c;
        self.len += 1;
        true
    }

    pub fn as_slice(&self) -> &[SonarContact] {
        &self.contacts[..self.len]
    }
}

/// MATLAB fuzzy toolbox `gaussmf(x, [sigma c])`: `exp(−(x − c)² / (2σ²))` (Eq. 52).
/// σ = 0 gives the crisp limit (1 at x = c, else 0).
pub fn gaussmf(x: f64, sigma: f64, c: f64) -> f64 {
    if sigma == 0.0 {
        return if x == c { 1.0 } else { 0.0 };
    }
    (-(x - c).powi(2) / (2.0 * sigma * sigma)).exp()
}

/// MATLAB fuzzy toolbox `zmf(x, [a b])` (Eq. 53): 1 for x ≤ a; `1 − 2((x − a)/(b − a))²` up to
/// (a + b)/2; `2((x − b)/(b − a))²` up to b; 0 for x ≥ b. For a ≥ b, as `zmf.m` does, a step:
/// 1 for x ≤ (a + b)/2, else 0.
pub fn zmf(x: f64, a: f64, b: f64) -> f64 {
    if a >= b {
        return if x <= (a + b) / 2.0 { 1.0 } else { 0.0 };
    }
    let mid = (a + b) / 2.0;
    if x <= a {
        1.0
    } else if x <= mid {
        1.0 - 2.0 * ((x - a) / (b - a)).powi(2)
    } else if x <= b {
        2.0 * ((x - b) / (b - a)).powi(2)
    } else {
        0.0
    }
}

/// Horizontal avoidance parameters (Eq. 52-55).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HorizontalAvoidanceConfig {
    pub enabled: bool,
    /// gaussmf σ on the bearing (rad): 20°.
    pub bearing_sigma_rad: f64,
    /// gaussmf centre c (rad): 0.
    pub bearing_center_rad: f64,
    /// zmf a on the range (m): 15.
    pub range_a_m: f64,
    /// zmf b on the range (m): 50.
    pub range_b_m: f64,
    /// An object counts when w1·w2 ≥ this: 0.15.
    pub threshold: f64,
    /// Most heading one object contributes (rad): π/6.
    pub max_per_object_rad: f64,
    /// Only echoes within this depth of the vehicle are horizontal obstacles (m): 2 (keeps the
    /// seafloor out; not in the dissertation, whose horizontal sonar is two-dimensional).
    pub depth_band_m: f64,
    /// Echoes weaker than this are ignored: 0.
    pub min_strength: f64,
    /// The "hybrid block" of Fig. 5.4: while an obstacle is counted, and for
    /// `cross_track_holdoff_s` after the last one, the heading error leaves out the cross-track
    /// term, which would otherwise pull the vehicle back onto the track and into an obstacle
    /// that sits on it: true. False adds all three terms as Eq. 55 writes them.
    pub suspend_cross_track: bool,
    /// How long the cross-track term stays out after the last counted obstacle (s): 6 (about
    /// 9 m at 1.5 m/s, until the obstacle is abeam; chosen, not from the dissertation).
    pub cross_track_holdoff_s: f64,
}

impl Default for HorizontalAvoidanceConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            bearing_sigma_rad: 20f64.to_radians(),
            bearing_center_rad: 0.0,
            range_a_m: 15.0,
            range_b_m: 50.0,
            threshold: 0.15,
            max_per_object_rad: FRAC_PI_6,
            depth_band_m: 2.0,
            min_strength: 0.0,
            suspend_cross_track: true,
            cross_track_holdoff_s: 6.0,
        }
    }
}

impl HorizontalAvoidanceConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ok = self.bearing_sigma_rad.is_finite()
            && self.bearing_sigma_rad > 0.0
            && self.bearing_center_rad.is_finite()
            && self.range_a_m.is_finite()
            && self.range_b_m.is_finite()
            && self.range_a_m < self.range_b_m
            && self.threshold.is_finite()
            && self.threshold > 0.0
            && self.max_per_object_rad.is_finite()
            && self.max_per_object_rad >= 0.0
            && self.depth_band_m > 0.0
            && self.min_strength.is_finite()
            && self.cross_track_holdoff_s.is_finite()
            && self.cross_track_holdoff_s >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                field: "horizontal_avoidance",
                why: "need σ > 0, range_a_m < range_b_m, threshold > 0, depth_band_m > 0, holdoff ≥ 0",
            })
        }
    }

    /// `w1 · w2` for one contact (Eq. 52-53).
    pub fn weight(&self, range_m: f64, bearing_rad: f64) -> f64 {
        gaussmf(bearing_rad, self.bearing_sigma_rad, self.bearing_center_rad)
            * zmf(range_m, self.range_a_m, self.range_b_m)
    }
}

/// The obstacle term of Eq. 54.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ObstacleTerm {
    /// ψ̄_oa (rad), added to the heading error (Eq. 55): positive turns to starboard.
    pub heading_rad: f64,
    /// n: contacts with w1·w2 ≥ threshold.
    pub count: usize,
    /// Σ w1 w2 / n over the counted contacts (0 when none), for Eq. 62.
    pub mean_weight: f64,
    /// Largest w1 w2 seen (counted or not).
    pub max_weight: f64,
}

impl ObstacleTerm {
    pub fn detected(&self) -> bool {
        self.count > 0
    }
}

/// Eq. 54: each counted contact pushes `min(π/6 · w1 w2, π/6)` away from its side (a contact to
/// starboard, bearing > 0, turns the bow to port; dead ahead or to port turns to starboard); the
/// average over the n counted contacts is ψ̄_oa.
pub fn obstacle_heading_term(
    contacts: &[SonarContact],
    pitch_rad: f64,
    config: &HorizontalAvoidanceConfig,
) -> ObstacleTerm {
    if !config.enabled {
        return ObstacleTerm::default();
    }
    let (mut sum_heading, mut sum_w, mut n, mut max_w) = (0.0, 0.0, 0usize, 0f64);
    for c in contacts.iter().take(CONTACT_CAPACITY) {
        if !c.usable(config.min_strength) {
            continue;
        }
        let (_, down) = c.horizontal_and_down_m(pitch_rad);
        if down.abs() > config.depth_band_m {
            continue;
        }
        let w = config.weight(c.range_m, c.bearing_rad);
        max_w = max_w.max(w);
        if w < config.threshold {
            continue;
        }
        let away = if c.bearing_rad > 0.0 { -1.0 } else { 1.0 };
        let mag = (FRAC_PI_6 * w).min(config.max_per_object_rad);
        sum_heading += away * mag;
        sum_w += w;
        n += 1;
    }
    if n == 0 {
        return ObstacleTerm {
            max_weight: max_w,
            ..ObstacleTerm::default()
        };
    }
    ObstacleTerm {
        heading_rad: sum_heading / n as f64,
        count: n,
        mean_weight: sum_w / n as f64,
        max_weight: max_w,
    }
}

/// Speed command limits (Eq. 61-62).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedConfig {
    /// Upper limit with no obstacle (m/s): 5 kn.
    pub max_free_mps: f64,
    /// Upper limit when an obstacle is seen (m/s): 3 kn.
    pub max_obstacle_mps: f64,
    /// Lower limit (m/s): 0 kn.
    pub min_mps: f64,
    /// Also scale fixed-speed legs by `1 − Σw1w2/n` near obstacles (Eq. 62's factor) and cap
    /// them at `max_obstacle_mps`: false (section 6.5.1 flies at constant speed).
    pub slow_fixed_speed_near_obstacles: bool,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        Self {
            max_free_mps: 5.0 * KNOT_MPS,
            max_obstacle_mps: 3.0 * KNOT_MPS,
            min_mps: 0.0,
            slow_fixed_speed_near_obstacles: false,
        }
    }
}

impl SpeedConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.min_mps.is_finite()
            && self.min_mps >= 0.0
            && self.max_obstacle_mps >= self.min_mps
            && self.max_free_mps >= self.max_obstacle_mps
            && self.max_free_mps.is_finite()
        {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                field: "speed",
                why: "need 0 ≤ min_mps ≤ max_obstacle_mps ≤ max_free_mps",
            })
        }
    }

    /// A fixed leg speed, slowed near obstacles when configured.
    pub fn fixed_speed(&self, speed_mps: f64, obstacle: &ObstacleTerm) -> f64 {
        if self.slow_fixed_speed_near_obstacles && obstacle.detected() {
            (speed_mps * (1.0 - obstacle.mean_weight)).clamp(self.min_mps, self.max_obstacle_mps)
        } else {
            speed_mps.clamp(self.min_mps, self.max_free_mps)
        }
    }
}

/// Eq. 61 (no obstacle): `u_com = s / T_remaining`, in [0, 5 kn]; Eq. 62 (obstacle seen):
/// `u_com = s / T_remaining · (1 − Σ w1 w2 / n)`, in [0, 3 kn]. With no time left the upper limit
/// is commanded (late: hurry).
pub fn timed_arrival_speed(
    distance_m: f64,
    time_remaining_s: f64,
    obstacle: &ObstacleTerm,
    config: &SpeedConfig,
) -> f64 {
    let (factor, max) = if obstacle.detected() {
        (
            (1.0 - obstacle.mean_weight).clamp(0.0, 1.0),
            config.max_obstacle_mps,
        )
    } else {
        (1.0, config.max_free_mps)
    };
    let raw = if time_remaining_s > 0.0 {
        distance_m.max(0.0) / time_remaining_s
    } else {
        f64::INFINITY
    };
    let u = raw * factor;
    if u.is_nan() {
        config.min_mps
    } else {
        u.clamp(config.min_mps, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(range_m: f64, bearing_deg: f64) -> SonarContact {
        SonarContact {
            range_m,
            bearing_rad: bearing_deg.to_radians(),
            elevation_rad: 0.0,
            strength: 1.0,
        }
    }

    #[test]
    fn gaussmf_hand_values() {
        // σ = 20, c = 0 (degrees, as Fig. 5.6): exp(−x²/800).
        assert_eq!(gaussmf(0.0, 20.0, 0.0), 1.0);
        assert!((gaussmf(20.0, 20.0, 0.0) - (-0.5f64).exp()).abs() < 1e-15); // 0.60653
        assert!((gaussmf(-40.0, 20.0, 0.0) - (-2.0f64).exp()).abs() < 1e-15); // 0.13534
        assert!((gaussmf(60.0, 20.0, 0.0) - (-4.5f64).exp()).abs() < 1e-15); // 0.01111
        assert!((gaussmf(30.0, 20.0, 0.0) - 0.324652).abs() < 1e-6);
        // Units do not matter as long as they agree.
        let rad = gaussmf(20f64.to_radians(), 20f64.to_radians(), 0.0);
        assert!((rad - (-0.5f64).exp()).abs() < 1e-15);
        assert!((gaussmf(5.0, 2.0, 5.0) - 1.0).abs() < 1e-15);
        assert_eq!(gaussmf(1.0, 0.0, 1.0), 1.0);
    }

    #[test]
    fn zmf_hand_values() {
        // a = 15, b = 50, midpoint 32.5.
        assert_eq!(zmf(0.0, 15.0, 50.0), 1.0);
        assert_eq!(zmf(15.0, 15.0, 50.0), 1.0);
        // 20: 1 − 2 (5/35)² = 0.959184
        assert!((zmf(20.0, 15.0, 50.0) - (1.0 - 2.0 * (5.0f64 / 35.0).powi(2))).abs() < 1e-15);
        assert!((zmf(20.0, 15.0, 50.0) - 0.959184).abs() < 1e-6);
        assert!((zmf(32.5, 15.0, 50.0) - 0.5).abs() < 1e-15);
        // 40: 2 (10/35)² = 0.163265 ("approximately zero beyond 40 m" in the text).
        assert!((zmf(40.0, 15.0, 50.0) - 0.163265).abs() < 1e-6);
        assert_eq!(zmf(50.0, 15.0, 50.0), 0.0);
        assert_eq!(zmf(80.0, 15.0, 50.0), 0.0);
        // MATLAB's zmf doc example, [3 7] at 4: 1 − 2 (1/4)² = 0.875; at 6: 2 (1/4)² = 0.125.
        assert!((zmf(4.0, 3.0, 7.0) - 0.875).abs() < 1e-15);
        assert!((zmf(6.0, 3.0, 7.0) - 0.125).abs() < 1e-15);
        // Degenerate a ≥ b: a step at (a + b)/2.
        assert_eq!(zmf(4.9, 5.0, 5.0), 1.0);
        assert_eq!(zmf(5.1, 5.0, 5.0), 0.0);
        // Continuity at the midpoint and monotone decrease.
        let mut prev = 1.0;
        for i in 0..=700 {
            let y = zmf(i as f64 * 0.1, 15.0, 50.0);
            assert!(y <= prev + 1e-15);
            prev = y;
        }
    }

    #[test]
    fn threshold_cap_sign_and_average() {
        let cfg = HorizontalAvoidanceConfig::default();
        // 10 m dead ahead: w = 1 → counted, turns to starboard by the full π/6.
        let t = obstacle_heading_term(&[contact(10.0, 0.0)], 0.0, &cfg);
        assert_eq!(t.count, 1);
        assert!((t.heading_rad - FRAC_PI_6).abs() < 1e-15 && t.mean_weight == 1.0);
        // 10 m at 20° starboard: w = e^−0.5 = 0.6065 → turns to port by π/6 · 0.6065.
        let t = obstacle_heading_term(&[contact(10.0, 20.0)], 0.0, &cfg);
        assert!(
            (t.heading_rad + FRAC_PI_6 * (-0.5f64).exp()).abs() < 1e-12,
            "{t:?}"
        );
        // Threshold: at 40 m dead ahead w = 0.1633 ≥ 0.15 counts; at 41 m w = 0.1322 does not.
        assert_eq!(
            obstacle_heading_term(&[contact(40.0, 0.0)], 0.0, &cfg).count,
            1
        );
        let t = obstacle_heading_term(&[contact(41.0, 0.0)], 0.0, &cfg);
        assert_eq!(t.count, 0);
        assert_eq!(t.heading_rad, 0.0);
        assert!((t.max_weight - 2.0 * (9.0f64 / 35.0).powi(2)).abs() < 1e-12);
        // Exactly at the threshold counts (≥): bearing with gaussmf = 0.15 at range ≤ 15.
        let b = (2.0 * (20f64.to_radians()).powi(2) * -(0.15f64.ln())).sqrt();
        let c = SonarContact {
            bearing_rad: -b * (1.0 - 1e-12),
            ..contact(5.0, 0.0)
        };
        assert_eq!(obstacle_heading_term(&[c], 0.0, &cfg).count, 1);
        // The cap: a smaller cap clips each object.
        let capped = HorizontalAvoidanceConfig {
            max_per_object_rad: 0.1,
            ..cfg
        };
        let t = obstacle_heading_term(&[contact(10.0, -5.0)], 0.0, &capped);
        assert!((t.heading_rad - 0.1).abs() < 1e-15);
        // Average: port 10 m at −10° (w1 = e^−0.125) and starboard 10 m at 30° (e^−1.125),
        // plus one far contact that does not count.
        let (w_a, w_b) = ((-0.125f64).exp(), (-1.125f64).exp());
        let t = obstacle_heading_term(
            &[
                contact(10.0, -10.0),
                contact(10.0, 30.0),
                contact(49.0, 0.0),
            ],
            0.0,
            &cfg,
        );
        assert_eq!(t.count, 2);
        assert!(
            (t.heading_rad - FRAC_PI_6 * (w_a - w_b) / 2.0).abs() < 1e-12,
            "{t:?}"
        );
        assert!((t.mean_weight - (w_a + w_b) / 2.0).abs() < 1e-12);
        // Never more than π/6 in total.
        let many = [contact(5.0, -1.0); 64];
        assert!(obstacle_heading_term(&many, 0.0, &cfg).heading_rad <= FRAC_PI_6 + 1e-15);
    }

    #[test]
    fn depth_band_strength_and_disable() {
        let cfg = HorizontalAvoidanceConfig::default();
        // Seafloor 3 m below, seen at 20° down and 8.8 m: not a horizontal obstacle.
        let floor = SonarContact {
            range_m: 3.0 / 20f64.to_radians().sin(),
            bearing_rad: 0.0,
            elevation_rad: 20f64.to_radians(),
            strength: 1.0,
        };
        assert_eq!(obstacle_heading_term(&[floor], 0.0, &cfg).count, 0);
        // Pitched 20° nose-up, the same beam looks level: then it is in the band.
        assert_eq!(
            obstacle_heading_term(&[floor], 20f64.to_radians(), &cfg).count,
            1
        );
        let weak = SonarContact {
            strength: 0.05,
            ..contact(10.0, 0.0)
        };
        let strict = HorizontalAvoidanceConfig {
            min_strength: 0.1,
            ..cfg
        };
        assert_eq!(obstacle_heading_term(&[weak], 0.0, &strict).count, 0);
        let off = HorizontalAvoidanceConfig {
            enabled: false,
            ..cfg
        };
        assert_eq!(
            obstacle_heading_term(&[contact(5.0, 0.0)], 0.0, &off).count,
            0
        );
        assert_eq!(
            obstacle_heading_term(&[contact(f64::NAN, 0.0)], 0.0, &cfg).count,
            0
        );
    }

    #[test]
    fn timed_arrival_hand_values() {
        let cfg = SpeedConfig::default();
        let none = ObstacleTerm::default();
        // 200 m in 200 s: 1 m/s.
        assert!((timed_arrival_speed(200.0, 200.0, &none, &cfg) - 1.0).abs() < 1e-12);
        // 15.45 m in 15 s: 1.03 m/s (the run's 2 kn).
        assert!((timed_arrival_speed(15.45, 15.0, &none, &cfg) - 1.03).abs() < 1e-12);
        // Too far for the time left: 5 kn = 2.5722 m/s.
        assert!((timed_arrival_speed(100.0, 10.0, &none, &cfg) - 5.0 * KNOT_MPS).abs() < 1e-12);
        assert!((5.0 * KNOT_MPS - 2.572_222).abs() < 1e-6);
        // Out of time: full (free) speed; already there: 0.
        assert!((timed_arrival_speed(10.0, 0.0, &none, &cfg) - 5.0 * KNOT_MPS).abs() < 1e-12);
        assert_eq!(timed_arrival_speed(0.0, 50.0, &none, &cfg), 0.0);
        // Eq. 62: obstacle with mean w = 0.4: 200/200 · 0.6 = 0.6 m/s.
        let seen = ObstacleTerm {
            heading_rad: 0.1,
            count: 2,
            mean_weight: 0.4,
            max_weight: 0.5,
        };
        assert!((timed_arrival_speed(200.0, 200.0, &seen, &cfg) - 0.6).abs() < 1e-12);
        // ... capped at 3 kn = 1.5433 m/s.
        assert!((timed_arrival_speed(100.0, 10.0, &seen, &cfg) - 3.0 * KNOT_MPS).abs() < 1e-12);
        // Fixed legs: unchanged by default, slowed when configured.
        assert_eq!(cfg.fixed_speed(1.5, &seen), 1.5);
        let slow = SpeedConfig {
            slow_fixed_speed_near_obstacles: true,
            ..cfg
        };
        assert!((slow.fixed_speed(1.5, &seen) - 0.9).abs() < 1e-12);
        assert_eq!(slow.fixed_speed(1.5, &none), 1.5);
    }

    #[test]
    fn contact_buffer_is_bounded() {
        let mut s = SonarContacts::new();
        for _ in 0..CONTACT_CAPACITY {
            assert!(s.push(contact(1.0, 0.0)));
        }
        assert!(!s.push(contact(1.0, 0.0)));
        assert_eq!(s.as_slice().len(), CONTACT_CAPACITY);
        s.clear();
        assert!(s.as_slice().is_empty());
    }
}
