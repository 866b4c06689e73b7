//! The simulated vehicle.
//!
//! - [`plant`]: the nonlinear 6-DOF model of the vehicle with its mass shifter, rudder and
//!   thruster (dissertation chapter 3), its linearised diving and steering models, and the
//!   environment (seafloor, obstacles). Pure: no I/O, no clock.
//! - [`sensors`]: what each device measures of the true state, with the dissertation's noise.
//! - [`faults`]: the devices' fault knobs.
//! - [`pty`]: pseudo-terminals that stand in for the devices' serial ports.

pub mod faults;
pub mod plant;
pub mod pty;
pub mod sensors;
