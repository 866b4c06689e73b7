//! Estimator configuration. Every struct denies unknown fields and defaults each missing one, so
//! a TOML table needs only the figures that differ from the defaults below. Angles in config are
//! degrees (`_deg`, `_dps`), everything else SI; every default is derived from the sensor specs
//! the simulator uses (docs/navigation.md, "Noise model and tuning").
//!
//! Chi-square gates are thresholds on the normalised innovation squared `yᵀ S⁻¹ y` of one
//! measurement; each field says its degrees of freedom. Reference quantiles:
//!
//! | DOF | p = 0.99 | p = 0.999 | p = 0.9999 |
//! |---|---|---|---|
//! | 1 | 6.63 | 10.83 | 15.14 |
//! | 3 | 11.34 | 16.27 | 21.11 |

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A configuration value that cannot work.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("`{field}` must be finite and > 0 (is {value})")]
    NotPositive { field: &'static str, value: f64 },
    #[error("`{field}` must be finite and >= 0 (is {value})")]
    Negative { field: &'static str, value: f64 },
    #[error("`{field}` must be finite (is {value})")]
    NotFinite { field: &'static str, value: f64 },
    #[error("`{field}` must be at least 1")]
    ZeroCount { field: &'static str },
    #[error("`imu.timeout_s` ({timeout_s}) must not be shorter than `imu.max_dt_s` ({max_dt_s})")]
    TimeoutShorterThanStep { timeout_s: f64, max_dt_s: f64 },
    #[error("`{field}`: {why}")]
    Fixed {
        field: &'static str,
        why: &'static str,
    },
    #[error("`{field}` ({value}) {why}")]
    Invalid {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// Everything the filter is tuned with. `Config::default()` is the tuning for the simulator's
/// default sensors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Magnetic declination at the operating area (°, east positive), added to the magnetic
    /// heading (Eq. 33). Default: the simulator's default field 30.4 N, −4.3 E µT, i.e.
    /// atan2(−4.3, 30.4) = −8.05° ("about −8°").
    pub declination_deg: f64,
    /// Local gravity (m/s²), down.
    pub gravity_mps2: f64,
    pub alignment: AlignmentConfig,
    pub imu: ImuConfig,
    pub process_noise: ProcessNoise,
    pub initial: InitialUncertainty,
    pub gps_position: GpsPositionConfig,
    pub gps_velocity: GpsVelocityConfig,
    pub dvl: DvlConfig,
    pub depth: DepthConfig,
    pub heading: HeadingConfig,
    pub gravity: GravityConfig,
    pub zero_rate: ZeroRateConfig,
    /// The state is reported invalid when the attitude standard deviation (any axis) exceeds
    /// this (°), e.g. after a long IMU gap.
    pub invalid_attitude_sigma_deg: f64,
    /// The attitude is taken as lost when any axis's σ exceeds this (°), as after an IMU gap
    /// of 0.75 s or more at the gap noise: the velocity and position then coast while the gyro
    /// turns the attitude, no aid updates the attitude from one sample, and the gravity aid
    /// re-levels it once the vehicle is calm (`gravity.relevel_*`), then the magnetometer
    /// gives the heading. At least `invalid_attitude_sigma_deg`: a lost attitude is invalid.
    pub lost_attitude_sigma_deg: f64,
    /// A restarted estimator resumes from its predecessor's checkpoint when it is no older than
    /// this (s), instead of aligning again (which needs the vehicle at rest); 0: always align.
    pub resume_max_age_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            declination_deg: -8.05,
            gravity_mps2: 9.80665,
            alignment: AlignmentConfig::default(),
            imu: ImuConfig::default(),
            process_noise: ProcessNoise::default(),
            initial: InitialUncertainty::default(),
            gps_position: GpsPositionConfig::default(),
            gps_velocity: GpsVelocityConfig::default(),
            dvl: DvlConfig::default(),
            depth: DepthConfig::default(),
            heading: HeadingConfig::default(),
            gravity: GravityConfig::default(),
            zero_rate: ZeroRateConfig::default(),
            invalid_attitude_sigma_deg: 10.0,
            lost_attitude_sigma_deg: 15.0,
            resume_max_age_s: 5.0,
        }
    }
}

/// Initial alignment (section 4.1.2, first block of Fig. 4.7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlignmentConfig {
    /// Averaging window (s); the dissertation uses the first 10 s.
    pub duration_s: f64,
    /// The vehicle counts as at rest when the gyro's standard deviation over the window is at
    /// most this on every axis (°/s; the ADIS16405's white noise alone is 0.9 °/s) …
    pub max_rate_std_dps: f64,
    /// … and the specific force's magnitude varies by at most this (m/s², 1σ; noise alone
    /// ≈ 0.09). Otherwise the window restarts, and the restart is counted.
    pub max_specific_force_std_mps2: f64,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            duration_s: 10.0,
            max_rate_std_dps: 3.0,
            max_specific_force_std_mps2: 0.5,
        }
    }
}

