//! Every numeric field of `configs/control.toml` (and of the defaults written out) fed a bad
//! value: refused naming the field, or accepted and flown without a panic; NaN and infinities
//! always refused.

use auv_control::file::ControlFile;
use auv_control::{Command as AutopilotCommand, Mission, Mode, NavState, SonarContact, Waypoint};
use auv_runtime::config_probe;

/// What `auv-control` does with its file: parse and check it, build the autopilot and the
/// sonar pictures, take its time-outs in ns, then fly each mode for a few seconds.
fn load_and_fly(text: &str) -> Result<(), String> {
    let file = ControlFile::parse(text).map_err(|e| e.to_string())?;
    let mut autopilot = file.autopilot().map_err(|e| e.to_string())?;
    let _ = file.process.sonar_picture();
    let _ = file.process.vertical_sonar_picture();
    let _ = file.process.nav_deadline_ns();
    let _ = file.process.manual_input_timeout_ns();
    let _ = file.process.resume_max_age_ns();
    autopilot.set_mission(
        Mission::new(&[
            Waypoint::at_depth(30.0, 0.0, 2.0, 1.5, 3.0),
            Waypoint::at_depth(30.0, 30.0, 2.0, 1.5, 3.0),
        ])
        .map_err(|e| e.to_string())?,
    );
    let contacts = [SonarContact {
        range_m: 12.0,
        bearing_rad: 0.1,
        elevation_rad: 0.0,
        strength: 0.8,
    }];
    let mut nav = NavState {
        position_ned_m: [0.0, 0.0, 1.0],
        velocity_body_mps: [1.2, 0.0, 0.0],
        altitude_m: 10.0,
        valid: true,
        age_s: 0.01,
        position_sigma_m: 1.0,
        ..NavState::default()
    };
    for mode in [
        Mode::DepthHold,
        Mode::HeadingHold,
        Mode::Manual,
        Mode::Mission,
        Mode::Surface,
    ] {
        let command = AutopilotCommand {
            mode,
            heading_rad: Some(0.5),
            depth_m: Some(2.0),
            speed_mps: 1.5,
            ..AutopilotCommand::default()
        };
        for _ in 0..200 {
            let out = autopilot.step(&auv_control::autopilot::StepInput {
                nav: &nav,
                contacts: &contacts,
                vertical_contacts: &contacts,
                command: &command,
                dt_s: 0.01,
            });
            nav.position_ned_m[0] += 0.015;
            nav.position_ned_m[2] += 0.001 * out.mass_position_m.clamp(-1.0, 1.0);
        }
    }
    Ok(())
}

#[test]
fn every_bad_number_in_the_config_is_refused_by_name_or_flown_without_a_panic() {
    let defaults = toml::to_string(&ControlFile::default()).unwrap();
    config_probe::assert_every_number_safe("the defaults", &defaults, 200, load_and_fly);
    let shipped = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "control.toml");
    config_probe::assert_every_number_safe("configs/control.toml", &shipped, 21, load_and_fly);
}
