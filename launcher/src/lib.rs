//! The `auv` launcher: start a stack from its config, supervise it, stop it; and the tools that
//! read a running stack (`status`, `echo`, `topics`).

pub mod config;
pub mod metrics;
pub mod mission;
pub mod plots;
pub mod process;
pub mod restart;
pub mod run;
pub mod supervisor;
pub mod tools;
