//! `configs/safety.toml`: the failsafe matrix's rows, each with its action, its escalation and
//! its thresholds, and the models the rows need (the battery, the operating region, the way
//! home). Parsed and checked here, before anything runs; an error names the field.

pub use auv_runtime::config::ConfigError;
use ipc_types::SafetyAction;
use ipc_types::condition::NAMES;
use serde::Deserialize;
use std::collections::BTreeMap;

/// How many rows the matrix has.
pub const ROWS: usize = NAMES.len();

/// One row of the matrix: what it does when its condition holds, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// A disabled row never trips.
    pub enabled: bool,
    /// The action at the trip.
    pub action: SafetyAction,
    /// The action it goes up to when the condition persists `escalate_after_s` past the trip;
    /// `action` (or lower) for none.
    pub then: SafetyAction,
    pub escalate_after_s: f64,
    /// How long the condition must hold before the row trips (s): the debounce.
    pub trip_after_s: f64,
    /// How long it must be gone before the row clears (s).
    pub clear_after_s: f64,
    /// The row's threshold, in the row's unit (docs/safety.md): a depth, a voltage, a time.
    pub limit: f64,
    /// How far back past `limit` the value must come for the condition to be gone.
    pub hysteresis: f64,
    /// Whether an action of surface or above stays after the row clears, until an operator
    /// clears it.
    pub latch: bool,
}

impl Row {
    const fn new(action: SafetyAction, then: SafetyAction, escalate_after_s: f64) -> Self {
        Self {
            enabled: true,
            action,
            then,
            escalate_after_s,
            trip_after_s: 0.0,
            clear_after_s: 2.0,
            limit: 0.0,
            hysteresis: 0.0,
            latch: true,
        }
    }

    const fn debounced(mut self, trip_after_s: f64, clear_after_s: f64) -> Self {
        self.trip_after_s = trip_after_s;
        self.clear_after_s = clear_after_s;
        self
    }

    const fn limit(mut self, limit: f64, hysteresis: f64) -> Self {
        self.limit = limit;
        self.hysteresis = hysteresis;
        self
    }

    const fn unlatched(mut self) -> Self {
        self.latch = false;
        self
    }
}

/// The shipped matrix, by row (`condition::NAMES` order).
pub const DEFAULT_ROWS: [Row; ROWS] = {
    use SafetyAction::*;
    [
        // leak: any detector wet.
        Row::new(Surface, Override, 20.0).debounced(0.5, 5.0),
        // hull_pressure: internal pressure over `limit` Pa.
        Row::new(Surface, Surface, 0.0)
            .debounced(2.0, 5.0)
            .limit(115_000.0, 2_000.0),
        // hull_temperature: internal temperature over `limit` °C.
        Row::new(Surface, Surface, 0.0)
            .debounced(2.0, 5.0)
            .limit(60.0, 5.0),
        // battery_low: voltage under `limit` V.
        Row::new(Warn, Warn, 0.0)
            .debounced(5.0, 10.0)
            .limit(13.6, 0.3)
            .unlatched(),
        // battery_critical: voltage under `limit` V.
        Row::new(Surface, Surface, 0.0)
            .debounced(5.0, 10.0)
            .limit(12.8, 0.3),
        // energy: charge left under what the way home needs, with `limit` of it in reserve.
        Row::new(Return, Surface, 900.0)
            .debounced(5.0, 10.0)
            .limit(0.2, 0.05),
        // depth_warn: the depth sensor deeper than `limit` m: hold `hysteresis` m shallower.
        Row::new(Hold, Surface, 60.0)
            .debounced(1.0, 5.0)
            .limit(50.0, 2.0)
            .unlatched(),
        // depth_rated: deeper than the hull's rating, `limit` m.
        Row::new(Override, DropWeight, 10.0)
            .debounced(0.5, 5.0)
            .limit(100.0, 2.0),
        // altitude: the DVL's altitude under `limit` m: climb to `limit` + `hysteresis`.
        Row::new(Hold, Surface, 30.0)
            .debounced(1.0, 5.0)
            .limit(2.0, 1.0),
        // region: farther than `limit` m from the origin, or outside the polygon.
        Row::new(Return, Surface, 600.0)
            .debounced(2.0, 5.0)
            .limit(1000.0, 10.0),
        // mission_time: flying a mission longer than `limit` s.
        Row::new(Surface, Surface, 0.0).limit(3600.0, 0.0),
        // stuck: surfacing but rising slower than `limit` m/s.
        Row::new(Override, DropWeight, 30.0)
            .debounced(20.0, 5.0)
            .limit(0.05, 0.0),
        // navigation: unusable, or its horizontal σ over `limit` m, in a mode that needs it.
        Row::new(Surface, Surface, 0.0)
            .debounced(1.0, 5.0)
            .limit(15.0, 2.0)
            .unlatched(),
        // critical_process: the launcher's abort.
        Row::new(Surface, Override, 30.0),
        // launcher_lost: no `launcher/status` for `limit` s.
        Row::new(Override, Override, 0.0).limit(2.0, 0.0),
        // hull_monitor_lost: no hull monitor reading for `limit` s.
        Row::new(Warn, Warn, 0.0).limit(3.0, 0.0).unlatched(),
        // depth_sensor_lost: no depth reading for `limit` s.
        Row::new(Warn, Warn, 0.0).limit(3.0, 0.0).unlatched(),
    ]
};

