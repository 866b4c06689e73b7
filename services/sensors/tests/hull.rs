//! `auv-hull` against a pty: the test answers the hull commands like a hull monitor would (and
//! with a corrupt status, a missing one, a late one), and reads `sensor/hull` on the bus.

mod common;

use auv_wire::auvbus::{self, AuvbusDecoder, HullStatus, Message, hull_flag};
use common::*;
use ipc_types::status;
use ipc_types::topics::HULL;
use std::time::{Duration, Instant};

#[test]
fn polls_the_monitor_publishes_its_state_and_counts_bad_statuses() {
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "hull",
        "auv-hull",
        "hull",
        "[hull]\nrate_hz = 10.0\nleak_detectors = 2\n",
        &[],
    );
    let hull = bus.bus.subscriber(HULL).unwrap();
    let mut decoder = AuvbusDecoder::new();
    let mut commands = 0u32;
    let mut samples = Vec::new();
    let start = Instant::now();
    let mut out = Vec::new();
    while start.elapsed() < Duration::from_secs(3) {
        for m in device.requests(&mut decoder) {
            let Message::HullCommand(command) = m else {
                panic!("not a hull command: {m:?}")
            };
            assert_eq!(command.actions, 0, "the driver releases nothing by itself");
            commands += 1;
            let status = Message::HullStatus(HullStatus {
                // Detector 1 wet from the 10th answer; bit 3 is no fitted detector.
                leaks: if commands >= 10 { 0b1001 } else { 0 },
                flags: hull_flag::DROP_WEIGHT_RELEASED * u8::from(commands >= 20),
                internal_pressure_kpa: 101.0,
                internal_temperature_c: 25.0,
                battery_voltage_v: 15.5,
                battery_current_a: 3.6,
                // Answer 5 carries another command's seq: late.
                seq: if commands == 5 { 999 } else { command.seq },
            });
            out.clear();
            auvbus::encode(&mut out, &status);
            match commands {
                8 => *out.last_mut().unwrap() ^= 0xFF, // a bad CRC
                12 => out.clear(),                     // no answer
                _ => {}
            }
            device.write(&out);
        }
        drain(&hull, &mut samples);
        std::thread::sleep(Duration::from_millis(2));
    }
    let rate = f64::from(commands) / 3.0;
    assert!((8.0..=11.0).contains(&rate), "{rate} Hz: {}", driver.log());
    // Every answer but the late, the corrupt and the missing one is published.
    assert!(
        samples.len() as u32 + 3 >= commands.saturating_sub(1) && samples.len() as u32 <= commands,
        "{} samples for {commands} commands: {}",
        samples.len(),
        driver.log()
    );
    let last = samples.last().unwrap().0;
    assert_eq!(last.leak_detectors, 0b0001, "the unfitted bit is left out");
    assert!(last.drop_weight_released);
    assert_eq!(last.internal_pressure_pa, 101_000.0);
    assert!(last.header.has(status::VALID));
    // 3.6 A over about 3 s: about 3 mA h.
    assert!(
        (0.0015..=0.0035).contains(&last.consumed_ah),
        "{} A h",
        last.consumed_ah
    );
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "checksum") >= 1
                && counter(h, "timeout") >= 1
                && counter(h, "late") >= 1
                && counter(h, "unfitted_leak_bit") >= 1
        })
        .expect("a health report");
    assert_eq!(counter(&health, "checksum"), 1, "{:?}", health.counters());
    assert_eq!(counter(&health, "late"), 1, "{:?}", health.counters());
}
