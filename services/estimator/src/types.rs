//! The filter's inputs and outputs: plain structs, SI units, arrays rather than matrices so the
//! process can map bus messages onto them field by field.

use thiserror::Error;

/// One IMU sample in the IMU's own frame (the filter applies `imu.mounting_rpy_deg`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSample {
    /// Time of the sample (ns, any monotonic clock; all inputs must use the same one).
    pub stamp_ns: u64,
    /// Angular rate p, q, r (rad/s).
    pub angular_rate_radps: [f64; 3],
    /// Specific force (m/s²): (0, 0, −9.81) when level and at rest.
    pub specific_force_mps2: [f64; 3],
    /// Magnetic field (µT). A non-finite field rejects only the heading part of the sample.
    pub magnetic_field_ut: [f64; 3],
}

/// GPS fix quality, as far as the filter cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpsQuality {
    /// No fix: the sample is skipped.
    NoFix,
    /// A standalone or better fix.
    #[default]
    Fix,
    /// Differential or RTK: the same measurement model (the configured σ is kept).
    Differential,
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsFix {
    pub stamp_ns: u64,
    /// The antenna's position relative to the navigation origin, NED (m); the filter removes
    /// the antenna's lever arm (`gps_position.lever_arm_m`).
    pub position_ned_m: [f64; 3],
    /// The antenna's velocity over ground, NED (m/s), when the receiver gives one; down NaN
    /// when it gives the horizontal velocity only (NMEA), which is then fused alone.
    pub velocity_ned_mps: Option<[f64; 3]>,
    /// `None` is taken as a plain fix.
    pub quality: Option<GpsQuality>,
}

/// One DVL bottom-track sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DvlSample {
    pub stamp_ns: u64,
    /// Velocity over ground in the DVL's frame (m/s): the filter applies `dvl.mounting_rpy_deg`
    /// and the lever-arm term ω × l.
    pub velocity_mps: [f64; 3],
    /// Bottom lock: false skips the sample.
    pub valid: bool,
    /// Altitude above the bottom (m), when the device gives one; passed through to the output.
    pub altitude_m: Option<f64>,
}

/// One depth sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DepthSample {
    pub stamp_ns: u64,
    /// Depth of the navigation point below the surface (m, down positive).
    pub depth_m: f64,
}

/// The measurements the filter fuses, each with its own gate, counters and reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Aid {
    /// GPS position (3 DOF).
    GpsPosition = 0,
    /// GPS velocity (3 DOF).
    GpsVelocity = 1,
    /// DVL body velocity (3 DOF).
    Dvl = 2,
    /// Depth (1 DOF).
    Depth = 3,
    /// Magnetometer heading (1 DOF).
    Heading = 4,
    /// Gravity from the accelerometer: roll and pitch (3 DOF).
    Gravity = 5,
    /// Zero angular rate while at rest: gyro bias (3 DOF).
    ZeroRate = 6,
}

impl Aid {
    pub const COUNT: usize = 7;
    pub const ALL: [Aid; Aid::COUNT] = [
        Aid::GpsPosition,
        Aid::GpsVelocity,
        Aid::Dvl,
        Aid::Depth,
        Aid::Heading,
        Aid::Gravity,
        Aid::ZeroRate,
    ];

    /// Index into [`NavOutput::aids`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Degrees of freedom of the measurement (and of its chi-square gate).
    pub const fn dof(self) -> usize {
        match self {
            Aid::Depth | Aid::Heading => 1,
            _ => 3,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Aid::GpsPosition => "gps_position",
            Aid::GpsVelocity => "gps_velocity",
            Aid::Dvl => "dvl",
            Aid::Depth => "depth",
            Aid::Heading => "heading",
            Aid::Gravity => "gravity",
            Aid::ZeroRate => "zero_rate",
        }
    }
}

/// The last innovation of one aid, accepted or not.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Innovation {
    /// Stamp of the measurement (ns); 0 when none yet.
    pub stamp_ns: u64,
    /// Measurement minus prediction, in the measurement's units (m, m/s, rad, m/s², rad/s);
    /// only the first [`Aid::dof`] entries are used.
    pub residual: [f64; 3],
    /// Normalised innovation squared `yᵀ S⁻¹ y`.
    pub nis: f64,
    /// The gate it was compared with.
    pub gate: f64,
    pub accepted: bool,
}

/// Status of one aid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AidStatus {
    /// Selected by config or `set_aid_enabled`.
    pub enabled: bool,
    /// An update was accepted within the aid's time-out.
    pub valid: bool,
    /// Updates accepted by the gate since start (resets are counted in `resets`).
    pub accepted: u64,
    /// Updates rejected by the gate since start.
    pub rejected: u64,
    /// Rejections in a row now.
    pub consecutive_rejections: u32,
    /// Times the state was reset to this aid after `reset_after_rejections` rejections.
    pub resets: u64,
    /// Samples refused before the gate: non-finite values, stale or future stamps.
    pub invalid_inputs: u64,
    /// Samples not applicable: DVL without bottom lock, GPS without fix, the specific force far
    /// from g, a disturbed field, the aid disabled, or the filter still aligning.
    pub skipped: u64,
    /// Time since the last accepted update (s); infinity when never.
    pub since_update_s: f64,
    pub last: Innovation,
}

impl Default for AidStatus {
    fn default() -> Self {
        Self {
            enabled: false,
            valid: false,
            accepted: 0,
            rejected: 0,
            consecutive_rejections: 0,
            resets: 0,
            invalid_inputs: 0,
            skipped: 0,
            since_update_s: f64::INFINITY,
            last: Innovation::default(),
        }
    }
}

