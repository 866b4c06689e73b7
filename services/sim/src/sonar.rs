//! The forward-looking sonar model (dissertation chapter 5), producing the echo-intensity
//! profile a Ping360 returns for one ping.
//!
//! # Geometry
//!
//! The head sits at `mount_body_m` (the nose by default), its scan plane the body's x–y plane
//! tilted up by `mount_pitch_deg`. The Ping360's head angle (gradians, 400 per turn) is mapped so
//! that `ahead_angle_grad` (200) points dead ahead and the angle grows clockwise seen from above
//! (towards starboard): bearing = (angle − 200) × 0.9°. The model sees only inside its field:
//! ±`horizontal_fov_deg`/2 (120°) of bearing and ±`vertical_fov_deg`/2 (40°) of elevation, out
//! to `max_range_m` (50 m); below the vertical scan it is blind, and a ping outside the
//! horizontal field returns noise only.
//!
//! # Echoes
//!
//! One ping casts a fan of rays (`rays_vertical` across the vertical field × `rays_horizontal`
//! across the beam width) through [`Environment::raycast`], plus the sea surface for rays going
//! up. Each hit adds its target strength (obstacle, seafloor, surface; seafloor and surface
//! scaled by the cosine of the incidence on the local surface, a Lambert-like law: on a flat
//! bottom the sine of the grazing angle, on a profile's slope its normal's), divided by the number of
//! rays and by `1 + range × attenuation_per_m`, to the bins from the hit out to one pulse
//! length (`transmit_duration × c / 2`) plus half the ray's share of the vertical field times
//! the range (the spread of range across the slice of beam the ray stands for, so that a
//! surface seen across the fan gives a continuous echo rather than a comb). Bin `i` is at range
//! `i × sample_period × 25 ns × c / 2`. The near field rings down: `ringdown` counts at bin 0,
//! decaying with `ringdown_m`. Each bin then gets the noise floor plus Gaussian noise, is
//! scaled by the gain setting (low 0.5, normal 1, high 2) and clipped to 0..=255.

use crate::plant::{Environment, HitKind};
use crate::sensors::{Noise, body_to_ned};
use nalgebra::Vector3;
use serde::Deserialize;

/// The sonar's figures (`[sonar.spec]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarSpec {
    pub horizontal_fov_deg: f64,
    pub vertical_fov_deg: f64,
    pub max_range_m: f64,
    /// Horizontal width of one beam (°); the Ping360's is about 2°.
    pub beam_width_deg: f64,
    pub rays_vertical: u32,
    pub rays_horizontal: u32,
    /// Position of the head in body axes (m).
    pub mount_body_m: [f64; 3],
    /// Tilt of the scan plane, nose up positive (°).
    pub mount_pitch_deg: f64,
    /// Roll of the head about the body's x axis (°): 0 scans the horizontal plane (head
    /// angles grow to starboard, the fan beam's wide side vertical); 90 scans the vertical
    /// plane ahead (head angles grow downwards, the fan's wide side horizontal), the
    /// dissertation's forward-looking sonar with a vertical scan (Fig. 5.10). The fields
    /// `horizontal_fov_deg` and `beam_width_deg` are then in the scan plane, and
    /// `vertical_fov_deg` across it.
    pub mount_roll_deg: f64,
    /// The head angle that points dead ahead (gradians).
    pub ahead_angle_grad: f64,
    pub speed_of_sound_mps: f64,
    /// Target strengths (counts, 0..=255 scale) for a target filling the beam.
    pub obstacle_strength: f64,
    pub seafloor_strength: f64,
    pub surface_strength: f64,
    /// Echo loss with range: strength / (1 + range × this) (1/m).
    pub attenuation_per_m: f64,
    /// Near-field ringdown at range 0 (counts) and its decay length (m).
    pub ringdown: f64,
    pub ringdown_m: f64,
    /// Mean and σ of the noise (counts).
    pub noise_floor: f64,
    pub noise_sigma: f64,
}

