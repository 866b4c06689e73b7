//! The failsafe matrix: each row's condition from the latest readings, debounced, with
//! hysteresis, its action escalated while it persists; the action in force is the highest of
//! them, and surface and above latch until an operator clears them. Pure logic: readings and
//! the time come in, the [`SafetyStatus`] goes out. Fixed-size state; [`Matrix::step`] does
//! not allocate.

use crate::config::{ROWS, SafetyConfig};
use crate::energy::BatteryCount;
use crate::region::{distance_m, inside_polygon};
use ipc_types::condition::{self, NAMES};
use ipc_types::text::NoteText;
use ipc_types::{ControlMode, Header, SafetyAction, SafetyStatus, Text96, source, status};
use std::fmt::Write as _;

const NS: f64 = 1e9;

/// What the hull monitor last said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullReading {
    pub stamp_ns: u64,
    pub leak_detectors: u8,
    pub internal_pressure_pa: f64,
    pub internal_temperature_c: f64,
    pub battery_voltage_v: f64,
    pub battery_current_a: f64,
}

/// What navigation last said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavReading {
    pub stamp_ns: u64,
    /// Navigating or dead-reckoning, with a finite position.
    pub valid: bool,
    pub north_m: f64,
    pub east_m: f64,
    /// Horizontal position σ (m).
    pub position_sigma_m: f64,
}

/// Navigation older than this is unusable (s): control's own time-out.
const NAV_TIMEOUT_S: f64 = 0.5;
/// A DVL altitude or a setpoint older than this is not current (s).
const READING_TIMEOUT_S: f64 = 2.0;
/// The depth history the stuck row reads: one entry per cycle at most every half second.
const DEPTH_HISTORY: usize = 128;

/// One row's debounce and escalation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct RowState {
    tripped: bool,
    condition_since_ns: Option<u64>,
    clear_since_ns: Option<u64>,
    tripped_at_ns: u64,
    action: SafetyAction,
}

/// What a successor supervisor goes on from ([`crate::stage`]'s checkpoint).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Resume {
    /// The latched action (`SafetyAction as u32`) and its row's bit index.
    pub latched: u32,
    pub latched_cause: u32,
    pub trips: u32,
    pub ever_tripped: u32,
    /// The battery's count (A h); NaN when none yet.
    pub remaining_ah: f64,
    pub mission_time_s: f64,
}

/// The matrix and the readings it judges.
#[derive(Debug, Clone)]
pub struct Matrix {
    config: SafetyConfig,
    start_ns: u64,
    rows: [RowState; ROWS],
    depth: Option<(u64, f64)>,
    altitude: Option<(u64, f64)>,
    hull: Option<HullReading>,
    nav: Option<NavReading>,
    launcher_seen_ns: Option<u64>,
    abort: bool,
    control: Option<(u64, ControlMode)>,
    mission_time_s: f64,
    mission_seen_ns: Option<u64>,
    battery: BatteryCount,
    depth_history: [(u64, f64); DEPTH_HISTORY],
    depth_history_len: usize,
    depth_history_next: usize,
    latched: SafetyAction,
    latched_cause: u32,
    trips: u32,
    ever_tripped: u32,
    in_force: SafetyAction,
    in_force_since_ns: u64,
    cause: u32,
    hold_depth_m: f64,
    reason: Text96,
}

fn age_s(stamp_ns: u64, now_ns: u64) -> f64 {
    now_ns.saturating_sub(stamp_ns) as f64 / NS
}

/// Over `limit`, or still over `limit − hysteresis` once tripped.
fn over(value: f64, limit: f64, hysteresis: f64, tripped: bool) -> bool {
    value > if tripped { limit - hysteresis } else { limit }
}

/// Under `limit`, or still under `limit + hysteresis` once tripped.
fn under(value: f64, limit: f64, hysteresis: f64, tripped: bool) -> bool {
    value < if tripped { limit + hysteresis } else { limit }
}