/// The IMU and its sample timing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// Rotation IMU frame → body frame, roll/pitch/yaw (°, ZYX). The navigation point is the
    /// IMU; the DVL lever arm is measured from it.
    pub mounting_rpy_deg: [f64; 3],
    /// A step longer than this (s) is not integrated as one step but coasted (constant velocity,
    /// held attitude, covariance grown by the gap noise) and counted as a gap.
    pub max_dt_s: f64,
    /// With no IMU sample for longer than this (s), `propagate_to` reports the state invalid.
    pub timeout_s: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            mounting_rpy_deg: [0.0; 3],
            max_dt_s: 0.2,
            timeout_s: 0.25,
        }
    }
}

/// Continuous-time process noise (densities), discretised per step as `Q = N² dt`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessNoise {
    /// Gyro angle random walk (°/s/√Hz): white noise σ × √(sample period); 0.9 °/s at 100 Hz is
    /// 0.09 °/s/√Hz.
    pub gyro_noise_dps_per_sqrt_hz: f64,
    /// Accelerometer velocity random walk (m/s²/√Hz): 9 mg at 100 Hz is 0.0088.
    pub accel_noise_mps2_per_sqrt_hz: f64,
    /// Gyro bias random walk (°/s/√s); the simulator's is 0.0005.
    pub gyro_bias_walk_dps_per_sqrt_s: f64,
    /// Accelerometer bias random walk (m/s²/√s).
    pub accel_bias_walk_mps2_per_sqrt_s: f64,
    /// Over an IMU gap (no data), the unknown motion is modelled as a random angular rate of
    /// this σ (°/s) and a random acceleration of `gap_accel_sigma_mps2`: the covariance grows by
    /// `(σ T)²` over a gap of `T` seconds.
    pub gap_rate_sigma_dps: f64,
    pub gap_accel_sigma_mps2: f64,
}

impl Default for ProcessNoise {
    fn default() -> Self {
        Self {
            gyro_noise_dps_per_sqrt_hz: 0.09,
            accel_noise_mps2_per_sqrt_hz: 0.009,
            gyro_bias_walk_dps_per_sqrt_s: 0.001,
            accel_bias_walk_mps2_per_sqrt_s: 0.0002,
            gap_rate_sigma_dps: 20.0,
            gap_accel_sigma_mps2: 1.0,
        }
    }
}

/// Initial state and uncertainty when the alignment completes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialUncertainty {
    /// Initial position (m, NED from the navigation origin) and its σ per axis (m).
    pub position_ned_m: [f64; 3],
    pub position_sigma_m: [f64; 3],
    /// Velocity σ at the end of alignment (m/s); the vehicle was at rest.
    pub velocity_sigma_mps: f64,
    /// Roll/pitch σ from the averaged accelerometer noise (°). The accelerometer bias adds a
    /// tilt error that is correlated with the bias state; that part is added exactly (see
    /// docs/navigation.md).
    pub tilt_sigma_deg: f64,
    /// Heading σ after the magnetometer alignment (°); π when there was no magnetometer.
    pub heading_sigma_deg: f64,
    /// Gyro bias σ beyond the averaging error of the window (°/s).
    pub gyro_bias_sigma_dps: f64,
    /// Accelerometer bias σ (m/s²); the alignment cannot see it (it looks like tilt).
    pub accel_bias_sigma_mps2: f64,
}

