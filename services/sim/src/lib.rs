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
//! - [`scenario`]: the in-process scenario runner (plant, sensor models, the estimator, the
//!   sonar chain, the autopilot and the mass-shifter servo in one process, faster than real
//!   time); [`linearise`]: the `[models]` table of the plant's linearised models.
//!
//! The `auv-sim` binary (`src/main.rs`) is a thin shell over [`realtime::run`], and over
//! [`scenario::run`] and [`linearise::models_toml`] for its `scenario` and `linearise`
//! subcommands.
//! See `docs/simulator.md`.

pub mod config;
pub mod emulators;
pub mod faults;
pub mod linearise;
pub mod link;
pub mod plant;
pub mod pty;
pub mod realtime;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod sonar;

pub use config::SimConfig;
pub use sim::{SimError, Simulator};