impl Default for SonarSpec {
    fn default() -> Self {
        Self {
            horizontal_fov_deg: 120.0,
            vertical_fov_deg: 40.0,
            max_range_m: 50.0,
            beam_width_deg: 2.0,
            rays_vertical: 21,
            rays_horizontal: 3,
            mount_body_m: [0.75, 0.0, 0.0],
            mount_pitch_deg: 0.0,
            mount_roll_deg: 0.0,
            ahead_angle_grad: 200.0,
            speed_of_sound_mps: 1500.0,
            obstacle_strength: 900.0,
            seafloor_strength: 400.0,
            surface_strength: 150.0,
            attenuation_per_m: 0.02,
            ringdown: 200.0,
            ringdown_m: 0.3,
            noise_floor: 6.0,
            noise_sigma: 3.0,
        }
    }
}

/// What one ping asks for (the Ping360's transducer settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingRequest {
    pub angle_grad: u16,
    /// 0 low, 1 normal, 2 high.
    pub gain_setting: u8,
    pub transmit_duration_us: u16,
    /// 25 ns ticks.
    pub sample_period_ticks: u16,
    pub number_of_samples: u16,
}

impl PingRequest {
    /// The two-way travel time to the last bin, with the pulse: how long the ping takes (s).
    pub fn duration_s(&self) -> f64 {
        f64::from(self.transmit_duration_us) * 1e-6
            + f64::from(self.number_of_samples) * f64::from(self.sample_period_ticks) * 25e-9
    }
}

/// Where the vehicle is when it pings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position_ned_m: [f64; 3],
    pub euler_rad: [f64; 3],
}

/// What the nearest return of a ping was (for tests and logs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PingSummary {
    /// Inside the horizontal field.
    pub in_field: bool,
    /// Nearest obstacle hit by any ray (m).
    pub nearest_obstacle_m: Option<f64>,
    /// Nearest seafloor hit (m).
    pub nearest_seafloor_m: Option<f64>,
}

/// The sonar model.
#[derive(Debug, Clone)]
pub struct SonarModel {
    spec: SonarSpec,
    noise: Noise,
    echo: Vec<f64>,
}

impl SonarModel {
    pub fn new(spec: SonarSpec, noise: Noise) -> Self {
        Self {
            spec,
            noise,
            echo: Vec::with_capacity(auv_wire::ping360::MAX_SAMPLES),
        }
    }

    pub fn spec(&self) -> &SonarSpec {
        &self.spec
    }

    /// Bearing from the bow of a head angle, clockwise positive (rad), in (−π, π].
    pub fn bearing_rad(&self, angle_grad: u16) -> f64 {
        let deg = (f64::from(angle_grad) - self.spec.ahead_angle_grad) * 0.9;
        let wrapped = (deg + 180.0).rem_euclid(360.0) - 180.0;
        wrapped.to_radians()
    }

    /// Range of bin `i` (m).
    pub fn bin_range_m(&self, i: usize, sample_period_ticks: u16) -> f64 {
        i as f64 * f64::from(sample_period_ticks) * 25e-9 * self.spec.speed_of_sound_mps / 2.0
    }

