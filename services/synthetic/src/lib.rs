//! Synthetic trajectories and sensor data for testing the filter without the simulator: analytic
//! motion (position, velocity, acceleration, attitude and body rate in closed form) and sensor
//! models with the noise figures the simulator uses by default.
//!
//! The filter never uses this module. It holds no random generator either: every noisy model
//! draws from a caller-supplied [`Gaussian`] source (a closure `FnMut() -> f64` returning
//! N(0, 1) draws works), so the same source and seed give the same data, and [`NoNoise`] gives
//! the exact analytic measurements.
//!
//! ```
//! use auv_synthetic::{ImuModel, ImuSpec, NoNoise, Path};
//! let path = Path::new([0.0; 3], [0.0, 0.0, 90.0]).hold(1.0).line_to([0.0, 5.0, 0.0], 1.0, 1.0);
//! let mut imu = ImuModel::new(ImuSpec::noiseless());
//! let m = path.motion(3.0);
//! let sample = imu.sample(&m, 3_000_000_000, 0.01, &mut NoNoise);
//! assert!((m.velocity_ned_mps.y - 1.0).abs() < 1e-9);
//! assert!((sample.specific_force_mps2[2] + 9.80665).abs() < 1e-9);
//! ```

use auv_estimator::math::{DEG, PI, quaternion_from_euler};
use auv_estimator::{DepthSample, DvlSample, GpsFix, ImuSample};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// Standard gravity (m/s²), as the simulator uses.
pub const GRAVITY_MPS2: f64 = 9.80665;

/// A deterministic, allocation-free source of approximately normal draws (the sum of 12
/// uniforms from a linear congruential generator, less 6): what a test wants when its noise
/// must be the same on every run and count nothing against an allocation check.
#[derive(Debug, Clone)]
pub struct Lcg(pub u64);

impl Gaussian for Lcg {
    fn standard_normal(&mut self) -> f64 {
        let mut sum = 0.0;
        for _ in 0..12 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            sum += (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        }
        sum - 6.0
    }
}

/// A source of standard normal draws.
pub trait Gaussian {
    /// One draw from N(0, 1).
    fn standard_normal(&mut self) -> f64;
}

impl<F: FnMut() -> f64> Gaussian for F {
    fn standard_normal(&mut self) -> f64 {
        self()
    }
}

/// No noise at all: every draw is 0.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoNoise;

impl Gaussian for NoNoise {
    fn standard_normal(&mut self) -> f64 {
        0.0
    }
}

/// The true motion at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub t_s: f64,
    pub position_ned_m: Vector3<f64>,
    pub velocity_ned_mps: Vector3<f64>,
    pub accel_ned_mps2: Vector3<f64>,
    /// Roll, pitch, yaw (rad), ZYX.
    pub euler_rad: Vector3<f64>,
    /// Body → NED.
    pub attitude: UnitQuaternion<f64>,
    /// Body rate p, q, r (rad/s).
    pub body_rate_radps: Vector3<f64>,
}

impl Motion {
    /// What an ideal accelerometer reads: `f_b = C_n^b (a_n − g^n)` (Eq. 22).
    pub fn specific_force_body(&self) -> Vector3<f64> {
        self.attitude.inverse() * (self.accel_ned_mps2 - Vector3::new(0.0, 0.0, GRAVITY_MPS2))
    }

    /// Velocity in body axes.
    pub fn velocity_body(&self) -> Vector3<f64> {
        self.attitude.inverse() * self.velocity_ned_mps
    }
}

/// Body rate from Euler angles and their rates (the inverse of Eq. 6's kinematics):
/// `p = φ̇ − ψ̇ sθ`, `q = θ̇ cφ + ψ̇ cθ sφ`, `r = −θ̇ sφ + ψ̇ cθ cφ`.
pub fn body_rate_from_euler_rates(euler: &Vector3<f64>, rates: &Vector3<f64>) -> Vector3<f64> {
    let (sr, cr) = euler.x.sin_cos();
    let (sp, cp) = euler.y.sin_cos();
    Vector3::new(
        rates.x - rates.z * sp,
        rates.y * cr + rates.z * cp * sr,
        -rates.y * sr + rates.z * cp * cr,
    )
}

