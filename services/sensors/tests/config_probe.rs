//! Every numeric field of every driver's section of `configs/drivers.toml` fed a bad value:
//! refused naming the field, or accepted and run without a panic; NaN and infinities always
//! refused.

use auv_runtime::config_probe;
use auv_sensors::app::{Driver, DriverConfig};
use auv_sensors::config;
use auv_sensors::driver::Engine;
use auv_sensors::serial::SerialLink;
use auv_sensors::{depth, dvl, gps, imu, sonar};
use std::path::Path;

const MS: u64 = 1_000_000;

/// What a driver does with its section: parse and check it (the port's path given, as by
/// `--port`), take its limits, tick and device, open the engine and the link, then run ten
/// seconds of ticks with noise and silence on the line.
fn load_and_run<D: Driver>(text: &str) -> Result<(), String> {
    let mut config: D::Config = config::parse_section(Path::new("drivers.toml"), text, D::SECTION)
        .map_err(|e| e.to_string())?;
    let port = config.serial_mut();
    port.path = "/dev/null".into();
    port.validate(true)
        .map_err(|e| format!("serial.{}: {}", e.field, e.message))?;
    let port = port.clone();
    let limits = config.health().clone();
    let _silence_ns = limits.silence_ns();
    let tick_ns = D::tick_ns(&config).max(1);
    let mut engine = Engine::new(D::device(&config), limits, &port);
    let _link = SerialLink::new(port);
    engine.on_open(0);
    let mut now_ns = 0;
    let mut noise = 0x2545_f491_u32;
    while now_ns < 10_000 * MS {
        now_ns += tick_ns.min(50 * MS);
        if now_ns < 5_000 * MS {
            let bytes: [u8; 16] = std::array::from_fn(|_| {
                noise ^= noise << 13;
                noise ^= noise >> 17;
                noise ^= noise << 5;
                noise as u8
            });
            engine.push_bytes(&bytes, now_ns, &mut |_| {});
        }
        engine.tick(now_ns, true, &mut |_| {});
    }
    Ok(())
}

fn probe<D: Driver>(shipped: &str) {
    // Only this driver's section is probed; the others are skipped by its parse.
    let all: toml::Table = toml::from_str(shipped).unwrap();
    let mine = toml::Table::from_iter(
        all.get(D::SECTION)
            .map(|v| (D::SECTION.to_owned(), v.clone())),
    );
    let text = toml::to_string(&mine).unwrap();
    config_probe::assert_every_number_safe(D::SECTION, &text, 21, load_and_run::<D>);
}

#[test]
fn every_bad_number_in_a_drivers_section_is_refused_by_name_or_run_without_a_panic() {
    let shipped = config_probe::shipped(env!("CARGO_MANIFEST_DIR"), "drivers.toml");
    probe::<imu::ImuDriver>(&shipped);
    probe::<dvl::DvlDriver>(&shipped);
    probe::<gps::GpsDriver>(&shipped);
    probe::<depth::DepthDriver>(&shipped);
    probe::<sonar::SonarDriver>(&shipped);
    probe::<sonar::VerticalSonarDriver>(&shipped);
}
