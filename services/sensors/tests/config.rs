//! Every driver refuses a bad config with an error naming the file, the section and the field,
//! and runs on its defaults with nothing but `--port`.

mod common;

use auv_wire::xsens::{XsensDecoder, mid};
use common::*;
use std::time::Duration;

const DRIVERS: [&str; 6] = [
    "auv-imu",
    "auv-dvl",
    "auv-gps",
    "auv-depth",
    "auv-hull",
    "auv-sonar",
];

/// (binary, config text, section, field, words the message must contain)
const BAD: [(&str, &str, &str, &str, &str); 7] = [
    (
        "auv-imu",
        "[imu]\nrate_hz = 0\n",
        "imu",
        "rate_hz",
        "1..=2000",
    ),
    (
        "auv-dvl",
        "[dvl]\nprotocol = \"pd6\"\n",
        "dvl",
        "protocol",
        "unknown variant",
    ),
    (
        "auv-gps",
        "[gps.serial]\nparity = \"sometimes\"\n",
        "gps",
        "serial.parity",
        "none, odd or even",
    ),
    (
        "auv-depth",
        "[depth]\ntemperature_channel = 9\n",
        "depth",
        "temperature_channel",
        "TOB1",
    ),
    (
        "auv-sonar",
        "[sonar]\nsector_half_width = 60\n",
        "sonar",
        "",
        "unknown field `sector_half_width`",
    ),
    (
        "auv-sonar",
        "[sonar.health]\nsilence_ms = \"long\"\n",
        "sonar",
        "health.silence_ms",
        "invalid type",
    ),
    ("auv-gps", "[gsp]\n", "", "", "unknown section `gsp`"),
];

#[test]
fn a_bad_config_is_refused_naming_file_section_and_field() {
    let dir = temp_dir("bad-config");
    for (i, (name, text, section, field, words)) in BAD.iter().enumerate() {
        let file = dir.join(format!("bad{i}.toml"));
        std::fs::write(&file, text).unwrap();
        let domain = unique_domain(&format!("bad{i}"));
        let mut driver = Driver::spawn(
            name,
            &[
                "--port",
                "/dev/null",
                "--domain",
                &domain,
                "--config",
                file.to_str().unwrap(),
            ],
            &dir,
        );
        let code = driver
            .wait_exit(Duration::from_secs(20))
            .expect("a bad config ends the driver");
        let log = driver.log();
        assert_ne!(code, 0, "{name}: {log}");
        assert!(
            log.contains(file.to_str().unwrap()),
            "{name}: names the file: {log}"
        );
        if !section.is_empty() {
            assert!(
                log.contains(&format!("section `{section}`")),
                "{name}: names the section: {log}"
            );
        }
        if !field.is_empty() {
            assert!(
                log.contains(&format!("field `{field}`")),
                "{name}: names the field: {log}"
            );
        }
        assert!(
            log.contains(words),
            "{name}: says what is wrong ({words}): {log}"
        );
        assert!(!log.contains("panicked"), "{log}");
    }
}

/// The launcher learns why a driver stopped: a bad config is reported on the bus as the
/// driver's failure, with the field in its note, before the process exits.
#[test]
fn a_bad_config_is_reported_to_the_launcher_as_a_failure() {
    let dir = temp_dir("bad-config-reported");
    let file = dir.join("drivers.toml");
    std::fs::write(&file, "[depth]\ntemperature_channel = 9\n").unwrap();
    let domain = unique_domain("bad-reported");
    let bus = TestBus::open(&domain);
    let mut driver = Driver::spawn(
        "auv-depth",
        &[
            "--port",
            "/dev/null",
            "--domain",
            &domain,
            // Relative to the driver's folder: the note holds 96 bytes, a long path crowds out
            // the field.
            "--config",
            "drivers.toml",
        ],
        &dir,
    );
    let pid = driver.pid();
    let failed = bus.wait_health(pid, Duration::from_secs(20), |h| {
        h.state == ipc_types::ServiceState::Failed
    });
    let code = driver.wait_exit(Duration::from_secs(20));
    assert_ne!(code, Some(0), "{}", driver.log());
    let failed = failed.unwrap_or_else(|| panic!("no health from the driver: {}", driver.log()));
    assert_eq!(
        failed.state,
        ipc_types::ServiceState::Failed,
        "{}",
        driver.log()
    );
    assert!(
        failed.note.as_str().contains("temperature_channel"),
        "{:?}",
        failed.note.as_str()
    );
}