/// Which Euler angle a rocking leg moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RockAxis {
    Roll,
    Pitch,
    Yaw,
}

/// Velocity profile of a straight leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProfile {
    pub speed_mps: f64,
    /// Duration of each speed ramp (s); the ramps are half-cosines, so the acceleration is
    /// continuous and peaks at `π V / (2 T)`.
    pub ramp_s: f64,
    /// Start from rest (else at `speed_mps` already).
    pub ramp_in: bool,
    /// End at rest (else still at `speed_mps`).
    pub ramp_out: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Hold,
    Line {
        direction: Vector3<f64>,
        length_m: f64,
        profile: LineProfile,
    },
    Turn {
        delta_rad: f64,
    },
    Rock {
        axis: RockAxis,
        amplitude_rad: f64,
        period_s: f64,
    },
    Arc {
        speed_mps: f64,
        rate_radps: f64,
    },
}

/// A named place a path stops at, and when it gets there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    pub name: &'static str,
    /// The end of the hold there (s from the start).
    pub t_s: f64,
    pub position_ne_m: [f64; 2],
}

/// The dissertation's tank run (Fig. 4.20): 15 s still, then A(0,0) → B(0,1.4) → C(2.6,1.4)
/// → B → A at 0.2 m/s, 0.5 m deep, 5 s at each waypoint; the heading stays at 30° (the motion
/// rig translates the sensors without turning them). The path and its waypoints.
pub fn tank_run() -> (Path, Vec<Mark>) {
    let depth_m = 0.5;
    let legs = [
        ("B", [0.0, 1.4]),
        ("C", [2.6, 1.4]),
        ("B", [0.0, 1.4]),
        ("A", [0.0, 0.0]),
    ];
    let mut path = Path::new([0.0, 0.0, depth_m], [0.0, 0.0, 30.0]).hold(15.0);
    let mut marks = Vec::new();
    for (name, p) in legs {
        path = path.line_to([p[0], p[1], depth_m], 0.2, 1.0).hold(5.0);
        marks.push(Mark {
            name,
            t_s: path.duration_s(),
            position_ne_m: p,
        });
    }
    (path, marks)
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    t0_s: f64,
    duration_s: f64,
    p0: Vector3<f64>,
    euler0: Vector3<f64>,
    kind: Kind,
}

/// A trajectory built from legs, each starting where the previous one ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    start_position: Vector3<f64>,
    start_euler: Vector3<f64>,
    legs: Vec<Leg>,
}

impl Path {
    /// Starts at `position_ned_m` with attitude `euler_deg` (roll, pitch, yaw in degrees).
    pub fn new(position_ned_m: [f64; 3], euler_deg: [f64; 3]) -> Self {
        Self {
            start_position: Vector3::from(position_ned_m),
            start_euler: Vector3::from(euler_deg) * DEG,
            legs: Vec::new(),
        }
    }

    /// Total duration (s).
    pub fn duration_s(&self) -> f64 {
        self.legs.last().map_or(0.0, |l| l.t0_s + l.duration_s)
    }

    /// Position and Euler angles at the end of the path so far.
    fn end(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self.legs.last() {
            Some(leg) => {
                let m = leg.motion(leg.duration_s);
                (m.position_ned_m, m.euler_rad)
            }
            None => (self.start_position, self.start_euler),
        }
    }

    fn push(mut self, duration_s: f64, kind: Kind) -> Self {
        let (p0, euler0) = self.end();
        let t0_s = self.duration_s();
        self.legs.push(Leg {
            t0_s,
            duration_s,
            p0,
            euler0,
            kind,
        });
        self
    }

    /// Stays still.
    pub fn hold(self, duration_s: f64) -> Self {
        self.push(duration_s, Kind::Hold)
    }

    /// Straight to `to_ned_m` from rest to rest at `speed_mps`, attitude unchanged.
    pub fn line_to(self, to_ned_m: [f64; 3], speed_mps: f64, ramp_s: f64) -> Self {
        self.line(
            to_ned_m,
            LineProfile {
                speed_mps,
                ramp_s,
                ramp_in: true,
                ramp_out: true,
            },
        )
    }

