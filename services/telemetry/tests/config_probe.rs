//! Every numeric field of `configs/telemetry.toml` fed a bad value: refused naming the field,
//! or accepted without a panic; NaN and infinities always refused.

use auv_runtime::config_probe;
use auv_telemetry::config::TelemetryConfig;

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_taken_without_a_panic() {
    let text = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "telemetry.toml");
    config_probe::assert_every_number_safe("configs/telemetry.toml", &text, 21, |t| {
        TelemetryConfig::parse(t)
            .map(drop)
            .map_err(|(field, why)| format!("{field}: {why}"))
    });
}
