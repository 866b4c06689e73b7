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
        let text = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), name);
        config_probe::assert_every_number_safe(name, &text, 21, |t| {
            StackConfig::parse(&path, t)
                .map(drop)
                .map_err(|e| e.to_string())
        });
    }
}
