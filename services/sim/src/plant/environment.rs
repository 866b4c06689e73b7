//! The world around the vehicle: the seafloor, fixed obstacles and the water current, with the
//! geometric queries the sensor models need (sonar rays, DVL altitude). Deserialisable, so a
//! scenario or mission file can carry one:
//!
//! ```toml
//! current_ned_mps = [0.2, 0.0, 0.0]          # optional, default 0
//!
//! [seafloor]
//! kind = "profile"                           # or: kind = "flat", depth_m = 30.0
//! azimuth_rad = 0.0                          # the profile runs along this horizontal direction
//! points = [[0.0, 20.0], [100.0, 12.0]]      # [distance along it (m), depth (m)]
//!
//! [[obstacles]]
//! kind = "box"
//! min_ned = [40.0, -2.0, 8.0]
//! max_ned = [44.0, 2.0, 20.0]
//!
//! [[obstacles]]
//! kind = "cylinder"
//! centre_north_m = 80.0
//! centre_east_m = 5.0
//! radius_m = 1.5
//! top_depth_m = 5.0
//! bottom_depth_m = 20.0
//! ```
//!
//! All positions are NED (m) in the same frame as the plant's `eta`; depth is positive down.
//! The sea surface is not a ray target: a ray that leaves the water travels on.

use serde::Deserialize;

use super::params::at;

/// Why an environment was refused; names the field (dotted path) where one is known.
#[derive(Debug, thiserror::Error)]
pub enum EnvironmentError {
    #[error("environment: {}{message}", at(field))]
    Parse { field: String, message: String },
    #[error("environment: {}{reason}", at(field))]
    Invalid { field: String, reason: String },
}

/// Seafloor, obstacles and current.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    pub seafloor: Seafloor,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Constant current over the ground, NED (m/s); the simulator hands it to the plant
    /// ([`super::Plant::set_current_ned_mps`]). The down component must be 0.
    #[serde(default)]
    pub current_ned_mps: [f64; 3],
}

/// The seafloor's depth as a function of horizontal position.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Seafloor {
    /// The same depth everywhere (m).
    Flat { depth_m: f64 },
    /// Depth varies along one horizontal direction only (azimuth from north towards east, rad)
    /// and is constant across it: with `s = north cos(azimuth) + east sin(azimuth)`, the depth is
    /// the piecewise-linear interpolation of `points` (`[s (m), depth (m)]`, `s` strictly
    /// increasing), held at the end values beyond the first and last point.
    Profile {
        azimuth_rad: f64,
        points: Vec<[f64; 2]>,
    },
}

/// A fixed obstacle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    /// An axis-aligned box in NED (m), corners `min_ned <= max_ned` componentwise.
    Box {
        min_ned: [f64; 3],
        max_ned: [f64; 3],
    },
    /// A vertical cylinder (m) from `top_depth_m` down to `bottom_depth_m`.
    Cylinder {
        centre_north_m: f64,
        centre_east_m: f64,
        radius_m: f64,
        top_depth_m: f64,
        bottom_depth_m: f64,
    },
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HitKind {
    Seafloor,
    /// Index into [`Environment::obstacles`].
    Obstacle {
        index: usize,
    },
}

impl Environment {
    /// A flat seafloor at `depth_m`, no obstacles, no current.
    pub fn flat(depth_m: f64) -> Self {
        Self {
            seafloor: Seafloor::Flat { depth_m },
            obstacles: Vec::new(),
            current_ned_mps: [0.0; 3],
        }
    }

    /// Parses and validates a TOML document (see the module documentation for the layout).
    pub fn from_toml_str(text: &str) -> Result<Self, EnvironmentError> {
        let env: Self =
            auv_runtime::config::parse_toml(text).map_err(|e| EnvironmentError::Parse {
                field: e.path_text,
                message: super::params::at_line(e.line, e.message),
            })?;
        env.validate()?;
        Ok(env)
    }

