//! Every numeric field of the estimator's config fed a bad value: refused naming the field,
//! or accepted and flown without a panic; NaN and infinities always refused.

use auv_estimator::{Config, DepthSample, DvlSample, Estimator, GpsFix, ImuSample, InitialState};
use auv_runtime::config_probe;

/// What the service does with a config: parse, validate, align from rest, then fly a second
/// with every aid.
fn load_and_fly(text: &str) -> Result<(), String> {
    let config: Config = toml::from_str(text).map_err(|e| e.to_string())?;
    config.validate().map_err(|e| e.to_string())?;
    let mut aligning = Estimator::new(config).map_err(|e| e.to_string())?;
    let mut flying = Estimator::with_initial_state(
        config,
        InitialState {
            stamp_ns: 0,
            position_ned_m: [0.0, 0.0, 1.0],
            velocity_ned_mps: [1.0, 0.0, 0.0],
            attitude_wxyz: [1.0, 0.0, 0.0, 0.0],
            gyro_bias_radps: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
        },
    )
    .map_err(|e| e.to_string())?;
    for step in 1..=100u64 {
        let stamp_ns = step * 10_000_000;
        let imu = ImuSample {
            stamp_ns,
            angular_rate_radps: [0.0; 3],
            specific_force_mps2: [0.0, 0.0, -9.81],
            magnetic_field_ut: [20.0, 0.0, 40.0],
        };
        let _ = aligning.process_imu(&imu);
        let _ = flying.process_imu(&imu);
        if step % 10 == 0 {
            let _ = flying.update_gps(&GpsFix {
                stamp_ns,
                position_ned_m: [step as f64 * 0.01, 0.0, 0.0],
                velocity_ned_mps: Some([1.0, 0.0, 0.0]),
                quality: None,
            });
            let _ = flying.update_dvl(&DvlSample {
                stamp_ns,
                velocity_mps: [1.0, 0.0, 0.0],
                valid: true,
                altitude_m: Some(10.0),
            });
            let _ = flying.update_depth(&DepthSample {
                stamp_ns,
                depth_m: 1.0,
            });
        }
        let _ = flying.output();
        let _ = flying.propagate_to(stamp_ns + 5_000_000);
    }
    let _ = flying.checkpoint();
    Ok(())
}

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_flown_without_a_panic() {
    let defaults = toml::to_string(&Config::default()).unwrap();
    config_probe::assert_every_number_safe("the defaults", &defaults, 200, load_and_fly);
    let shipped = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "estimator.toml");
    config_probe::assert_every_number_safe("configs/estimator.toml", &shipped, 21, load_and_fly);
}