    /// Straight to `to_ned_m` with the given profile, attitude unchanged.
    pub fn line(self, to_ned_m: [f64; 3], profile: LineProfile) -> Self {
        let (p0, _) = self.end();
        let delta = Vector3::from(to_ned_m) - p0;
        let length_m = delta.norm();
        if length_m < 1e-12 {
            return self;
        }
        let v = profile.speed_mps;
        let ramps = f64::from(u8::from(profile.ramp_in) + u8::from(profile.ramp_out));
        // Each ramp covers V T / 2; the rest is at V.
        let cruise_s = (length_m / v - ramps * profile.ramp_s / 2.0).max(0.0);
        let duration_s = cruise_s + ramps * profile.ramp_s;
        self.push(
            duration_s,
            Kind::Line {
                direction: delta / length_m,
                length_m,
                profile,
            },
        )
    }

    /// Turns the yaw by `delta_deg` in place over `duration_s`, rate zero at both ends.
    pub fn turn(self, delta_deg: f64, duration_s: f64) -> Self {
        self.push(
            duration_s,
            Kind::Turn {
                delta_rad: delta_deg * DEG,
            },
        )
    }

    /// Rocks one Euler angle as `A sin(2π t / T)` for `cycles` periods (returns to the start),
    /// the amplitude faded in and out over the first and last half period.
    pub fn rock(self, axis: RockAxis, amplitude_deg: f64, period_s: f64, cycles: u32) -> Self {
        self.push(
            period_s * f64::from(cycles),
            Kind::Rock {
                axis,
                amplitude_rad: amplitude_deg * DEG,
                period_s,
            },
        )
    }

    /// Moves along a circular arc at constant `speed_mps`, heading along the path, turning by
    /// `angle_deg` (positive to starboard) with radius `radius_m`. The previous leg must end at
    /// `speed_mps` along the current heading for the velocity to be continuous.
    pub fn arc(self, radius_m: f64, angle_deg: f64, speed_mps: f64) -> Self {
        let rate = angle_deg.signum() * speed_mps / radius_m;
        self.push(
            (angle_deg * DEG / rate).abs(),
            Kind::Arc {
                speed_mps,
                rate_radps: rate,
            },
        )
    }

    /// The motion at time `t_s` (clamped to the path).
    pub fn motion(&self, t_s: f64) -> Motion {
        let t = t_s.clamp(0.0, self.duration_s());
        let leg = self
            .legs
            .iter()
            .rev()
            .find(|l| l.t0_s <= t)
            .or(self.legs.first());
        let mut m = match leg {
            Some(l) => l.motion(t - l.t0_s),
            None => Motion::at_rest(self.start_position, self.start_euler),
        };
        m.t_s = t_s;
        m
    }

    /// Horizontal distance travelled (m): the sum of the legs' lengths.
    pub fn distance_m(&self) -> f64 {
        self.legs
            .iter()
            .map(|l| match l.kind {
                Kind::Line { length_m, .. } => length_m,
                Kind::Arc { speed_mps, .. } => speed_mps * l.duration_s,
                _ => 0.0,
            })
            .sum()
    }

    /// Start and end times of each leg (s).
    pub fn leg_times(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.legs.iter().map(|l| (l.t0_s, l.t0_s + l.duration_s))
    }
}

impl Motion {
    fn at_rest(p: Vector3<f64>, euler: Vector3<f64>) -> Self {
        Self {
            t_s: 0.0,
            position_ned_m: p,
            velocity_ned_mps: Vector3::zeros(),
            accel_ned_mps2: Vector3::zeros(),
            euler_rad: euler,
            attitude: quaternion_from_euler(euler.x, euler.y, euler.z),
            body_rate_radps: Vector3::zeros(),
        }
    }

    fn with_euler(mut self, euler: Vector3<f64>, rates: Vector3<f64>) -> Self {
        self.euler_rad = euler;
        self.attitude = quaternion_from_euler(euler.x, euler.y, euler.z);
        self.body_rate_radps = body_rate_from_euler_rates(&euler, &rates);
        self
    }
}

