//! Error types.

use crate::mission::MissionError;
use crate::smc::DesignError;

/// A configuration value out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{field}: {why}")]
    Invalid {
        field: &'static str,
        why: &'static str,
    },
}

/// Anything building an [`crate::Autopilot`] can fail on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("config: {0}")]
    Config(#[from] ConfigError),
    #[error("SMC design: {0}")]
    Design(#[from] DesignError),
    #[error("mission: {0}")]
    Mission(#[from] MissionError),
    #[error("gains = \"designed\" needs the plant's linearised steering and diving models")]
    MissingModel,
}
