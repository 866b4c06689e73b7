//! Every numeric field of `configs/actuators.toml` fed a bad value: refused naming the field,
//! or accepted without a panic; NaN and infinities always refused.

use auv_actuators::ActuatorsConfig;
use auv_runtime::config_probe;

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_taken_without_a_panic() {
    let text = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "actuators.toml");
    config_probe::assert_every_number_safe("configs/actuators.toml", &text, 21, |t| {
        ActuatorsConfig::parse(t)
            .map(drop)
            .map_err(|e| e.to_string())
    });
}
