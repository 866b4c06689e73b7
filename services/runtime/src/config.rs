//! What every service's config loading shares: reading TOML into its type with the line and
//! the path of keys of what is wrong ([`parse_toml`]), finding a field's line for what its
//! own checks refuse later ([`find_line`]), the error that names a field, and the check that
//! no field is NaN or infinite.

use serde::de::{DeserializeOwned, DeserializeSeed};
use std::marker::PhantomData;

/// A TOML document that could not be read into its type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TomlError {
    /// The 1-based line, when the parser knows it.
    pub line: Option<usize>,
    /// The keys down to the bad value (`["imu", "serial", "baud"]`; an array element's index
    /// as a segment of its own, `[1]`); empty for a syntax error.
    pub path: Vec<String>,
    /// The same path as written (`environment.obstacles[0].radius_m`).
    pub path_text: String,
    /// What is wrong, without the place.
    pub message: String,
}

impl std::fmt::Display for TomlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(line) = self.line {
            write!(f, "line {line}: ")?;
        }
        if !self.path_text.is_empty() {
            write!(f, "`{}`: ", self.path_text)?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for TomlError {}

/// Reads `text` into `T`; an error says where (line, keys) and what.
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> Result<T, TomlError> {
    parse_toml_seed(text, PhantomData::<T>)
}

/// [`parse_toml`] with a seed (a loader that reads one section of a file, say).
pub fn parse_toml_seed<'de, S: DeserializeSeed<'de>>(
    text: &'de str,
    seed: S,
) -> Result<S::Value, TomlError> {
    let deserializer = toml::de::Deserializer::parse(text).map_err(|e| TomlError {
        line: e.span().map(|s| line_of(text, s.start)),
        path: Vec::new(),
        path_text: String::new(),
        message: e.message().to_owned(),
    })?;
    let mut track = serde_path_to_error::Track::new();
    seed.deserialize(serde_path_to_error::Deserializer::new(
        deserializer,
        &mut track,
    ))
    .map_err(|inner: toml::de::Error| {
        let path = track.path();
        TomlError {
            line: inner.span().map(|s| line_of(text, s.start)),
            path: path.iter().map(|s| s.to_string()).collect(),
            path_text: path.to_string(),
            message: inner.message().to_owned(),
        }
    })
}

/// The 1-based line of byte `offset` in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The 1-based line where `field` (dotted inside the table: `serial.baud`) is set in the table
/// `table` (dotted: `imu`, `service.control`): `baud =` under `[imu.serial]`, or
/// `serial.baud =` / `baud =` under `[imu]`. `None` when the file does not set it (a default
/// was refused).
pub fn find_line(text: &str, table: &str, field: &str) -> Option<usize> {
    let (sub_table, key) = match field.rsplit_once('.') {
        Some((sub, key)) => (format!("{table}.{sub}"), key),
        None => (table.to_owned(), field),
    };
    let mut current = String::new();
    for (index, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if let Some(header) = trimmed.strip_prefix('[') {
            current = header.trim_end_matches(']').trim().to_owned();
            continue;
        }
        let assigned = |name: &str| {
            trimmed
                .strip_prefix(name)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        };
        if (current == sub_table && assigned(key)) || (current == table && assigned(field)) {
            return Some(index + 1);
        }
    }
    None
}

/// The 1-based line where the dotted field `field` (`imu.timeout_s`, `declination_deg`) is
/// set in `text`: [`find_line`] with the first segment as the table.
pub fn line_of_field(text: &str, field: &str) -> Option<usize> {
    match field.split_once('.') {
        Some((table, rest)) => find_line(text, table, rest),
        None => find_line(text, "", field),
    }
}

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

/// A config a service refuses: not TOML or a field of the wrong type or name (`Parse`), or a
/// field its own checks refuse (`Invalid`); either with the line where the file sets it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    Parse(TomlError),
    #[error("{}field `{field}`: {why}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Invalid {
        field: String,
        why: String,
        line: Option<usize>,
    },
}

impl ConfigError {
    /// `field` (dotted) refused for `why`; its line is found by [`parse_checked`].
    pub fn invalid(field: impl Into<String>, why: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            why: why.into(),
            line: None,
        }
    }

    /// The field the error names (dotted); `None` for a syntax error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            Self::Parse(e) if !e.path_text.is_empty() => Some(&e.path_text),
            Self::Parse(_) => None,
        }
    }
}

impl From<FieldError> for ConfigError {
    fn from(e: FieldError) -> Self {
        Self::invalid(e.field, e.message)
    }
}

/// Reads `text` into `T` ([`parse_toml`]) and runs the type's own checks; a field they refuse
/// gets the line where `text` sets it.
pub fn parse_checked<T: DeserializeOwned>(
    text: &str,
    validate: impl FnOnce(&T) -> Result<(), ConfigError>,
) -> Result<T, ConfigError> {
    let value: T = parse_toml(text).map_err(ConfigError::Parse)?;
    match validate(&value) {
        Ok(()) => Ok(value),
        Err(ConfigError::Invalid { field, why, .. }) => Err(ConfigError::Invalid {
            line: line_of_field(text, &field),
            field,
            why,
        }),
        Err(e) => Err(e),
    }
}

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
    fn a_bad_value_is_placed_by_its_line_and_its_keys() {
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Doc {
            a: u32,
            t: Table,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Table {
            items: Vec<u8>,
        }
        let e = parse_toml::<Doc>("a = 1\n[t]\nitems = [1, 300]\n").unwrap_err();
        assert_eq!(e.line, Some(3));
        assert_eq!(e.path, ["t", "items", "[1]"]);
        assert_eq!(e.path_text, "t.items[1]");
        let e = parse_toml::<Doc>("a = \n").unwrap_err();
        assert_eq!((e.line, e.path.len()), (Some(1), 0));
        let text = "[imu]\nrate_hz = 5\nserial.baud = 1\n[imu.health]\nsilence_ms = 0\n";
        assert_eq!(find_line(text, "imu", "rate_hz"), Some(2));
        assert_eq!(find_line(text, "imu", "serial.baud"), Some(3));
        assert_eq!(find_line(text, "imu", "health.silence_ms"), Some(5));
        assert_eq!(find_line(text, "imu", "health.window_frames"), None);
        let text = "gain = 2\n[imu]\nrate_hz = 5\n";
        assert_eq!(line_of_field(text, "gain"), Some(1));
        assert_eq!(line_of_field(text, "imu.rate_hz"), Some(3));
        assert_eq!(line_of_field(text, "imu.serial"), None);
    }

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
