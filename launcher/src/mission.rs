//! Mission files (TOML, the format in `ipc_types::mission_file`) and their bus form.

use ipc_types::limits::OperatingLimits;
use ipc_types::{MissionItem, MissionItemKind, MissionPlan};
use std::path::{Path, PathBuf};

pub use ipc_types::mission_file::{MissionFile, WaypointFile};

/// A mission that was read and checked.
#[derive(Debug, Clone)]
pub struct Mission {
    pub file: PathBuf,
    pub spec: MissionFile,
    pub plan: MissionPlan,
}

fn error(file: &Path, what: String) -> anyhow::Error {
    anyhow::anyhow!("{}: {what}", file.display())
}

impl Mission {
    /// Reads `file` and checks it against the vehicle's operating `limits`.
    pub fn load(file: &Path, limits: &OperatingLimits) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(file).map_err(|e| error(file, format!("cannot read: {e}")))?;
        Self::parse(file, &text, limits)
    }

    /// Parses a mission file and checks every waypoint against `limits` (the one validator
    /// the ground link and control use too).
    pub fn parse(file: &Path, text: &str, limits: &OperatingLimits) -> anyhow::Result<Self> {
        let spec: MissionFile = toml::from_str(text).map_err(|e| error(file, e.to_string()))?;
        if spec.waypoints.is_empty() {
            return Err(error(file, "no [[waypoint]]".into()));
        }
        let limit = MissionPlan::CAPACITY - usize::from(spec.surface_at_end);
        if spec.waypoints.len() > limit {
            return Err(error(
                file,
                format!("{} waypoints; at most {limit}", spec.waypoints.len()),
            ));
        }
        let mut plan = MissionPlan {
            // Random, so that no load (after any restart, of any process or of the vehicle)
            // reuses the id of a plan control holds.
            mission_id: auv_runtime::random::nonzero_u32(),
            ..MissionPlan::default()
        };
        for (i, w) in spec.waypoints.iter().enumerate() {
            let at = |field: &str, why: &str| {
                error(file, format!("waypoint {}: field `{field}`: {why}", i + 1))
            };
            let (depth_m, altitude_m) = match (w.depth_m, w.altitude_m) {
                (Some(_), Some(_)) => {
                    return Err(at("depth_m", "give depth_m or altitude_m, not both"));
                }
                (None, None) => return Err(at("depth_m", "give depth_m or altitude_m")),
                (d, a) => (d.unwrap_or(f64::NAN), a.unwrap_or(f64::NAN)),
            };
            let segment_time_s = w.segment_time_s.unwrap_or(0.0);
            if segment_time_s.is_nan() || segment_time_s < 0.0 {
                return Err(at("segment_time_s", "must not be negative"));
            }
            let item = MissionItem {
                kind: MissionItemKind::Waypoint,
                reserved: 0,
                north_m: w.north_m,
                east_m: w.east_m,
                depth_m,
                altitude_m,
                speed_mps: w.speed_mps.unwrap_or(spec.speed_mps),
                segment_time_s,
                acceptance_radius_m: w.acceptance_radius_m.unwrap_or(spec.acceptance_radius_m),
            };
            limits.check_item(&item).map_err(|e| {
                at(
                    e.field,
                    &format!(
                        "{} is outside the operating limits ({}..={}, {})",
                        e.value,
                        e.min,
                        e.max,
                        auv_runtime::limits::DEFAULT_LIMITS_FILE
                    ),
                )
            })?;
            plan.items[i] = item;
        }
        let mut count = spec.waypoints.len();
        if spec.surface_at_end {
            plan.items[count] = MissionItem {
                kind: MissionItemKind::Surface,
                depth_m: 0.0,
                altitude_m: f64::NAN,
                ..MissionItem::default()
            };
            count += 1;
        }
        plan.count = count as u32;
        Ok(Self {
            file: file.to_owned(),
            spec,
            plan,
        })
    }

    /// Waypoints (north, east) in order.
    pub fn waypoints(&self) -> Vec<[f64; 2]> {
        self.spec
            .waypoints
            .iter()
            .map(|w| [w.north_m, w.east_m])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_defaults_overrides_and_the_surface_item() {
        let mission = Mission::parse(
            Path::new("m.toml"),
            "acceptance_radius_m = 3.0\n[[waypoint]]\nnorth_m = 10\neast_m = 0\ndepth_m = 2\n[[waypoint]]\nnorth_m = 10\neast_m = 10\naltitude_m = 3\nspeed_mps = 1.0\n",
            &OperatingLimits::default(),
        )
        .unwrap();
        assert_eq!(mission.plan.count, 3);
        assert_eq!(mission.plan.items[0].acceptance_radius_m, 3.0);
        assert_eq!(mission.plan.items[0].speed_mps, 1.5);
        assert!(mission.plan.items[1].depth_m.is_nan());
        assert_eq!(mission.plan.items[1].altitude_m, 3.0);
        assert_eq!(mission.plan.items[2].kind, MissionItemKind::Surface);
    }

    #[test]
    fn errors_name_the_file_the_waypoint_and_the_field() {
        for (text, expected) in [
            (
                "[[waypoint]]\nnorth_m = 1\neast_m = 1\n",
                "m.toml: waypoint 1: field `depth_m`: give depth_m or altitude_m",
            ),
            (
                "[[waypoint]]\nnorth_m = 1\neast_m = 1\ndepth_m = 2\nspeed_mps = 9\n",
                "waypoint 1: field `speed_mps`",
            ),
            (
                "[[waypoint]]\nnorth_m = 1\neast_m = 1\ndepth_m = -1\n",
                "field `depth_m`: -1 is outside the operating limits (0..=50",
            ),
            (
                "[[waypoint]]\nnorth_m = 1\neast_m = 1\ndepth_m = 5000\n",
                "field `depth_m`: 5000 is outside the operating limits",
            ),
            (
                "acceptance_radius_m = inf\n[[waypoint]]\nnorth_m = 1\neast_m = 1\ndepth_m = 2\n",
                "field `acceptance_radius_m`: inf is outside",
            ),
            ("name = \"x\"\n", "no [[waypoint]]"),
            ("[[waypoint]]\nnorth = 1\n", "unknown field `north`"),
        ] {
            let message = Mission::parse(Path::new("m.toml"), text, &OperatingLimits::default())
                .unwrap_err()
                .to_string();
            assert!(message.contains(expected), "{text:?}: {message}");
        }
    }
}
