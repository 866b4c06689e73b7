//! What every service's config loading shares: the error that names a field, and the check
//! that no field is NaN or infinite.

/// A problem found by a config's own checks: the field (dotted) and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    pub field: String,
    pub message: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The same error for a field of a nested table (`serial` + `baud` → `serial.baud`).
    pub fn within(self, table: &str) -> Self {
        Self {
            field: format!("{table}.{}", self.field),
            message: self.message,
        }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.field, self.message)
    }
}

impl std::error::Error for FieldError {}

/// The first NaN or infinity in a TOML document, by its dotted path (`gps.spec.hdop`, an array
/// element `imu.spec.gyro_bias_dps[1]`): no config field may be NaN or infinite, so a loader
/// can refuse one by name before its own checks. `None` when every number is finite (or the
/// text is not TOML, which the loader's own parse reports).
pub fn first_non_finite(text: &str) -> Option<String> {
    let table: toml::Table = toml::from_str(text).ok()?;
    find_in_table(&table, "")
}

fn find_in_table(table: &toml::Table, prefix: &str) -> Option<String> {
    table.iter().find_map(|(key, value)| {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        find_in_value(value, &path)
    })
}

fn find_in_value(value: &toml::Value, path: &str) -> Option<String> {
    match value {
        toml::Value::Float(v) if !v.is_finite() => Some(path.to_owned()),
        toml::Value::Table(table) => find_in_table(table, path),
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, item)| find_in_value(item, &format!("{path}[{i}]"))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_nan_or_infinity_is_named_by_its_path() {
        assert_eq!(first_non_finite("a = 1.0\n[b]\nc = [1.0, 2.0]\n"), None);
        assert_eq!(first_non_finite("a = nan\n").as_deref(), Some("a"));
        assert_eq!(
            first_non_finite("[b.s]\nc = [1.0, -inf]\n").as_deref(),
            Some("b.s.c[1]")
        );
        assert_eq!(
            first_non_finite("[[o]]\nx = 1.0\n[[o]]\nx = inf\n").as_deref(),
            Some("o[1].x")
        );
        assert_eq!(first_non_finite("not toml ["), None);
    }
}
