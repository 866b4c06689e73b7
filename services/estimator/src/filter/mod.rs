//! The navigation filter: alignment (section 4.1.2), then an 18-state error-state extended Kalman
//! filter in the predictor-corrector form of the dissertation's Fig. 4.4, whose attitude part is
//! the quaternion AHRS of Fig. 4.7 and whose whole is the aided INS of Fig. 4.17.
//!
//! Nominal state: position `p` and velocity `v` (NED), attitude `q` (body → NED), gyro bias
//! `b_g`, accelerometer bias `b_a` (body), and the GPS receiver's slow position error `b_gps`
//! (NED, a first-order Gauss-Markov process). Error state
//! `δx = (δp, δv, δθ, δb_g, δb_a, δb_gps)`, with the attitude error a small rotation in the
//! navigation frame: `C_true = Exp(δθ) Ĉ`. See docs/navigation.md for every equation.
//!
//! Each aid has its module (`attitude`: zero rate, gravity, heading; `gps`; `dvl`; `depth`),
//! over the one gated update here (`Estimator::gated`); `covariance` holds the transition,
//! the prediction, the Kalman update, the resets and the repair.

use crate::alignment::{Aligner, AlignmentResult, tilt_from_specific_force};
use crate::config::{Config, ConfigError};
use crate::math::{
    DEG, all_finite, exp_rotation, mounting_rotation, quaternion_from_euler, skew, wrap_pi,
};
use crate::types::{
    Aid, AidStatus, DepthSample, DvlSample, GpsFix, GpsOutcome, GpsQuality, ImuCounters, ImuSample,
    ImuStep, Innovation, InputError, Mode, NavOutput, UpdateOutcome,
};
use crate::zero_rate::{CAPACITY, RestSample, VectorRing, Window};
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, UnitQuaternion, Vector3};

mod attitude;
use attitude::{attitude_lost, consider_lost_attitude};
mod covariance;
mod depth;
mod dvl;
mod gps;
mod history;
use history::History;

use covariance::*;

/// Error-state dimension.
pub const N: usize = 18;
/// The navigation states (everything but the GPS receiver's error): what `NavOutput` and a
/// checkpoint carry.
pub const NAV_STATES: usize = 15;
/// Offsets of the error-state blocks.
pub const POS: usize = 0;
pub const VEL: usize = 3;
pub const ATT: usize = 6;
pub const BG: usize = 9;
pub const BA: usize = 12;
pub const GPS_BIAS: usize = 15;

type MatN = SMatrix<f64, N, N>;
type VecN = SVector<f64, N>;

/// Limits of each error-state σ: a variance beyond is scaled back (with its correlations), one
/// below the floor is raised. Position m, velocity m/s, attitude rad, gyro bias rad/s,
/// accelerometer bias m/s², GPS error m.
const SIGMA_MAX: [f64; 6] = [1.0e4, 1.0e2, 1.0, 0.1, 1.0, 1.0e2];
const VARIANCE_FLOOR: f64 = 1.0e-18;

/// A state to start from without alignment (a restart with a known attitude, or a test).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialState {
    /// Filter time (ns): the next IMU sample is integrated from here.
    pub stamp_ns: u64,
    pub position_ned_m: [f64; 3],
    pub velocity_ned_mps: [f64; 3],
    /// Body → NED, scalar first (w, x, y, z); normalised on entry.
    pub attitude_wxyz: [f64; 4],
    pub gyro_bias_radps: [f64; 3],
    pub accel_bias_mps2: [f64; 3],
}

/// What a running filter hands to its successor: the nominal state and the standard deviation
/// of each error state (position, velocity, attitude, gyro bias, accelerometer bias; the
/// diagonal of P). A restarted estimator resumes from it with [`Estimator::resume`] instead of
/// aligning again, which needs the vehicle at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkpoint {
    pub state: InitialState,
    pub sigma: [f64; NAV_STATES],
}

/// One IMU sample in body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BodySample {
    stamp_ns: u64,
    rate: Vector3<f64>,
    force: Vector3<f64>,
    field: Option<Vector3<f64>>,
}

/// The nominal (whole) state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Nominal {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    bg: Vector3<f64>,
    ba: Vector3<f64>,
    /// The GPS receiver's slow position error (NED, m): a fix is `p + b_gps` + white noise.
    gps_bias: Vector3<f64>,
}

impl Nominal {
    fn is_finite(&self) -> bool {
        all_finite(self.p.as_slice())
            && all_finite(self.v.as_slice())
            && all_finite(self.q.coords.as_slice())
            && all_finite(self.bg.as_slice())
            && all_finite(self.ba.as_slice())
            && all_finite(self.gps_bias.as_slice())
    }
}

/// The GPS receiver's slow error over `dt` seconds (first-order Gauss-Markov, σ and τ of
/// `gps_position.slow_error_*`): the decay `e^(−dt/τ)` per axis and the variance it adds,
/// `σ² (1 − e^(−2 dt/τ))`, which keeps the error's variance at σ² in steady state.
fn gps_bias_transition(config: &Config, dt: f64) -> (f64, [f64; 3]) {
    let c = &config.gps_position;
    let decay = (-dt.max(0.0) / c.slow_error_tau_s).exp();
    let added = c.slow_error_sigma_m.map(|s| s * s * (1.0 - decay * decay));
    (decay, added)
}

/// The GPS error block of a fresh covariance: the receiver's error is unknown but for its
/// steady-state σ.
fn gps_bias_prior(p: &mut MatN, config: &Config) {
    for (i, s) in config.gps_position.slow_error_sigma_m.iter().enumerate() {
        p[(GPS_BIAS + i, GPS_BIAS + i)] = s * s;
    }
}

/// The running filter.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Core {
    x: Nominal,
    p: MatN,
    /// Filter time: the newest IMU sample's stamp (ns).
    time_ns: u64,
    /// The newest IMU sample; `None` right after `with_initial_state`.
    last: Option<BodySample>,
    /// Smoothed IMU period (s), for the rest detector's window length.
    nominal_dt_s: f64,
    window: Window,
    /// Gravity innovations in NED (the INS's acceleration), for the window gate.
    gravity_window: VectorRing,
    /// The last IMU steps, for aids stamped before the newest sample.
    history: History,
    stationary: bool,
    /// Samples held in a row (their increments not applied).
    held_run: usize,
    /// The velocity coasted while the attitude was lost and no velocity aid has been fused
    /// since: it may be metres per second out after a turn (`running_output`).
    velocity_stale: bool,
    /// Reference field in NED (µT): its horizontal part points along the declination, its
    /// magnitude and inclination are those seen at alignment (or at the first field sample).
    field_ref_ned_ut: Option<Vector3<f64>>,
}