impl Matrix {
    /// The matrix of `config`, started at `start_ns`, going on from a predecessor's `resume`.
    pub fn new(config: SafetyConfig, start_ns: u64, resume: Option<Resume>) -> Self {
        let battery = BatteryCount::new(&config.battery);
        let mut matrix = Self {
            config,
            start_ns,
            rows: [RowState::default(); ROWS],
            depth: None,
            altitude: None,
            hull: None,
            nav: None,
            launcher_seen_ns: None,
            abort: false,
            control: None,
            mission_time_s: 0.0,
            mission_seen_ns: None,
            battery,
            depth_history: [(0, 0.0); DEPTH_HISTORY],
            depth_history_len: 0,
            depth_history_next: 0,
            latched: SafetyAction::None,
            latched_cause: u32::MAX,
            trips: 0,
            ever_tripped: 0,
            in_force: SafetyAction::None,
            in_force_since_ns: 0,
            cause: u32::MAX,
            hold_depth_m: f64::NAN,
            reason: Text96::empty(),
        };
        if let Some(r) = resume {
            matrix.latched = SafetyAction::ALL
                .get(r.latched as usize)
                .copied()
                .unwrap_or(SafetyAction::None);
            matrix.latched_cause = r.latched_cause;
            matrix.trips = r.trips;
            matrix.ever_tripped = r.ever_tripped;
            matrix.battery.resume(r.remaining_ah);
            if r.mission_time_s.is_finite() && r.mission_time_s >= 0.0 {
                matrix.mission_time_s = r.mission_time_s;
            }
        }
        matrix
    }

    /// Counts the inputs' silence from `start_ns` (the first cycle) rather than from `new`'s.
    pub fn start_at(&mut self, start_ns: u64) {
        self.start_ns = start_ns;
    }

    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// A depth sensor sample (valid ones only).
    pub fn on_depth(&mut self, stamp_ns: u64, depth_m: f64) {
        if !depth_m.is_finite() {
            return;
        }
        self.depth = Some((stamp_ns, depth_m));
        let newest = self
            .depth_history_next
            .checked_sub(1)
            .unwrap_or(DEPTH_HISTORY - 1);
        if self.depth_history_len > 0 && self.depth_history[newest].0 == stamp_ns {
            self.depth_history[newest].1 = depth_m;
        } else if self.depth_history_len == 0
            || stamp_ns >= self.depth_history[newest].0 + 500_000_000
        {
            self.depth_history[self.depth_history_next] = (stamp_ns, depth_m);
            self.depth_history_next = (self.depth_history_next + 1) % DEPTH_HISTORY;
            self.depth_history_len = (self.depth_history_len + 1).min(DEPTH_HISTORY);
        }
    }

    /// A DVL altitude (valid ones only).
    pub fn on_altitude(&mut self, stamp_ns: u64, altitude_m: f64) {
        if altitude_m.is_finite() {
            self.altitude = Some((stamp_ns, altitude_m));
        }
    }

    pub fn on_hull(&mut self, reading: HullReading) {
        self.battery.on_reading(&reading);
        self.hull = Some(reading);
    }

    pub fn on_nav(&mut self, reading: NavReading) {
        self.nav = Some(reading);
    }

    /// A `launcher/status` at `seen_ns`, with its abort flag.
    pub fn on_launcher(&mut self, seen_ns: u64, abort_latched: bool) {
        self.launcher_seen_ns = Some(seen_ns);
        self.abort |= abort_latched;
    }

    /// The latched abort, as the abort latch holds it.
    pub fn set_abort(&mut self, active: bool) {
        self.abort = active;
    }

    /// A control setpoint: its mode, for the rows that depend on it (navigation, mission time).
    pub fn on_setpoint(&mut self, stamp_ns: u64, mode: ControlMode) {
        if mode == ControlMode::Mission {
            if let Some(seen) = self.mission_seen_ns {
                let dt = age_s(seen, stamp_ns);
                // A gap (control restarted, a pause) does not count as mission time.
                if dt < READING_TIMEOUT_S {
                    self.mission_time_s += dt;
                }
            }
            self.mission_seen_ns = Some(stamp_ns);
        } else {
            self.mission_seen_ns = None;
        }
        self.control = Some((stamp_ns, mode));
    }

