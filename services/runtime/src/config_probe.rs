//! Bad values for every number in a TOML config, for the tests that show no config field can
//! make a service panic and that each refusal names its field.
//!
//! [`bad_numbers`] takes a config's text (a shipped file, or the defaults written out) and
//! gives one document per numeric field and bad value, the rest of the document unchanged.
//! [`check`] runs a service's load-and-first-step on each and lists what went wrong: a panic,
//! a non-finite value accepted, or a refusal whose message does not name the field.

use std::panic::{AssertUnwindSafe, catch_unwind};

/// Values no float field should take silently, and values that test the edges of its range.
const BAD_FLOATS: [&str; 7] = ["nan", "inf", "-inf", "1e300", "-1e300", "0.0", "-1.0"];
/// The same for an integer field: zero, negative, and the largest a TOML integer can be.
const BAD_INTEGERS: [&str; 3] = ["0", "-1", "9223372036854775807"];

/// One field with one bad value in an otherwise unchanged document.
#[derive(Debug, Clone)]
pub struct Probe {
    /// The field, dotted from the document's root (`servo.smc.lambda`; an array element
    /// `mounting_rpy_deg.1`).
    pub field: String,
    /// The field's key (`lambda`; for an array element, the array's), which a refusal must name.
    pub key: String,
    /// The bad value as written in the document.
    pub value: &'static str,
    /// The document with the bad value in place.
    pub text: String,
}

impl Probe {
    /// True for NaN or an infinity, which no field may accept.
    pub fn non_finite(&self) -> bool {
        self.value.contains("nan") || self.value.contains("inf")
    }
}

/// Every numeric field of `text` with each bad value in its place (floats: NaN, ±inf,
/// ±1e300, 0, −1; integers: 0, −1, `i64::MAX`), numbers inside arrays and arrays of tables
/// included.
pub fn bad_numbers(text: &str) -> Result<Vec<Probe>, toml::de::Error> {
    let root: toml::Table = toml::from_str(text)?;
    let mut probes = Vec::new();
    let mut path = Vec::new();
    walk(&root, &root, &mut path, &mut probes);
    Ok(probes)
}

fn walk(root: &toml::Table, table: &toml::Table, path: &mut Vec<String>, probes: &mut Vec<Probe>) {
    for (key, value) in table {
        path.push(key.clone());
        visit(root, value, key, path, probes);
        path.pop();
    }
}

fn visit(
    root: &toml::Table,
    value: &toml::Value,
    key: &str,
    path: &mut Vec<String>,
    probes: &mut Vec<Probe>,
) {
    let bad: &[&'static str] = match value {
        toml::Value::Float(_) => &BAD_FLOATS,
        toml::Value::Integer(_) => &BAD_INTEGERS,
        toml::Value::Table(inner) => return walk(root, inner, path, probes),
        toml::Value::Array(items) => {
            for (index, item) in items.iter().enumerate() {
                path.push(index.to_string());
                visit(root, item, key, path, probes);
                path.pop();
            }
            return;
        }
        _ => return,
    };
    for &value in bad {
        // Written with a marker and the marker replaced: `toml` writes no NaN or infinity
        // the way a user would, and an integer field must stay an integer.
        const MARKER: f64 = -987_654_321.25;
        let mut document = toml::Value::Table(root.clone());
        let Some(slot) = slot_at(&mut document, path) else {
            continue;
        };
        *slot = toml::Value::Float(MARKER);
        let Ok(written) = toml::to_string(&document) else {
            continue;
        };
        let text = written.replacen(&MARKER.to_string(), value, 1);
        probes.push(Probe {
            field: path.join("."),
            key: key.to_owned(),
            value,
            text,
        });
    }
}