/// Inline on purpose: the estimator holds all of its state without the heap, and is built once,
/// so the size difference between the variants costs nothing per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Aligning(Aligner),
    Running(Core),
}

/// Result of the gate.
enum Gate {
    Accepted,
    Rejected,
    /// Innovation covariance not positive definite, or a non-finite correction.
    Failed,
}

/// The estimator. All state is inline (about 24 KB, no heap); `Clone` gives an independent copy.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimator {
    config: Config,
    imu_rotation: Rotation3<f64>,
    dvl_rotation: Rotation3<f64>,
    dvl_lever_arm_m: Vector3<f64>,
    declination_rad: f64,
    gravity_ned: Vector3<f64>,
    phase: Phase,
    status: [AidStatus; Aid::COUNT],
    last_accepted_ns: [Option<u64>; Aid::COUNT],
    counters: ImuCounters,
    /// Last valid DVL altitude and its stamp.
    altitude: Option<(f64, u64)>,
    /// Last valid DVL velocity in body axes (m/s) and its stamp: the re-levelling removes the
    /// centripetal acceleration with it (it needs no attitude).
    dvl_body_velocity: Option<(Vector3<f64>, u64)>,
    /// Stamp of the newest accepted IMU sample (alignment included).
    last_imu_ns: Option<u64>,
}

/// Which aids `config` switches on, in [`Aid::ALL`] order.
fn enabled_aids(config: &Config) -> [bool; Aid::COUNT] {
    [
        config.gps_position.enabled,
        config.gps_velocity.enabled,
        config.dvl.enabled,
        config.depth.enabled,
        config.heading.enabled,
        config.gravity.enabled,
        config.zero_rate.enabled,
    ]
}

impl Estimator {
    /// A filter that starts by aligning on the first `alignment.duration_s` of IMU samples.
    pub fn new(config: Config) -> Result<Self, ConfigError> {
        config.validate()?;
        let enabled = enabled_aids(&config);
        let mut status = [AidStatus::default(); Aid::COUNT];
        for (s, e) in status.iter_mut().zip(enabled) {
            s.enabled = e;
        }
        Ok(Self {
            imu_rotation: mounting_rotation(config.imu.mounting_rpy_deg),
            dvl_rotation: mounting_rotation(config.dvl.mounting_rpy_deg),
            dvl_lever_arm_m: Vector3::from(config.dvl.lever_arm_m),
            declination_rad: config.declination_deg * DEG,
            gravity_ned: Vector3::new(0.0, 0.0, config.gravity_mps2),
            phase: Phase::Aligning(Aligner::new()),
            status,
            last_accepted_ns: [None; Aid::COUNT],
            counters: ImuCounters::default(),
            altitude: None,
            dvl_body_velocity: None,
            last_imu_ns: None,
            config,
        })
    }