    /// An operator's clear: the latch goes, every row starts over (those still holding trip
    /// again after their debounce).
    pub fn clear(&mut self) {
        self.latched = SafetyAction::None;
        self.latched_cause = u32::MAX;
        self.rows = [RowState::default(); ROWS];
        self.ever_tripped = 0;
        self.in_force = SafetyAction::None;
        self.cause = u32::MAX;
    }

    /// What a successor goes on from.
    pub fn resume_record(&self) -> Resume {
        Resume {
            latched: self.latched as u32,
            latched_cause: self.latched_cause,
            trips: self.trips,
            ever_tripped: self.ever_tripped,
            remaining_ah: self.battery.remaining_ah(),
            mission_time_s: self.mission_time_s,
        }
    }

    /// The stuck row's rise rate (m/s, up positive) over the configured window; `None` until
    /// the history spans it.
    pub fn rise_rate_mps(&self) -> Option<f64> {
        let (now_ns, depth_now) = self.depth?;
        let window_ns = (self.config.stuck_window_s * NS) as u64;
        let then = (0..self.depth_history_len)
            .map(|i| self.depth_history[i])
            .filter(|(t, _)| *t + window_ns <= now_ns)
            .max_by_key(|(t, _)| *t)?;
        let dt = age_s(then.0, now_ns);
        (dt > 0.0).then(|| (then.1 - depth_now) / dt)
    }

    fn silent(&self, stamp_ns: Option<u64>, now_ns: u64, limit_s: f64) -> bool {
        let since = stamp_ns.unwrap_or(self.start_ns);
        let grace = if stamp_ns.is_none() {
            self.config.start_grace_s
        } else {
            0.0
        };
        age_s(since, now_ns) > limit_s + grace
    }

    fn control_needs_navigation(&self, now_ns: u64) -> bool {
        self.control.is_some_and(|(t, mode)| {
            age_s(t, now_ns) < READING_TIMEOUT_S
                && matches!(
                    mode,
                    ControlMode::HeadingHold | ControlMode::DepthHold | ControlMode::Mission
                )
        })
    }

    /// Whether row `index`'s condition holds now.
    fn condition(&self, index: usize, now_ns: u64) -> bool {
        let row = &self.config.rows[index];
        let tripped = self.rows[index].tripped;
        let (limit, hyst) = (row.limit, row.hysteresis);
        let hull = self.hull.as_ref();
        let depth = self.depth.map(|(_, d)| d);
        match 1u32 << index {
            condition::LEAK => hull.is_some_and(|h| h.leak_detectors != 0),
            condition::HULL_PRESSURE => {
                hull.is_some_and(|h| over(h.internal_pressure_pa, limit, hyst, tripped))
            }
            condition::HULL_TEMPERATURE => {
                hull.is_some_and(|h| over(h.internal_temperature_c, limit, hyst, tripped))
            }
            condition::BATTERY_LOW | condition::BATTERY_CRITICAL => {
                hull.is_some_and(|h| under(h.battery_voltage_v, limit, hyst, tripped))
            }
            condition::ENERGY => {
                let needed = self.needed_ah();
                let reserve = if tripped { limit + hyst } else { limit };
                let left = self.battery.remaining_ah();
                needed.is_finite() && left.is_finite() && left < needed * (1.0 + reserve)
            }
            condition::DEPTH_WARN | condition::DEPTH_RATED => {
                depth.is_some_and(|d| over(d, limit, hyst, tripped))
            }
            condition::ALTITUDE => self.altitude.is_some_and(|(t, a)| {
                age_s(t, now_ns) < READING_TIMEOUT_S && under(a, limit, hyst, tripped)
            }),
            condition::REGION => self.nav.is_some_and(|n| {
                let from_origin = n.north_m.hypot(n.east_m);
                n.valid
                    && (over(from_origin, limit, hyst, tripped)
                        || !inside_polygon(&self.config.region.polygon_ne_m, n.north_m, n.east_m))
            }),
            condition::MISSION_TIME => self.mission_time_s > limit,
            condition::STUCK => {
                self.in_force >= SafetyAction::Surface
                    && depth.is_some_and(|d| d > self.config.surface_depth_m)
                    && self.rise_rate_mps().is_some_and(|rate| rate < limit)
            }
            condition::NAVIGATION => {
                self.control_needs_navigation(now_ns)
                    && !self.nav.is_some_and(|n| {
                        n.valid
                            && age_s(n.stamp_ns, now_ns) <= NAV_TIMEOUT_S
                            && !over(n.position_sigma_m, limit, hyst, tripped)
                    })
            }
            condition::CRITICAL_PROCESS => self.abort,
            condition::LAUNCHER_LOST => self
                .launcher_seen_ns
                .is_some_and(|t| age_s(t, now_ns) > limit),
            condition::HULL_MONITOR_LOST => {
                self.silent(self.hull.map(|h| h.stamp_ns), now_ns, limit)
            }
            condition::DEPTH_SENSOR_LOST => self.silent(self.depth.map(|(t, _)| t), now_ns, limit),
            _ => false,
        }
    }