#[test]
fn without_a_port_the_driver_says_how_to_give_one() {
    let dir = temp_dir("no-port");
    for name in DRIVERS {
        let mut driver = Driver::spawn(name, &["--domain", &unique_domain("noport")], &dir);
        let code = driver.wait_exit(Duration::from_secs(20)).expect("ends");
        let log = driver.log();
        assert_ne!(code, 0);
        assert!(
            log.contains("field `serial.path`") && log.contains("--port"),
            "{name}: {log}"
        );
    }
    // A named config file that does not exist is an error; the default one may be missing.
    let mut driver = Driver::spawn(
        "auv-gps",
        &[
            "--port",
            "/dev/null",
            "--config",
            "/nonexistent/drivers.toml",
        ],
        &dir,
    );
    assert_ne!(driver.wait_exit(Duration::from_secs(20)), Some(0));
    assert!(
        driver
            .log()
            .contains("/nonexistent/drivers.toml: cannot read"),
        "{}",
        driver.log()
    );
}

#[test]
fn every_driver_runs_on_its_defaults_with_only_a_port() {
    // In a directory without configs/drivers.toml: built-in defaults.
    let dir = temp_dir("defaults");
    let domain = unique_domain("defaults");
    let bus = TestBus::open(&domain);
    let mut running = Vec::new();
    for name in DRIVERS {
        let link = dir.join(name);
        let device = DeviceEnd::open(&link);
        let driver = Driver::spawn(
            name,
            &["--port", link.to_str().unwrap(), "--domain", &domain],
            &dir,
        );
        running.push((name, device, driver));
    }
    for (name, device, driver) in &mut running {
        assert!(
            device.wait_connected(Duration::from_secs(20)),
            "{name} did not open its port: {}",
            driver.log()
        );
        let health = bus
            .health_of(driver.pid(), Duration::from_secs(20))
            .unwrap_or_else(|| panic!("{name}: no health"));
        assert_eq!(health.service.as_str(), *name);
        assert!(
            driver.log().contains("built-in defaults"),
            "{}",
            driver.log()
        );
        assert!(
            driver.child.try_wait().unwrap().is_none(),
            "{name} exited: {}",
            driver.log()
        );
    }
    // The IMU configures its device at once; the depth sensor asks to initialise; the hull
    // monitor is polled; the sonar asks for a ping: each speaks first with its defaults.
    let (_, imu, _) = &mut running[0];
    let mut decoder = XsensDecoder::new();
    assert!(
        wait_until(Duration::from_secs(10), || imu
            .requests(&mut decoder)
            .iter()
            .any(|m| m.mid() == mid::GO_TO_CONFIG)),
        "no GoToConfig"
    );
    let (_, depth, _) = &mut running[3];
    let mut decoder = auv_wire::keller::RequestDecoder::new();
    assert!(wait_until(Duration::from_secs(10), || !depth
        .requests(&mut decoder)
        .is_empty()));
    let (_, hull, _) = &mut running[4];
    let mut decoder = auv_wire::auvbus::AuvbusDecoder::new();
    assert!(wait_until(Duration::from_secs(10), || !hull
        .requests(&mut decoder)
        .is_empty()));
    let (_, sonar, _) = &mut running[5];
    let mut decoder = auv_wire::ping360::PingDecoder::new();
    assert!(wait_until(Duration::from_secs(10), || !sonar
        .requests(&mut decoder)
        .is_empty()));
}