impl Default for InitialUncertainty {
    fn default() -> Self {
        Self {
            position_ned_m: [0.0; 3],
            position_sigma_m: [10.0, 10.0, 10.0],
            velocity_sigma_mps: 0.1,
            tilt_sigma_deg: 0.05,
            heading_sigma_deg: 1.0,
            gyro_bias_sigma_dps: 0.02,
            accel_bias_sigma_mps2: 0.02,
        }
    }
}

/// GPS position, NED relative to the navigation origin; 3 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsPositionConfig {
    pub enabled: bool,
    /// White measurement σ north, east, down (m): the receiver's fix-to-fix noise
    /// (0.6/0.6/1.5 m for the simulator's AsteRx1).
    pub sigma_m: [f64; 3],
    /// The receiver's slowly varying error (multipath, atmosphere, orbits), north, east, down:
    /// its steady-state σ (m) and correlation time (s), a first-order Gauss-Markov process the
    /// filter carries as three states. It is what averaging fixes cannot remove; without it the
    /// filter would average it like white noise and claim centimetres. σ 0 leaves it out.
    pub slow_error_sigma_m: [f64; 3],
    pub slow_error_tau_s: f64,
    /// Position of the GPS antenna in body axes relative to the IMU (m): a fix is of the
    /// antenna, `p + C l`, and its velocity `v + C (ω × l)`; the filter removes the lever arm
    /// (the GPS driver cannot: it needs the attitude).
    pub lever_arm_m: [f64; 3],
    /// Chi-square gate, 3 DOF.
    pub gate_chi2: f64,
    /// After this many consecutive rejections the position is reset to the fix.
    pub reset_after_rejections: u32,
    /// The aid is valid while its last accepted update is at most this old (s).
    pub timeout_s: f64,
    /// Fixes stamped more than this before the filter time are stale (s).
    pub max_age_s: f64,
}

impl Default for GpsPositionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_m: [0.6, 0.6, 1.5],
            slow_error_sigma_m: [0.3, 0.3, 0.0],
            slow_error_tau_s: 60.0,
            lever_arm_m: [0.0; 3],
            gate_chi2: 21.11,
            reset_after_rejections: 25,
            timeout_s: 1.0,
            max_age_s: 0.5,
        }
    }
}

/// GPS velocity over ground, NED; 3 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsVelocityConfig {
    pub enabled: bool,
    /// Measurement σ north, east, down (m/s); spec 0.007/0.007/0.02.
    pub sigma_mps: [f64; 3],
    /// Chi-square gate, 3 DOF.
    pub gate_chi2: f64,
    /// Chi-square gate for a horizontal velocity alone (2 DOF): an NMEA receiver gives no
    /// vertical velocity.
    pub gate_chi2_horizontal: f64,
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
    pub max_age_s: f64,
}

impl Default for GpsVelocityConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_mps: [0.01, 0.01, 0.03],
            gate_chi2: 21.11,
            gate_chi2_horizontal: 18.42,
            reset_after_rejections: 25,
            timeout_s: 1.0,
            max_age_s: 0.5,
        }
    }
}

/// DVL bottom-track velocity in the DVL's own frame; 3 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlConfig {
    pub enabled: bool,
    /// Rotation DVL frame → body frame, roll/pitch/yaw (°, ZYX).
    pub mounting_rpy_deg: [f64; 3],
    /// Position of the DVL in body axes relative to the IMU (m): it measures `v_b + ω × l`.
    pub lever_arm_m: [f64; 3],
    /// Measurement σ per axis = `scale_sigma` × speed + `offset_sigma_mps` (spec: 1 % + 1 mm/s).
    pub scale_sigma: f64,
    pub offset_sigma_mps: f64,
    /// Chi-square gate, 3 DOF.
    pub gate_chi2: f64,
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
    pub max_age_s: f64,
}

