//! Every numeric field of `configs/mass-shifter.toml` fed a bad value: refused naming the
//! field, or accepted and the servo built and run without a panic; NaN and infinities always
//! refused.

use auv_mass_shifter::law::MassShifterServo;
use auv_mass_shifter::{Config, Servo, ms_to_ns, setpoint_target};
use auv_runtime::config_probe;

fn load_and_run(text: &str) -> Result<(), String> {
    let config = Config::parse(text).map_err(|e| e.to_string())?;
    let servo = MassShifterServo::new(config.servo).map_err(|e| e.to_string())?;
    let servo = Servo::new(servo, ms_to_ns(config.status_timeout_ms));
    let _ = ms_to_ns(config.setpoint_timeout_ms);
    let _ = ms_to_ns(config.nav_timeout_ms);
    let _ = setpoint_target(None, 0, ms_to_ns(config.setpoint_timeout_ms), servo.servo());
    Ok(())
}

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_run_without_a_panic() {
    let text = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "mass-shifter.toml");
    // The shipped file sets the servo and the port; the unit test in config.rs covers the rest.
    config_probe::assert_every_number_safe("configs/mass-shifter.toml", &text, 12, load_and_run);
}
