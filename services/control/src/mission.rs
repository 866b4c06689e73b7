//! Missions: fixed-capacity waypoint lists, and the TOML/serde form they are loaded from.

use serde::{Deserialize, Serialize};

/// Most waypoints a mission holds (`ipc_types::mission::MissionPlan::CAPACITY`).
pub const MISSION_CAPACITY: usize = 64;

/// What the vertical plane holds on the leg towards a waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum VerticalRef {
    /// Depth (m, down positive).
    Depth(f64),
    /// Altitude above the seafloor (m), from the DVL.
    Altitude(f64),
}

/// How fast the leg towards a waypoint is flown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum SpeedRef {
    /// Constant surge speed (m/s).
    Fixed(f64),
    /// Arrive after this many seconds from the start of the leg (Eq. 61-62).
    Timed(f64),
}

/// One waypoint, validated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Waypoint {
    pub north_m: f64,
    pub east_m: f64,
    pub vertical: VerticalRef,
    pub speed: SpeedRef,
    /// ρ0 of Eq. 47 (m).
    pub acceptance_radius_m: f64,
}

impl Waypoint {
    const ZERO: Self = Self {
        north_m: 0.0,
        east_m: 0.0,
        vertical: VerticalRef::Depth(0.0),
        speed: SpeedRef::Fixed(0.0),
        acceptance_radius_m: 1.0,
    };

    /// A fixed-depth, fixed-speed waypoint.
    pub fn at_depth(
        north_m: f64,
        east_m: f64,
        depth_m: f64,
        speed_mps: f64,
        acceptance_radius_m: f64,
    ) -> Self {
        Self {
            north_m,
            east_m,
            vertical: VerticalRef::Depth(depth_m),
            speed: SpeedRef::Fixed(speed_mps),
            acceptance_radius_m,
        }
    }

    fn validate(&self, index: usize) -> Result<(), MissionError> {
        let bad = |why| Err(MissionError::Waypoint { index, why });
        if !(self.north_m.is_finite() && self.east_m.is_finite()) {
            return bad("position not finite");
        }
        match self.vertical {
            VerticalRef::Depth(d) if !(d.is_finite() && d >= 0.0) => {
                return bad("depth_m must be ≥ 0");
            }
            VerticalRef::Altitude(a) if !(a.is_finite() && a > 0.0) => {
                return bad("altitude_m must be > 0");
            }
            _ => {}
        }
        match self.speed {
            SpeedRef::Fixed(s) if !(s.is_finite() && s >= 0.0) => {
                return bad("speed_mps must be ≥ 0");
            }
            SpeedRef::Timed(t) if !(t.is_finite() && t > 0.0) => {
                return bad("segment_time_s must be > 0");
            }
            _ => {}
        }
        if !(self.acceptance_radius_m.is_finite() && self.acceptance_radius_m > 0.0) {
            return bad("acceptance_radius_m must be > 0");
        }
        Ok(())
    }
}

/// Why a mission was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("a mission holds at most {MISSION_CAPACITY} waypoints, got {0}")]
    TooMany(usize),
    #[error("waypoint {index}: {why}")]
    Waypoint { index: usize, why: &'static str },
}

/// A validated mission, fixed capacity (no allocation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mission {
    waypoints: [Waypoint; MISSION_CAPACITY],
    len: usize,
}

impl Default for Mission {
    fn default() -> Self {
        Self::empty()
    }
}

impl Mission {
    pub const fn empty() -> Self {
        Self {
            waypoints: [Waypoint::ZERO; MISSION_CAPACITY],
            len: 0,
        }
    }

    pub fn new(waypoints: &[Waypoint]) -> Result<Self, MissionError> {
        if waypoints.len() > MISSION_CAPACITY {
            return Err(MissionError::TooMany(waypoints.len()));
        }
        let mut m = Self::empty();
        for (i, w) in waypoints.iter().enumerate() {
            w.validate(i)?;
            m.waypoints[i] = *w;
        }
        m.len = waypoints.len();
        Ok(m)
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn get(&self, index: usize) -> Option<&Waypoint> {
        self.as_slice().get(index)
    }

    pub fn as_slice(&self) -> &[Waypoint] {
        &self.waypoints[..self.len]
    }
}

/// A waypoint as written in a mission file: exactly one of `depth_m`/`altitude_m` and one of
/// `speed_mps`/`segment_time_s`; `acceptance_radius_m` defaults to the file's or the config's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    pub north_m: f64,
    pub east_m: f64,
    #[serde(default)]
    pub depth_m: Option<f64>,
    #[serde(default)]
    pub altitude_m: Option<f64>,
    #[serde(default)]
    pub speed_mps: Option<f64>,
    #[serde(default)]
    pub segment_time_s: Option<f64>,
    #[serde(default)]
    pub acceptance_radius_m: Option<f64>,
}