impl Default for DvlConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            mounting_rpy_deg: [0.0; 3],
            lever_arm_m: [0.0; 3],
            scale_sigma: 0.012,
            offset_sigma_mps: 0.0015,
            gate_chi2: 21.11,
            reset_after_rejections: 25,
            timeout_s: 1.0,
            max_age_s: 0.5,
        }
    }
}

/// Depth from the pressure sensor, down positive; 1 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthConfig {
    pub enabled: bool,
    /// Measurement σ (m); the sensor's is ≈ 0.075.
    pub sigma_m: f64,
    /// Chi-square gate, 1 DOF.
    pub gate_chi2: f64,
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
    pub max_age_s: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_m: 0.09,
            gate_chi2: 15.14,
            reset_after_rejections: 40,
            timeout_s: 0.5,
            max_age_s: 0.5,
        }
    }
}

/// Magnetometer heading (the compass), applied on every IMU sample; 1 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingConfig {
    pub enabled: bool,
    /// Field noise per axis (µT, 1σ): the heading σ is this over the horizontal field, plus
    /// `floor_sigma_deg` in quadrature.
    pub field_noise_ut: f64,
    pub floor_sigma_deg: f64,
    /// Below this horizontal field (µT) the heading is not used (skipped).
    pub min_horizontal_field_ut: f64,
    /// The field magnitude may differ from the one seen at alignment by at most this fraction;
    /// beyond, the sample is taken as magnetically disturbed and skipped.
    pub max_field_deviation: f64,
    /// Chi-square gate, 1 DOF.
    pub gate_chi2: f64,
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            field_noise_ut: 0.15,
            floor_sigma_deg: 0.0,
            min_horizontal_field_ut: 3.0,
            max_field_deviation: 0.2,
            gate_chi2: 15.14,
            reset_after_rejections: 300,
            timeout_s: 1.0,
        }
    }
}

/// Gravity as a tilt reference (the accelerometer when the vehicle is not accelerating), on
/// every IMU sample; 3 DOF. By default only while no velocity aid is valid: an INS aided in
/// velocity observes its tilt through its velocity errors, and gravity would only add the
/// vehicle's accelerations as tilt errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GravityConfig {
    pub enabled: bool,
    /// Also while GPS velocity or the DVL is valid (the centripetal term ω × v_b is then
    /// removed from the specific force first).
    pub use_when_velocity_aided: bool,
    /// Measurement σ per axis (m/s²): the accelerometer's white noise, 9 mg ≈ 0.088.
    pub sigma_mps2: f64,
    /// Used only when `| |f − b_a| − g |` is at most this (m/s²); otherwise skipped.
    pub norm_tolerance_mps2: f64,
    /// Chi-square gate on one sample, 3 DOF.
    pub gate_chi2: f64,
    /// Second gate, 3 DOF, on the mean innovation over the newest `window_s` (in NED, where it
    /// is the acceleration the INS sees): a sustained acceleration too small to fail the
    /// one-sample gate (9 mg of noise per sample) fails this one, and is not taken for tilt.
    pub window_s: f64,
    pub window_gate_chi2: f64,
    /// After this many consecutive rejections (either gate) roll and pitch are reset from the
    /// accelerometer (Eq. 25): a long run (10 s at 100 Hz) so that manoeuvres do not trigger it.
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
    /// While the tilt is lost (its σ above `lost_attitude_sigma_deg`, as after a long IMU gap)
    /// no update is made from one sample: roll and pitch are re-levelled from the mean
    /// specific force of a full window (`window_s`), each sample turned into the newest one's
    /// axes and the centripetal term ω × v removed with the DVL's velocity, once the mean
    /// angular rate in the window is at most this (°/s) and the mean force within
    /// `norm_tolerance_mps2` of g.
    pub relevel_max_rate_dps: f64,
    /// The window also counts as calm at a higher rate while the DVL's velocity is fresh and
    /// the centripetal term `ω̄ × v` it gives is at most this (m/s²; 0.1 is 0.6° of tilt were
    /// it all left in): a hull drifting round slowly at the surface is re-levelled from its
    /// first window instead of waiting for the turn to stop.
    pub relevel_max_centripetal_mps2: f64,
    /// The tilt σ after a re-levelling (°): what the vehicle's unseen acceleration in the window
    /// (a slowing surge, a pitching hull: 0.5 m/s² is 3°) can leave; the DVL's velocity then
    /// refines it.
    pub relevel_sigma_deg: f64,
    /// The centripetal term ω × v_b is removed with the filter's own velocity while no
    /// velocity aid is valid too, as long as the velocity σ (any axis) is at most this (m/s).
    pub centripetal_max_velocity_sigma_mps: f64,
}

