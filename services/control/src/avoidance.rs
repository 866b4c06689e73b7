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

    pub(crate) fn usable(&self, min_strength: f64) -> bool {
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
    /// 9 m at 1.5 m/s, until the obstacle is abeam; chosen, not from the dissertation). It also
    /// stays out, however long that takes, while the nearest echo of the last counted picture,
    /// remembered where it was seen, is not yet `clearance_m` behind on the way to the
    /// waypoint: a scanning
    /// sonar can lose a pile beside the bow for a whole sweep, and the cross-track term would
    /// then steer back onto the track past it.
    pub cross_track_holdoff_s: f64,
    /// Time constant of a first-order filter on ψ̄_oa (s): 1*; 0 uses Eq. 54 as it comes. A
    /// scanning sonar adds and drops contacts one bearing at a time, so the average of Eq. 54
    /// jumps by tens of degrees from one ping to the next; unfiltered, the rudder followed it
    /// from stop to stop.
    pub filter_s: f64,
    /// Contacts closer than this to each other (horizontally) are one obstacle, and Eq. 54
    /// averages over obstacles, as the dissertation's `i` and `n` count them (m): 3*; 0 treats
    /// every contact as an obstacle. A scanning sonar returns one contact per beam, several per
    /// obstacle; averaged per contact, the echoes of one obstacle straddling the bow pushed both
    /// ways and cancelled until it was almost abeam.
    pub cluster_radius_m: f64,
    /// An obstacle whose echoes centre within this of dead ahead is passed on the side already
    /// being turned to (rad): 3°* (no flip-flopping on the bearing noise). `edges`: a term being
    /// flown within this of zero is no side being turned to (see `side_hysteresis_rad`).
    pub side_deadband_rad: f64,
    /// How the heading term of the counted obstacles is formed: `edges`* (default) or
    /// `eq54` (the dissertation's Eq. 54 per obstacle, see [`obstacle_heading_term_by_object`]).
    pub rule: AvoidanceRule,
    /// `edges`: the clearance the path is to keep from every echo (m): 5.5*.
    pub clearance_m: f64,
    /// `edges`: the largest heading offset from the LOS direction (rad): 75°*.
    pub max_offset_rad: f64,
    /// `edges`: a way round on the side already being turned to is kept unless the other is
    /// shorter by more than this (rad): 15°*. A term being flown within `side_deadband_rad` of
    /// zero is no side: what the filter (`filter_s`) leaves of an earlier obstacle's term could
    /// otherwise pick the longer way round the next one, and as the picture of that obstacle
    /// grows on the side taken, a late change of sides can put the vehicle into it.
    pub side_hysteresis_rad: f64,
    /// `edges`: an obstacle with an echo ahead of the beam within this horizontal range is
    /// considered whatever its bearing weight (m): 15* (Eq. 53's `a`, where the range weight
    /// is full); 0 considers only those reaching the threshold. Eq. 52's bearing weight
    /// (σ 20°) drops a pile 40° off the bow below the threshold even at 5 m, and the LOS then
    /// led the vehicle 1.6 m past it; considered, it blocks the LOS direction only if the path
    /// would pass within `clearance_m` of it.
    pub consider_within_m: f64,
}

/// How the obstacle heading term is formed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AvoidanceRule {
    /// Eq. 54 per obstacle: `π/6 · w1 w2` away from the obstacle's side, averaged.
    Eq54,
    /// The counted obstacles' echoes, widened by the clearance, block angular intervals of
    /// directions relative to the LOS direction; if the LOS direction is blocked, the term is
    /// the offset to the nearer free edge, scaled by the range weight w2 (Eq. 53) so far
    /// obstacles bend the path gently. Not in the dissertation: Eq. 54's push fades with the
    /// obstacle's bearing (w1), so it lets go while the obstacle is still ahead of the beam and
    /// the LOS pulls the vehicle back onto it.
    #[default]
    Edges,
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
            filter_s: 1.0,
            cluster_radius_m: 3.0,
            side_deadband_rad: 3f64.to_radians(),
            rule: AvoidanceRule::Edges,
            clearance_m: 5.5,
            max_offset_rad: 75f64.to_radians(),
            side_hysteresis_rad: 15f64.to_radians(),
            consider_within_m: 15.0,
        }
    }
}

