//! The simulated vehicle.
//!
//! - [`plant`]: the nonlinear 6-DOF model of the vehicle with its mass shifter, rudder and
//!   thruster (dissertation chapter 3), its linearised diving and steering models, and the
//!   environment (seafloor, obstacles). Pure: no I/O, no clock.
//! - [`sensors`]: what each device measures of the true state, with the dissertation's noise.
//! - [`sonar`]: the forward-looking sonar model: Ping360 echo profiles from the environment.
//! - [`faults`]: the devices' fault knobs.
//! - [`pty`]: pseudo-terminals that stand in for the devices' serial ports; [`link`]: the
//!   ports (ptys or in-memory) and the frames sent through them, with the wire faults.
//! - [`emulators`]: each device on its real wire protocol.
//! - [`sim`]: the vehicle and its devices stepped in simulated time; [`realtime`]: paced to
//!   wall time on the bus (`sim/truth`, `sim/fault`); [`config`]: `configs/simulator.toml`.
//!
//! The `auv-sim` binary (`src/main.rs`) is a thin shell over [`realtime::run`].
//! See `docs/simulator.md`.

pub mod config;
pub mod emulators;
pub mod faults;
pub mod link;
pub mod plant;
pub mod pty;
pub mod realtime;
pub mod sensors;
pub mod sim;
pub mod sonar;

pub use config::SimConfig;
pub use sim::{SimError, Simulator};