/// A mission file (`missions/*.toml`: `[[waypoints]]` tables).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSpec {
    /// ρ0 for waypoints that do not give one (m).
    #[serde(default)]
    pub acceptance_radius_m: Option<f64>,
    pub waypoints: Vec<WaypointSpec>,
}

impl MissionSpec {
    /// Validates and converts; `default_acceptance_radius_m` applies where neither the waypoint
    /// nor the file gives ρ0.
    pub fn to_mission(&self, default_acceptance_radius_m: f64) -> Result<Mission, MissionError> {
        if self.waypoints.len() > MISSION_CAPACITY {
            return Err(MissionError::TooMany(self.waypoints.len()));
        }
        let mut out = [Waypoint::ZERO; MISSION_CAPACITY];
        for (index, w) in self.waypoints.iter().enumerate() {
            let bad = |why| MissionError::Waypoint { index, why };
            let vertical = match (w.depth_m, w.altitude_m) {
                (Some(d), None) => VerticalRef::Depth(d),
                (None, Some(a)) => VerticalRef::Altitude(a),
                _ => return Err(bad("give exactly one of depth_m and altitude_m")),
            };
            let speed = match (w.speed_mps, w.segment_time_s) {
                (Some(s), None) => SpeedRef::Fixed(s),
                (None, Some(t)) => SpeedRef::Timed(t),
                _ => return Err(bad("give exactly one of speed_mps and segment_time_s")),
            };
            out[index] = Waypoint {
                north_m: w.north_m,
                east_m: w.east_m,
                vertical,
                speed,
                acceptance_radius_m: w
                    .acceptance_radius_m
                    .or(self.acceptance_radius_m)
                    .unwrap_or(default_acceptance_radius_m),
            };
        }
        Mission::new(&out[..self.waypoints.len()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_mission_file() {
        let text = r#"
            acceptance_radius_m = 1.0
            [[waypoints]]
            north_m = 0.0
            east_m = 12.0
            depth_m = 2.5
            speed_mps = 1.5
            [[waypoints]]
            north_m = 12.0
            east_m = 12.0
            altitude_m = 3.0
            segment_time_s = 200.0
            acceptance_radius_m = 6.0
        "#;
        let spec: MissionSpec = toml::from_str(text).unwrap();
        let m = spec.to_mission(2.0).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m.get(0).unwrap().acceptance_radius_m, 1.0);
        assert_eq!(m.get(0).unwrap().vertical, VerticalRef::Depth(2.5));
        assert_eq!(m.get(1).unwrap().speed, SpeedRef::Timed(200.0));
        assert_eq!(m.get(1).unwrap().vertical, VerticalRef::Altitude(3.0));
        assert_eq!(m.get(1).unwrap().acceptance_radius_m, 6.0);
    }

    #[test]
    fn refuses_bad_missions() {
        let unknown = "[[waypoints]]\nnorth_m = 0.0\neast_m = 0.0\ndepth = 1.0\nspeed_mps = 1.0\n";
        assert!(toml::from_str::<MissionSpec>(unknown).is_err());
        let both = MissionSpec {
            acceptance_radius_m: None,
            waypoints: vec![WaypointSpec {
                depth_m: Some(1.0),
                altitude_m: Some(3.0),
                speed_mps: Some(1.0),
                ..WaypointSpec::default()
            }],
        };
        assert!(matches!(
            both.to_mission(1.0),
            Err(MissionError::Waypoint { index: 0, .. })
        ));
        let w = Waypoint::at_depth(0.0, 0.0, -1.0, 1.0, 1.0);
        assert!(Mission::new(&[w]).is_err());
        let w = Waypoint::at_depth(0.0, 0.0, 1.0, 1.0, 1.0);
        assert!(Mission::new(&[w; MISSION_CAPACITY + 1]).is_err());
        assert_eq!(
            Mission::new(&[w; MISSION_CAPACITY]).unwrap().len(),
            MISSION_CAPACITY
        );
    }
}