impl HorizontalAvoidanceConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        macro_rules! field {
            ($name:ident) => {
                concat!("horizontal_avoidance.", stringify!($name))
            };
        }
        ConfigError::positive(field!(bearing_sigma_rad), self.bearing_sigma_rad)?;
        ConfigError::finite(field!(bearing_center_rad), self.bearing_center_rad)?;
        ConfigError::finite(field!(range_a_m), self.range_a_m)?;
        ConfigError::finite(field!(range_b_m), self.range_b_m)?;
        ConfigError::check(
            self.range_a_m < self.range_b_m,
            field!(range_b_m),
            "must be greater than range_a_m",
        )?;
        ConfigError::positive(field!(threshold), self.threshold)?;
        ConfigError::non_negative(field!(max_per_object_rad), self.max_per_object_rad)?;
        ConfigError::positive(field!(depth_band_m), self.depth_band_m)?;
        ConfigError::finite(field!(min_strength), self.min_strength)?;
        ConfigError::non_negative(field!(cross_track_holdoff_s), self.cross_track_holdoff_s)?;
        ConfigError::non_negative(field!(filter_s), self.filter_s)?;
        ConfigError::non_negative(field!(cluster_radius_m), self.cluster_radius_m)?;
        ConfigError::non_negative(field!(side_deadband_rad), self.side_deadband_rad)?;
        ConfigError::non_negative(field!(clearance_m), self.clearance_m)?;
        ConfigError::non_negative(field!(max_offset_rad), self.max_offset_rad)?;
        ConfigError::non_negative(field!(side_hysteresis_rad), self.side_hysteresis_rad)?;
        ConfigError::non_negative(field!(consider_within_m), self.consider_within_m)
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

/// Eq. 52-54 per obstacle: the usable contacts within the depth band are grouped into
/// obstacles (contacts within `cluster_radius_m` of one another, transitively); an obstacle's
/// weight is the largest `w1 w2` of its contacts (its most threatening part), it counts when that
/// reaches the threshold, and it pushes `min(π/6 · w, max_per_object_rad)` away from the side its
/// echoes centre on (their `w`-weighted mean bearing: to starboard → turn to port, to port or
/// dead ahead → starboard; within `side_deadband_rad` of dead ahead, the side `prefer_rad`, the
/// term being flown, already turns to). ψ̄_oa is the average over the counted obstacles.
/// With `cluster_radius_m = 0` this is [`obstacle_heading_term`].
pub fn obstacle_heading_term_by_object(
    contacts: &[SonarContact],
    pitch_rad: f64,
    config: &HorizontalAvoidanceConfig,
    prefer_rad: f64,
) -> ObstacleTerm {
    if !config.enabled {
        return ObstacleTerm::default();
    }
    if config.cluster_radius_m <= 0.0 {
        return obstacle_heading_term(contacts, pitch_rad, config);
    }
    // The usable contacts: horizontal position relative to the vehicle, bearing, weight.
    let mut pts = [(0.0f64, 0.0f64, 0.0f64, 0.0f64); CONTACT_CAPACITY];
    let mut n = 0;
    let mut max_w = 0f64;
    for c in contacts.iter().take(CONTACT_CAPACITY) {
        if !c.usable(config.min_strength) {
            continue;
        }
        let (h, down) = c.horizontal_and_down_m(pitch_rad);
        if down.abs() > config.depth_band_m {
            continue;
        }
        let w = config.weight(c.range_m, c.bearing_rad);
        max_w = max_w.max(w);
        pts[n] = (
            h * c.bearing_rad.cos(),
            h * c.bearing_rad.sin(),
            c.bearing_rad,
            w,
        );
        n += 1;
    }
    // Connected components under "closer than the radius" (labels merged pairwise).
    let mut label = [0usize; CONTACT_CAPACITY];
    for (i, l) in label.iter_mut().enumerate().take(n) {
        *l = i;
    }
    let r2 = config.cluster_radius_m * config.cluster_radius_m;
    for i in 0..n {
        for j in 0..i {
            let (dx, dy) = (pts[i].0 - pts[j].0, pts[i].1 - pts[j].1);
            if dx * dx + dy * dy <= r2 && label[i] != label[j] {
                let (from, to) = (label[i].max(label[j]), label[i].min(label[j]));
                for l in label.iter_mut().take(n) {
                    if *l == from {
                        *l = to;
                    }
                }
            }
        }
    }
    let (mut sum_heading, mut sum_w, mut count) = (0.0, 0.0, 0usize);
    for root in 0..n {
        if label[root] != root {
            continue;
        }
        let (mut w_obj, mut wb, mut ws) = (0f64, 0.0, 0.0);
        for k in 0..n {
            if label[k] == root {
                let (_, _, b, w) = pts[k];
                w_obj = w_obj.max(w);
                wb += w * b;
                ws += w;
            }
        }
        if w_obj < config.threshold {
            continue;
        }
        let centre = if ws > 0.0 { wb / ws } else { 0.0 };
        let away = if centre.abs() <= config.side_deadband_rad && prefer_rad != 0.0 {
            prefer_rad.signum()
        } else if centre > 0.0 {
            -1.0
        } else {
            1.0
        };
        sum_heading += away * (FRAC_PI_6 * w_obj).min(config.max_per_object_rad);
        sum_w += w_obj;
        count += 1;
    }
    if count == 0 {
        return ObstacleTerm {
            max_weight: max_w,
            ..ObstacleTerm::default()
        };
    }
    ObstacleTerm {
        heading_rad: sum_heading / count as f64,
        count,
        mean_weight: sum_w / count as f64,
        max_weight: max_w,
    }
}