/// What the estimator is doing (maps one to one onto `ipc_types::NavMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Averaging at rest (section 4.1.2); the attitude shown is the alignment so far.
    #[default]
    Aligning,
    /// Aided: a horizontal position or velocity aid (GPS, DVL) is valid.
    Navigating,
    /// Inertial with attitude aiding only: position and velocity drift, and the covariance says
    /// by how much.
    DeadReckoning,
    /// Not to be used: the IMU went quiet beyond its time-out, or the attitude is unknown.
    Invalid,
}

/// Counters of the IMU stream and of the filter itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ImuCounters {
    /// Samples integrated.
    pub samples: u64,
    /// Samples refused: a non-finite rate or specific force.
    pub non_finite: u64,
    /// Samples whose magnetometer part was non-finite (the rest was used).
    pub non_finite_field: u64,
    /// Samples with a stamp at or before the previous one (dropped).
    pub non_increasing_stamp: u64,
    /// Steps longer than `imu.max_dt_s` (coasted).
    pub gaps: u64,
    /// Alignment windows restarted because the vehicle was not at rest.
    pub alignment_restarts: u64,
    /// Times the covariance had to be repaired (a variance clamped to its limits).
    pub covariance_repairs: u64,
}

/// The navigation solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavOutput {
    /// Time the state refers to (ns): the IMU stamp, or the `propagate_to` stamp.
    pub stamp_ns: u64,
    /// Stamp of the newest IMU sample behind the state (ns): `origin_ns` on the bus.
    pub imu_stamp_ns: u64,
    /// True when extrapolated past the newest IMU sample by `propagate_to`.
    pub propagated: bool,
    pub mode: Mode,
    /// Alignment progress 0..1 (1 once navigating).
    pub alignment_progress: f64,
    /// Position of the navigation point (the IMU), NED from the origin (m).
    pub position_ned_m: [f64; 3],
    /// Velocity, NED (m/s).
    pub velocity_ned_mps: [f64; 3],
    /// Velocity in body axes u, v, w (m/s).
    pub velocity_body_mps: [f64; 3],
    /// Attitude body → NED, unit quaternion, scalar first (w, x, y, z).
    pub attitude_wxyz: [f64; 4],
    /// Roll φ, pitch θ, yaw ψ (rad), ZYX (Eq. 20); yaw in (−π, π].
    pub euler_rad: [f64; 3],
    /// Body rate p, q, r (rad/s) of the newest sample, gyro bias removed.
    pub body_rate_radps: [f64; 3],
    /// Estimated gyro bias (rad/s) and accelerometer bias (m/s²), body axes.
    pub gyro_bias_radps: [f64; 3],
    pub accel_bias_mps2: [f64; 3],
    /// Altitude above the bottom from the last valid DVL sample within its time-out (m).
    pub altitude_m: Option<f64>,
    /// Error-state covariance diagonal: position N, E, D (m²), velocity N, E, D ((m/s)²),
    /// attitude error about N, E, D (rad²), gyro bias x, y, z ((rad/s)²), accelerometer bias
    /// x, y, z ((m/s²)²).
    pub covariance_diag: [f64; 15],
    /// Indexed by [`Aid::index`].
    pub aids: [AidStatus; Aid::COUNT],
    /// True while the zero-rate detector holds the attitude.
    pub stationary: bool,
    pub imu: ImuCounters,
}

impl NavOutput {
    /// The status of one aid.
    pub fn aid(&self, aid: Aid) -> &AidStatus {
        &self.aids[aid.index()]
    }

    /// Position σ per axis (m).
    pub fn position_sigma_m(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.covariance_diag[i].sqrt())
    }

    /// Attitude σ about N, E, D (rad).
    pub fn attitude_sigma_rad(&self) -> [f64; 3] {
        [6, 7, 8].map(|i| self.covariance_diag[i].sqrt())
    }
}

/// Why an input was refused before reaching the filter.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum InputError {
    #[error("non-finite value in `{field}`")]
    NonFinite { field: &'static str },
    #[error("stamp not after the previous IMU sample (dt {dt_s} s)")]
    NonIncreasingStamp { dt_s: f64 },
    #[error("sample {age_s} s older than the filter time (limit {limit_s} s)")]
    Stale { age_s: f64, limit_s: f64 },
    #[error("sample {ahead_s} s ahead of the filter time (limit {limit_s} s)")]
    Future { ahead_s: f64, limit_s: f64 },
}

/// What an IMU sample did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuStep {
    /// Added to the alignment window.
    Aligning,
    /// The alignment finished with this sample; the filter now navigates.
    Aligned,
    /// Integrated as one step.
    Integrated,
    /// The step was longer than `imu.max_dt_s`: coasted over the gap.
    Gap,
}

/// What an aid sample did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// Passed the gate and corrected the state.
    Accepted,
    /// Failed the gate; counted, state unchanged.
    Rejected,
    /// Failed the gate for the configured run: the state was reset to the measurement.
    Reset,
    /// Not applicable now (see [`AidStatus::skipped`]).
    Skipped,
    /// The aid is disabled.
    Disabled,
    /// Refused: see the error.
    Invalid(InputError),
}

/// Outcome of a GPS fix: position and velocity are separate aids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsOutcome {
    pub position: UpdateOutcome,
    pub velocity: UpdateOutcome,
}
