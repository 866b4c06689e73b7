//! Driver configuration: one TOML file (`configs/drivers.toml` by default) with one section per
//! driver (`[imu]`, `[dvl]`, `[gps]`, `[depth]`, `[sonar]`). Every field has a default, so the
//! file and every field in it are optional; the command line's `--port` and `--baud` override
//! the section's `serial.path` and `serial.baud`.
//!
//! Every mistake is an error naming the file, the line where it is known, the section and the
//! field: `configs/drivers.toml:12: section `imu`, field `serial.parity`: `odd-ish` is not …`.

use serde::Deserializer;
use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};
use std::fmt;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The sections a drivers file may have.
pub const SECTIONS: [&str; 7] = [
    "imu",
    "dvl",
    "gps",
    "depth",
    "hull",
    "sonar",
    "sonar-vertical",
];

/// A config error: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{file}{line}: {place}{message}",
    file = file.display(),
    line = line.map(|l| format!(":{l}")).unwrap_or_default(),
    place = place(section, field))]
pub struct ConfigError {
    /// The config file.
    pub file: PathBuf,
    /// The line, when known.
    pub line: Option<usize>,
    /// The section (`imu`, …), when the error is inside one.
    pub section: Option<String>,
    /// The field, dotted inside the section (`serial.baud`).
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

fn place(section: &Option<String>, field: &Option<String>) -> String {
    match (section, field) {
        (Some(s), Some(f)) => format!("section `{s}`, field `{f}`: "),
        (Some(s), None) => format!("section `{s}`: "),
        (None, Some(f)) => format!("field `{f}`: "),
        (None, None) => String::new(),
    }
}

pub use auv_runtime::config::FieldError;

/// What every section type offers: checks beyond what deserialisation catches.
pub trait Validate {
    fn validate(&self) -> Result<(), FieldError>;
}

/// Checks that `value` is finite and inside `range`.
pub fn check_range(
    field: &str,
    value: f64,
    range: core::ops::RangeInclusive<f64>,
    unit: &str,
) -> Result<(), FieldError> {
    if value.is_finite() && range.contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "{value} is outside {}..={} {unit}",
                range.start(),
                range.end()
            ),
        ))
    }
}

/// The longest time any driver setting may name: an hour. Beyond it a time-out is no time-out,
/// and its nanoseconds would overflow.
pub const MAX_DURATION_MS: u64 = 3_600_000;

/// Checks that the time `value_ms` is in `min_ms..=MAX_DURATION_MS`.
pub fn check_duration_ms(field: &str, value_ms: u64, min_ms: u64) -> Result<(), FieldError> {
    if (min_ms..=MAX_DURATION_MS).contains(&value_ms) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("{value_ms} is outside {min_ms}..={MAX_DURATION_MS} ms"),
        ))
    }
}

/// Checks that each component of `values` is finite and inside `range`.
pub fn check_all(
    field: &str,
    values: &[f64],
    range: core::ops::RangeInclusive<f64>,
    unit: &str,
) -> Result<(), FieldError> {
    for v in values {
        check_range(field, *v, range.clone(), unit)?;
    }
    Ok(())
}

/// Loads section `section` of `file` into `T`. A missing file is an error only when
/// `must_exist` (the user named it); otherwise the defaults are used.
pub fn load_section<T: DeserializeOwned + Default + Validate>(
    file: &Path,
    section: &str,
    must_exist: bool,
) -> Result<T, ConfigError> {
    let text = match std::fs::read_to_string(file) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && !must_exist => {
            return Ok(T::default());
        }
        Err(e) => {
            return Err(ConfigError {
                file: file.to_owned(),
                line: None,
                section: None,
                field: None,
                message: format!("cannot read: {e}"),
            });
        }
    };
    parse_section(file, &text, section)
}

/// Parses section `section` of `text` (as if read from `file`) into `T` and validates it.
pub fn parse_section<T: DeserializeOwned + Default + Validate>(
    file: &Path,
    text: &str,
    section: &str,
) -> Result<T, ConfigError> {
    let seed = FileSeed::<T> {
        section,
        _value: PhantomData,
    };
    let value = auv_runtime::config::parse_toml_seed(text, seed).map_err(|e| {
        let (section_name, field) = match e.path.as_slice() {
            [] | [_] if e.message.contains("unknown section") => (None, None),
            [] => (None, None),
            [s] => (Some(s.clone()), None),
            [s, rest @ ..] => (Some(s.clone()), Some(rest.join("."))),
        };
        ConfigError {
            file: file.to_owned(),
            line: e.line,
            section: section_name,
            field,
            message: e.message,
        }
    })?;
    let value = value.unwrap_or_default();
    value.validate().map_err(|e| ConfigError {
        file: file.to_owned(),
        line: auv_runtime::config::find_line(text, section, &e.field),
        section: Some(section.to_owned()),
        field: Some(e.field),
        message: e.message,
    })?;
    Ok(value)
}