/// The `edges` rule ([`AvoidanceRule::Edges`]). `los_offset_rad` is the direction the vehicle is
/// steered to without obstacles relative to its heading (`ψ_LOS − ψ`, with the cross-track
/// term); `prefer_rad` the term being flown (its sign is the side being turned to; none within
/// `side_deadband_rad` of zero).
///
/// Each obstacle (clustered as in [`obstacle_heading_term_by_object`], considered when its
/// largest `w1 w2` reaches the threshold or an echo of it lies ahead of the beam within
/// `consider_within_m`) blocks the directions within
/// `asin(clearance / h)` of each of its echoes (h the horizontal range), taken relative to the
/// LOS direction; overlapping intervals merge. If the LOS direction (0) is blocked, the term is
/// the offset to the interval's nearer edge (the side being turned to unless the other is
/// shorter by `side_hysteresis_rad`), times the obstacle's range weight `w2` (Eq. 53), within
/// `±max_offset_rad`; otherwise 0. The obstacles that count (for the speed of Eq. 62 and the
/// cross-track hold-off) are those in the blocked interval: the ones in the way.
pub fn obstacle_heading_term_edges(
    contacts: &[SonarContact],
    pitch_rad: f64,
    config: &HorizontalAvoidanceConfig,
    los_offset_rad: f64,
    prefer_rad: f64,
) -> ObstacleTerm {
    if !config.enabled {
        return ObstacleTerm::default();
    }
    // Usable echoes: position, bearing relative to the LOS direction, margin, weights.
    #[derive(Clone, Copy, Default)]
    struct Echo {
        x: f64,
        y: f64,
        lo: f64,
        hi: f64,
        w: f64,
        w2: f64,
    }
    let mut e = [Echo::default(); CONTACT_CAPACITY];
    let mut n = 0;
    let mut max_w = 0f64;
    for c in contacts.iter().take(CONTACT_CAPACITY) {
        if !c.usable(config.min_strength) {
            continue;
        }
        let (h, down) = c.horizontal_and_down_m(pitch_rad);
        if down.abs() > config.depth_band_m || h <= 0.0 {
            continue;
        }
        let w = config.weight(c.range_m, c.bearing_rad);
        max_w = max_w.max(w);
        let rel = crate::angle::wrap_pi(c.bearing_rad - los_offset_rad);
        let margin = (config.clearance_m / h).min(1.0).asin();
        e[n] = Echo {
            x: h * c.bearing_rad.cos(),
            y: h * c.bearing_rad.sin(),
            lo: rel - margin,
            hi: rel + margin,
            w,
            w2: zmf(c.range_m, config.range_a_m, config.range_b_m),
        };
        n += 1;
    }
    // Obstacles: connected components of echoes within the cluster radius.
    let mut label = [0usize; CONTACT_CAPACITY];
    for (i, l) in label.iter_mut().enumerate().take(n) {
        *l = i;
    }
    let r2 = config.cluster_radius_m.max(0.0).powi(2);
    for i in 0..n {
        for j in 0..i {
            let (dx, dy) = (e[i].x - e[j].x, e[i].y - e[j].y);
            if dx * dx + dy * dy <= r2 && label[i] != label[j] {
                let (from, to) = (label[i].max(label[j]), label[i].min(label[j]));
                for l in label.iter_mut().take(n) {
                    if *l == from {
                        *l = to;
                    }
                }
            }
        }
    }
    // Counted obstacles' intervals (lo, hi, w, w2), at most one per obstacle.
    let mut iv = [(0.0f64, 0.0f64, 0.0f64, 0.0f64); CONTACT_CAPACITY];
    let mut m = 0;
    for root in 0..n {
        if label[root] != root {
            continue;
        }
        let (mut lo, mut hi, mut w, mut w2) = (f64::INFINITY, f64::NEG_INFINITY, 0f64, 0f64);
        let mut nearest_ahead_m = f64::INFINITY;
        for k in 0..n {
            if label[k] == root {
                lo = lo.min(e[k].lo);
                hi = hi.max(e[k].hi);
                w = w.max(e[k].w);
                w2 = w2.max(e[k].w2);
                if e[k].x > 0.0 {
                    nearest_ahead_m = nearest_ahead_m.min(e[k].x.hypot(e[k].y));
                }
            }
        }
        if w < config.threshold && nearest_ahead_m > config.consider_within_m {
            continue;
        }
        iv[m] = (lo, hi, w, w2);
        m += 1;
    }
    // Grow the blocked interval around 0 through every interval that overlaps it; the
    // obstacles in it are the ones that count (they are in the way).
    let (mut lo, mut hi, mut w2) = (0.0f64, 0.0f64, 0.0f64);
    let mut in_way = [false; CONTACT_CAPACITY];
    let mut blocked = false;
    let mut grown = true;
    while grown {
        grown = false;
        for (k, &(a, b, _, r)) in iv[..m].iter().enumerate() {
            if in_way[k] {
                continue;
            }
            let touches = if blocked {
                a <= hi && b >= lo
            } else {
                a < 0.0 && b > 0.0
            };
            if touches {
                if !blocked {
                    (lo, hi) = (a, b);
                    blocked = true;
                } else {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
                w2 = w2.max(r);
                in_way[k] = true;
                grown = true;
            }
        }
    }
    let (count, sum_w) = iv[..m]
        .iter()
        .zip(&in_way)
        .filter(|(_, w)| **w)
        .fold((0usize, 0.0), |(n, s), (v, _)| (n + 1, s + v.2));
    if !blocked {
        return ObstacleTerm {
            max_weight: max_w,
            ..ObstacleTerm::default()
        };
    }
    // Offsets to the two edges; keep turning the way already taken unless the other way is
    // clearly shorter.
    let (right, left) = (hi, lo);
    let turning = if prefer_rad.abs() > config.side_deadband_rad {
        prefer_rad
    } else {
        0.0
    };
    let pick_right = if turning > 0.0 {
        right <= -left + config.side_hysteresis_rad
    } else if turning < 0.0 {
        right + config.side_hysteresis_rad < -left
    } else {
        right <= -left
    };
    let edge = if pick_right { right } else { left };
    ObstacleTerm {
        heading_rad: (edge * w2).clamp(-config.max_offset_rad, config.max_offset_rad),
        count,
        mean_weight: sum_w / count as f64,
        max_weight: max_w,
    }
}

/// Speed command limits (Eq. 61-62).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedConfig {
    /// Upper limit with no obstacle (m/s): 5 kn (2.572 m/s, Eq. 61). With the +0.5 % buoyancy
    /// of configs/vehicle.toml the trim at 2.5 m/s needs the mass at −0.049 m of its ±0.1 m
    /// stroke. A timed leg slowed by an obstacle (Eq. 62) needs it to catch up.
    pub max_free_mps: f64,
    /// Upper limit when an obstacle is seen (m/s): 3 kn (1.543 m/s).
    pub max_obstacle_mps: f64,
    /// Lower limit (m/s): 0 kn.
    pub min_mps: f64,
    /// Lower limit when an obstacle is seen (m/s): 0.7* (Eq. 62: 0 kn). A rudder's force goes
    /// with u²: at 0.4 m/s it has 7 % of its authority at 1.5 m/s, and Eq. 62's `1 − Σw/n`
    /// can take a timed leg down to 0.3-0.45 m/s in front of a pillar on its line, too slow to
    /// steer round it with the rudder from stop to stop.
    pub min_obstacle_mps: f64,
    /// Also scale fixed-speed legs by `1 − Σw1w2/n` near obstacles (Eq. 62's factor) and cap
    /// them at `max_obstacle_mps`: false (section 6.5.1 flies at constant speed).
    pub slow_fixed_speed_near_obstacles: bool,
    /// In a turn the speed reference is scaled by `1 − turn_slowdown · min(|ψ̃|, 90°)/90°`
    /// (ψ̃ the heading error being steered): 0.4* (0 disables). A hard turn at full speed heels
    /// the vehicle (the thruster's roll moment grows with the thrust the turn's drag asks for)
    /// and, heeled, the turn pitches it nose down into a dive the mass shifter, already aft of
    /// centre to trim at 1.5 m/s, recovers from slowly. Not in the dissertation.
    pub turn_slowdown: f64,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        Self {
            max_free_mps: 5.0 * KNOT_MPS,
            max_obstacle_mps: 3.0 * KNOT_MPS,
            min_mps: 0.0,
            min_obstacle_mps: 0.7,
            slow_fixed_speed_near_obstacles: false,
            turn_slowdown: 0.4,
        }
    }
}

