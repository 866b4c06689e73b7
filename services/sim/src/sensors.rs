//! Sensor models: what each device measures, given the plant's true state.
//!
//! Default noise and bias figures are the dissertation's sensor specs (Table 1 and Table 3),
//! every one configurable. A spec's accuracy figure is taken as stated below per sensor;
//! white noise is drawn from a per-device random generator seeded from the scenario's seed, so a
//! run is the same for the same seed, and adding a device does not change the others' noise.

use ipc_types::SimTruth;
use ipc_types::geo::Origin;
use nalgebra::{Rotation3, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::Deserialize;

const DEG: f64 = core::f64::consts::PI / 180.0;
/// Standard gravity (m/s²).
pub const GRAVITY_MPS2: f64 = 9.80665;

/// A seeded Gaussian noise source.
#[derive(Debug, Clone)]
pub struct Noise {
    rng: Xoshiro256PlusPlus,
}

impl Noise {
    /// A generator for device number `stream` of a run seeded with `seed`.
    pub fn new(seed: u64, stream: u64) -> Self {
        Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(
                seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            ),
        }
    }

    /// A draw from N(0, sigma²).
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        let z: f64 = self.rng.sample(StandardNormal);
        z * sigma
    }

    /// Three independent draws.
    pub fn gauss3(&mut self, sigma: [f64; 3]) -> [f64; 3] {
        [
            self.gauss(sigma[0]),
            self.gauss(sigma[1]),
            self.gauss(sigma[2]),
        ]
    }

    /// A uniform draw in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }
}

/// Rotation body → NED from roll, pitch, yaw (ZYX, the dissertation's Eq. 6).
pub fn body_to_ned(euler_rad: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(euler_rad[0], euler_rad[1], euler_rad[2])
}

/// IMU (ADIS16405, Table 3): gyro, accelerometer and magnetometer in body axes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSpec {
    pub rate_hz: f64,
    /// Angular-rate white noise, 1σ per axis (°/s); ADIS16405: 0.9 °/s.
    pub gyro_noise_dps: f64,
    /// Constant gyro bias per axis at start (°/s).
    pub gyro_bias_dps: [f64; 3],
    /// Gyro bias random walk (°/s per √s).
    pub gyro_bias_walk_dps_per_sqrt_s: f64,
    /// Acceleration white noise, 1σ per axis (mg); ADIS16405: 9 mg.
    pub accel_noise_mg: f64,
    /// Constant accelerometer bias per axis (m/s²).
    pub accel_bias_mps2: [f64; 3],
    /// Magnetometer white noise, 1σ per axis (mgauss); ADIS16405: 1.25 mgauss.
    pub mag_noise_mgauss: f64,
    /// The Earth's field at the operating area in NED (µT). The default is the south coast of
    /// Korea (where the dissertation's vehicle ran): about 30.4 N, −4.3 E, 39.6 down µT, a
    /// declination of −8°.
    pub magnetic_field_ned_ut: [f64; 3],
    pub temperature_c: f64,
}

impl Default for ImuSpec {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            gyro_noise_dps: 0.9,
            gyro_bias_dps: [0.05, -0.04, 0.08],
            gyro_bias_walk_dps_per_sqrt_s: 0.0005,
            accel_noise_mg: 9.0,
            accel_bias_mps2: [0.02, -0.015, 0.01],
            mag_noise_mgauss: 1.25,
            magnetic_field_ned_ut: [30.4, -4.3, 39.6],
            temperature_c: 20.0,
        }
    }
}

/// One IMU measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuReading {
    pub angular_rate_radps: [f64; 3],
    pub specific_force_mps2: [f64; 3],
    pub magnetic_field_ut: [f64; 3],
    pub temperature_c: f64,
}

/// The IMU model.
#[derive(Debug, Clone)]
pub struct ImuModel {
    spec: ImuSpec,
    noise: Noise,
    gyro_bias_radps: [f64; 3],
}

impl ImuModel {
    pub fn new(spec: ImuSpec, noise: Noise) -> Self {
        let gyro_bias_radps = spec.gyro_bias_dps.map(|b| b * DEG);
        Self {
            spec,
            noise,
            gyro_bias_radps,
        }
    }

    pub fn spec(&self) -> &ImuSpec {
        &self.spec
    }