    /// Checks every value; the error names the first bad field.
    pub fn validate(&self) -> Result<(), EnvironmentError> {
        let bad = |field: String, reason: &str| {
            Err(EnvironmentError::Invalid {
                field,
                reason: reason.to_string(),
            })
        };
        match &self.seafloor {
            Seafloor::Flat { depth_m } => {
                if !(depth_m.is_finite() && *depth_m > 0.0) {
                    return bad("seafloor.depth_m".into(), "must be a finite depth > 0");
                }
            }
            Seafloor::Profile {
                azimuth_rad,
                points,
            } => {
                if !azimuth_rad.is_finite() {
                    return bad("seafloor.azimuth_rad".into(), "must be finite");
                }
                if points.is_empty() {
                    return bad("seafloor.points".into(), "needs at least one point");
                }
                for (i, [s, d]) in points.iter().enumerate() {
                    if !(s.is_finite() && d.is_finite() && *d > 0.0) {
                        return bad(
                            format!("seafloor.points[{i}]"),
                            "needs a finite distance and a finite depth > 0",
                        );
                    }
                    if i > 0 && *s <= points[i - 1][0] {
                        return bad(
                            format!("seafloor.points[{i}]"),
                            "distances must be strictly increasing",
                        );
                    }
                }
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            match o {
                Obstacle::Box { min_ned, max_ned } => {
                    for k in 0..3 {
                        if !min_ned[k].is_finite()
                            || !max_ned[k].is_finite()
                            || min_ned[k] > max_ned[k]
                        {
                            return bad(
                                format!("obstacles[{i}].max_ned[{k}]"),
                                "corners must be finite with min_ned <= max_ned",
                            );
                        }
                    }
                }
                Obstacle::Cylinder {
                    centre_north_m,
                    centre_east_m,
                    radius_m,
                    top_depth_m,
                    bottom_depth_m,
                } => {
                    if !centre_north_m.is_finite() {
                        return bad(format!("obstacles[{i}].centre_north_m"), "must be finite");
                    }
                    if !centre_east_m.is_finite() {
                        return bad(format!("obstacles[{i}].centre_east_m"), "must be finite");
                    }
                    if !(radius_m.is_finite() && *radius_m > 0.0) {
                        return bad(format!("obstacles[{i}].radius_m"), "must be > 0");
                    }
                    if !top_depth_m.is_finite()
                        || !bottom_depth_m.is_finite()
                        || top_depth_m > bottom_depth_m
                    {
                        return bad(
                            format!("obstacles[{i}].bottom_depth_m"),
                            "must be finite and >= top_depth_m",
                        );
                    }
                }
            }
        }
        if self.current_ned_mps.iter().any(|v| !v.is_finite()) || self.current_ned_mps[2] != 0.0 {
            return bad(
                "current_ned_mps".into(),
                "must be finite with a zero down component",
            );
        }
        Ok(())
    }

    /// Seafloor depth under the horizontal position (m, positive down).
    pub fn seafloor_depth_m(&self, north_m: f64, east_m: f64) -> f64 {
        match &self.seafloor {
            Seafloor::Flat { depth_m } => *depth_m,
            Seafloor::Profile {
                azimuth_rad,
                points,
            } => profile_depth(
                points,
                north_m * azimuth_rad.cos() + east_m * azimuth_rad.sin(),
            ),
        }
    }

    /// The seafloor's unit normal at (`north_m`, `east_m`), pointing up into the water (NED, so
    /// its down component is negative): `(0, 0, −1)` on a flat bottom; on a profile, tilted by
    /// the local slope along the profile's azimuth (the slope of the segment on the far side of
    /// a knot, at the knot itself).
    pub fn seafloor_normal_ned(&self, north_m: f64, east_m: f64) -> [f64; 3] {
        match &self.seafloor {
            Seafloor::Flat { .. } => [0.0, 0.0, -1.0],
            Seafloor::Profile {
                azimuth_rad,
                points,
            } => {
                let (sa, ca) = azimuth_rad.sin_cos();
                let s = north_m * ca + east_m * sa;
                let slope = points
                    .windows(2)
                    .find(|w| s < w[1][0] && w[1][0] > w[0][0])
                    .map_or(0.0, |w| (w[1][1] - w[0][1]) / (w[1][0] - w[0][0]));
                if !slope.is_finite() || s < points.first().map_or(0.0, |p| p[0]) {
                    return [0.0, 0.0, -1.0];
                }
                // z = f(s) with f' = slope: the up normal is (f' ca, f' sa, −1) normalised.
                let n = (1.0 + slope * slope).sqrt();
                [slope * ca / n, slope * sa / n, -1.0 / n]
            }
        }
    }

    /// Height of `position_ned` above whatever is straight below it, the seafloor or an
    /// obstacle's top, what a DVL's altitude reads (its beams echo off the first surface they
    /// meet). Below the seafloor: the seafloor depth minus the point's depth, negative.
    pub fn altitude_m(&self, position_ned: [f64; 3]) -> f64 {
        let above_seafloor =
            self.seafloor_depth_m(position_ned[0], position_ned[1]) - position_ned[2];
        if self.obstacles.is_empty() || above_seafloor.is_nan() || above_seafloor <= 0.0 {
            return above_seafloor;
        }
        self.raycast(position_ned, [0.0, 0.0, 1.0], above_seafloor)
            .map_or(above_seafloor, |(range, _)| range.min(above_seafloor))
    }

    /// The nearest thing a ray from `origin_ned` along `direction_ned_unit` meets within
    /// `max_range_m`: range (m) and what it is. An origin inside an obstacle or below the
    /// seafloor is a hit at range 0. The direction is normalised here; a zero direction hits
    /// nothing.
    pub fn raycast(
        &self,
        origin_ned: [f64; 3],
        direction_ned_unit: [f64; 3],
        max_range_m: f64,
    ) -> Option<(f64, HitKind)> {
        let norm = direction_ned_unit.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite() && max_range_m >= 0.0) {
            return None;
        }
        let d = direction_ned_unit.map(|v| v / norm);
        let o = origin_ned;
        let mut best: Option<(f64, HitKind)> = None;
        let mut consider = |t: f64, kind: HitKind| {
            if t >= 0.0 && t <= max_range_m && best.is_none_or(|(b, _)| t < b) {
                best = Some((t, kind));
            }
        };
        if let Some(t) = self.ray_seafloor(o, d, max_range_m) {
            consider(t, HitKind::Seafloor);
        }
        for (index, obstacle) in self.obstacles.iter().enumerate() {
            let hit = match obstacle {
                Obstacle::Box { min_ned, max_ned } => ray_box(o, d, *min_ned, *max_ned),
                Obstacle::Cylinder {
                    centre_north_m,
                    centre_east_m,
                    radius_m,
                    top_depth_m,
                    bottom_depth_m,
                } => ray_cylinder(
                    o,
                    d,
                    [*centre_north_m, *centre_east_m],
                    *radius_m,
                    *top_depth_m,
                    *bottom_depth_m,
                ),
            };
            if let Some(t) = hit {
                consider(t, HitKind::Obstacle { index });
            }
        }
        best
    }