/// Distance, speed and acceleration along a half-cosine ramp from rest to `v` over `ramp`.
fn ramp_up(tau: f64, v: f64, ramp: f64) -> (f64, f64, f64) {
    let w = PI / ramp;
    (
        0.5 * v * (tau - (w * tau).sin() / w),
        0.5 * v * (1.0 - (w * tau).cos()),
        0.5 * v * w * (w * tau).sin(),
    )
}

impl Leg {
    fn motion(&self, tau: f64) -> Motion {
        let tau = tau.clamp(0.0, self.duration_s);
        let rest = Motion::at_rest(self.p0, self.euler0);
        match self.kind {
            Kind::Hold => rest,
            Kind::Line {
                direction,
                length_m,
                profile,
            } => {
                let v = profile.speed_mps;
                let r = profile.ramp_s;
                let t_in = if profile.ramp_in { r } else { 0.0 };
                let t_out_start = self.duration_s - if profile.ramp_out { r } else { 0.0 };
                let d_in = if profile.ramp_in { 0.5 * v * r } else { 0.0 };
                let (s, speed, accel) = if tau < t_in {
                    ramp_up(tau, v, r)
                } else if tau <= t_out_start {
                    (d_in + v * (tau - t_in), v, 0.0)
                } else {
                    let (s, sp, a) = ramp_up(self.duration_s - tau, v, r);
                    (length_m - s, sp, -a)
                };
                Motion {
                    position_ned_m: self.p0 + direction * s,
                    velocity_ned_mps: direction * speed,
                    accel_ned_mps2: direction * accel,
                    ..rest
                }
            }
            Kind::Turn { delta_rad } => {
                let t = self.duration_s;
                let w = 2.0 * PI / t;
                let yaw = delta_rad * (tau / t - (w * tau).sin() / (2.0 * PI));
                let rate = delta_rad / t * (1.0 - (w * tau).cos());
                let euler = self.euler0 + Vector3::new(0.0, 0.0, yaw);
                rest.with_euler(euler, Vector3::new(0.0, 0.0, rate))
            }
            Kind::Rock {
                axis,
                amplitude_rad,
                period_s,
            } => {
                // A sin(ωτ) under an envelope that rises and falls over half a period each
                // (half-cosines): the rate starts and ends at zero, the angular acceleration
                // stays finite, as on a real gimbal.
                let w = 2.0 * PI / period_s;
                let ramp = (0.5 * period_s).min(0.5 * self.duration_s);
                let edge = tau.min(self.duration_s - tau);
                let (envelope, envelope_rate) = if edge < ramp {
                    let sign = if tau < self.duration_s - tau {
                        1.0
                    } else {
                        -1.0
                    };
                    (
                        0.5 * (1.0 - (PI * edge / ramp).cos()),
                        sign * 0.5 * PI / ramp * (PI * edge / ramp).sin(),
                    )
                } else {
                    (1.0, 0.0)
                };
                let angle = amplitude_rad * envelope * (w * tau).sin();
                let rate = amplitude_rad
                    * (envelope_rate * (w * tau).sin() + envelope * w * (w * tau).cos());
                let i = match axis {
                    RockAxis::Roll => 0,
                    RockAxis::Pitch => 1,
                    RockAxis::Yaw => 2,
                };
                let mut euler = self.euler0;
                euler[i] += angle;
                let mut rates = Vector3::zeros();
                rates[i] = rate;
                rest.with_euler(euler, rates)
            }
            Kind::Arc {
                speed_mps,
                rate_radps,
            } => {
                let psi0 = self.euler0.z;
                let psi = psi0 + rate_radps * tau;
                let k = speed_mps / rate_radps;
                let position = self.p0
                    + Vector3::new(
                        k * (psi.sin() - psi0.sin()),
                        k * (psi0.cos() - psi.cos()),
                        0.0,
                    );
                let velocity = Vector3::new(psi.cos(), psi.sin(), 0.0) * speed_mps;
                let accel = Vector3::new(-psi.sin(), psi.cos(), 0.0) * (speed_mps * rate_radps);
                let euler = Vector3::new(self.euler0.x, self.euler0.y, psi);
                Motion {
                    position_ned_m: position,
                    velocity_ned_mps: velocity,
                    accel_ned_mps2: accel,
                    ..rest
                }
                .with_euler(euler, Vector3::new(0.0, 0.0, rate_radps))
            }
        }
    }
}

