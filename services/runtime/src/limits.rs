//! The operating limits file (`configs/limits.toml`, [`ipc_types::limits::OperatingLimits`]):
//! read by every service that takes commands, so that all check against the same numbers.

use ipc_types::limits::OperatingLimits;
use std::path::{Path, PathBuf};

/// The default place of the limits file, relative to the stack's working folder.
pub const DEFAULT_LIMITS_FILE: &str = "configs/limits.toml";

#[derive(Debug, thiserror::Error)]
pub enum LimitsFileError {
    #[error("cannot read the operating limits {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {why}")]
    Invalid { path: PathBuf, why: String },
}

/// The limits in `path`; a missing or bad file is an error naming the file and the field (a
/// vehicle must not fly on limits it was not given).
pub fn load(path: &Path) -> Result<OperatingLimits, LimitsFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| LimitsFileError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse(path, &text)
}

/// The limits in `text` (the contents of `path`).
pub fn parse(path: &Path, text: &str) -> Result<OperatingLimits, LimitsFileError> {
    let invalid = |why: String| LimitsFileError::Invalid {
        path: path.to_owned(),
        why,
    };
    let limits: OperatingLimits = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
    limits.validate().map_err(invalid)?;
    Ok(limits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_loads_and_a_bad_field_is_named() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/limits.toml");
        let limits = load(&shipped).unwrap();
        assert!(limits.max_depth_m > 0.0);
        let error = parse(Path::new("l.toml"), "max_depth_m = -3.0\n").unwrap_err();
        assert!(error.to_string().contains("max_depth_m"), "{error}");
        let error = parse(Path::new("l.toml"), "max_speed_mps = nan\n").unwrap_err();
        assert!(error.to_string().contains("max_speed_mps"), "{error}");
        let error = parse(Path::new("l.toml"), "max_dpeth_m = 3.0\n").unwrap_err();
        assert!(error.to_string().contains("max_dpeth_m"), "{error}");
        assert!(load(Path::new("/nonexistent/limits.toml")).is_err());
    }
}