    /// A filter that skips alignment and starts from `initial`, with the configured initial
    /// uncertainty (uncorrelated).
    pub fn with_initial_state(config: Config, initial: InitialState) -> Result<Self, ConfigError> {
        let mut estimator = Self::new(config)?;
        let [w, x, y, z] = initial.attitude_wxyz;
        let values = [
            initial.position_ned_m.as_slice(),
            initial.velocity_ned_mps.as_slice(),
            initial.attitude_wxyz.as_slice(),
            initial.gyro_bias_radps.as_slice(),
            initial.accel_bias_mps2.as_slice(),
        ];
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        if !values.iter().all(|v| all_finite(v)) || norm < 1e-9 {
            return Err(ConfigError::NotFinite {
                field: "initial state",
                value: norm,
            });
        }
        let x = Nominal {
            p: Vector3::from(initial.position_ned_m),
            v: Vector3::from(initial.velocity_ned_mps),
            q: UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z)),
            bg: Vector3::from(initial.gyro_bias_radps),
            ba: Vector3::from(initial.accel_bias_mps2),
            gps_bias: Vector3::zeros(),
        };
        let c = &estimator.config.initial;
        let mut p = MatN::zeros();
        let tilt = (c.tilt_sigma_deg * DEG).powi(2);
        let diag = [
            c.position_sigma_m[0].powi(2),
            c.position_sigma_m[1].powi(2),
            c.position_sigma_m[2].powi(2),
            c.velocity_sigma_mps.powi(2),
            c.velocity_sigma_mps.powi(2),
            c.velocity_sigma_mps.powi(2),
            tilt,
            tilt,
            (c.heading_sigma_deg * DEG).powi(2),
            (c.gyro_bias_sigma_dps * DEG).powi(2),
            (c.gyro_bias_sigma_dps * DEG).powi(2),
            (c.gyro_bias_sigma_dps * DEG).powi(2),
            c.accel_bias_sigma_mps2.powi(2),
            c.accel_bias_sigma_mps2.powi(2),
            c.accel_bias_sigma_mps2.powi(2),
        ];
        for (i, d) in diag.iter().enumerate() {
            p[(i, i)] = *d;
        }
        gps_bias_prior(&mut p, &estimator.config);
        estimator.phase = Phase::Running(Core {
            x,
            p,
            time_ns: initial.stamp_ns,
            last: None,
            nominal_dt_s: 0.0,
            window: Window::new(),
            gravity_window: VectorRing::new(),
            history: History::new(),
            stationary: false,
            held_run: 0,
            velocity_stale: false,
            field_ref_ned_ut: None,
        });
        estimator.last_imu_ns = Some(initial.stamp_ns);
        Ok(estimator)
    }

    /// A filter that continues from `checkpoint` (its covariance, uncorrelated): the first IMU
    /// sample after it is a gap of the time since, coasted with the gap noise like any other
    /// IMU gap (`process_noise.gap_*`), and the aids then pull the state in. The GPS
    /// receiver's error starts again from its prior.
    pub fn resume(config: Config, checkpoint: &Checkpoint) -> Result<Self, ConfigError> {
        if !all_finite(&checkpoint.sigma) || checkpoint.sigma.iter().any(|s| *s < 0.0) {
            return Err(ConfigError::NotFinite {
                field: "checkpoint sigma",
                value: f64::NAN,
            });
        }
        let mut estimator = Self::with_initial_state(config, checkpoint.state)?;
        if let Phase::Running(core) = &mut estimator.phase {
            core.p = MatN::zeros();
            for (i, sigma) in checkpoint.sigma.iter().enumerate() {
                core.p[(i, i)] = sigma * sigma;
            }
            gps_bias_prior(&mut core.p, &estimator.config);
        }
        Ok(estimator)
    }

    /// The state to hand to a successor, once aligned.
    pub fn checkpoint(&self) -> Option<Checkpoint> {
        let Phase::Running(core) = &self.phase else {
            return None;
        };
        let q = core.x.q.quaternion();
        let mut sigma = [0.0; NAV_STATES];
        for (i, s) in sigma.iter_mut().enumerate() {
            *s = core.p[(i, i)].max(0.0).sqrt();
        }
        Some(Checkpoint {
            state: InitialState {
                stamp_ns: core.time_ns,
                position_ned_m: core.x.p.into(),
                velocity_ned_mps: core.x.v.into(),
                attitude_wxyz: [q.w, q.i, q.j, q.k],
                gyro_bias_radps: core.x.bg.into(),
                accel_bias_mps2: core.x.ba.into(),
            },
            sigma,
        })
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Takes a changed config while running (a parameter change from the ground): aids switched
    /// on or off as [`Self::set_aid_enabled`] does, new measurement noise from the next update.
    /// The state and its covariance stay. The mountings, declination and gravity are read at
    /// start and must not change here.
    pub fn retune(&mut self, config: Config) -> Result<(), ConfigError> {
        config.validate()?;
        let fixed = |c: &Config| {
            (
                c.imu.mounting_rpy_deg,
                c.dvl.mounting_rpy_deg,
                c.dvl.lever_arm_m,
                c.declination_deg,
                c.gravity_mps2,
            )
        };
        if fixed(&config) != fixed(&self.config) {
            return Err(ConfigError::Fixed {
                field: "mounting",
                why: "mountings, declination and gravity are fixed at start",
            });
        }
        for (aid, on) in Aid::ALL.into_iter().zip(enabled_aids(&config)) {
            if self.aid_enabled(aid) != on {
                self.set_aid_enabled(aid, on);
            }
        }
        self.config = config;
        Ok(())
    }

    /// Switches an aid on or off at run time (the operator's command). Its counters are kept; a
    /// disabled aid's samples are counted as skipped.
    pub fn set_aid_enabled(&mut self, aid: Aid, enabled: bool) {
        self.status[aid.index()].enabled = enabled;
        if !enabled {
            self.status[aid.index()].consecutive_rejections = 0;
        }
    }

    pub fn aid_enabled(&self, aid: Aid) -> bool {
        self.status[aid.index()].enabled
    }

    /// True once the alignment is done.
    pub fn is_aligned(&self) -> bool {
        matches!(self.phase, Phase::Running(_))
    }

    /// Discards the state and aligns again from the next IMU sample (the vehicle must be at
    /// rest). Aid counters are kept.
    pub fn realign(&mut self) {
        self.phase = Phase::Aligning(Aligner::new());
    }

    /// Sets the position (m, NED) with σ per axis (m), e.g. from a surveyed start point;
    /// position correlations are cleared. Ignored while aligning or for non-finite input.
    pub fn set_position(
        &mut self,
        position_ned_m: [f64; 3],
        sigma_m: [f64; 3],
    ) -> Result<(), InputError> {
        if !all_finite(&position_ned_m) || !all_finite(&sigma_m) {
            return Err(InputError::NonFinite {
                field: "position_ned_m",
            });
        }
        let config = self.config.initial;
        match &mut self.phase {
            Phase::Running(core) => {
                core.x.p = Vector3::from(position_ned_m);
                let r = Matrix3::from_diagonal(&Vector3::from(sigma_m).map(|s| s * s));
                reset_block(&mut core.p, POS, &r);
            }
            Phase::Aligning(_) => {
                // Remembered through the configuration used when the alignment completes.
                self.config.initial = crate::config::InitialUncertainty {
                    position_ned_m,
                    position_sigma_m: sigma_m.map(|s| s.abs().max(1e-6)),
                    ..config
                };
            }
        }
        Ok(())
    }

    // ----------------------------------------------------------------------------------------
    // IMU: alignment, prediction, and the attitude aids on every sample.
    // ----------------------------------------------------------------------------------------

    /// Feeds one IMU sample: during alignment it is averaged; afterwards the state is predicted
    /// to its stamp (Fig. 4.4 time update) and corrected by the attitude aids (zero rate,
    /// gravity, magnetometer heading).
    pub fn process_imu(&mut self, sample: &ImuSample) -> Result<ImuStep, InputError> {
        if !all_finite(&sample.angular_rate_radps) {
            self.counters.non_finite += 1;
            return Err(InputError::NonFinite {
                field: "angular_rate_radps",
            });
        }
        if !all_finite(&sample.specific_force_mps2) {
            self.counters.non_finite += 1;
            return Err(InputError::NonFinite {
                field: "specific_force_mps2",
            });
        }
        let field = if all_finite(&sample.magnetic_field_ut) {
            Some(self.imu_rotation * Vector3::from(sample.magnetic_field_ut))
        } else {
            self.counters.non_finite_field += 1;
            None
        };
        let body = BodySample {
            stamp_ns: sample.stamp_ns,
            rate: self.imu_rotation * Vector3::from(sample.angular_rate_radps),
            force: self.imu_rotation * Vector3::from(sample.specific_force_mps2),
            field,
        };
        let dt_s = match self.last_imu_ns {
            Some(last) => {
                let dt = signed_dt_s(sample.stamp_ns, last);
                if dt <= 0.0 {
                    self.counters.non_increasing_stamp += 1;
                    return Err(InputError::NonIncreasingStamp { dt_s: dt });
                }
                Some(dt)
            }
            None => None,
        };
        self.last_imu_ns = Some(sample.stamp_ns);
        match &mut self.phase {
            Phase::Aligning(aligner) => {
                if dt_s.is_some_and(|dt| dt > self.config.imu.max_dt_s) {
                    // A gap in the window: start the average again.
                    *aligner = Aligner::new();
                    self.counters.alignment_restarts += 1;
                }
                aligner.add(body.stamp_ns, &body.rate, &body.force, body.field.as_ref());
                if aligner.elapsed_s() + 1e-9 < self.config.alignment.duration_s {
                    return Ok(ImuStep::Aligning);
                }
                let Some(result) = aligner.result(self.declination_rad) else {
                    return Ok(ImuStep::Aligning);
                };
                let elapsed = aligner.elapsed_s();
                let a = &self.config.alignment;
                let still = result.gyro_std_radps.max() <= a.max_rate_std_dps * DEG
                    && result.specific_force_norm_std_mps2 <= a.max_specific_force_std_mps2;
                if !still {
                    *aligner = Aligner::new();
                    aligner.add(body.stamp_ns, &body.rate, &body.force, body.field.as_ref());
                    self.counters.alignment_restarts += 1;
                    return Ok(ImuStep::Aligning);
                }
                let core = self.start_from_alignment(&result, elapsed, &body);
                self.phase = Phase::Running(core);
                self.counters.samples += 1;
                Ok(ImuStep::Aligned)
            }
            Phase::Running(_) => {
                let dt = dt_s.unwrap_or(0.0);
                let step = self.step(&body, dt);
                self.counters.samples += 1;
                Ok(step)
            }
        }
    }

    /// The filter state at the end of alignment, Fig. 4.7: Euler angles from Eq. 25 and 33 →
    /// quaternion (Eq. 21); gyro bias = mean gyro; the covariance from the config, with the tilt
    /// error that the unknown accelerometer bias causes correlated with that bias.
    fn start_from_alignment(
        &self,
        result: &AlignmentResult,
        elapsed_s: f64,
        last: &BodySample,
    ) -> Core {
        let c = &self.config.initial;
        let e = result.euler_rad;
        let q = quaternion_from_euler(e.x, e.y, e.z);
        let x = Nominal {
            p: Vector3::from(c.position_ned_m),
            v: Vector3::zeros(),
            q,
            bg: result.gyro_bias_radps,
            ba: Vector3::zeros(),
            gps_bias: Vector3::zeros(),
        };
        let n = f64::from(result.samples.max(1));
        let nominal_dt = if result.samples > 1 {
            elapsed_s / (n - 1.0)
        } else {
            0.01
        };
        let gyro_sample_var =
            self.config.process_noise.gyro_noise_dps_per_sqrt_hz.powi(2) * DEG * DEG / nominal_dt;
        let mut p = MatN::zeros();
        for i in 0..3 {
            p[(POS + i, POS + i)] = c.position_sigma_m[i].powi(2);
            p[(VEL + i, VEL + i)] = c.velocity_sigma_mps.powi(2);
            p[(BG + i, BG + i)] = gyro_sample_var / n + (c.gyro_bias_sigma_dps * DEG).powi(2);
        }
        // Tilt error caused by the accelerometer bias: [g×] δθ = Ĉ b_a (docs/navigation.md).
        let g = self.config.gravity_mps2;
        let rot = *q.to_rotation_matrix().matrix();
        let j = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0) * rot / g;
        let pba = Matrix3::identity() * c.accel_bias_sigma_mps2.powi(2);
        let tilt = (c.tilt_sigma_deg * DEG).powi(2);
        let heading = if result.heading_from_magnetometer {
            (c.heading_sigma_deg * DEG).powi(2)
        } else {
            core::f64::consts::PI.powi(2)
        };
        // The tilt changing while the average was taken (the hull rocking as the mass shifter
        // drives to its stop at power-up): the mean is then not the attitude at the window's
        // end. The force's spread beyond the accelerometer's noise measures it, per body axis
        // (x: pitch, y: roll), and the tilt starts that uncertain instead of overconfident;
        // the gyro mean, taken as the bias, then also holds up to that rotation over the window.
        let accel_sample_var = self
            .config
            .process_noise
            .accel_noise_mps2_per_sqrt_hz
            .powi(2)
            / nominal_dt;
        let spread = result
            .specific_force_std_mps2
            .map(|s| (s * s - accel_sample_var).max(0.0) / (g * g));
        let rocking_body = Matrix3::from_diagonal(&Vector3::new(spread.y, spread.x, 0.0));
        let duration_s = elapsed_s.max(nominal_dt);
        for (i, v) in [spread.y, spread.x].into_iter().enumerate() {
            p[(BG + i, BG + i)] += v / (duration_s * duration_s);
        }
        let ptheta = j * pba * j.transpose()
            + Matrix3::from_diagonal(&Vector3::new(tilt, tilt, heading))
            + rot * rocking_body * rot.transpose();
        p.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&ptheta);
        p.fixed_view_mut::<3, 3>(BA, BA).copy_from(&pba);
        let cross = j * pba;
        p.fixed_view_mut::<3, 3>(ATT, BA).copy_from(&cross);
        p.fixed_view_mut::<3, 3>(BA, ATT)
            .copy_from(&cross.transpose());
        gps_bias_prior(&mut p, &self.config);
        let mut window = Window::new();
        window.push(RestSample {
            rate: last.rate,
            force: last.force,
            increment: Vector3::zeros(),
        });
        Core {
            x,
            p,
            time_ns: last.stamp_ns,
            last: Some(*last),
            nominal_dt_s: nominal_dt,
            window,
            gravity_window: VectorRing::new(),
            history: History::new(),
            stationary: false,
            held_run: 0,
            velocity_stale: false,
            field_ref_ned_ut: result.heading_from_magnetometer.then(|| {
                reference_field(&(q * result.mean_magnetic_field_ut), self.declination_rad)
            }),
        }
    }

    /// One navigation step on a new sample `dt` seconds after the previous one.
    fn step(&mut self, cur: &BodySample, dt: f64) -> ImuStep {
        let config = self.config;
        let velocity_aided = self.velocity_aided(cur.stamp_ns);
        let zero_rate_enabled = self.status[Aid::ZeroRate.index()].enabled;
        let Phase::Running(core) = &mut self.phase else {
            return ImuStep::Aligning;
        };
        let prev = core.last.unwrap_or(*cur);
        let before = (core.x.v, core.x.p, core.x.q);
        let result = if dt > config.imu.max_dt_s || dt <= 0.0 {
            if dt > 0.0 {
                coast(core, &config, dt);
            }
            core.window.clear();
            core.gravity_window.clear();
            core.stationary = false;
            core.held_run = 0;
            self.counters.gaps += u64::from(dt > 0.0);
            ImuStep::Gap
        } else {
            core.nominal_dt_s = if core.nominal_dt_s > 0.0 {
                0.99 * core.nominal_dt_s + 0.01 * dt
            } else {
                dt
            };
            let increment = (0.5 * (prev.rate + cur.rate) - core.x.bg) * dt;
            core.window.push(RestSample {
                rate: cur.rate,
                force: cur.force,
                increment,
            });
            if attitude_lost(core, &config) {
                // The attitude is tens of degrees out (after a long gap): integrating the
                // specific force in it would run the velocity away. The gyro still turns the
                // attitude; position and velocity coast, with the gap's noise, until the
                // gravity aid re-levels and the magnetometer finds the heading.
                let q = core.x.q * exp_rotation(&increment);
                core.x.q = UnitQuaternion::new_normalize(*q.quaternion());
                coast(core, &config, dt);
                // Nothing may move the attitude through an old correlation either.
                decouple_attitude(&mut core.p);
                core.stationary = false;
                core.held_run = 0;
                core.velocity_stale = true;
            } else {
                let was_stationary = core.stationary;
                core.stationary =
                    zero_rate_enabled && detect_rest(core, &config, cur, velocity_aided);
                if was_stationary && !core.stationary {
                    catch_up(core, &config);
                }
                predict(
                    core,
                    &config,
                    &self.gravity_ned,
                    &prev,
                    cur,
                    dt,
                    core.stationary,
                );
                if core.stationary {
                    core.held_run += 1;
                } else {
                    core.held_run = 0;
                }
            }
            ImuStep::Integrated
        };
        core.time_ns = cur.stamp_ns;
        core.last = Some(*cur);
        core.history.push(
            cur.stamp_ns,
            core.x.v - before.0,
            core.x.p - before.1,
            before.2.inverse() * core.x.q,
            cur.rate,
        );
        if repair(&mut core.p) {
            self.counters.covariance_repairs += 1;
        }
        self.zero_rate_update(cur);
        self.gravity_update(cur, velocity_aided);
        self.heading_update(cur);
        result
    }

    // ----------------------------------------------------------------------------------------
    // The gated update every aid shares (the aids themselves: attitude.rs, gps.rs, dvl.rs,
    // depth.rs).
    // ----------------------------------------------------------------------------------------

    /// Common checks before an aid's gate: enabled, aligned, stamp within the window.
    fn precheck(&mut self, aid: Aid, stamp_ns: u64, max_age_s: f64) -> Option<UpdateOutcome> {
        let status = &mut self.status[aid.index()];
        if !status.enabled {
            status.skipped += 1;
            return Some(UpdateOutcome::Disabled);
        }
        let Phase::Running(core) = &self.phase else {
            status.skipped += 1;
            return Some(UpdateOutcome::Skipped);
        };
        let age = signed_dt_s(core.time_ns, stamp_ns);
        let error = if age > max_age_s {
            Some(InputError::Stale {
                age_s: age,
                limit_s: max_age_s,
            })
        } else if -age > self.config.imu.max_dt_s {
            Some(InputError::Future {
                ahead_s: -age,
                limit_s: self.config.imu.max_dt_s,
            })
        } else {
            None
        };
        error.map(|e| {
            status.invalid_inputs += 1;
            UpdateOutcome::Invalid(e)
        })
    }

    fn invalid(&mut self, aid: Aid, field: &'static str) -> UpdateOutcome {
        self.status[aid.index()].invalid_inputs += 1;
        UpdateOutcome::Invalid(InputError::NonFinite { field })
    }

    fn skip(&mut self, aid: Aid) -> UpdateOutcome {
        self.status[aid.index()].skipped += 1;
        UpdateOutcome::Skipped
    }

    /// The measurement update of Fig. 4.4 behind a chi-square gate, with the aid's counters.
    /// Returns `Reset` when this rejection completes the configured run: the caller then resets
    /// the state to the measurement.
    #[allow(clippy::too_many_arguments)]
    fn gated<const M: usize>(
        &mut self,
        aid: Aid,
        stamp_ns: u64,
        y: SVector<f64, M>,
        h: SMatrix<f64, M, N>,
        r: SMatrix<f64, M, M>,
        gate: f64,
        reset_after: u32,
    ) -> UpdateOutcome {
        let Phase::Running(core) = &mut self.phase else {
            return UpdateOutcome::Skipped;
        };
        let mut innovation = Innovation {
            stamp_ns,
            gate,
            ..Innovation::default()
        };
        for (dst, src) in innovation.residual.iter_mut().zip(y.iter()) {
            *dst = *src;
        }
        let result = kalman_update(core, &y, &h, &r, gate, &mut innovation.nis);
        let status = &mut self.status[aid.index()];
        match result {
            Gate::Accepted => {
                innovation.accepted = true;
                status.last = innovation;
                status.accepted += 1;
                status.consecutive_rejections = 0;
                self.last_accepted_ns[aid.index()] = Some(stamp_ns);
                if matches!(aid, Aid::Dvl | Aid::GpsVelocity) {
                    core.velocity_stale = false;
                }
                if repair(&mut core.p) {
                    self.counters.covariance_repairs += 1;
                }
                UpdateOutcome::Accepted
            }
            Gate::Rejected => self.count_rejection(aid, innovation, reset_after),
            Gate::Failed => {
                status.last = innovation;
                status.invalid_inputs += 1;
                UpdateOutcome::Invalid(InputError::NonFinite {
                    field: "innovation",
                })
            }
        }
    }

    /// Counts a rejection decided outside the Kalman gate (the gravity window gate); returns
    /// `Reset` when it completes the run.
    fn reject<const M: usize>(
        &mut self,
        aid: Aid,
        stamp_ns: u64,
        y: &SVector<f64, M>,
        reset_after: u32,
    ) -> UpdateOutcome {
        let mut innovation = Innovation {
            stamp_ns,
            nis: f64::NAN,
            gate: f64::NAN,
            ..Innovation::default()
        };
        for (dst, src) in innovation.residual.iter_mut().zip(y.iter()) {
            *dst = *src;
        }
        self.count_rejection(aid, innovation, reset_after)
    }

    /// Counts one rejection of `aid`; the `reset_after`-th in a row is a reset instead
    /// (counted, and taken as the aid's last update).
    fn count_rejection(
        &mut self,
        aid: Aid,
        innovation: Innovation,
        reset_after: u32,
    ) -> UpdateOutcome {
        let status = &mut self.status[aid.index()];
        status.last = innovation;
        status.rejected += 1;
        status.consecutive_rejections += 1;
        if status.consecutive_rejections >= reset_after {
            self.count_reset(aid, innovation.stamp_ns);
            UpdateOutcome::Reset
        } else {
            UpdateOutcome::Rejected
        }
    }

    /// Counts a reset of `aid` at `stamp_ns`: its rejection run ends and it counts as updated.
    fn count_reset(&mut self, aid: Aid, stamp_ns: u64) {
        let status = &mut self.status[aid.index()];
        status.consecutive_rejections = 0;
        status.resets += 1;
        self.last_accepted_ns[aid.index()] = Some(stamp_ns);
    }

    fn gyro_sample_variance(&self, core: &Core) -> f64 {
        let dt = if core.nominal_dt_s > 0.0 {
            core.nominal_dt_s
        } else {
            0.01
        };
        (self.config.process_noise.gyro_noise_dps_per_sqrt_hz * DEG).powi(2) / dt
    }

    fn aid_valid(&self, aid: Aid, now_ns: u64) -> bool {
        let status = &self.status[aid.index()];
        let timeout = self.timeout_s(aid);
        status.enabled
            && self.last_accepted_ns[aid.index()].is_some_and(|t| signed_dt_s(now_ns, t) <= timeout)
    }

    fn timeout_s(&self, aid: Aid) -> f64 {
        let c = &self.config;
        match aid {
            Aid::GpsPosition => c.gps_position.timeout_s,
            Aid::GpsVelocity => c.gps_velocity.timeout_s,
            Aid::Dvl => c.dvl.timeout_s,
            Aid::Depth => c.depth.timeout_s,
            Aid::Heading => c.heading.timeout_s,
            Aid::Gravity => c.gravity.timeout_s,
            Aid::ZeroRate => c.zero_rate.timeout_s,
        }
    }

    /// A velocity aid (GPS velocity or DVL) is valid.
    fn velocity_aided(&self, now_ns: u64) -> bool {
        self.aid_valid(Aid::GpsVelocity, now_ns) || self.aid_valid(Aid::Dvl, now_ns)
    }

    // ----------------------------------------------------------------------------------------
    // Output.
    // ----------------------------------------------------------------------------------------

    /// The solution at the newest IMU sample.
    pub fn output(&self) -> NavOutput {
        match &self.phase {
            Phase::Aligning(aligner) => self.aligning_output(aligner),
            Phase::Running(core) => self.running_output(core, core.time_ns, false),
        }
    }

    /// The solution extrapolated to `stamp_ns` without a new IMU sample (the IMU is late): the
    /// last rate and specific force are held for at most `imu.max_dt_s`, then attitude and
    /// velocity are held; the covariance grows by the gap noise. Flagged `propagated`; `Invalid`
    /// once `stamp_ns` is more than `imu.timeout_s` past the newest IMU sample. The filter itself
    /// is not changed. A stamp at or before the newest sample returns [`Self::output`].
    pub fn propagate_to(&self, stamp_ns: u64) -> NavOutput {
        let Phase::Running(core) = &self.phase else {
            let mut out = self.output();
            if let Some(last) = self.last_imu_ns
                && signed_dt_s(stamp_ns, last) > self.config.imu.timeout_s
            {
                out.mode = Mode::Invalid;
            }
            return out;
        };
        let dt = signed_dt_s(stamp_ns, core.time_ns);
        if dt <= 0.0 {
            return self.output();
        }
        let mut ahead = *core;
        let held = dt.min(self.config.imu.max_dt_s);
        if let Some(last) = core.last {
            predict(
                &mut ahead,
                &self.config,
                &self.gravity_ned,
                &last,
                &last,
                held,
                core.stationary,
            );
        }
        if dt > held {
            coast(&mut ahead, &self.config, dt - held);
        }
        repair(&mut ahead.p);
        let mut out = self.running_output(&ahead, stamp_ns, true);
        out.imu_stamp_ns = core.time_ns;
        if dt > self.config.imu.timeout_s {
            out.mode = Mode::Invalid;
        }
        out
    }

    fn base_output(&self, now_ns: u64) -> NavOutput {
        let mut aids = self.status;
        for aid in Aid::ALL {
            let s = &mut aids[aid.index()];
            s.valid = self.aid_valid(aid, now_ns);
            s.since_update_s = self.last_accepted_ns[aid.index()]
                .map_or(f64::INFINITY, |t| signed_dt_s(now_ns, t).max(0.0));
        }
        NavOutput {
            stamp_ns: now_ns,
            imu_stamp_ns: self.last_imu_ns.unwrap_or(0),
            propagated: false,
            mode: Mode::Aligning,
            alignment_progress: 0.0,
            position_ned_m: [0.0; 3],
            velocity_ned_mps: [0.0; 3],
            velocity_body_mps: [0.0; 3],
            attitude_wxyz: [1.0, 0.0, 0.0, 0.0],
            euler_rad: [0.0; 3],
            body_rate_radps: [0.0; 3],
            gyro_bias_radps: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
            altitude_m: self
                .altitude
                .filter(|(_, t)| signed_dt_s(now_ns, *t) <= self.config.dvl.timeout_s)
                .map(|(a, _)| a),
            covariance_diag: [0.0; 15],
            aids,
            stationary: false,
            imu: self.counters,
        }
    }

    fn aligning_output(&self, aligner: &Aligner) -> NavOutput {
        let now = self.last_imu_ns.unwrap_or(0);
        let mut out = self.base_output(now);
        out.alignment_progress =
            (aligner.elapsed_s() / self.config.alignment.duration_s).clamp(0.0, 1.0);
        if let Some(result) = aligner.result(self.declination_rad) {
            let e = result.euler_rad;
            let q = quaternion_from_euler(e.x, e.y, e.z);
            out.attitude_wxyz = [q.w, q.i, q.j, q.k];
            out.euler_rad = [e.x, e.y, e.z];
            out.gyro_bias_radps = result.gyro_bias_radps.into();
        }
        out.position_ned_m = self.config.initial.position_ned_m;
        // The uncertainty the filter will start from (finite, so that no consumer sees inf).
        let c = &self.config.initial;
        let tilt = (c.tilt_sigma_deg * DEG).powi(2);
        let gyro = (c.gyro_bias_sigma_dps * DEG).powi(2);
        let accel = c.accel_bias_sigma_mps2.powi(2);
        let vel = c.velocity_sigma_mps.powi(2);
        let [pn, pe, pd] = c.position_sigma_m.map(|s| s * s);
        let heading = (c.heading_sigma_deg * DEG).powi(2);
        out.covariance_diag = [
            pn, pe, pd, vel, vel, vel, tilt, tilt, heading, gyro, gyro, gyro, accel, accel, accel,
        ];
        out
    }

    fn running_output(&self, core: &Core, now_ns: u64, propagated: bool) -> NavOutput {
        let mut out = self.base_output(now_ns);
        let x = &core.x;
        let rot = x.q.to_rotation_matrix();
        let e = crate::math::euler_from_quaternion(&x.q);
        let rate = core.last.map_or(Vector3::zeros(), |s| s.rate) - x.bg;
        out.propagated = propagated;
        out.alignment_progress = 1.0;
        out.position_ned_m = x.p.into();
        out.velocity_ned_mps = x.v.into();
        out.velocity_body_mps = (rot.inverse() * x.v).into();
        out.attitude_wxyz = [x.q.w, x.q.i, x.q.j, x.q.k];
        out.euler_rad = e.into();
        out.body_rate_radps = rate.into();
        out.gyro_bias_radps = x.bg.into();
        out.accel_bias_mps2 = x.ba.into();
        for i in 0..NAV_STATES {
            out.covariance_diag[i] = core.p[(i, i)];
        }
        out.stationary = core.stationary;
        let attitude_sigma = (ATT..ATT + 3)
            .map(|i| core.p[(i, i)])
            .fold(0.0, f64::max)
            .sqrt();
        let horizontal = [Aid::GpsPosition, Aid::GpsVelocity, Aid::Dvl]
            .iter()
            .any(|a| out.aids[a.index()].valid);
        // After a lost attitude the coasted velocity is not vouched for while a DVL velocity
        // waiting to be fused will give it (a few tenths of a second); with none coming, the
        // state dead-reckons on it with its σ.
        let velocity_pending = core.velocity_stale
            && self.dvl_body_velocity.is_some_and(|(_, stamp)| {
                signed_dt_s(now_ns, stamp).abs() <= self.config.dvl.timeout_s
            });
        out.mode = if !x.is_finite()
            || !all_finite(&out.covariance_diag)
            || attitude_sigma > self.config.invalid_attitude_sigma_deg * DEG
            || velocity_pending
        {
            Mode::Invalid
        } else if horizontal {
            Mode::Navigating
        } else {
            Mode::DeadReckoning
        };
        out
    }
}