/// Deserialises the whole file: the wanted section into `T`, the other known sections skipped,
/// unknown sections refused.
struct FileSeed<'a, T> {
    section: &'a str,
    _value: PhantomData<T>,
}

impl<'de, T: DeserializeOwned> DeserializeSeed<'de> for FileSeed<'_, T> {
    type Value = Option<T>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Option<T>, D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de, T: DeserializeOwned> Visitor<'de> for FileSeed<'_, T> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a table of driver sections")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Option<T>, A::Error> {
        let mut found = None;
        while let Some(key) = map.next_key::<String>()? {
            if key == self.section {
                found = Some(map.next_value::<T>()?);
            } else if SECTIONS.contains(&key.as_str()) {
                map.next_value::<IgnoredAny>()?;
            } else {
                return Err(serde::de::Error::custom(format!(
                    "unknown section `{key}`; the sections are {}",
                    SECTIONS.join(", ")
                )));
            }
        }
        Ok(found)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        baud: u32,
    }

    impl Default for Inner {
        fn default() -> Self {
            Self { baud: 9600 }
        }
    }

    #[derive(Debug, Clone, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Section {
        rate_hz: f64,
        serial: Inner,
    }

    impl Default for Section {
        fn default() -> Self {
            Self {
                rate_hz: 20.0,
                serial: Inner::default(),
            }
        }
    }

    impl Validate for Section {
        fn validate(&self) -> Result<(), FieldError> {
            check_range("rate_hz", self.rate_hz, 0.1..=100.0, "Hz")?;
            if self.serial.baud == 0 {
                return Err(FieldError::new("baud", "must be positive").within("serial"));
            }
            Ok(())
        }
    }

    fn parse(text: &str) -> Result<Section, ConfigError> {
        parse_section(Path::new("drivers.toml"), text, "depth")
    }

    #[test]
    fn missing_sections_and_fields_take_their_defaults() {
        assert_eq!(parse("").unwrap(), Section::default());
        assert_eq!(parse("[imu]\nwhatever = 1\n").unwrap(), Section::default());
        let s = parse("[depth]\nrate_hz = 10.0\n").unwrap();
        assert_eq!(s.rate_hz, 10.0);
        assert_eq!(s.serial.baud, 9600);
        let s = parse("[depth.serial]\nbaud = 115200\n").unwrap();
        assert_eq!(s.serial.baud, 115200);
    }

    #[test]
    fn errors_name_the_file_line_section_and_field() {
        let e = parse("[depth]\nrate_hz = \"fast\"\n").unwrap_err();
        assert_eq!(e.section.as_deref(), Some("depth"));
        assert_eq!(e.field.as_deref(), Some("rate_hz"));
        assert_eq!(e.line, Some(2));
        let text = e.to_string();
        assert!(
            text.starts_with("drivers.toml:2: section `depth`, field `rate_hz`: "),
            "{text}"
        );

        let e = parse("[depth]\nrate = 3.0\n").unwrap_err();
        assert_eq!(e.section.as_deref(), Some("depth"));
        assert!(e.message.contains("unknown field `rate`"), "{e}");

        let e = parse("[depth.serial]\nbaud = -1\n").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("serial.baud"), "{e}");

        let e = parse("[depth]\nrate_hz = 1000.0\n").unwrap_err();
        assert_eq!(
            (e.field.as_deref(), e.line),
            (Some("rate_hz"), Some(2)),
            "{e}"
        );

        let e = parse("[depth.serial]\nbaud = 0\n").unwrap_err();
        assert_eq!(
            (e.field.as_deref(), e.line),
            (Some("serial.baud"), Some(2)),
            "{e}"
        );
        let e = parse("[depth]\nserial.baud = 0\n").unwrap_err();
        assert_eq!(
            (e.field.as_deref(), e.line),
            (Some("serial.baud"), Some(2)),
            "{e}"
        );

        let e = parse("[dpeth]\nrate_hz = 1.0\n").unwrap_err();
        assert!(e.message.contains("unknown section `dpeth`"), "{e}");

        let e = parse("[depth\n").unwrap_err();
        assert!(e.line.is_some(), "{e}");
    }

    #[test]
    fn a_named_file_must_exist_the_default_one_need_not() {
        let missing = Path::new("/nonexistent/drivers.toml");
        assert_eq!(
            load_section::<Section>(missing, "depth", false).unwrap(),
            Section::default()
        );
        let e = load_section::<Section>(missing, "depth", true).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/drivers.toml: cannot read"),
            "{e}"
        );
    }
}