    /// The charge the way home needs (A h), without the reserve; NaN without a position.
    pub fn needed_ah(&self) -> f64 {
        let Some(n) = self.nav.filter(|n| n.valid) else {
            return f64::NAN;
        };
        let r = &self.config.return_to;
        let distance = distance_m([n.north_m, n.east_m], r.point_ne_m);
        distance / r.speed_mps * r.current_a / 3600.0
    }

    /// One cycle at `now_ns`: every row judged, the action in force decided.
    pub fn step(&mut self, now_ns: u64) -> SafetyStatus {
        let mut tripped_bits = 0u32;
        let mut action = self.latched;
        let mut cause = self.latched_cause;
        #[allow(clippy::needless_range_loop)] // the row's state, config and name by index
        for index in 0..ROWS {
            let row = self.config.rows[index];
            if !row.enabled {
                self.rows[index] = RowState::default();
                continue;
            }
            let holds = self.condition(index, now_ns);
            let state = &mut self.rows[index];
            if holds {
                state.clear_since_ns = None;
                let since = *state.condition_since_ns.get_or_insert(now_ns);
                if !state.tripped && age_s(since, now_ns) >= row.trip_after_s {
                    state.tripped = true;
                    state.tripped_at_ns = now_ns;
                    state.action = row.action;
                    self.trips = self.trips.saturating_add(1);
                    self.ever_tripped |= 1 << index;
                    tracing::warn!(row = NAMES[index], action = row.action.name(), "tripped");
                }
            } else {
                state.condition_since_ns = None;
                if state.tripped {
                    let since = *state.clear_since_ns.get_or_insert(now_ns);
                    if age_s(since, now_ns) >= row.clear_after_s {
                        tracing::info!(row = NAMES[index], "cleared");
                        *state = RowState::default();
                    }
                }
            }
            if !state.tripped {
                continue;
            }
            if row.then > state.action && age_s(state.tripped_at_ns, now_ns) >= row.escalate_after_s
            {
                state.action = row.then;
                tracing::warn!(row = NAMES[index], action = row.then.name(), "escalated");
            }
            tripped_bits |= 1 << index;
            if row.latch && state.action >= SafetyAction::Surface && state.action > self.latched {
                self.latched = state.action;
                self.latched_cause = index as u32;
            }
            if state.action > action {
                action = state.action;
                cause = index as u32;
            }
        }
        if self.latched > action {
            action = self.latched;
            cause = self.latched_cause;
        }
        if action != self.in_force || cause != self.cause {
            if action != self.in_force {
                self.in_force_since_ns = now_ns;
            }
            self.hold_depth_m = self.hold_depth_for(cause);
            self.reason = self.reason_for(cause, action);
        }
        self.in_force = action;
        self.cause = cause;
        SafetyStatus {
            header: Header {
                stamp_ns: now_ns,
                origin_ns: now_ns,
                source: source::SAFETY,
                status: status::VALID,
                ..Header::default()
            },
            action,
            tripped: tripped_bits,
            ever_tripped: self.ever_tripped,
            cause,
            trips: self.trips,
            latched: self.latched >= SafetyAction::Surface,
            reserved: [0; 3],
            action_since_ns: if action == SafetyAction::None {
                0
            } else {
                self.in_force_since_ns
            },
            hold_depth_m: self.hold_depth_m,
            return_ne_m: self.config.return_to.point_ne_m,
            speed_mps: self.config.return_to.speed_mps,
            remaining_ah: self.battery.remaining_ah(),
            needed_ah: self.needed_ah(),
            reason: self.reason,
        }
    }