impl Default for GravityConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            use_when_velocity_aided: false,
            sigma_mps2: 0.09,
            norm_tolerance_mps2: 0.4,
            gate_chi2: 16.27,
            window_s: 0.5,
            window_gate_chi2: 16.27,
            reset_after_rejections: 1000,
            timeout_s: 1.0,
            relevel_max_rate_dps: 5.0,
            relevel_max_centripetal_mps2: 0.1,
            relevel_sigma_deg: 3.0,
            centripetal_max_velocity_sigma_mps: 0.5,
        }
    }
}

/// Zero-angular-rate update ("ZARU"): when the gyro shows only its noise over a window (and the
/// vehicle is not moving, where a velocity aid can tell), the attitude is held instead of
/// integrating gyro noise, and the gyro bias is measured directly; 3 DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZeroRateConfig {
    pub enabled: bool,
    /// Detection window (s), at most 128 samples.
    pub window_s: f64,
    /// Mean over the window of `|ω − b|² / (3 σ²)` (σ: the gyro's per-sample noise) must stay
    /// below this (1 for noise alone; its spread over 100 samples is ±0.08).
    pub energy_threshold: f64,
    /// Each axis' mean over the window must be within this many σ/√N of zero, and its mean
    /// over the newest `short_window_s` within `short_mean_sigmas` σ/√N (the short window
    /// notices the onset of motion sooner; its threshold is higher because the catch-up applies
    /// exactly the samples that tripped it, so a false alarm must be rare) …
    pub mean_sigmas: f64,
    pub short_window_s: f64,
    pub short_mean_sigmas: f64,
    /// … and the newest sample within this many σ.
    pub sample_sigmas: f64,
    /// Mean of `|f − mean f|² / (3 σ_a²)` over the window must stay below this.
    pub accel_energy_threshold: f64,
    /// When a velocity aid is valid, the estimated speed must be below this (m/s).
    pub max_speed_mps: f64,
    /// Attitude process noise while held (°/s/√Hz): what an undetected slow rotation could add.
    pub residual_rate_dps_per_sqrt_hz: f64,
    /// On leaving the hold, the rotation of the last this-many seconds of gyro data is applied,
    /// so the onset of motion the window had not yet seen is not lost.
    pub catch_up_s: f64,
    /// Chi-square gate on `ω − b`, 3 DOF.
    pub gate_chi2: f64,
    pub reset_after_rejections: u32,
    pub timeout_s: f64,
}

impl Default for ZeroRateConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            window_s: 1.0,
            energy_threshold: 1.4,
            mean_sigmas: 4.5,
            short_window_s: 0.1,
            short_mean_sigmas: 5.0,
            sample_sigmas: 5.0,
            accel_energy_threshold: 3.0,
            max_speed_mps: 0.1,
            residual_rate_dps_per_sqrt_hz: 0.01,
            catch_up_s: 0.12,
            gate_chi2: 21.11,
            reset_after_rejections: 100,
            timeout_s: 1.0,
        }
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::NotPositive { field, value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Negative { field, value })
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::NotFinite { field, value })
    }
}

fn count(field: &'static str, value: u32) -> Result<(), ConfigError> {
    if value >= 1 {
        Ok(())
    } else {
        Err(ConfigError::ZeroCount { field })
    }
}

