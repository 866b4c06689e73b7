//! Shared by the integration tests: a seeded Gaussian source, the sensor suite at the
//! simulator's rates, and a driver that feeds a path's data to the filter.
#![allow(dead_code)]

use auv_estimator::math::wrap_pi;
use auv_estimator::{Config, Estimator, InitialState, NavOutput};
use auv_synthetic::{DepthModel, DvlModel, Gaussian, GpsModel, ImuModel, ImuSpec, Motion, Path};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

/// Seeds every statistical test runs over: 1..=N, N from the environment variable
/// `AUV_EST_SEEDS` (default 5; the figures in docs/navigation.md use 40, in release mode).
pub fn seeds() -> impl Iterator<Item = u64> {
    let n = std::env::var("AUV_EST_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5u64);
    1..=n
}

pub const IMU_DT_NS: u64 = 10_000_000;

/// A seeded N(0, 1) source.
pub struct Rng(Xoshiro256PlusPlus);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(Xoshiro256PlusPlus::seed_from_u64(seed))
    }
}

impl Gaussian for Rng {
    fn standard_normal(&mut self) -> f64 {
        self.0.sample(StandardNormal)
    }
}

/// The default config with the declination of the IMU model's field.
pub fn config_for(spec: &ImuSpec) -> Config {
    Config {
        declination_deg: spec.declination_rad().to_degrees(),
        ..Config::default()
    }
}

/// The filter started on the true state of `truth` (biases zero), at stamp 0.
pub fn started_on(config: Config, truth: &Motion) -> Estimator {
    let q = truth.attitude;
    Estimator::with_initial_state(
        config,
        InitialState {
            stamp_ns: 0,
            position_ned_m: truth.position_ned_m.into(),
            velocity_ned_mps: truth.velocity_ned_mps.into(),
            attitude_wxyz: [q.w, q.i, q.j, q.k],
            gyro_bias_radps: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
        },
    )
    .expect("a valid config and state")
}

/// IMU step `k` at 100 Hz along `motion`: the filter propagated with the IMU's sample there.
/// The step's stamp (ns), time (s) and true motion.
pub fn imu_step(
    filter: &mut Estimator,
    imu: &mut ImuModel,
    noise: &mut Rng,
    motion: impl Fn(f64) -> Motion,
    k: u64,
) -> (u64, f64, Motion) {
    let stamp_ns = k * IMU_DT_NS;
    let t_s = k as f64 * 0.01;
    let truth = motion(t_s);
    filter
        .process_imu(&imu.sample(&truth, stamp_ns, 0.01, noise))
        .expect("finite IMU sample");
    (stamp_ns, t_s, truth)
}

/// The sensors of one run. GPS and DVL at 5 Hz, depth at 20 Hz, IMU at 100 Hz.
pub struct Sensors {
    pub imu: ImuModel,
    pub gps: Option<GpsModel>,
    pub dvl: Option<DvlModel>,
    /// Altitude above the bottom for the DVL (m).
    pub altitude_m: f64,
    pub depth: Option<DepthModel>,
}

impl Sensors {
    pub fn imu_only(spec: ImuSpec) -> Self {
        Self {
            imu: ImuModel::new(spec),
            gps: None,
            dvl: None,
            altitude_m: 10.0,
            depth: None,
        }
    }
}

/// What the driver hands the callback each IMU step.
pub struct Step<'a> {
    pub k: u64,
    pub t_s: f64,
    pub truth: &'a Motion,
    pub out: &'a NavOutput,
    /// The GPS's own slow error at this time (m, N and E), if there is a GPS.
    pub gps_drift_m: Option<[f64; 2]>,
}

/// Feeds `path` through `sensors` to `filter` from t = 0 to the end of the path, the GPS only
/// while `gps_on(t)`; calls `each` after every IMU step (aids of the same instant applied).
pub fn drive(
    filter: &mut Estimator,
    path: &Path,
    sensors: &mut Sensors,
    noise: &mut Rng,
    gps_on: impl Fn(f64) -> bool,
    mut each: impl FnMut(&Step<'_>),
) {
    let steps = (path.duration_s() * 100.0).round() as u64;
    for k in 0..=steps {
        let stamp = k * IMU_DT_NS;
        let t = k as f64 * 0.01;
        let truth = path.motion(t);
        let imu = sensors.imu.sample(&truth, stamp, 0.01, noise);
        filter.process_imu(&imu).expect("finite IMU sample");
        if let Some(gps) = &mut sensors.gps
            && k % 20 == 0
        {
            gps.advance(0.2, noise);
            if gps_on(t) {
                let fix = gps.sample(&truth, stamp, noise);
                filter.update_gps(&fix);
            }
        }
        if let Some(dvl) = &sensors.dvl
            && k % 20 == 10
        {
            let sample = dvl.sample(&truth, sensors.altitude_m, stamp, noise);
            filter.update_dvl(&sample);
        }
        if let Some(depth) = &sensors.depth
            && k % 5 == 0
        {
            filter.update_depth(&depth.sample(&truth, stamp, noise));
        }
        let out = filter.output();
        let step = Step {
            k,
            t_s: t,
            truth: &truth,
            out: &out,
            gps_drift_m: sensors.gps.as_ref().map(|g| g.drift_m),
        };
        each(&step);
    }
}

/// Roll, pitch, yaw error (estimate − truth) in degrees, wrapped.
pub fn attitude_error_deg(out: &NavOutput, truth: &Motion) -> [f64; 3] {
    [0, 1, 2].map(|i| wrap_pi(out.euler_rad[i] - truth.euler_rad[i]).to_degrees())
}

/// Horizontal position error (m).
pub fn horizontal_error_m(out: &NavOutput, truth: &Motion) -> f64 {
    let dn = out.position_ned_m[0] - truth.position_ned_m.x;
    let de = out.position_ned_m[1] - truth.position_ned_m.y;
    dn.hypot(de)
}
