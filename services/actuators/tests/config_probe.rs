//! Every numeric field of `configs/actuators.toml` fed a bad value: refused naming the field,
//! or accepted without a panic; NaN and infinities always refused.

use auv_actuators::ActuatorsConfig;
use auv_runtime::config_probe;

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_taken_without_a_panic() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/actuators.toml"
    ))
    .unwrap();
    ActuatorsConfig::parse(&text).unwrap();
    let probes = config_probe::bad_numbers(&text).unwrap().len();
    assert!(probes >= 21, "only {probes} probes");
    let wrong = config_probe::check(&text, |t| {
        ActuatorsConfig::parse(t)
            .map(drop)
            .map_err(|e| e.to_string())
    });
    assert!(
        wrong.is_empty(),
        "{} cases:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