/// The reference field from a field seen in NED: its horizontal magnitude turned to the
/// declination, its vertical part kept.
fn reference_field(field_ned: &Vector3<f64>, declination_rad: f64) -> Vector3<f64> {
    let horizontal = field_ned.x.hypot(field_ned.y);
    Vector3::new(
        horizontal * declination_rad.cos(),
        horizontal * declination_rad.sin(),
        field_ned.z,
    )
}

/// `a − b` in seconds, signed.
fn signed_dt_s(a_ns: u64, b_ns: u64) -> f64 {
    (i128::from(a_ns) - i128::from(b_ns)) as f64 * 1e-9
}

/// Rest detection for the zero-rate update (docs/navigation.md, "Zero-rate update").
fn detect_rest(core: &Core, config: &Config, cur: &BodySample, velocity_aided: bool) -> bool {
    let c = &config.zero_rate;
    let dt = core.nominal_dt_s.max(1e-4);
    let n = ((c.window_s / dt).round() as usize).clamp(4, CAPACITY);
    if core.window.len() < n {
        return false;
    }
    let gyro_var = (config.process_noise.gyro_noise_dps_per_sqrt_hz * DEG).powi(2) / dt;
    let accel_var = config.process_noise.accel_noise_mps2_per_sqrt_hz.powi(2) / dt;
    let stats = core.window.stats(n, &core.x.bg);
    let sigma = gyro_var.sqrt();
    let mean_limit = c.mean_sigmas * sigma / (n as f64).sqrt();
    let n_short = ((c.short_window_s / dt).round() as usize).clamp(1, n);
    let short = core.window.stats(n_short, &core.x.bg);
    let short_limit = c.short_mean_sigmas * sigma / (n_short as f64).sqrt();
    let newest = cur.rate - core.x.bg;
    stats.rate_energy / (3.0 * gyro_var) < c.energy_threshold
        && stats.rate_mean.amax() < mean_limit
        && short.rate_mean.amax() < short_limit
        && newest.amax() < c.sample_sigmas * sigma
        && stats.force_energy / (3.0 * accel_var) < c.accel_energy_threshold
        && (!velocity_aided || core.x.v.norm() < c.max_speed_mps)
}