    /// Where a hold for row `cause` keeps the vehicle (m): shallower than the warning depth,
    /// or climbed to the minimum altitude; NaN: the depth at the trip.
    fn hold_depth_for(&self, cause: u32) -> f64 {
        let Some(row) = self.config.rows.get(cause as usize) else {
            return f64::NAN;
        };
        let depth = self.depth.map_or(f64::NAN, |(_, d)| d);
        match 1u32 << cause {
            condition::DEPTH_WARN => (row.limit - row.hysteresis).max(0.0),
            condition::ALTITUDE => match self.altitude {
                Some((_, altitude)) if depth.is_finite() => {
                    (depth - (row.limit + row.hysteresis - altitude)).max(0.0)
                }
                _ => 0.0,
            },
            _ => depth,
        }
    }

    fn reason_for(&self, cause: u32, action: SafetyAction) -> Text96 {
        let Some(name) = NAMES.get(cause as usize) else {
            return Text96::empty();
        };
        let row = &self.config.rows[cause as usize];
        let mut text = NoteText::new();
        let _ = write!(text, "{name} → {}: ", action.name());
        let hull = self.hull;
        let depth = self.depth.map_or(f64::NAN, |(_, d)| d);
        let _ = match 1u32 << cause {
            condition::LEAK => write!(
                text,
                "detectors {:#04x} wet",
                hull.map_or(0, |h| h.leak_detectors)
            ),
            condition::HULL_PRESSURE => write!(
                text,
                "{:.1} kPa inside, limit {:.1}",
                hull.map_or(f64::NAN, |h| h.internal_pressure_pa) / 1e3,
                row.limit / 1e3
            ),
            condition::HULL_TEMPERATURE => write!(
                text,
                "{:.1} °C inside, limit {:.1}",
                hull.map_or(f64::NAN, |h| h.internal_temperature_c),
                row.limit
            ),
            condition::BATTERY_LOW | condition::BATTERY_CRITICAL => write!(
                text,
                "{:.2} V, limit {:.2}",
                hull.map_or(f64::NAN, |h| h.battery_voltage_v),
                row.limit
            ),
            condition::ENERGY => write!(
                text,
                "{:.2} A h left, home needs {:.2}",
                self.battery.remaining_ah(),
                self.needed_ah()
            ),
            condition::DEPTH_WARN | condition::DEPTH_RATED => {
                write!(text, "{depth:.1} m deep, limit {:.1}", row.limit)
            }
            condition::ALTITUDE => write!(
                text,
                "{:.1} m above the bottom, limit {:.1}",
                self.altitude.map_or(f64::NAN, |(_, a)| a),
                row.limit
            ),
            condition::REGION => write!(
                text,
                "at {:.0} m from the origin, limit {:.0}",
                self.nav.map_or(f64::NAN, |n| n.north_m.hypot(n.east_m)),
                row.limit
            ),
            condition::MISSION_TIME => write!(
                text,
                "{:.0} s in the mission, limit {:.0}",
                self.mission_time_s, row.limit
            ),
            condition::STUCK => write!(
                text,
                "rising {:.3} m/s at {depth:.1} m",
                self.rise_rate_mps().unwrap_or(f64::NAN)
            ),
            condition::NAVIGATION => write!(
                text,
                "σ {:.1} m, limit {:.1}",
                self.nav.map_or(f64::NAN, |n| n.position_sigma_m),
                row.limit
            ),
            condition::CRITICAL_PROCESS => write!(text, "the launcher's abort"),
            condition::LAUNCHER_LOST => write!(text, "no launcher status for {:.1} s", row.limit),
            condition::HULL_MONITOR_LOST => write!(text, "hull monitor silent"),
            condition::DEPTH_SENSOR_LOST => write!(text, "depth sensor silent"),
            _ => Ok(()),
        };
        Text96::new(text.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Row;
    use SafetyAction::{DropWeight, Hold, Override, Return, Surface, Warn};

    const S: u64 = 1_000_000_000;
    const MS: u64 = 1_000_000;

    fn hull(stamp_ns: u64) -> HullReading {
        HullReading {
            stamp_ns,
            leak_detectors: 0,
            internal_pressure_pa: 101_300.0,
            internal_temperature_c: 20.0,
            battery_voltage_v: 16.0,
            battery_current_a: 2.0,
        }
    }

    fn nav(stamp_ns: u64, north_m: f64, east_m: f64) -> NavReading {
        NavReading {
            stamp_ns,
            valid: true,
            north_m,
            east_m,
            position_sigma_m: 1.0,
        }
    }

    /// Every 50 ms from `from` to `to` (s): the readings `feed` gives, then a step; the last
    /// status.
    fn run(
        m: &mut Matrix,
        from_s: f64,
        to_s: f64,
        mut feed: impl FnMut(&mut Matrix, u64),
    ) -> SafetyStatus {
        let mut t = (from_s * 1e9) as u64;
        let mut last = SafetyStatus::default();
        while t <= (to_s * 1e9) as u64 {
            feed(m, t);
            last = m.step(t);
            t += 50 * MS;
        }
        last
    }

    /// The readings of a healthy vehicle at `depth_m`, 10 m north of home, control in `mode`.
    fn vehicle(m: &mut Matrix, t: u64, depth_m: f64, mode: ControlMode) {
        m.on_hull(hull(t));
        m.on_depth(t, depth_m);
        m.on_nav(nav(t, 10.0, 0.0));
        m.on_launcher(t, false);
        m.on_setpoint(t, mode);
    }

    /// … at 2 m in depth hold.
    fn healthy(m: &mut Matrix, t: u64) {
        vehicle(m, t, 2.0, ControlMode::DepthHold);
    }

    #[test]
    fn a_healthy_vehicle_trips_nothing() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        let status = run(&mut m, 0.0, 30.0, healthy);
        assert_eq!(status.action, SafetyAction::None, "{}", status.reason);
        assert_eq!(status.tripped, 0);
        assert_eq!(status.trips, 0);
    }

    #[test]
    fn a_leak_is_debounced_then_surfaces_and_escalates_to_the_override() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        run(&mut m, 0.0, 1.0, healthy);
        let wet = |m: &mut Matrix, t| {
            healthy(m, t);
            m.on_hull(HullReading {
                leak_detectors: 0b01,
                ..hull(t)
            });
        };
        // A wet blip shorter than the debounce trips nothing.
        let blip = run(&mut m, 1.05, 1.3, wet);
        assert_eq!(blip.action, SafetyAction::None);
        run(&mut m, 1.35, 3.0, healthy);
        let leak = run(&mut m, 3.05, 3.6, wet);
        assert_eq!(leak.action, Surface, "{}", leak.reason);
        assert_eq!(leak.tripped, condition::LEAK);
        assert!(leak.latched);
        assert!(
            leak.reason.as_str().starts_with("leak → surface"),
            "{}",
            leak.reason
        );
        // Surfaced, still wet.
        let surfaced = |m: &mut Matrix, t| {
            vehicle(m, t, 0.2, ControlMode::Surface);
            m.on_hull(HullReading {
                leak_detectors: 0b01,
                ..hull(t)
            });
        };
        let later = run(&mut m, 3.65, 3.55 + 20.0, surfaced);
        assert_eq!(later.action, Override, "20 s of leak: override");
        // Dry again: the row clears, the override stays latched until an operator clears it.
        let dry = run(&mut m, 24.0, 40.0, |m, t| {
            vehicle(m, t, 0.2, ControlMode::Surface)
        });
        assert_eq!(dry.tripped, 0);
        assert_eq!(dry.action, Override);
        assert_eq!(dry.ever_tripped, condition::LEAK);
        m.clear();
        assert_eq!(m.step(40 * S + 1).action, SafetyAction::None);
    }

