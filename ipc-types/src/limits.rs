//! The vehicle's operating limits (`configs/limits.toml`): the one check that every way of
//! commanding the vehicle goes through — the mission file loader (`auv run`), the ground link
//! (MAVLink missions and commands) and control (what reaches it on the bus) — so that none of
//! them obeys a depth, speed or radius that another would refuse.

use crate::mission::{MissionItem, MissionItemKind, MissionPlan};
use serde::Deserialize;

/// What the vehicle may be told to do. Every field has a default; a config sets the hull's
/// own rating (`max_depth_m`) and the operator's area.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatingLimits {
    /// Deepest depth a mission or a depth hold may ask for (m, down positive): the hull's
    /// rating less a margin.
    pub max_depth_m: f64,
    /// Fastest surge speed a mission or a command may ask for (m/s).
    pub max_speed_mps: f64,
    /// Acceptance radius range (m).
    pub min_acceptance_radius_m: f64,
    pub max_acceptance_radius_m: f64,
    /// Altitude-hold range above the seafloor (m).
    pub min_altitude_m: f64,
    pub max_altitude_m: f64,
    /// Longest timed-arrival leg (s).
    pub max_segment_time_s: f64,
    /// Farthest a waypoint may lie from the navigation origin (m, horizontal).
    pub max_range_m: f64,
}

impl Default for OperatingLimits {
    fn default() -> Self {
        Self {
            max_depth_m: 50.0,
            max_speed_mps: 2.5,
            min_acceptance_radius_m: 0.5,
            max_acceptance_radius_m: 100.0,
            min_altitude_m: 0.5,
            max_altitude_m: 100.0,
            max_segment_time_s: 7200.0,
            max_range_m: 20_000.0,
        }
    }
}

/// A value outside the limits: which field, the value, and the range it must lie in.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{field} {value} is outside {min}..={max}")]
pub struct LimitError {
    /// The field as a mission file names it (`depth_m`, `speed_mps`, ...).
    pub field: &'static str,
    pub value: f64,
    pub min: f64,
    pub max: f64,
}

/// A mission item outside the limits: its index and why.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("item {index}: {error}")]
pub struct ItemLimitError {
    pub index: usize,
    pub error: LimitError,
}

fn within(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), LimitError> {
    // NaN and ±inf fail the comparison (or exceed any finite bound): refused.
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(LimitError {
            field,
            value,
            min,
            max,
        })
    }
}

