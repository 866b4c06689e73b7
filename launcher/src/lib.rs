//! The `auv` launcher: start a stack from its config, supervise it, stop it; and the tools that
//! read a running stack (`status`, `echo`, `topics`) or inject faults into it (`inject`).

pub mod chaos;
pub mod config;
pub mod inject;
pub mod keygen;
pub mod metrics;
pub mod mission;
pub mod param;
pub mod plots;
pub mod process;
pub mod replay;
pub mod restart;
pub mod run;
pub mod supervisor;
pub mod tools;
pub mod watch;