fn slot_at<'a>(value: &'a mut toml::Value, path: &[String]) -> Option<&'a mut toml::Value> {
    let mut here = value;
    for segment in path {
        here = match here {
            toml::Value::Table(table) => table.get_mut(segment)?,
            toml::Value::Array(items) => items.get_mut(segment.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(here)
}

/// Runs `load` (a service's parse, validation and first step, returning its refusal as text)
/// on every probe of `text` and lists what is wrong: a panic, a NaN or infinity accepted, a
/// refusal that does not name the field's key. Empty when every field is safe.
pub fn check(text: &str, load: impl Fn(&str) -> Result<(), String>) -> Vec<String> {
    let probes = match bad_numbers(text) {
        Ok(probes) => probes,
        Err(e) => return vec![format!("the base document does not parse: {e}")],
    };
    let mut wrong = Vec::new();
    for probe in &probes {
        let outcome = catch_unwind(AssertUnwindSafe(|| load(&probe.text)));
        match outcome {
            Err(panic) => {
                let message = panic
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_owned())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                wrong.push(format!(
                    "{} = {}: panicked: {message}",
                    probe.field, probe.value
                ));
            }
            Ok(Ok(())) if probe.non_finite() => {
                wrong.push(format!("{} = {}: accepted", probe.field, probe.value));
            }
            Ok(Ok(())) => {}
            Ok(Err(refusal)) if !refusal.contains(&probe.key) => wrong.push(format!(
                "{} = {}: the refusal does not name `{}`: {refusal}",
                probe.field, probe.value, probe.key
            )),
            Ok(Err(_)) => {}
        }
    }
    wrong
}

/// The workspace's `configs/NAME`, read for a test (`manifest_dir`: the calling crate's
/// `CARGO_MANIFEST_DIR`, one or two levels below the workspace).
pub fn shipped(manifest_dir: &str, name: &str) -> String {
    let dir = std::path::Path::new(manifest_dir);
    let path = [dir.join("../configs"), dir.join("../../configs")]
        .into_iter()
        .map(|configs| configs.join(name))
        .find(|path| path.exists())
        .unwrap_or_else(|| panic!("no configs/{name} above {manifest_dir}"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// For a test: `load` takes `text` (named `base` in messages) as it is, `text` has at least
/// `min_probes` probes, and [`check`] finds nothing wrong; panics with the list otherwise.
pub fn assert_every_number_safe(
    base: &str,
    text: &str,
    min_probes: usize,
    load: impl Fn(&str) -> Result<(), String>,
) {
    if let Err(e) = load(text) {
        panic!("{base} itself is refused: {e}");
    }
    let probes = bad_numbers(text).map_or(0, |p| p.len());
    assert!(
        probes >= min_probes,
        "{base}: {probes} probes, fewer than {min_probes}"
    );
    let wrong = check(text, load);
    assert!(
        wrong.is_empty(),
        "{base}: {} of {probes} cases:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

/// For a test: each hand-picked `(table, field, value)`, written as `[table]` then
/// `field = value` (at the root where `table` is empty), is refused by `load` without a panic,
/// and the refusal's field (`load`'s `Err((field, message))`) starts with
/// `named(table, field)`; panics with the list of cases that were not.
pub fn assert_refused_by_name(
    cases: &[(&str, &str, &str)],
    named: impl Fn(&str, &str) -> String,
    load: impl Fn(&str) -> Result<(), (String, String)>,
) {
    let mut wrong = Vec::new();
    for &(table, field, value) in cases {
        let text = if table.is_empty() {
            format!("{field} = {value}\n")
        } else {
            format!("[{table}]\n{field} = {value}\n")
        };
        let expected = named(table, field);
        match catch_unwind(AssertUnwindSafe(|| load(&text))) {
            Err(_) => wrong.push(format!("{table}.{field} = {value}: panicked")),
            Ok(Ok(())) => wrong.push(format!("{table}.{field} = {value}: accepted")),
            Ok(Err((named, message))) if !named.starts_with(&expected) => wrong.push(format!(
                "{table}.{field} = {value}: the error names `{named}`: {message}"
            )),
            Ok(Err(_)) => {}
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} cases:\n{}",
        wrong.len(),
        cases.len(),
        wrong.join("\n")
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "a = 1.5\nn = 3\nname = \"x\"\nv = [1.0, 2.0]\n[t]\nb = 2.0\n[[w]]\nc = 4\n";

    #[test]
    fn every_number_is_probed_with_every_bad_value_and_the_rest_kept() {
        let probes = bad_numbers(DOC).unwrap();
        let fields: Vec<&str> = probes.iter().map(|p| p.field.as_str()).collect();
        for (field, count) in [
            ("a", 7),
            ("n", 3),
            ("v.0", 7),
            ("v.1", 7),
            ("t.b", 7),
            ("w.0.c", 3),
        ] {
            assert_eq!(
                fields.iter().filter(|f| **f == field).count(),
                count,
                "{field}"
            );
        }
        assert_eq!(probes.len(), 34);
        let nan = probes
            .iter()
            .find(|p| p.field == "t.b" && p.value == "nan")
            .unwrap();
        assert_eq!(nan.key, "b");
        let parsed: toml::Table = toml::from_str(&nan.text).unwrap();
        assert!(parsed["t"]["b"].as_float().unwrap().is_nan());
        assert_eq!(parsed["a"].as_float(), Some(1.5));
        assert_eq!(parsed["name"].as_str(), Some("x"));
        let big = probes
            .iter()
            .find(|p| p.field == "w.0.c" && p.value == "9223372036854775807")
            .unwrap();
        let parsed: toml::Table = toml::from_str(&big.text).unwrap();
        assert_eq!(parsed["w"][0]["c"].as_integer(), Some(i64::MAX));
        let element = probes
            .iter()
            .find(|p| p.field == "v.1" && p.value == "-inf")
            .unwrap();
        assert_eq!(element.key, "v");
        let parsed: toml::Table = toml::from_str(&element.text).unwrap();
        assert_eq!(parsed["v"][1].as_float(), Some(f64::NEG_INFINITY));
        assert_eq!(parsed["v"][0].as_float(), Some(1.0));
    }

    #[test]
    fn check_reports_panics_accepted_non_finite_values_and_unnamed_refusals() {
        let load = |text: &str| -> Result<(), String> {
            let t: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
            let a = t["a"].as_float().unwrap();
            if a.is_nan() {
                return Err("something is wrong".into());
            }
            if t["n"].as_integer() == Some(-1) {
                panic!("negative n");
            }
            if !t["t"]["b"].as_float().unwrap().is_finite() {
                return Err("field `b`: not finite".into());
            }
            Ok(())
        };
        let wrong = check(DOC, load);
        let has = |needle: &str| wrong.iter().any(|w| w.contains(needle));
        assert!(has("a = nan: the refusal does not name `a`"), "{wrong:?}");
        assert!(has("a = inf: accepted"), "{wrong:?}");
        assert!(has("n = -1: panicked: negative n"), "{wrong:?}");
        assert!(has("v.0 = nan: accepted"), "{wrong:?}");
        assert!(!has("t.b"), "{wrong:?}");
        assert!(!has("n = 0"), "{wrong:?}");
    }

    #[test]
    fn hand_picked_cases_must_each_be_refused_naming_their_field() {
        // Refuses a negative `t.b` by name, a negative `a` by another name, panics on
        // `n = 0`, accepts everything else.
        let load = |text: &str| -> Result<(), (String, String)> {
            let t: toml::Table = toml::from_str(text).unwrap();
            let negative = |v: &toml::Value| v.as_float().is_some_and(|x| x < 0.0);
            if t.get("t").and_then(|t| t.get("b")).is_some_and(negative) {
                return Err(("t.b".into(), "negative".into()));
            }
            if t.get("a").is_some_and(negative) {
                return Err(("n".into(), "negative".into()));
            }
            assert!(t.get("n").and_then(|n| n.as_integer()) != Some(0));
            Ok(())
        };
        let named = |table: &str, field: &str| {
            if table.is_empty() {
                field.to_owned()
            } else {
                format!("{table}.{field}")
            }
        };
        assert_refused_by_name(&[("t", "b", "-1.0")], named, load);
        for (case, says) in [
            (("t", "b", "1.0"), "t.b = 1.0: accepted"),
            (("", "a", "-1.0"), ".a = -1.0: the error names `n`"),
            (("", "n", "0"), ".n = 0: panicked"),
        ] {
            let failed = catch_unwind(AssertUnwindSafe(|| {
                assert_refused_by_name(&[case], named, load)
            }))
            .expect_err("a case that is not refused by name fails the assertion");
            let message = failed.downcast_ref::<String>().unwrap();
            assert!(message.contains(says), "{message}");
        }
    }
}