    fn ray_seafloor(&self, o: [f64; 3], d: [f64; 3], max_range: f64) -> Option<f64> {
        match &self.seafloor {
            Seafloor::Flat { depth_m } => ray_level(o[2], d[2], *depth_m),
            Seafloor::Profile {
                azimuth_rad,
                points,
            } => {
                let (sa, ca) = azimuth_rad.sin_cos();
                let s0 = o[0] * ca + o[1] * sa;
                let ds = d[0] * ca + d[1] * sa;
                // g(t) = seafloor depth under the ray point - the ray point's depth: the ray
                // hits where g first drops to 0. g is linear between the t of successive knots.
                let g = |t: f64| profile_depth(points, s0 + ds * t) - (o[2] + d[2] * t);
                let mut ta = 0.0;
                let mut ga = g(ta);
                if ga <= 0.0 {
                    return Some(0.0);
                }
                if ds == 0.0 {
                    return ray_level(o[2], d[2], profile_depth(points, s0));
                }
                let n = points.len();
                let knot_t = |k: usize| {
                    let idx = if ds > 0.0 { k } else { n - 1 - k };
                    (points[idx][0] - s0) / ds
                };
                for k in 0..=n {
                    let tb = if k < n { knot_t(k) } else { max_range };
                    if tb <= ta {
                        continue;
                    }
                    let tb = tb.min(max_range);
                    let gb = g(tb);
                    if gb <= 0.0 {
                        return Some(ta + (tb - ta) * ga / (ga - gb));
                    }
                    ta = tb;
                    ga = gb;
                    if ta >= max_range {
                        break;
                    }
                }
                None
            }
        }
    }
}