impl SpeedConfig {
    /// Checks every field, naming the first bad one: 0 ≤ `min_mps` ≤ `min_obstacle_mps` ≤
    /// `max_obstacle_mps` ≤ `max_free_mps`, `turn_slowdown` in [0, 1].
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::non_negative("speed.min_mps", self.min_mps)?;
        ConfigError::finite("speed.min_obstacle_mps", self.min_obstacle_mps)?;
        ConfigError::check(
            self.min_obstacle_mps >= self.min_mps,
            "speed.min_obstacle_mps",
            "must be ≥ min_mps",
        )?;
        ConfigError::finite("speed.max_obstacle_mps", self.max_obstacle_mps)?;
        ConfigError::check(
            self.max_obstacle_mps >= self.min_obstacle_mps,
            "speed.max_obstacle_mps",
            "must be ≥ min_obstacle_mps",
        )?;
        ConfigError::finite("speed.max_free_mps", self.max_free_mps)?;
        ConfigError::check(
            self.max_free_mps >= self.max_obstacle_mps,
            "speed.max_free_mps",
            "must be ≥ max_obstacle_mps",
        )?;
        ConfigError::check(
            (0.0..=1.0).contains(&self.turn_slowdown),
            "speed.turn_slowdown",
            "must be in [0, 1]",
        )
    }

    /// The factor a heading error of `heading_error_rad` scales the speed by (see
    /// [`Self::turn_slowdown`]).
    pub fn turn_factor(&self, heading_error_rad: f64) -> f64 {
        let e = heading_error_rad.abs().min(std::f64::consts::FRAC_PI_2);
        if e.is_finite() {
            1.0 - self.turn_slowdown * e / std::f64::consts::FRAC_PI_2
        } else {
            1.0
        }
    }

    /// A fixed leg speed, slowed near obstacles when configured.
    pub fn fixed_speed(&self, speed_mps: f64, obstacle: &ObstacleTerm) -> f64 {
        if self.slow_fixed_speed_near_obstacles && obstacle.detected() {
            (speed_mps * (1.0 - obstacle.mean_weight))
                .clamp(self.min_obstacle_mps, self.max_obstacle_mps)
        } else {
            speed_mps.clamp(self.min_mps, self.max_free_mps)
        }
    }
}

