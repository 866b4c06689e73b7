//! Every numeric field of `configs/telemetry.toml` fed a bad value: refused naming the field,
//! or accepted without a panic; NaN and infinities always refused.

use auv_runtime::config_probe;
use auv_telemetry::config::TelemetryConfig;

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_taken_without_a_panic() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/telemetry.toml"
    ))
    .unwrap();
    TelemetryConfig::parse(&text).unwrap();
    let probes = config_probe::bad_numbers(&text).unwrap().len();
    assert!(probes >= 21, "only {probes} probes");
    let wrong = config_probe::check(&text, |t| {
        TelemetryConfig::parse(t)
            .map(drop)
            .map_err(|(field, why)| format!("{field}: {why}"))
    });
    assert!(
        wrong.is_empty(),
        "{} cases:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