// -------------------------------------------------------------------------------------------
// Sensor models.
// -------------------------------------------------------------------------------------------

/// IMU noise figures; the default is the simulator's ADIS16405 model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSpec {
    /// Gyro white noise, 1σ per axis per sample (°/s).
    pub gyro_noise_dps: f64,
    /// Gyro bias at start (°/s) and its random walk (°/s/√s).
    pub gyro_bias_dps: [f64; 3],
    pub gyro_bias_walk_dps_per_sqrt_s: f64,
    /// Accelerometer white noise, 1σ per axis per sample (mg).
    pub accel_noise_mg: f64,
    /// Accelerometer bias (m/s²).
    pub accel_bias_mps2: [f64; 3],
    /// Magnetometer white noise, 1σ per axis (µT).
    pub mag_noise_ut: f64,
    /// Earth field in NED (µT).
    pub field_ned_ut: [f64; 3],
    /// Rotation IMU frame → body (roll, pitch, yaw °): the sample is given in the IMU frame.
    pub mounting_rpy_deg: [f64; 3],
}

impl Default for ImuSpec {
    fn default() -> Self {
        Self {
            gyro_noise_dps: 0.9,
            gyro_bias_dps: [0.05, -0.04, 0.08],
            gyro_bias_walk_dps_per_sqrt_s: 0.0005,
            accel_noise_mg: 9.0,
            accel_bias_mps2: [0.02, -0.015, 0.01],
            mag_noise_ut: 0.125,
            field_ned_ut: [30.4, -4.3, 39.6],
            mounting_rpy_deg: [0.0; 3],
        }
    }
}

impl ImuSpec {
    /// The default field, no noise, no bias.
    pub fn noiseless() -> Self {
        Self {
            gyro_noise_dps: 0.0,
            gyro_bias_dps: [0.0; 3],
            gyro_bias_walk_dps_per_sqrt_s: 0.0,
            accel_noise_mg: 0.0,
            accel_bias_mps2: [0.0; 3],
            mag_noise_ut: 0.0,
            ..Self::default()
        }
    }

    /// Declination of the field (rad).
    pub fn declination_rad(&self) -> f64 {
        self.field_ned_ut[1].atan2(self.field_ned_ut[0])
    }
}

/// The IMU: true body rate, specific force and field, plus bias and white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuModel {
    pub spec: ImuSpec,
    /// Current gyro bias (rad/s), walking.
    pub gyro_bias_radps: Vector3<f64>,
}

impl ImuModel {
    pub fn new(spec: ImuSpec) -> Self {
        Self {
            gyro_bias_radps: Vector3::from(spec.gyro_bias_dps) * DEG,
            spec,
        }
    }

    /// A sample of `motion` stamped `stamp_ns`; `dt_s` since the previous one drives the bias
    /// walk.
    pub fn sample(
        &mut self,
        motion: &Motion,
        stamp_ns: u64,
        dt_s: f64,
        noise: &mut impl Gaussian,
    ) -> ImuSample {
        let s = &self.spec;
        let walk = s.gyro_bias_walk_dps_per_sqrt_s * DEG * dt_s.max(0.0).sqrt();
        for i in 0..3 {
            self.gyro_bias_radps[i] += walk * noise.standard_normal();
        }
        let to_imu = auv_estimator::math::mounting_rotation(s.mounting_rpy_deg).inverse();
        let gyro_sigma = s.gyro_noise_dps * DEG;
        let accel_sigma = s.accel_noise_mg * 1e-3 * GRAVITY_MPS2;
        let rate = motion.body_rate_radps + self.gyro_bias_radps;
        let force = motion.specific_force_body() + Vector3::from(s.accel_bias_mps2);
        let field = motion.attitude.inverse() * Vector3::from(s.field_ned_ut);
        let mut out = ImuSample {
            stamp_ns,
            ..ImuSample::default()
        };
        let (rate, force, field) = (to_imu * rate, to_imu * force, to_imu * field);
        for i in 0..3 {
            out.angular_rate_radps[i] = rate[i] + gyro_sigma * noise.standard_normal();
            out.specific_force_mps2[i] = force[i] + accel_sigma * noise.standard_normal();
            out.magnetic_field_ut[i] = field[i] + s.mag_noise_ut * noise.standard_normal();
        }
        out
    }
}

