//! Vertical obstacle avoidance (section 5.4.3): pitch reference held at zero, a sloping depth
//! command `y = a x + b` towards a safe height over the obstacle, and dead reckoning of the
//! obstacle while it is in the sonar's blind spot.
//!
//! In the dissertation's terms (Fig. 5.13): with the obstacle's height `H` above the vehicle's
//! path seen at range `R`, the commanded height above that path grows as `y = a x + b'` with
//! `a = H/R`, reaching the obstacle top plus the safe height `b` when the vehicle gets there.
//! Here the same line is written as a depth limit that is a function of the remaining
//! horizontal distance `d` to the remembered obstacle point:
//!
//! `z_lim(d) = z_c + a · max(d, 0)`, `z_c = z_top − b`, `a = (z_now − z_c) / d₀`,
//!
//! so the limit starts at the depth being flown when the obstacle is first seen (distance `d₀`)
//! and reaches `z_c` over the obstacle. The obstacle point is stored in NED and its distance
//! is recomputed from the navigation position every step, whether the sonar still sees it or
//! not (the blind spot below the 40° vertical scan): the limit holds until the vehicle is
//! `pass_margin_m` past the point, so it does not dive back onto it. The depth reference is
//! `min(normal reference, every active limit)`; the pitch reference stays 0 throughout.

use crate::avoidance::{CONTACT_CAPACITY, SonarContact};
use crate::error::ConfigError;
use serde::{Deserialize, Serialize};

/// Obstacle points remembered at once.
pub const OBSTACLE_MEMORY: usize = 16;

/// Vertical avoidance parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VerticalAvoidanceConfig {
    pub enabled: bool,
    /// b: clearance kept above the obstacle top (m): 3 (the runs' 3 m altitude).
    pub safe_height_m: f64,
    /// Echoes within this bearing of dead ahead are vertical-plane obstacles (rad): 10°.
    pub bearing_window_rad: f64,
    /// Obstacles needing less rise than this are ignored (m): 0.3.
    pub min_rise_m: f64,
    /// Remembered points further than this off the vehicle's heading line do not limit (m): 3.
    pub corridor_half_width_m: f64,
    /// An echo within this of a remembered point updates it instead of adding one (m): 2.
    pub association_radius_m: f64,
    /// A point is forgotten this far behind the vehicle (m): 5.
    pub pass_margin_m: f64,
    /// Floor on the distance used for the slope a (m): 1.
    pub min_slope_distance_m: f64,
    /// Never command a depth that puts the DVL altitude below this (m): 1.5. Not in the
    /// dissertation; 0 disables it.
    pub min_altitude_m: f64,
    /// Echoes weaker than this are ignored: 0.
    pub min_strength: f64,
    /// Half the width across its scan plane of the fan beam of the sonar scanning the vertical
    /// plane (rad): 20° (the simulator's 40° fan). Its echoes are put dead ahead, but may
    /// come from anywhere across the fan; see [`VerticalAvoidance::update`].
    pub vertical_fan_half_width_rad: f64,
    /// The climb rate the avoidance plans for (m/s): 0.08. While an obstacle that can be
    /// climbed over (its target depth `z_c` below the surface) lies ahead, the speed is
    /// limited so that reaching `z_c` over it needs no faster climb: `u ≤ climb_rate / s`,
    /// `s = (z − z_c) / d` recomputed every step (so a vehicle that falls behind its ramp
    /// slows further). Not in the dissertation, whose runs keep 1.5 m/s: the buoyant plant
    /// is trimmed at 1.5 m/s with the mass at −0.043 m, so a climb has less than half the
    /// stroke (docs/results.md), and slowing down lets the buoyancy help. 0 disables.
    pub climb_rate_mps: f64,
    /// The speed limit never goes below this (m/s): 0.3.
    pub min_speed_mps: f64,
    /// Once nothing ahead needs it, the speed limit is raised at this rate until it reaches
    /// the mission's speed (m/s²): 0.05. A step back to cruise speed changes the hydrodynamic
    /// pitch moments (∝ u²) faster than the depth law follows, and can pitch the vehicle
    /// steeply down onto the seafloor.
    pub speed_recovery_mps2: f64,
    /// Once past an obstacle, and whenever an altitude reference deepens (the bottom falling
    /// away behind an obstacle's far edge), the depth reference goes down at most this fast
    /// (m/s): 0.15 (a 6° glide at 1.5 m/s). Not in the dissertation; a jump back to the
    /// original depth would make the depth law pitch the vehicle steeply nose-down and
    /// overshoot. 0 disables.
    pub return_rate_mps: f64,
}

impl Default for VerticalAvoidanceConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            safe_height_m: 3.0,
            bearing_window_rad: 10f64.to_radians(),
            min_rise_m: 0.3,
            corridor_half_width_m: 3.0,
            association_radius_m: 2.0,
            pass_margin_m: 5.0,
            min_slope_distance_m: 1.0,
            min_altitude_m: 1.5,
            min_strength: 0.0,
            vertical_fan_half_width_rad: 20f64.to_radians(),
            climb_rate_mps: 0.08,
            min_speed_mps: 0.3,
            speed_recovery_mps2: 0.05,
            return_rate_mps: 0.15,
        }
    }
}