/// The battery as the supervisor counts it: the charge at the start from the resting voltage
/// on the open-circuit curve, then the measured current integrated.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryModel {
    pub capacity_ah: f64,
    /// Open-circuit voltage from full to empty, evenly spaced in charge used (V).
    pub voltage_curve_v: Vec<f64>,
    /// The pack's internal resistance (Ω): the voltage under load is raised by I R before the
    /// curve is read.
    pub internal_resistance_ohm: f64,
}

impl Default for BatteryModel {
    fn default() -> Self {
        Self {
            capacity_ah: 20.0,
            voltage_curve_v: vec![
                16.8, 16.0, 15.4, 15.0, 14.7, 14.4, 14.1, 13.8, 13.3, 12.6, 11.2,
            ],
            internal_resistance_ohm: 0.05,
        }
    }
}

/// The operating region: the row's `limit` is the largest distance from the origin; a
/// polygon (at least three corners, north-east m), when given, must contain the vehicle too.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegionConfig {
    pub polygon_ne_m: Vec<[f64; 2]>,
}

/// The way home: where `return` goes, how fast, what it draws.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReturnConfig {
    /// The launch point or a rally point (north, east, m): the navigation origin by default.
    pub point_ne_m: [f64; 2],
    pub speed_mps: f64,
    /// The battery current at that speed (A).
    pub current_a: f64,
}

impl Default for ReturnConfig {
    fn default() -> Self {
        Self {
            point_ne_m: [0.0, 0.0],
            speed_mps: 1.0,
            current_a: 4.0,
        }
    }
}

/// The whole file, resolved: every row with its defaults where the file is silent.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyConfig {
    /// The supervisor's loop period (ms): 50.
    pub period_ms: u64,
    /// At or above this depth the vehicle is at the surface (m): 0.5.
    pub surface_depth_m: f64,
    /// How long the inputs may be silent after the start before their rows count it (s).
    pub start_grace_s: f64,
    /// The stuck row's rise rate is measured over this window (s).
    pub stuck_window_s: f64,
    /// `condition::NAMES` order.
    pub rows: [Row; ROWS],
    pub battery: BatteryModel,
    pub region: RegionConfig,
    pub return_to: ReturnConfig,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            period_ms: 50,
            surface_depth_m: 0.5,
            start_grace_s: 10.0,
            stuck_window_s: 5.0,
            rows: DEFAULT_ROWS,
            battery: BatteryModel::default(),
            region: RegionConfig::default(),
            return_to: ReturnConfig::default(),
        }
    }
}