    /// Measures `truth`; `dt_s` since the previous measurement drives the bias walk.
    pub fn measure(&mut self, truth: &SimTruth, dt_s: f64) -> ImuReading {
        let walk = self.spec.gyro_bias_walk_dps_per_sqrt_s * DEG * dt_s.max(0.0).sqrt();
        for bias in &mut self.gyro_bias_radps {
            *bias += self.noise.gauss(walk);
        }
        let gyro_sigma = self.spec.gyro_noise_dps * DEG;
        let accel_sigma = self.spec.accel_noise_mg * 1e-3 * GRAVITY_MPS2;
        let mag_sigma = self.spec.mag_noise_mgauss * 0.1; // 1 mgauss = 0.1 µT
        let field_ned = Vector3::from(self.spec.magnetic_field_ned_ut);
        let field_body = body_to_ned(truth.euler_rad).inverse() * field_ned;
        let mut reading = ImuReading {
            temperature_c: self.spec.temperature_c,
            ..ImuReading::default()
        };
        for axis in 0..3 {
            reading.angular_rate_radps[axis] = truth.body_rate_radps[axis]
                + self.gyro_bias_radps[axis]
                + self.noise.gauss(gyro_sigma);
            reading.specific_force_mps2[axis] = truth.specific_force_body_mps2[axis]
                + self.spec.accel_bias_mps2[axis]
                + self.noise.gauss(accel_sigma);
            reading.magnetic_field_ut[axis] = field_body[axis] + self.noise.gauss(mag_sigma);
        }
        reading
    }
}

/// GNSS receiver (Septentrio AsteRx1, Table 1): "position 1.7 m × 3 m, velocity 2 cm/s ×
/// 4 cm/s" (horizontal × vertical). Read as 2DRMS horizontally and 2σ vertically, that is a
/// per-axis σ of 0.6 m north and east and 1.5 m down, 0.007 m/s and 0.02 m/s; part of the
/// position error is slow (a first-order Gauss-Markov process), as real receivers' is.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsSpec {
    pub rate_hz: f64,
    /// White position noise σ north, east, down (m).
    pub position_noise_m: [f64; 3],
    /// Slowly varying position error σ (m), horizontal, and its correlation time (s).
    pub position_drift_m: f64,
    pub position_drift_tau_s: f64,
    /// Velocity noise σ north, east, down (m/s).
    pub velocity_noise_mps: [f64; 3],
    /// Time after the antenna leaves the water before the first fix (s).
    pub reacquire_s: f64,
    pub satellites: u32,
    pub hdop: f64,
    /// The navigation origin: NED (0, 0, 0) is here (WGS-84 degrees, metres above MSL).
    pub origin_latitude_deg: f64,
    pub origin_longitude_deg: f64,
    pub origin_altitude_m: f64,
    /// UTC time of day at simulation start (s since midnight), and the date (ddmmyy).
    pub start_time_of_day_s: f64,
    pub date_ddmmyy: u32,
}

impl GpsSpec {
    /// The navigation origin these fixes are relative to.
    pub fn origin(&self) -> Origin {
        Origin {
            latitude_deg: self.origin_latitude_deg,
            longitude_deg: self.origin_longitude_deg,
            altitude_m: self.origin_altitude_m,
        }
    }
}

impl Default for GpsSpec {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            position_noise_m: [0.6, 0.6, 1.5],
            position_drift_m: 0.3,
            position_drift_tau_s: 60.0,
            velocity_noise_mps: [0.007, 0.007, 0.02],
            reacquire_s: 1.0,
            satellites: 9,
            hdop: 0.9,
            origin_latitude_deg: 35.1,
            origin_longitude_deg: 129.1,
            origin_altitude_m: 0.0,
            start_time_of_day_s: 3.0 * 3600.0,
            date_ddmmyy: 150626,
        }
    }
}

/// One GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsReading {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub altitude_m: f64,
    pub velocity_ned_mps: [f64; 3],
    pub satellites: u32,
    pub hdop: f64,
    /// UTC seconds since midnight.
    pub time_of_day_s: f64,
}

/// The GNSS model: a fix only while the antenna is out of the water.
#[derive(Debug, Clone)]
pub struct GpsModel {
    spec: GpsSpec,
    noise: Noise,
    drift_m: [f64; 2],
    dry_since_s: Option<f64>,
    /// The antenna in body axes (m): the fixes are of this point.
    antenna_body_m: [f64; 3],
    /// Added to the position by a glitch fault (m, north and east).
    pub glitch_offset_m: [f64; 2],
}