impl VerticalAvoidanceConfig {
    /// Checks every field, naming the first bad one: distances, angles and rates finite and
    /// ≥ 0, `min_slope_distance_m` > 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        macro_rules! field {
            ($name:ident) => {
                concat!("vertical_avoidance.", stringify!($name))
            };
        }
        ConfigError::non_negative(field!(safe_height_m), self.safe_height_m)?;
        ConfigError::non_negative(field!(bearing_window_rad), self.bearing_window_rad)?;
        ConfigError::non_negative(field!(min_rise_m), self.min_rise_m)?;
        ConfigError::non_negative(field!(corridor_half_width_m), self.corridor_half_width_m)?;
        ConfigError::non_negative(field!(association_radius_m), self.association_radius_m)?;
        ConfigError::non_negative(field!(pass_margin_m), self.pass_margin_m)?;
        ConfigError::positive(field!(min_slope_distance_m), self.min_slope_distance_m)?;
        ConfigError::non_negative(field!(min_altitude_m), self.min_altitude_m)?;
        ConfigError::finite(field!(min_strength), self.min_strength)?;
        ConfigError::non_negative(
            field!(vertical_fan_half_width_rad),
            self.vertical_fan_half_width_rad,
        )?;
        ConfigError::non_negative(field!(climb_rate_mps), self.climb_rate_mps)?;
        ConfigError::non_negative(field!(min_speed_mps), self.min_speed_mps)?;
        ConfigError::non_negative(field!(speed_recovery_mps2), self.speed_recovery_mps2)?;
        ConfigError::non_negative(field!(return_rate_mps), self.return_rate_mps)
    }
}

/// The vehicle state the vertical avoidance needs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct VerticalInput {
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: f64,
    pub heading_rad: f64,
    pub pitch_rad: f64,
    /// Horizontal speed along the heading (m/s), for the ramp's rate feed-forward.
    pub speed_mps: f64,
    /// DVL altitude (m); NaN when unknown.
    pub altitude_m: f64,
    /// The depth the mission asks for without obstacles (m).
    pub base_depth_ref_m: f64,
    /// The base reference follows the DVL altitude (an altitude waypoint).
    pub base_follows_altitude: bool,
    /// The speed the mission asks for without the climb's limit (m/s).
    pub base_speed_ref_mps: f64,
    /// The horizontal avoidance is on: an obstacle that cannot be passed over below the surface
    /// (its `z_c` above it) is left to it, instead of ordering the vehicle to the surface in
    /// front of it. (At 2 m deep with the 3 m safe height every echo ahead is such an
    /// obstacle: the fan beam cannot tell its height, and a pile that stands from the bottom
    /// through the surface has to be passed round anyway.)
    pub horizontal_avoidance_on: bool,
    /// Time since the previous step (s; non-finite or negative counts as 0).
    pub dt_s: f64,
}

/// The avoidance result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct VerticalOutput {
    /// Depth reference (m): the base reference or shallower.
    pub depth_ref_m: f64,
    /// Its rate (m/s), the `S ẋ_d` feed-forward of the depth law.
    pub depth_ref_rate_mps: f64,
    /// An obstacle limit or the altitude floor is above the base reference.
    pub active: bool,
    /// The altitude floor set the reference.
    pub altitude_floor: bool,
    /// Remembered obstacle points.
    pub tracked: usize,
    /// Remembered points echoed this step; `tracked − in_view` are being dead-reckoned.
    pub in_view: usize,
    /// Slope a of the limiting ramp (m/m), 0 when none.
    pub slope: f64,
    /// The speed to stay under to climb over what lies ahead (m/s), see
    /// [`VerticalAvoidanceConfig::climb_rate_mps`]; `None` when nothing limits it.
    pub speed_limit_mps: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
struct Remembered {
    north_m: f64,
    east_m: f64,
    /// Shallowest echo depth seen for this point (m).
    top_depth_m: f64,
    /// a (m of depth per m of distance).
    slope: f64,
    in_view: bool,
    /// Seen by the sonar scanning the vertical plane (bearing known only to its fan).
    fan: bool,
}

/// An echo placed in NED.
#[derive(Debug, Clone, Copy, Default)]
struct EchoPoint {
    north_m: f64,
    east_m: f64,
    top_depth_m: f64,
    horizontal_m: f64,
    bearing_rad: f64,
}

/// Vertical avoidance state: the remembered obstacle points.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VerticalAvoidance {
    memory: [Option<Remembered>; OBSTACLE_MEMORY],
    /// The speed limit of the previous step, while one applies or is being raised.
    speed_limit_mps: Option<f64>,
    /// The depth reference of the previous step, and whether it was above the base reference.
    previous_ref: Option<(f64, bool)>,
}