    #[test]
    fn depth_past_the_warning_holds_shallower_and_clears_with_hysteresis() {
        let mut config = SafetyConfig::default();
        config.rows[6] = Row {
            limit: 5.0,
            hysteresis: 1.0,
            ..config.rows[6]
        };
        let mut m = Matrix::new(config, 0, None);
        let at = |depth_m: f64| {
            move |m: &mut Matrix, t| {
                healthy(m, t);
                m.on_depth(t, depth_m);
            }
        };
        let deep = run(&mut m, 0.0, 2.0, at(5.5));
        assert_eq!(deep.action, Hold, "{}", deep.reason);
        assert_eq!(deep.hold_depth_m, 4.0, "limit − hysteresis");
        // Back above the limit but within the hysteresis: still tripped.
        let within = run(&mut m, 2.05, 10.0, at(4.5));
        assert_eq!(within.action, Hold);
        let back = run(&mut m, 10.05, 20.0, at(3.5));
        assert_eq!(back.action, SafetyAction::None, "a hold does not latch");
    }

    #[test]
    fn past_the_rated_depth_overrides_then_drops_the_weight() {
        let mut config = SafetyConfig::default();
        config.rows[7].limit = 10.0;
        let mut m = Matrix::new(config, 0, None);
        let deep = |m: &mut Matrix, t| {
            healthy(m, t);
            m.on_depth(t, 10.5);
        };
        assert_eq!(run(&mut m, 0.0, 1.0, deep).action, Override);
        assert_eq!(run(&mut m, 1.05, 12.0, deep).action, DropWeight);
    }