impl GpsModel {
    /// The slow error starts at a draw from its stationary distribution: a receiver switched on
    /// long before the run already has it.
    pub fn new(spec: GpsSpec, mut noise: Noise) -> Self {
        let drift_m = [
            noise.gauss(spec.position_drift_m),
            noise.gauss(spec.position_drift_m),
        ];
        Self {
            spec,
            noise,
            drift_m,
            dry_since_s: None,
            antenna_body_m: [0.0; 3],
            glitch_offset_m: [0.0; 2],
        }
    }

    pub fn spec(&self) -> &GpsSpec {
        &self.spec
    }

    /// The same receiver without its slow error (white noise only). Its noise stream is the
    /// same as a receiver built with `position_drift_m = 0`: the draws are taken either way.
    pub fn without_slow_error(mut self) -> Self {
        self.spec.position_drift_m = 0.0;
        self.drift_m = [0.0; 2];
        self
    }

    /// The same receiver with its antenna at `antenna_body_m` (body axes, m, from the body
    /// origin): its fixes and velocities are then the antenna's.
    pub fn with_antenna(mut self, antenna_body_m: [f64; 3]) -> Self {
        self.antenna_body_m = antenna_body_m;
        self
    }

    /// A fix of `truth`, or `None` while the antenna is wet (or just came out).
    pub fn measure(&mut self, truth: &SimTruth, dt_s: f64) -> Option<GpsReading> {
        let now = truth.sim_time_s;
        if !truth.gps_antenna_dry {
            self.dry_since_s = None;
            return None;
        }
        let since = *self.dry_since_s.get_or_insert(now);
        // The slow error evolves whether or not a fix is out.
        let tau = self.spec.position_drift_tau_s.max(1e-3);
        let decay = (-dt_s.max(0.0) / tau).exp();
        let drive = self.spec.position_drift_m * (1.0 - decay * decay).sqrt();
        for drift in &mut self.drift_m {
            *drift = *drift * decay + self.noise.gauss(drive);
        }
        if now - since < self.spec.reacquire_s {
            return None;
        }
        let rot = body_to_ned(truth.euler_rad);
        let lever = Vector3::from(self.antenna_body_m);
        let antenna = Vector3::from(truth.position_ned_m) + rot * lever;
        let antenna_velocity = Vector3::from(truth.velocity_ned_mps)
            + rot * Vector3::from(truth.body_rate_radps).cross(&lever);
        let white = self.noise.gauss3(self.spec.position_noise_m);
        let north = antenna[0] + white[0] + self.drift_m[0] + self.glitch_offset_m[0];
        let east = antenna[1] + white[1] + self.drift_m[1] + self.glitch_offset_m[1];
        let (latitude_deg, longitude_deg) = self.spec.origin().to_geodetic(north, east);
        let velocity_noise = self.noise.gauss3(self.spec.velocity_noise_mps);
        Some(GpsReading {
            latitude_deg,
            longitude_deg,
            altitude_m: self.spec.origin_altitude_m - antenna[2] + white[2],
            velocity_ned_mps: [
                antenna_velocity[0] + velocity_noise[0],
                antenna_velocity[1] + velocity_noise[1],
                antenna_velocity[2] + velocity_noise[2],
            ],
            satellites: self.spec.satellites,
            hdop: self.spec.hdop,
            time_of_day_s: (self.spec.start_time_of_day_s + now).rem_euclid(86_400.0),
        })
    }
}

/// DVL (LinkQuest NavQuest 600M, Table 1): "velocity accuracy 1 % ± 1 mm/s", taken as
/// σ = 1 % of the speed + 1 mm/s per axis; bottom lock within its altitude range. Four beams in
/// a Janus X at `beam_angle_deg` from vertical.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlSpec {
    pub rate_hz: f64,
    pub scale_noise: f64,
    pub offset_noise_mps: f64,
    pub min_altitude_m: f64,
    pub max_altitude_m: f64,
    pub beam_angle_deg: f64,
    /// Range noise σ per beam (m).
    pub range_noise_m: f64,
    /// Speed of sound the device assumes (m/s), reported in its frames.
    pub sound_speed_mps: f64,
}