/// GPS noise figures; the default is the simulator's receiver model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSpec {
    /// White position noise σ N, E, D (m).
    pub position_noise_m: [f64; 3],
    /// Slow horizontal error: first-order Gauss-Markov, σ (m) and correlation time (s).
    pub drift_sigma_m: f64,
    pub drift_tau_s: f64,
    /// Velocity noise σ N, E, D (m/s).
    pub velocity_noise_mps: [f64; 3],
    /// The antenna's position in body axes (m): the fixes are of the antenna.
    pub lever_arm_m: [f64; 3],
}

impl Default for GpsSpec {
    fn default() -> Self {
        Self {
            position_noise_m: [0.6, 0.6, 1.5],
            drift_sigma_m: 0.3,
            drift_tau_s: 60.0,
            velocity_noise_mps: [0.007, 0.007, 0.02],
            lever_arm_m: [0.0; 3],
        }
    }
}

/// The GPS: truth + white noise + a slow Gauss-Markov horizontal error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsModel {
    pub spec: GpsSpec,
    /// Current slow error N, E (m).
    pub drift_m: [f64; 2],
    /// Added to every position (m): a glitch or a jump.
    pub offset_m: [f64; 3],
}

impl GpsModel {
    /// Starts the slow error at a draw from its stationary distribution.
    pub fn new(spec: GpsSpec, noise: &mut impl Gaussian) -> Self {
        Self {
            drift_m: [
                spec.drift_sigma_m * noise.standard_normal(),
                spec.drift_sigma_m * noise.standard_normal(),
            ],
            spec,
            offset_m: [0.0; 3],
        }
    }

    /// Advances the slow error by `dt_s` (call at a fixed rate, fix or no fix).
    pub fn advance(&mut self, dt_s: f64, noise: &mut impl Gaussian) {
        let decay = (-dt_s.max(0.0) / self.spec.drift_tau_s.max(1e-3)).exp();
        let drive = self.spec.drift_sigma_m * (1.0 - decay * decay).sqrt();
        for d in &mut self.drift_m {
            *d = *d * decay + drive * noise.standard_normal();
        }
    }

    /// A fix of the antenna on `motion`.
    pub fn sample(&mut self, motion: &Motion, stamp_ns: u64, noise: &mut impl Gaussian) -> GpsFix {
        let s = &self.spec;
        let lever = Vector3::from(s.lever_arm_m);
        let antenna = motion.position_ned_m + motion.attitude * lever;
        let antenna_velocity =
            motion.velocity_ned_mps + motion.attitude * motion.body_rate_radps.cross(&lever);
        let mut position = [0.0; 3];
        let mut velocity = [0.0; 3];
        for i in 0..3 {
            let drift = if i < 2 { self.drift_m[i] } else { 0.0 };
            position[i] = antenna[i]
                + drift
                + self.offset_m[i]
                + s.position_noise_m[i] * noise.standard_normal();
            velocity[i] = antenna_velocity[i] + s.velocity_noise_mps[i] * noise.standard_normal();
        }
        GpsFix {
            stamp_ns,
            position_ned_m: position,
            velocity_ned_mps: Some(velocity),
            quality: None,
        }
    }
}

/// DVL noise figures and mounting; the default is the simulator's model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlSpec {
    /// σ per axis = `scale_noise` × speed + `offset_noise_mps`.
    pub scale_noise: f64,
    pub offset_noise_mps: f64,
    /// Bottom lock between these altitudes (m).
    pub min_altitude_m: f64,
    pub max_altitude_m: f64,
    /// Rotation DVL frame → body (roll, pitch, yaw °) and position in body axes (m).
    pub mounting_rpy_deg: [f64; 3],
    pub lever_arm_m: [f64; 3],
}