    /// One ping: fills `out` (its length is the number of samples) with intensities.
    pub fn ping(
        &mut self,
        env: &Environment,
        pose: &Pose,
        request: &PingRequest,
        out: &mut [u8],
    ) -> PingSummary {
        let s = &self.spec;
        let n = out.len();
        self.echo.clear();
        self.echo.resize(n, 0.0);
        let bin_m = f64::from(request.sample_period_ticks) * 25e-9 * s.speed_of_sound_mps / 2.0;
        let pulse_m = f64::from(request.transmit_duration_us) * 1e-6 * s.speed_of_sound_mps / 2.0;
        let last_range = bin_m * n.saturating_sub(1) as f64;
        let max_range = s.max_range_m.min(last_range + pulse_m);
        let bearing = self.bearing_rad(request.angle_grad);
        let mut summary = PingSummary {
            in_field: bearing.abs() <= (s.horizontal_fov_deg * 0.5).to_radians(),
            ..PingSummary::default()
        };
        if summary.in_field && bin_m > 0.0 {
            let rotation = body_to_ned(pose.euler_rad);
            let origin =
                Vector3::from(pose.position_ned_m) + rotation * Vector3::from(s.mount_body_m);
            let nv = s.rays_vertical.max(1);
            let nh = s.rays_horizontal.max(1);
            let per_ray = 1.0 / f64::from(nv * nh);
            let half_v = (s.vertical_fov_deg * 0.5).to_radians();
            let half_h = (s.beam_width_deg * 0.5).to_radians();
            let tilt = s.mount_pitch_deg.to_radians();
            let roll = s.mount_roll_deg.to_radians();
            let (sr, cr) = roll.sin_cos();
            let (st, ct) = tilt.sin_cos();
            let spacing_v = if nv > 1 {
                2.0 * half_v / f64::from(nv - 1)
            } else {
                0.0
            };
            let spread = |k: u32, count: u32, half: f64| {
                if count == 1 {
                    0.0
                } else {
                    -half + 2.0 * half * f64::from(k) / f64::from(count - 1)
                }
            };
            for kh in 0..nh {
                let azimuth = bearing + spread(kh, nh, half_h);
                for kv in 0..nv {
                    let (sa, ca) = azimuth.sin_cos();
                    // Body axes: x forward, y starboard, z down; elevation positive up.
                    let body = if roll == 0.0 {
                        let (se, ce) = (spread(kv, nv, half_v) + tilt).sin_cos();
                        Vector3::new(ce * ca, ce * sa, -se)
                    } else {
                        // Head axes (as the unrolled head), rolled about x, then pitched.
                        let (se, ce) = spread(kv, nv, half_v).sin_cos();
                        let (x, y, z) = (ce * ca, ce * sa, -se);
                        let (y, z) = (y * cr - z * sr, y * sr + z * cr);
                        Vector3::new(x * ct + z * st, y, -x * st + z * ct)
                    };
                    let dir = rotation * body;
                    let o = [origin.x, origin.y, origin.z];
                    let d = [dir.x, dir.y, dir.z];
                    let mut hit = env.raycast(o, d, max_range).map(|(r, kind)| match kind {
                        HitKind::Obstacle { .. } => (r, s.obstacle_strength, 0u8),
                        HitKind::Seafloor => {
                            // Backscatter grows with the incidence on the local bottom: a
                            // ridge's face returns a near-horizontal ray, a flat bottom does not.
                            let n = env.seafloor_normal_ned(o[0] + d[0] * r, o[1] + d[1] * r);
                            let incidence = (d[0] * n[0] + d[1] * n[1] + d[2] * n[2]).abs();
                            (r, s.seafloor_strength * incidence, 1u8)
                        }
                    });
                    if d[2] < 0.0 && o[2] > 0.0 {
                        let r = o[2] / -d[2];
                        if r <= max_range && hit.is_none_or(|(h, _, _)| r < h) {
                            hit = Some((r, s.surface_strength * d[2].abs(), 2));
                        }
                    }
                    let Some((range, strength, kind)) = hit else {
                        continue;
                    };
                    match kind {
                        0 => {
                            summary.nearest_obstacle_m =
                                Some(summary.nearest_obstacle_m.map_or(range, |m| m.min(range)))
                        }
                        1 => {
                            summary.nearest_seafloor_m =
                                Some(summary.nearest_seafloor_m.map_or(range, |m| m.min(range)))
                        }
                        _ => {}
                    }
                    let level = strength * per_ray / (1.0 + range * s.attenuation_per_m);
                    // The ray stands for a slice of the beam: its echo lasts one pulse plus
                    // the spread of range across half the slice.
                    let extent = pulse_m + 0.5 * range * spacing_v;
                    let first = (range / bin_m).ceil() as usize;
                    let last = ((range + extent) / bin_m).floor() as usize;
                    let first = first.min(n);
                    let last = last.max(first).min(n.saturating_sub(1));
                    for bin in self.echo.iter_mut().take(last + 1).skip(first) {
                        *bin += level;
                    }
                }
            }
        }
        let gain = match request.gain_setting {
            0 => 0.5,
            2 => 2.0,
            _ => 1.0,
        };
        let ring_m = s.ringdown_m.max(1e-3);
        for (i, (slot, echo)) in out.iter_mut().zip(&self.echo).enumerate() {
            let range = bin_m * i as f64;
            let ringdown = s.ringdown * (-range / ring_m).exp();
            let v = (s.noise_floor + self.noise.gauss(s.noise_sigma) + echo + ringdown) * gain;
            *slot = v.round().clamp(0.0, 255.0) as u8;
        }
        summary
    }
}