impl VerticalAvoidance {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every obstacle.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Remembered obstacle points as (north m, east m, top depth m, slope).
    pub fn remembered(&self) -> impl Iterator<Item = (f64, f64, f64, f64)> + '_ {
        self.memory
            .iter()
            .flatten()
            .map(|r| (r.north_m, r.east_m, r.top_depth_m, r.slope))
    }

    fn along_and_across(input: &VerticalInput, n: f64, e: f64) -> (f64, f64) {
        let (dn, de) = (n - input.north_m, e - input.east_m);
        let (c, s) = (input.heading_rad.cos(), input.heading_rad.sin());
        (dn * c + de * s, -dn * s + de * c)
    }

    fn limit(cfg: &VerticalAvoidanceConfig, r: &Remembered, along_m: f64) -> f64 {
        r.top_depth_m - cfg.safe_height_m + r.slope * along_m.max(0.0)
    }

    /// One step, on the echoes of both sonars: `contacts` of the one scanning the horizontal
    /// plane (put at the vehicle's depth when it measures no elevation), `vertical_contacts`
    /// of the one scanning the vertical plane (measured elevations, put dead ahead).
    ///
    /// An echo is a point of an obstacle's top only where nothing higher was echoed: a pile
    /// that stands from the bottom through the surface shows to the vertical scan as a column
    /// of echoes, and its lower ones are not tops to climb over. So with the horizontal
    /// avoidance on, an echo (or remembered point) within `association_radius_m` horizontally
    /// of an echo that cannot be passed over (its `z_c` above the surface) is left to the
    /// horizontal avoidance too. The vertical scan's echoes are put where the fan's centre
    /// pointed, but may come from anywhere across it (`vertical_fan_half_width_rad`): where
    /// the horizontal scan, which measures bearing, has echoes as far away within that fan
    /// (widened by `association_radius_m` across it), the vertical scan's echo is taken to be
    /// one of them, and it limits only if one of them is passable and inside the corridor.
    /// (Otherwise, as the vehicle turns away from a pile, the vertical scan can catch its lower
    /// part with its upper part already outside the fan, and the vertical avoidance would
    /// climb for it.)
    pub fn update(
        &mut self,
        contacts: &[SonarContact],
        vertical_contacts: &[SonarContact],
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
    ) -> VerticalOutput {
        let base = input.base_depth_ref_m;
        if !cfg.enabled {
            return VerticalOutput {
                depth_ref_m: base,
                ..VerticalOutput::default()
            };
        }
        let echoes = StepEchoes::place(contacts, vertical_contacts, input, cfg);
        self.forget_explained(&echoes, input, cfg);
        // The command the remembered points give here, before this step's echoes: new ramps
        // start from it.
        let current = self.limit_here(input, cfg, base);
        self.remember(&echoes, input, cfg, current);
        let step = self.command(input, cfg, base);
        self.shape(step, input, cfg, base)
    }

    /// Forgets the remembered points this step's echoes explain otherwise: near one that
    /// cannot be passed over, or (seen by the vertical scan) someone else's in its fan.
    fn forget_explained(
        &mut self,
        echoes: &StepEchoes,
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
    ) {
        for m in self.memory.iter_mut() {
            if let Some(r) = m {
                let (along, across) = Self::along_and_across(input, r.north_m, r.east_m);
                let fan_hides =
                    || echoes.fan_elsewhere(cfg, along.hypot(across), across.atan2(along));
                if echoes.near_unpassable(cfg, r.north_m, r.east_m) || (r.fan && fan_hides()) {
                    *m = None;
                }
            }
        }
    }

    /// The lowest limit the remembered points in the corridor give at the vehicle (`base`
    /// without any); marks every point out of view until this step's echoes see it.
    fn limit_here(
        &mut self,
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
        base: f64,
    ) -> f64 {
        let mut current = base;
        for r in self.memory.iter_mut().flatten() {
            r.in_view = false;
            let (along, across) = Self::along_and_across(input, r.north_m, r.east_m);
            if across.abs() <= cfg.corridor_half_width_m {
                current = current.min(Self::limit(cfg, r, along));
            }
        }
        current
    }

    /// Takes this step's echoes of tops to climb over into memory: a point near a remembered
    /// one refreshes it (a higher top steepens its ramp), a new one takes a free slot or the
    /// least constraining point's.
    fn remember(
        &mut self,
        echoes: &StepEchoes,
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
        current: f64,
    ) {
        let base = input.base_depth_ref_m;
        let tagged = echoes
            .horizontal()
            .iter()
            .map(|p| (p, false))
            .chain(echoes.vertical().iter().map(|p| (p, true)));
        for (p, fan) in tagged {
            if p.bearing_rad.abs() > cfg.bearing_window_rad {
                continue;
            }
            let (n, e, top) = (p.north_m, p.east_m, p.top_depth_m);
            let z_c = top - cfg.safe_height_m;
            if z_c >= base - cfg.min_rise_m {
                continue; // passes under the path with room to spare
            }
            if input.horizontal_avoidance_on
                && (z_c < 0.0
                    || echoes.near_unpassable(cfg, n, e)
                    || (fan && echoes.fan_elsewhere(cfg, p.horizontal_m, p.bearing_rad)))
            {
                continue; // cannot be passed over: the horizontal avoidance's
            }
            let (along, _) = Self::along_and_across(input, n, e);
            let slope = ((current - z_c) / along.max(cfg.min_slope_distance_m)).max(0.0);
            let near = self
                .memory
                .iter_mut()
                .flatten()
                .find(|r| (r.north_m - n).hypot(r.east_m - e) <= cfg.association_radius_m);
            if let Some(r) = near {
                r.in_view = true;
                if top < r.top_depth_m {
                    // Higher top: keep this point's limit continuous where the vehicle is,
                    // z_c' + a' d = z_c + a d, so the ramp steepens instead of jumping.
                    let (a_old, _) = Self::along_and_across(input, r.north_m, r.east_m);
                    let l_old = Self::limit(cfg, r, a_old);
                    r.north_m = n;
                    r.east_m = e;
                    r.top_depth_m = top;
                    r.slope = ((l_old - z_c) / along.max(cfg.min_slope_distance_m)).max(0.0);
                }
                continue;
            }
            let new = Remembered {
                north_m: n,
                east_m: e,
                top_depth_m: top,
                slope,
                in_view: true,
                fan,
            };
            if let Some(slot) = self.memory.iter_mut().find(|m| m.is_none()) {
                *slot = Some(new);
                continue;
            }
            // Full: replace the least constraining point if the new one constrains more.
            let new_limit = Self::limit(cfg, &new, along);
            let mut worst: Option<(usize, f64)> = None;
            for (i, m) in self.memory.iter().enumerate() {
                if let Some(r) = m {
                    let (a, _) = Self::along_and_across(input, r.north_m, r.east_m);
                    let l = Self::limit(cfg, r, a);
                    if worst.is_none_or(|(_, wl)| l > wl) {
                        worst = Some((i, l));
                    }
                }
            }
            if let Some((i, l)) = worst
                && new_limit < l
            {
                self.memory[i] = Some(new);
            }
        }
    }

    /// The command the remembered points give (points passed are forgotten), with its rate,
    /// its slope, the speed the climb allows and the count of points.
    fn command(
        &mut self,
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
        base: f64,
    ) -> StepCommand {
        let mut out = StepCommand {
            depth_ref_m: base,
            rate_mps: 0.0,
            slope: 0.0,
            speed_limit_mps: None,
            tracked: 0,
            in_view: 0,
        };
        for m in self.memory.iter_mut() {
            let Some(r) = m else { continue };
            let (along, across) = Self::along_and_across(input, r.north_m, r.east_m);
            if along < -cfg.pass_margin_m {
                *m = None;
                continue;
            }
            out.tracked += 1;
            out.in_view += r.in_view as usize;
            if across.abs() > cfg.corridor_half_width_m {
                continue;
            }
            let z_c = r.top_depth_m - cfg.safe_height_m;
            if cfg.climb_rate_mps > 0.0 && along > 0.0 && z_c >= 0.0 {
                let climb_slope = (input.depth_m - z_c) / along.max(cfg.min_slope_distance_m);
                if climb_slope > 0.0 {
                    let limit = (cfg.climb_rate_mps / climb_slope).max(cfg.min_speed_mps);
                    out.speed_limit_mps =
                        Some(out.speed_limit_mps.map_or(limit, |s: f64| s.min(limit)));
                }
            }
            let l = Self::limit(cfg, r, along);
            // ≤: a ramp that starts exactly at the base reference is reported (and its rate
            // fed forward) from the step it is first seen.
            if l <= out.depth_ref_m {
                out.depth_ref_m = l;
                out.rate_mps = if along > 0.0 {
                    -r.slope * input.speed_mps.max(0.0)
                } else {
                    0.0
                };
                out.slope = r.slope;
            }
        }
        out
    }

    /// The output from the points' command: the altitude floor, no higher than the surface,
    /// back down no faster than the return rate, and the speed limit raised gradually.
    fn shape(
        &mut self,
        step: StepCommand,
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
        base: f64,
    ) -> VerticalOutput {
        let (mut cmd, mut rate) = (step.depth_ref_m, step.rate_mps);
        let mut altitude_floor = false;
        if cfg.min_altitude_m > 0.0 && input.altitude_m.is_finite() {
            let floor = input.depth_m - (cfg.min_altitude_m - input.altitude_m);
            if floor < cmd {
                cmd = floor;
                rate = 0.0;
                altitude_floor = true;
            }
        }
        let mut cmd = cmd.max(0.0);
        let dt = if input.dt_s.is_finite() && input.dt_s > 0.0 {
            input.dt_s
        } else {
            0.0
        };
        // Back down towards the base reference no faster than the return rate.
        if let Some((previous, raised)) = self.previous_ref
            && (raised || input.base_follows_altitude)
            && cfg.return_rate_mps > 0.0
            && cmd > previous + cfg.return_rate_mps * dt
        {
            cmd = previous + cfg.return_rate_mps * dt;
            rate = cfg.return_rate_mps;
        }
        let active = cmd < base - 1e-9;
        self.previous_ref = Some((cmd, active));
        self.speed_limit_mps = match (step.speed_limit_mps, self.speed_limit_mps) {
            (Some(limit), Some(previous)) => {
                Some(limit.min(previous + cfg.speed_recovery_mps2 * dt))
            }
            (Some(limit), None) => Some(limit),
            (None, Some(previous)) => Some(previous + cfg.speed_recovery_mps2 * dt)
                .filter(|raised| *raised < input.base_speed_ref_mps),
            (None, None) => None,
        };
        VerticalOutput {
            depth_ref_m: cmd,
            depth_ref_rate_mps: rate,
            active,
            altitude_floor,
            tracked: step.tracked,
            in_view: step.in_view,
            slope: step.slope,
            speed_limit_mps: self.speed_limit_mps,
        }
    }
}