/// On leaving a hold: apply the rotation of the newest held samples that the detector had not
/// yet recognised as motion, in order, and the gyro noise they would have added.
fn catch_up(core: &mut Core, config: &Config) {
    let dt = core.nominal_dt_s.max(1e-4);
    let k = ((config.zero_rate.catch_up_s / dt).round() as usize)
        .min(core.held_run)
        .min(core.window.len().saturating_sub(1));
    // The newest entry is the current sample, integrated by the normal step that follows.
    let mut q = core.x.q;
    for i in (1..=k).rev() {
        q *= exp_rotation(&core.window.increment(i));
    }
    core.x.q = UnitQuaternion::new_normalize(*q.quaternion());
    let pn = &config.process_noise;
    let added = ((pn.gyro_noise_dps_per_sqrt_hz * DEG).powi(2)
        - (config.zero_rate.residual_rate_dps_per_sqrt_hz * DEG).powi(2))
    .max(0.0)
        * dt
        * k as f64;
    for i in ATT..ATT + 3 {
        core.p[(i, i)] += added;
    }
    core.held_run = 0;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_transition_propagates_the_covariance_as_the_dense_product_does() {
        // A symmetric positive definite P with every entry non-zero, and a Φ with the
        // strapdown model's blocks (arbitrary values, GPS decay below one) and one below the
        // diagonal, so that neither pass may read what it has already updated.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut draw = move || rng.random_range(-0.5..0.5);
        let g = MatN::from_fn(|_, _| draw());
        let p = g * g.transpose() + MatN::identity();
        let block = |draw: &mut dyn FnMut() -> f64| Matrix3::from_fn(|_, _| draw());
        let mut phi = Transition::identity();
        for (row, col) in [
            (POS, VEL),
            (POS, ATT),
            (POS, BA),
            (POS, BG),
            (VEL, ATT),
            (VEL, BA),
            (VEL, BG),
            (ATT, BG),
            (ATT, POS),
        ] {
            phi.set(row, col, block(&mut draw));
        }
        phi.set(GPS_BIAS, GPS_BIAS, Matrix3::identity() * 0.97);
        let dense = phi.dense();
        assert_eq!(dense[(GPS_BIAS, GPS_BIAS)], 0.97);
        assert_eq!(dense[(BA, BA)], 1.0);
        assert_eq!(dense[(VEL, POS)], 0.0);
        let expected = dense * p * dense.transpose();
        let got = phi.propagate(&p);
        let worst = (got - expected).abs().max();
        assert!(
            worst <= 1e-12 * expected.abs().max(),
            "largest difference {worst:e} of {:e}",
            expected.abs().max()
        );
        // The identity leaves P as it is.
        assert_eq!(Transition::identity().propagate(&p), p);
    }
    use crate::alignment::heading_from_magnetic_field;

    /// The heading measurement's Jacobian against a numerical derivative of the innovation.
    #[test]
    fn heading_jacobian_matches_finite_differences() {
        let dec = -8.05 * DEG;
        let field_n = Vector3::new(30.4, -4.3, 39.6);
        let truth = quaternion_from_euler(12.0 * DEG, -7.0 * DEG, 100.0 * DEG);
        let m_b = truth.inverse() * field_n;
        let innovation = |q: &UnitQuaternion<f64>| {
            let mn = q * m_b;
            wrap_pi(dec - mn.y.atan2(mn.x))
        };
        let mn = truth * m_b;
        let horizontal = mn.x.hypot(mn.y);
        let alpha = mn.y.atan2(mn.x);
        let tan_incl = mn.z / horizontal;
        let h = Vector3::new(-tan_incl * alpha.cos(), -tan_incl * alpha.sin(), 1.0);
        let eps = 1e-6;
        for axis in 0..3 {
            let mut d = Vector3::zeros();
            d[axis] = eps;
            // Estimate = Exp(−δθ) truth, so that truth = Exp(δθ) estimate.
            let est_plus = exp_rotation(&-d) * truth;
            let est_minus = exp_rotation(&d) * truth;
            let numeric = (innovation(&est_plus) - innovation(&est_minus)) / (2.0 * eps);
            assert!(
                (numeric - h[axis]).abs() < 1e-6,
                "axis {axis}: {numeric} vs {}",
                h[axis]
            );
        }
        // And the innovation is Eq. 33 with the estimated tilt minus the estimated yaw.
        let est = quaternion_from_euler(13.0 * DEG, -6.0 * DEG, 97.0 * DEG);
        let e = crate::math::euler_from_quaternion(&est);
        let eq33 = heading_from_magnetic_field(&m_b, e.x, e.y, dec);
        assert!((wrap_pi(eq33 - e.z) - innovation(&est)).abs() < 1e-12);
    }

    /// The gravity and DVL Jacobians against numerical derivatives of their predictions.
    #[test]
    fn gravity_and_dvl_jacobians_match_finite_differences() {
        let g = Vector3::new(0.0, 0.0, 9.80665);
        let q = quaternion_from_euler(20.0 * DEG, 10.0 * DEG, -60.0 * DEG);
        let v = Vector3::new(1.2, -0.4, 0.3);
        let mount = mounting_rotation([3.0, -2.0, 45.0]);
        let lever = Vector3::new(0.4, -0.1, 0.2);
        let rate = Vector3::new(0.1, -0.2, 0.3);
        let grav = |q: &UnitQuaternion<f64>| -(q.inverse() * g);
        let dvl = |q: &UnitQuaternion<f64>, v: &Vector3<f64>, bg: &Vector3<f64>| {
            mount.inverse() * (q.inverse() * v + (rate - bg).cross(&lever))
        };
        let rot = *q.to_rotation_matrix().matrix();
        let h_grav = -(rot.transpose() * skew(&g));
        let mt = mount.matrix().transpose();
        let h_att = mt * rot.transpose() * skew(&v);
        let h_vel = mt * rot.transpose();
        let h_bg = mt * skew(&lever);
        let eps = 1e-6;
        for axis in 0..3 {
            let mut d = Vector3::zeros();
            d[axis] = eps;
            let (qp, qm) = (exp_rotation(&d) * q, exp_rotation(&-d) * q);
            let num = (grav(&qp) - grav(&qm)) / (2.0 * eps);
            assert!((num - h_grav.column(axis)).norm() < 1e-6);
            let z = Vector3::zeros();
            let num = (dvl(&qp, &v, &z) - dvl(&qm, &v, &z)) / (2.0 * eps);
            assert!((num - h_att.column(axis)).norm() < 1e-6);
            let num = (dvl(&q, &(v + d), &z) - dvl(&q, &(v - d), &z)) / (2.0 * eps);
            assert!((num - h_vel.column(axis)).norm() < 1e-6);
            // The state is the estimate; the true bias is b̂ + δb.
            let num = (dvl(&q, &v, &d) - dvl(&q, &v, &-d)) / (2.0 * eps);
            assert!((num - h_bg.column(axis)).norm() < 1e-6);
        }
    }
}

#[cfg(test)]
mod retune_tests {
    use super::*;

    #[test]
    fn retune_switches_aids_and_refuses_what_is_fixed_at_start() {
        let mut filter = Estimator::new(Config::default()).unwrap();
        assert!(filter.aid_enabled(Aid::Dvl));
        let mut config = *filter.config();
        config.dvl.enabled = false;
        config.depth.sigma_m = 0.2;
        filter.retune(config).unwrap();
        assert!(!filter.aid_enabled(Aid::Dvl));
        assert_eq!(filter.config().depth.sigma_m, 0.2);
        let mut turned = *filter.config();
        turned.imu.mounting_rpy_deg = [0.0, 0.0, 90.0];
        assert!(matches!(
            filter.retune(turned),
            Err(ConfigError::Fixed { .. })
        ));
        let mut bad = *filter.config();
        bad.depth.sigma_m = -1.0;
        assert!(filter.retune(bad).is_err());
        assert_eq!(filter.config().depth.sigma_m, 0.2);
    }
}