/// Checks the gate, the reset run and the time-out of one aid's table.
macro_rules! aid_common {
    ($table:literal, $aid:expr) => {{
        positive(concat!($table, ".gate_chi2"), $aid.gate_chi2)?;
        count(
            concat!($table, ".reset_after_rejections"),
            $aid.reset_after_rejections,
        )?;
        positive(concat!($table, ".timeout_s"), $aid.timeout_s)?;
    }};
}

impl ConfigError {
    /// The dotted field it is about.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NotPositive { field, .. }
            | Self::Negative { field, .. }
            | Self::NotFinite { field, .. }
            | Self::ZeroCount { field }
            | Self::Fixed { field, .. }
            | Self::Invalid { field, .. } => field,
            Self::TimeoutShorterThanStep { .. } => "imu.timeout_s",
        }
    }
}

impl Config {
    /// Reads and checks a config file's text; an error names the field, and its line where
    /// the file sets it.
    pub fn parse(text: &str) -> Result<Self, String> {
        let config: Self = auv_runtime::config::parse_toml(text).map_err(|e| e.to_string())?;
        config.validate().map_err(|e| {
            match auv_runtime::config::line_of_field(text, e.field()) {
                Some(line) => format!("line {line}: {e}"),
                None => e.to_string(),
            }
        })?;
        Ok(config)
    }