/// What the remembered points command in one step, before its shaping.
#[derive(Debug, Clone, Copy)]
struct StepCommand {
    depth_ref_m: f64,
    rate_mps: f64,
    slope: f64,
    speed_limit_mps: Option<f64>,
    tracked: usize,
    in_view: usize,
}

/// One step's usable echoes of both scans placed in NED, and where among them something
/// cannot be passed over.
struct StepEchoes {
    horizontal: [EchoPoint; CONTACT_CAPACITY],
    horizontal_len: usize,
    vertical: [EchoPoint; CONTACT_CAPACITY],
    vertical_len: usize,
    unpassable: [(f64, f64); 2 * CONTACT_CAPACITY],
    unpassable_len: usize,
}

impl StepEchoes {
    fn place(
        contacts: &[SonarContact],
        vertical_contacts: &[SonarContact],
        input: &VerticalInput,
        cfg: &VerticalAvoidanceConfig,
    ) -> Self {
        let echo_point = |c: &SonarContact| {
            let usable = c.range_m.is_finite()
                && c.range_m > 0.0
                && c.bearing_rad.is_finite()
                && c.elevation_rad.is_finite()
                && c.strength >= cfg.min_strength;
            if !usable {
                return None;
            }
            let (h, down) = c.horizontal_and_down_m(input.pitch_rad);
            let bearing = input.heading_rad + c.bearing_rad;
            Some(EchoPoint {
                north_m: input.north_m + h * bearing.cos(),
                east_m: input.east_m + h * bearing.sin(),
                top_depth_m: input.depth_m + down,
                horizontal_m: h,
                bearing_rad: c.bearing_rad,
            })
        };
        let place = |scan: &[SonarContact], out: &mut [EchoPoint; CONTACT_CAPACITY]| {
            let mut len = 0;
            for p in scan.iter().take(CONTACT_CAPACITY).filter_map(echo_point) {
                out[len] = p;
                len += 1;
            }
            len
        };
        let mut echoes = Self {
            horizontal: [EchoPoint::default(); CONTACT_CAPACITY],
            horizontal_len: 0,
            vertical: [EchoPoint::default(); CONTACT_CAPACITY],
            vertical_len: 0,
            unpassable: [(0.0, 0.0); 2 * CONTACT_CAPACITY],
            unpassable_len: 0,
        };
        echoes.horizontal_len = place(contacts, &mut echoes.horizontal);
        echoes.vertical_len = place(vertical_contacts, &mut echoes.vertical);
        // Where, in this step's echoes, something cannot be passed over.
        if input.horizontal_avoidance_on {
            let (h, v) = (echoes.horizontal_len, echoes.vertical_len);
            for i in 0..h + v {
                let p = if i < h {
                    echoes.horizontal[i]
                } else {
                    echoes.vertical[i - h]
                };
                if p.top_depth_m - cfg.safe_height_m < 0.0 {
                    echoes.unpassable[echoes.unpassable_len] = (p.north_m, p.east_m);
                    echoes.unpassable_len += 1;
                }
            }
        }
        echoes
    }

