//! Navigation filter of the AUV, a pure library: no I/O, no clock (time comes in as stamps),
//! no randomness, no allocation per step, deterministic.
//!
//! It implements the dissertation's chapter 4 (reference/000_d0368d731ee5cafe.txt):
//! - initial alignment at rest, section 4.1.2: tilt from the averaged accelerometer (Eq. 22-25),
//!   tilt-compensated magnetic heading with the declination (Eq. 26-33), gyro bias from the
//!   averaged gyro ([`alignment`]);
//! - the predictor-corrector Kalman filter of Fig. 4.4, in its modern error-state form: 15 error
//!   states (position, velocity, attitude, gyro bias, accelerometer bias) propagated with the
//!   quaternion kinematics at the IMU rate; its attitude part with gravity and magnetometer
//!   heading as measurements is the AHRS of Fig. 4.7, and the whole with DVL, GPS and depth is
//!   the INS of Fig. 4.17 ([`Estimator`]);
//! - chi-square innovation gates per aid, counted rejections, and a reset to the aid after a
//!   configured run of rejections;
//! - honest dead reckoning: without aids the covariance grows.
//!
//! ```
//! use auv_estimator::{Config, Estimator, ImuSample, Mode};
//! let mut filter = Estimator::new(Config::default()).unwrap();
//! for k in 0..=1000u64 {
//!     let sample = ImuSample {
//!         stamp_ns: k * 10_000_000,
//!         angular_rate_radps: [0.0; 3],
//!         specific_force_mps2: [0.0, 0.0, -9.80665],
//!         magnetic_field_ut: [30.4, -4.3, 39.6],
//!     };
//!     filter.process_imu(&sample).unwrap();
//! }
//! let out = filter.output();
//! assert_eq!(out.mode, Mode::DeadReckoning);
//! // The default field and declination: heading north.
//! assert!(out.euler_rad[2].to_degrees().abs() < 0.01);
//! ```
//!
//! docs/navigation.md describes the states, equations, noise model, tuning and measured
//! accuracy. The `auv-synthetic` crate generates analytic trajectories and noisy sensor data
//! for its tests.

pub mod alignment;
pub mod bus;
pub mod checkpoint;
pub mod config;
pub mod filter;
pub mod math;
pub mod metrics;
pub mod params;
pub mod stage;
pub mod types;
pub mod zero_rate;

pub use config::{Config, ConfigError};
pub use filter::{Checkpoint, Estimator, InitialState};
pub use types::{
    Aid, AidStatus, DepthSample, DvlSample, GpsFix, GpsOutcome, GpsQuality, ImuCounters, ImuSample,
    ImuStep, Innovation, InputError, Mode, NavOutput, UpdateOutcome,
};