impl Default for DvlSpec {
    fn default() -> Self {
        Self {
            scale_noise: 0.01,
            offset_noise_mps: 0.001,
            min_altitude_m: 0.3,
            max_altitude_m: 110.0,
            mounting_rpy_deg: [0.0; 3],
            lever_arm_m: [0.0; 3],
        }
    }
}

/// The DVL: velocity over ground of its own location, in its own frame, with noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlModel {
    pub spec: DvlSpec,
}

impl DvlModel {
    pub fn new(spec: DvlSpec) -> Self {
        Self { spec }
    }

    /// A sample of `motion` at `altitude_m` above the bottom.
    pub fn sample(
        &self,
        motion: &Motion,
        altitude_m: f64,
        stamp_ns: u64,
        noise: &mut impl Gaussian,
    ) -> DvlSample {
        let s = &self.spec;
        let lock = altitude_m >= s.min_altitude_m && altitude_m <= s.max_altitude_m;
        let mount: Rotation3<f64> = auv_estimator::math::mounting_rotation(s.mounting_rpy_deg);
        let v_body =
            motion.velocity_body() + motion.body_rate_radps.cross(&Vector3::from(s.lever_arm_m));
        let v = mount.inverse() * v_body;
        let sigma = s.scale_noise * v.norm() + s.offset_noise_mps;
        let mut out = DvlSample {
            stamp_ns,
            velocity_mps: [0.0; 3],
            valid: lock,
            altitude_m: lock.then_some(altitude_m),
        };
        for i in 0..3 {
            out.velocity_mps[i] = if lock {
                v[i] + sigma * noise.standard_normal()
            } else {
                0.0
            };
        }
        out
    }
}

/// Depth sensor: σ (m), 0.075 by default (0.15 % of a 5 bar full scale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthModel {
    pub sigma_m: f64,
}

impl Default for DepthModel {
    fn default() -> Self {
        Self { sigma_m: 0.075 }
    }
}

impl DepthModel {
    pub fn sample(&self, motion: &Motion, stamp_ns: u64, noise: &mut impl Gaussian) -> DepthSample {
        DepthSample {
            stamp_ns,
            depth_m: motion.position_ned_m.z + self.sigma_m * noise.standard_normal(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Velocity and acceleration of every leg kind are the derivatives of position, and the
    /// body rate matches the attitude's derivative.
    #[test]
    fn legs_are_consistent_with_their_derivatives() {
        let path = Path::new([1.0, 2.0, 3.0], [5.0, -3.0, 30.0])
            .hold(1.0)
            .line_to([10.0, 8.0, 3.0], 1.2, 1.5)
            .turn(120.0, 4.0)
            .rock(RockAxis::Roll, 25.0, 4.0, 2)
            .rock(RockAxis::Pitch, 20.0, 3.0, 1)
            .line(
                [20.0, 8.0, 3.0],
                LineProfile {
                    speed_mps: 1.5,
                    ramp_s: 2.0,
                    ramp_in: true,
                    ramp_out: false,
                },
            )
            .arc(10.0, -90.0, 1.5)
            .hold(1.0);
        let h = 1e-5;
        let mut t = 0.013;
        while t < path.duration_s() - h {
            let (a, m, b) = (path.motion(t - h), path.motion(t), path.motion(t + h));
            let v = (b.position_ned_m - a.position_ned_m) / (2.0 * h);
            let acc = (b.velocity_ned_mps - a.velocity_ned_mps) / (2.0 * h);
            assert!((v - m.velocity_ned_mps).norm() < 1e-5, "t {t}: v");
            assert!((acc - m.accel_ned_mps2).norm() < 1e-4, "t {t}: a");
            // Body rate: q̇ = ½ q ⊗ ω  ⇒  ω ≈ 2 log(q(t−h)⁻¹ q(t+h)) / (2h).
            let w = (a.attitude.inverse() * b.attitude).scaled_axis() / (2.0 * h);
            assert!(
                (w - m.body_rate_radps).norm() < 1e-5,
                "t {t}: ω {w:?} vs {:?}",
                m.body_rate_radps
            );
            t += 0.0713;
        }
        let end = path.motion(path.duration_s());
        assert!(end.velocity_ned_mps.norm() < 1e-9);
    }
}
