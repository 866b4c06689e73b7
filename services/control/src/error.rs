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

impl ConfigError {
    /// `Ok` when `ok`, else `field` is invalid for `why`.
    pub(crate) fn check(ok: bool, field: &'static str, why: &'static str) -> Result<(), Self> {
        if ok {
            Ok(())
        } else {
            Err(Self::Invalid { field, why })
        }
    }

    /// `value` must be finite.
    pub(crate) fn finite(field: &'static str, value: f64) -> Result<(), Self> {
        Self::check(value.is_finite(), field, "must be finite")
    }

    /// `value` must be finite and ≥ 0.
    pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<(), Self> {
        Self::check(
            value.is_finite() && value >= 0.0,
            field,
            "must be finite and ≥ 0",
        )
    }

    /// `value` must be finite and > 0.
    pub(crate) fn positive(field: &'static str, value: f64) -> Result<(), Self> {
        Self::check(
            value.is_finite() && value > 0.0,
            field,
            "must be finite and > 0",
        )
    }
}

/// Anything building an [`crate::Autopilot`] can fail on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("config: {0}")]
    Config(#[from] ConfigError),
    #[error("SMC design: {0}")]
    Design(#[from] DesignError),
    /// The design on the poles of `field` failed.
    #[error("{field}: SMC design: {source}")]
    DesignOf {
        field: &'static str,
        source: DesignError,
    },
    #[error("mission: {0}")]
    Mission(#[from] MissionError),
    #[error("gains = \"designed\" needs the plant's linearised steering and diving models")]
    MissingModel,
}