/// A row as the file writes it (`[row.leak]`): what it sets over the row's defaults.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RowFile {
    enabled: Option<bool>,
    action: Option<SafetyAction>,
    then: Option<SafetyAction>,
    escalate_after_s: Option<f64>,
    trip_after_s: Option<f64>,
    clear_after_s: Option<f64>,
    limit: Option<f64>,
    hysteresis: Option<f64>,
    latch: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    period_ms: Option<u64>,
    surface_depth_m: Option<f64>,
    start_grace_s: Option<f64>,
    stuck_window_s: Option<f64>,
    #[serde(default)]
    row: BTreeMap<String, RowFile>,
    #[serde(default)]
    battery: BatteryModel,
    #[serde(default)]
    region: RegionConfig,
    #[serde(default, rename = "return")]
    return_to: ReturnConfig,
}

fn finite_at_least(field: String, value: f64, lo: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("must be a finite number ≥ {lo}, got {value}"),
        ))
    }
}

impl SafetyConfig {
    /// Reads `configs/safety.toml`'s text; an error names the field, and its line.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        if let Some(field) = auv_runtime::config::first_non_finite(text) {
            return Err(ConfigError::invalid(field, "must be finite"));
        }
        let file: File = auv_runtime::config::parse_checked(text, |_: &File| Ok(()))?;
        let mut config = Self::default();
        for (name, set) in &file.row {
            let Some(index) = NAMES.iter().position(|n| n == name) else {
                return Err(ConfigError::invalid(
                    format!("row.{name}"),
                    format!("no such row; the rows are {}", NAMES.join(", ")),
                ));
            };
            let row = &mut config.rows[index];
            row.enabled = set.enabled.unwrap_or(row.enabled);
            row.action = set.action.unwrap_or(row.action);
            row.then = set.then.unwrap_or(row.then);
            row.escalate_after_s = set.escalate_after_s.unwrap_or(row.escalate_after_s);
            row.trip_after_s = set.trip_after_s.unwrap_or(row.trip_after_s);
            row.clear_after_s = set.clear_after_s.unwrap_or(row.clear_after_s);
            row.limit = set.limit.unwrap_or(row.limit);
            row.hysteresis = set.hysteresis.unwrap_or(row.hysteresis);
            row.latch = set.latch.unwrap_or(row.latch);
        }
        config.period_ms = file.period_ms.unwrap_or(config.period_ms);
        config.surface_depth_m = file.surface_depth_m.unwrap_or(config.surface_depth_m);
        config.start_grace_s = file.start_grace_s.unwrap_or(config.start_grace_s);
        config.stuck_window_s = file.stuck_window_s.unwrap_or(config.stuck_window_s);
        config.battery = file.battery;
        config.region = file.region;
        config.return_to = file.return_to;
        match config.validate() {
            Err(ConfigError::Invalid { field, why, .. }) => Err(ConfigError::Invalid {
                line: auv_runtime::config::line_of_field(text, &field),
                field,
                why,
            }),
            other => other.map(|()| config),
        }
    }

    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(10..=1000).contains(&self.period_ms) {
            return Err(ConfigError::invalid(
                "period_ms",
                format!("must be in [10, 1000] ms, got {}", self.period_ms),
            ));
        }
        finite_at_least("surface_depth_m".into(), self.surface_depth_m, 0.0)?;
        finite_at_least("start_grace_s".into(), self.start_grace_s, 0.0)?;
        finite_at_least("stuck_window_s".into(), self.stuck_window_s, 0.5)?;
        if self.stuck_window_s > 60.0 {
            return Err(ConfigError::invalid(
                "stuck_window_s",
                "must be at most 60 s",
            ));
        }
        for (row, name) in self.rows.iter().zip(NAMES) {
            let field = |f: &str| format!("row.{name}.{f}");
            for (f, v) in [
                ("escalate_after_s", row.escalate_after_s),
                ("trip_after_s", row.trip_after_s),
                ("clear_after_s", row.clear_after_s),
                ("hysteresis", row.hysteresis),
            ] {
                finite_at_least(field(f), v, 0.0)?;
                if v > 86_400.0 {
                    return Err(ConfigError::invalid(field(f), "must be at most a day"));
                }
            }
            if !row.limit.is_finite() || row.limit.abs() > 1e7 {
                return Err(ConfigError::invalid(field("limit"), "must be finite"));
            }
            if row.action == SafetyAction::None {
                return Err(ConfigError::invalid(
                    field("action"),
                    "must be an action (warn, hold, return, surface, override, drop_weight); \
                     disable a row with `enabled = false`",
                ));
            }
        }
        let b = &self.battery;
        finite_at_least("battery.capacity_ah".into(), b.capacity_ah, 0.01)?;
        finite_at_least(
            "battery.internal_resistance_ohm".into(),
            b.internal_resistance_ohm,
            0.0,
        )?;
        let falling = b.voltage_curve_v.windows(2).all(|w| w[0] >= w[1]);
        if b.voltage_curve_v.len() < 2
            || !falling
            || b.voltage_curve_v
                .iter()
                .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(ConfigError::invalid(
                "battery.voltage_curve_v",
                "must be two or more positive voltages, full to empty, none rising",
            ));
        }
        let polygon = &self.region.polygon_ne_m;
        if !polygon.is_empty() && polygon.len() < 3 {
            return Err(ConfigError::invalid(
                "region.polygon_ne_m",
                "must have three or more corners, or none",
            ));
        }
        if polygon.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ConfigError::invalid(
                "region.polygon_ne_m",
                "must be finite",
            ));
        }
        let r = &self.return_to;
        if r.point_ne_m.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::invalid("return.point_ne_m", "must be finite"));
        }
        finite_at_least("return.speed_mps".into(), r.speed_mps, 0.1)?;
        finite_at_least("return.current_a".into(), r.current_a, 0.0)?;
        Ok(())
    }

    pub fn row(&self, bit: u32) -> &Row {
        &self.rows[bit.trailing_zeros() as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::condition;

    #[test]
    fn a_row_set_in_the_file_keeps_its_other_defaults() {
        let config = SafetyConfig::parse("[row.leak]\naction = \"override\"\n").unwrap();
        let leak = config.row(condition::LEAK);
        assert_eq!(leak.action, SafetyAction::Override);
        assert_eq!(leak.trip_after_s, DEFAULT_ROWS[0].trip_after_s);
        assert_eq!(
            config.row(condition::DEPTH_RATED),
            &DEFAULT_ROWS[7],
            "the other rows stay"
        );
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        for (text, field) in [
            ("[row.lek]\naction = \"warn\"\n", "row.lek"),
            ("[row.leak]\naction = \"none\"\n", "row.leak.action"),
            ("[row.leak]\ntrip_after_s = -1.0\n", "row.leak.trip_after_s"),
            ("[row.depth_rated]\nlimit = nan\n", "row.depth_rated.limit"),
            ("period_ms = 0\n", "period_ms"),
            (
                "[battery]\nvoltage_curve_v = [12.0, 13.0]\n",
                "battery.voltage_curve_v",
            ),
            (
                "[region]\npolygon_ne_m = [[0.0, 0.0], [1.0, 1.0]]\n",
                "region.polygon_ne_m",
            ),
            ("[return]\nspeed_mps = 0.0\n", "return.speed_mps"),
        ] {
            let e = SafetyConfig::parse(text).unwrap_err();
            assert_eq!(e.field(), Some(field), "{text}: {e}");
        }
        let e = SafetyConfig::parse("[row.leak]\nacton = \"warn\"\n").unwrap_err();
        assert!(e.to_string().contains("acton"), "{e}");
    }

    #[test]
    fn the_shipped_file_and_the_defaults_are_valid() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/safety.toml");
        let text = std::fs::read_to_string(path).unwrap();
        SafetyConfig::parse(&text).unwrap();
        SafetyConfig::default().validate().unwrap();
    }
}