    #[test]
    fn surfacing_without_rising_is_stuck_and_overrides() {
        let mut config = SafetyConfig::default();
        config.rows[10].limit = 1.0; // mission_time: trips at once in a mission
        let mut m = Matrix::new(config, 0, None);
        let in_mission = |m: &mut Matrix, t| vehicle(m, t, 8.0, ControlMode::Mission);
        let surfacing = run(&mut m, 0.0, 2.0, in_mission);
        assert_eq!(surfacing.action, Surface, "{}", surfacing.reason);
        assert_eq!(surfacing.cause, 10);
        // Surfacing commanded, the depth stays at 8 m: stuck after its 20 s debounce.
        let stuck = run(&mut m, 2.05, 30.0, |m, t| {
            vehicle(m, t, 8.0, ControlMode::Surface)
        });
        assert_eq!(stuck.action, Override, "{}", stuck.reason);
        assert!(stuck.tripped & condition::STUCK != 0);
        assert_eq!(m.rise_rate_mps(), Some(0.0));
    }

    #[test]
    fn a_vehicle_that_rises_when_surfacing_is_not_stuck() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        m.set_abort(true);
        let status = run(&mut m, 0.0, 40.0, |m, t| {
            healthy(m, t);
            m.on_depth(t, (8.0 - 0.2 * t as f64 / 1e9).max(0.0));
            m.set_abort(true);
        });
        assert!(status.ever_tripped & condition::STUCK == 0);
        assert_eq!(status.cause, 13, "critical_process");
        assert_eq!(
            status.action, Override,
            "30 s of abort: surface, then override"
        );
    }

    #[test]
    fn leaving_the_region_returns_home() {
        let mut config = SafetyConfig::default();
        config.rows[9].limit = 100.0;
        config.region.polygon_ne_m =
            vec![[-50.0, -50.0], [-50.0, 50.0], [500.0, 50.0], [500.0, -50.0]];
        let mut m = Matrix::new(config, 0, None);
        let at = |north: f64, east: f64| {
            move |m: &mut Matrix, t| {
                healthy(m, t);
                m.on_nav(nav(t, north, east));
            }
        };
        assert_eq!(
            run(&mut m, 0.0, 5.0, at(90.0, 0.0)).action,
            SafetyAction::None
        );
        let far = run(&mut m, 5.05, 10.0, at(120.0, 0.0));
        assert_eq!(far.action, Return, "{}", far.reason);
        assert_eq!(far.return_ne_m, [0.0, 0.0]);
        let mut m = Matrix::new(m.config().clone(), 0, None);
        assert_eq!(
            run(&mut m, 0.0, 5.0, at(10.0, 60.0)).action,
            Return,
            "outside the polygon"
        );
    }

    #[test]
    fn too_little_charge_for_the_way_home_returns() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        // 1.2 km from home at 1 m/s, 4 A: 1.33 A h, with 20 % reserve 1.6 A h.
        let status = run(&mut m, 0.0, 10.0, |m, t| {
            m.on_depth(t, 2.0);
            m.on_launcher(t, false);
            m.on_nav(nav(t, 1200.0, 0.0));
            m.on_hull(HullReading {
                battery_voltage_v: 11.4,
                battery_current_a: 0.0,
                ..hull(t)
            });
        });
        assert!((status.needed_ah - 1200.0 / 3600.0 * 4.0).abs() < 1e-9);
        assert!(status.remaining_ah < 1.6, "{}", status.remaining_ah);
        assert!(status.tripped & condition::ENERGY != 0, "{}", status.reason);
        assert!(status.tripped & condition::BATTERY_CRITICAL != 0);
    }

    #[test]
    fn a_silent_launcher_overrides_and_silent_sensors_warn_after_the_grace() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        run(&mut m, 0.0, 1.0, healthy);
        let status = run(&mut m, 1.05, 4.0, |m, t| {
            m.on_hull(hull(t));
            m.on_depth(t, 2.0);
        });
        assert_eq!(status.action, Override, "{}", status.reason);
        assert_eq!(status.cause, 14);
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        let quiet = run(&mut m, 0.0, 12.0, |_, _| {});
        assert_eq!(quiet.action, SafetyAction::None, "within the start grace");
        let late = run(&mut m, 12.05, 14.0, |_, _| {});
        assert_eq!(late.action, Warn);
        assert_eq!(
            late.tripped,
            condition::HULL_MONITOR_LOST | condition::DEPTH_SENSOR_LOST
        );
    }

    #[test]
    fn navigation_counts_only_in_a_mode_that_needs_it() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        let lost = |mode| {
            move |m: &mut Matrix, t| {
                m.on_hull(hull(t));
                m.on_depth(t, 2.0);
                m.on_launcher(t, false);
                m.on_setpoint(t, mode);
            }
        };
        assert_eq!(
            run(&mut m, 0.0, 5.0, lost(ControlMode::Idle)).action,
            SafetyAction::None
        );
        let flying = run(&mut m, 5.05, 8.0, lost(ControlMode::Mission));
        assert_eq!(flying.action, Surface, "{}", flying.reason);
        assert!(!flying.latched, "the navigation row does not latch");
    }

    #[test]
    fn a_successor_keeps_the_latched_action() {
        let mut m = Matrix::new(SafetyConfig::default(), 0, None);
        m.set_abort(true);
        run(&mut m, 0.0, 1.0, |m, t| {
            healthy(m, t);
            m.set_abort(true);
        });
        let record = m.resume_record();
        let mut successor = Matrix::new(SafetyConfig::default(), 2 * S, Some(record));
        let status = successor.step(2 * S);
        assert_eq!(status.action, Surface);
        assert!(status.latched);
        assert_eq!(status.cause, 13);
        assert_eq!(status.trips, 1);
    }

    #[test]
    fn a_disabled_row_never_trips() {
        let mut config = SafetyConfig::default();
        config.rows[0].enabled = false;
        let mut m = Matrix::new(config, 0, None);
        let status = run(&mut m, 0.0, 5.0, |m, t| {
            healthy(m, t);
            m.on_hull(HullReading {
                leak_detectors: 1,
                ..hull(t)
            });
        });
        assert_eq!(status.action, SafetyAction::None);
    }
}