impl OperatingLimits {
    /// The limits themselves are sane: every range finite, positive and not empty; `Err`
    /// names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("max_depth_m", self.max_depth_m),
            ("max_speed_mps", self.max_speed_mps),
            ("min_acceptance_radius_m", self.min_acceptance_radius_m),
            ("max_acceptance_radius_m", self.max_acceptance_radius_m),
            ("min_altitude_m", self.min_altitude_m),
            ("max_altitude_m", self.max_altitude_m),
            ("max_segment_time_s", self.max_segment_time_s),
            ("max_range_m", self.max_range_m),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!("{field} must be a finite number > 0, got {value}"));
            }
        }
        if self.min_acceptance_radius_m > self.max_acceptance_radius_m {
            return Err("min_acceptance_radius_m must be ≤ max_acceptance_radius_m".into());
        }
        if self.min_altitude_m > self.max_altitude_m {
            return Err("min_altitude_m must be ≤ max_altitude_m".into());
        }
        Ok(())
    }

    /// A depth to hold (m).
    pub fn check_depth_m(&self, depth_m: f64) -> Result<(), LimitError> {
        within("depth_m", depth_m, 0.0, self.max_depth_m)
    }

    /// A surge speed (m/s).
    pub fn check_speed_mps(&self, speed_mps: f64) -> Result<(), LimitError> {
        within("speed_mps", speed_mps, 0.0, self.max_speed_mps)
    }

    pub fn check_acceptance_radius_m(&self, radius_m: f64) -> Result<(), LimitError> {
        within(
            "acceptance_radius_m",
            radius_m,
            self.min_acceptance_radius_m,
            self.max_acceptance_radius_m,
        )
    }

    pub fn check_altitude_m(&self, altitude_m: f64) -> Result<(), LimitError> {
        within(
            "altitude_m",
            altitude_m,
            self.min_altitude_m,
            self.max_altitude_m,
        )
    }

    /// One mission item: its position, vertical reference (a depth, or an altitude when the
    /// depth is NaN), speed or leg time, and acceptance radius.
    pub fn check_item(&self, item: &MissionItem) -> Result<(), LimitError> {
        within("north_m", item.north_m, -self.max_range_m, self.max_range_m)?;
        within("east_m", item.east_m, -self.max_range_m, self.max_range_m)?;
        let range_m = item.north_m.hypot(item.east_m);
        within("range_m", range_m, 0.0, self.max_range_m)?;
        match item.kind {
            // Surfacing where the vehicle is: no depth, speed or radius to check.
            MissionItemKind::Surface => return Ok(()),
            MissionItemKind::Waypoint => {
                if item.depth_m.is_nan() && !item.altitude_m.is_nan() {
                    self.check_altitude_m(item.altitude_m)?;
                } else {
                    self.check_depth_m(item.depth_m)?;
                }
            }
        }
        if item.segment_time_s != 0.0 {
            within(
                "segment_time_s",
                item.segment_time_s,
                f64::MIN_POSITIVE,
                self.max_segment_time_s,
            )?;
        } else {
            self.check_speed_mps(item.speed_mps)?;
        }
        self.check_acceptance_radius_m(item.acceptance_radius_m)
    }

    /// Every item of a plan.
    pub fn check_plan(&self, plan: &MissionPlan) -> Result<(), ItemLimitError> {
        if plan.count as usize > MissionPlan::CAPACITY {
            return Err(ItemLimitError {
                index: MissionPlan::CAPACITY,
                error: LimitError {
                    field: "count",
                    value: f64::from(plan.count),
                    min: 0.0,
                    max: MissionPlan::CAPACITY as f64,
                },
            });
        }
        for (index, item) in plan.items().iter().enumerate() {
            self.check_item(item)
                .map_err(|error| ItemLimitError { index, error })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waypoint(depth_m: f64, speed_mps: f64, radius_m: f64) -> MissionItem {
        MissionItem {
            kind: MissionItemKind::Waypoint,
            north_m: 10.0,
            east_m: -20.0,
            depth_m,
            altitude_m: f64::NAN,
            speed_mps,
            segment_time_s: 0.0,
            acceptance_radius_m: radius_m,
            ..MissionItem::default()
        }
    }

    #[test]
    fn what_lies_outside_the_limits_is_refused_naming_the_field() {
        let limits = OperatingLimits::default();
        assert_eq!(limits.validate(), Ok(()));
        assert_eq!(limits.check_item(&waypoint(2.0, 1.5, 3.0)), Ok(()));
        for (item, field) in [
            (waypoint(5000.0, 1.5, 3.0), "depth_m"),
            (waypoint(-1.0, 1.5, 3.0), "depth_m"),
            (waypoint(f64::NAN, 1.5, 3.0), "depth_m"),
            (waypoint(2.0, f64::INFINITY, 3.0), "speed_mps"),
            (waypoint(2.0, 1.5, f64::INFINITY), "acceptance_radius_m"),
            (waypoint(2.0, 1.5, 0.0), "acceptance_radius_m"),
            (
                MissionItem {
                    north_m: 1e6,
                    ..waypoint(2.0, 1.5, 3.0)
                },
                "north_m",
            ),
            (
                MissionItem {
                    depth_m: f64::NAN,
                    altitude_m: 0.0,
                    ..waypoint(2.0, 1.5, 3.0)
                },
                "altitude_m",
            ),
            (
                MissionItem {
                    segment_time_s: -5.0,
                    ..waypoint(2.0, 1.5, 3.0)
                },
                "segment_time_s",
            ),
        ] {
            let error = limits.check_item(&item).expect_err(field);
            assert_eq!(error.field, field, "{error}");
        }
        assert_eq!(limits.check_depth_m(5000.0).unwrap_err().field, "depth_m");
        let mut plan = MissionPlan {
            count: 2,
            ..MissionPlan::default()
        };
        plan.items[0] = waypoint(2.0, 1.5, 3.0);
        plan.items[1] = waypoint(2.0, 9.0, 3.0);
        let error = limits.check_plan(&plan).unwrap_err();
        assert_eq!((error.index, error.error.field), (1, "speed_mps"));
        assert!(error.to_string().contains("item 1: speed_mps 9"), "{error}");
        // A surface item (no depth, speed or radius of its own) ends a plan that passes.
        plan.items[1] = MissionItem {
            kind: MissionItemKind::Surface,
            depth_m: 0.0,
            altitude_m: f64::NAN,
            ..MissionItem::default()
        };
        assert_eq!(limits.check_plan(&plan), Ok(()));
    }

    #[test]
    fn limits_that_are_not_sane_name_their_field() {
        let bad = OperatingLimits {
            max_depth_m: f64::NAN,
            ..OperatingLimits::default()
        };
        assert!(bad.validate().unwrap_err().contains("max_depth_m"));
        let empty = OperatingLimits {
            min_acceptance_radius_m: 10.0,
            max_acceptance_radius_m: 1.0,
            ..OperatingLimits::default()
        };
        assert!(empty.validate().unwrap_err().contains("acceptance_radius"));
    }
}