/// A ray meeting a horizontal seafloor at `depth`: range, or 0 when it starts below it.
fn ray_level(oz: f64, dz: f64, depth: f64) -> Option<f64> {
    if oz >= depth {
        Some(0.0)
    } else if dz > 0.0 {
        Some((depth - oz) / dz)
    } else {
        None
    }
}

fn profile_depth(points: &[[f64; 2]], s: f64) -> f64 {
    let (first, last) = match (points.first(), points.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => return f64::INFINITY,
    };
    if s <= first[0] {
        return first[1];
    }
    if s >= last[0] {
        return last[1];
    }
    for w in points.windows(2) {
        let ([s0, d0], [s1, d1]) = (w[0], w[1]);
        if s <= s1 {
            return d0 + (d1 - d0) * (s - s0) / (s1 - s0);
        }
    }
    last[1]
}

/// Slab test; 0 when the origin is inside.
fn ray_box(o: [f64; 3], d: [f64; 3], min: [f64; 3], max: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (0.0_f64, f64::INFINITY);
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k] < min[k] || o[k] > max[k] {
                return None;
            }
        } else {
            let (mut ta, mut tb) = ((min[k] - o[k]) / d[k], (max[k] - o[k]) / d[k]);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(t0)
}

/// Side wall and the two caps of a vertical cylinder; 0 when the origin is inside.
fn ray_cylinder(
    o: [f64; 3],
    d: [f64; 3],
    centre: [f64; 2],
    radius: f64,
    top: f64,
    bottom: f64,
) -> Option<f64> {
    let in_circle = |t: f64| {
        let n = o[0] + d[0] * t - centre[0];
        let e = o[1] + d[1] * t - centre[1];
        n * n + e * e <= radius * radius * (1.0 + 1e-12)
    };
    let in_depth = |t: f64| {
        let z = o[2] + d[2] * t;
        z >= top - 1e-12 && z <= bottom + 1e-12
    };
    if in_circle(0.0) && in_depth(0.0) {
        return Some(0.0);
    }
    let mut best: Option<f64> = None;
    let mut consider = |t: f64| {
        if t >= 0.0 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    let a = d[0] * d[0] + d[1] * d[1];
    if a > 0.0 {
        let (fnn, fe) = (o[0] - centre[0], o[1] - centre[1]);
        let b = 2.0 * (fnn * d[0] + fe * d[1]);
        let c = fnn * fnn + fe * fe - radius * radius;
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)] {
                if t >= 0.0 && in_depth(t) {
                    consider(t);
                }
            }
        }
    }
    if d[2] != 0.0 {
        for zc in [top, bottom] {
            let t = (zc - o[2]) / d[2];
            if t >= 0.0 && in_circle(t) {
                consider(t);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn seafloor_normals_follow_the_profile_slope() {
        assert_eq!(
            Environment::flat(20.0).seafloor_normal_ned(3.0, 4.0),
            [0.0, 0.0, -1.0]
        );
        // A ridge along north: rising 1:2 from s = 60 to 74, flat top to 94, falling to 108.
        let env = Environment {
            seafloor: Seafloor::Profile {
                azimuth_rad: 0.0,
                points: vec![
                    [-100.0, 20.0],
                    [60.0, 20.0],
                    [74.0, 13.0],
                    [94.0, 13.0],
                    [108.0, 20.0],
                ],
            },
            ..Environment::flat(20.0)
        };
        let k = 1.25f64.sqrt();
        let rising = env.seafloor_normal_ned(65.0, 0.0);
        assert!((rising[0] + 0.5 / k).abs() < 1e-12 && (rising[2] + 1.0 / k).abs() < 1e-12);
        assert_eq!(env.seafloor_normal_ned(80.0, 7.0), [0.0, 0.0, -1.0]);
        let falling = env.seafloor_normal_ned(100.0, 0.0);
        assert!((falling[0] - 0.5 / k).abs() < 1e-12);
        assert_eq!(env.seafloor_normal_ned(30.0, 0.0), [0.0, 0.0, -1.0]);
        assert_eq!(env.seafloor_normal_ned(500.0, 0.0), [0.0, 0.0, -1.0]);
        // A level ray meets the rising face: |d·n| = 0.447, where the flat bottom gives 0.
        let d = [1.0, 0.0, 0.0];
        let (r, kind) = env.raycast([0.0, 0.0, 17.0], d, 200.0).unwrap();
        assert_eq!(kind, HitKind::Seafloor);
        let n = env.seafloor_normal_ned(r, 0.0);
        assert!(((d[0] * n[0]).abs() - 0.5 / k).abs() < 1e-12);
    }

    #[test]
    fn the_altitude_is_to_an_obstacle_top_when_one_is_below() {
        let env = Environment {
            obstacles: vec![Obstacle::Box {
                min_ned: [60.0, -10.0, 14.0],
                max_ned: [70.0, 10.0, 20.0],
            }],
            ..Environment::flat(20.0)
        };
        assert!(
            close(env.altitude_m([50.0, 0.0, 11.0]), 9.0),
            "before the block"
        );
        assert!(
            close(env.altitude_m([65.0, 0.0, 11.0]), 3.0),
            "over its top"
        );
        assert!(close(env.altitude_m([65.0, 15.0, 11.0]), 9.0), "beside it");
        assert!(
            close(env.altitude_m([65.0, 0.0, 21.0]), -1.0),
            "below the seafloor"
        );
    }

    #[test]
    fn flat_seafloor_altitude_and_rays() {
        let env = Environment::flat(30.0);
        assert!(close(env.altitude_m([5.0, 7.0, 12.0]), 18.0));
        // Straight down from 10 m: 20 m.
        let (r, k) = env
            .raycast([0.0, 0.0, 10.0], [0.0, 0.0, 1.0], 100.0)
            .unwrap();
        assert!(close(r, 20.0) && k == HitKind::Seafloor);
        // 45° down: 20 √2.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let (r, _) = env.raycast([0.0, 0.0, 10.0], [s, 0.0, s], 100.0).unwrap();
        assert!(close(r, 20.0 * std::f64::consts::SQRT_2));
        // Out of range, level, and upward rays miss.
        assert!(
            env.raycast([0.0, 0.0, 10.0], [0.0, 0.0, 1.0], 19.9)
                .is_none()
        );
        assert!(
            env.raycast([0.0, 0.0, 10.0], [1.0, 0.0, 0.0], 1e6)
                .is_none()
        );
        assert!(
            env.raycast([0.0, 0.0, 10.0], [0.0, 0.0, -1.0], 1e6)
                .is_none()
        );
    }

    #[test]
    fn profile_seafloor_interpolates_and_is_hit_on_the_slope() {
        // Shoaling from 20 m at north 0 to 10 m at north 100, along north.
        let env = Environment {
            seafloor: Seafloor::Profile {
                azimuth_rad: 0.0,
                points: vec![[0.0, 20.0], [100.0, 10.0]],
            },
            obstacles: vec![],
            current_ned_mps: [0.0; 3],
        };
        assert!(close(env.seafloor_depth_m(50.0, 123.0), 15.0));
        assert!(close(env.seafloor_depth_m(-10.0, 0.0), 20.0));
        assert!(close(env.seafloor_depth_m(500.0, 0.0), 10.0));
        // A level ray at 12 m heading north meets the slope where 20 - 0.1 s = 12: s = 80.
        let (r, k) = env
            .raycast([0.0, 0.0, 12.0], [1.0, 0.0, 0.0], 200.0)
            .unwrap();
        assert!(close(r, 80.0) && k == HitKind::Seafloor, "{r}");
        // At north 90 the floor is at 11 m, so a point at 12 m is below it: a hit at range 0.
        let (r, _) = env
            .raycast([90.0, 0.0, 12.0], [-1.0, 0.0, 0.0], 200.0)
            .unwrap();
        assert!(close(r, 0.0));
        // At 9 m the level ray never meets the floor (never shallower than 10 m).
        assert!(
            env.raycast([0.0, 0.0, 9.0], [1.0, 0.0, 0.0], 1000.0)
                .is_none()
        );
        // Profile along east (azimuth 90°): depth depends on east only.
        let env = Environment {
            seafloor: Seafloor::Profile {
                azimuth_rad: std::f64::consts::FRAC_PI_2,
                points: vec![[0.0, 20.0], [100.0, 10.0]],
            },
            ..env
        };
        assert!((env.seafloor_depth_m(1000.0, 50.0) - 15.0).abs() < 1e-9);
    }

    #[test]
    fn box_and_cylinder_hits_pick_the_nearest() {
        let env = Environment {
            seafloor: Seafloor::Flat { depth_m: 50.0 },
            obstacles: vec![
                Obstacle::Box {
                    min_ned: [20.0, -1.0, 5.0],
                    max_ned: [22.0, 1.0, 15.0],
                },
                Obstacle::Cylinder {
                    centre_north_m: 10.0,
                    centre_east_m: 0.0,
                    radius_m: 2.0,
                    top_depth_m: 8.0,
                    bottom_depth_m: 30.0,
                },
            ],
            current_ned_mps: [0.0; 3],
        };
        // At 10 m heading north: cylinder wall at north 8.
        let (r, k) = env
            .raycast([0.0, 0.0, 10.0], [1.0, 0.0, 0.0], 100.0)
            .unwrap();
        assert!(
            close(r, 8.0) && k == HitKind::Obstacle { index: 1 },
            "{r} {k:?}"
        );
        // At 6 m the cylinder (top at 8 m) is below the ray: the box face at north 20.
        let (r, k) = env
            .raycast([0.0, 0.0, 6.0], [1.0, 0.0, 0.0], 100.0)
            .unwrap();
        assert!(close(r, 20.0) && k == HitKind::Obstacle { index: 0 });
        // Straight down onto the cylinder's top cap from 2 m above it.
        let (r, k) = env
            .raycast([10.5, 0.5, 6.0], [0.0, 0.0, 1.0], 100.0)
            .unwrap();
        assert!(close(r, 2.0) && k == HitKind::Obstacle { index: 1 });
        // Inside the box: range 0.
        let (r, k) = env
            .raycast([21.0, 0.0, 10.0], [0.0, 1.0, 0.0], 100.0)
            .unwrap();
        assert!(close(r, 0.0) && k == HitKind::Obstacle { index: 0 });
        // A level ray passing beside both hits nothing (the flat floor is never reached).
        assert!(
            env.raycast([0.0, 5.0, 10.0], [1.0, 0.0, 0.0], 100.0)
                .is_none()
        );
    }

    #[test]
    fn parses_from_toml_and_names_bad_fields() {
        let text = r#"
            current_ned_mps = [0.2, 0.0, 0.0]
            [seafloor]
            kind = "profile"
            azimuth_rad = 0.0
            points = [[0.0, 20.0], [100.0, 12.0]]
            [[obstacles]]
            kind = "box"
            min_ned = [40.0, -2.0, 8.0]
            max_ned = [44.0, 2.0, 20.0]
            [[obstacles]]
            kind = "cylinder"
            centre_north_m = 80.0
            centre_east_m = 5.0
            radius_m = 1.5
            top_depth_m = 5.0
            bottom_depth_m = 20.0
        "#;
        let env = Environment::from_toml_str(text).unwrap();
        assert_eq!(env.obstacles.len(), 2);
        assert_eq!(env.current_ned_mps, [0.2, 0.0, 0.0]);
        let minimal =
            Environment::from_toml_str("[seafloor]\nkind = \"flat\"\ndepth_m = 30.0\n").unwrap();
        assert_eq!(minimal, Environment::flat(30.0));

        let err = Environment::from_toml_str(&text.replace("radius_m = 1.5", "radius_m = -1.5"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("obstacles[1].radius_m"), "{err}");
        let err = Environment::from_toml_str(&text.replace("[100.0, 12.0]", "[-5.0, 12.0]"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("seafloor.points[1]"), "{err}");
        let err = Environment::from_toml_str(&text.replace("radius_m", "radius"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("radius"), "{err}");
    }
}