/// Eq. 61 (no obstacle): `u_com = s / T_remaining`, in [`min_mps`, `max_free_mps`] (0, 5 kn);
/// Eq. 62 (obstacle seen): `u_com = s / T_remaining · (1 − Σ w1 w2 / n)`, in
/// [`min_obstacle_mps`, `max_obstacle_mps`] (0.7 m/s*, 3 kn; the dissertation's lower limit is
/// 0 kn). With no time left the upper limit is commanded (late: hurry).
pub fn timed_arrival_speed(
    distance_m: f64,
    time_remaining_s: f64,
    obstacle: &ObstacleTerm,
    config: &SpeedConfig,
) -> f64 {
    let (factor, min, max) = if obstacle.detected() {
        (
            (1.0 - obstacle.mean_weight).clamp(0.0, 1.0),
            config.min_obstacle_mps,
            config.max_obstacle_mps,
        )
    } else {
        (1.0, config.min_mps, config.max_free_mps)
    };
    let raw = if time_remaining_s > 0.0 {
        distance_m.max(0.0) / time_remaining_s
    } else {
        f64::INFINITY
    };
    let u = raw * factor;
    if u.is_nan() { min } else { u.clamp(min, max) }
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
    fn the_edges_rule_steers_to_the_nearer_free_edge_of_a_blocked_path() {
        let cfg = HorizontalAvoidanceConfig::default();
        // A 4 m obstacle 10 m ahead, centred 1 m to port: echoes from −3 m to +1 m abeam.
        let echoes: Vec<SonarContact> = (-3..=1)
            .map(|k| {
                let y = f64::from(k);
                SonarContact {
                    range_m: (100.0 + y * y).sqrt(),
                    bearing_rad: y.atan2(10.0),
                    elevation_rad: 0.0,
                    strength: 1.0,
                }
            })
            .collect();
        let t = obstacle_heading_term_edges(&echoes, 0.0, &cfg, 0.0, 0.0);
        assert_eq!(t.count, 1);
        // Starboard edge, with the default 5.5 m clearance: atan(1/10) + asin(5.5/10.05)
        // ≈ 38.9°; port edge: −atan(3/10) − asin(5.5/10.44) ≈ −48.5°: starboard.
        assert_eq!(cfg.clearance_m, 5.5);
        let right = (1f64).atan2(10.0) + (cfg.clearance_m / 101f64.sqrt()).asin();
        assert!(
            (t.heading_rad - right).abs() < 1e-9,
            "{}",
            t.heading_rad.to_degrees()
        );
        // Already turning to port, the port edge is kept (within the hysteresis of 15°).
        let t = obstacle_heading_term_edges(&echoes, 0.0, &cfg, 0.0, -0.1);
        assert!(t.heading_rad < 0.0, "{}", t.heading_rad.to_degrees());
        // What a filter leaves of an earlier term (1.1° to port, within the 3° deadband) is no
        // side being turned to: the nearer edge.
        assert_eq!(cfg.side_deadband_rad, 3f64.to_radians());
        let t = obstacle_heading_term_edges(&echoes, 0.0, &cfg, 0.0, -0.02);
        assert!(
            (t.heading_rad - right).abs() < 1e-9,
            "{}",
            t.heading_rad.to_degrees()
        );
        // The LOS direction 40° to starboard of the bow is not blocked: no term, and the
        // obstacle does not count (it is not in the way).
        let t = obstacle_heading_term_edges(&echoes, 0.0, &cfg, 40f64.to_radians(), 0.0);
        assert_eq!((t.count, t.heading_rad), (0, 0.0));
        // Far away (40 m, w2 = 0.163, just over the 0.15 threshold): the same geometry bends the
        // path by w2 of it only; at 45 m (w2 = 0.04) it does not count at all.
        let far: Vec<SonarContact> = echoes
            .iter()
            .map(|c| SonarContact {
                range_m: c.range_m * 4.0,
                ..*c
            })
            .collect();
        // (Only the echoes within ±6° of the bow clear the threshold there, each its own
        // obstacle at 4 m apart, so both edges are equally far and either side may be taken.)
        let t = obstacle_heading_term_edges(&far, 0.0, &cfg, 0.0, 0.0);
        assert!(
            t.count >= 1 && t.heading_rad != 0.0 && t.heading_rad.abs() < 0.1,
            "{t:?}"
        );
        let farther: Vec<SonarContact> = echoes
            .iter()
            .map(|c| SonarContact {
                range_m: c.range_m * 4.5,
                ..*c
            })
            .collect();
        let t = obstacle_heading_term_edges(&farther, 0.0, &cfg, 0.0, 0.0);
        assert_eq!((t.count, t.heading_rad), (0, 0.0));
    }

    #[test]
    fn a_near_obstacle_off_the_bow_is_considered_whatever_its_bearing_weight() {
        // A pile 40° to port at 5.6 m (w1 = 0.135, below the 0.15 threshold) with the LOS dead
        // ahead: the path would pass it at 5.6 sin 40° = 3.6 m, inside the 5.5 m clearance, so
        // it blocks the LOS direction and the vehicle is steered to starboard of the blocked
        // interval, by its edge asin(5.5/5.6) − 40° = 39°.
        let cfg = HorizontalAvoidanceConfig::default();
        let pile = [contact(5.6, -40.0)];
        assert!(cfg.weight(5.6, (-40f64).to_radians()) < cfg.threshold);
        let t = obstacle_heading_term_edges(&pile, 0.0, &cfg, 0.0, 0.0);
        let edge = (cfg.clearance_m / 5.6).asin() - 40f64.to_radians();
        assert_eq!(t.count, 1, "{t:?}");
        assert!(
            (t.heading_rad - edge).abs() < 1e-9,
            "{}",
            t.heading_rad.to_degrees()
        );
        // Only the threshold considered (the rule as it was): the pile is not in the picture.
        let only_weighted = HorizontalAvoidanceConfig {
            consider_within_m: 0.0,
            ..cfg
        };
        let t = obstacle_heading_term_edges(&pile, 0.0, &only_weighted, 0.0, 0.0);
        assert_eq!((t.count, t.heading_rad), (0, 0.0));
        // Beyond the range, or abeam 6 m off the path (outside the clearance), it changes
        // nothing.
        let far = [contact(16.0, -40.0)];
        let t = obstacle_heading_term_edges(&far, 0.0, &cfg, 0.0, 0.0);
        assert_eq!((t.count, t.heading_rad), (0, 0.0));
        let abeam = [contact(6.0, -89.0)];
        let t = obstacle_heading_term_edges(&abeam, 0.0, &cfg, 0.0, 0.0);
        assert_eq!((t.count, t.heading_rad), (0, 0.0));
    }

    #[test]
    fn echoes_of_one_obstacle_count_once_and_do_not_cancel() {
        let cfg = HorizontalAvoidanceConfig::default();
        // One 4 m wide obstacle 20 m ahead, a little to port: echoes at −6°…+4° (2° beams).
        let echoes: Vec<SonarContact> = (-3..=2)
            .map(|k| contact(20.0, 2.0 * f64::from(k)))
            .collect();
        let per_contact = obstacle_heading_term(
            &echoes,
            0.0,
            &HorizontalAvoidanceConfig {
                cluster_radius_m: 0.0,
                ..cfg
            },
        );
        let per_object = obstacle_heading_term_by_object(&echoes, 0.0, &cfg, 0.0);
        assert_eq!(per_contact.count, 6);
        assert_eq!(per_object.count, 1);
        // Per contact, the starboard echoes push to port and the rest to starboard: they partly
        // cancel; per object the whole obstacle pushes to starboard (its echoes centre to port).
        assert!(per_object.heading_rad > 0.0);
        assert!(
            per_object.heading_rad > 2.0 * per_contact.heading_rad.abs(),
            "{per_object:?} {per_contact:?}"
        );
        let w_max = cfg.weight(20.0, 0.0);
        assert!((per_object.heading_rad - FRAC_PI_6 * w_max).abs() < 1e-12);
        // Two obstacles far apart, one either side: they count twice and average.
        let two = [contact(20.0, -15.0), contact(20.0, 15.0)];
        let t = obstacle_heading_term_by_object(&two, 0.0, &cfg, 0.0);
        assert_eq!(t.count, 2);
        assert!(t.heading_rad.abs() < 1e-12);
        // Centred dead ahead: the side being turned to wins.
        let ahead = [contact(20.0, -1.0), contact(20.0, 1.0)];
        assert!(obstacle_heading_term_by_object(&ahead, 0.0, &cfg, -0.1).heading_rad < 0.0);
        assert!(obstacle_heading_term_by_object(&ahead, 0.0, &cfg, 0.1).heading_rad > 0.0);
        // Disabled: nothing.
        let off = HorizontalAvoidanceConfig {
            enabled: false,
            ..cfg
        };
        assert_eq!(
            obstacle_heading_term_by_object(&echoes, 0.0, &off, 0.0).count,
            0
        );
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
        // Too far for the time left: the free-speed cap, Eq. 61's 5 kn = 2.5722 m/s.
        assert!((timed_arrival_speed(100.0, 10.0, &none, &cfg) - 2.572_222).abs() < 1e-6);
        // A slow free leg stays slow (no floor without an obstacle).
        assert!((timed_arrival_speed(30.0, 100.0, &none, &cfg) - 0.3).abs() < 1e-12);
        // Out of time: full (free) speed; already there: 0.
        assert!((timed_arrival_speed(10.0, 0.0, &none, &cfg) - cfg.max_free_mps).abs() < 1e-12);
        assert_eq!(timed_arrival_speed(0.0, 50.0, &none, &cfg), 0.0);
        // Eq. 62: obstacle with mean w = 0.2: 200/200 · 0.8 = 0.8 m/s.
        let seen = ObstacleTerm {
            heading_rad: 0.1,
            count: 2,
            mean_weight: 0.2,
            max_weight: 0.5,
        };
        assert!((timed_arrival_speed(200.0, 200.0, &seen, &cfg) - 0.8).abs() < 1e-12);
        // With mean w = 0.9 Eq. 62 asks for 0.1 m/s: the steerage floor, 0.7 m/s, holds (0
        // restores Eq. 62's 0 kn).
        let close = ObstacleTerm {
            mean_weight: 0.9,
            ..seen
        };
        assert_eq!(cfg.min_obstacle_mps, 0.7);
        assert!((timed_arrival_speed(200.0, 200.0, &close, &cfg) - 0.7).abs() < 1e-12);
        let eq62 = SpeedConfig {
            min_obstacle_mps: 0.0,
            ..cfg
        };
        assert!((timed_arrival_speed(200.0, 200.0, &close, &eq62) - 0.1).abs() < 1e-12);
        // ... capped at 3 kn = 1.5433 m/s.
        assert!((timed_arrival_speed(100.0, 10.0, &seen, &cfg) - 3.0 * KNOT_MPS).abs() < 1e-12);
        // Fixed legs: unchanged by default, slowed when configured.
        assert_eq!(cfg.fixed_speed(1.5, &seen), 1.5);
        let slow = SpeedConfig {
            slow_fixed_speed_near_obstacles: true,
            ..cfg
        };
        assert!((slow.fixed_speed(1.5, &seen) - 1.2).abs() < 1e-12);
        assert!((slow.fixed_speed(1.5, &close) - 0.7).abs() < 1e-12);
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