impl Default for DvlSpec {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            scale_noise: 0.01,
            offset_noise_mps: 0.001,
            min_altitude_m: 0.3,
            max_altitude_m: 110.0,
            beam_angle_deg: 30.0,
            range_noise_m: 0.02,
            sound_speed_mps: 1500.0,
        }
    }
}

/// One DVL ensemble.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DvlReading {
    /// Velocity over ground in body axes (m/s); meaningful only when `bottom_lock`.
    pub velocity_body_mps: [f64; 3],
    /// Slant range of each beam to the bottom (m); 0 where a beam has no return.
    pub beam_ranges_m: [f64; 4],
    pub bottom_lock: bool,
    /// Vertical altitude the beams imply (m).
    pub altitude_m: f64,
    /// The device's own estimate of its velocity error (m/s).
    pub figure_of_merit_mps: f64,
}

/// The DVL model. The seafloor under the vehicle is taken as locally flat at the vehicle's true
/// altitude (a slope changes each beam's range by under a few percent at the slopes simulated).
#[derive(Debug, Clone)]
pub struct DvlModel {
    spec: DvlSpec,
    noise: Noise,
    /// A bottom-lock-loss fault.
    pub force_no_lock: bool,
}

impl DvlModel {
    pub fn new(spec: DvlSpec, noise: Noise) -> Self {
        Self {
            spec,
            noise,
            force_no_lock: false,
        }
    }

    pub fn spec(&self) -> &DvlSpec {
        &self.spec
    }

    /// The beams' unit vectors in body axes (forward-starboard, aft-starboard, …, all down).
    pub fn beam_directions_body(&self) -> [Vector3<f64>; 4] {
        let a = self.spec.beam_angle_deg * DEG;
        let (s, c) = (a.sin() * core::f64::consts::FRAC_1_SQRT_2, a.cos());
        [
            Vector3::new(s, s, c),
            Vector3::new(-s, s, c),
            Vector3::new(-s, -s, c),
            Vector3::new(s, -s, c),
        ]
    }

    pub fn measure(&mut self, truth: &SimTruth) -> DvlReading {
        let rotation = body_to_ned(truth.euler_rad);
        let mut reading = DvlReading::default();
        let altitude = truth.altitude_m;
        let mut beams_with_return = 0;
        for (i, beam) in self.beam_directions_body().iter().enumerate() {
            let down = (rotation * beam).z;
            if down > 0.05 && altitude.is_finite() {
                let range = altitude / down;
                if range >= self.spec.min_altitude_m && range <= self.spec.max_altitude_m {
                    reading.beam_ranges_m[i] = range + self.noise.gauss(self.spec.range_noise_m);
                    beams_with_return += 1;
                }
            }
        }
        reading.bottom_lock = beams_with_return >= 3 && !self.force_no_lock;
        if !reading.bottom_lock {
            reading.beam_ranges_m = [0.0; 4];
            return reading;
        }
        let velocity_body = rotation.inverse() * Vector3::from(truth.velocity_ned_mps);
        let speed = velocity_body.norm();
        let sigma = self.spec.scale_noise * speed + self.spec.offset_noise_mps;
        for axis in 0..3 {
            reading.velocity_body_mps[axis] = velocity_body[axis] + self.noise.gauss(sigma);
        }
        reading.altitude_m = altitude;
        reading.figure_of_merit_mps = sigma;
        reading
    }
}

/// Pressure sensor (PSHD0002KBPJ, Table 1): accuracy ± 0.15 % of full scale, taken as 1σ; the
/// emulated transmitter reports absolute pressure.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthSpec {
    /// How often the driver is expected to poll (Hz); the device itself answers each poll.
    pub rate_hz: f64,
    /// Full scale, absolute (bar).
    pub full_scale_bar: f64,
    pub accuracy_fraction_of_full_scale: f64,
    pub atmospheric_pa: f64,
    pub water_density_kgpm3: f64,
    pub temperature_c: f64,
}

impl Default for DepthSpec {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            full_scale_bar: 5.0,
            accuracy_fraction_of_full_scale: 0.0015,
            atmospheric_pa: 101_325.0,
            water_density_kgpm3: 1025.0,
            temperature_c: 15.0,
        }
    }
}

/// One pressure reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DepthReading {
    pub pressure_pa: f64,
    pub temperature_c: f64,
}

