//! Every numeric field of the shipped stack configs fed a bad value: refused naming the field,
//! or accepted without a panic; NaN and infinities always refused.

use auv_launcher::config::StackConfig;
use auv_runtime::config_probe;
use std::path::Path;

#[test]
fn every_bad_number_in_a_stack_config_is_refused_by_name_or_taken_without_a_panic() {
    for name in ["sim.toml", "hardware.toml"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../configs")
            .join(name);
        let text = std::fs::read_to_string(&path).unwrap();
        StackConfig::parse(&path, &text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let probes = config_probe::bad_numbers(&text).unwrap().len();
        assert!(probes >= 21, "{name}: only {probes} probes");
        let wrong = config_probe::check(&text, |t| {
            let config = StackConfig::parse(&path, t).map_err(|e| e.to_string())?;
            let _ = format!("{config:?}");
            Ok(())
        });
        assert!(
            wrong.is_empty(),
            "{name}: {} cases:\n{}",
            wrong.len(),
            wrong.join("\n")
        );
    }
}
