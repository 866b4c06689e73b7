//! Sensor drivers: each owns its serial port, turns bytes into typed samples on the bus, and
//! never lets bad input through or take it down.
//!
//! - [`serial`]: the port (the `serialport` crate), reopened with backoff when it vanishes.
//! - [`driver`]: the loop every driver shares ([`driver::Engine`]: stamping, decoding,
//!   counting, limits; [`driver::run`]: the service's I/O loop around it) and the [`Device`]
//!   trait each sensor implements.
//! - [`config`]: the drivers' config file, one section per driver, errors naming the field.
//! - [`geometry`]: mounting rotations into the body frame.
//! - [`imu`], [`dvl`], [`gps`], [`depth`], [`sonar`]: the devices, pure logic (bytes and
//!   times in, samples and requests out), each with its config section and conversions.
//! - [`app`]: what every binary does (`src/bin/auv-*.rs` are one call to [`app::main`]).
//!
//! Conventions of every driver: SI units, body frame x forward, y starboard, z down;
//! `stamp_ns` = `origin_ns` = the arrival (CLOCK_MONOTONIC) of the frame's first byte; values
//! a device did not provide are NaN and the sample's flags say what may be used.

pub mod app;
pub mod config;
pub mod depth;
pub mod driver;
pub mod dvl;
pub mod geometry;
pub mod gps;
pub mod hull;
pub mod imu;
/// The serial port, from its own crate (the actuators, the servo and the ground link use it too).
pub use auv_serial as serial;
pub mod sonar;

pub use driver::{Device, DeviceIo, FrameOutcome, HealthLimits};