#[derive(Debug, Clone)]
pub struct DepthModel {
    spec: DepthSpec,
    noise: Noise,
}

impl DepthModel {
    pub fn new(spec: DepthSpec, noise: Noise) -> Self {
        Self { spec, noise }
    }

    pub fn spec(&self) -> &DepthSpec {
        &self.spec
    }

    pub fn measure(&mut self, truth: &SimTruth) -> DepthReading {
        let depth = truth.position_ned_m[2].max(0.0);
        let sigma = self.spec.accuracy_fraction_of_full_scale * self.spec.full_scale_bar * 1e5;
        let pressure = self.spec.atmospheric_pa
            + self.spec.water_density_kgpm3 * GRAVITY_MPS2 * depth
            + self.noise.gauss(sigma);
        DepthReading {
            pressure_pa: pressure.min(self.spec.full_scale_bar * 1e5),
            temperature_c: self.spec.temperature_c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth_at_rest() -> SimTruth {
        SimTruth {
            specific_force_body_mps2: [0.0, 0.0, -GRAVITY_MPS2],
            altitude_m: 10.0,
            gps_antenna_dry: true,
            ..SimTruth::default()
        }
    }

    fn stats(samples: &[f64]) -> (f64, f64) {
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn imu_noise_and_bias_match_the_spec() {
        let mut imu = ImuModel::new(
            ImuSpec {
                gyro_bias_walk_dps_per_sqrt_s: 0.0,
                ..ImuSpec::default()
            },
            Noise::new(7, 0),
        );
        let readings: Vec<ImuReading> = (0..20_000)
            .map(|_| imu.measure(&truth_at_rest(), 0.01))
            .collect();
        let (gyro_mean, gyro_sd) = stats(
            &readings
                .iter()
                .map(|r| r.angular_rate_radps[2])
                .collect::<Vec<_>>(),
        );
        assert!(
            (gyro_sd / DEG - 0.9).abs() < 0.03,
            "gyro σ {} °/s",
            gyro_sd / DEG
        );
        assert!(
            (gyro_mean / DEG - 0.08).abs() < 0.03,
            "gyro bias {} °/s",
            gyro_mean / DEG
        );
        let (az_mean, az_sd) = stats(
            &readings
                .iter()
                .map(|r| r.specific_force_mps2[2])
                .collect::<Vec<_>>(),
        );
        assert!(
            (az_sd - 9e-3 * GRAVITY_MPS2).abs() < 0.004,
            "accel σ {az_sd}"
        );
        assert!((az_mean - (-GRAVITY_MPS2 + 0.01)).abs() < 0.003);
        // Level and heading north: the magnetometer reads the NED field.
        let (mx, _) = stats(
            &readings
                .iter()
                .map(|r| r.magnetic_field_ut[0])
                .collect::<Vec<_>>(),
        );
        assert!((mx - 30.4).abs() < 0.01);
    }

    #[test]
    fn the_magnetometer_turns_with_the_vehicle() {
        let mut imu = ImuModel::new(
            ImuSpec {
                mag_noise_mgauss: 0.0,
                ..ImuSpec::default()
            },
            Noise::new(1, 0),
        );
        let mut truth = truth_at_rest();
        truth.euler_rad = [0.0, 0.0, 90.0 * DEG];
        let reading = imu.measure(&truth, 0.01);
        // Heading east: the north component of the field points to port (−y).
        assert!(
            (reading.magnetic_field_ut[1] + 30.4).abs() < 1e-9,
            "{:?}",
            reading.magnetic_field_ut
        );
        assert!((reading.magnetic_field_ut[0] - (-4.3)).abs() < 1e-9);
    }

    #[test]
    fn gps_fixes_only_when_dry_after_reacquisition_and_converts_to_geodetic() {
        let mut gps = GpsModel::new(GpsSpec::default(), Noise::new(3, 1));
        let mut truth = truth_at_rest();
        truth.gps_antenna_dry = false;
        assert!(gps.measure(&truth, 0.2).is_none());
        truth.gps_antenna_dry = true;
        truth.sim_time_s = 10.0;
        assert!(gps.measure(&truth, 0.2).is_none(), "still acquiring");
        truth.sim_time_s = 11.5;
        truth.position_ned_m = [1000.0, 0.0, 0.0];
        let fix = gps.measure(&truth, 0.2).unwrap();
        // 1 km north at 35.1° is about 0.009 degrees.
        let north = GpsSpec::default()
            .origin()
            .to_ned(fix.latitude_deg, fix.longitude_deg, 0.0)[0];
        assert!((north - 1000.0).abs() < 5.0, "{north}");
        assert!((fix.time_of_day_s - (3.0 * 3600.0 + 11.5)).abs() < 1e-9);
    }

    #[test]
    fn gps_fixes_are_of_the_antenna() {
        let spec = GpsSpec {
            position_noise_m: [0.0; 3],
            position_drift_m: 0.0,
            velocity_noise_mps: [0.0; 3],
            reacquire_s: 0.0,
            ..GpsSpec::default()
        };
        let origin = spec.origin();
        let mut gps = GpsModel::new(spec, Noise::new(3, 1)).with_antenna([1.0, 0.0, -0.5]);
        let mut truth = truth_at_rest();
        // Heading east, turning at 0.5 rad/s: the antenna is 1 m east and 0.5 m up, and moves
        // at ω × l = 0.5 m/s to the body's right, i.e. south.
        truth.euler_rad = [0.0, 0.0, 90.0 * DEG];
        truth.body_rate_radps = [0.0, 0.0, 0.5];
        let fix = gps.measure(&truth, 0.2).unwrap();
        let ned = origin.to_ned(fix.latitude_deg, fix.longitude_deg, fix.altitude_m);
        for (got, want) in ned.iter().zip([0.0, 1.0, -0.5]) {
            assert!((got - want).abs() < 1e-6, "{ned:?}");
        }
        for (got, want) in fix.velocity_ned_mps.iter().zip([-0.5, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", fix.velocity_ned_mps);
        }
    }

    #[test]
    fn dvl_locks_within_its_range_and_its_noise_scales_with_speed() {
        let mut dvl = DvlModel::new(DvlSpec::default(), Noise::new(5, 2));
        let mut truth = truth_at_rest();
        truth.velocity_ned_mps = [1.5, 0.0, 0.0];
        let readings: Vec<DvlReading> = (0..5000).map(|_| dvl.measure(&truth)).collect();
        assert!(readings.iter().all(|r| r.bottom_lock));
        let (u, sd) = stats(
            &readings
                .iter()
                .map(|r| r.velocity_body_mps[0])
                .collect::<Vec<_>>(),
        );
        assert!((u - 1.5).abs() < 0.002);
        assert!((sd - (0.015 + 0.001)).abs() < 0.001, "{sd}");
        let slant = 10.0 / (30.0 * DEG).cos();
        assert!((readings[0].beam_ranges_m[0] - slant).abs() < 0.1);
        truth.altitude_m = 200.0;
        assert!(!dvl.measure(&truth).bottom_lock, "beyond range");
        truth.altitude_m = 10.0;
        dvl.force_no_lock = true;
        assert!(!dvl.measure(&truth).bottom_lock);
    }

    #[test]
    fn depth_pressure_follows_hydrostatics_within_the_accuracy() {
        let mut depth = DepthModel::new(DepthSpec::default(), Noise::new(9, 3));
        let mut truth = truth_at_rest();
        truth.position_ned_m[2] = 10.0;
        let readings: Vec<f64> = (0..5000)
            .map(|_| depth.measure(&truth).pressure_pa)
            .collect();
        let (mean, sd) = stats(&readings);
        let expected = 101_325.0 + 1025.0 * GRAVITY_MPS2 * 10.0;
        assert!((mean - expected).abs() < 30.0);
        assert!((sd - 0.0015 * 5e5).abs() < 40.0, "{sd}");
    }

    #[test]
    fn the_same_seed_gives_the_same_noise() {
        let mut a = ImuModel::new(ImuSpec::default(), Noise::new(42, 0));
        let mut b = ImuModel::new(ImuSpec::default(), Noise::new(42, 0));
        let mut c = ImuModel::new(ImuSpec::default(), Noise::new(43, 0));
        let truth = truth_at_rest();
        let (ra, rb, rc) = (
            a.measure(&truth, 0.01),
            b.measure(&truth, 0.01),
            c.measure(&truth, 0.01),
        );
        assert_eq!(ra, rb);
        assert_ne!(ra, rc);
    }
}