    fn horizontal(&self) -> &[EchoPoint] {
        &self.horizontal[..self.horizontal_len]
    }

    fn vertical(&self) -> &[EchoPoint] {
        &self.vertical[..self.vertical_len]
    }

    /// Whether (`n`, `e`) lies within the association radius of an echo that cannot be passed
    /// over.
    fn near_unpassable(&self, cfg: &VerticalAvoidanceConfig, n: f64, e: f64) -> bool {
        self.unpassable[..self.unpassable_len]
            .iter()
            .any(|&(un, ue)| (un - n).hypot(ue - e) <= cfg.association_radius_m)
    }

    /// A vertical-scan echo at this horizontal distance and bearing: the horizontal scan's
    /// echoes that could be the same thing (as far, within the fan). It is someone else's
    /// when there are such echoes and none of them is a passable one in the corridor.
    fn fan_elsewhere(
        &self,
        cfg: &VerticalAvoidanceConfig,
        horizontal_m: f64,
        bearing_rad: f64,
    ) -> bool {
        let mut matched = false;
        // The fan, widened by the association radius across it.
        let half_width = cfg.vertical_fan_half_width_rad
            + cfg
                .association_radius_m
                .atan2(horizontal_m.max(f64::MIN_POSITIVE));
        for p in self.horizontal() {
            if (p.horizontal_m - horizontal_m).abs() > cfg.association_radius_m
                || (p.bearing_rad - bearing_rad).abs() > half_width
            {
                continue;
            }
            matched = true;
            let passable = p.top_depth_m - cfg.safe_height_m >= 0.0;
            let across = p.horizontal_m * p.bearing_rad.sin();
            if passable && across.abs() <= cfg.corridor_half_width_m {
                return false;
            }
        }
        matched
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An echo of a point `ahead_m` in front and `up_m` above the vehicle, pitch 0.
    fn echo(ahead_m: f64, up_m: f64, bearing_rad: f64) -> SonarContact {
        SonarContact {
            range_m: ahead_m.hypot(up_m),
            bearing_rad,
            elevation_rad: (-up_m).atan2(ahead_m),
            strength: 1.0,
        }
    }

    fn at(north_m: f64, depth_m: f64) -> VerticalInput {
        VerticalInput {
            north_m,
            east_m: 0.0,
            depth_m,
            heading_rad: 0.0,
            pitch_rad: 0.0,
            speed_mps: 1.5,
            altitude_m: f64::NAN,
            base_depth_ref_m: 17.0,
            base_follows_altitude: false,
            base_speed_ref_mps: 1.5,
            horizontal_avoidance_on: false,
            dt_s: 0.01,
        }
    }

    /// A pile from the bottom through the surface, 14 m ahead of a vehicle at 6 m (base 6 m),
    /// seen by the head scanning the vertical plane: a column of echoes from 5 m above to 5 m
    /// below. Its lower echoes alone look like a top to climb over (z_c = 8 − 3 = 5 m); with
    /// the ones above the safe height in the same column, the pile is the horizontal
    /// avoidance's. So it is when the horizontal scan puts the pile at the same distance
    /// within the vertical scan's fan (its echoes are put dead ahead, but come from anywhere
    /// across the fan).
    #[test]
    fn a_column_of_echoes_reaching_above_the_safe_height_is_not_climbed_over() {
        let cfg = VerticalAvoidanceConfig::default();
        let input = VerticalInput {
            base_depth_ref_m: 6.0,
            horizontal_avoidance_on: true,
            ..at(0.0, 6.0)
        };
        let lower = [echo(14.0, -2.0, 0.0), echo(14.0, -5.0, 0.0)];
        let mut v = VerticalAvoidance::new();
        let out = v.update(&[], &lower, &input, &cfg);
        assert!(out.tracked > 0 && out.slope > 0.0, "a ramp: {out:?}");
        let column = [
            echo(14.0, -2.0, 0.0),
            echo(14.0, -5.0, 0.0),
            echo(14.0, 0.0, 0.0),
            echo(14.0, 5.0, 0.0),
        ];
        let mut w = VerticalAvoidance::new();
        let out = w.update(&[], &column, &input, &cfg);
        assert!(out.tracked == 0 && out.slope == 0.0, "{out:?}");
        // A point remembered from the lower echoes is forgotten once the column is seen.
        let out = v.update(&[], &column, &input, &cfg);
        assert!(out.tracked == 0, "{out:?}");
        // Echoes of something else 10 m further on still count.
        let both = [column[3], echo(24.0, -2.0, 0.0)];
        let out = w.update(&[], &both, &input, &cfg);
        assert!(out.tracked == 1, "{out:?}");
        // The pile's top seen by the horizontal scan 12° to starboard, at 14 m: the vertical
        // scan's lower echoes at 14 m are the same pile; 30° off, outside its fan, they are not.
        let mut x = VerticalAvoidance::new();
        let off = |deg: f64| echo(14.0, 5.0, f64::to_radians(deg));
        let out = x.update(&[off(12.0)], &lower, &input, &cfg);
        assert!(out.tracked == 0, "{out:?}");
        let out = x.update(&[off(30.0)], &lower, &input, &cfg);
        assert!(out.tracked > 0 && out.slope > 0.0, "{out:?}");
        // Deep (base 17 m), the horizontal scan's echo at 14 m, 12° off, is passable but 2.9 m
        // across: outside the corridor, the vertical scan's echo is that beside the path; dead
        // ahead, it is in the corridor and the vertical scan's echo limits.
        let deep = VerticalInput {
            base_depth_ref_m: 17.0,
            horizontal_avoidance_on: true,
            ..at(0.0, 17.0)
        };
        let below = [echo(14.0, -2.0, 0.0)];
        let beside = echo(14.0, 0.0, 15f64.to_radians());
        let mut y = VerticalAvoidance::new();
        let out = y.update(&[beside], &below, &deep, &cfg);
        assert!(out.tracked == 0, "{out:?}");
        let out = y.update(&[echo(14.0, 0.0, 0.0), beside], &below, &deep, &cfg);
        assert!(out.tracked > 0 && out.slope > 0.0, "{out:?}");
    }

    /// Obstacle top 1 m above the vehicle (16 m) seen 30 m ahead from 17 m: z_c = 16 − 3 = 13,
    /// a = (17 − 13)/30 = 0.1333; the limit is 17 at detection, 15 halfway, 13 over the top.
    #[test]
    fn sloping_depth_command() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        let out = v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        assert!((out.slope - 4.0 / 30.0).abs() < 1e-9, "{out:?}");
        assert!((out.depth_ref_m - 17.0).abs() < 1e-9);
        assert!((out.depth_ref_rate_mps + 1.5 * 4.0 / 30.0).abs() < 1e-9);
        assert_eq!((out.tracked, out.in_view), (1, 1));
        // Still seen from 15 m further on, flying the ramp (at 15 m depth).
        let out = v.update(&[echo(15.0, -1.0, 0.0)], &[], &at(15.0, 15.0), &cfg);
        assert!((out.depth_ref_m - 15.0).abs() < 1e-9, "{out:?}");
        assert!(out.active);
        // A side echo or a point well below the path changes nothing.
        let mut w = VerticalAvoidance::new();
        let out = w.update(&[echo(30.0, 1.0, 0.5)], &[], &at(0.0, 17.0), &cfg);
        assert_eq!((out.tracked, out.depth_ref_m), (0, 17.0));
        let out = w.update(&[echo(30.0, -2.8, 0.0)], &[], &at(0.0, 17.0), &cfg);
        assert_eq!(out.tracked, 0, "needs only 0.2 m of rise: below min_rise_m");
        let off = VerticalAvoidanceConfig {
            enabled: false,
            ..cfg
        };
        assert_eq!(
            w.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &off)
                .depth_ref_m,
            17.0
        );
    }

    /// The echo drops out (blind spot below the scan) 8 m before the obstacle: the point is
    /// dead-reckoned, the ramp continues and holds 13 m until 5 m past it, then the base returns.
    #[test]
    fn blind_spot_dead_reckoning() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        for n in [5.0, 10.0, 15.0, 20.0] {
            let depth = 13.0 + 4.0 / 30.0 * (30.0 - n);
            let out = v.update(
                &[echo(30.0 - n, depth - 16.0, 0.0)],
                &[],
                &at(n, depth),
                &cfg,
            );
            assert!((out.depth_ref_m - depth).abs() < 1e-9, "{n}: {out:?}");
        }
        for (n, want) in [
            (22.0, 13.0 + 4.0 / 30.0 * 8.0),
            (26.0, 13.0 + 4.0 / 30.0 * 4.0),
            (30.0, 13.0),
            (34.9, 13.0),
        ] {
            let out = v.update(&[], &[], &at(n, 13.5), &cfg);
            assert!((out.depth_ref_m - want).abs() < 1e-9, "{n}: {out:?}");
            assert_eq!((out.tracked, out.in_view), (1, 0), "dead-reckoned");
            assert!(out.active);
        }
        // Forgotten: the reference goes back down at the return rate (0.15 m/s).
        let out = v.update(&[], &[], &at(35.1, 13.0), &cfg);
        assert_eq!(out.tracked, 0);
        assert!((out.depth_ref_m - 13.0015).abs() < 1e-9, "{out:?}");
        assert!(out.active);
    }

    /// A higher top seen later steepens the ramp from the current command (no jump); a second
    /// obstacle behind the first is remembered while the first dominates.
    #[test]
    fn higher_top_and_second_obstacle() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        let on_ramp = 13.0 + 4.0 / 30.0 * 20.0; // 15.667 m, 20 m before the point
        // The same point (within 2 m) now shows its top at 15 m: z_c = 12 and the new slope
        // (15.667 − 12)/20 = 0.1833 continues from the current command.
        let out = v.update(
            &[echo(20.0, on_ramp - 15.0, 0.0)],
            &[],
            &at(10.0, on_ramp),
            &cfg,
        );
        let want = (on_ramp - 12.0) / 20.0;
        assert!((out.slope - want).abs() < 1e-9, "{out:?}");
        assert!((out.depth_ref_m - on_ramp).abs() < 1e-9, "{out:?}");
        assert_eq!(out.tracked, 1);
        let out = v.update(&[], &[], &at(20.0, 14.0), &cfg);
        assert!((out.depth_ref_m - (12.0 + want * 10.0)).abs() < 1e-9);
        let out = v.update(&[echo(40.0, 0.0, 0.0)], &[], &at(20.0, 14.0), &cfg);
        assert_eq!(out.tracked, 2);
        assert!(
            (out.depth_ref_m - (12.0 + want * 10.0)).abs() < 1e-9,
            "first still limits"
        );
    }

    /// Top 1 m above the vehicle 30 m ahead from 17 m: z_c = 13, the climb needs 4 m in 30 m
    /// (s = 0.1333), so 0.08 m/s of climb allows 0.6 m/s; 20 m on, 4 m in 10 m → 0.3 m/s (the
    /// floor; 0.2 unfloored). An obstacle too tall to climb over (z_c above the surface) does
    /// not slow the vehicle.
    #[test]
    fn the_speed_is_limited_to_what_the_climb_rate_allows() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        let out = v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        let limit = out.speed_limit_mps.expect("a limit");
        assert!((limit - 0.6).abs() < 1e-9, "{out:?}");
        let out = v.update(&[], &[], &at(20.0, 17.0), &cfg);
        assert!((out.speed_limit_mps.unwrap() - 0.3).abs() < 1e-9, "{out:?}");

        let mut v = VerticalAvoidance::new();
        let tall = v.update(&[echo(30.0, 16.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        assert!(tall.speed_limit_mps.is_none(), "{tall:?}");
        let tall = v.update(&[], &[], &at(15.0, 17.0), &cfg);
        assert!(tall.active && tall.speed_limit_mps.is_none(), "{tall:?}");

        // With the horizontal avoidance on, the same obstacle is left to it: no order to
        // surface in front of it. One that can be climbed over is still climbed over.
        let beside = VerticalInput {
            horizontal_avoidance_on: true,
            ..at(0.0, 17.0)
        };
        let mut v = VerticalAvoidance::new();
        let tall = v.update(&[echo(30.0, 16.0, 0.0)], &[], &beside, &cfg);
        assert!(!tall.active && tall.tracked == 0, "{tall:?}");
        assert_eq!(tall.depth_ref_m, 17.0);
        let low = v.update(&[echo(30.0, 1.0, 0.0)], &[], &beside, &cfg);
        assert!(low.tracked == 1 && low.speed_limit_mps.is_some(), "{low:?}");

        let off = VerticalAvoidanceConfig {
            climb_rate_mps: 0.0,
            ..cfg
        };
        let mut v = VerticalAvoidance::new();
        let out = v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &off);
        assert!(out.speed_limit_mps.is_none(), "{out:?}");
    }

    /// Once the vehicle is at z_c the limit no longer applies, and it is raised at 0.05 m/s²
    /// (0.0005 per 10 ms step) until it reaches the mission's 1.5 m/s, then released.
    #[test]
    fn the_speed_limit_is_raised_gradually_then_released() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        let first = v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        assert!((first.speed_limit_mps.unwrap() - 0.6).abs() < 1e-9);
        let level = v.update(&[], &[], &at(1.0, 13.0), &cfg);
        assert!(
            (level.speed_limit_mps.unwrap() - 0.6005).abs() < 1e-9,
            "{level:?}"
        );
        let mut steps = 1;
        let mut last = level;
        while last.speed_limit_mps.is_some() && steps < 10_000 {
            last = v.update(&[], &[], &at(1.0, 13.0), &cfg);
            steps += 1;
        }
        // (1.5 − 0.6) / 0.0005 = 1800 steps.
        assert!((1799..=1801).contains(&steps), "{steps} steps");
    }

    /// Past the obstacle the reference goes back down at 0.15 m/s (0.0015 per step), with
    /// that rate fed forward; an altitude reference that deepens is ramped the same way,
    /// a depth waypoint's is not.
    #[test]
    fn the_reference_returns_down_at_the_return_rate() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        v.update(&[echo(30.0, 1.0, 0.0)], &[], &at(0.0, 17.0), &cfg);
        let over = v.update(&[], &[], &at(30.0, 13.0), &cfg);
        assert!((over.depth_ref_m - 13.0).abs() < 1e-9, "{over:?}");
        // 36 m: more than pass_margin_m past the point, forgotten.
        let after = v.update(&[], &[], &at(36.0, 13.0), &cfg);
        assert_eq!(after.tracked, 0);
        assert!(
            (after.depth_ref_m - 13.0015).abs() < 1e-9 && after.active,
            "{after:?}"
        );
        assert!((after.depth_ref_rate_mps - 0.15).abs() < 1e-12);

        let following = VerticalInput {
            base_follows_altitude: true,
            base_depth_ref_m: 11.0,
            ..at(0.0, 11.0)
        };
        let mut v = VerticalAvoidance::new();
        v.update(&[], &[], &following, &cfg);
        let bottom_falls_away = VerticalInput {
            base_depth_ref_m: 17.0,
            ..following
        };
        let out = v.update(&[], &[], &bottom_falls_away, &cfg);
        assert!((out.depth_ref_m - 11.0015).abs() < 1e-9, "{out:?}");

        let depth_waypoint = VerticalInput {
            base_depth_ref_m: 11.0,
            ..at(0.0, 11.0)
        };
        let mut v = VerticalAvoidance::new();
        v.update(&[], &[], &depth_waypoint, &cfg);
        let out = v.update(&[], &[], &at(0.0, 11.0), &cfg);
        assert_eq!(out.depth_ref_m, 17.0);
    }

    #[test]
    fn altitude_floor() {
        let cfg = VerticalAvoidanceConfig::default();
        let mut v = VerticalAvoidance::new();
        let input = VerticalInput {
            altitude_m: 1.0,
            ..at(0.0, 17.0)
        };
        let out = v.update(&[], &[], &input, &cfg);
        assert!(
            out.altitude_floor && (out.depth_ref_m - 16.5).abs() < 1e-12,
            "{out:?}"
        );
        let input = VerticalInput {
            altitude_m: 3.0,
            ..at(0.0, 17.0)
        };
        assert!(!v.update(&[], &[], &input, &cfg).altitude_floor);
    }
}