    /// Checks every figure; `Estimator::new` calls it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        finite("declination_deg", self.declination_deg)?;
        positive("gravity_mps2", self.gravity_mps2)?;
        positive(
            "invalid_attitude_sigma_deg",
            self.invalid_attitude_sigma_deg,
        )?;
        positive("lost_attitude_sigma_deg", self.lost_attitude_sigma_deg)?;
        if self.lost_attitude_sigma_deg < self.invalid_attitude_sigma_deg {
            return Err(ConfigError::Invalid {
                field: "lost_attitude_sigma_deg",
                value: self.lost_attitude_sigma_deg,
                why: "must be at least invalid_attitude_sigma_deg",
            });
        }
        non_negative("resume_max_age_s", self.resume_max_age_s)?;
        let a = &self.alignment;
        positive("alignment.duration_s", a.duration_s)?;
        positive("alignment.max_rate_std_dps", a.max_rate_std_dps)?;
        positive(
            "alignment.max_specific_force_std_mps2",
            a.max_specific_force_std_mps2,
        )?;
        let i = &self.imu;
        for v in i.mounting_rpy_deg {
            finite("imu.mounting_rpy_deg", v)?;
        }
        positive("imu.max_dt_s", i.max_dt_s)?;
        positive("imu.timeout_s", i.timeout_s)?;
        if i.timeout_s < i.max_dt_s {
            return Err(ConfigError::TimeoutShorterThanStep {
                timeout_s: i.timeout_s,
                max_dt_s: i.max_dt_s,
            });
        }
        let p = &self.process_noise;
        positive(
            "process_noise.gyro_noise_dps_per_sqrt_hz",
            p.gyro_noise_dps_per_sqrt_hz,
        )?;
        positive(
            "process_noise.accel_noise_mps2_per_sqrt_hz",
            p.accel_noise_mps2_per_sqrt_hz,
        )?;
        positive(
            "process_noise.gyro_bias_walk_dps_per_sqrt_s",
            p.gyro_bias_walk_dps_per_sqrt_s,
        )?;
        positive(
            "process_noise.accel_bias_walk_mps2_per_sqrt_s",
            p.accel_bias_walk_mps2_per_sqrt_s,
        )?;
        positive("process_noise.gap_rate_sigma_dps", p.gap_rate_sigma_dps)?;
        positive("process_noise.gap_accel_sigma_mps2", p.gap_accel_sigma_mps2)?;
        let s = &self.initial;
        for v in s.position_ned_m {
            finite("initial.position_ned_m", v)?;
        }
        for v in s.position_sigma_m {
            positive("initial.position_sigma_m", v)?;
        }
        positive("initial.velocity_sigma_mps", s.velocity_sigma_mps)?;
        positive("initial.tilt_sigma_deg", s.tilt_sigma_deg)?;
        positive("initial.heading_sigma_deg", s.heading_sigma_deg)?;
        positive("initial.gyro_bias_sigma_dps", s.gyro_bias_sigma_dps)?;
        positive("initial.accel_bias_sigma_mps2", s.accel_bias_sigma_mps2)?;
        let g = &self.gps_position;
        for v in g.sigma_m {
            positive("gps_position.sigma_m", v)?;
        }
        for v in g.slow_error_sigma_m {
            non_negative("gps_position.slow_error_sigma_m", v)?;
        }
        positive("gps_position.slow_error_tau_s", g.slow_error_tau_s)?;
        for v in g.lever_arm_m {
            finite("gps_position.lever_arm_m", v)?;
        }
        aid_common!("gps_position", g);
        positive("gps_position.max_age_s", g.max_age_s)?;
        let g = &self.gps_velocity;
        for v in g.sigma_mps {
            positive("gps_velocity.sigma_mps", v)?;
        }
        aid_common!("gps_velocity", g);
        positive("gps_velocity.gate_chi2_horizontal", g.gate_chi2_horizontal)?;
        positive("gps_velocity.max_age_s", g.max_age_s)?;
        let d = &self.dvl;
        for v in d.mounting_rpy_deg {
            finite("dvl.mounting_rpy_deg", v)?;
        }
        for v in d.lever_arm_m {
            finite("dvl.lever_arm_m", v)?;
        }
        non_negative("dvl.scale_sigma", d.scale_sigma)?;
        positive("dvl.offset_sigma_mps", d.offset_sigma_mps)?;
        aid_common!("dvl", d);
        positive("dvl.max_age_s", d.max_age_s)?;
        let d = &self.depth;
        positive("depth.sigma_m", d.sigma_m)?;
        aid_common!("depth", d);
        positive("depth.max_age_s", d.max_age_s)?;
        let h = &self.heading;
        positive("heading.field_noise_ut", h.field_noise_ut)?;
        non_negative("heading.floor_sigma_deg", h.floor_sigma_deg)?;
        positive("heading.min_horizontal_field_ut", h.min_horizontal_field_ut)?;
        positive("heading.max_field_deviation", h.max_field_deviation)?;
        aid_common!("heading", h);
        let g = &self.gravity;
        positive("gravity.sigma_mps2", g.sigma_mps2)?;
        positive("gravity.window_s", g.window_s)?;
        positive("gravity.window_gate_chi2", g.window_gate_chi2)?;
        positive("gravity.norm_tolerance_mps2", g.norm_tolerance_mps2)?;
        positive("gravity.relevel_max_rate_dps", g.relevel_max_rate_dps)?;
        positive(
            "gravity.relevel_max_centripetal_mps2",
            g.relevel_max_centripetal_mps2,
        )?;
        positive("gravity.relevel_sigma_deg", g.relevel_sigma_deg)?;
        positive(
            "gravity.centripetal_max_velocity_sigma_mps",
            g.centripetal_max_velocity_sigma_mps,
        )?;
        aid_common!("gravity", g);
        let z = &self.zero_rate;
        positive("zero_rate.window_s", z.window_s)?;
        positive("zero_rate.energy_threshold", z.energy_threshold)?;
        positive("zero_rate.mean_sigmas", z.mean_sigmas)?;
        positive("zero_rate.short_window_s", z.short_window_s)?;
        positive("zero_rate.short_mean_sigmas", z.short_mean_sigmas)?;
        positive("zero_rate.sample_sigmas", z.sample_sigmas)?;
        positive("zero_rate.accel_energy_threshold", z.accel_energy_threshold)?;
        positive("zero_rate.max_speed_mps", z.max_speed_mps)?;
        positive(
            "zero_rate.residual_rate_dps_per_sqrt_hz",
            z.residual_rate_dps_per_sqrt_hz,
        )?;
        non_negative("zero_rate.catch_up_s", z.catch_up_s)?;
        aid_common!("zero_rate", z);
        Ok(())
    }
}