/// Distance from `point_ned` to the nearest obstacle's surface (0 inside one; infinity with no
/// obstacles).
pub fn nearest_obstacle_m(env: &Environment, point_ned: [f64; 3]) -> f64 {
    use crate::plant::Obstacle;
    let [n, e, d] = point_ned;
    env.obstacles
        .iter()
        .map(|obstacle| match obstacle {
            Obstacle::Box { min_ned, max_ned } => {
                let gap = |v: f64, lo: f64, hi: f64| (lo - v).max(0.0).max(v - hi);
                let g = [
                    gap(n, min_ned[0], max_ned[0]),
                    gap(e, min_ned[1], max_ned[1]),
                    gap(d, min_ned[2], max_ned[2]),
                ];
                (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
            }
            Obstacle::Cylinder {
                centre_north_m,
                centre_east_m,
                radius_m,
                top_depth_m,
                bottom_depth_m,
            } => {
                let radial = ((n - centre_north_m).hypot(e - centre_east_m) - radius_m).max(0.0);
                let vertical = (top_depth_m - d).max(0.0).max(d - bottom_depth_m);
                radial.hypot(vertical)
            }
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Obstacle;

    fn request(angle_grad: u16) -> PingRequest {
        // 1200 samples over 50 m: 50 / 1200 / 750 s per tick group.
        PingRequest {
            angle_grad,
            gain_setting: 1,
            transmit_duration_us: 100,
            sample_period_ticks: 2222,
            number_of_samples: 1200,
        }
    }

    fn wall_ahead() -> Environment {
        let mut env = Environment::flat(100.0);
        env.obstacles.push(Obstacle::Box {
            min_ned: [30.0, -20.0, 0.0],
            max_ned: [32.0, 20.0, 100.0],
        });
        env
    }

    fn pose() -> Pose {
        Pose {
            position_ned_m: [0.0, 0.0, 5.0],
            euler_rad: [0.0; 3],
        }
    }

    /// The range of the first bin beyond `from_m` stronger than 100.
    fn first_echo_m(model: &SonarModel, profile: &[u8], period: u16, from_m: f64) -> f64 {
        let i = (0..profile.len())
            .find(|&i| model.bin_range_m(i, period) > from_m && profile[i] > 100)
            .unwrap();
        model.bin_range_m(i, period)
    }

    #[test]
    fn a_wall_ahead_shows_at_its_range_and_nothing_outside_the_field() {
        let mut model = SonarModel::new(SonarSpec::default(), Noise::new(1, 4));
        let env = wall_ahead();
        let mut profile = vec![0u8; 1200];
        let r = request(200);
        let summary = model.ping(&env, &pose(), &r, &mut profile);
        assert!(summary.in_field);
        let wall = 30.0 - 0.75;
        assert!((summary.nearest_obstacle_m.unwrap() - wall).abs() < 0.01);
        let echo = first_echo_m(&model, &profile, r.sample_period_ticks, 2.0);
        assert!((echo - wall).abs() < 0.1, "echo at {echo} m");
        assert!(profile.iter().copied().max().unwrap() > 100);
        // Ringdown near the transducer.
        assert!(profile[0] > 150, "{}", profile[0]);
        // Dead astern (angle 0): outside the 120° field, noise only.
        let summary = model.ping(&env, &pose(), &request(0), &mut profile);
        assert!(!summary.in_field);
        assert!(profile[600..].iter().all(|&v| v < 30));
        // 30° to starboard sees the wall further away (29.25 m / cos 30°).
        let angle = 200 + (30.0 / 0.9_f64).round() as u16;
        let summary = model.ping(&env, &pose(), &request(angle), &mut profile);
        assert!(summary.in_field);
        let slant = wall / (f64::from(angle - 200) * 0.9).to_radians().cos();
        assert!((summary.nearest_obstacle_m.unwrap() - slant).abs() < 0.5);
    }

    #[test]
    fn the_seafloor_returns_when_close_and_the_blind_zone_hides_what_is_below() {
        let mut model = SonarModel::new(SonarSpec::default(), Noise::new(2, 4));
        // Seafloor 10 m below the sonar: the lowest ray (−20°) meets it at 10 / sin 20° = 29 m.
        let env = Environment::flat(15.0);
        let mut profile = vec![0u8; 1200];
        let summary = model.ping(&env, &pose(), &request(200), &mut profile);
        let floor = summary.nearest_seafloor_m.unwrap();
        assert!(
            (floor - 10.0 / 20f64.to_radians().sin()).abs() < 0.5,
            "{floor}"
        );
        // An obstacle straight below the vehicle is in the blind zone.
        let mut env = Environment::flat(100.0);
        env.obstacles.push(Obstacle::Box {
            min_ned: [-1.0, -1.0, 10.0],
            max_ned: [3.0, 1.0, 12.0],
        });
        let summary = model.ping(&env, &pose(), &request(200), &mut profile);
        assert_eq!(summary.nearest_obstacle_m, None);
        assert!((nearest_obstacle_m(&env, [0.0, 0.0, 5.0]) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn a_head_rolled_90_degrees_scans_the_vertical_plane() {
        let spec = SonarSpec {
            mount_roll_deg: 90.0,
            ..SonarSpec::default()
        };
        let mut model = SonarModel::new(spec, Noise::new(3, 4));
        // Seafloor 3 m below the head: 22 gradians past ahead is 19.8° down; the lowest ray of
        // the 2° beam (20.8°) meets it at 3 / sin 20.8° = 8.45 m. The fan's 40° is now
        // across (horizontal), its rays further out meeting the floor further away.
        let env = Environment::flat(8.0);
        let mut profile = vec![0u8; 1200];
        let summary = model.ping(&env, &pose(), &request(222), &mut profile);
        let floor = summary.nearest_seafloor_m.unwrap();
        let expected = 3.0 / 20.8f64.to_radians().sin();
        assert!((floor - expected).abs() < 0.05, "{floor} vs {expected}");
        // Ahead (200), the beam runs level and meets neither the floor nor the surface.
        let summary = model.ping(&env, &pose(), &request(200), &mut profile);
        assert_eq!(summary.nearest_seafloor_m, None);
        // Up (178), the surface 5 m above returns at 5 / sin 19.8° = 14.8 m.
        model.ping(
            &Environment::flat(100.0),
            &pose(),
            &request(178),
            &mut profile,
        );
        let surface = 5.0 / 19.8f64.to_radians().sin();
        let strongest = (0..profile.len())
            .filter(|&i| model.bin_range_m(i, 2222) > 2.0)
            .max_by_key(|&i| profile[i])
            .unwrap();
        let at = model.bin_range_m(strongest, 2222);
        assert!(
            (at - surface).abs() < 1.0,
            "strongest echo at {at} m, surface at {surface}"
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_profile() {
        let env = wall_ahead();
        let mut a = vec![0u8; 600];
        let mut b = vec![0u8; 600];
        SonarModel::new(SonarSpec::default(), Noise::new(9, 4)).ping(
            &env,
            &pose(),
            &request(210),
            &mut a,
        );
        SonarModel::new(SonarSpec::default(), Noise::new(9, 4)).ping(
            &env,
            &pose(),
            &request(210),
            &mut b,
        );
        assert_eq!(a, b);
    }
}
